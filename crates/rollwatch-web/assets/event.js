// rollwatch event page (rollwatch-web --fleet): one event of a tractor's black box,
// fetched from its bridge by the office server, drawn as `rollwatch events plot`
// draws it — β, β_eff and β1 against time above, the margin and the level below,
// every trigger a vertical line with its name.
'use strict';

(() => {
  const $ = (id) => document.getElementById(id);
  const SVG = 'http://www.w3.org/2000/svg';
  const LEVEL = ['OK', 'CAUTION', 'WARNING', 'DANGER', 'FAULT', 'SETTLING'];
  const LEVEL_COLOUR = ['#00a040', '#d0b000', '#ff8f00', '#e00000', '#c000c0', '#1e5cff'];
  const stats = { state: 'loading', rows: 0, triggers: 0, lines: 0 };
  window.rollwatchEvent = stats;

  function el(name, attrs, parent) {
    const e = document.createElementNS(SVG, name);
    for (const k in attrs) e.setAttribute(k, attrs[k]);
    if (parent) parent.appendChild(e);
    return e;
  }

  function text(parent, x, y, words, attrs) {
    const t = el('text', Object.assign({ x, y, 'font-size': 14 }, attrs || {}), parent);
    t.textContent = words;
    return t;
  }

  // Polylines of (x, y) split where a value is null (blind).
  function lines(parent, rows, col, sx, sy, colour) {
    let pts = [];
    const flush = () => {
      if (pts.length > 1) {
        el('polyline', { points: pts.join(' '), fill: 'none', stroke: colour, 'stroke-width': 2, class: 'series' }, parent);
        stats.lines++;
      }
      pts = [];
    };
    for (const r of rows) {
      if (r[col] === null || r[0] === null) { flush(); continue; }
      pts.push(sx(r[0]).toFixed(1) + ',' + sy(r[col]).toFixed(1));
    }
    flush();
  }

  function draw(ev) {
    const svg = $('event-plot');
    svg.textContent = '';
    const rows = ev.rows || [];
    const W = 1000, L = 70, R = 20;
    const top = { y0: 20, y1: 340 }, low = { y0: 380, y1: 560 };
    const most = (xs, floor) => xs.reduce((m, v) => (typeof v === 'number' && v > m ? v : m), floor);
    const tMax = most(rows.map((r) => r[0]), 1);
    const sx = (t) => L + (t / tMax) * (W - L - R);
    const angles = rows.flatMap((r) => [r[1], r[2], r[3]]).filter((v) => typeof v === 'number');
    const aMax = Math.min(180, Math.ceil(most(angles, 10) / 10) * 10);
    const sa = (v) => top.y1 - (v / aMax) * (top.y1 - top.y0);
    const margins = rows.map((r) => r[4]).filter((v) => typeof v === 'number');
    const mMax = most(margins.map(Math.abs), 5);
    const sm = (v) => (low.y0 + low.y1) / 2 - (v / mMax) * ((low.y1 - low.y0) / 2);
    // Frames and grids.
    for (const p of [top, low]) {
      el('rect', { x: L, y: p.y0, width: W - L - R, height: p.y1 - p.y0, fill: 'none', stroke: '#444' }, svg);
    }
    // Round steps: at most eight lines of slope, five or so of time.
    const step = [5, 10, 15, 30, 45, 60].find((d) => aMax / d <= 8) || 90;
    for (let v = 0; v <= aMax + 1e-9; v += step) {
      el('line', { x1: L, x2: W - R, y1: sa(v), y2: sa(v), stroke: '#ddd' }, svg);
      text(svg, L - 8, sa(v) + 5, v.toFixed(0) + '\u00b0', { 'text-anchor': 'end' });
    }
    const tStep = [0.5, 1, 2, 5, 10, 15, 30, 60, 120, 300].find((d) => tMax / d <= 6) || 600;
    for (let t = 0; t <= tMax + 1e-9; t += tStep) {
      text(svg, sx(t), low.y1 + 20, t.toFixed(tStep < 1 ? 1 : 0) + ' s', { 'text-anchor': 'middle' });
    }
    el('line', { x1: L, x2: W - R, y1: sm(0), y2: sm(0), stroke: '#888' }, svg);
    text(svg, L - 8, sm(mMax) + 12, '+' + mMax.toFixed(0) + '\u00b0', { 'text-anchor': 'end' });
    text(svg, L - 8, sm(-mMax), '\u2212' + mMax.toFixed(0) + '\u00b0', { 'text-anchor': 'end' });
    text(svg, L + 6, low.y0 + 16, 'margin to first wheel lift, level', {});
    // The level as a strip under the margin.
    for (let i = 0; i + 1 < rows.length; i++) {
      const lv = rows[i][5];
      if (typeof rows[i][0] !== 'number' || typeof rows[i + 1][0] !== 'number') continue;
      el('rect', {
        x: sx(rows[i][0]).toFixed(1), y: low.y1 - 10,
        width: Math.max(0.5, sx(rows[i + 1][0]) - sx(rows[i][0])).toFixed(1), height: 10,
        fill: LEVEL_COLOUR[lv] || '#888',
      }, svg);
    }
    lines(svg, rows, 1, sx, sa, '#0040ff');
    lines(svg, rows, 2, sx, sa, '#008c00');
    lines(svg, rows, 3, sx, sa, '#e00000');
    lines(svg, rows, 4, sx, sm, '#000');
    for (const [t, what] of ev.triggers || []) {
      if (typeof t !== 'number') continue;
      el('line', { x1: sx(t), x2: sx(t), y1: top.y0, y2: low.y1, stroke: '#000', 'stroke-dasharray': '4 3', class: 'trigger' }, svg);
      // A label near the right edge is written leftwards, inside the frame.
      const right = sx(t) > W - R - 120;
      text(svg, sx(t) + (right ? -3 : 3), top.y0 + 14, what, right ? { 'text-anchor': 'end' } : {});
      stats.triggers++;
    }
    stats.rows = rows.length;
    const levels = [...new Set(rows.map((r) => LEVEL[r[5]] || '?'))];
    $('event-legend').textContent = 'blue: \u03b2 (slope) \u00b7 green: \u03b2_eff (turning, braking) \u00b7 red: \u03b21 (first wheel lifts) \u00b7 black: margin \u00b7 levels seen: ' + levels.join(', ') +
      (ev.cut_bytes ? ' \u00b7 the file was cut: ' + ev.cut_bytes + ' bytes after its last whole record not read' : '');
  }

  const parts = location.pathname.split('/');
  const tractor = decodeURIComponent(parts[2] || '');
  const id = parts[3] || '';
  document.title = 'rollwatch \u00b7 ' + tractor + ' event ' + id;
  fetch('/api/fleet/event/' + encodeURIComponent(tractor) + '/' + encodeURIComponent(id), { cache: 'no-store' })
    .then((r) => (r.ok ? r.json() : r.text().then((t) => { throw new Error(t); })))
    .then((ev) => {
      $('event-title').textContent = ev.title;
      $('event-state').textContent = (ev.rows || []).length + ' statuses over ' +
        ((ev.rows || []).length ? (ev.rows[ev.rows.length - 1][0] || 0).toFixed(1) : '0') + ' s, ' + ev.bytes + ' bytes from ' + tractor;
      draw(ev);
      stats.state = 'drawn';
    })
    .catch((e) => {
      $('event-state').textContent = 'The event could not be had: ' + String(e.message || e).trim();
      stats.state = 'failed';
      stats.error = String(e.message || e);
    });
})();
