// analysis.test.mjs -- browser tests of the Analysis page (static/analysis.html)
// against a real htatd: a 4-value mass sweep and a set of the four fatigue
// levels are simulated through the API, loaded on the page by batch id and
// plotted; the charts' data (window.htatPlots) are compared with the API's
// summaries; colours, labels, scales, PNG, "save all", XLSX and CSV exports,
// removing plots and runs, the keyboard-only Add Plot workflow and the
// layout at 1280x800 and 1920x1080 are checked.  The tests run in order and
// share one page.

import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { spawnSync } from 'node:child_process';
import { mkdirSync, readFileSync, existsSync } from 'node:fs';
import { join } from 'node:path';
import { startHtatd, launchBrowser, newPage, api, waitBatch, ROOT } from './lib.mjs';

const OUT = join(ROOT, 'tests', 'browser', 'out');
const XLSX_READ = join(ROOT, 'tests', 'api', 'xlsx_read.py');
const FATIGUE = ['none', 'mild', 'moderate', 'severe'];

let htatd, browser, page;
let massBatch, fatigueBatch;   // {batch_id, ids}
const runs = new Map();        // id -> run from the API

// The plots as plain data, read through the page.
const plots = () => page.evaluate(() => window.htatPlots.map((p) => ({
  n: p.n,
  spec: p.spec,
  type: p.chart.config.type,
  title: p.chart.options.plugins.title.text,
  xTitle: p.chart.options.scales.x.title.text,
  yTitle: p.chart.options.scales.y.title.text,
  yType: p.chart.scales.y.type,
  yMin: p.chart.scales.y.min,
  labels: p.chart.data.labels || null,
  canvas: { width: p.canvas.width, height: p.canvas.height },
  datasets: p.chart.data.datasets.map((d) => ({
    label: d.label, borderColor: d.borderColor, backgroundColor: d.backgroundColor,
    data: d.data.map((q) => ({ x: q.x, y: q.y, runId: q.runId, runIds: q.runIds })),
  })),
})));

// Go through the Add Plot dialog with the mouse.
async function addPlot({ type, x, y, runIds, group = 'none' }) {
  await page.click('#add-plot');
  await page.check(`input[name="plot-type"][value="${type}"]`);
  await page.click('#step-next');
  await page.selectOption('#plot-x', x);
  await page.waitForSelector(`#plot-y option[value="${y}"]`, { state: 'attached' });
  await page.selectOption('#plot-y', y);
  await page.click('#step-next');
  for (const box of await page.$$('#plot-runs input[type="checkbox"]')) {
    const id = Number(await box.getAttribute('value'));
    if (runIds.includes(id)) await box.check(); else await box.uncheck();
  }
  await page.selectOption('#plot-group', group);
  const count = (await plots()).length;
  await page.click('#step-next');
  await page.waitForFunction((n) => window.htatPlots.length === n + 1, count);
  return (await plots())[count];
}

// Click something that downloads; resolves to {name, path, bytes}.
async function download(selector, dir) {
  const [d] = await Promise.all([page.waitForEvent('download'), page.click(selector)]);
  const path = join(dir, d.suggestedFilename());
  await d.saveAs(path);
  return { name: d.suggestedFilename(), path, bytes: readFileSync(path) };
}

// Width and height of a PNG from its IHDR chunk (after the 8-byte signature).
function pngSize(buf) {
  assert.deepEqual([...buf.subarray(0, 8)], [0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a], 'PNG signature');
  assert.equal(buf.subarray(12, 16).toString('latin1'), 'IHDR');
  return { width: buf.readUInt32BE(16), height: buf.readUInt32BE(20) };
}

// The RFC 4180 CSV of the export (no quoted newlines in these files).
function parseCsv(text) {
  const rows = text.trim().split(/\r?\n/).map((line) => {
    const out = [];
    let cur = '', q = false;
    for (let i = 0; i < line.length; i++) {
      const c = line[i];
      if (q) {
        if (c === '"' && line[i + 1] === '"') { cur += '"'; i++; } else if (c === '"') q = false; else cur += c;
      } else if (c === '"') q = true;
      else if (c === ',') { out.push(cur); cur = ''; } else cur += c;
    }
    out.push(cur);
    return out;
  });
  const head = rows.shift();
  return rows.map((r) => Object.fromEntries(head.map((h, i) => [h, r[i]])));
}

