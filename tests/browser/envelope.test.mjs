// envelope.test.mjs -- browser tests of the Envelope page (issue 22): the
// form starts with the request (walking, both sexes, 200 people, 8
// positions, extension effort ≤ 0.30) and the options' first effort metric;
// a bad size is refused with the API's error at population.n; a real small
// envelope (prone, 4 people, 2 positions, 0.25 kg) submitted from the form
// runs to done; the chart draws one boundary per coverage equal to GET
// /api/v1/envelopes/{id}'s masses, an interval per coverage and the 134 N·cm
// line; hovering a position shows its limits; Save PNG downloads a PNG the
// size of the canvas and Download CSV the envelope's CSV; no console errors
// and no request leaves 127.0.0.1.
//
// Run from the repository root:
//   HTAT_BUILD=build node --test --test-reporter=spec tests/browser/envelope.test.mjs

import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync } from 'node:fs';
import { join } from 'node:path';
import { startHtatd, launchBrowser, newPage, api } from './lib.mjs';

let htatd, browser, page, id;

before(async () => {
  htatd = await startHtatd({ workers: 2 });
  browser = await launchBrowser();
  page = await newPage(browser, { width: 1280, height: 900 });
  await page.goto(`${htatd.url}/envelope.html`);
  await page.waitForFunction(() => !document.querySelector('#env-form fieldset').disabled);
});

after(async () => {
  if (browser) await browser.close();
  if (htatd) await htatd.stop();
});

async function download(selector) {
  const [d] = await Promise.all([page.waitForEvent('download'), page.click(selector)]);
  const path = join(htatd.dir, d.suggestedFilename());
  await d.saveAs(path);
  return { name: d.suggestedFilename(), bytes: readFileSync(path) };
}

test('the form starts with a request a new user can run at once', async () => {
  assert.equal(await page.inputValue('#env-activity'), 'walk');
  assert.equal(await page.inputValue('#env-n'), '200');
  assert.equal(await page.inputValue('#env-values'), '-4, -2, 0, 2, 4, 6, 8, 10');
  assert.ok(await page.isChecked('#env-female'));
  assert.ok(await page.isChecked('#env-male'));
  const o = (await api(htatd.url, '/api/v1/options')).json;
  const effort = o.metrics.find((m) => m.key && !m.mission && m.type !== 'string' && m.group === 'effort');
  assert.equal(await page.inputValue('#env-metric'), effort.name);
  // every choice is a key single-activity metric of the options
  const names = await page.$$eval('#env-metric option', (os) => os.map((x) => x.value));
  const want = o.metrics.filter((m) => m.key && !m.mission && m.type !== 'string').map((m) => m.name);
  assert.deepEqual(names, want);
});

test('a bad size shows the API error at population.n, nothing queued', async () => {
  await page.fill('#env-n', '0');
  await page.click('#env-run');
  await page.waitForFunction(() => /refused/.test(document.getElementById('env-status').textContent));
  assert.match(await page.textContent('#env-field-error'), /^population\.n: /);
  assert.equal(await page.getAttribute('#env-n', 'aria-invalid'), 'true');
  const runs = (await api(htatd.url, '/api/v1/simulations')).json;
  assert.equal(runs.simulations.length, 0);
});

test('a small real envelope runs to done and is drawn as the API says', async () => {
  await page.selectOption('#env-activity', 'prone');
  await page.fill('#env-n', '4');
  await page.fill('#env-values', '0, 6');
  await page.fill('#env-tol', '0.25');
  await page.fill('#env-coverage', '50, 90');
  await page.click('#env-run');
  await page.waitForFunction(() => document.getElementById('env-status').dataset.state === 'done', null, { timeout: 120000 });
  id = Number(await page.$eval('#env-status', (e) => e.dataset.id));
  assert.equal(await page.textContent('#env-field-error'), '');
  const e = (await api(htatd.url, `/api/v1/envelopes/${id}`)).json;
  assert.equal(e.state, 'done');
  assert.equal(e.people.length, 4);
  assert.deepEqual(e.request.com.values_m, [0, 0.06]);
  assert.equal(e.request.base.activity, 'prone');
  assert.equal(e.request.tolerance_kg, 0.25);
  assert.deepEqual(e.request.coverage, [0.5, 0.9]);
  const drawn = await page.evaluate(() => window.htatEnvelope.chart.data.datasets.map((d) => ({
    kind: d.htat.kind, coverage: d.htat.coverage, data: d.data.map((p) => [p.x, p.y]) })));
  const boundaries = drawn.filter((d) => d.kind === 'boundary');
  assert.deepEqual(boundaries.map((d) => d.coverage), [0.5, 0.9]);
  boundaries.forEach((d, k) => {
    assert.deepEqual(d.data.map((p) => p[0]), [0, 6]);
    d.data.forEach((p, i) => {
      const l = e.com[i].limits[k];
      assert.equal(p[1], l.bound === 'below_min' ? e.request.mass_kg.min : l.mass_kg);
    });
  });
  assert.equal(drawn.filter((d) => d.kind === 'ci-high').length, 2);
  assert.equal(drawn.filter((d) => d.kind === 'ci-low').length, 2);
  const moment = drawn.find((d) => d.kind === 'moment');
  assert.deepEqual(moment.data.map((p) => p[1]), e.com.map((c) => c.weight_moment_line_kg));
  assert.ok(moment.data.every((p) => p[1] > 0));
});

test('hovering a position shows its limits', async () => {
  await page.$eval('#env-chart', (c) => c.scrollIntoView({ block: 'center' }));
  const box = await page.evaluate(() => {
    const c = window.htatEnvelope.chart;
    const x = c.scales.x.getPixelForValue(6);
    const r = c.canvas.getBoundingClientRect();
    return { x: r.left + x, y: r.top + (c.chartArea.top + c.chartArea.bottom) / 2 };
  });
  await page.mouse.move(box.x, box.y);
  await page.waitForFunction(() => /= 6 cm/.test(document.getElementById('env-point').textContent));
  const text = await page.textContent('#env-point');
  const e = (await api(htatd.url, `/api/v1/envelopes/${id}`)).json;
  assert.match(text, /4 people/);
  assert.match(text, /50 %: /);
  assert.match(text, /90 %: /);
  assert.match(text, new RegExp(`134 N·cm at ${e.com[1].weight_moment_line_kg.toFixed(2)} kg`));
});

test('Save PNG and Download CSV', async () => {
  const png = await download('#env-png');
  assert.equal(png.name, `htat-envelope-${id}.png`);
  assert.deepEqual([...png.bytes.subarray(0, 4)], [0x89, 0x50, 0x4e, 0x47]);
  const size = { width: png.bytes.readUInt32BE(16), height: png.bytes.readUInt32BE(20) };
  const canvas = await page.$eval('#env-chart', (c) => ({ width: c.width, height: c.height }));
  assert.deepEqual(size, canvas);
  const csv = await download('#env-csv');
  assert.equal(csv.name, `htat-envelope-${id}.csv`);
  const want = (await api(htatd.url, `/api/v1/envelopes/${id}/envelope.csv`)).text;
  assert.equal(csv.bytes.toString('utf8'), want);
  assert.equal(want.trim().split('\n').length, 1 + 2 * 2);
});

test('no console errors and nothing left the host', async () => {
  // the refused envelope's 400 is the one expected console error
  assert.deepEqual(page.htatErrors.filter((m) => !/status of 400/.test(m)), []);
  assert.deepEqual(page.htatForeign, []);
});
