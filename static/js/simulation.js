// simulation.js -- the Simulation page (index.html): builds the Setup
// Properties form from GET /api/v1/options, submits one run or a sweep,
// keeps the Simulation Queue table live from the server-sent events (with
// api.js's polling fallback), shows the running run's progress and, in
// Simulation Details, the running and the last completed run with an
// animation of the activity drawn from the frames endpoint (the model's own
// forward kinematics).  A mission (js/mission.js builds its segments) is
// an ordinary run; a done mission's timeline is drawn in the Mission
// timeline card (js/timeline.js).  All server traffic goes through api.js.

import * as api from './api.js';
import * as mission from './mission.js';
import * as timeline from './timeline.js';
import { uploadedActivities, onUploadedActivities } from './activities.js';
import { $, el } from './dom.js';

// ---------------------------------------------------------------------------
// Small helpers
// ---------------------------------------------------------------------------

// A number input's value as a number, or null when empty or not a number.
function num(input) {
  const s = String(input.value).trim();
  if (s === '') return null;
  const x = Number(s);
  return Number.isFinite(x) ? x : null;
}

// Metres to centimetres and back, without binary noise in the form
// (0.035 m shows as 3.5, not 3.5000000000000004).
const mToCm = (m) => Math.round(m * 100 * 1e6) / 1e6;
const cmToM = (cm) => Math.round(cm * 1e6) / 1e8;

// A short local time: "13:08:43" today, "2026-12-13 13:08" on other days.
function shortTime(iso) {
  if (!iso) return '—';
  const d = new Date(iso);
  const p = (n) => String(n).padStart(2, '0');
  const now = new Date();
  if (d.toDateString() === now.toDateString()) return `${p(d.getHours())}:${p(d.getMinutes())}:${p(d.getSeconds())}`;
  return `${d.getFullYear()}-${p(d.getMonth() + 1)}-${p(d.getDate())} ${p(d.getHours())}:${p(d.getMinutes())}`;
}

// A <time> element showing shortTime, the full local time as a tooltip.
function timeEl(iso) {
  if (!iso) return document.createTextNode('—');
  return el('time', { datetime: iso, title: api.fmtTime(iso), text: shortTime(iso) });
}

const pct = (p) => `${Math.round(Math.max(0, Math.min(1, p || 0)) * 100)} %`;

// A progress bar (htat.css .progress) with its ARIA values; update with setBar.
function progressBar(label) {
  const bar = el('span', { class: 'progress-bar' });
  const box = el('div', {
    class: 'progress', role: 'progressbar', 'aria-valuemin': '0', 'aria-valuemax': '100',
    'aria-valuenow': '0', 'aria-label': label,
  }, bar);
  return box;
}
function setBar(box, progress, state) {
  const v = Math.round(Math.max(0, Math.min(1, progress || 0)) * 100);
  box.firstChild.style.width = `${v}%`;
  box.setAttribute('aria-valuenow', String(v));
  if (state) box.dataset.state = state;
}

// ---------------------------------------------------------------------------
// Options: what the server offers (GET /api/v1/options)
// ---------------------------------------------------------------------------

let OPT = null;             // the options document
const presetById = new Map();

// A setup with a preset's mass properties filled in (the stored setup of a
// preset run names only the preset).
function resolvedHbe(setup) {
  const h = (setup && setup.hbe) || {};
  if (h.preset && presetById.has(h.preset)) {
    const p = presetById.get(h.preset);
    return { preset: h.preset, mass_kg: p.mass_kg, com_m: p.com_m, inertia_kgm2: p.inertia_kgm2 };
  }
  return h;
}
const summarize = (setup) => (setup ? api.setupSummary({ ...setup, hbe: resolvedHbe(setup) }) : '');

// ---------------------------------------------------------------------------
// Setup Properties: the form
// ---------------------------------------------------------------------------

// Parameters a sweep can vary: the API's path, what the user reads, the
// unit the values are typed in and how they turn into the API's values.
const SWEEP_PARAMS = [
  { path: 'hbe.mass_kg', name: 'HBE mass', unit: 'kg', kind: 'number', example: '1, 2, 3, 4', toApi: (x) => x },
  { path: 'hbe.com_m[0]', name: 'HBE centre of mass x (anterior)', unit: 'cm', kind: 'number', example: '0, 2, 4, 6', toApi: cmToM },
  { path: 'hbe.com_m[1]', name: 'HBE centre of mass y (superior)', unit: 'cm', kind: 'number', example: '2, 4, 6', toApi: cmToM },
  { path: 'strength_percentile', name: 'Strength percentile', unit: 'percentile', kind: 'number', example: '5, 50, 95', toApi: (x) => x },
  { path: 'fatigue', name: 'Fatigue level', kind: 'enum', list: () => OPT.fatigue_levels.map((f) => f.id) },
  { path: 'sex', name: 'Sex', kind: 'enum', list: () => OPT.sexes.map((s) => s.id) },
  { path: 'activity', name: 'Activity', kind: 'enum', activities: true, list: () => activityIds() },
  // A mission's first segment (the form's mission gives the others).
  { path: `mission.segments[0].${api.SEGMENT_DURATION}`, name: 'Mission: first segment\'s duration', unit: 'min',
    kind: 'number', example: '30, 60, 120', toApi: (x) => Math.round(x * 60 * 1e6) / 1e6 },
  { path: 'mission.segments[0].activity', name: 'Mission: first segment\'s activity', kind: 'enum',
    activities: true, list: () => activityIds() },
];
// The activities a sweep may vary over: the options' built-in ones, then
// the uploads the page knows (activities.js; "custom:NAME").
const activityIds = () => [...OPT.activities.map((a) => a.id), ...uploadedActivities().map((a) => a.id)];
const sweepParam = (path) => SWEEP_PARAMS.find((p) => p.path === path);

// "min to max unit" from a field of options.fields, scaled (m shown as cm).
function rangeText(f, scale = 1, unit = f && f.unit) {
  if (!f || f.min === undefined) return '';
  const r = (x) => Math.round(x * scale * 1e6) / 1e6;
  return `${r(f.min)} to ${r(f.max)}${unit ? ' ' + unit : ''}`;
}

// Set min/max on a number input from a field (scaled).
function setRange(input, f, scale = 1) {
  if (!f || f.min === undefined) return;
  input.min = String(Math.round(f.min * scale * 1e6) / 1e6);
  input.max = String(Math.round(f.max * scale * 1e6) / 1e6);
}

function fillSelect(select, items) {
  select.replaceChildren(...items.map(([value, text]) => el('option', { value, text })));
}