async function noHorizontalScroll(width, height, name) {
  await page.setViewportSize({ width, height });
  await page.waitForTimeout(150);   // let Chart.js resize
  const m = await page.evaluate(() => ({
    scroll: document.documentElement.scrollWidth, client: document.documentElement.clientWidth,
  }));
  assert.ok(m.scroll <= m.client, `horizontal scrollbar at ${width}x${height}: ${m.scroll} > ${m.client}`);
  await page.screenshot({ path: join(OUT, `${name}-${width}x${height}.png`), fullPage: true });
}

before(async () => {
  mkdirSync(OUT, { recursive: true });
  htatd = await startHtatd({ workers: 2 });
  const base = { sex: 'female', activity: 'walk', hbe: { mass_kg: 1, com_m: [0.03, 0.02, 0] } };
  const r1 = await api(htatd.url, '/api/v1/sweeps', { method: 'POST', body: { base, vary: { 'hbe.mass_kg': [1, 2, 3, 4] } } });
  assert.equal(r1.status, 201, r1.text);
  massBatch = r1.json;
  // The fatigue set, submitted out of order: the page must sort it.
  const order = ['severe', 'none', 'moderate', 'mild'];
  const r2 = await api(htatd.url, '/api/v1/simulations', { method: 'POST', body: {
    simulations: order.map((f) => ({ ...base, hbe: { mass_kg: 2, com_m: [0.03, 0.02, 0] }, fatigue: f, label: `2 kg ${f}` })),
  } });
  assert.equal(r2.status, 201, r2.text);
  fatigueBatch = r2.json;
  browser = await launchBrowser();
  page = await newPage(browser, { width: 1280, height: 800 });
  if (!existsSync(join(ROOT, 'static', 'css', 'htat.css'))) {
    // The shared stylesheet is another part's file; without it the page
    // still works, so its 404 must not count as this page's error.
    await page.route('**/css/htat.css', (route) => route.fulfill({ status: 200, contentType: 'text/css', body: '' }));
  }
  for (const b of [massBatch, fatigueBatch]) {
    const s = await waitBatch(htatd.url, b.batch_id);
    assert.equal(s.counts.done, 4, JSON.stringify(s.counts));
  }
  const list = await api(htatd.url, `/api/v1/simulations?state=done&limit=100`);
  for (const run of list.json.simulations) runs.set(run.id, run);
});

after(async () => {
  if (browser) await browser.close();
  if (htatd) await htatd.stop();
});

test('loads both batches by id into Active Simulations', async () => {
  await page.goto(`${htatd.url}/analysis.html`);
  await page.waitForSelector('body[data-ready="true"]');
  for (const b of [massBatch, fatigueBatch]) {
    await page.fill('#batch-id', String(b.batch_id));
    await page.click('#load-batch button[type="submit"]');
    await page.waitForFunction((ids) => ids.every((id) => document.querySelector(`#active-table tbody tr[data-id="${id}"]`)), b.ids);
  }
  const rows = await page.$$eval('#active-table tbody tr', (trs) => trs.map((tr) => Number(tr.dataset.id)));
  assert.deepEqual(rows, [...massBatch.ids, ...fatigueBatch.ids]);
  assert.match(await page.textContent('#load-status'), /4 done runs added/);
  // Loading the same batch again adds nothing.
  await page.fill('#batch-id', String(massBatch.batch_id));
  await page.click('#load-batch button[type="submit"]');
  await page.waitForFunction(() => /0 done runs added/.test(document.querySelector('#load-status').textContent));
  assert.equal((await page.$$('#active-table tbody tr')).length, 8);
});

