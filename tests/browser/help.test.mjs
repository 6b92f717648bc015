// help.test.mjs -- browser tests of the Help page (static/help.html) against
// a real htatd: every field of GET /api/v1/options appears with its unit and
// range, every HBE preset (with its mass) and fatigue level (with its
// strength fraction) appears, every column of a mission's timeline, the
// limitations and the curl examples are
// there, no request leaves 127.0.0.1, no console errors, and the page fits
// 1280x800 and 1920x1080 without a horizontal scrollbar.

import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { mkdirSync, existsSync } from 'node:fs';
import { join } from 'node:path';
import { startHtatd, launchBrowser, newPage, api, ROOT } from './lib.mjs';

const OUT = join(ROOT, 'tests', 'browser', 'out');
let htatd, browser, page, options;

const text = (sel) => page.$eval(sel, (el) => el.textContent.replace(/\s+/g, ' ').trim());

before(async () => {
  mkdirSync(OUT, { recursive: true });
  htatd = await startHtatd({ workers: 2 });
  options = (await api(htatd.url, '/api/v1/options')).json;
  browser = await launchBrowser();
  page = await newPage(browser, { width: 1280, height: 800 });
  if (!existsSync(join(ROOT, 'static', 'css', 'htat.css'))) {
    // The shared stylesheet is another part's file: its absence is not this page's error.
    await page.route('**/css/htat.css', (route) => route.fulfill({ status: 200, contentType: 'text/css', body: '' }));
  }
  await page.goto(`${htatd.url}/help.html`);
  await page.waitForSelector('body[data-ready="true"]');
});

after(async () => {
  if (browser) await browser.close();
  if (htatd) await htatd.stop();
});

test('every setting of /api/v1/options appears with its unit, range and meaning', async () => {
  const names = Object.keys(options.fields);
  assert.ok(names.length >= 8, names.join(','));
  // The table read in one go: per row its field, text, unit and range cells.
  const rows = await page.$$eval('#fields-table tbody tr', (trs) => trs.map((tr) => {
    const t = (el) => (el ? el.textContent.replace(/\s+/g, ' ').trim() : null);
    return { field: tr.dataset.field, text: t(tr), unit: t(tr.querySelector('td[data-cell="unit"]')),
      range: t(tr.querySelector('td[data-cell="range"]')) };
  }));
  assert.deepEqual(rows.map((r) => r.field), names);
  for (const [i, [name, f]] of Object.entries(options.fields).entries()) {
    const { text: row, unit, range } = rows[i];
    assert.ok(row.includes(name), name);
    if (f.unit) assert.equal(unit, f.unit, `${name}: unit`);
    else assert.equal(unit, '—', `${name}: no unit`);
    if (f.min !== undefined) assert.ok(range.includes(String(f.min)), `${name}: min ${f.min} in "${range}"`);
    if (f.max !== undefined) assert.ok(range.includes(String(f.max)), `${name}: max ${f.max} in "${range}"`);
    for (const v of f.values || []) assert.ok(range.includes(v), `${name}: value ${v} in "${range}"`);
    if (f.max_length !== undefined) assert.ok(range.includes(String(f.max_length)), `${name}: max_length`);
    if (f.description) assert.ok(row.includes(f.description.replace(/\s+/g, ' ')), `${name}: description`);
  }
});

