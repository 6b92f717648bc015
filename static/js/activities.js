// activities.js -- the Simulation page's "Upload motion" control (docs/user-guide.md
// "Your own activities"): a user's own OpenSim .sto/.mot is POSTed to
// /api/v1/activities?name=NAME as text/plain; the API's refusal (naming
// the file's line and column) is shown under the control, an accepted file
// becomes a choice "custom:NAME" of the activity select (and is chosen).
// The uploaded activities already stored are added to the select once the
// form is built (simulation.js fills it from GET /api/v1/options, which
// lists only the built-in ones).  The page's other activity choices (the
// mission builder's segment selects, the sweep's activity values) take the
// uploads known here from uploadedActivities() and are told of new ones
// through onUploadedActivities().  Nothing here touches the rest of the form.

import { fetchAuth, getJSON } from './api.js';
import { $ } from './dom.js';

const NAME_MAX = 40;

// The name an upload is stored under: the name field, else the file's base
// name, lower-cased, other characters than [a-z0-9_-] made '-'.
function uploadName(file) {
  const typed = $('motion-name').value.trim();
  const raw = typed || file.name.replace(/\.(sto|mot|txt)$/i, '');
  return typed ? typed : raw.toLowerCase().replace(/[^a-z0-9_-]+/g, '-').replace(/^-+|-+$/g, '').slice(0, NAME_MAX);
}

// The uploads the page knows ({id, name, version, duration_s, ...}, in the
// order they became known) and who wants to hear of a new one.
const uploads = [];
const listeners = [];

// The uploaded activities known to the page, as GET /api/v1/activities
// lists them (a copy).
export const uploadedActivities = () => uploads.slice();

// fn() after every upload that becomes known (stored ones at load, new ones).
export function onUploadedActivities(fn) {
  listeners.push(fn);
}

function remember(a) {
  if (uploads.some((u) => u.id === a.id)) return;
  uploads.push(a);
  for (const fn of listeners) {
    try { fn(a); } catch (e) { console.error(e); }
  }
}

// One uploaded activity as a choice of the select (once), and known to the
// page's other activity choices.
function addChoice(a) {
  remember(a);
  const sel = $('sim-activity');
  if ([...sel.options].some((o) => o.value === a.id)) return;
  const o = document.createElement('option');
  o.value = a.id;
  o.textContent = `${a.id}: uploaded, ${Number(a.duration_s).toFixed(2)} s`;
  o.dataset.custom = '1';
  sel.append(o);
}

function say(text, kind) {
  const err = $('err-motion'), hint = $('hint-motion');
  err.textContent = kind === 'error' ? text : '';
  if (kind !== 'error') hint.textContent = text;
  $('motion-file').setAttribute('aria-invalid', kind === 'error' ? 'true' : 'false');
}

async function upload() {
  const input = $('motion-file');
  const file = input.files && input.files[0];
  if (!file) return;
  const name = uploadName(file);
  say(`Uploading ${file.name} as custom:${name}…`, 'info');
  let r, json = null;
  try {
    const text = await file.text();
    r = await fetchAuth(`/api/v1/activities?name=${encodeURIComponent(name)}`, {
      method: 'POST',
      headers: { 'Content-Type': 'text/plain', Accept: 'application/json' },
      body: text,
    });
    json = await r.json().catch(() => null);
  } catch (e) {
    say(`The upload failed: ${e.message}`, 'error');
    return;
  }
  if (!r.ok) {
    const detail = json && json.detail ? json.detail : `HTTP ${r.status}`;
    say(`${file.name} was refused: ${detail}`, 'error');
    return;
  }
  addChoice(json);
  const sel = $('sim-activity');
  sel.value = json.id;
  sel.dispatchEvent(new Event('change'));
  say(`${json.id} (version ${json.version}, ${Number(json.duration_s).toFixed(2)} s) is an activity choice now.`, 'ok');
  input.value = '';
}

// The stored uploads, once simulation.js has filled the select.
async function loadStored() {
  try {
    const d = await getJSON('/api/v1/activities');
    for (const a of d.items || []) if (a.kind === 'custom') addChoice(a);
  } catch { /* the built-in choices stay; the upload still works */ }
}

function init() {
  if (!$('motion-file')) return;
  $('motion-file').addEventListener('change', upload);
  const all = $('setup-all');
  if (!all.disabled) { loadStored(); return; }
  const mo = new MutationObserver(() => {
    if (!all.disabled) { mo.disconnect(); loadStored(); }
  });
  mo.observe(all, { attributes: true, attributeFilter: ['disabled'] });
}

init();