function buildForm() {
  const F = OPT.fields || {};
  const desc = (k) => (F[k] && F[k].description) || '';

  fillSelect($('sim-sex'), OPT.sexes.map((s) =>
    [s.id, `${s.id} (${fmt(s.stature_m, 2)} m, ${fmt(s.body_mass_kg, 1)} kg)`]));
  $('hint-sex').textContent = desc('sex');

  // The option shows the label's first words ("Walking"); the hint under
  // the select the whole label of the chosen activity.
  fillSelect($('sim-activity'), OPT.activities.map((a) => [a.id, `${a.id}: ${a.label.split(':')[0]}`]));
  const activityHint = () => {
    const a = OPT.activities.find((x) => x.id === $('sim-activity').value);
    $('hint-activity').textContent = [a ? a.label : '', desc('activity')].filter(Boolean).join('; ');
  };
  $('sim-activity').addEventListener('change', activityHint);
  const walk = OPT.activities.find((a) => a.id === 'walk');
  if (walk) $('sim-activity').value = 'walk';
  activityHint();

  for (const p of OPT.hbe_presets) presetById.set(p.id, p);
  fillSelect($('hbe-preset'), OPT.hbe_presets.map((p) => [p.id, `${p.label} (${fmt(p.mass_kg, 2)} kg)`]));
  // HTAT's base configuration is the ACH with a PVS-14, when it is offered.
  if (presetById.has('ach-pvs14')) $('hbe-preset').value = 'ach-pvs14';

  const fm = F['hbe.mass_kg'], fc = F['hbe.com_m'], fi = F['hbe.inertia_kgm2'];
  setRange($('hbe-mass'), fm);
  if (fm && fm.unit) $('unit-mass').textContent = `(${fm.unit})`;
  $('hint-mass').textContent = [rangeText(fm), desc('hbe.mass_kg')].filter(Boolean).join('; ');
  for (const a of ['x', 'y', 'z']) setRange($(`hbe-com-${a}`), fc, 100);
  $('hint-com').textContent = [fc ? `each ${rangeText(fc, 100, 'cm')} (sent in m)` : '', desc('hbe.com_m')]
    .filter(Boolean).join('; ');
  for (const a of ['xx', 'yy', 'zz', 'xy', 'xz', 'yz']) {
    setRange($(`hbe-i${a}`), a.length === 2 && a[0] === a[1] ? fi : null);
  }
  if (fi && fi.unit) $('unit-inertia').textContent = `(${fi.unit.replace('m^2', 'm²').replace(' ', '·')})`;
  $('hint-inertia').textContent = [fi ? `moments ${rangeText(fi)}` : '', desc('hbe.inertia_kgm2')]
    .filter(Boolean).join('; ');
  $('hint-preset').textContent = desc('hbe.preset');

  const fs = F.strength_percentile;
  setRange($('sim-strength'), fs);
  $('sim-strength').value = String(fs && fs.default !== undefined ? fs.default : 50);
  $('unit-strength').textContent = fs && fs.unit ? `(${fs.unit})` : '';
  $('hint-strength').textContent = [fs ? rangeText(fs, 1, '') : '', desc('strength_percentile')].filter(Boolean).join('; ');

  fillSelect($('sim-fatigue'), OPT.fatigue_levels.map((f) =>
    [f.id, `${f.id} (${Math.round(f.strength_fraction * 100)} % strength)`]));
  const ff = F.fatigue;
  if (ff && ff.default) $('sim-fatigue').value = ff.default;
  $('hint-fatigue').textContent = desc('fatigue');

  // The fatigue model: the options' list, the default first and selected.
  const models = OPT.fatigue_models || [];
  fillSelect($('sim-fatigue-model'), models.map((m) => [m.id, m.label]));
  const dm = models.find((m) => m.default);
  if (dm) $('sim-fatigue-model').value = dm.id;
  $('hint-fatigue-model').textContent = desc('fatigue_model');

  const fl = F.label;
  if (fl && fl.max_length) $('sim-label').maxLength = fl.max_length;
  $('hint-label').textContent = desc('label');

  buildSweepRow(1);
  buildSweepRow(2);
  // A new upload: one more value of a row varying an activity, unchecked
  // (the sweep the user set up stays the same).
  onUploadedActivities(() => {
    for (const k of [1, 2]) {
      const p = sweepParam($(`sweep-param-${k}`).value);
      if (!p || !p.activities) continue;
      const was = new Set([...document.querySelectorAll(`#sweep-values-${k} input:checked`)].map((c) => c.value));
      fillSweepValues(k, was);
    }
    updateRunButton();
  });
  mission.init(OPT, updateRunButton);

  // Wiring.
  for (const r of document.querySelectorAll('input[name="hbe-mode"]')) r.addEventListener('change', syncHbe);
  $('hbe-preset').addEventListener('change', () => { showPreset(); updateRunButton(); });
  $('hbe-inertia-on').addEventListener('change', syncHbe);
  $('setup-form').addEventListener('submit', onSubmit);
  $('reset-btn').addEventListener('click', resetForm);
  // Editing a field clears its error.
  $('setup-form').addEventListener('input', (e) => clearFieldError(e.target));
  $('setup-form').addEventListener('change', (e) => clearFieldError(e.target));

  showPreset();
  syncHbe();
  $('setup-all').disabled = false;
}

const fmt = (x, d) => api.fmtNum(x, d);

// Show the selected preset's mass properties in the (disabled) custom fields,
// so switching to "custom" starts from them.
function showPreset() {
  const p = presetById.get($('hbe-preset').value);
  if (!p) return;
  $('hbe-mass').value = String(p.mass_kg);
  ['x', 'y', 'z'].forEach((a, i) => { $(`hbe-com-${a}`).value = String(mToCm(p.com_m[i])); });
  const I = p.inertia_kgm2 || [];
  ['xx', 'yy', 'zz', 'xy', 'xz', 'yz'].forEach((a, i) => {
    $(`hbe-i${a}`).value = I[i] === undefined ? '' : String(I[i]);
  });
  $('hbe-inertia-on').checked = I.length > 0;
}

// Enable the controls that belong to the chosen way of giving the HBE.
function syncHbe() {
  const custom = $('hbe-mode-custom').checked;
  $('hbe-preset').disabled = custom;
  for (const id of ['hbe-mass', 'hbe-com-x', 'hbe-com-y', 'hbe-com-z', 'hbe-inertia-on']) $(id).disabled = !custom;
  const inertia = custom && $('hbe-inertia-on').checked;
  for (const a of ['xx', 'yy', 'zz', 'xy', 'xz', 'yz']) $(`hbe-i${a}`).disabled = !inertia;
  $('inertia-inputs').hidden = !$('hbe-inertia-on').checked;
  if (!custom) showPreset();
  updateRunButton();
}

// One sweep row: which parameter, then its values (a comma list for
// numbers, checkboxes for choices).
function buildSweepRow(k) {
  const row = $(`sweep-row-${k}`);
  const sel = el('select', { id: `sweep-param-${k}`, 'aria-describedby': `err-sweep-${k}` },
    el('option', { value: '', text: k === 1 ? 'nothing (one run)' : 'nothing' }),
    ...SWEEP_PARAMS.map((p) => el('option', { value: p.path, text: p.unit ? `${p.name} (${p.unit})` : p.name })));
  const valuesBox = el('div', { class: 'field', id: `sweep-values-box-${k}` });
  row.replaceChildren(
    el('div', { class: 'field' },
      el('label', { for: `sweep-param-${k}`, text: k === 1 ? 'Vary' : 'and vary' }), sel),
    valuesBox);
  sel.addEventListener('change', () => { fillSweepValues(k); syncSweepRows(); });
  fillSweepValues(k);
  syncSweepRows();
}

// The values control of sweep row k for its chosen parameter.  was: the
// values checked before (a Set) when the list is redrawn for the same
// parameter (a new upload: it comes unchecked); null: all checked.
function fillSweepValues(k, was = null) {
  const box = $(`sweep-values-box-${k}`);
  const p = sweepParam($(`sweep-param-${k}`).value);
  const err = el('p', { class: 'field-error', id: `err-sweep-${k}` });
  if (!p) { box.replaceChildren(err); return; }
  if (p.kind === 'number') {
    const input = el('input', {
      type: 'text', id: `sweep-values-${k}`, inputmode: 'decimal', autocomplete: 'off',
      placeholder: `e.g. ${p.example}`, 'aria-describedby': `hint-sweep-${k} err-sweep-${k}`,
    });
    input.addEventListener('input', updateRunButton);
    box.replaceChildren(
      el('label', { for: `sweep-values-${k}`, text: `Values (${p.unit}, separated by commas)` }),
      input,
      el('p', { class: 'hint', id: `hint-sweep-${k}`, text: sweepHint(p) }),
      err);
  } else {
    const values = p.list();
    const group = el('div', { class: 'sweep-checks', role: 'group', 'aria-labelledby': `sweep-vlabel-${k}`, id: `sweep-values-${k}` },
      ...values.map((v) => el('label', { class: 'check', for: `sweep-${k}-val-${v}` },
        el('input', { type: 'checkbox', id: `sweep-${k}-val-${v}`, value: v, checked: !was || was.has(v), onchange: updateRunButton }),
        ` ${v}`)));
    box.replaceChildren(el('p', { class: 'label', id: `sweep-vlabel-${k}`, text: 'Values' }), group, err);
  }
}

