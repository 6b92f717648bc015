// api.js -- the page's one way to talk to htatd's API v1 (same origin).
// Every call returns parsed JSON or throws an ApiError that carries the
// problem+json body (status, detail, errors[{field, message}]), so forms
// can point at the field that was refused.  Nothing here touches the DOM.

export class ApiError extends Error {
  constructor(status, problem) {
    super((problem && problem.detail) || `HTTP ${status}`);
    this.status = status;
    this.problem = problem || {};
    this.field = problem && problem.errors && problem.errors[0] ? problem.errors[0].field : null;
  }
}

// A team's htatd asks for a bearer token (docs/operations.md "htatd for a team"): the
// page keeps the one the user gives in this tab's sessionStorage (never in
// a URL or a cookie) and sends it with every request; a 401 asks for it.
const TOKEN_KEY = 'htat-token';
export const token = () => {
  try { return sessionStorage.getItem(TOKEN_KEY) || ''; } catch { return ''; }
};
export function setToken(t) {
  try {
    if (t) sessionStorage.setItem(TOKEN_KEY, t); else sessionStorage.removeItem(TOKEN_KEY);
  } catch { /* storage refused: the token lasts until the page reloads */ }
}
const authHeaders = () => (token() ? { Authorization: `Bearer ${token()}` } : {});

// One question for the token at a time: requests refused together (the
// page loads its options and the queue at once) share it.
let asking = null;
function askToken() {
  if (!asking) {
    asking = Promise.resolve().then(() => {
      const t = window.prompt('This htatd needs an access token (ask its operator):', '');
      if (t) setToken(t.trim());
    }).finally(() => { asking = null; });
  }
  return asking;
}

// fetch with the token; on a 401 the user is asked for a token (once for
// requests refused together) and the request repeated with it.
export async function fetchAuth(path, opts = {}) {
  const sent = token();
  const send = () => fetch(path, { ...opts, headers: { ...(opts.headers || {}), ...authHeaders() } });
  let r = await send();
  if (r.status === 401 && typeof window !== 'undefined' && window.prompt) {
    if (!token() || token() === sent) await askToken();
    if (token() && token() !== sent) r = await send();
  }
  return r;
}

async function request(method, path, body, headers = {}) {
  const opts = { method, headers: { Accept: 'application/json', ...headers } };
  if (body !== undefined) {
    opts.headers['Content-Type'] = 'application/json';
    opts.body = JSON.stringify(body);
  }
  const r = await fetchAuth(path, opts);
  const text = await r.text();
  let json = null;
  if (text) {
    try { json = JSON.parse(text); } catch { json = null; }
  }
  if (!r.ok) throw new ApiError(r.status, json);
  return json;
}

export const getJSON = (path) => request('GET', path);
export const postJSON = (path, body, headers) => request('POST', path, body, headers);
export const del = (path) => request('DELETE', path);

export const options = () => getJSON('/api/v1/options');
export const getRun = (id) => getJSON(`/api/v1/simulations/${id}`);
export const submitRun = (setup) => postJSON('/api/v1/simulations', setup);
export const submitSweep = (sweep) => postJSON('/api/v1/sweeps', sweep);
export const getSweep = (id) => getJSON(`/api/v1/sweeps/${id}`);
export const cancelRun = (id) => postJSON(`/api/v1/simulations/${id}/cancel`);
export const retryRun = (id) => postJSON(`/api/v1/simulations/${id}/retry`);
export const series = (id) => getJSON(`/api/v1/simulations/${id}/series`);
// A done mission's timeline: {id, rows, columns: [{name, unit, label, values}]}
// (409 while the run is not done, 404 when it is not a mission).
export const timeline = (id) => getJSON(`/api/v1/simulations/${id}/timeline`);
export const timelineCsvUrl = (id) => `/api/v1/simulations/${id}/timeline.csv`;
export const frames = (activity, sex, com) =>
  getJSON(`/api/v1/activities/${encodeURIComponent(activity)}/frames?sex=${encodeURIComponent(sex)}` +
    (com ? `&hbe_com_m=${com.map(Number).join(',')}` : ''));