test('scatter plot of impulse against HBE mass shows the API summaries', async () => {
  const p = await addPlot({ type: 'scatter', x: 'hbe.mass_kg', y: 't1c7_impulse_Ns', runIds: massBatch.ids });
  assert.equal(p.type, 'scatter');
  assert.equal(p.datasets.length, 1);
  const pts = p.datasets[0].data;
  assert.equal(pts.length, 4);
  for (const q of pts) {
    const run = runs.get(q.runId);
    assert.equal(q.x, run.setup.hbe.mass_kg);
    assert.equal(q.y, run.summary.t1c7_impulse_Ns);
  }
  assert.deepEqual(pts.map((q) => q.x), [1, 2, 3, 4]);
  for (let i = 1; i < 4; i++) assert.ok(pts[i].y > pts[i - 1].y, 'walking impulse rises with mass');
  assert.equal(p.title, 'T1–C7 impulse against HBE mass');
  assert.match(p.xTitle, /HBE mass \(kg\)/);
  assert.match(p.yTitle, /impulse \(N·s\)/);
});

test('bar chart of impulse by fatigue level: four bars in the options order', async () => {
  const p = await addPlot({ type: 'bar', x: 'fatigue', y: 't1c7_impulse_Ns', runIds: fatigueBatch.ids });
  assert.equal(p.type, 'bar');
  assert.deepEqual(p.labels, FATIGUE);
  assert.equal(p.datasets.length, 1);
  const bars = p.datasets[0].data;
  assert.deepEqual(bars.map((b) => b.x), FATIGUE);
  for (const b of bars) {
    assert.equal(b.runIds.length, 1);
    const run = runs.get(b.runIds[0]);
    assert.equal(run.setup.fatigue, b.x);
    assert.equal(b.y, run.summary.t1c7_impulse_Ns);
  }
  assert.equal(p.title, 'T1–C7 impulse by fatigue level');
  await page.screenshot({ path: join(OUT, 'analysis-plots.png'), fullPage: true });
});

test('grouping gives one dataset per group in the options order', async () => {
  const all = [...massBatch.ids, ...fatigueBatch.ids];
  const p = await addPlot({ type: 'line', x: 'hbe.mass_kg', y: 't1c7_peak_N', runIds: all, group: 'fatigue' });
  assert.deepEqual(p.datasets.map((d) => d.label), FATIGUE.map((f) => `Fatigue level: ${f}`));
  assert.equal(p.datasets[0].data.length, 5);   // 4 masses + the 2 kg fatigue-none run
  for (const d of p.datasets) {
    for (const q of d.data) assert.equal(q.y, runs.get(q.runId).summary.t1c7_peak_N);
  }
  await page.click(`#plot-${p.n} .remove-plot`);
  await page.waitForFunction((n) => !document.getElementById(`plot-${n}`), p.n);
});

test('time series: the T1–C7 resultant force of a run peaks at its summary peak', async () => {
  const id = massBatch.ids[3];
  const p = await addPlot({ type: 'line', x: 'time', y: 'derived:t1c7_resultant', runIds: [id] });
  const run = runs.get(id);
  const ys = p.datasets[0].data.map((q) => q.y);
  assert.equal(ys.length, run.summary.frames);
  const peak = Math.max(...ys);
  assert.ok(Math.abs(peak - run.summary.t1c7_peak_N) < 1e-6 * run.summary.t1c7_peak_N, `${peak} vs ${run.summary.t1c7_peak_N}`);
  const mean = ys.reduce((a, b) => a + b, 0) / ys.length;
  assert.ok(Math.abs(mean - run.summary.t1c7_mean_N) < 1e-3 * run.summary.t1c7_mean_N, `${mean} vs ${run.summary.t1c7_mean_N}`);
  await page.click(`#plot-${p.n} .remove-plot`);
  await page.waitForFunction((n) => !document.getElementById(`plot-${n}`), p.n);
});

