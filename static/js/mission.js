// mission.js -- the Simulation page's mission builder (index.html's
// #mission-set): a table of segments (an activity of the options or an
// uploaded one, "custom:NAME", from activities.js), a duration in minutes, optionally the segment's own HBE: helmet off, a
// preset or another mass at the setup's centre of mass), with add, remove,
// move up and down, the presets "2 h patrol" and "8 h day", and the total
// against the 24 h limit.  readMission() gives the setup's "mission" as the
// API takes it; fieldTarget() maps a refusal naming
// mission.segments[i].<key> onto that row's field.  The server is the
// judge of every value: the page checks only the total and the count, to
// say so before sending.  simulation.js owns the rest of the form.

import * as api from './api.js';
import { uploadedActivities, onUploadedActivities } from './activities.js';
import { $, el } from './dom.js';

// The presets: [activity, minutes, hbe override?].  "8 h day" is a working
// day of a dismounted soldier (docs/user-guide.md "The web page"): a march out, a
// rest with the helmet off, patrols, overwatch lying prone, a meal break,
// a short rush, observation and the march back.
const PRESETS = {
  patrol: { label: '2 h patrol', segments: [['walk', 110], ['stand', 10]] },
  day: {
    label: '8 h day',
    segments: [['walk', 120], ['stand', 15, 'off'], ['walk', 60], ['prone', 30], ['stand', 30, 'off'],
      ['walk', 90], ['run', 5], ['prone', 40], ['stand', 20, 'off'], ['walk', 70]],
  },
};

let OPT = null;
let segments = [];          // [{activity, minutes (text), hbe: 'setup'|'off'|'mass'|'preset:ID', mass (text)}]
let onChange = () => {};

const newSegment = (activity = defaultActivity(), minutes = '60', hbe = 'setup') =>
  ({ activity, minutes: String(minutes), hbe, mass: '' });
const defaultActivity = () => (OPT.activities.some((a) => a.id === 'walk') ? 'walk' : OPT.activities[0].id);

// A segment's activity choices: [id, text], the built-in ones of the
// options, then the uploads the page knows.
const activityChoices = () => [
  ...OPT.activities.map((a) => [a.id, a.id]),
  ...uploadedActivities().map((a) => [a.id, `${a.id} (uploaded)`]),
];

// A new upload: a choice of every segment's select, in place (a choice the
// user is making stays as it is).
function addUpload() {
  if (!OPT) return;
  const choices = activityChoices();
  for (let i = 0; i < segments.length; i++) {
    const sel = $(`seg-${i}-activity`);
    if (!sel) continue;
    for (const [v, t] of choices) {
      if (![...sel.options].some((o) => o.value === v)) sel.append(el('option', { value: v, text: t }));
    }
  }
}

// Build the builder once the options are in; changed() is called after
// every edit (simulation.js updates its Run button).
export function init(options, changed) {
  OPT = options;
  if (changed) onChange = changed;
  for (const [id, p] of Object.entries(PRESETS)) {
    const b = $(`mission-preset-${id}`);
    if (!b) continue;
    const missing = p.segments.filter(([a]) => !OPT.activities.some((x) => x.id === a)).map(([a]) => a);
    b.disabled = missing.length > 0;
    if (missing.length) b.title = `htatd offers no ${missing.join(', ')} activity`;
    b.addEventListener('click', () => applyPreset(id));
  }
  $('mission-add').addEventListener('click', () => {
    const last = segments[segments.length - 1];
    segments.push(newSegment(last ? last.activity : defaultActivity()));
    render(segments.length - 1, 'activity');
  });
  for (const r of document.querySelectorAll('input[name="run-kind"]')) r.addEventListener('change', sync);
  onUploadedActivities(addUpload);
  reset();
}

// Back to a single activity and one empty segment of an hour.
export function reset() {
  segments = [newSegment()];
  const single = $('run-kind-single');
  if (single) single.checked = true;
  render();
  sync();
}

export const active = () => $('run-kind-mission').checked;