function sweepHint(p) {
  const F = OPT.fields || {};
  if (p.path === 'hbe.mass_kg') return rangeText(F['hbe.mass_kg']);
  if (p.path.startsWith('hbe.com_m')) return rangeText(F['hbe.com_m'], 100, 'cm');
  if (p.path === 'strength_percentile') return rangeText(F.strength_percentile, 1, '');
  if (p.path.startsWith('mission.')) return 'minutes, sent in s; for a mission (choose "Mission" above)';
  return '';
}

// Row 2 only once row 1 varies something, and never the same parameter.
function syncSweepRows() {
  const p1 = $('sweep-param-1') ? $('sweep-param-1').value : '';
  const s2 = $('sweep-param-2');
  if (s2) {
    for (const o of s2.options) o.disabled = o.value !== '' && o.value === p1;
    if (!p1 || s2.value === p1) {
      if (s2.value !== '') { s2.value = ''; fillSweepValues(2); }
    }
    s2.disabled = !p1;
  }
  updateRunButton();
}

// The sweep as the user set it: [{param, path, values, error}] for the rows
// that vary something.
function readSweep() {
  const out = [];
  for (const k of [1, 2]) {
    const s = $(`sweep-param-${k}`);
    if (!s || s.disabled || !s.value) continue;
    const p = sweepParam(s.value);
    let values = [], error = null;
    if (p.kind === 'number') {
      const text = $(`sweep-values-${k}`).value.trim();
      const parts = text === '' ? [] : text.split(/[\s,;]+/).filter(Boolean);
      for (const t of parts) {
        const x = Number(t);
        if (!Number.isFinite(x)) { error = `"${t}" is not a number`; break; }
        values.push(p.toApi(x));
      }
      if (!error && values.length === 0) error = 'give at least one value';
    } else {
      values = [...document.querySelectorAll(`#sweep-values-${k} input:checked`)].map((c) => c.value);
      if (values.length === 0) error = 'tick at least one value';
    }
    out.push({ k, param: p, path: p.path, values, error });
  }
  return out;
}

// The Run button says what it will do.
function updateRunButton() {
  const b = $('run-btn');
  if (!b || !OPT) return;
  const rows = readSweep();
  if (rows.length === 0) { b.textContent = mission.active() ? 'Run mission' : 'Run'; return; }
  const n = rows.reduce((acc, r) => acc * r.values.length, 1);
  b.textContent = n > 0 ? `Run sweep (${n} run${n === 1 ? '' : 's'})` : 'Run sweep';
}

// The setup the form describes, as the API takes it.  Empty numbers become
// null so that the API names the field; the API is the one judge of ranges.
function readSetup({ expandPreset = false } = {}) {
  const setup = {
    sex: $('sim-sex').value,
    activity: $('sim-activity').value,
    fatigue: $('sim-fatigue').value,
  };
  if ($('sim-fatigue-model').value) setup.fatigue_model = $('sim-fatigue-model').value;
  const sp = num($('sim-strength'));
  if ($('sim-strength').value.trim() !== '') setup.strength_percentile = sp;
  if ($('hbe-mode-preset').checked && !expandPreset) {
    setup.hbe = { preset: $('hbe-preset').value };
  } else {
    // Custom mass properties; a sweep over HBE values starts from the
    // preset's (a preset takes no other keys), which the disabled fields show.
    const com = ['x', 'y', 'z'].map((a) => { const v = num($(`hbe-com-${a}`)); return v === null ? null : cmToM(v); });
    setup.hbe = { mass_kg: num($('hbe-mass')), com_m: com };
    if ($('hbe-inertia-on').checked) {
      const moments = ['xx', 'yy', 'zz'].map((a) => num($(`hbe-i${a}`)));
      const products = ['xy', 'xz', 'yz'].map((a) => $(`hbe-i${a}`).value.trim() === '' ? null : num($(`hbe-i${a}`)));
      setup.hbe.inertia_kgm2 = products.every((v) => v === null) ? moments : moments.concat(products.map((v) => v ?? 0));
    }
  }
  const label = $('sim-label').value;
  if (label !== '') setup.label = label;
  if (mission.active()) {
    // A mission's activity is its first segment's; a segment of another
    // mass wears it at the setup's centre of mass (the fields show a
    // preset's).
    delete setup.activity;
    setup.mission = mission.readMission(['x', 'y', 'z'].map((a) => { const v = num($(`hbe-com-${a}`)); return v === null ? null : cmToM(v); }));
  }
  return setup;
}

// ---- errors next to fields ----

// Map an API field name onto [error element id, input ids to mark].
function fieldTarget(field, sweepRows) {
  if (!field) return null;
  let f = field.replace(/^simulations\[\d+\]\./, '').replace(/^base\./, '');
  if (f.startsWith('vary')) {
    const path = f.replace(/^vary\.?/, '');
    const r = sweepRows.find((s) => s.path === path);
    return r ? [`err-sweep-${r.k}`, [`sweep-values-${r.k}`, `sweep-param-${r.k}`]] : ['err-vary', []];
  }
  // A value of a varied parameter is refused under its setup name.
  const varied = sweepRows.find((s) => s.path === f || (s.path.startsWith('hbe.com_m') && f === 'hbe.com_m'));
  if (varied) return [`err-sweep-${varied.k}`, [`sweep-values-${varied.k}`]];
  if (f.startsWith('mission')) return mission.fieldTarget(f);
  if (f === 'sex') return ['err-sex', ['sim-sex']];
  if (f === 'activity') return ['err-activity', ['sim-activity']];
  if (f === 'fatigue') return ['err-fatigue', ['sim-fatigue']];
  if (f === 'fatigue_model') return ['err-fatigue-model', ['sim-fatigue-model']];
  if (f === 'strength_percentile') return ['err-strength', ['sim-strength']];
  if (f === 'label') return ['err-label', ['sim-label']];
  if (f === 'hbe.preset') return ['err-hbe-preset', ['hbe-preset']];
  if (f === 'hbe.mass_kg') return ['err-hbe-mass', ['hbe-mass']];
  const com = f.match(/^hbe\.com_m(?:\[(\d)\])?$/);
  if (com) return ['err-hbe-com', com[1] !== undefined ? [`hbe-com-${'xyz'[+com[1]]}`] : ['hbe-com-x', 'hbe-com-y', 'hbe-com-z']];
  if (f.startsWith('hbe.inertia_kgm2')) return ['err-hbe-inertia', ['hbe-ixx', 'hbe-iyy', 'hbe-izz']];
  if (f.startsWith('hbe')) return ['err-hbe', []];
  return null;
}

function showFieldError(target, message) {
  const [errId, inputs] = target;
  const e = $(errId);
  if (e) e.textContent = e.textContent ? `${e.textContent} ${message}` : message;
  for (const id of inputs) { const i = $(id); if (i) i.setAttribute('aria-invalid', 'true'); }
}

function clearErrors() {
  for (const e of document.querySelectorAll('#setup-form .field-error')) e.textContent = '';
  for (const i of document.querySelectorAll('#setup-form [aria-invalid]')) i.removeAttribute('aria-invalid');
  setStatus($('form-status'), '', '');
}

// Editing a field takes its error away (the next submission judges again).
function clearFieldError(input) {
  if (!input || !input.hasAttribute || !input.hasAttribute('aria-invalid')) return;
  input.removeAttribute('aria-invalid');
  for (const id of (input.getAttribute('aria-describedby') || '').split(/\s+/)) {
    const e = id && $(id);
    if (e && e.classList.contains('field-error')) e.textContent = '';
  }
}

