// rollwatch office page (rollwatch-web --fleet). The rules (docs/web.md):
// - never a stale level: a card shows a tractor's level only while the office calls
//   it current (heard within the limit, online); and the page judges its own stream
//   with performance.now(): silent for stale_ms, or the connection down → every card
//   says it is not known, and why;
// - an overturn (or a tractor lost in DANGER) is an alarm across the page until it is
//   acknowledged here (each screen acknowledges for itself: the server is read-only);
// - it reconnects by itself.
'use strict';

(() => {
  const $ = (id) => document.getElementById(id);
  const STREAM = '/api/fleet/stream';
  const ACK_KEY = 'rollwatch-acknowledged';

  const st = {
    staleMs: 1000,
    es: null,
    connected: false,
    arrival: null,
    snap: null,
    link: 'WAITING',
    acked: new Set(),
    beepAt: 0,
  };
  // What tests and a curious user can read.
  const stats = { updates: 0, reconnects: 0, link: 'WAITING', why: '', alarm: null, cards: {} };
  window.rollwatchOffice = stats;

  try {
    for (const k of JSON.parse(localStorage.getItem(ACK_KEY) || '[]')) st.acked.add(k);
  } catch (_) { /* no storage: acknowledgements last as long as the page */ }

  function setText(e, text) {
    if (e.textContent !== text) e.textContent = text;
  }

  function fmt(v, digits, unit) {
    return typeof v === 'number' && isFinite(v) ? v.toFixed(digits) + unit : '\u2013';
  }

  function position(lat, lon) {
    if (typeof lat !== 'number' || typeof lon !== 'number') return null;
    return Math.abs(lat).toFixed(5) + (lat >= 0 ? ' N ' : ' S ') +
      Math.abs(lon).toFixed(5) + (lon >= 0 ? ' E' : ' W');
  }

  function ago(ms) {
    if (typeof ms !== 'number') return 'never';
    const s = Math.floor(ms / 1000);
    if (s < 1) return 'now';
    if (s < 120) return s + ' s ago';
    if (s < 7200) return Math.floor(s / 60) + ' min ago';
    return Math.floor(s / 3600) + ' h ago';
  }

  function when(unixMs) {
    if (typeof unixMs !== 'number') return '';
    const d = new Date(unixMs);
    return d.toLocaleString(undefined, { hour12: false });
  }

  // ---- the stream ---------------------------------------------------------------

  function connect() {
    if (st.es) st.es.close();
    const es = new EventSource(STREAM);
    st.es = es;
    es.addEventListener('open', () => { st.connected = true; });
    es.addEventListener('office', (e) => {
      let s;
      try { s = JSON.parse(e.data); } catch (_) { return; }
      if (typeof s !== 'object' || s === null || s.v !== 1) return;
      st.arrival = performance.now();
      st.snap = s;
      stats.updates++;
      draw();
    });
    es.addEventListener('error', () => {
      st.connected = false;
      judge();
      if (es.readyState === EventSource.CLOSED) {
        setTimeout(() => { if (st.es === es) { stats.reconnects++; connect(); } }, 2000);
      }
    });
  }

  // The page's own verdict on its stream: [LIVE | WAITING | FAULT, words].
  function linkVerdict(now) {
    if (st.arrival === null) {
      if (!st.connected) return ['WAITING', 'connecting to the office server'];
      return ['WAITING', 'waiting for the first news of the fleet'];
    }
    if (!st.connected) return ['FAULT', 'connection to the office server lost: reconnecting'];
    const silent = now - st.arrival;
    if (silent > st.staleMs) {
      return ['FAULT', 'no data from the office server for ' + (silent / 1000).toFixed(1) + ' s'];
    }
    return ['LIVE', 'receiving the fleet'];
  }

  function judge() {
    const now = performance.now();
    const [link, why] = linkVerdict(now);
    const changed = link !== st.link;
    st.link = link;
    stats.link = link;
    stats.why = why;
    $('office').dataset.link = link;
    setText($('link-word'), link);
    setText($('link-why'), why);
    if (st.es && st.connected && st.arrival !== null && now - st.arrival > 3 * st.staleMs) {
      stats.reconnects++;
      st.connected = false;
      connect();
    }
    if (changed) drawCards();
    const a = openAlarm();
    if (a && now - st.beepAt > 2000) {
      st.beepAt = now;
      beep(988, 0.3, 3);
    }
    return link;
  }

  // ---- alarms -------------------------------------------------------------------

  function ackKey(a) {
    return st.snap.run + ':' + a.id;
  }

  function openAlarms() {
    if (!st.snap || !Array.isArray(st.snap.alarms)) return [];
    return st.snap.alarms.filter((a) => !st.acked.has(ackKey(a)));
  }

  function openAlarm() {
    return openAlarms()[0] || null;
  }

  function drawAlarm() {
    const box = $('alarm');
    const open = openAlarms();
    const a = open[0];
    box.hidden = !a;
    stats.alarm = a ? { id: a.id, tractor: a.tractor, kind: a.kind, words: a.words } : null;
    if (!a) return;
    setText($('alarm-word'), a.kind === 'overturn' ? 'OVERTURNED: ' + a.tractor : 'ALARM: ' + a.tractor);
    setText($('alarm-words'), a.words + ' \u2014 ' + when(a.t_unix_ms));
    const place = $('alarm-place');
    const p = position(a.latitude_deg, a.longitude_deg);
    place.textContent = '';
    if (p) {
      // geo: opens the phone's or the computer's own map (nothing is fetched here).
      const link = document.createElement('a');
      link.href = 'geo:' + a.latitude_deg.toFixed(6) + ',' + a.longitude_deg.toFixed(6);
      link.textContent = 'at ' + p;
      place.appendChild(link);
    } else {
      place.textContent = 'position not known';
    }
    setText($('alarm-more'), open.length > 1 ? (open.length - 1) + ' more alarm(s) after this one' : '');
  }

  $('ack').addEventListener('click', () => {
    const a = openAlarm();
    if (!a) return;
    st.acked.add(ackKey(a));
    try { localStorage.setItem(ACK_KEY, JSON.stringify([...st.acked].slice(-500))); } catch (_) { }
    drawAlarm();
  });

  // ---- cards and incidents ------------------------------------------------------

  // A card's band: the tractor's level only when the office calls it current and the
  // page's own stream is live.
  function cardBand(t) {
    if (st.link !== 'LIVE') return ['UNKNOWN', stats.why];
    if (!t.online) return ['OFFLINE', t.not_current || 'offline'];
    if (!t.current) return ['STALE', t.not_current || 'not current'];
    if (t.level === 'FAULT') return ['FAULT', t.distrust || 'rollwatchd cannot judge the slope'];
    return [t.level, ''];
  }

  function card(t) {
    const a = document.createElement('a');
    a.className = 'card';
    a.href = '/tractor/' + encodeURIComponent(t.name);
    a.dataset.tractor = t.name;
    for (const cls of ['name', 'band', 'why', 'nums', 'place', 'seen']) {
      const d = document.createElement('div');
      d.className = cls;
      a.appendChild(d);
    }
    return a;
  }

  function drawCards() {
    const box = $('cards');
    const tractors = st.snap && Array.isArray(st.snap.tractors) ? st.snap.tractors : [];
    $('no-tractors').hidden = tractors.length > 0;
    const have = new Map();
    for (const c of box.children) have.set(c.dataset.tractor, c);
    const names = new Set();
    for (const t of tractors) {
      names.add(t.name);
      let c = have.get(t.name);
      if (!c) { c = card(t); box.appendChild(c); }
      const [band, why] = cardBand(t);
      stats.cards[t.name] = { band, why };
      if (c.dataset.band !== band) {
        c.dataset.band = band;
        c.className = 'card band-' + band;
      }
      const q = (cls) => c.querySelector('.' + cls);
      setText(q('name'), t.name);
      setText(q('band'), band);
      setText(q('why'), why);
      // Numbers shown as now only with a current level.
      const now = band !== 'UNKNOWN' && t.current;
      const nums = now
        ? 'margin ' + fmt(t.margin_deg, 1, '\u00b0') + ' \u00b7 slope ' + fmt(t.beta_deg, 1, '\u00b0') +
          ' (' + fmt(t.slope_pct, 0, ' %') + ') \u00b7 ' + (t.implement || 'no implement')
        : 'last: ' + (t.level || '\u2013') + (t.implement ? ' \u00b7 ' + t.implement : '');
      setText(q('nums'), nums);
      setText(q('place'), position(t.latitude_deg, t.longitude_deg) || 'position not known');
      setText(q('seen'), 'last seen ' + ago(t.last_seen_ms) + (t.entries_lost ? ' \u00b7 ' + t.entries_lost + ' journal entries lost' : ''));
    }
    for (const [name, c] of have) if (!names.has(name)) { c.remove(); delete stats.cards[name]; }
  }

  function drawIncidents() {
    const body = $('incidents').tBodies[0];
    const list = st.snap && Array.isArray(st.snap.incidents) ? st.snap.incidents : [];
    const key = list.map((i) => i.tractor + '/' + i.boot + '/' + i.seq).join('|');
    if (body.dataset.key === key) return;
    body.dataset.key = key;
    body.textContent = '';
    for (const i of list) {
      const tr = document.createElement('tr');
      tr.className = 'incident kind-' + (i.what && i.what.kind);
      for (const text of [when(i.t_unix_ms), i.tractor, i.words]) {
        const td = document.createElement('td');
        td.textContent = text;
        tr.appendChild(td);
      }
      const td = document.createElement('td');
      if (typeof i.plot === 'string' && i.what && typeof i.what.id === 'number') {
        const a = document.createElement('a');
        // Made here from the parts, each escaped: a tractor's name is whatever its key says.
        a.href = '/event/' + encodeURIComponent(i.tractor) + '/' + i.what.id;
        a.className = 'plot';
        a.textContent = 'plot';
        td.appendChild(a);
      }
      tr.appendChild(td);
      body.appendChild(tr);
    }
  }

  function draw() {
    judge();
    if (st.snap && typeof st.snap.fleet === 'string') setText($('fleet-name'), '\u00b7 ' + st.snap.fleet);
    drawCards();
    drawAlarm();
    drawIncidents();
  }

  // ---- sound --------------------------------------------------------------------

  const beep = (freq, seconds, times) => window.rollwatchSound.beep(freq, seconds, times);


  window.rollwatchSound.askWith('sound', 988);


  // ---- start --------------------------------------------------------------------

  fetch('/api/config', { cache: 'no-store' })
    .then((r) => (r.ok ? r.json() : null))
    .then((c) => {
      if (c && typeof c.stale_ms === 'number') st.staleMs = c.stale_ms;
      if (c && c.fleet) document.title = 'rollwatch \u00b7 ' + c.fleet + ' office';
    })
    .catch(() => {})
    .finally(() => {
      connect();
      setInterval(judge, 200);
    });
})();