// Show the mission table or the single activity.
function sync() {
  const on = active();
  $('mission-set').hidden = !on;
  $('sim-activity').disabled = on;
  $('activity-field').classList.toggle('is-off', on);
  onChange();
}

function applyPreset(id) {
  segments = PRESETS[id].segments.map(([a, m, h]) => newSegment(a, m, h || 'setup'));
  render();
  setStatusLine(`Preset “${PRESETS[id].label}”: ${segments.length} segments.`);
}

function setStatusLine(text) {
  const s = $('mission-status');
  if (s) s.textContent = text;
}

// Total of the typed minutes (numbers only).
function totalMinutes() {
  return segments.reduce((a, g) => { const x = Number(g.minutes); return a + (Number.isFinite(x) && x > 0 ? x : 0); }, 0);
}

// The problem of the mission as a whole the page can see before sending
// (count, total), or ''.
export function courtesyCheck() {
  if (segments.length === 0) return 'add at least one segment';
  if (segments.length > api.MISSION_MAX_SEGMENTS) return `at most ${api.MISSION_MAX_SEGMENTS} segments`;
  if (totalMinutes() * 60 > api.MISSION_MAX_S + 1e-9) {
    return `the segments last ${api.fmtDuration(totalMinutes() * 60)} in all: at most ${api.fmtDuration(api.MISSION_MAX_S)}`;
  }
  return '';
}

function renderTotal() {
  const t = totalMinutes();
  const problem = courtesyCheck();
  $('mission-total').textContent = `Total: ${api.fmtDuration(t * 60)} (${Number(t.toFixed(2))} min) of at most ` +
    `${api.fmtDuration(api.MISSION_MAX_S)}; ${segments.length} of at most ${api.MISSION_MAX_SEGMENTS} segments.`;
  $('mission-total').classList.toggle('is-error', problem !== '');
  $('mission-add').disabled = segments.length >= api.MISSION_MAX_SEGMENTS;
}

// The HBE choices of a segment.
function hbeOptions() {
  return [['setup', 'as set up'], ['off', 'helmet off'],
    ...OPT.hbe_presets.map((p) => [`preset:${p.id}`, `${p.id} (${api.fmtNum(p.mass_kg, 2)} kg)`]),
    ['mass', 'other mass (kg)']];
}

// Redraw the table from the segments; focus (row, control) afterwards.
function render(focusRow = null, focusControl = null) {
  const body = $('mission-body');
  body.replaceChildren(...segments.map((g, i) => row(g, i)));
  renderTotal();
  if (focusRow !== null) {
    const f = $(`seg-${focusRow}-${focusControl}`);
    if (f && !f.disabled) f.focus();
    else if ($(`seg-${focusRow}-activity`)) $(`seg-${focusRow}-activity`).focus();
  }
  onChange();
}

function row(g, i) {
  const n = i + 1;
  const err = (k) => el('p', { class: 'field-error', id: `err-seg-${i}-${k}` });
  const act = el('select', { id: `seg-${i}-activity`, 'aria-label': `Segment ${n}: activity`,
    'aria-describedby': `err-seg-${i}-activity` },
  ...activityChoices().map(([v, t]) => el('option', { value: v, text: t, selected: v === g.activity })));
  act.addEventListener('change', () => { g.activity = act.value; onChange(); });
  const dur = el('input', { type: 'number', id: `seg-${i}-duration`, step: 'any', inputmode: 'decimal',
    value: g.minutes, 'aria-label': `Segment ${n}: duration (min)`, 'aria-describedby': `err-seg-${i}-duration` });
  dur.addEventListener('input', () => { g.minutes = dur.value; renderTotal(); onChange(); });
  const hbe = el('select', { id: `seg-${i}-hbe`, 'aria-label': `Segment ${n}: HBE`, 'aria-describedby': `err-seg-${i}-hbe` },
    ...hbeOptions().map(([v, t]) => el('option', { value: v, text: t, selected: v === g.hbe })));
  const mass = el('input', { type: 'number', id: `seg-${i}-mass`, step: '0.01', min: '0', inputmode: 'decimal',
    value: g.mass, 'aria-label': `Segment ${n}: HBE mass (kg)`, 'aria-describedby': `err-seg-${i}-hbe`,
    placeholder: 'kg' });
  mass.hidden = g.hbe !== 'mass';
  hbe.addEventListener('change', () => { g.hbe = hbe.value; mass.hidden = g.hbe !== 'mass'; if (!mass.hidden) mass.focus(); });
  mass.addEventListener('input', () => { g.mass = mass.value; });
  const btn = (text, label, control, disabled, fn) => el('button', { type: 'button', class: 'btn-small',
    id: `seg-${i}-${control}`, 'aria-label': `${label} segment ${n}`, title: label, text, disabled, onclick: fn });
  return el('tr', { 'data-segment': String(i) },
    el('th', { scope: 'row', class: 'num', text: String(n) }),
    el('td', {}, act, err('activity')),
    el('td', {}, dur, err('duration')),
    el('td', {}, el('div', { class: 'seg-hbe' }, hbe, mass), err('hbe')),
    el('td', { class: 'seg-actions' },
      btn('↑', 'Move up', 'up', i === 0, () => move(i, -1)),
      btn('↓', 'Move down', 'down', i === segments.length - 1, () => move(i, 1)),
      btn('✕', 'Remove', 'remove', segments.length === 1, () => remove(i))));
}