function setStatus(node, text, kind) {
  node.textContent = text;
  node.classList.toggle('is-error', kind === 'error');
  node.classList.toggle('is-ok', kind === 'ok');
}

// Show an ApiError next to the fields it names and in the status line; focus
// the first field named.
function showApiError(err, sweepRows, what) {
  if (!(err instanceof api.ApiError)) {
    setStatus($('form-status'), `${what} failed: htatd did not answer (${err.message || err}).`, 'error');
    return;
  }
  const errors = (err.problem && err.problem.errors) || [];
  let first = null;
  for (const e of errors) {
    const t = fieldTarget(e.field, sweepRows);
    if (!t) continue;
    showFieldError(t, e.message || err.message);
    if (!first && t[1].length) first = t[1][0];
  }
  setStatus($('form-status'), `${what} refused (HTTP ${err.status}): ${err.message}`, 'error');
  if (first && $(first) && !$(first).disabled) $(first).focus();
}

let submitting = false;

async function onSubmit(ev) {
  ev.preventDefault();
  if (submitting) return;
  clearErrors();
  const rows = readSweep();
  // Values that are not numbers never reach the server.
  const bad = rows.filter((r) => r.error);
  if (bad.length) {
    for (const r of bad) showFieldError([`err-sweep-${r.k}`, [`sweep-values-${r.k}`]], `${r.param.name}: ${r.error}`);
    setStatus($('form-status'), 'The sweep values need fixing.', 'error');
    const i = $(`sweep-values-${bad[0].k}`);
    if (i && i.focus) i.focus();
    return;
  }
  const whole = mission.active() ? mission.courtesyCheck() : '';
  if (whole) {
    showFieldError(['err-mission', []], `Mission: ${whole}.`);
    setStatus($('form-status'), 'The mission needs fixing.', 'error');
    return;
  }
  submitting = true;
  $('run-btn').disabled = true;
  try {
    if (rows.length === 0) {
      const run = await api.submitRun(readSetup());
      setStatus($('form-status'), `Run ${run.id} queued.`, 'ok');
      applyRuns([run], lastSeq);
    } else {
      const varyHbe = rows.some((r) => r.path.startsWith('hbe.'));
      const base = readSetup({ expandPreset: varyHbe });
      const vary = {};
      for (const r of rows) vary[r.path] = r.values;
      const body = { base, vary };
      if (base.label) body.label = base.label;
      const res = await api.submitSweep(body);
      setStatus($('form-status'), `Sweep ${res.batch_id}: ${res.count} run${res.count === 1 ? '' : 's'} queued.`, 'ok');
      scheduleFetch(res.ids.slice(-QUEUE_CAP));
    }
  } catch (err) {
    showApiError(err, rows, rows.length ? 'The sweep was' : 'The run was');
  } finally {
    submitting = false;
    $('run-btn').disabled = false;
  }
}

function resetForm() {
  clearErrors();
  $('setup-form').reset();
  $('hbe-mode-preset').checked = true;
  mission.reset();
  buildFormDefaults();
}

// The defaults a fresh form shows (after reset).
function buildFormDefaults() {
  const F = OPT.fields || {};
  if (OPT.activities.some((a) => a.id === 'walk')) $('sim-activity').value = 'walk';
  $('sim-activity').dispatchEvent(new Event('change'));
  if (presetById.has('ach-pvs14')) $('hbe-preset').value = 'ach-pvs14';
  const fs = F.strength_percentile;
  $('sim-strength').value = String(fs && fs.default !== undefined ? fs.default : 50);
  if (F.fatigue && F.fatigue.default) $('sim-fatigue').value = F.fatigue.default;
  if (F.fatigue_model && F.fatigue_model.default) $('sim-fatigue-model').value = F.fatigue_model.default;
  for (const k of [1, 2]) { $(`sweep-param-${k}`).value = ''; fillSweepValues(k); }
  syncSweepRows();
  showPreset();
  syncHbe();
}

// ---------------------------------------------------------------------------
// The queue: the newest runs, kept live
// ---------------------------------------------------------------------------

const QUEUE_CAP = 200;          // rows kept in the table
const runs = new Map();         // id -> run (as the API gives it)
const rows = new Map();         // id -> {tr, cells...}
let lastSeq = 0;                // the newest change sequence seen
const evSeq = new Map();        // id -> seq of its newest event
let lastDone = null;            // the last completed (done) run
let runningExtra = new Map();   // id -> run, every running run (also beyond the cap)

// Merge runs fetched from the API.  fetchSeq: the change sequence when the
// request was made; an event newer than that wins for state and progress.
function applyRuns(list, fetchSeq) {
  for (const r of list) {
    const old = runs.get(r.id);
    if (old && old.version > r.version) continue;
    const s = evSeq.get(r.id);
    if (old && s !== undefined && s > fetchSeq && old.state !== r.state) {
      r.state = old.state;
      r.progress = old.progress;
    }
    runs.set(r.id, r);
    // Running runs are remembered apart too: the indicator shows them even
    // when a full table has no room for them.
    if (r.state === 'running') runningExtra.set(r.id, r); else runningExtra.delete(r.id);
    noteDone(r);
  }
  trimAndRender();
}

function noteDone(r) {
  if (r.state !== 'done' || !r.summary) return;
  if (!lastDone || (r.finished_at || '') > (lastDone.finished_at || '') ||
      ((r.finished_at || '') === (lastDone.finished_at || '') && r.id > lastDone.id)) lastDone = r;
  else if (lastDone.id === r.id) lastDone = r;
}

// Keep the newest QUEUE_CAP runs, render every row, then the indicator and
// the details.
function trimAndRender() {
  const ids = [...runs.keys()].sort((a, b) => b - a);
  for (const id of ids.slice(QUEUE_CAP)) runs.delete(id);
  const keep = ids.slice(0, QUEUE_CAP);
  for (const [id, row] of rows) if (!runs.has(id)) { row.tr.remove(); rows.delete(id); }
  const body = $('queue-body');
  // Insert rows in order (newest first), reusing the existing ones.
  let prev = null;
  for (const id of keep) {
    let row = rows.get(id);
    if (!row) { row = makeRow(id); rows.set(id, row); }
    renderRow(row, runs.get(id));
    const want = prev ? prev.nextSibling : body.firstChild;
    if (want !== row.tr) body.insertBefore(row.tr, want);
    prev = row.tr;
  }
  $('queue-empty').hidden = keep.length > 0;
  $('queue-note').textContent = keep.length >= QUEUE_CAP
    ? `Newest first; the newest ${QUEUE_CAP} runs are shown (older ones: the Analysis page or GET /api/v1/simulations).`
    : `Newest first; ${keep.length} run${keep.length === 1 ? '' : 's'}.`;
  renderIndicator();
  renderDetails();
}

function makeRow(id) {
  const c = {};
  const tr = el('tr', { dataset: { id: String(id) } });
  for (const k of ['id', 'label', 'setup', 'created', 'started', 'finished', 'state', 'progress', 'actions']) {
    c[k] = el('td', { class: `col-${k}${['created', 'started', 'finished'].includes(k) ? ' col-time' : ''}` });
    tr.append(c[k]);
  }
  c.id.classList.add('num');
  c.id.textContent = String(id);
  c.bar = progressBar(`Progress of run ${id}`);
  c.pctText = el('span', { class: 'pct' });
  c.progress.append(c.bar, c.pctText);
  if (initialized) tr.classList.add('is-new');
  return { tr, c, key: {} };
}

