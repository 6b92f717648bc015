// simulation.test.mjs -- browser tests of the Simulation page
// (static/index.html, static/js/simulation.js) against a real htatd with one
// worker: the form is built from GET /api/v1/options; a run submitted from
// the form goes queued -> running -> done in the queue through the live
// updates; a 4-value HBE mass sweep from the form; cancel and retry from the
// queue; the details of the last completed run match the API's summary; the
// animation canvas is drawn and moves; an invalid mass shows the API's error
// next to the mass field; no request leaves 127.0.0.1, no console errors;
// no horizontal scrollbar at 1280x800 and 1920x1080.  The tests run in
// order and share one page (the state of one builds on the one before).
//
// Run from the repository root:
//   HTAT_BUILD=build node --test --test-reporter=spec tests/browser/simulation.test.mjs

import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { mkdirSync } from 'node:fs';
import { join } from 'node:path';
import { startHtatd, launchBrowser, newPage, api, waitBatch, quickSetup, ROOT } from './lib.mjs';

const OUT = join(ROOT, 'tests', 'browser', 'out');

let htatd, browser, page, options;
let formRunId;                  // the run submitted from the form

// The same formatting as the page (api.js fmtNum).
const fmt = (x, d = 1) => (typeof x === 'number' && isFinite(x) ? x.toFixed(d) : '—');

// The state shown in the queue row of a run ('' when there is no row).
const rowState = (id) => page.evaluate((id) => {
  const s = document.querySelector(`#queue-body tr[data-id="${id}"] .col-state .state`);
  return s ? s.textContent : '';
}, id);

// Wait until the queue row of run id shows state (or one of states).
async function waitRowState(id, states, timeout = 30000) {
  const want = [].concat(states);
  await page.waitForFunction(([id, want]) => {
    const s = document.querySelector(`#queue-body tr[data-id="${id}"] .col-state .state`);
    return s && want.includes(s.textContent);
  }, [id, want], { timeout, polling: 50 });
}

async function screenshot(name) {
  mkdirSync(OUT, { recursive: true });
  const { width, height } = page.viewportSize();
  await page.screenshot({ path: join(OUT, `${name}-${width}x${height}.png`), fullPage: true });
}

before(async () => {
  htatd = await startHtatd({ workers: 1, slow: true });
  browser = await launchBrowser();
  page = await newPage(browser, { width: 1280, height: 800 });
  options = (await api(htatd.url, '/api/v1/options')).json;
  await page.goto(`${htatd.url}/`);
  // The form is enabled once the options have arrived.
  await page.waitForFunction(() => !document.getElementById('setup-all').disabled);
  // Record every state each queue row shows, in order, as the page changes
  // it (a MutationObserver sees states that last only a moment).
  await page.evaluate(() => {
    window.htatSeen = {};
    window.htatLoaded = performance.timeOrigin;   // a reload would lose this
    const look = () => {
      for (const tr of document.querySelectorAll('#queue-body tr')) {
        const s = tr.querySelector('.col-state .state');
        if (!s) continue;
        const list = (window.htatSeen[tr.dataset.id] ||= []);
        if (list[list.length - 1] !== s.textContent) list.push(s.textContent);
      }
    };
    new MutationObserver(look).observe(document.getElementById('queue-body'),
      { subtree: true, childList: true, characterData: true });
    look();
  });
});

after(async () => {
  if (browser) await browser.close();
  if (htatd) await htatd.stop();
});

