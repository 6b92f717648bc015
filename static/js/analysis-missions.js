// analysis-missions.js -- two views of the Analysis page over the runs loaded
// in Active Simulations (analysis.js owns the table and calls runsChanged()):
//
//   Mission timelines: the done missions' timelines (GET
//     /api/v1/simulations/{id}/timeline) overlaid, one plot per chosen
//     quantity against mission time, one line per mission (js/timeline.js).
//   Fatigue and effort: for the loaded runs, a load metric (the
//     T1–C7 impulse by default) beside an effort metric (the share of the
//     available strength used), both against a setup parameter (the
//     fatigue level by default), one line per group.  The effort metrics
//     are the options' metrics of group "effort" (core's metric table,
//     GET /api/v1/options' metrics[].group; the page spells no metric
//     name); the load metric is any other, by default the first key one
//     of group "load".
//
// Exposes window.htatMissionPlots = {timelines: [{group, chart}], load, effort}
// for the browser tests.

import * as api from './api.js';
import * as timeline from './timeline.js';
import { $, el, whiteBackground } from './dom.js';

const withUnit = (label, unit) => (unit ? `${label} (${unit})` : label);
const runName = (run) => (run.label ? `Run ${run.id} · ${run.label}` : `Run ${run.id}`);
const errText = (e) => (e instanceof api.ApiError ? `${e.message} (HTTP ${e.status})` : String(e.message || e));

function status(node, text, isError = false) {
  node.textContent = text;
  node.classList.toggle('is-error', isError);
}