function move(i, d) {
  const j = i + d;
  if (j < 0 || j >= segments.length) return;
  [segments[i], segments[j]] = [segments[j], segments[i]];
  // Keep the keyboard on the button that moved it, unless it is now disabled.
  render(j, d < 0 ? (j === 0 ? 'down' : 'up') : (j === segments.length - 1 ? 'up' : 'down'));
}

function remove(i) {
  segments.splice(i, 1);
  render(Math.min(i, segments.length - 1), 'remove');
}

// A number typed into an input, or null (empty or not a number: the API
// names the field).
function numOf(text) {
  const s = String(text).trim();
  if (s === '') return null;
  const x = Number(s);
  return Number.isFinite(x) ? x : null;
}

// The setup's "mission" as the API takes it.  com_m: the setup's HBE
// centre of mass (m), for a segment of "another mass".
export function readMission(com) {
  return {
    segments: segments.map((g) => {
      const m = numOf(g.minutes);
      const s = { activity: g.activity, [api.SEGMENT_DURATION]: m === null ? null : Math.round(m * 60 * 1e6) / 1e6 };
      if (g.hbe === 'off') s.hbe = { mass_kg: 0 };
      else if (g.hbe.startsWith('preset:')) s.hbe = { preset: g.hbe.slice(7) };
      else if (g.hbe === 'mass') {
        const kg = numOf(g.mass);
        s.hbe = kg === 0 ? { mass_kg: 0 } : { mass_kg: kg, com_m: com };
      }
      return s;
    }),
  };
}

// A refused field's [error element id, input ids], or null when the field
// is not the mission's: "mission.segments[2].<key>" points at row 2.
export function fieldTarget(f) {
  if (f === 'mission' || /^mission\.(segments)?$/.test(f) || (f.startsWith('mission.') && !f.startsWith('mission.segments['))) {
    return ['err-mission', []];
  }
  const m = /^mission\.segments\[(\d+)\](?:\.([a-z_]+))?/.exec(f);
  if (!m) return null;
  const i = Number(m[1]);
  if (!$(`seg-${i}-activity`)) return ['err-mission', []];
  const key = m[2] || '';
  if (key === 'activity') return [`err-seg-${i}-activity`, [`seg-${i}-activity`]];
  if (key === 'hbe') return [`err-seg-${i}-hbe`, [`seg-${i}-hbe`, `seg-${i}-mass`].filter((id) => !$(id).hidden)];
  if (key === api.SEGMENT_DURATION) return [`err-seg-${i}-duration`, [`seg-${i}-duration`]];
  return [`err-seg-${i}-activity`, [`seg-${i}-activity`]];
}

// For the tests and the Run button: the segments as the table holds them.
window.htatMission = { segments: () => segments.map((g) => ({ ...g })) };