test('colour, title, axis label, limits and log scale update the chart', async () => {
  const [p] = await plots();
  await page.fill(`#plot-${p.n}-colour-0`, '#ff0000');
  await page.fill(`#plot-${p.n} [data-control="title"]`, 'Neck load against mass');
  await page.fill(`#plot-${p.n} [data-control="y-label"]`, 'Impulse [N s]');
  await page.selectOption(`#plot-${p.n} [data-control="y-scale"]`, 'logarithmic');
  await page.fill(`#plot-${p.n} [data-control="y-min"]`, '100');
  const q = (await plots())[0];
  assert.equal(q.datasets[0].borderColor, '#ff0000');
  assert.equal(q.datasets[0].backgroundColor, '#ff0000');
  assert.equal(q.title, 'Neck load against mass');
  assert.equal(q.yTitle, 'Impulse [N s]');
  assert.equal(q.yType, 'logarithmic');
  assert.equal(q.yMin, 100);
  assert.match(await page.textContent(`#plot-${p.n}-heading`), /Neck load against mass/);
  // The chart was redrawn in red: some pixel of the canvas is pure-ish red.
  const red = await page.evaluate((n) => {
    const c = document.querySelector(`#plot-${n} canvas`);
    const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
    for (let i = 0; i < d.length; i += 4) if (d[i] > 240 && d[i + 1] < 20 && d[i + 2] < 20) return true;
    return false;
  }, p.n);
  assert.ok(red, 'the canvas shows the new colour');
});

test('exports a plot\'s runs to XLSX and CSV through the API', async (t) => {
  const [, bar] = await plots();
  const ids = bar.datasets[0].data.flatMap((b) => b.runIds);
  const x = await download(`#plot-${bar.n} .export-xlsx`, htatd.dir);
  assert.equal(x.name, `plot-${bar.n}.xlsx`);
  assert.equal(x.bytes.subarray(0, 2).toString('latin1'), 'PK', 'an XLSX is a zip file');
  const py = spawnSync('/usr/bin/python3', [XLSX_READ, x.path, '20'], { encoding: 'utf8' });
  if (py.status === 2 || py.error) {
    t.diagnostic(`XLSX read-back skipped: ${py.error ? py.error.message : py.stderr.trim()}`);
  } else {
    assert.equal(py.status, 0, py.stderr);
    const book = JSON.parse(py.stdout);
    assert.equal(book.sheets[0], 'Summary');
    const sheet = book.sheet.Summary;
    assert.equal(sheet.rows, 1 + ids.length);
    const head = sheet.cells[0].map((c) => c[1]);
    const col = (name) => head.indexOf(name);
    const got = sheet.cells.slice(1).map((r) => ({ id: r[col('id')][1], fatigue: r[col('fatigue')][1],
      impulse: r[col('t1c7_impulse_Ns')][1] }));
    assert.deepEqual(got.map((g) => g.id).sort((a, b) => a - b), ids.slice().sort((a, b) => a - b));
    for (const g of got) {
      assert.equal(g.fatigue, runs.get(g.id).setup.fatigue);
      assert.ok(Math.abs(g.impulse - runs.get(g.id).summary.t1c7_impulse_Ns) < 1e-6);
    }
    assert.equal(book.sheets.length, 1 + ids.length, 'a series sheet per run');
  }
  const c = await download(`#plot-${bar.n} .export-csv`, htatd.dir);
  assert.equal(c.name, `plot-${bar.n}.csv`);
  const rows = parseCsv(c.bytes.toString('utf8'));
  assert.deepEqual(rows.map((r) => Number(r.id)).sort((a, b) => a - b), ids.slice().sort((a, b) => a - b));
  for (const r of rows) assert.equal(Number(r.t1c7_impulse_Ns), runs.get(Number(r.id)).summary.t1c7_impulse_Ns);
});

test('saves a plot as PNG the size of its canvas', async () => {
  const [p] = await plots();
  const d = await download(`#plot-${p.n} .save-png`, htatd.dir);
  assert.equal(d.name, `plot-${p.n}.png`);
  const size = pngSize(d.bytes);
  assert.deepEqual(size, p.canvas);
  assert.ok(size.width > 300 && size.height > 200, JSON.stringify(size));
});