export function missionViews(state) {
  const out = { timelines: [], load: null, effort: null };
  window.htatMissionPlots = out;
  const opt = state.options;
  const cache = new Map();          // run id -> Promise of its timeline
  const timelineOf = (id) => {
    if (!cache.has(id)) {
      const p = api.timeline(id);
      p.catch(() => cache.delete(id));
      cache.set(id, p);
    }
    return cache.get(id);
  };

  // ---- Mission timelines ----

  let chosen = null;                // the ticked quantity groups
  let groups = [];
  let drawSeq = 0;

  const missions = () => [...state.runs.values()].filter((r) => r.setup && r.setup.mission);

  function renderPicks(cols) {
    groups = timeline.quantityGroups({ timeline: cols });
    if (!chosen) chosen = new Set(timeline.DEFAULT_GROUPS.filter((k) => groups.some((g) => g.key === k)));
    $('mt-quantities').replaceChildren(...groups.map((g) => el('label', { class: 'check', for: `mtq-${g.key}` },
      el('input', { type: 'checkbox', id: `mtq-${g.key}`, value: g.key, checked: chosen.has(g.key),
        onchange: (e) => { if (e.target.checked) chosen.add(g.key); else chosen.delete(g.key); drawTimelines(); } }),
      ` ${withUnit(g.label, g.unit)}`)));
  }

  async function drawTimelines() {
    const seq = ++drawSeq;
    const list = missions();
    const st = $('mt-status');
    if (!list.length) {
      clearTimelines();
      status(st, 'No done mission is loaded: load missions above (by batch or ids).');
      return;
    }
    status(st, `Loading ${list.length} timeline${list.length === 1 ? '' : 's'}…`);
    const got = [], bad = [];
    for (const run of list) {
      try { got.push({ run, tl: await timelineOf(run.id) }); } catch (e) { bad.push(`run ${run.id}: ${errText(e)}`); }
    }
    if (seq !== drawSeq) return;
    got.forEach((m, i) => { m.colour = timeline.PALETTE[i % timeline.PALETTE.length]; });
    if (!groups.length && got.length) renderPicks(opt.timeline || got[0].tl.columns.map(({ name, unit, label }) => ({ name, unit, label })));
    clearTimelines();
    if (got.length && window.Chart) {
      for (const g of groups.filter((x) => chosen.has(x.key))) {
        const canvas = el('canvas', { role: 'img', 'aria-label': `${g.label} over the missions of runs ${got.map((m) => m.run.id).join(', ')}` });
        $('mt-plots').append(el('div', { class: 'timeline-plot', id: `mt-${g.key}` }, el('div', { class: 'timeline-canvas' }, canvas)));
        out.timelines.push({ group: g.key, chart: timeline.makeChart(canvas, g, got, { runLabel: runName }), canvas });
      }
    }
    status(st, `${got.length} mission${got.length === 1 ? '' : 's'}: ${got.map((m) => runName(m.run)).join('; ')}.` +
      (bad.length ? ` No timeline for ${bad.join('; ')}.` : ''), bad.length > 0 && !got.length);
  }

  function clearTimelines() {
    for (const p of out.timelines) p.chart.destroy();
    out.timelines.length = 0;
    $('mt-plots').replaceChildren();
  }

  if (opt.timeline) renderPicks(opt.timeline);

  // ---- Fatigue and effort ----

  const real = (opt.metrics || []).filter((m) => m.type !== 'string');
  const isEffort = (m) => m.group === 'effort';
  const efforts = real.filter(isEffort);
  const loads = real.filter((m) => !isEffort(m));
  const load0 = loads.find((m) => m.key && m.group === 'load') || loads.find((m) => m.group === 'load') || loads[0] || {};
  const PARAMS = [
    { id: 'fatigue', label: 'Fatigue level', cat: opt.fatigue_levels.map((f) => f.id), get: (s) => s.fatigue },
    { id: 'strength_percentile', label: 'Strength percentile', get: (s) => s.strength_percentile },
    { id: 'hbe.mass_kg', label: 'HBE mass', unit: 'kg', get: (s) => s.hbe && s.hbe.mass_kg },
    { id: 'sex', label: 'Sex', cat: opt.sexes.map((x) => x.id), get: (s) => s.sex },
    { id: 'activity', label: 'Activity', cat: opt.activities.map((a) => a.id), get: (s) => s.activity },
  ];
  const GROUPS = [{ id: 'none', label: 'No grouping' }, ...PARAMS.filter((p) => p.cat),
    { id: 'hbe.preset', label: 'HBE preset', get: (s) => (s.hbe && s.hbe.preset) || 'custom' }];
  const fill = (sel, items, value) => { sel.replaceChildren(...items.map(([v, t]) => new Option(t, v))); if (value) sel.value = value; };
  fill($('fe-x'), PARAMS.map((p) => [p.id, withUnit(p.label, p.unit)]), 'fatigue');
  fill($('fe-group'), GROUPS.map((g) => [g.id, g.label]), 'sex');
  fill($('fe-load'), loads.map((m) => [m.name, withUnit(m.label, m.unit)]), load0.name);
  fill($('fe-effort'), efforts.map((m) => [m.name, withUnit(m.label, m.unit)]), (efforts.find((m) => m.key) || efforts[0] || {}).name);
  for (const id of ['fe-x', 'fe-group', 'fe-load', 'fe-effort']) $(id).addEventListener('change', drawEffort);
  $('fe-form').querySelector('fieldset').disabled = efforts.length === 0;
  if (!efforts.length) status($('fe-status'), 'This htatd lists no effort metric in its options.', true);

  // One dataset per group: the mean of its runs at each x, in x's order.
  // Missions are left out: their summary's metrics are those of the last
  // cycle, at the fatigue the mission ends in, not at the setup's level
  // (their timelines show effort over time).
  const ordinary = () => [...state.runs.values()].filter((r) => !(r.setup && r.setup.mission));
  function effortData(metric, xp, gp) {
    const runs = ordinary();
    const rows = runs.map((r) => ({ r, x: xp.get(r.setup || {}), y: r.summary && r.summary[metric], g: gp ? gp.get(r.setup || {}) : '' }))
      .filter((u) => u.x !== undefined && u.x !== null && typeof u.y === 'number' && isFinite(u.y));
    const xs = [...new Set(rows.map((u) => u.x))];
    if (xp.cat) xs.sort((a, b) => xp.cat.indexOf(a) - xp.cat.indexOf(b)); else xs.sort((a, b) => a - b);
    const gs = [...new Set(rows.map((u) => u.g))];
    if (gp && gp.cat) gs.sort((a, b) => gp.cat.indexOf(a) - gp.cat.indexOf(b)); else gs.sort();
    const datasets = gs.map((g, gi) => {
      const colour = timeline.PALETTE[gi % timeline.PALETTE.length];
      const data = [];
      for (const x of xs) {
        const cell = rows.filter((u) => u.g === g && u.x === x);
        if (cell.length) data.push({ x: xp.cat ? String(x) : x, y: cell.reduce((a, u) => a + u.y, 0) / cell.length, runIds: cell.map((u) => u.r.id) });
      }
      return { label: gp ? `${gp.label}: ${g}` : 'All loaded runs', data, borderColor: colour, backgroundColor: colour,
        pointRadius: 4, borderWidth: 2, showLine: true };
    });
    return { datasets, labels: xp.cat ? xs.map(String) : null, n: rows.length };
  }

  function effortChart(canvas, metric, xp, gp, old) {
    if (old) old.destroy();
    const m = real.find((k) => k.name === metric);
    const d = effortData(metric, xp, gp);
    const chart = new window.Chart(canvas, {
      type: 'line',
      data: { labels: d.labels || undefined, datasets: d.datasets },
      options: {
        animation: false, responsive: true, maintainAspectRatio: false,
        plugins: { title: { display: true, text: `${m.label} by ${xp.label.toLowerCase()}` }, legend: { position: 'bottom' } },
        scales: {
          x: d.labels ? { type: 'category', labels: d.labels, offset: true, title: { display: true, text: withUnit(xp.label, xp.unit) } }
            : { type: 'linear', title: { display: true, text: withUnit(xp.label, xp.unit) } },
          y: { type: 'linear', beginAtZero: !m.unit, title: { display: true, text: withUnit(m.label, m.unit) } },
        },
      },
      plugins: [whiteBackground],
    });
    return { chart, n: d.n };
  }

  function drawEffort() {
    if (!efforts.length || !window.Chart) return;
    const xp = PARAMS.find((p) => p.id === $('fe-x').value);
    const gp = GROUPS.find((g) => g.id === $('fe-group').value && g.id !== 'none') || null;
    if (!state.runs.size) {
      if (out.load) { out.load.destroy(); out.load = null; }
      if (out.effort) { out.effort.destroy(); out.effort = null; }
      status($('fe-status'), 'Load some done runs above (e.g. one per fatigue level).');
      return;
    }
    const a = effortChart($('fe-load-canvas'), $('fe-load').value, xp, gp, out.load);
    const b = effortChart($('fe-effort-canvas'), $('fe-effort').value, xp, gp, out.effort);
    out.load = a.chart;
    out.effort = b.chart;
    const nm = state.runs.size - ordinary().length;
    status($('fe-status'), `${b.n} of the ${state.runs.size} loaded runs have the effort metric; each point is the mean of its runs.` +
      (nm ? ` ${nm} mission${nm === 1 ? ' is' : 's are'} left out (see Mission timelines).` : ''));
  }

  return {
    runsChanged() { drawTimelines(); drawEffort(); },
  };
}
