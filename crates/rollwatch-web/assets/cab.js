// rollwatch cab page. The rules (docs/web.md):
// - never a stale OK: the page judges the stream with its own monotonic clock
//   (performance.now()). No message for stale_ms, the connection down, or messages
//   arriving late (the smallest page-minus-server time seen so far, allowed to drift
//   200 ppm, tells a held-up link from a live one) → FAULT, saying which;
// - it reconnects by itself (and drops a connection that went silent, as a link that
//   died without closing does);
// - read-only: nothing here sends anything to the tractor.
'use strict';

(() => {
  const $ = (id) => document.getElementById(id);
  const SVG = 'http://www.w3.org/2000/svg';
  // The cab server streams its own daemon; the office server a tractor of the fleet
  // (/tractor/NAME), with the office's freshness rule (docs/web.md).
  const TRACTOR = location.pathname.startsWith('/tractor/')
    ? decodeURIComponent(location.pathname.slice('/tractor/'.length))
    : null;
  const STREAM = TRACTOR === null
    ? '/api/cab/stream'
    : '/api/fleet/tractor/' + encodeURIComponent(TRACTOR) + '/stream';
  const OVERTURNED_BIT = 1 << 19;
  const DRIFT = 2e-4;
  const R = 60; // the chart's outer ring, degrees of slope

  const st = {
    staleMs: 1000,
    es: null,
    connected: false,
    openedAt: null,
    msg: null,
    arrival: null,
    minOffset: Infinity,
    offsetAt: null,
    delayMs: 0,
    envelope: null,
    trail: [],
    history: [],
    band: null,
    trusted: false,
    historyDrawnAt: -Infinity,
    dangerBeepAt: 0,
    started: performance.now(),
    drawPending: false,
    lastShownSeq: null,
  };

  // What tests and a curious user can read: the page's own view of its stream.
  // `bands`: every change of band, [page ms, band, words] (the last 500).
  const stats = { shown: 0, latencies_ms: [], reconnects: 0, faults: 0, band: null, why: '', bands: [] };
  window.rollwatchStats = stats;

  // Text changed only when it differs: a page that rewrites the same words twenty
  // times a second makes its browser lay it out twenty times a second.
  function setText(id, text) {
    const e = $(id);
    if (e.textContent !== text) e.textContent = text;
  }

  function el(name, attrs, parent) {
    const e = document.createElementNS(SVG, name);
    for (const k in attrs) e.setAttribute(k, attrs[k]);
    if (parent) parent.appendChild(e);
    return e;
  }

  // The driver's view: front up, the tractor's left on the left (σ = +90° is drawn on
  // the left), as the terminal display draws it.
  function polar(sigmaDeg, betaDeg) {
    const s = (sigmaDeg * Math.PI) / 180;
    return [-betaDeg * Math.sin(s), -betaDeg * Math.cos(s)];
  }

  function fmt(v, digits) {
    return typeof v === 'number' && isFinite(v) ? v.toFixed(digits) : null;
  }

  function sideWords(sigma) {
    if (typeof sigma !== 'number' || !isFinite(sigma)) return '';
    const names = ['front', 'front-left', 'left', 'rear-left', 'rear', 'rear-right', 'right', 'front-right'];
    const k = Math.round((((sigma % 360) + 360) % 360) / 45) % 8;
    return names[k] + ' uphill';
  }

  // ---- the stream ---------------------------------------------------------------

  function connect() {
    if (st.es) st.es.close();
    const es = new EventSource(STREAM);
    st.es = es;
    st.openedAt = performance.now();
    es.addEventListener('open', () => {
      st.connected = true;
      // A new connection may be a new server (another monotonic clock).
      st.minOffset = Infinity;
      st.delayMs = 0;
    });
    es.addEventListener('status', (e) => onStatus(e.data));
    es.addEventListener('envelope', (e) => {
      try {
        st.envelope = JSON.parse(e.data);
        drawChartBase();
      } catch (_) { /* a bad envelope: the last one stays */ }
    });
    es.addEventListener('error', () => {
      st.connected = false;
      judge();
      if (es.readyState === EventSource.CLOSED) {
        // Refused (a full server, a missing token): try again, slowly.
        setTimeout(() => { if (st.es === es) { stats.reconnects++; connect(); } }, 2000);
      }
    });
  }

  function onStatus(data) {
    let m;
    try { m = JSON.parse(data); } catch (_) { return; }
    if (typeof m !== 'object' || m === null || m.v !== 1) return;
    const now = performance.now();
    st.arrival = now;
    if (typeof m.server_ms === 'number') {
      const offset = now - m.server_ms;
      if (st.offsetAt !== null) st.minOffset += (now - st.offsetAt) * DRIFT;
      st.offsetAt = now;
      st.minOffset = Math.min(st.minOffset, offset);
      st.delayMs = offset - st.minOffset;
    }
    st.msg = m;
    if (m.believed && isFinite(m.beta_eff_deg) && isFinite(m.sigma_eff_deg)) {
      st.trail.push([now, m.sigma_eff_deg, m.beta_eff_deg]);
    }
    scheduleDraw();
  }

  // ---- the page's judgement -----------------------------------------------------

  // The band and the words, from what the page itself knows.
  function verdict(now) {
    const silentMs = st.arrival === null ? now - st.started : now - st.arrival;
    if (st.msg === null) {
      if (silentMs > st.staleMs) {
        return ['FAULT', st.connected
          ? 'no data from the tractor for ' + (silentMs / 1000).toFixed(0) + ' s'
          : 'cannot reach the tractor\u2019s server: retrying'];
      }
      return ['WAITING', 'connecting to the tractor'];
    }
    if (!st.connected) return ['FAULT', 'connection to the tractor lost: reconnecting'];
    if (silentMs > st.staleMs) {
      return ['FAULT', 'no data from the tractor for ' + (silentMs / 1000).toFixed(1) + ' s'];
    }
    if (st.delayMs > st.staleMs) {
      return ['FAULT', 'data from the tractor arriving ' + (st.delayMs / 1000).toFixed(1) + ' s late'];
    }
    const m = st.msg;
    if (!m.believed) {
      if (m.waiting) return ['WAITING', 'waiting for rollwatchd on the tractor'];
      return ['FAULT', (m.reason || 'not believed').toLowerCase()];
    }
    const words = {
      OK: 'within the limits',
      CAUTION: 'approaching the limit: take care',
      WARNING: 'close to the limit: slow down, turn downhill',
      DANGER: 'at the limit: act now',
      FAULT: 'rollwatchd cannot judge the slope',
      SETTLING: 'measuring the slope: not known yet \u2014 keep the tractor still',
    };
    // The one verdict that trusts the message: the daemon's own level, fresh.
    return [m.level, words[m.level] || m.level, true];
  }

  function judge() {
    const now = performance.now();
    const [band, why, trusted] = verdict(now);
    st.trusted = trusted === true;
    const prev = st.band;
    if (band !== prev) {
      if (band === 'FAULT') stats.faults++;
      stats.bands.push([Math.round(now), band, why]);
      if (stats.bands.length > 500) stats.bands.shift();
      alarmOnChange(prev, band);
    }
    st.band = band;
    stats.band = band;
    stats.why = why;
    const cab = $('cab');
    if (cab.dataset.band !== band) {
      cab.className = 'band-' + band;
      cab.dataset.band = band;
      drawShape(band);
    }
    setText('word', band);
    setText('why', why);
    // A connection open but silent for long is a dead link: open another.
    if (st.es && st.connected && st.arrival !== null && now - st.arrival > 3 * st.staleMs) {
      stats.reconnects++;
      st.connected = false;
      connect();
    }
    if (band === 'DANGER' && now - st.dangerBeepAt > 1500) {
      st.dangerBeepAt = now;
      beep(880, 0.35, 2);
    }
    // History: the worst band of each half second.
    const h = st.history;
    const rank = { OK: 0, WAITING: 1, SETTLING: 1, CAUTION: 2, WARNING: 3, DANGER: 4, FAULT: 5 };
    if (h.length === 0 || now - h[h.length - 1].t >= 500) {
      h.push({ t: now, band, margin: st.msg && st.msg.believed ? st.msg.margin1_deg : null });
    } else if (rank[band] > rank[h[h.length - 1].band]) {
      h[h.length - 1].band = band;
    }
    while (h.length && now - h[0].t > 60000) h.shift();
    // The strip moves half a second at a time: drawn at most twice a second.
    if (now - st.historyDrawnAt >= 500) {
      st.historyDrawnAt = now;
      drawHistory(now);
    }
    const age = st.msg && st.msg.believed && typeof st.msg.age_ms === 'number'
      ? 'data ' + Math.round(st.msg.age_ms + st.delayMs) + ' ms old'
      : '';
    setText('age', age);
    return band;
  }

  // ---- drawing ------------------------------------------------------------------

  function scheduleDraw() {
    if (st.drawPending) return;
    st.drawPending = true;
    requestAnimationFrame(() => {
      st.drawPending = false;
      draw();
    });
  }

  function draw() {
    const band = judge();
    const m = st.msg;
    // Values drawn as now only from a trusted message (the daemon's FAULT has none).
    const fresh = st.trusted && band !== 'FAULT';
    const deg = (v, d) => { const s = fmt(v, d); return s === null ? '\u2013' : s + '\u00b0'; };
    setText('margin', m ? deg(m.margin1_deg, 1) : '\u2013');
    setText('slope', m ? deg(m.beta_deg, 1) : '\u2013');
    const pct = m ? fmt(m.slope_pct, 0) : null;
    setText('slope-pct', pct === null ? '' : pct + ' %');
    setText('sigma', m ? deg(m.sigma_deg, 0) : '\u2013');
    setText('sigma-words', m ? sideWords(m.sigma_deg) : '');
    // Beyond 30 s "not closing", as everywhere (rollwatch_core::status::TIME_TO_LIMIT_SHOWN_S).
    const ttl = m && m.time_to_limit_s !== null && m.time_to_limit_s <= 30 ? fmt(m.time_to_limit_s, 1) : null;
    setText('ttl', m ? (ttl === null ? 'not closing' : ttl + ' s') : '\u2013');
    setText('implement', m && m.implement_name ? m.implement_name : '\u2013');
    const parts = [];
    if (m && isFinite(m.hitch_pct) && m.hitch_pct !== null) parts.push('hitch ' + m.hitch_pct.toFixed(0) + ' %');
    if (m && isFinite(m.fill_pct) && m.fill_pct !== null) parts.push('fill ' + m.fill_pct.toFixed(0) + ' %');
    setText('implement-state', parts.join(' \u00b7 '));
    drawFlags(m);
    drawOverturn(m, st.trusted);
    drawChart(m, fresh);
    if (fresh && m.sequence !== st.lastShownSeq) {
      st.lastShownSeq = m.sequence;
      stats.shown++;
      if (typeof m.publish_t_ns === 'number') {
        const nowWall = performance.timeOrigin + performance.now();
        stats.latencies_ms.push(nowWall - m.publish_t_ns / 1e6);
        if (stats.latencies_ms.length > 20000) stats.latencies_ms.shift();
      }
    }
  }

  function drawFlags(m) {
    const box = $('flags');
    const words = m && Array.isArray(m.flags) ? m.flags.filter((f) => f !== 'HEARTBEAT') : [];
    const key = words.join('|');
    if (box.dataset.key === key) return;
    box.dataset.key = key;
    box.textContent = '';
    for (const w of words) {
      const d = document.createElement('span');
      d.className = 'flag';
      d.textContent = w;
      box.appendChild(d);
    }
  }

  function drawOverturn(m, trusted) {
    const box = $('overturn');
    const over = trusted && (m.flag_bits & OVERTURNED_BIT) !== 0;
    box.hidden = !over;
    if (!over) return;
    let detail;
    switch (m.alarm_state) {
      case 1:
        // The fleet's status says the countdown runs, not how much of it is left.
        detail = (typeof m.alarm_remaining_ms === 'number'
          ? 'calling for help in ' + Math.ceil(m.alarm_remaining_ms / 1000) + ' s'
          : 'counting down to call for help') +
          ' \u2014 cancel on the cab display if nobody is hurt';
        break;
      case 2: detail = 'help has been called'; break;
      case 3: detail = 'the call for help was cancelled'; break;
      default: detail = 'the tractor is on its side or roof';
    }
    setText('overturn-detail', detail);
  }

  function drawShape(band) {
    const s = $('shape');
    s.textContent = '';
    const stroke = { stroke: 'currentColor', 'stroke-width': 8, fill: 'none', 'stroke-linejoin': 'round', 'stroke-linecap': 'round' };
    switch (band) {
      case 'OK':
        el('circle', Object.assign({ cx: 50, cy: 50, r: 42 }, stroke), s);
        el('path', Object.assign({ d: 'M28 52 L44 68 L73 34' }, stroke), s);
        break;
      case 'CAUTION':
        el('path', Object.assign({ d: 'M50 8 L94 88 L6 88 Z' }, stroke), s);
        break;
      case 'WARNING':
        el('path', Object.assign({ d: 'M50 8 L94 88 L6 88 Z' }, stroke), s);
        el('path', Object.assign({ d: 'M50 36 L50 62 M50 74 L50 76' }, stroke), s);
        break;
      case 'DANGER':
        el('path', Object.assign({ d: 'M32 6 L68 6 L94 32 L94 68 L68 94 L32 94 L6 68 L6 32 Z' }, stroke), s);
        el('path', Object.assign({ d: 'M50 24 L50 58 M50 72 L50 75' }, stroke), s);
        break;
      case 'FAULT':
        el('rect', Object.assign({ x: 8, y: 8, width: 84, height: 84 }, stroke), s);
        el('path', Object.assign({ d: 'M28 28 L72 72 M72 28 L28 72' }, stroke), s);
        break;
      case 'SETTLING':
        el('circle', Object.assign({ cx: 50, cy: 50, r: 42 }, stroke), s);
        el('path', Object.assign({ d: 'M50 22 L50 50 L70 62' }, stroke), s);
        break;
      default:
        el('circle', Object.assign({ cx: 50, cy: 50, r: 42 }, stroke), s);
        el('path', Object.assign({ d: 'M30 50 L31 50 M50 50 L51 50 M70 50 L71 50' }, stroke), s);
    }
  }

  function drawChartBase() {
    const svg = $('polar');
    svg.textContent = '';
    const base = el('g', { id: 'chart-base' }, svg);
    for (const r of [20, 40, 60]) el('circle', { class: 'ring', cx: 0, cy: 0, r }, base);
    el('line', { class: 'axis', x1: -R, y1: 0, x2: R, y2: 0 }, base);
    el('line', { class: 'axis', x1: 0, y1: -R, x2: 0, y2: R }, base);
    for (const r of [20, 40]) {
      const t = el('text', { class: 'ring-label', x: 1.5, y: -r - 1 }, base);
      t.textContent = r + '\u00b0';
    }
    const label = (x, y, anchor, words) => {
      const t = el('text', { class: 'side-label', x, y, 'text-anchor': anchor }, base);
      t.textContent = words;
    };
    label(0, -R - 9, 'middle', 'front uphill');
    label(0, R + 13, 'middle', 'rear uphill');
    // Inside the ring, above the axis, at each side.
    label(-R + 2, -2, 'start', 'left uphill');
    label(R - 2, -2, 'end', 'right uphill');
    const e = st.envelope;
    if (e && Array.isArray(e.sigma_deg)) {
      const path = (betas) => {
        let d = '';
        for (let i = 0; i < e.sigma_deg.length; i++) {
          const b = betas[i];
          if (typeof b !== 'number' || !isFinite(b)) continue;
          const [x, y] = polar(e.sigma_deg[i], Math.min(b, R));
          d += (d === '' ? 'M' : 'L') + x.toFixed(2) + ' ' + y.toFixed(2);
        }
        return d;
      };
      el('path', { class: 'beta2', d: path(e.beta2_deg) }, base);
      el('path', { class: 'beta1', d: path(e.beta1_deg) }, base);
      const leg1 = el('text', { class: 'legend', x: -79, y: 72 }, base);
      leg1.textContent = 'red: first wheel lifts';
      const leg2 = el('text', { class: 'legend', x: -79, y: 78 }, base);
      leg2.textContent = 'blue: second lifts';
    }
    el('g', { id: 'chart-live' }, svg);
  }

  // The live layer's elements are made once and moved: 72 sectors, the trail, the
  // point and its label (a page remade of new elements at every message costs its
  // browser more than the page is worth).
  function liveLayer() {
    let live = $('chart-live');
    if (!live) {
      drawChartBase();
      live = $('chart-live');
    }
    if (!st.live || st.live.g !== live) {
      const sectors = [];
      for (let k = 0; k < 72; k++) sectors.push(el('line', { class: 'sector-safe' }, live));
      st.live = {
        g: live,
        sectors,
        trail: el('polyline', { class: 'trail', points: '' }, live),
        you: el('circle', { class: 'you', r: 3.2 }, live),
        label: el('text', { class: 'you-label' }, live),
      };
      st.live.label.textContent = 'you';
    }
    return st.live;
  }

  function drawChart(m, fresh) {
    const L = liveLayer();
    const now = performance.now();
    while (st.trail.length && now - st.trail[0][0] > 3000) st.trail.shift();
    const ring = fresh && Array.isArray(m.unsafe_sectors) && isFinite(m.sigma_deg);
    L.sectors.forEach((line, k) => {
      if (!ring) {
        line.setAttribute('visibility', 'hidden');
        return;
      }
      const unsafe = ((m.unsafe_sectors[k >> 5] >>> (k & 31)) & 1) === 1;
      const [x1, y1] = polar(m.sigma_deg + 5 * k - 2.2, R + 5);
      const [x2, y2] = polar(m.sigma_deg + 5 * k + 2.2, R + 5);
      line.setAttribute('x1', x1.toFixed(2));
      line.setAttribute('y1', y1.toFixed(2));
      line.setAttribute('x2', x2.toFixed(2));
      line.setAttribute('y2', y2.toFixed(2));
      line.setAttribute('class', unsafe ? 'sector-unsafe' : 'sector-safe');
      line.setAttribute('visibility', 'visible');
    });
    const trail = fresh && st.trail.length > 1
      ? st.trail.map(([, s, b]) => polar(s, Math.min(b, R)).map((v) => v.toFixed(2)).join(',')).join(' ')
      : '';
    L.trail.setAttribute('points', trail);
    const point = fresh && isFinite(m.beta_eff_deg) && isFinite(m.sigma_eff_deg);
    L.you.setAttribute('visibility', point ? 'visible' : 'hidden');
    L.label.setAttribute('visibility', point ? 'visible' : 'hidden');
    if (point) {
      const [x, y] = polar(m.sigma_eff_deg, Math.min(m.beta_eff_deg, R));
      L.you.setAttribute('cx', x.toFixed(2));
      L.you.setAttribute('cy', y.toFixed(2));
      L.label.setAttribute('x', (x + 4.5).toFixed(2));
      L.label.setAttribute('y', (y + 2).toFixed(2));
    }
  }

  function drawHistory(now) {
    const svg = $('hist');
    svg.textContent = '';
    const colour = { OK: '#00c853', CAUTION: '#ffd600', WARNING: '#ff8f00', DANGER: '#e00000', FAULT: '#c000c0', SETTLING: '#1e5cff', WAITING: '#555' };
    const h = st.history;
    for (let i = 0; i < h.length; i++) {
      const x0 = 600 - ((now - h[i].t) / 60000) * 600;
      const x1 = i + 1 < h.length ? 600 - ((now - h[i + 1].t) / 60000) * 600 : 600;
      el('rect', { x: x0.toFixed(1), y: 0, width: Math.max(0.5, x1 - x0).toFixed(1), height: 40, fill: colour[h[i].band] || '#555' }, svg);
    }
  }

  // ---- sound --------------------------------------------------------------------

  const beep = (freq, seconds, times) => window.rollwatchSound.beep(freq, seconds, times);


  function alarmOnChange(prev, band) {
    const rank = { OK: 0, WAITING: 0, SETTLING: 0, CAUTION: 1, FAULT: 2, WARNING: 3, DANGER: 4 };
    if (prev === null || rank[band] <= rank[prev]) return;
    if (band === 'WARNING') beep(660, 0.25, 2);
    if (band === 'FAULT') beep(440, 0.5, 1);
  }

  window.rollwatchSound.askWith('sound', 660);


  // ---- start --------------------------------------------------------------------

  fetch('/api/config', { cache: 'no-store' })
    .then((r) => (r.ok ? r.json() : null))
    .then((c) => {
      if (c && typeof c.stale_ms === 'number') st.staleMs = c.stale_ms;
      if (TRACTOR !== null) document.title = 'rollwatch \u00b7 ' + TRACTOR;
      else if (c && c.title) document.title = 'rollwatch \u00b7 ' + c.title;
    })
    .catch(() => {})
    .finally(() => {
      drawChartBase();
      drawShape('WAITING');
      connect();
      // Judged ten times a second; outside OK also redrawn (draw() judges too).
      setInterval(() => { if (st.band !== 'OK' || judge() !== 'OK') draw(); }, 100);
    });
})();