// Update a row's cells from its run, touching only what changed (so a
// focused button stays focused and the test can watch the state cell).
function renderRow(row, r) {
  const { c, key } = row;
  const set = (name, value, fn) => {
    if (key[name] === value) return;
    key[name] = value;
    fn();
  };
  set('label', r.label || '', () => { c.label.textContent = r.label || ''; });
  set('setup', JSON.stringify(r.setup), () => { c.setup.textContent = summarize(r.setup); });
  set('created', r.created_at, () => c.created.replaceChildren(timeEl(r.created_at)));
  set('started', r.started_at, () => c.started.replaceChildren(timeEl(r.started_at)));
  set('finished', r.finished_at, () => c.finished.replaceChildren(timeEl(r.finished_at)));
  const reason = r.state === 'failed' && r.error ? (r.error.reason || '') : '';
  set('state', r.state + '|' + reason, () => {
    c.state.replaceChildren(el('span', { class: 'state', dataset: { state: r.state }, text: r.state }));
    if (reason) c.state.append(el('span', { class: 'err-reason', title: r.error.message || '', text: reason }));
  });
  const p = r.state === 'done' ? 1 : r.progress;
  set('progress', `${r.state}|${p}`, () => {
    setBar(c.bar, p, r.state);
    c.pctText.textContent = pct(p);
  });
  set('actions', r.state, () => {
    const hadFocus = c.actions.contains(document.activeElement);
    const btns = [];
    if (r.state === 'queued' || r.state === 'running') {
      btns.push(el('button', { type: 'button', class: 'btn-small btn-danger', 'aria-label': `Cancel run ${r.id}`, text: 'Cancel', onclick: () => act('cancel', r.id) }));
    }
    if (r.state === 'failed' || r.state === 'canceled') {
      btns.push(el('button', { type: 'button', class: 'btn-small', 'aria-label': `Retry run ${r.id}`, text: 'Retry', onclick: () => act('retry', r.id) }));
    }
    if (r.state === 'done' && r.setup && r.setup.mission) {
      btns.push(el('button', { type: 'button', class: 'btn-small', 'aria-label': `Timeline of run ${r.id}`, text: 'Timeline',
        onclick: () => showTimeline(runs.get(r.id) || r, true) }));
    }
    c.actions.replaceChildren(...btns);
    // Keep the keyboard user's place when Cancel turns into Retry.
    if (hadFocus) (btns[0] || row.tr.querySelector('td')).focus?.();
  });
}

// Cancel or retry a run from its row.
async function act(what, id) {
  const status = $('queue-status');
  try {
    const r = what === 'cancel' ? await api.cancelRun(id) : await api.retryRun(id);
    setStatus(status, what === 'cancel' ? `Run ${id}: cancel requested.` : `Run ${id} is queued again.`, 'ok');
    if (r && r.id === id && r.state) applyRuns([r], lastSeq);
  } catch (err) {
    setStatus(status, `Run ${id}: ${what} refused: ${err.message || err}`, 'error');
  }
}

// ---- fetching: coalesced, so a burst of events costs few requests ----

const pending = new Set();
let fetchTimer = null, fetching = false, reloadWanted = false;

function scheduleFetch(ids) {
  for (const id of ids) pending.add(id);
  if (!fetchTimer) fetchTimer = setTimeout(flush, 80);
}

function scheduleReload() {
  reloadWanted = true;
  if (!fetchTimer) fetchTimer = setTimeout(flush, 80);
}

async function flush() {
  fetchTimer = null;
  if (fetching) { fetchTimer = setTimeout(flush, 80); return; }
  fetching = true;
  const seq = lastSeq;
  try {
    if (reloadWanted || pending.size > 100) {
      reloadWanted = false;
      pending.clear();
      await reload(seq);
    } else if (pending.size) {
      const ids = [...pending];
      pending.clear();
      const page = await api.getJSON(`/api/v1/simulations?ids=${ids.join(',')}&limit=${Math.min(1000, ids.length)}`);
      applyRuns(page.simulations, seq);
    }
    setLive(true);
  } catch (err) {
    setLive(false, err);
  } finally {
    fetching = false;
  }
}

// The whole table again: the newest runs, plus every running run and the
// newest done runs (for the indicator and the details, even beyond the cap).
async function reload(seq) {
  const [newest, running, done] = await Promise.all([
    api.getJSON(`/api/v1/simulations?limit=${QUEUE_CAP}`),
    api.getJSON('/api/v1/simulations?state=running&limit=100'),
    api.getJSON('/api/v1/simulations?state=done&limit=20'),
  ]);
  runningExtra = new Map(running.simulations.map((r) => [r.id, r]));
  for (const r of done.simulations) noteDone(r);
  // Runs that disappeared (deleted) leave the table.
  const present = new Set(newest.simulations.map((r) => r.id));
  for (const id of [...runs.keys()]) if (!present.has(id)) runs.delete(id);
  applyRuns(newest.simulations, seq);
}


// One change from the server (api.watch): show the state at once, then
// fetch the run for its times and results.
function onChange(ev) {
  if (typeof ev.seq === 'number' && ev.seq > lastSeq) lastSeq = ev.seq;
  evSeq.set(ev.id, ev.seq);
  const r = runs.get(ev.id);
  if (ev.kind === 'deleted') {
    runs.delete(ev.id);
    runningExtra.delete(ev.id);
    // The last completed run is gone: find the one before it.
    if (lastDone && lastDone.id === ev.id) { lastDone = null; scheduleReload(); }
    trimAndRender();
    return;
  }
  if (r) {
    r.state = ev.state;
    r.progress = ev.progress;
    if (ev.kind === 'progress') {
      // Progress alone changes only the bars.
      const row = rows.get(ev.id);
      if (row) renderRow(row, r);
      renderIndicator();
      updateRunningProgress();
      return;
    }
    trimAndRender();
  } else if (ev.kind === 'progress') {
    const x = runningExtra.get(ev.id);
    if (x) { x.progress = ev.progress; renderIndicator(); }
    return;
  } else {
    // A run older than every row of a full table stays out of it.
    const ids = [...runs.keys()];
    if (ids.length >= QUEUE_CAP && ev.id < Math.min(...ids) && ev.state !== 'running' && ev.state !== 'done') return;
  }
  scheduleFetch([ev.id]);
}

function setLive(ok, err) {
  $('queue-live').textContent = ok ? 'Live updates on.' : `Live updates interrupted (${(err && err.message) || 'no answer'}); retrying…`;
}

// ---------------------------------------------------------------------------
// The progress indicator of the running run (role="status")
// ---------------------------------------------------------------------------

// Every running run: those in the table and those beyond its cap.
function runningRuns() {
  const m = new Map(runningExtra);
  for (const r of runs.values()) {
    if (r.state === 'running') m.set(r.id, r);
    else m.delete(r.id);
  }
  for (const [id, r] of m) if (r.state !== 'running') m.delete(id);
  return [...m.values()].sort((a, b) => (a.started_at || '').localeCompare(b.started_at || '') || a.id - b.id);
}

let indicatorKey = '';
const ind = {};

function renderIndicator() {
  const box = $('run-indicator');
  const running = runningRuns();
  const queued = [...runs.values()].filter((r) => r.state === 'queued').length;
  const queuedText = queued ? `${queued} queued${runs.size >= QUEUE_CAP ? ' among the listed runs' : ''}.` : 'Nothing queued.';
  const r = running[0];
  // The text (announced by screen readers) changes only when the run or the
  // counts change, not with every progress step.
  const key = `${r ? r.id : ''}|${running.length}|${queuedText}`;
  if (key !== indicatorKey) {
    indicatorKey = key;
    box.classList.toggle('is-busy', !!r);
    if (r) {
      ind.bar = progressBar(`Progress of run ${r.id}`);
      ind.pct = el('span', { class: 'ri-pct', 'aria-hidden': 'true' });
      const more = running.length > 1 ? ` (and ${running.length - 1} more running)` : '';
      box.replaceChildren(
        el('span', { class: 'spinner', 'aria-hidden': 'true' }),
        el('span', { class: 'ri-text' },
          el('strong', { text: `Running: run ${r.id}` }),
          r.label ? ` “${r.label}”` : '',
          ` · ${summarize(r.setup)}${more}. ${queuedText}`),
        ind.bar, ind.pct);
    } else {
      ind.bar = null;
      box.replaceChildren(el('span', { class: 'ri-text' }, `No run is running. ${queuedText}`));
    }
  }
  if (r && ind.bar) {
    setBar(ind.bar, r.progress, 'running');
    ind.pct.textContent = pct(r.progress);
  }
}

