// The page: forms and panels over the swarmgpt API. The audio element's clock drives the scene
// during the song; before it (take-off) and after it (landing) the page runs its own clock.
import { ShowViewer } from './viewer.js';
import { drawTimeline, drawDistance } from './plots.js';
import { decodePreview } from './preview.js';

const $ = (id) => document.getElementById(id);
const audio = $('audio');
const viewer = new ShowViewer($('scene'));
const state = { show: null, payload: null, job: null, readyMs: null };

// --- errors: every failure is one readable line in the page -------------------------------
function showError(message) {
  $('error-text').textContent = message;
  $('error').hidden = false;
}
$('error-close').onclick = () => { $('error').hidden = true; };
window.addEventListener('unhandledrejection', (e) => showError(e.reason?.message ?? String(e.reason)));

async function api(path, options = {}) {
  const response = await fetch(path, options);
  const text = await response.text();
  let body = null;
  try { body = text ? JSON.parse(text) : null; } catch { body = null; }
  if (!response.ok) {
    const detail = body?.detail ?? (text || response.statusText);
    throw new Error(typeof detail === 'string' ? detail : JSON.stringify(detail));
  }
  return body;
}
const postJson = (path, data, method = 'POST') => api(path, {
  method, headers: { 'Content-Type': 'application/json' }, body: JSON.stringify(data) });
const guarded = (fn) => async (...args) => { try { await fn(...args); } catch (e) { showError(e.message); } };
const el = (tag, { dataset, ...props } = {}, ...children) => {
  const node = Object.assign(document.createElement(tag), props);
  Object.assign(node.dataset, dataset ?? {});
  node.append(...children);
  return node;
};
const encode = encodeURIComponent;

// --- songs -------------------------------------------------------------------------------
async function loadSongs(select) {
  const songs = await api('/api/songs');
  const list = $('song');
  list.replaceChildren(...[...songs.bundled, ...songs.uploaded].map((s) =>
    el('option', { value: s.id, textContent: s.name })));
  if (select) list.value = select;
}
// Send the file picked in a file input as the multipart field 'file' (the input is cleared).
async function sendFile(input, path) {
  const file = input.files[0];
  if (!file) return null;
  const form = new FormData();
  form.append('file', file, file.name);
  try { return await api(path, { method: 'POST', body: form }); } finally { input.value = ''; }
}
$('song-upload').onchange = guarded(async (e) => {
  const song = await sendFile(e.target, '/api/songs');
  if (song) await loadSongs(song.id);
});

async function fileText(input) {
  const file = input.files[0];
  return file ? await file.text() : null;
}

// --- jobs: progress streamed as server-sent events ---------------------------------------
function stageRow(stage) {
  let row = $(`stage-${stage}`);
  if (!row) {
    row = el('li', { id: `stage-${stage}` }, el('span', { textContent: stage }),
             el('progress', { max: 1, value: 0 }), el('span', { className: 'pct' }));
    $('stages').append(row);
  }
  return row;
}

// Follow a job until it ends; resolves with its last event (done, failed or cancelled).
function followJob(job) {
  state.job = job;
  $('progress').hidden = false;
  $('progress-title').textContent = `Progress: ${job.kind} ${job.show}`;
  $('cancel').disabled = false;
  $('stages').replaceChildren();
  $('log').replaceChildren();
  const buttons = [$('create'), $('refine'), $('export')];
  for (const b of buttons) b.disabled = true;
  return new Promise((resolve) => {
    const events = new EventSource(`/api/jobs/${job.id}/events`);
    events.onmessage = (message) => {
      const event = JSON.parse(message.data);
      if (event.type === 'progress') {
        const row = stageRow(event.stage);
        row.querySelector('progress').value = event.fraction;
        row.querySelector('.pct').textContent = `${Math.round(event.fraction * 100)}%`;
        // The design stage reports each self-correction as "part N/M: corrected — <what was wrong>".
        const correction = event.stage === 'design' && /\bcorrected\b/.test(event.message);
        log(`${event.stage}: ${event.message}`, correction ? 'correction' : '');
        return;
      }
      events.close();
      $('cancel').disabled = true;
      for (const b of buttons) b.disabled = false;
      if (event.type === 'done') log(`done: ${summarise(event.result)}`, 'done');
      else { log(`${event.type}: ${event.message}`, 'failed'); if (event.type === 'failed') showError(event.message); }
      state.job = null;
      resolve(event);
    };
  });
}
const summarise = (result) => result.files
  ? `${result.files.length} file(s) exported`
  : `version ${result.version}, ${verdict(result)}`;
