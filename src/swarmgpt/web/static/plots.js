// 2-D canvases under the scene: the timeline (take-off, sections, chords, beats, where the safety
// filter intervened, landing) and the minimum-distance plot. Both span the whole flight, from
// the preview's first frame (t0 < 0 when the drones take off before the song) to its last, and
// show a playhead at the flight time.

const SECTION_COLOURS = ['#27445e', '#4a3560', '#2f5a3e', '#5e4a27', '#5e2740', '#2b5a5a'];
const PHASE_COLOUR = 'rgba(120,140,160,0.25)';

function prepare(canvas) {
  const ratio = window.devicePixelRatio || 1;
  const width = canvas.clientWidth, height = canvas.clientHeight;
  if (canvas.width !== Math.round(width * ratio)) canvas.width = Math.round(width * ratio);
  if (canvas.height !== Math.round(height * ratio)) canvas.height = Math.round(height * ratio);
  const ctx = canvas.getContext('2d');
  ctx.setTransform(ratio, 0, 0, ratio, 0, 0);
  ctx.clearRect(0, 0, width, height);
  return { ctx, width, height };
}

// The plot is drawn once per preview and canvas size; the playhead is an element over it
// (.playhead, the canvas's sibling) moved each frame, so playing redraws no canvas.
const drawn = new WeakMap();
function withBackground(canvas, payload, draw, t, x) {
  if (!canvas.clientWidth || !canvas.clientHeight) return; // hidden: nothing to draw
  const key = `${canvas.clientWidth}x${canvas.clientHeight}x${window.devicePixelRatio}`;
  const last = drawn.get(canvas);
  if (!last || last.payload !== payload || last.key !== key) {
    draw(canvas, payload);
    drawn.set(canvas, { payload, key });
  }
  const playhead = canvas.parentElement.querySelector('.playhead');
  playhead.hidden = !payload;
  if (payload) playhead.style.transform = `translateX(${(x(t) - 1).toFixed(1)}px)`;
}

const finite = (v) => Number.isFinite(v);
const largest = (values) => { let top = -Infinity; for (const v of values) if (finite(v) && v > top) top = v; return top; };

// Screen x of flight time t, px.
const xOf = (payload, width) => (time) => ((time - payload.t0) / (payload.t_end - payload.t0 || 1)) * width;

function series(ctx, values, width, y, height, top, colour, fill) {
  const n = values.length;
  if (!n || !(top > 0)) return;
  ctx.beginPath();
  ctx.moveTo(0, y + height);
  for (let i = 0; i < n; i++) {
    const v = finite(values[i]) ? values[i] : 0;
    ctx.lineTo((i / Math.max(1, n - 1)) * width, y + height - Math.min(1, v / top) * height);
  }
  if (fill) { ctx.lineTo(width, y + height); ctx.closePath(); ctx.fillStyle = fill; ctx.fill(); }
  else { ctx.strokeStyle = colour; ctx.lineWidth = 1.5; ctx.stroke(); }
}

// Take-off (before the drones are airborne) and landing (after they start down), s.
export function flightPhases(payload) {
  const [, airborne, landing] = payload.phases ?? [payload.t0, 0, payload.song_duration, payload.t_end];
  const out = [];
  if (airborne > payload.t0) out.push({ start: payload.t0, end: airborne, label: 'take-off' });
  if (landing < payload.t_end) out.push({ start: landing, end: payload.t_end, label: 'landing' });
  return out;
}

export function drawTimeline(canvas, payload, t) {
  withBackground(canvas, payload, timelineBackground, t, payload ? xOf(payload, canvas.clientWidth) : null);
}

function timelineBackground(canvas, payload) {
  const { ctx, width, height } = prepare(canvas);
  if (!payload) return;
  const x = xOf(payload, width);
  ctx.font = '11px system-ui';
  ctx.textBaseline = 'middle';
  flightPhases(payload).forEach((phase) => {
    ctx.fillStyle = PHASE_COLOUR;
    ctx.fillRect(x(phase.start), 0, x(phase.end) - x(phase.start), height);
    ctx.fillStyle = '#b7c3cf';
    ctx.fillText(phase.label, x(phase.start) + 3, height - 12);
  });
  const count = SECTION_COLOURS.length;
  payload.sections.forEach((s) => {
    ctx.fillStyle = SECTION_COLOURS[(((s.label.charCodeAt(0) - 65) % count) + count) % count];
    ctx.fillRect(x(s.start), 0, x(s.end) - x(s.start) - 1, 18);
    ctx.fillStyle = '#dde3ea';
    ctx.fillText(s.label, x(s.start) + 4, 9);
  });
  payload.chords.forEach((c) => {
    ctx.strokeStyle = '#3a4652';
    ctx.strokeRect(x(c.start), 20, x(c.end) - x(c.start), 18);
    if (x(c.end) - x(c.start) > 26) { ctx.fillStyle = '#b7c3cf'; ctx.fillText(c.label.replace(':maj', '').replace(':min', 'm'), x(c.start) + 3, 29); }
  });
  payload.beats.forEach((b) => {
    ctx.fillStyle = b.bar ? '#dde3ea' : '#6a7683';
    ctx.fillRect(x(b.time), 40, 1, b.bar ? 14 : 8);
  });
  // Deviation from the design: where the safety filter had to move the drones.
  const top = Math.max(0.05, largest(payload.deviation_max_m));
  series(ctx, payload.deviation_max_m, width, 58, height - 62, top, null, 'rgba(255,179,71,0.45)');
  series(ctx, payload.deviation_mean_m, width, 58, height - 62, top, '#ffb347', null);
  ctx.fillStyle = '#8a96a3';
  ctx.fillText(`deviation from the design (max ${(top * 100).toFixed(0)} cm)`, x(0) + 4, 66);
  ctx.fillStyle = '#ff5a5a';
  payload.fallbacks.forEach((f) => ctx.fillRect(x(f.time), height - 4, 2, 4));
}

export function drawDistance(canvas, payload, t) {
  withBackground(canvas, payload, distanceBackground, t, payload ? xOf(payload, canvas.clientWidth) : null);
}

function distanceBackground(canvas, payload) {
  const { ctx, width, height } = prepare(canvas);
  if (!payload) return;
  const values = payload.min_scaled_distance;
  const highest = largest(values);
  ctx.font = '11px system-ui';
  ctx.fillStyle = '#8a96a3';
  if (!finite(highest)) { ctx.fillText('one drone: no pairs to separate', 6, 14); return; }
  const top = Math.max(2, highest) * 1.05;
  const y1 = height - (1 / top) * height;
  ctx.strokeStyle = '#ff5a5a';
  ctx.setLineDash([4, 3]);
  ctx.beginPath(); ctx.moveTo(0, y1); ctx.lineTo(width, y1); ctx.stroke();
  ctx.setLineDash([]);
  series(ctx, values, width, 0, height, top, '#3ccf7a', null);
  ctx.fillText('min scaled distance (≥ 1 safe)', 6, 12);
}
