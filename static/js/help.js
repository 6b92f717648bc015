// help.js -- fills the Help page (help.html) from GET /api/v1/options: the
// table of every setting (type, unit, range or values, default, meaning),
// the subjects, activities, HBE presets and fatigue levels, the summary
// metrics and the trust thresholds, a mission's timeline columns, the
// request limits, and the base URL of
// the curl examples.  Everything the server can change is generated here,
// so the page cannot drift from the API.

import * as api from './api.js';

const $ = (sel) => document.querySelector(sel);

// A table row from cell texts; the first cell is a row header.
function row(cells, attrs = {}) {
  const tr = document.createElement('tr');
  for (const [k, v] of Object.entries(attrs)) tr.dataset[k] = v;
  cells.forEach((c, i) => {
    const td = document.createElement(i === 0 ? 'th' : 'td');
    if (i === 0) td.scope = 'row';
    if (c && typeof c === 'object' && 'text' in c) {
      td.textContent = c.text;
      if (c.cls) td.className = c.cls;
      if (c.code) { td.textContent = ''; const code = document.createElement('code'); code.textContent = c.text; td.append(code); }
      if (c.data) td.dataset.cell = c.data;
    } else {
      td.textContent = c == null ? '' : String(c);
    }
    tr.append(td);
  });
  return tr;
}

// Numbers as the API gives them (no rounding: the test and the user see the
// server's own limits).
const num = (x) => String(x);

// The range or values of a field, in words.
function rangeText(f) {
  if (Array.isArray(f.values)) return `one of: ${f.values.join(', ')}`;
  const span = f.min !== undefined && f.max !== undefined ? `${num(f.min)} to ${num(f.max)}` :
    f.min !== undefined ? `from ${num(f.min)}` : f.max !== undefined ? `up to ${num(f.max)}` : '';
  if (f.type === 'vector') {
    const len = Array.isArray(f.length) ? f.length.join(' or ') : f.length;
    return `${len} values${span ? `, each ${span}` : ''}`;
  }
  if (f.type === 'string') return f.max_length !== undefined ? `up to ${f.max_length} characters` : 'text';
  return span || '—';
}

function defaultText(f) {
  if (f.default === undefined) return f.required ? 'required' : '—';
  if (f.default === '') return '(empty)';
  return Array.isArray(f.default) ? `[${f.default.join(', ')}]` : String(f.default);
}

function fillFields(o) {
  const body = $('#fields-table tbody');
  body.replaceChildren();
  for (const [name, f] of Object.entries(o.fields)) {
    body.append(row([
      { text: name, code: true },
      f.type,
      { text: f.unit || '—', data: 'unit' },
      { text: rangeText(f), data: 'range' },
      defaultText(f),
      f.description || '',
    ], { field: name }));
  }
  const l = o.limits || {};
  const parts = [];
  if (l.batch_max !== undefined) parts.push(`A batch or sweep holds at most ${l.batch_max} runs.`);
  if (l.body_max_bytes !== undefined) parts.push(`A request body is at most ${l.body_max_bytes} bytes.`);
  $('#limits').textContent = parts.join(' ');
}

function fillSubjects(o) {
  const body = $('#sexes-table tbody');
  body.replaceChildren();
  for (const s of o.sexes) {
    body.append(row([s.id, s.subject || '', { text: num(s.stature_m), cls: 'num' },
      { text: num(s.body_mass_kg), cls: 'num' }], { sex: s.id }));
  }
  // the subjects' figures in the prose: "1628.5 and 1755 mm", "67.8 and 85.5 kg"
  const fig = (v, k) => Number((v * k).toFixed(1));
  const both = (key, k, unit) => `${o.sexes.map((s) => fig(s[key], k)).join(' and ')} ${unit}`;
  for (const el of document.querySelectorAll('.sex-statures')) el.textContent = both('stature_m', 1000, 'mm');
  for (const el of document.querySelectorAll('.sex-masses')) el.textContent = both('body_mass_kg', 1, 'kg');
  const male = o.sexes.find((s) => s.id === 'male');
  for (const el of document.querySelectorAll('.male-mass')) el.textContent = male ? `${fig(male.body_mass_kg, 1)} kg` : '';
  const dl = $('#activities-list');
  dl.replaceChildren();
  for (const a of o.activities) {
    const dt = document.createElement('dt');
    dt.textContent = a.id;
    dt.dataset.activity = a.id;
    const dd = document.createElement('dd');
    dd.textContent = a.label || '';
    dl.append(dt, dd);
  }
}