// The certificate's two verdicts: safe to fly, and on the beat.
const verdict = (c) => (!c.safe ? 'NOT SAFE' : c.on_beat === false ? 'SAFE, beats missed' : 'SAFE');
function log(text, className) {
  const item = el('li', { textContent: text, className });
  $('log').append(item);
  item.scrollIntoView({ block: 'nearest' });
}
$('cancel').onclick = guarded(async () => { if (state.job) await api(`/api/jobs/${state.job.id}/cancel`, { method: 'POST' }); });

// --- create and refine -------------------------------------------------------------------
$('create-form').onsubmit = guarded(async (e) => {
  e.preventDefault();
  const choreographyText = await fileText($('choreography-file'));
  let choreography = null;
  if (choreographyText !== null) {
    try { choreography = JSON.parse(choreographyText); } catch (err) { throw new Error(`choreography file: not JSON (${err.message})`); }
  }
  const drones = $('drones').value ? Number($('drones').value) : null;
  const body = {
    name: $('show-name').value.trim(), song: $('song').value, prompt: $('prompt').value,
    choreography, drones, config_toml: await fileText($('config-file')),
    llm: $('llm').value.trim() || 'local', model: $('model').value.trim() || null,
    modality: $('modality').value,
  };
  const job = await postJson('/api/shows', body);
  const end = await followJob(job);
  await loadLibrary();
  if (end.type === 'done') await openShow(body.name);
});

$('refine-form').onsubmit = guarded(async (e) => {
  e.preventDefault();
  if (!state.show) throw new Error('refine: open or create a show first');
  const message = $('refine-text').value.trim();
  if (!message) return;
  const job = await postJson(`/api/shows/${encode(state.show.name)}/refine`, {
    message, llm: $('llm').value.trim() || 'local', model: $('model').value.trim() || null });
  $('refine-text').value = '';
  const end = await followJob(job);
  if (end.type === 'done') await openShow(state.show.name);
  else await loadShowPanels(state.show.name); // a failed refinement still joins the conversation
});

// --- a show: panels, preview, certificate ------------------------------------------------
async function loadShowPanels(name) {
  const show = await api(`/api/shows/${encode(name)}`);
  state.show = show;
  $('show-title').textContent = `${show.name} · version ${show.current_version} · ${show.n_drones} drones · ${show.song}`;
  $('conversation').replaceChildren(...show.conversation.map(messageItem));
  $('briefs').replaceChildren(...show.versions.filter((v) => v.brief).map(briefTable));
  $('versions').replaceChildren(...show.versions.map((v) => {
    const open = el('button', { textContent: 'open', disabled: v.version === show.current_version });
    open.onclick = guarded(async () => {
      await api(`/api/shows/${encode(name)}/versions/${v.version}/select`, { method: 'POST' });
      await openShow(name);
    });
    return el('li', { className: v.version === show.current_version ? 'current' : '', dataset: { version: v.version } },
      el('span', { textContent: `v${v.version}` }),
      el('span', { className: v.safe ? 'safe' : 'unsafe', textContent: v.safe ? '✔' : '✘',
                   title: v.safe ? 'safe to fly' : 'not safe to fly' }),
      el('span', { className: v.on_beat === false ? 'unsafe' : 'safe', textContent: v.on_beat === false ? '♪✘' : '♪✔',
                   title: v.on_beat === false ? 'a beat waypoint missed' : 'on the beat' }),
      el('span', { className: 'note', textContent: v.note, title: v.note }), open);
  }));
  showCertificate(show.certificate, show.filter_hints);
  await loadDownloads(name);
  return show;
}