// ---------------------------------------------------------------------------
// Simulation Details: the running run and the last completed one
// ---------------------------------------------------------------------------

const detail = {
  running: { key: '', anim: null, bar: null, pct: null },
  last: { key: '', anim: null },
};

function renderDetails() {
  const running = runningRuns();
  // The most recently started running run.
  const r = running.length ? running[running.length - 1] : null;
  renderDetail('running', r);
  renderDetail('last', lastDone);
  updateRunningProgress();
  // The last completed mission's timeline, unless the user picked one.
  if (!tl.pinned && lastDone && lastDone.setup && lastDone.setup.mission && lastDone.id !== tl.id) showTimeline(lastDone);
}

function updateRunningProgress() {
  const d = detail.running;
  const r = d.run && (runs.get(d.run.id) || runningExtra.get(d.run.id));
  if (r && d.bar) { setBar(d.bar, r.progress, 'running'); d.pct.textContent = pct(r.progress); }
}

function renderDetail(which, r) {
  const d = detail[which];
  const key = r ? `${r.id}|${r.state}|${r.version}` : '';
  if (key === d.key) return;
  d.key = key;
  d.run = r;
  const body = document.querySelector(`#detail-${which} .detail-body`);
  if (!r) {
    if (d.anim) { d.anim.stop(); d.anim = null; }
    body.replaceChildren(el('p', { class: 'muted', text: which === 'running' ? 'No run is running.' : 'No run has completed yet.' }));
    return;
  }
  const parts = [];
  parts.push(el('p', { class: 'detail-title' },
    el('strong', { text: `Run ${r.id}` }), r.label ? ` “${r.label}”` : '', ' ',
    el('span', { class: 'state', dataset: { state: r.state }, text: r.state })));
  if (which === 'running') {
    d.bar = progressBar(`Progress of run ${r.id}`);
    d.pct = el('span', { class: 'ri-pct' });
    parts.push(el('div', { class: 'toolbar' }, el('span', { class: 'spinner', 'aria-hidden': 'true' }), d.bar, d.pct));
  }
  parts.push(el('h4', { text: 'Setup' }), setupList(r));
  if (which === 'last') parts.push(el('h4', { text: 'Key results' }), resultsTable(r));

  // The animation: reuse it when the activity, subject and HBE are the same.
  parts.push(el('h4', { text: 'Activity' }));
  const hbe = resolvedHbe(r.setup);
  const animKey = `${r.setup.activity}|${r.setup.sex}|${(hbe.com_m || []).join(',')}|${hbe.mass_kg > 0}`;
  if (!d.anim || d.anim.key !== animKey) {
    if (d.anim) d.anim.stop();
    d.anim = new ActivityAnimation(`anim-${which}`, animKey, r.setup, hbe);
  }
  parts.push(d.anim.node);
  body.replaceChildren(...parts);
}

// The setup of a run as a definition list.
function setupList(r) {
  const s = r.setup || {};
  const h = resolvedHbe(s);
  const sex = OPT.sexes.find((x) => x.id === s.sex);
  const act = OPT.activities.find((x) => x.id === s.activity);
  const fat = OPT.fatigue_levels.find((x) => x.id === s.fatigue);
  const items = [
    ['Sex', sex ? `${s.sex} (${fmt(sex.stature_m, 2)} m, ${fmt(sex.body_mass_kg, 1)} kg)` : s.sex],
    [s.mission ? 'First activity' : 'Activity', act ? act.label : s.activity],
    ['HBE', h.preset ? (presetById.get(h.preset) || {}).label || h.preset : (h.mass_kg > 0 ? 'custom' : 'none')],
    ['HBE mass', `${fmt(h.mass_kg, 2)} kg`],
    ['Centre of mass', h.com_m ? `(${h.com_m.map((v) => fmt(v * 100, 1)).join(', ')}) cm` : '—'],
    ['Inertia', h.inertia_kgm2 ? `${h.inertia_kgm2.map((v) => fmt(v, 4)).join(', ')} kg·m²` : 'default'],
    ...(s.mission ? [['Mission', api.missionSummary(s.mission)]] : []),
    ['Strength', `P${fmt(s.strength_percentile, 0)}`],
    ['Fatigue', fat ? `${s.fatigue} (${Math.round(fat.strength_fraction * 100)} % strength)` : s.fatigue],
    ['Fatigue model', s.fatigue_model || '3cc-table1'],
    ['Created', api.fmtTime(r.created_at)],
    ['Started', api.fmtTime(r.started_at)],
  ];
  if (r.finished_at) items.push(['Finished', api.fmtTime(r.finished_at)]);
  return el('dl', { class: 'props' }, ...items.flatMap(([k, v]) => [el('dt', { text: k }), el('dd', { text: v })]));
}

// The key results of a done run: the metrics GET /api/v1/options marks as
// key (core/metric.c's table), with its labels, units and decimals.
function resultsTable(r) {
  const m = r.summary || {};
  const tbody = el('tbody');
  // A mission's own metrics (the options mark them) follow its key results.
  const mine = (x) => x.key || (x.mission && r.setup && r.setup.mission && x.type !== 'string');
  for (const k of (OPT.metrics || []).filter(mine)) {
    tbody.append(el('tr', {},
      el('th', { scope: 'row', text: k.label }),
      el('td', { class: 'num', id: `last-${k.name}`, text: fmt(m[k.name], k.digits) }),
      el('td', { text: k.unit })));
  }
  const t = el('table', { class: 'data results' },
    el('thead', {}, el('tr', {}, el('th', { scope: 'col', text: 'Result' }), el('th', { scope: 'col', class: 'num', text: 'Value' }), el('th', { scope: 'col', text: 'Unit' }))),
    tbody);
  const frag = document.createDocumentFragment();
  frag.append(t);
  if (m.warnings && m.warnings.length) frag.append(el('p', { class: 'hint', text: `Warnings: ${m.warnings.join('; ')}` }));
  return frag;
}

// ---------------------------------------------------------------------------
// Mission timeline: a done mission's quantities against mission time
// ---------------------------------------------------------------------------

// The shown timeline: its run, the document and the charts (window.htatTimeline
// for the tests); pinned once the user chose a run with its Timeline button.
const tl = { id: null, run: null, doc: null, charts: [], pinned: false, chosen: null };
window.htatTimeline = tl;

// The quantity checkboxes, once: the options' timeline columns grouped by
// direction (timeline.js), the default groups ticked.
function timelineGroups(doc) {
  const cols = OPT.timeline || (doc ? doc.columns.map(({ name, unit, label }) => ({ name, unit, label })) : []);
  return timeline.quantityGroups({ timeline: cols });
}

function renderQuantityPicks(groups) {
  const box = $('timeline-quantities');
  if (!tl.chosen) tl.chosen = new Set(timeline.DEFAULT_GROUPS.filter((k) => groups.some((g) => g.key === k)));
  box.replaceChildren(...groups.map((g) => el('label', { class: 'check', for: `tlq-${g.key}` },
    el('input', { type: 'checkbox', id: `tlq-${g.key}`, value: g.key, checked: tl.chosen.has(g.key),
      onchange: (e) => { if (e.target.checked) tl.chosen.add(g.key); else tl.chosen.delete(g.key); drawTimeline(); } }),
    ` ${g.unit ? `${g.label} (${g.unit})` : g.label}`)));
}

