// check.mjs -- tests/api/openapi.sh's half in Node: against a live htatd at
// BASE, (1) GET /api/v1/openapi.json passes a real OpenAPI 3.1 validator
// (@seriousme/openapi-schema-validator), (2) the replies of a representative
// set of requests (a run, the list, an item, its series, a mission's
// timeline, a model.osim, a batch, a sweep,
// options, health, errors) validate against the document's schemas for
// their path, method and status (Ajv, JSON Schema 2020-12), (3) each
// operation's documented query parameters are the ones the server takes (a
// documented one is never "unknown", an undocumented one is refused).
// Prints TAP.  Usage: node check.mjs BASE
import { Validator } from "@seriousme/openapi-schema-validator";
import Ajv2020 from "ajv/dist/2020.js";
import addFormats from "ajv-formats";
import { readFileSync } from "node:fs";

const BASE = process.argv[2];
let n = 0, failed = 0;
const ok = (c, d, diag) => {
	n++;
	if (c) console.log(`ok ${n} - ${d}`);
	else {
		failed++;
		console.log(`not ok ${n} - ${d}`);
		if (diag) console.log(String(diag).split("\n").map((l) => "# " + l).join("\n"));
	}
};

const doc = await (await fetch(BASE + "/api/v1/openapi.json")).json();
const v = new Validator();
const res = await v.validate(doc);
ok(res.valid, "the document is a valid OpenAPI 3.1 document", JSON.stringify(res.errors, null, 1)?.slice(0, 2000));
ok(doc.openapi === "3.1.0", "openapi 3.1.0");

const ajv = new Ajv2020({ strict: false, allErrors: true });
addFormats(ajv);
ajv.addSchema({ $id: "https://htat.invalid/openapi.json", components: doc.components });

// the path template of a concrete path
function template(path) {
	for (const t of Object.keys(doc.paths)) {
		const re = new RegExp("^" + t.replace(/[.]/g, "\\.").replace(/\{id\}/g, "[0-9]+").replace(/\{name\}/g, "[a-z0-9_-]+") + "$");
		if (re.test(path)) return t;
	}
	return null;
}

const seen = new Set();
async function call(method, path, body, headers = {}) {
	const init = { method, headers: { ...headers } };
	if (body !== undefined) {
		init.body = typeof body === "string" ? body : JSON.stringify(body);
		if (!init.headers["Content-Type"]) init.headers["Content-Type"] = "application/json";
	}
	const r = await fetch(BASE + path, init);
	const text = await r.text();
	const p = path.split("?")[0];
	const t = template(p);
	const what = `${method} ${path} -> ${r.status}`;
	const op = t && doc.paths[t][method.toLowerCase()];
	const resp = op && op.responses[String(r.status)];
	if (!resp) {
		ok(false, `${what}: documented`, `template ${t}`);
		return { status: r.status, text };
	}
	seen.add(`${method} ${t}`);
	const ctype = (r.headers.get("content-type") || "").split(";")[0].trim();
	if (resp.content) {
		const types = Object.keys(resp.content);
		const ct = types.find((x) => x.split(";")[0].trim() === ctype);
		if (!ct) {
			ok(false, `${what}: content type ${ctype} documented`, types.join(", "));
			return { status: r.status, text };
		}
		const schema = resp.content[ct].schema;
		if (ctype.endsWith("json")) {
			const json = JSON.parse(text);
			const sch = schema.$ref ? { $ref: "https://htat.invalid/openapi.json" + schema.$ref } : schema;
			const valid = ajv.validate(sch, json);
			ok(valid, `${what}: the reply validates against its schema`, ajv.errorsText(ajv.errors) + "\n" + text.slice(0, 300));
			return { status: r.status, text, json };
		}
		ok(true, `${what}: ${ctype} as documented`);
	} else {
		ok(text.length === 0, `${what}: no body, as documented`);
	}
	return { status: r.status, text };
}

const wait = (ms) => new Promise((f) => setTimeout(f, ms));
async function until(id, states, s = 120) {
	for (let i = 0; i < s * 5; i++) {
		const j = await (await fetch(`${BASE}/api/v1/simulations/${id}`)).json();
		if (states.includes(j.state)) return j;
		await wait(200);
	}
	return null;
}