async function loadDownloads(name) {
  const exports = await api(`/api/shows/${encode(name)}/exports`);
  const base = `/api/shows/${encode(name)}`;
  const link = (href, text, id) => el('li', {}, el('a', { href, textContent: text, download: '', id: id ?? '' }));
  const items = [link(`${base}/download/show.zip`, 'show folder (.zip)', 'download-show')];
  if (exports.files.length) items.push(link(`${base}/exports.zip`, 'all exports (.zip)', 'download-exports'));
  // What `swarmgpt export` wrote is here too: files of another version say which.
  for (const f of exports.files) {
    const of = f.stale ? ` · ${f.version === null ? 'version unknown' : `of v${f.version}`}, not the current v${exports.version}` : '';
    const item = link(`${base}/exports/${f.path.split('/').map(encode).join('/')}`,
                      `${f.path} (${(f.bytes / 1024).toFixed(0)} kB)${of}`);
    if (f.stale) item.className = 'stale';
    items.push(item);
  }
  $('downloads').replaceChildren(...items);
  if (!$('export-formats').childElementCount) {
    $('export-formats').replaceChildren(...exports.formats.map((f) => el('label', {},
      el('input', { type: 'checkbox', value: f, checked: f !== 'video', name: 'format' }), ` ${f}`)));
  }
}

$('export-form').onsubmit = guarded(async (e) => {
  e.preventDefault();
  if (!state.show) throw new Error('export: open or create a show first');
  const formats = [...document.querySelectorAll('#export-formats input:checked')].map((i) => i.value);
  if (!formats.length) throw new Error('export: tick at least one format');
  const name = state.show.name;
  const end = await followJob(await postJson(`/api/shows/${encode(name)}/export`, { formats }));
  if (end.type === 'done') await loadDownloads(name);
});

// "asked -> got" of one version: what the request asked of each target, what the version got.
function briefTable(version) {
  const brief = version.brief;
  const text = (value) => (value === null || value === undefined ? '' : typeof value === 'string' ? value : JSON.stringify(value));
  const rows = (brief.targets ?? []).map((target) => el('tr', { className: target.ok ? 'ok' : 'not-ok' },
    el('td', { textContent: text(target.name) }), el('td', { textContent: text(target.scope) }),
    el('td', { textContent: text(target.asked) }), el('td', { textContent: text(target.got) }),
    el('td', { className: target.ok ? 'safe' : 'unsafe', textContent: target.ok ? '✔' : '✘' })));
  const head = el('tr', {}, ...['target', 'scope', 'asked', 'got', ''].map((h) => el('th', { textContent: h })));
  const parts = [el('div', { className: 'brief-request', textContent: `v${version.version}: ${text(brief.request)}` })];
  if (brief.reading) parts.push(el('div', { className: 'note', textContent: `read as: ${text(brief.reading)}` }));
  if (rows.length) parts.push(el('table', {}, head, ...rows));
  if (brief.changed) parts.push(el('div', { className: 'note', textContent: `changed: ${text(brief.changed)}` }));
  if (brief.unchanged_parts) parts.push(el('div', { className: 'note', textContent: `kept: ${text(brief.unchanged_parts)}` }));
  return el('div', { className: 'brief', dataset: { version: version.version } }, ...parts);
}

// One chat message; long ones (the song table, the model's JSON) fold open on click.
const FOLD_CHARS = 280;
function messageItem(message) {
  const text = typeof message.content === 'string' ? message.content : JSON.stringify(message.content);
  const body = text.length > FOLD_CHARS || message.role === 'system'
    ? el('details', {}, el('summary', { textContent: `${text.slice(0, FOLD_CHARS)}…` }), text)
    : text;
  return el('li', { className: message.role }, el('span', { className: 'role', textContent: message.role }), body);
}

