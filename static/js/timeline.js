// timeline.js -- a done mission's timeline on the page (GET
// /api/v1/simulations/{id}/timeline: one row per macro step), shared by the
// Simulation page (the last completed mission) and the Analysis page
// (several missions overlaid): which quantities there are (the options'
// `timeline` columns, with their labels, units and decimals), grouped so
// that a quantity of both directions (extension and flexion) shares one
// plot; the Chart.js line plot of one group against mission time in minutes
// with the segment boundaries marked.  It spells no summary metric: every
// column it plots comes from the options and the timeline itself.
//
// Chart.js 3.9.1 is window.Chart (a classic <script> before the modules).

import { whiteBackground } from './dom.js';

// Columns that are not quantities: the time axis, the segment index, the
// activity's name and the macro step's length.
const NOT_QUANTITIES = new Set(['time_s', 'segment', 'activity', 'step_s']);

// A direction word in a column's name and label (extension, flexion,
// extensor, flexor): columns equal but for it are one quantity.
const DIRECTION = /(^|_)(extension|flexion|extensor|flexor)(?=_|$)/;
const DIRECTION_WORD = /\s*\b(extension|flexion|extensor|flexor)\b\s*/i;

// The groups a done mission's timeline is shown in by default: the strength
// left in both directions, the peak effort in both directions and the T1–C7
// impulse per minute (the mission timeline's).
export const DEFAULT_GROUPS = ['strength_fraction', 'effort_peak', 't1c7_impulse_per_min_Ns'];

// A colour-blind-safe palette (Okabe & Ito), as on the Analysis page.
export const PALETTE = ['#0072b2', '#e69f00', '#009e73', '#d55e00', '#cc79a7', '#56b4e9',
  '#f0e442', '#000000', '#7f7f7f', '#8c564b'];

// The quantity groups of the options' timeline columns ([{name, unit,
// label, digits}]): [{key, label, unit, columns: [column]}], in the
// options' order.
export function quantityGroups(opt) {
  const cols = ((opt && opt.timeline) || []).filter((c) => !NOT_QUANTITIES.has(c.name));
  const groups = [];
  for (const c of cols) {
    const key = c.name.replace(DIRECTION, '').replace(/^_+/, '') || c.name;
    let g = groups.find((x) => x.key === key && x.unit === c.unit);
    if (!g) {
      const bare = c.label.replace(DIRECTION_WORD, ' ').replace(/\s+,/, ',').replace(/\s+/g, ' ').trim();
      const label = DIRECTION.test(c.name) ? bare.charAt(0).toUpperCase() + bare.slice(1) : c.label;
      g = { key, label, unit: c.unit || '', columns: [] };
      groups.push(g);
    }
    g.columns.push(c);
  }
  return groups;
}

// The direction of a column for a legend ("extension"), or "".
export function directionOf(column) {
  const m = DIRECTION.exec(column.name);
  return m ? m[2] : '';
}

// A timeline's column by name: its values, or null.
export function values(tl, name) {
  const c = tl && tl.columns && tl.columns.find((x) => x.name === name);
  return c ? c.values : null;
}

// Mission time in minutes, one per row.
export const minutes = (tl) => (values(tl, 'time_s') || []).map((t) => t / 60);

// Where the segments begin: [{x (min), segment, activity}], the first at 0.
export function segmentStarts(tl) {
  const t = values(tl, 'time_s') || [], seg = values(tl, 'segment') || [], act = values(tl, 'activity') || [];
  const out = [];
  for (let i = 0; i < t.length; i++) {
    if (i === 0 || seg[i] !== seg[i - 1]) out.push({ x: t[i] / 60, segment: seg[i], activity: act[i] });
  }
  return out;
}

const withUnit = (label, unit) => (unit ? `${label} (${unit})` : label);

// A Chart.js plugin: a dashed vertical line at every segment boundary
// (options.plugins.htatSegments.lines: [{x, colour, label}]), the segment's
// activity written beside it.
const segmentLines = {
  id: 'htatSegments',
  afterDatasetsDraw(chart, _args, o) {
    const lines = (o && o.lines) || [];
    const { ctx, chartArea: a, scales: { x } } = chart;
    if (!a || !x) return;
    ctx.save();
    ctx.font = '11px system-ui, sans-serif';
    ctx.textBaseline = 'top';
    for (const l of lines) {
      const px = x.getPixelForValue(l.x);
      if (!(px >= a.left - 0.5 && px <= a.right + 0.5)) continue;
      ctx.strokeStyle = l.colour || '#566373';
      ctx.setLineDash([4, 3]);
      ctx.lineWidth = 1;
      if (l.x > 0) { ctx.beginPath(); ctx.moveTo(px, a.top); ctx.lineTo(px, a.bottom); ctx.stroke(); }
      if (l.label) { ctx.fillStyle = l.colour || '#3b4654'; ctx.fillText(l.label, px + 3, a.top + 2 + (l.row || 0) * 12); }
    }
    ctx.restore();
  },
};

// The datasets of one group over missions [{run, tl, colour}]: one line
// per mission and column (solid for the first direction, dashed for the
// other), one point per timeline row (null where a value is missing).
export function groupDatasets(group, missions, { runLabel = null } = {}) {
  const out = [];
  for (const [mi, m] of missions.entries()) {
    const x = minutes(m.tl);
    group.columns.forEach((c, ci) => {
      const v = values(m.tl, c.name);
      if (!v) return;
      const dir = directionOf(c);
      const parts = [runLabel ? runLabel(m.run) : '', group.columns.length > 1 ? (dir || c.label) : ''].filter(Boolean);
      const colour = m.colour || PALETTE[(missions.length > 1 ? mi : ci) % PALETTE.length];
      out.push({
        label: parts.join(' · ') || c.label,
        data: x.map((t, i) => ({ x: t, y: typeof v[i] === 'number' ? v[i] : null })),
        borderColor: colour, backgroundColor: colour,
        borderDash: ci ? [6, 4] : [], borderWidth: 2, pointRadius: 1.5, pointHoverRadius: 4,
        showLine: true, spanGaps: false, htatRun: m.run.id, htatColumn: c.name,
      });
    });
  }
  return out;
}

// The segment boundaries of missions for the plugin: one mission's carry
// their activities, several missions' their run colours.
export function boundaryLines(missions) {
  const lines = [];
  for (const [mi, m] of missions.entries()) {
    for (const s of segmentStarts(m.tl)) {
      lines.push({ x: s.x, colour: missions.length > 1 ? (m.colour || PALETTE[mi % PALETTE.length]) : '#566373',
        label: missions.length > 1 ? '' : s.activity, row: s.segment % 2 });
    }
  }
  return lines;
}

// A line plot of one quantity group on canvas against mission time (min).
export function makeChart(canvas, group, missions, { title, runLabel } = {}) {
  const Chart = window.Chart;
  const yTitle = withUnit(group.label, group.unit);
  return new Chart(canvas, {
    type: 'line',
    data: { datasets: groupDatasets(group, missions, { runLabel }) },
    options: {
      animation: false,
      responsive: true,
      maintainAspectRatio: false,
      parsing: false,
      interaction: { mode: 'nearest', intersect: false },
      plugins: {
        title: { display: true, text: title || `${group.label} over the mission` },
        legend: { display: true, position: 'bottom' },
        htatSegments: { lines: boundaryLines(missions) },
      },
      scales: {
        x: { type: 'linear', title: { display: true, text: 'Mission time (min)' } },
        y: { type: 'linear', title: { display: true, text: yTitle } },
      },
    },
    plugins: [whiteBackground, segmentLines],
  });
}