// a run to the end
const setup = { sex: "female", activity: "prone", hbe: { preset: "ach" }, label: "openapi" };
const one = await call("POST", "/api/v1/simulations", setup);
const id = one.json?.id;
ok(Number.isInteger(id), "a run was created");
await until(id, ["done", "failed"]);
await call("GET", `/api/v1/simulations/${id}`);
await call("GET", "/api/v1/simulations?limit=5");
await call("GET", `/api/v1/simulations?ids=${id}&state=done`);
await call("GET", `/api/v1/simulations/${id}/series`);
await call("GET", `/api/v1/simulations/${id}/series.csv`);
await call("GET", `/api/v1/simulations/${id}/series.sto`);
await call("GET", `/api/v1/export.csv?ids=${id}`);
await call("GET", `/api/v1/simulations/${id}/model.osim`);
await call("GET", `/api/v1/simulations/${id}/timeline`); // 404: not a mission
// a short mission: its timeline, as JSON and CSV
const mi = await call("POST", "/api/v1/simulations", { sex: "male", hbe: { preset: "ach" },
	mission: { segments: [{ activity: "walk", duration_s: 20 }, { activity: "stand", duration_s: 20 }] } });
if (mi.json && (await until(mi.json.id, ["done", "failed"]))) {
	await call("GET", `/api/v1/simulations/${mi.json.id}`); // a mission's setup against Setup
	await call("GET", `/api/v1/simulations/${mi.json.id}/timeline`);
	await call("GET", `/api/v1/simulations/${mi.json.id}/timeline.csv`);
	await call("GET", `/api/v1/simulations/${mi.json.id}/model.osim`, undefined, { "Accept-Encoding": "identity" });
}
await call("GET", "/api/v1/options");
await call("GET", "/healthz");
await call("GET", "/metrics");
await call("GET", "/api/v1/activities/prone/frames?sex=male");
// uploaded activities (tests/api/activities.sh tests them; here their replies' shapes)
const stand = readFileSync(new URL("../../../models/activities/stand.sto", import.meta.url), "utf8");
const sto = { "Content-Type": "text/plain" };
await call("POST", "/api/v1/activities?name=openapi-stand", stand, sto);
await call("POST", "/api/v1/activities?name=openapi-stand", stand, sto);
await call("POST", "/api/v1/activities?name=openapi-stand", stand + "\n", sto);
await call("POST", "/api/v1/activities?name=openapi-bad", stand.replace("pitch2", "pitch9"), sto);
await call("POST", "/api/v1/activities?name=walk", stand, sto);
await call("POST", "/api/v1/activities?name=openapi-x", stand, { "Content-Type": "application/json" });
await call("GET", "/api/v1/activities");
await call("GET", "/api/v1/activities/openapi-stand");
await call("GET", "/api/v1/activities/walk");
await call("GET", "/api/v1/activities/nosuch");
await call("GET", "/api/v1/activities/openapi-stand/frames?sex=female");
for (let i = 0; i < 100; i++) {
	const f = await fetch(`${BASE}/api/v1/activities/openapi-stand/frames?sex=female`);
	await f.text();
	if (f.status !== 503) break;
	await wait(300);
}
await call("GET", "/api/v1/activities/openapi-stand/frames?sex=female");
// runs of the upload: one, and a mission with it as a segment (their stored
// setups carry its version: Setup's activity_version, and the segment's)
const cr = await call("POST", "/api/v1/simulations", { sex: "female", activity: "custom:openapi-stand" });
const cm = await call("POST", "/api/v1/simulations", { sex: "female", mission: { segments: [
	{ activity: "custom:openapi-stand", duration_s: 3 }, { activity: "walk", duration_s: 2, hbe: { mass_kg: 0 } }] } });
for (const x of [cr.json?.id, cm.json?.id]) {
	if (x && (await until(x, ["done", "failed"]))) await call("GET", `/api/v1/simulations/${x}`);
}
await call("POST", "/api/v1/simulations", { sex: "female", mission: { segments: [{ activity: "custom:nosuch", duration_s: 3 }] } });
// a batch, canceled; a sweep
const b = await call("POST", "/api/v1/simulations", { simulations: [setup, { ...setup, sex: "male" }], priority: 1 },
	{ "Idempotency-Key": "openapi-1" });