test('saves all plots: into a picked folder, or one download per plot', async () => {
  // With the File System Access API (a stand-in folder that records writes).
  await page.evaluate(() => {
    window.htatWritten = [];
    window.showDirectoryPicker = async () => ({
      name: 'picked',
      async getFileHandle(name, opts) {
        return { async createWritable() {
          const chunks = [];
          return { async write(b) { chunks.push(b); }, async close() {
            const buf = new Uint8Array(await new Blob(chunks).arrayBuffer());
            window.htatWritten.push({ name, create: opts.create, sig: Array.from(buf.subarray(1, 4)), size: buf.length });
          } };
        } };
      },
    });
  });
  await page.click('#save-all');
  await page.waitForFunction(() => window.htatWritten.length === window.htatPlots.length);
  const written = await page.evaluate(() => window.htatWritten);
  const ns = (await plots()).map((p) => p.n);
  assert.deepEqual(written.map((w) => w.name), ns.map((n) => `plot-${n}.png`));
  for (const w of written) assert.deepEqual(w.sig, [0x50, 0x4e, 0x47]);
  assert.match(await page.textContent('#plots-status'), /Saved 2 plots into the folder picked/);

  // Without it: downloads.
  await page.evaluate(() => { window.showDirectoryPicker = undefined; });
  const names = [];
  const onDownload = (d) => names.push(d.suggestedFilename());
  page.on('download', onDownload);
  await page.click('#save-all');
  await page.waitForFunction(() => /downloaded/.test(document.querySelector('#plots-status').textContent));
  for (let i = 0; i < 40 && names.length < ns.length; i++) await page.waitForTimeout(50);
  page.off('download', onDownload);
  assert.deepEqual(names.sort(), ns.map((n) => `plot-${n}.png`).sort());
});

test('the page fits 1280x800 and 1920x1080 without a horizontal scrollbar', async () => {
  await noHorizontalScroll(1920, 1080, 'analysis');
  await noHorizontalScroll(1280, 800, 'analysis');
});

test('removes a plot and a run (the run leaves the plots too)', async () => {
  const [scatter, bar] = await plots();
  await page.click(`#plot-${bar.n} .remove-plot`);
  await page.waitForFunction((n) => !document.getElementById(`plot-${n}`), bar.n);
  assert.equal((await plots()).length, 1);
  const gone = massBatch.ids[0];
  await page.click(`#active-table tbody tr[data-id="${gone}"] .remove-run`);
  await page.waitForFunction((id) => !document.querySelector(`#active-table tbody tr[data-id="${id}"]`), gone);
  assert.equal((await page.$$('#active-table tbody tr')).length, 7);
  await page.waitForFunction(() => window.htatPlots[0].chart.data.datasets[0].data.length === 3);
  const [p] = await plots();
  assert.equal(p.n, scatter.n);
  assert.deepEqual(p.datasets[0].data.map((q) => q.runId), massBatch.ids.slice(1));
  assert.equal(p.datasets[0].borderColor, '#ff0000', 'the edited colour survives the refresh');
});

