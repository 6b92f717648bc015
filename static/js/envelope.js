// envelope.js -- the Envelope page: builds the request of POST
// /api/v1/envelopes from the form (positions and the other coordinates in
// cm, coverages in %; the activities, fatigue levels and limit metrics from
// GET /api/v1/options, the default metric the first key single-activity
// metric of group "effort", so the page spells no metric name), shows a
// refusal at the field it names, follows GET /api/v1/envelopes/{id} until
// the envelope is done and draws it with Chart.js: per coverage the
// boundary (mass_kg against the position) and its 95 % interval shaded
// (ci_low_kg to ci_high_kg, the open ends at the searched range's ends),
// and the 134 N·cm line (weight_moment_line_kg).  A hovered position shows
// its limits; Save PNG and Download CSV (…/envelope.csv).  The page
// computes nothing of the envelope: every number drawn is the API's.
// Exposes window.htatEnvelope = {chart, envelope} for the browser tests.

import * as api from './api.js';
import { $, el, whiteBackground } from './dom.js';

const PALETTE = ['#1f5fa8', '#c2571a', '#2e7d32', '#7b1fa2', '#b00020', '#00838f', '#5d4037', '#455a64', '#ad1457'];
const out = { chart: null, envelope: null };
window.htatEnvelope = out;

const status = (text, kind) => {
  const n = $('env-status');
  n.textContent = text;
  n.className = `status-line${kind ? ` is-${kind}` : ''}`;
};
const numbers = (text) => text.split(/[,;\s]+/).filter((t) => t !== '').map(Number);
const cm = (x) => Math.round(x * 1e4) / 100;
const fmtKg = (x) => (typeof x === 'number' ? `${x.toFixed(2)} kg` : '—');

function fill(select, items, chosen) {
  select.replaceChildren(...items.map(([v, t]) => el('option', { value: v, text: t, selected: v === chosen })));
}

// The coordinates other than the axis, in the order x, y, z.
const others = (axis) => ['x', 'y', 'z'].filter((a) => a !== axis);

function axisChanged() {
  const [a, b] = others($('env-axis').value);
  $('env-other1-label').textContent = `${a} (cm)`;
  $('env-other2-label').textContent = `${b} (cm)`;
}

function request() {
  const axis = $('env-axis').value;
  const [a, b] = others(axis);
  const sexes = [$('env-female').checked && 'female', $('env-male').checked && 'male'].filter(Boolean);
  const same = $('env-same').value.trim();
  const body = {
    base: { activity: $('env-activity').value, strength_percentile: Number($('env-strength').value),
      fatigue: $('env-fatigue').value },
    population: same ? { same_people_as: Number(same) }
      : { sexes, n: Number($('env-n').value), seed: Number($('env-seed').value || 1) },
    com: { axis, values_m: numbers($('env-values').value).map((v) => v / 100),
      [`${a}_m`]: Number($('env-other1').value || 0) / 100, [`${b}_m`]: Number($('env-other2').value || 0) / 100 },
    mass_kg: { min: Number($('env-min').value), max: Number($('env-max').value) },
    tolerance_kg: Number($('env-tol').value),
    limit: { metric: $('env-metric').value, [$('env-kind').value]: Number($('env-limit').value) },
    coverage: numbers($('env-coverage').value).map((v) => v / 100),
  };
  return body;
}

// Mark the input of the refused field (the closest data-field prefix).
function showRefusal(err) {
  document.querySelectorAll('#env-form [aria-invalid]').forEach((n) => n.removeAttribute('aria-invalid'));
  const field = err instanceof api.ApiError ? err.field : null;
  $('env-field-error').textContent = field ? `${field}: ${err.message}` : '';
  if (!field) return;
  let best = null;
  for (const n of document.querySelectorAll('#env-form [data-field]')) {
    const f = n.dataset.field;
    if ((field === f || field.startsWith(`${f}.`) || field.startsWith(`${f}[`)) && (!best || f.length > best.dataset.field.length)) best = n;
  }
  if (best) { best.setAttribute('aria-invalid', 'true'); best.focus(); }
}

// ---- the chart ----

function datasets(e) {
  const max = e.request.mass_kg.max, min = e.request.mass_kg.min;
  const sets = [];
  e.request.coverage.forEach((c, k) => {
    const colour = PALETTE[k % PALETTE.length];
    const pts = (f) => e.com.map((p) => ({ x: cm(p.value_m), y: f(p.limits[k]) }));
    const bound = (l) => (l.bound === 'below_min' ? min : l.mass_kg);
    sets.push({ label: `${Math.round(c * 1000) / 10} % interval, low`, data: pts((l) => (l.ci_low_kg ?? min)),
      borderWidth: 0, pointRadius: 0, fill: false, htat: { kind: 'ci-low', coverage: c } });
    sets.push({ label: `${Math.round(c * 1000) / 10} % interval`, data: pts((l) => (l.ci_high_kg ?? max)),
      borderWidth: 0, pointRadius: 0, backgroundColor: `${colour}26`, fill: '-1', htat: { kind: 'ci-high', coverage: c } });
    sets.push({ label: `${Math.round(c * 1000) / 10} % of the people`, data: pts(bound), borderColor: colour,
      backgroundColor: colour, borderWidth: 2, pointRadius: 4, fill: false, htat: { kind: 'boundary', coverage: c } });
  });
  sets.push({ label: '134 N·cm weight moment', data: e.com.map((p) => ({ x: cm(p.value_m), y: p.weight_moment_line_kg })),
    borderColor: '#222', backgroundColor: '#222', borderDash: [6, 4], borderWidth: 1.5, pointRadius: 2, fill: false,
    spanGaps: true, htat: { kind: 'moment' } });
  return sets;
}