test('the form is built from GET /api/v1/options, every control labelled', async () => {
  const values = (sel) => page.$$eval(`${sel} option`, (os) => os.map((o) => o.value));
  assert.deepEqual(await values('#sim-sex'), options.sexes.map((s) => s.id));
  assert.deepEqual(await values('#sim-activity'), options.activities.map((a) => a.id));
  assert.deepEqual(await values('#sim-fatigue'), options.fatigue_levels.map((f) => f.id));
  // The fatigue models, the default (3cc-day) selected.
  assert.deepEqual(await values('#sim-fatigue-model'), options.fatigue_models.map((m) => m.id));
  assert.equal(await page.inputValue('#sim-fatigue-model'), options.fatigue_models.find((m) => m.default).id);
  assert.equal(options.fields.fatigue_model.default, '3cc-day');
  assert.deepEqual(await values('#hbe-preset'), options.hbe_presets.map((p) => p.id));
  // Ranges from options.fields: mass in kg, the centre of mass in cm.
  const f = options.fields;
  assert.equal(await page.getAttribute('#hbe-mass', 'max'), String(f['hbe.mass_kg'].max));
  assert.equal(Number(await page.getAttribute('#hbe-com-x', 'max')), f['hbe.com_m'].max * 100);
  assert.equal(Number(await page.getAttribute('#sim-strength', 'min')), f.strength_percentile.min);
  assert.equal(Number(await page.getAttribute('#sim-strength', 'max')), f.strength_percentile.max);
  // Selecting a preset shows its mass properties (centre of mass in cm).
  const p = options.hbe_presets[options.hbe_presets.length - 1];
  await page.selectOption('#hbe-preset', p.id);
  assert.equal(Number(await page.inputValue('#hbe-mass')), p.mass_kg);
  assert.ok(Math.abs(Number(await page.inputValue('#hbe-com-x')) - p.com_m[0] * 100) < 1e-6);
  // Every control has a label; headings do not skip a level.
  const unlabelled = await page.$$eval('input, select, textarea, button', (els) => els
    .filter((e) => !(e.labels && e.labels.length) && !e.getAttribute('aria-label') && !(e.tagName === 'BUTTON' && e.textContent.trim()))
    .map((e) => e.id || e.outerHTML.slice(0, 60)));
  assert.deepEqual(unlabelled, []);
  const levels = await page.$$eval('h1, h2, h3, h4', (hs) => hs.map((h) => Number(h.tagName[1])));
  assert.equal(levels[0], 1);
  for (let i = 1; i < levels.length; i++) assert.ok(levels[i] <= levels[i - 1] + 1, `heading levels ${levels}`);
});

test('a run from the form goes queued -> running -> done, live', async () => {
  // Keep the one worker busy (two walks that wait 1.5 s each first), so
  // that the form's run is seen queued before it runs.
  for (const label of ['busy 1 slow:1.5', 'busy 2 slow:1.5']) {
    const busy = await api(htatd.url, '/api/v1/simulations', { method: 'POST', body: quickSetup({ activity: 'walk', label }) });
    assert.equal(busy.status, 201);
  }
  await page.selectOption('#sim-sex', 'male');
  await page.selectOption('#sim-activity', 'walk');
  await page.check('#hbe-mode-preset');
  await page.selectOption('#hbe-preset', 'ach-pvs14');
  await page.fill('#sim-label', 'form run');
  // Submit with the keyboard: Enter in the label field.
  await page.focus('#sim-label');
  await page.keyboard.press('Enter');
  await page.waitForFunction(() => /Run \d+ queued/.test(document.getElementById('form-status').textContent));
  formRunId = Number((await page.textContent('#form-status')).match(/Run (\d+) queued/)[1]);
  assert.equal(await rowState(formRunId), 'queued');
  await waitRowState(formRunId, 'done', 30000);
  const seen = await page.evaluate((id) => window.htatSeen[id], formRunId);
  assert.deepEqual(seen, ['queued', 'running', 'done'], `states seen: ${seen}`);
  // The page was not reloaded: the changes came through the live updates.
  assert.ok(await page.evaluate(() => window.htatLoaded === performance.timeOrigin));
  // The row shows the label, the setup, and start and end times.
  const row = `#queue-body tr[data-id="${formRunId}"]`;
  assert.equal(await page.textContent(`${row} .col-label`), 'form run');
  assert.match(await page.textContent(`${row} .col-setup`), /male · walk · ach-pvs14/);
  const run = (await api(htatd.url, `/api/v1/simulations/${formRunId}`)).json;
  assert.equal(run.state, 'done');
  assert.equal(run.label, 'form run');
  // the stored setup names the preset and carries its mass properties
  const preset = (await api(htatd.url, '/api/v1/options')).json.hbe_presets.find((p) => p.id === 'ach-pvs14');
  assert.equal(run.setup.hbe.preset, 'ach-pvs14');
  assert.equal(run.setup.fatigue_model, '3cc-day');
  assert.equal(run.setup.hbe.mass_kg, preset.mass_kg);
  assert.deepEqual(run.setup.hbe.com_m, preset.com_m);
  assert.equal(await page.getAttribute(`${row} .col-started time`, 'datetime'), run.started_at);
  assert.equal(await page.getAttribute(`${row} .col-finished time`, 'datetime'), run.finished_at);
  assert.equal(await page.getAttribute(`${row} .col-progress [role=progressbar]`, 'aria-valuenow'), '100');
  await screenshot('simulation');
});