async function showTimeline(run, pinned = false) {
  tl.pinned = tl.pinned || pinned;
  tl.id = run.id;
  tl.run = run;
  const card = $('mission-timeline');
  card.hidden = false;
  $('timeline-about').replaceChildren(`Run ${run.id}${run.label ? ` “${run.label}”` : ''} · ${summarize(run.setup)}. `,
    'One point per macro step; dashed lines mark where a segment begins. ',
    el('a', { href: api.timelineCsvUrl(run.id), download: `timeline-${run.id}.csv`, text: 'timeline.csv' }));
  setStatus($('timeline-status'), `Loading the timeline of run ${run.id}…`, '');
  let doc;
  try {
    doc = await api.timeline(run.id);
  } catch (err) {
    if (tl.id !== run.id) return;
    const why = err instanceof api.ApiError && err.status === 404 ? 'this run has no timeline (not a mission, or an htatd without timelines)'
      : err instanceof api.ApiError && err.status === 409 ? 'the run is not done yet' : (err.message || String(err));
    tl.doc = null;
    drawTimeline();
    setStatus($('timeline-status'), `No timeline for run ${run.id}: ${why}.`, 'error');
    return;
  }
  if (tl.id !== run.id) return;
  tl.doc = doc;
  renderQuantityPicks(timelineGroups(doc));
  drawTimeline();
  setStatus($('timeline-status'), `Run ${run.id}: ${doc.rows} rows over ${api.fmtDuration((timeline.values(doc, 'time_s') || [0]).slice(-1)[0])}.`, 'ok');
}

function drawTimeline() {
  for (const c of tl.charts) c.chart.destroy();
  tl.charts = [];
  const box = $('timeline-plots');
  box.replaceChildren();
  if (!tl.doc || !window.Chart) return;
  const missions = [{ run: tl.run, tl: tl.doc }];
  for (const g of timelineGroups(tl.doc).filter((x) => tl.chosen.has(x.key))) {
    const canvas = el('canvas', { role: 'img', 'aria-label': `${g.label} over the mission of run ${tl.run.id}` });
    const wrap = el('div', { class: 'timeline-plot', id: `timeline-${g.key}` }, el('div', { class: 'timeline-canvas' }, canvas));
    box.append(wrap);
    tl.charts.push({ group: g.key, chart: timeline.makeChart(canvas, g, missions), canvas });
  }
}

// ---------------------------------------------------------------------------
// The animation of the activity (canvas, requestAnimationFrame)
// ---------------------------------------------------------------------------

const framesCache = new Map();  // "activity|sex|com" -> Promise of the frames document
function getFrames(activity, sex, com) {
  const k = `${activity}|${sex}|${com ? com.join(',') : ''}`;
  if (!framesCache.has(k)) {
    const p = api.frames(activity, sex, com);
    p.catch(() => framesCache.delete(k));   // try again next time
    framesCache.set(k, p);
  }
  return framesCache.get(k);
}

const animations = new Set();   // the animations that are playing
let rafId = 0;

function tick(now) {
  rafId = 0;
  for (const a of animations) a.draw(now);
  if (animations.size) rafId = requestAnimationFrame(tick);
}
function wake() { if (!rafId && animations.size) rafId = requestAnimationFrame(tick); }

const reducedMotion = window.matchMedia && window.matchMedia('(prefers-reduced-motion: reduce)').matches;

const COLORS = { torso: '#9aa7b5', neck: '#1f5fa8', joint: '#17497f', head: '#f1d9c4', headLine: '#8a6d55', hbe: '#d2691e', text: '#3b4654', grid: '#e6eaef' };

// One canvas playing the frames of an activity for a subject and an HBE
// centre of mass: the torso below T1, the chain T1, C7…C1, C0, the head
// (a circle at its centre of mass) and the HBE's centre of mass.
class ActivityAnimation {
  constructor(id, key, setup, hbe) {
    this.key = key;
    this.withHbe = hbe.mass_kg > 0 && Array.isArray(hbe.com_m);
    const act = OPT.activities.find((a) => a.id === setup.activity);
    this.canvas = el('canvas', {
      id, class: 'anim', width: '480', height: '360', role: 'img',
      'aria-label': `Animation of ${act ? act.label : setup.activity} (${setup.sex}), sagittal plane, anterior to the right`,
    });
    this.status = el('span', { class: 'hint', text: 'Loading the kinematics…' });
    this.button = el('button', { type: 'button', class: 'btn-small', 'aria-pressed': 'false', text: 'Pause', onclick: () => this.toggle() });
    this.node = el('div', { class: 'anim-wrap' }, this.canvas,
      el('div', { class: 'anim-bar' }, this.status, this.button),
      el('p', { class: 'anim-legend' },
        el('span', { class: 'sw', style: `background:${COLORS.torso}` }), 'torso ',
        el('span', { class: 'sw', style: `background:${COLORS.neck}` }), 'neck T1–C0 ',
        el('span', { class: 'sw', style: `background:${COLORS.head};border:1px solid ${COLORS.headLine}` }), 'head ',
        this.withHbe ? el('span', { class: 'sw', style: `background:${COLORS.hbe}` }) : null,
        this.withHbe ? 'HBE centre of mass' : ''));
    this.data = null;
    this.t0 = performance.now();
    this.paused = reducedMotion;    // people who asked for less motion start it themselves
    this.pausedAt = 0;
    if (this.paused) { this.button.textContent = 'Play'; this.button.setAttribute('aria-pressed', 'true'); }
    getFrames(setup.activity, setup.sex, this.withHbe ? hbe.com_m : null).then((d) => {
      if (this.stopped) return;
      this.prepare(d);
      this.status.textContent = `${d.frames.length} frames, ${fmt((d.frames.length - 1) * d.dt_s, 2)} s loop`;
      animations.add(this);
      this.draw(performance.now());
      wake();
    }).catch((err) => {
      this.status.textContent = `No animation: ${err.message || err}`;
    });
  }

  // Index the points, follow the subject (T1 at x = 0) and fit the whole
  // movement into the canvas with one scale for x and y.
  prepare(d) {
    const P = (name) => d.points.indexOf(name);
    this.iT1 = P('T1'); this.iC0 = P('C0'); this.iHead = P('head'); this.iHbe = P('hbe');
    // The chain T1, C7, ..., C1, C0 in the order the server lists it.
    this.chain = d.points.map((n, i) => [n, i]).filter(([n]) => n === 'T1' || n === 'C0' || /^C[1-7]$/.test(n)).map(([, i]) => i);
    this.frames = d.frames.map((f) => {
      const x0 = f.xy[this.iT1][0];
      return f.xy.map(([x, y]) => [x - x0, y]);
    });
    this.dt = d.dt_s > 0 ? d.dt_s : 1 / 30;
    this.n = this.frames.length;
    this.stature = d.stature_m || 1.7;
    this.headR = 0.055 * this.stature;   // about the skull's half-length
    // The trunk hangs below T1 when upright; when lying (the neck chain more
    // horizontal than vertical) it runs posterior from T1.
    const f0 = this.frames[0];
    const dx = f0[this.iC0][0] - f0[this.iT1][0], dy = f0[this.iC0][1] - f0[this.iT1][1];
    this.torsoDir = Math.abs(dx) > Math.abs(dy) ? [-1, 0] : [0, -1];
    let minX = Infinity, maxX = -Infinity, minY = Infinity, maxY = -Infinity;
    for (const f of this.frames) {
      for (const [x, y] of f) { minX = Math.min(minX, x); maxX = Math.max(maxX, x); minY = Math.min(minY, y); maxY = Math.max(maxY, y); }
      const [tx, ty] = f[this.iT1];
      const trunkLen = 0.12;   // show a piece of the trunk
      minX = Math.min(minX, tx + this.torsoDir[0] * trunkLen); minY = Math.min(minY, ty + this.torsoDir[1] * trunkLen);
    }
    const h = this.headR * 1.15;  // room for the head circle
    minX -= h; maxX += h; minY -= h * 0.3; maxY += h;
    // At least 30 cm of view, centred, so a still posture is not blown up.
    const grow = (lo, hi, want) => { const c = (lo + hi) / 2, w = Math.max(hi - lo, want); return [c - w / 2, c + w / 2]; };
    [minX, maxX] = grow(minX, maxX, 0.3);
    [minY, maxY] = grow(minY, maxY, 0.3);
    this.box = { minX, maxX, minY, maxY };
    this.data = d;
  }