// Every run matching a query (e.g. {state: 'done', batch: 3}), following
// next_cursor; at most max runs.
export async function listRuns(query = {}, max = 10000) {
  const out = [];
  let cursor = null;
  for (;;) {
    const q = new URLSearchParams({ limit: '1000', ...query });
    if (cursor) q.set('cursor', cursor);
    const page = await getJSON(`/api/v1/simulations?${q}`);
    out.push(...page.simulations);
    cursor = page.next_cursor;
    if (!cursor || out.length >= max) return out;
  }
}

export const exportUrl = (kind, ids) => `/api/v1/export.${kind}?ids=${ids.join(',')}`;

// Watch queue changes: calls onChange(event) for every change (event:
// {seq, id, state, progress, kind}) and onReset() when changes were missed.
// Uses server-sent events; when they fail, or when the page sends a token
// (EventSource cannot send an Authorization header), polls every 2 s and
// calls onReset() each time.  Returns a function that stops watching.
export function watch(onChange, onReset) {
  let es = null, timer = null, stopped = false;
  const poll = () => {
    if (stopped) return;
    onReset();
    timer = setTimeout(poll, 2000);
  };
  if (typeof EventSource !== 'undefined' && !token()) {
    es = new EventSource('/api/v1/events');
    es.addEventListener('run', (e) => {
      try { onChange(JSON.parse(e.data)); } catch { /* ignore a bad event */ }
    });
    es.addEventListener('reset', () => onReset());
    es.addEventListener('hello', () => onReset());
    es.onerror = () => {
      if (es.readyState === EventSource.CLOSED && !timer) poll();
    };
  } else {
    poll();
  }
  return () => {
    stopped = true;
    if (es) es.close();
    if (timer) clearTimeout(timer);
  };
}

// Small formatters shared by the pages.
export const fmtTime = (iso) => (iso ? new Date(iso).toLocaleString() : '—');
export const fmtNum = (x, digits = 1) => (typeof x === 'number' && isFinite(x) ? x.toFixed(digits) : '—');

// The key of a mission segment's length in s (mission.segments[i].<key>):
// the setup's word, spelled here once for the page.  It is not the summary
// metric of the same name (tests/contract.sh lists it as a homonym).
export const SEGMENT_DURATION = 'duration_s';
// The limits of a mission (core/setup.c; the server is the judge, the page
// checks them only to say so before sending).
export const MISSION_MAX_SEGMENTS = 100;
export const MISSION_MAX_S = 86400;

// A mission's length for people: "2 h 30 min", "45 min", "24 s".
export function fmtDuration(seconds) {
  if (typeof seconds !== 'number' || !isFinite(seconds)) return '—';
  if (seconds < 60) return `${Number(seconds.toPrecision(3))} s`;
  const min = seconds / 60;
  const h = Math.floor(min / 60), m = Number((min - 60 * h).toFixed(1));
  return h ? (m ? `${h} h ${m} min` : `${h} h`) : `${m} min`;
}

// A mission's segments as one line: "mission of 2 segments, 2 h (walk, stand)".
export function missionSummary(mission) {
  const segs = (mission && mission.segments) || [];
  const total = segs.reduce((a, g) => a + (Number(g[SEGMENT_DURATION]) || 0), 0);
  const acts = [...new Set(segs.map((g) => g.activity))];
  return `mission of ${segs.length} segment${segs.length === 1 ? '' : 's'}, ${fmtDuration(total)} (${acts.join(', ')})`;
}

// One line describing a setup: "female · walk · 2.0 kg at (4.0, 5.0, 0.0) cm · P50 · none"
// (a mission shows its segments instead of the activity).
export function setupSummary(s) {
  if (!s) return '';
  const h = s.hbe || {};
  const hbe = h.preset ? `${h.preset} (${fmtNum(h.mass_kg, 2)} kg)` :
    (h.mass_kg ? `${fmtNum(h.mass_kg, 2)} kg at (${(h.com_m || []).map((v) => fmtNum(v * 100, 1)).join(', ')}) cm` : 'no HBE');
  const what = s.mission ? missionSummary(s.mission) : s.activity;
  return `${s.sex} · ${what} · ${hbe} · P${fmtNum(s.strength_percentile, 0)} · ${s.fatigue}`;
}