await call("POST", "/api/v1/simulations", { simulations: [setup, { ...setup, sex: "male" }], priority: 1 },
	{ "Idempotency-Key": "openapi-1" });
for (const x of b.json?.ids || []) await call("POST", `/api/v1/simulations/${x}/cancel`);
for (const x of b.json?.ids || []) await call("GET", `/api/v1/simulations/${x}/timeline`); // 409: not done
if (b.json?.ids) await call("GET", `/api/v1/simulations/${b.json.ids[0]}/model.osim`);
await call("GET", "/api/v1/simulations/999999/model.osim");
const sw = await call("POST", "/api/v1/sweeps", { base: { ...setup, hbe: { mass_kg: 1, com_m: [0.04, 0.05, 0] } }, vary: { "hbe.mass_kg": [1, 2] }, label: "s" });
if (sw.json) {
	await call("GET", `/api/v1/sweeps/${sw.json.batch_id}`);
	await call("GET", `/api/v1/batches/${sw.json.batch_id}`);
	for (const x of sw.json.ids) await call("POST", `/api/v1/simulations/${x}/cancel`);
	await call("POST", `/api/v1/simulations/${sw.json.ids[0]}/retry`);
	await call("POST", `/api/v1/simulations/${sw.json.ids[0]}/cancel`);
	await call("DELETE", `/api/v1/simulations/${sw.json.ids[1]}`);
}
// an envelope (issue 22): 2 people at 1 position, run to done
const envReq = { base: { activity: "prone", fatigue: "none" }, population: { sexes: ["female", "male"], n: 2, seed: 1 },
	com: { axis: "x", values_m: [0.04], y_m: 0.05 }, mass_kg: { min: 0, max: 4 }, tolerance_kg: 1,
	limit: { metric: "extension_effort_peak", max: 0.3 }, coverage: [0.5], priority: 6 };
const env = await call("POST", "/api/v1/envelopes", envReq);
if (env.json?.id) {
	for (let i = 0; i < 240; i++) {
		const g = await (await fetch(`${BASE}/api/v1/envelopes/${env.json.id}`)).json();
		if (g.state === "done") break;
		await wait(500);
	}
	await call("GET", `/api/v1/envelopes/${env.json.id}`);
	await call("GET", `/api/v1/envelopes/${env.json.id}/envelope.csv`);
}
await call("POST", "/api/v1/envelopes", { ...envReq, coverage: [1.5] });
await call("GET", "/api/v1/envelopes/999999");
// errors
await call("POST", "/api/v1/simulations", { sex: "robot", activity: "walk" });
await call("POST", "/api/v1/simulations", "{", { "Content-Type": "application/json" });
await call("POST", "/api/v1/simulations", "x", { "Content-Type": "text/plain" });
await call("POST", "/api/v1/simulations", { simulations: [setup] }, { "Idempotency-Key": "openapi-1" });
await call("GET", "/api/v1/simulations/999999");
await call("GET", "/api/v1/simulations?state=sleeping");
await call("GET", "/api/v1/simulations/999999/series");
await call("POST", `/api/v1/simulations/${id}/retry`);
await call("GET", "/api/v1/activities/swim/frames?sex=male");

// (3) the documented query parameters are the server's
for (const [t, item] of Object.entries(doc.paths)) {
	const op = item.get;
	if (!op || !t.startsWith("/api/") || t.includes("{name}") || t === "/api/v1/events") continue;
	const path = t.replace("{id}", String(id));
	const params = (op.parameters || []).filter((p) => p.in === "query").map((p) => p.name);
	for (const p of params) {
		const r = await fetch(`${BASE}${path}?${p}=x`);
		const text = await r.text();
		ok(!/unknown query parameter/.test(text), `GET ${t}?${p}: the server takes the documented parameter`, text.slice(0, 200));
	}
	const r = await fetch(`${BASE}${path}?zz_undocumented=1`);
	const text = await r.text();
	ok(r.status === 400 && /unknown query parameter/.test(text), `GET ${t}?zz_undocumented: refused (${r.status})`, text.slice(0, 200));
}
console.log(`# operations exercised: ${[...seen].sort().join(", ")}`);
console.log(`1..${n}`);
process.exit(failed ? 1 : 0);