function showCertificate(c, hints = []) {
  $('certificate-panel').hidden = false;
  const badge = $('badge');
  badge.hidden = false;
  badge.className = c.safe ? 'safe' : 'unsafe';
  badge.textContent = c.safe ? verdict(c) : `NOT SAFE · ${c.violations.length} violation(s)`;
  const rows = [
    ['safe to fly', c.safe ? 'yes' : 'no'],
    ['on the beat', c.on_beat === false ? 'no' : 'yes'],
    ['min scaled distance', `${c.min_scaled_distance.toFixed(3)} (≥ 1 is safe)`],
    ['min distance', `${c.min_distance_m.toFixed(3)} m`],
    ['max speed', `${c.max_speed_mps.toFixed(2)} m/s`],
    ['max acceleration', `${c.max_acceleration_mps2.toFixed(2)} m/s²`],
    ['arena overshoot', `${c.arena_overshoot_m.toFixed(3)} m`],
    ['worst beat miss', `${(c.max_waypoint_error_m * 100).toFixed(1)} cm`],
    ['mean deviation', `${(c.mean_deviation_m * 100).toFixed(1)} cm from the design`],
  ];
  const table = el('table', {}, ...rows.map(([k, v]) => el('tr', {}, el('td', { textContent: k }), el('td', { textContent: v }))));
  const violations = c.violations.slice(0, 8).map((v) => el('div', { className: 'violation', textContent: v.message }));
  const notes = hints.map((h) => el('div', { className: 'hint', textContent: `hint: ${h}` }));
  $('certificate').replaceChildren(table, ...violations, ...notes);
}

// Decoded previews by their ETag: a version is fetched once (the browser revalidates it), and
// decoded once while the page stays open.
const previews = new Map();
async function fetchPreview(name) {
  const response = await fetch(`/api/shows/${encode(name)}/preview`);
  if (!response.ok) {
    const text = await response.text();
    let detail = text;
    try { detail = JSON.parse(text).detail ?? text; } catch { /* not JSON */ }
    throw new Error(detail || response.statusText);
  }
  const key = response.headers.get('ETag');
  if (key && previews.has(key)) return previews.get(key);
  const payload = decodePreview(await response.arrayBuffer());
  if (key) previews.set(key, payload);
  while (previews.size > 4) previews.delete(previews.keys().next().value);
  return payload;
}

async function openShow(name) {
  await loadShowPanels(name);
  const asked = performance.now();
  const payload = await fetchPreview(name);
  state.payload = payload;
  audio.pause();
  clock.own = false;
  clock.parkedAt = payload.t0 < 0 ? 0 : null; // a flight shows its take-off first
  audio.src = `/api/shows/${encode(name)}/song?v=${payload.version}`;
  viewer.load(payload);
  clock.t = payload.t0;
  state.readyMs = performance.now() - asked;
  await loadLibrary();
}

// --- library -------------------------------------------------------------------------------
$('import-show').onchange = guarded(async (e) => {
  const show = await sendFile(e.target, '/api/shows/import');
  if (show) { await loadLibrary(); await openShow(show.name); }
});

async function loadLibrary() {
  const shows = await api('/api/shows');
  $('library').replaceChildren(...shows.map((s) => {
    const open = el('button', { textContent: 'open' });
    open.onclick = guarded(() => openShow(s.name));
    const rename = el('button', { textContent: 'rename' });
    rename.onclick = guarded(async () => {
      const name = window.prompt(`Rename "${s.name}" to`, s.name);
      if (!name || name === s.name) return;
      await postJson(`/api/shows/${encode(s.name)}`, { name }, 'PATCH');
      if (state.show?.name === s.name) await loadShowPanels(name);
      await loadLibrary();
    });
    const remove = el('button', { textContent: 'delete' });
    remove.onclick = guarded(async () => {
      if (!window.confirm(`Delete "${s.name}" and all its versions?`)) return;
      await api(`/api/shows/${encode(s.name)}`, { method: 'DELETE' });
      await loadLibrary();
    });
    return el('li', { dataset: { show: s.name } },
      el('span', { className: 'name', textContent: s.unreadable ? `${s.name} (unreadable: open it to see why)`
                                                                : `${s.name} (v${s.current_version}/${s.versions})` }),
      el('span', { className: s.safe ? 'safe' : 'unsafe', textContent: s.safe ? '✔' : '✘',
                   title: s.safe ? 'safe to fly' : 'not safe to fly' }), open, rename, remove);
  }));
}