function fillPresets(o) {
  const body = $('#presets-table tbody');
  body.replaceChildren();
  const mm = (v) => String(Number((v * 1000).toFixed(1)));
  for (const p of o.hbe_presets) {
    body.append(row([
      { text: p.id, code: true },
      p.label || '',
      { text: num(p.mass_kg), cls: 'num', data: 'mass' },
      (p.com_m || []).map(mm).join(', '),
      (p.inertia_kgm2 || []).map((v) => String(Number(v.toPrecision(4)))).join(', '),
      p.source || '',
    ], { preset: p.id }));
  }
}

// The summary metrics (name, label, unit, description) before the warnings
// and the series in the Results list, and the trust thresholds.
function fillResults(o) {
  const dl = $('#results-list');
  dl.querySelectorAll('[data-metric]').forEach((e) => e.remove());
  const first = dl.firstElementChild;
  for (const m of o.metrics || []) {
    const dt = document.createElement('dt');
    dt.dataset.metric = m.name;
    dt.textContent = m.unit ? `${m.label} (${m.unit}) ` : `${m.label} `;
    const code = document.createElement('code');
    code.textContent = m.name;
    dt.append(code);
    const dd = document.createElement('dd');
    dd.dataset.metric = m.name;
    dd.textContent = m.description;
    dl.insertBefore(dt, first);
    dl.insertBefore(dd, first);
  }
  // The four thresholds of core/metric.h, as htatd serves them, wherever
  // the page names one (the Results list and the limitations).
  const t = o.thresholds || {};
  const pct = (v) => `${Number((v * 100).toFixed(3))} %`;
  const show = (key, name, fmt) => {
    if (t[key] === undefined) return;
    document.querySelectorAll(`#${name}, .${name}`).forEach((e) => { e.textContent = fmt(t[key]); });
  };
  show('reserve_fraction_max', 'reserve-threshold', pct);
  show('tracking_rms_max_deg', 'tracking-threshold', (v) => `${num(v)}°`);
  show('passive_fraction_max', 'passive-threshold', pct);
  show('effort_mean_max', 'effort-threshold', pct);
}

// The columns of a mission's timeline (the options' timeline list).
function fillTimeline(o) {
  const body = $('#timeline-table tbody');
  body.replaceChildren();
  for (const c of o.timeline || []) body.append(row([{ text: c.name, code: true }, c.label, c.unit || '—'], { column: c.name }));
  if (!(o.timeline || []).length) body.append(row(['—', 'This htatd lists no timeline columns.', '']));
}

function fillFatigue(o) {
  const body = $('#fatigue-table tbody');
  body.replaceChildren();
  for (const f of o.fatigue_levels) {
    body.append(row([f.id, { text: num(f.strength_fraction), cls: 'num', data: 'fraction' },
      { text: `${Number((f.strength_fraction * 100).toFixed(1))} %`, cls: 'num' }], { level: f.id }));
  }
}

async function start() {
  // The curl examples talk to this very server.
  $('#curl-url').textContent = `U=${location.origin}`;
  const status = $('#help-status');
  try {
    const o = await api.options();
    fillFields(o);
    fillSubjects(o);
    fillPresets(o);
    fillFatigue(o);
    fillResults(o);
    fillTimeline(o);
    status.textContent = '';
    status.hidden = true;
  } catch (e) {
    status.textContent = `Could not read the settings from the server (${e.message}); the tables are empty.`;
    status.classList.add('is-error');
  }
  document.body.dataset.ready = 'true';
}

start();