  toggle() {
    const now = performance.now();
    if (this.paused) { this.t0 += now - this.pausedAt; this.paused = false; this.button.textContent = 'Pause'; this.button.setAttribute('aria-pressed', 'false'); }
    else { this.pausedAt = now; this.paused = true; this.button.textContent = 'Play'; this.button.setAttribute('aria-pressed', 'true'); }
    this.draw(now);
    wake();
  }

  stop() { this.stopped = true; animations.delete(this); }

  // The points at time t (s) into the loop, interpolated between frames.
  pose(t) {
    if (this.n === 1) return this.frames[0];
    const period = (this.n - 1) * this.dt;
    const s = ((t % period) + period) % period;
    const f = s / this.dt, i = Math.min(this.n - 2, Math.floor(f)), a = f - i;
    const A = this.frames[i], B = this.frames[i + 1];
    return A.map(([x, y], k) => [x + (B[k][0] - x) * a, y + (B[k][1] - y) * a]);
  }

  draw(now) {
    if (!this.data || !this.canvas.isConnected) return;
    const cv = this.canvas;
    // Match the canvas to its displayed size (sharp on every screen).
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(1, Math.round(cv.clientWidth * dpr)), h = Math.max(1, Math.round(cv.clientHeight * dpr));
    if (w < 40 || h < 40) return;   // not laid out (yet)
    if (cv.width !== w || cv.height !== h) { cv.width = w; cv.height = h; }
    const ctx = cv.getContext('2d');
    const t = ((this.paused ? this.pausedAt : now) - this.t0) / 1000;
    const pts = this.pose(t);
    const { minX, maxX, minY, maxY } = this.box;
    const pad = 12 * dpr;
    const scale = Math.min((w - 2 * pad) / (maxX - minX), (h - 2 * pad) / (maxY - minY));
    const ox = (w - (maxX - minX) * scale) / 2, oy = (h - (maxY - minY) * scale) / 2;
    const X = (x) => ox + (x - minX) * scale;
    const Y = (y) => h - oy - (y - minY) * scale;

    ctx.clearRect(0, 0, w, h);
    ctx.fillStyle = '#f8fafc';
    ctx.fillRect(0, 0, w, h);
    // A 5 cm grid that moves with the subject's height, not with x.
    ctx.strokeStyle = COLORS.grid; ctx.lineWidth = 1;
    ctx.beginPath();
    for (let gx = Math.ceil(minX / 0.05) * 0.05; gx <= maxX; gx += 0.05) { ctx.moveTo(X(gx), 0); ctx.lineTo(X(gx), h); }
    for (let gy = Math.ceil(minY / 0.05) * 0.05; gy <= maxY; gy += 0.05) { ctx.moveTo(0, Y(gy)); ctx.lineTo(w, Y(gy)); }
    ctx.stroke();

    const [tx, ty] = pts[this.iT1];
    // Torso: a broad line from T1 down (or back) off the canvas.
    ctx.lineCap = 'round';
    ctx.strokeStyle = COLORS.torso;
    ctx.lineWidth = Math.max(4, 0.06 * scale);
    ctx.beginPath();
    ctx.moveTo(X(tx), Y(ty));
    ctx.lineTo(X(tx + this.torsoDir[0] * 0.6), Y(ty + this.torsoDir[1] * 0.6));
    ctx.stroke();

    // Head: a circle around its centre of mass, linked to C0.
    if (this.iHead >= 0) {
      const [hx, hy] = pts[this.iHead];
      ctx.fillStyle = COLORS.head; ctx.strokeStyle = COLORS.headLine; ctx.lineWidth = 1.5 * dpr;
      ctx.beginPath(); ctx.arc(X(hx), Y(hy), this.headR * scale, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
      if (this.iC0 >= 0) {
        ctx.beginPath(); ctx.moveTo(X(pts[this.iC0][0]), Y(pts[this.iC0][1])); ctx.lineTo(X(hx), Y(hy)); ctx.stroke();
      }
      ctx.fillStyle = COLORS.headLine;
      ctx.beginPath(); ctx.arc(X(hx), Y(hy), 2.5 * dpr, 0, 2 * Math.PI); ctx.fill();
    }

    // Neck: T1, C7 ... C1, C0 with a dot per joint.
    ctx.strokeStyle = COLORS.neck; ctx.lineWidth = 3 * dpr; ctx.lineJoin = 'round';
    ctx.beginPath();
    this.chain.forEach((i, k) => { const [x, y] = pts[i]; if (k) ctx.lineTo(X(x), Y(y)); else ctx.moveTo(X(x), Y(y)); });
    ctx.stroke();
    ctx.fillStyle = COLORS.joint;
    for (const i of this.chain) { ctx.beginPath(); ctx.arc(X(pts[i][0]), Y(pts[i][1]), 3 * dpr, 0, 2 * Math.PI); ctx.fill(); }

    // HBE centre of mass: a diamond, tied to the head's.
    if (this.withHbe && this.iHbe >= 0) {
      const [bx, by] = pts[this.iHbe];
      if (this.iHead >= 0) {
        ctx.strokeStyle = COLORS.hbe; ctx.lineWidth = 1.5 * dpr; ctx.setLineDash([4 * dpr, 3 * dpr]);
        ctx.beginPath(); ctx.moveTo(X(pts[this.iHead][0]), Y(pts[this.iHead][1])); ctx.lineTo(X(bx), Y(by)); ctx.stroke();
        ctx.setLineDash([]);
      }
      const r = 6 * dpr;
      ctx.fillStyle = COLORS.hbe;
      ctx.beginPath(); ctx.moveTo(X(bx), Y(by) - r); ctx.lineTo(X(bx) + r, Y(by)); ctx.lineTo(X(bx), Y(by) + r); ctx.lineTo(X(bx) - r, Y(by)); ctx.closePath(); ctx.fill();
    }

    // Labels: T1 and C0, the time, a 10 cm scale bar.
    ctx.fillStyle = COLORS.text;
    ctx.font = `${11 * dpr}px system-ui, sans-serif`;
    ctx.textBaseline = 'middle';
    ctx.fillText('T1', X(tx) + 7 * dpr, Y(ty));
    if (this.iC0 >= 0) ctx.fillText('C0', X(pts[this.iC0][0]) + 7 * dpr, Y(pts[this.iC0][1]));
    const period = Math.max(this.dt, (this.n - 1) * this.dt);
    const tl = ((t % period) + period) % period;
    ctx.textBaseline = 'alphabetic';
    ctx.fillText(`t = ${tl.toFixed(2)} s`, 8 * dpr, h - 8 * dpr);
    const bar = 0.1 * scale;
    ctx.fillRect(w - 10 * dpr - bar, h - 14 * dpr, bar, 3 * dpr);
    ctx.textAlign = 'right';
    ctx.fillText('10 cm', w - 10 * dpr, h - 18 * dpr);
    ctx.textAlign = 'left';
    ctx.fillText('anterior →', 8 * dpr, 16 * dpr);
  }
}

// ---------------------------------------------------------------------------
// Start
// ---------------------------------------------------------------------------

let initialized = false;

async function main() {
  try {
    OPT = await api.options();
  } catch (err) {
    setStatus($('form-status'), `Cannot load the options from htatd: ${err.message || err}`, 'error');
    return;
  }
  buildForm();
  try {
    await reload(lastSeq);
    setLive(true);
  } catch (err) {
    setLive(false, err);
  }
  initialized = true;
  // Live: every change by SSE; a reset (or the polling fallback) reloads.
  api.watch(onChange, scheduleReload);
}

main();
