// rollwatch pages' alarm sound (Web Audio): browsers play nothing before a tap, so a
// page asks for one with a button; then `rollwatchSound.beep(freq, seconds, times)`.
// Shared by the cab page and the office page.
'use strict';

(() => {
  let ctx = null;

  function beep(freq, seconds, times) {
    if (!ctx || ctx.state !== 'running') return;
    for (let i = 0; i < times; i++) {
      const t0 = ctx.currentTime + i * (seconds + 0.12);
      const o = ctx.createOscillator();
      const g = ctx.createGain();
      o.type = 'square';
      o.frequency.value = freq;
      g.gain.setValueAtTime(0.6, t0);
      g.gain.setValueAtTime(0, t0 + seconds);
      o.connect(g).connect(ctx.destination);
      o.start(t0);
      o.stop(t0 + seconds + 0.02);
    }
  }

  // The button `id` asks for the tap and says when the sound is on.
  function askWith(id, freq) {
    const b = document.getElementById(id);
    b.addEventListener('click', () => {
      try {
        if (!ctx) ctx = new (window.AudioContext || window.webkitAudioContext)();
        ctx.resume().then(() => {
          b.textContent = 'alarm sound on';
          b.classList.add('on');
          beep(freq, 0.08, 1);
        });
      } catch (_) {
        b.textContent = 'this browser cannot play the alarm';
      }
    });
  }

  window.rollwatchSound = { beep, askWith };
})();