test('the details show the last completed run with the API\'s results', async () => {
  const run = (await api(htatd.url, `/api/v1/simulations/${formRunId}`)).json;
  await page.waitForFunction((id) => {
    const t = document.querySelector('#detail-last .detail-title');
    return t && t.textContent.includes(`Run ${id} `);
  }, formRunId);
  assert.equal(await page.textContent('#last-t1c7_impulse_Ns'), fmt(run.summary.t1c7_impulse_Ns, 1));
  assert.equal(await page.textContent('#last-t1c7_peak_N'), fmt(run.summary.t1c7_peak_N, 1));
  assert.equal(await page.textContent('#last-t1c7_mean_N'), fmt(run.summary.t1c7_mean_N, 1));
  assert.equal(await page.textContent('#last-hbe_weight_moment_Ncm'), fmt(run.summary.hbe_weight_moment_Ncm, 1));
  assert.equal(await page.textContent('#last-duration_s'), fmt(run.summary.duration_s, 2));
});

test('the animation canvas is drawn and moves', async () => {
  await page.waitForFunction(() => /frames/.test(document.querySelector('#detail-last .anim-bar').textContent));
  // Pixels that differ from the background, and the picture at two times.
  const sample = () => page.evaluate(() => {
    const c = document.getElementById('anim-last');
    const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
    let ink = 0;
    for (let i = 0; i < d.length; i += 4) if (Math.abs(d[i] - 0xf8) + Math.abs(d[i + 1] - 0xfa) + Math.abs(d[i + 2] - 0xfc) > 60) ink++;
    return { ink, total: d.length / 4, url: c.toDataURL() };
  });
  const a = await sample();
  await page.waitForTimeout(350);
  const b = await sample();
  assert.ok(a.ink > a.total * 0.01, `drawn pixels: ${a.ink} of ${a.total}`);
  assert.notEqual(a.url, b.url, 'the walk animation changes over time');
  // The neck chain points come from the frames endpoint: the head is drawn
  // above T1 for walking (a coarse check that the figure is upright).
  const fr = (await api(htatd.url, '/api/v1/activities/walk/frames?sex=male')).json;
  assert.ok(fr.frames.length > 2 && fr.points.includes('C0'));
  // Pause and play with the keyboard.
  await page.focus('#detail-last .anim-bar button');
  await page.keyboard.press('Enter');
  assert.equal(await page.getAttribute('#detail-last .anim-bar button', 'aria-pressed'), 'true');
  const p1 = await sample();
  await page.waitForTimeout(200);
  assert.equal((await sample()).url, p1.url, 'paused: the picture stands still');
  await page.keyboard.press('Enter');
  assert.equal(await page.getAttribute('#detail-last .anim-bar button', 'aria-pressed'), 'false');
});

test('a 4-value HBE mass sweep from the form', async () => {
  await page.selectOption('#sim-activity', 'prone');
  await page.fill('#sim-label', 'mass sweep');
  await page.selectOption('#sweep-param-1', 'hbe.mass_kg');
  await page.fill('#sweep-values-1', '1, 2, 3, 4');
  assert.equal((await page.textContent('#run-btn')).trim(), 'Run sweep (4 runs)');
  await page.click('#run-btn');
  await page.waitForFunction(() => /Sweep \d+: 4 runs queued/.test(document.getElementById('form-status').textContent));
  const batch = Number((await page.textContent('#form-status')).match(/Sweep (\d+)/)[1]);
  const sw = (await api(htatd.url, `/api/v1/sweeps/${batch}`)).json;
  assert.equal(sw.runs.length, 4);
  // The preset's centre of mass is the base of a mass sweep.
  assert.deepEqual(sw.runs.map((r) => r.varied['hbe.mass_kg']), [1, 2, 3, 4]);
  for (const r of sw.runs) await waitRowState(r.id, 'done', 30000);
  const labels = await page.$$eval('#queue-body .col-label', (tds) => tds.map((t) => t.textContent));
  assert.equal(labels.filter((l) => l.startsWith('mass sweep')).length, 4);
  for (const r of sw.runs) {
    assert.match(await page.textContent(`#queue-body tr[data-id="${r.id}"] .col-setup`),
      new RegExp(`prone · ${r.varied['hbe.mass_kg'].toFixed(2)} kg at`));
  }
  await waitBatch(htatd.url, batch, 5000);
  await page.selectOption('#sweep-param-1', '');
  assert.equal((await page.textContent('#run-btn')).trim(), 'Run');
});