// --- the clock -------------------------------------------------------------------------------
// Flight time t, s, on the song's clock. During the song the audio element is the clock; before
// it (take-off, t < 0) and after it (landing) the page's own clock runs (clock.own), and hands
// over to the audio at t = 0.
// parkedAt: where the page put the audio while the flight is outside the song (its seek is not
// the person's).
const clock = { t: 0, own: false, last: null, parkedAt: null };
const songEnd = () => (Number.isFinite(audio.duration) ? audio.duration : state.payload?.song_duration ?? 0);

function seek(t) {
  if (!state.payload) return;
  t = Math.min(Math.max(t, state.payload.t0), state.payload.t_end);
  const playing = clock.own || !audio.paused;
  clock.t = t;
  if (t >= 0 && t < songEnd()) {
    clock.own = false;
    clock.parkedAt = null;
    audio.currentTime = t;
    if (playing) audio.play();
  } else {
    audio.pause();
    clock.parkedAt = t < 0 ? 0 : songEnd();
    audio.currentTime = clock.parkedAt;
    clock.own = playing;
  }
}

// Play the whole flight from take-off (or from where it stands, when it stands in the flight).
function playFlight(from) {
  if (!state.payload) return;
  seek(from ?? state.payload.t0);
  if (clock.t >= 0 && clock.t < songEnd()) audio.play();
  else clock.own = true;
}
$('play-flight').onclick = () => playFlight();
audio.addEventListener('play', () => { clock.own = false; clock.parkedAt = null; });
audio.addEventListener('seeked', () => {
  // The person moved the audio: the song's clock takes over again.
  if (!clock.own && clock.parkedAt !== null && Math.abs(audio.currentTime - clock.parkedAt) > 1e-6) clock.parkedAt = null;
});
audio.addEventListener('ended', () => {
  // The song is over; the landing continues on the page's clock.
  if (state.payload && state.payload.t_end > songEnd()) {
    clock.t = songEnd();
    clock.own = true;
    clock.parkedAt = audio.currentTime;
  }
});

function phaseOf(t, p) {
  if (t < 0) return 'take-off';
  if (t > p.song_duration) return 'landing';
  return 'song';
}

function tick(now) {
  const p = state.payload;
  if (clock.own && p) {
    const before = clock.t;
    clock.t += clock.last === null ? 0 : (now - clock.last) / 1000;
    if (before < 0 && clock.t >= 0 && clock.t < songEnd()) { // take-off done: the song starts
      clock.own = false;
      audio.currentTime = clock.t;
      audio.play();
    } else if (clock.t >= p.t_end) { // landed: the flight stands at its end
      clock.t = p.t_end;
      clock.own = false;
      clock.parkedAt = audio.currentTime;
    }
  } else if (clock.parkedAt === null) {
    clock.t = audio.currentTime; // the song: the audio element is the clock
  }
  clock.last = now;
  viewer.render(clock.t);
  drawTimeline($('timeline'), p, clock.t);
  drawDistance($('distance-plot'), p, clock.t);
  const shown = p ? `${clock.t.toFixed(1)} s · ${phaseOf(clock.t, p)}` : '';
  if ($('clock').textContent !== shown) $('clock').textContent = shown; // no layout when unchanged
  requestAnimationFrame(tick);
}
$('timeline').onclick = (e) => {
  if (!state.payload) return;
  const box = e.target.getBoundingClientRect(), p = state.payload;
  seek(p.t0 + ((e.clientX - box.left) / box.width) * (p.t_end - p.t0));
};
requestAnimationFrame(tick);

// For tests and the curious: what the scene shows right now.
window.swarmgpt = {
  viewer, state, clock, seek, playFlight,
  sceneTime: () => viewer.time,
  scenePositions: () => viewer.scenePositions(),
  showPosition: (d, t) => viewer.positionAt(d, t),
};

guarded(async () => { await loadSongs(); await loadLibrary(); document.body.dataset.ready = 'yes'; })();