test('the Add Plot workflow can be done with the keyboard alone', async () => {
  const before = (await plots()).length;
  await page.evaluate(() => document.activeElement && document.activeElement.blur());
  // Tab to "Add plot…".
  let ok = false;
  for (let i = 0; i < 80 && !ok; i++) {
    await page.keyboard.press('Tab');
    ok = await page.evaluate(() => document.activeElement && document.activeElement.id === 'add-plot');
  }
  assert.ok(ok, 'Tab reaches the Add plot button');
  await page.keyboard.press('Enter');
  await page.waitForSelector('#add-plot-dialog[open]');
  // Step 1: the checked type (the last one used) has the focus; the arrow
  // keys move through line, bar and scatter.
  const checked = () => page.evaluate(() => document.querySelector('input[name="plot-type"]:checked').value);
  assert.equal(await page.evaluate(() => document.activeElement.value), await checked());
  for (let i = 0; i < 3 && (await checked()) !== 'bar'; i++) await page.keyboard.press('ArrowRight');
  assert.equal(await checked(), 'bar');
  assert.equal(await page.evaluate(() => document.activeElement.value), 'bar');
  const tabTo = async (id) => {
    for (let i = 0; i < 40; i++) {
      if (await page.evaluate((x) => document.activeElement.id === x, id)) return;
      await page.keyboard.press('Tab');
    }
    assert.fail(`Tab did not reach #${id}`);
  };
  await tabTo('step-next');
  await page.keyboard.press('Enter');
  // Step 2: x = fatigue level (arrow keys on the select), y = peak force.
  await page.waitForFunction(() => !document.querySelector('fieldset[data-step="2"]').hidden);
  // Arrow keys on the focused (closed) select until it shows value.
  const arrowTo = async (value) => {
    const [from, to] = await page.evaluate((v) => {
      const sel = document.activeElement;
      return [sel.selectedIndex, [...sel.options].findIndex((o) => o.value === v)];
    }, value);
    assert.ok(to >= 0, `no option ${value}`);
    for (let i = 0; i < Math.abs(to - from); i++) await page.keyboard.press(to > from ? 'ArrowDown' : 'ArrowUp');
  };
  assert.equal(await page.evaluate(() => document.activeElement.id), 'plot-x');
  await arrowTo('fatigue');
  assert.equal(await page.inputValue('#plot-x'), 'fatigue');
  await page.keyboard.press('Tab');
  assert.equal(await page.evaluate(() => document.activeElement.id), 'plot-y');
  await arrowTo('t1c7_peak_N');
  assert.equal(await page.inputValue('#plot-y'), 't1c7_peak_N');
  await tabTo('step-next');
  await page.keyboard.press('Enter');
  // Step 3: untick the mass-sweep runs with Space, keep the fatigue set.
  await page.waitForFunction(() => !document.querySelector('fieldset[data-step="3"]').hidden);
  for (const id of massBatch.ids.slice(1)) {
    await tabTo(`pick-run-${id}`);
    await page.keyboard.press('Space');
    assert.equal(await page.isChecked(`#pick-run-${id}`), false);
  }
  await tabTo('step-next');
  await page.keyboard.press('Enter');
  await page.waitForFunction((n) => window.htatPlots.length === n + 1, before);
  assert.equal(await page.evaluate(() => document.querySelector('#add-plot-dialog').open), false);
  const p = (await plots())[before];
  assert.equal(p.type, 'bar');
  assert.deepEqual(p.labels, FATIGUE);
  assert.deepEqual(p.datasets[0].data.map((b) => b.y),
    FATIGUE.map((f) => [...runs.values()].find((r) => fatigueBatch.ids.includes(r.id) && r.setup.fatigue === f).summary.t1c7_peak_N));
  // The new plot has the focus; its controls are reachable with Tab.
  assert.equal(await page.evaluate(() => document.activeElement.id), `plot-${p.n}`);
  await page.keyboard.press('Tab');
  assert.equal(await page.evaluate(() => document.activeElement.dataset.control), 'title');
});

test('loads runs one by one by id and the recent done runs; "Remove all" empties the table', async () => {
  await page.click('#remove-all');
  await page.waitForFunction(() => document.querySelectorAll('#active-table tbody tr').length === 0);
  assert.ok(await page.isVisible('#active-empty'));
  // Plots lose their runs but stay, with a note.
  await page.waitForFunction(() => window.htatPlots.every((p) => p.chart.data.datasets.length === 0));
  const [a, b] = massBatch.ids;
  await page.fill('#run-ids', `${a}-${b}, 9999`);
  await page.press('#run-ids', 'Enter');
  await page.waitForFunction(() => /Not found: 9999/.test(document.querySelector('#load-status').textContent));
  assert.deepEqual(await page.$$eval('#active-table tbody tr', (t) => t.map((r) => Number(r.dataset.id))), [a, b]);
  await page.click('#load-recent');
  await page.waitForFunction(() => document.querySelectorAll('#active-table tbody tr').length === 8);
  assert.match(await page.textContent('#load-status'), /6 of the 8 most recent done runs added/);
  // analysis.html?batch=B loads a batch at once.
  await page.goto(`${htatd.url}/analysis.html?batch=${fatigueBatch.batch_id}`);
  await page.waitForSelector('body[data-ready="true"]');
  assert.deepEqual(await page.$$eval('#active-table tbody tr', (t) => t.map((r) => Number(r.dataset.id))), fatigueBatch.ids);
});

test('no console errors and no request left 127.0.0.1', async () => {
  assert.deepEqual(page.htatErrors, []);
  assert.deepEqual(page.htatForeign, []);
});