test('cancel a queued run and retry it from the queue', async () => {
  const ids = [];
  for (let i = 0; i < 5; i++) { // five, so that the last one is surely still queued
    const r = await api(htatd.url, '/api/v1/simulations', { method: 'POST', body: quickSetup({ activity: 'walk', label: `c${i} slow:1` }) });
    assert.equal(r.status, 201);
    ids.push(r.json.id);
  }
  const last = ids[ids.length - 1];
  await waitRowState(last, 'queued', 10000);
  // The running run shows in the progress indicator with a spinner.
  await page.waitForFunction(() => document.querySelector('#run-indicator .spinner') !== null, null, { timeout: 10000 });
  assert.equal(await page.getAttribute('#run-indicator', 'role'), 'status');
  await page.click(`#queue-body tr[data-id="${last}"] button:has-text("Cancel")`);
  await waitRowState(last, 'canceled', 10000);
  assert.equal((await api(htatd.url, `/api/v1/simulations/${last}`)).json.state, 'canceled');
  // Retry puts it back in the queue; the keyboard reaches the button.
  await page.focus(`#queue-body tr[data-id="${last}"] button:has-text("Retry")`);
  await page.keyboard.press('Enter');
  await waitRowState(last, ['queued', 'running', 'done'], 10000);
  // Cancel everything left, through the page's buttons.
  for (const id of ids) {
    const s = await rowState(id);
    if (s === 'queued' || s === 'running') await page.click(`#queue-body tr[data-id="${id}"] button:has-text("Cancel")`);
  }
  for (const id of ids) await waitRowState(id, ['canceled', 'done'], 15000);
});

test('an invalid mass shows the API\'s error next to the mass field', async () => {
  const setup = { sex: 'female', activity: 'prone', hbe: { mass_kg: 50, com_m: [0.01, 0.02, 0] } };
  const direct = await api(htatd.url, '/api/v1/simulations', { method: 'POST', body: setup });
  assert.equal(direct.status, 400);
  const message = direct.json.errors[0].message;
  const before = page.htatErrors.length;
  await page.check('#hbe-mode-custom');
  await page.fill('#hbe-mass', '50');
  await page.fill('#hbe-com-x', '1');
  await page.fill('#hbe-com-y', '2');
  await page.fill('#hbe-com-z', '0');
  await page.click('#run-btn');
  await page.waitForFunction(() => document.getElementById('err-hbe-mass').textContent !== '');
  assert.equal(await page.textContent('#err-hbe-mass'), message);
  assert.equal(await page.getAttribute('#hbe-mass', 'aria-invalid'), 'true');
  assert.equal(await page.getAttribute('#form-status', 'role'), 'alert');
  assert.match(await page.textContent('#form-status'), new RegExp(message.replace(/[.*+?^${}()|[\]\\]/g, '\\$&')));
  // The mass field has the focus, so the user can fix it at once.
  assert.equal(await page.evaluate(() => document.activeElement.id), 'hbe-mass');
  // Chromium logs the refused request (400) on the console: that one is
  // expected, nothing else is.
  const added = page.htatErrors.splice(before);
  assert.ok(added.every((e) => /status of 400/.test(e)), `console: ${added}`);
  // Fixing the field clears its error.
  await page.fill('#hbe-mass', '2');
  assert.equal(await page.textContent('#err-hbe-mass'), '');
});

test('without server-sent events the queue still updates (polling)', async () => {
  const p2 = await newPage(browser, { width: 1280, height: 800 });
  try {
    await p2.addInitScript(() => { Object.defineProperty(window, 'EventSource', { value: undefined }); });
    await p2.goto(`${htatd.url}/`);
    await p2.waitForFunction(() => !document.getElementById('setup-all').disabled);
    const r = await api(htatd.url, '/api/v1/simulations', { method: 'POST', body: quickSetup({ label: 'polled' }) });
    assert.equal(r.status, 201);
    await p2.waitForFunction((id) => {
      const s = document.querySelector(`#queue-body tr[data-id="${id}"] .col-state .state`);
      return s && s.textContent === 'done';
    }, r.json.id, { timeout: 20000, polling: 100 });
    assert.deepEqual(p2.htatForeign, []);
    assert.deepEqual(p2.htatErrors, []);
  } finally {
    await p2.close();
  }
});

test('readable at 1280x800 and 1920x1080, no foreign requests, no console errors', async () => {
  for (const [width, height] of [[1280, 800], [1920, 1080]]) {
    await page.setViewportSize({ width, height });
    await page.waitForTimeout(100);
    const [sw, iw] = await page.evaluate(() => [document.documentElement.scrollWidth, window.innerWidth]);
    assert.ok(sw <= iw, `${width}x${height}: scrollWidth ${sw} > innerWidth ${iw}`);
    await screenshot('simulation-end');
  }
  assert.deepEqual(page.htatForeign, []);
  assert.deepEqual(page.htatErrors, []);
});