test('every HBE preset with its mass and source, every fatigue level with its strength fraction', async () => {
  for (const p of options.hbe_presets) {
    const sel = `#presets-table tr[data-preset="${p.id}"]`;
    assert.equal(await text(`${sel} td[data-cell="mass"]`), String(p.mass_kg), p.id);
    const row = await text(sel);
    assert.ok(row.includes(p.label), p.id);
    assert.ok(row.includes(p.source.replace(/\s+/g, ' ')), `${p.id}: source`);
  }
  const levels = await page.$$eval('#fatigue-table tbody tr', (trs) => trs.map((tr) => tr.dataset.level));
  assert.deepEqual(levels, options.fatigue_levels.map((f) => f.id));
  for (const f of options.fatigue_levels) {
    assert.equal(await text(`#fatigue-table tr[data-level="${f.id}"] td[data-cell="fraction"]`), String(f.strength_fraction));
  }
  for (const s of options.sexes) assert.ok((await text(`#sexes-table tr[data-sex="${s.id}"]`)).includes(String(s.stature_m)));
  // the prose's subject figures are the options' (method and limitations)
  const fig = (v, k) => Number((v * k).toFixed(1));
  const statures = `${options.sexes.map((s) => fig(s.stature_m, 1000)).join(' and ')} mm`;
  const masses = `${options.sexes.map((s) => fig(s.body_mass_kg, 1)).join(' and ')} kg`;
  for (const t of await page.$$eval('.sex-statures', (els) => els.map((e) => e.textContent))) assert.equal(t, statures);
  for (const t of await page.$$eval('.sex-masses', (els) => els.map((e) => e.textContent))) assert.equal(t, masses);
  assert.equal(await page.$$eval('.sex-statures, .sex-masses', (els) => els.length), 4);
  const male = options.sexes.find((s) => s.id === 'male');
  assert.equal(await text('.male-mass'), `${fig(male.body_mass_kg, 1)} kg`);
  for (const a of options.activities) assert.ok((await text('#activities-list')).includes(a.id));
  // the results list: every metric of the options, with its label, unit and description
  const names = await page.$$eval('#results-list dt[data-metric]', (dts) => dts.map((d) => d.dataset.metric));
  assert.deepEqual(names, options.metrics.map((m) => m.name));
  for (const m of options.metrics) {
    assert.ok((await text(`#results-list dt[data-metric="${m.name}"]`)).includes(m.label), m.name);
    assert.equal(await text(`#results-list dd[data-metric="${m.name}"]`), m.description);
  }
  assert.equal(await text('#tracking-threshold'), `${options.thresholds.tracking_rms_max_deg}°`);
  // every threshold htatd serves is shown, in the Results list and the limitations alike
  const pct = (v) => `${Number((v * 100).toFixed(3))} %`;
  for (const [key, name] of [['reserve_fraction_max', 'reserve'], ['passive_fraction_max', 'passive'],
    ['effort_mean_max', 'effort']]) {
    assert.equal(await text(`#${name}-threshold`), pct(options.thresholds[key]), key);
    assert.equal(await text(`#limitations-list .${name}-threshold`), pct(options.thresholds[key]), key);
  }
  const lim = await text('#limitations-list');
  assert.doesNotMatch(lim, /0\.29|50th-percentile geometry only/);
});

test('every column of a mission\'s timeline with its meaning and unit', async () => {
  assert.ok(options.timeline && options.timeline.length > 3, 'the options list the timeline columns');
  const rows = await page.$$eval('#timeline-table tbody tr', (trs) => trs.map((tr) =>
    [tr.dataset.column, ...[...tr.children].map((c) => c.textContent)]));
  assert.deepEqual(rows, options.timeline.map((c) => [c.name, c.name, c.label, c.unit || '—']));
});

test('the method, the limitations and the curl examples are there', async () => {
  const method = await text('#method');
  for (const w of ['computed muscle control', 'three-compartment', 'T1–C7 impulse', 'Newton–Euler']) {
    assert.ok(method.toLowerCase().includes(w.toLowerCase()), `method mentions ${w}`);
  }
  const lim = await text('#limitations-list');
  assert.match(lim, /movement pattern does not change with the HBE or with fatigue/);
  assert.match(lim, /differ in stature, body mass, strength and gait speed/);
  assert.match(lim, /no direct mapping to injury risk/);
  assert.match(lim, /impulse falls with fatigue/);
  const curl = await text('#curl-examples');
  assert.ok(curl.startsWith(`U=${htatd.url}`), curl.slice(0, 60));
  for (const p of ['/api/v1/simulations', '/api/v1/sweeps', 'export.xlsx', 'series.sto']) assert.ok(curl.includes(p), p);
});

test('the page fits 1280x800 and 1920x1080 without a horizontal scrollbar', async () => {
  for (const [width, height] of [[1920, 1080], [1280, 800]]) {
    await page.setViewportSize({ width, height });
    const m = await page.evaluate(() => ({ s: document.documentElement.scrollWidth, c: document.documentElement.clientWidth }));
    assert.ok(m.s <= m.c, `horizontal scrollbar at ${width}x${height}: ${m.s} > ${m.c}`);
    await page.screenshot({ path: join(OUT, `help-${width}x${height}.png`), fullPage: true });
  }
});

test('the contents links work from the keyboard', async () => {
  await page.focus('.help-toc a[href="#limitations"]');
  await page.keyboard.press('Enter');
  await page.waitForFunction(() => location.hash === '#limitations');
});

test('no console errors and no request left 127.0.0.1', async () => {
  assert.deepEqual(page.htatErrors, []);
  assert.deepEqual(page.htatForeign, []);
});