function pointText(e, i) {
  const p = e.com[i];
  const lims = p.limits.map((l) => {
    const m = l.bound === 'below_min' ? `below ${e.request.mass_kg.min} kg` : l.bound === 'at_least_max' ? `≥ ${fmtKg(l.mass_kg)}` : fmtKg(l.mass_kg);
    return `${Math.round(l.coverage * 1000) / 10} %: ${m} [${fmtKg(l.ci_low_kg)}, ${fmtKg(l.ci_high_kg)}]`;
  });
  return `${e.request.com.axis} = ${cm(p.value_m)} cm (${p.n} people; ${p.below_min} over at the lightest, ${p.at_least_max} within at the heaviest): `
    + `${lims.join('; ')}; 134 N·cm at ${fmtKg(p.weight_moment_line_kg)}`;
}

function draw(e) {
  out.envelope = e;
  const max = e.request.mass_kg.max;
  const sets = datasets(e);
  if (out.chart) {
    out.chart.data.datasets = sets;
    out.chart.options.scales.y.max = max;
    out.chart.update('none');
  } else {
    out.chart = new window.Chart($('env-chart'), {
      type: 'line',
      data: { datasets: sets },
      plugins: [whiteBackground],
      options: {
        animation: false, responsive: true, maintainAspectRatio: false, parsing: true,
        interaction: { mode: 'index', intersect: false },
        scales: {
          x: { type: 'linear', title: { display: true, text: `HBE centre of mass, ${e.request.com.axis} (cm)` } },
          y: { min: 0, max, title: { display: true, text: 'HBE mass (kg)' } },
        },
        plugins: {
          legend: { labels: { filter: (item, data) => data.datasets[item.datasetIndex].htat.kind !== 'ci-low' } },
          tooltip: { filter: (item) => item.dataset.htat.kind === 'boundary' || item.dataset.htat.kind === 'moment' },
        },
        onHover: (ev, items) => {
          if (items.length && out.envelope) $('env-point').textContent = pointText(out.envelope, items[0].index);
        },
      },
    });
  }
  $('env-png').disabled = false;
  const csv = $('env-csv');
  csv.href = `/api/v1/envelopes/${e.id}/envelope.csv`;
  csv.setAttribute('download', `htat-envelope-${e.id}.csv`);
  csv.removeAttribute('aria-disabled');
}

// ---- following an envelope ----

let following = 0;
async function follow(id) {
  const seq = ++following;
  for (;;) {
    let e;
    try {
      e = await api.getJSON(`/api/v1/envelopes/${id}`);
    } catch (err) {
      if (seq === following) status(`Envelope ${id}: ${err.message}`, 'error');
      return;
    }
    if (seq !== following) return;
    draw(e);
    const r = e.runs;
    const what = `Envelope ${id} (batch ${e.batch_id}): ${e.cells.done} of ${e.cells.total} cells decided, `
      + `${r.done} runs done, ${r.queued + r.running} queued or running`
      + `${e.cells.failed ? `, ${e.cells.failed} cells failed` : ''}${e.cells.canceled ? `, ${e.cells.canceled} canceled` : ''}`;
    if (e.state === 'done') {
      status(`${what}; done.`, 'ok');
      $('env-status').dataset.id = String(id);
      $('env-status').dataset.state = 'done';
      return;
    }
    status(`${what} (${Math.round(e.progress * 100)} %)…`);
    await new Promise((res) => setTimeout(res, 1500));
  }
}

async function main() {
  const o = await api.options();
  fill($('env-activity'), o.activities.map((a) => [a.id, a.label]), 'walk');
  const fat = o.fatigue_levels || o.fatigue || [];
  fill($('env-fatigue'), fat.map((f) => (typeof f === 'string' ? [f, f] : [f.id, f.label || f.id])), 'none');
  const metrics = o.metrics.filter((m) => m.key && !m.mission && m.type !== 'string');
  const effort = metrics.find((m) => m.group === 'effort') || metrics[0];
  fill($('env-metric'), metrics.map((m) => [m.name, m.unit ? `${m.label} (${m.unit})` : m.label]), effort && effort.name);
  $('env-axis').addEventListener('change', axisChanged);
  $('env-kind').addEventListener('change', () => { $('env-limit').dataset.field = `limit.${$('env-kind').value}`; });
  $('env-form').addEventListener('submit', async (ev) => {
    ev.preventDefault();
    showRefusal(null);
    status('Submitting…');
    try {
      const r = await api.postJSON('/api/v1/envelopes', request());
      status(`Envelope ${r.id}: ${r.cells} cells, ${r.count} runs queued…`);
      $('env-id').value = String(r.id);
      delete $('env-status').dataset.state;
      follow(r.id);
    } catch (err) {
      status(`The envelope was refused: ${err.message}`, 'error');
      showRefusal(err);
    }
  });
  $('env-open').addEventListener('submit', (ev) => {
    ev.preventDefault();
    delete $('env-status').dataset.state;
    follow(Number($('env-id').value));
  });
  $('env-png').addEventListener('click', () => {
    if (!out.chart || !out.envelope) return;
    const a = el('a', { href: out.chart.toBase64Image('image/png'), download: `htat-envelope-${out.envelope.id}.png`, hidden: true });
    document.body.append(a);
    a.click();
    a.remove();
  });
  $('env-csv').addEventListener('click', (ev) => { if ($('env-csv').hasAttribute('aria-disabled')) ev.preventDefault(); });
  axisChanged();
  document.querySelector('#env-form fieldset').disabled = false;
  const q = new URLSearchParams(window.location.search).get('id');
  if (q) { $('env-id').value = q; follow(Number(q)); }
}

main().catch((err) => status(`The page could not start: ${err.message}`, 'error'));
