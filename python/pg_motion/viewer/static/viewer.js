// The viewer's pages: Library, Query and Long takes, over the server's API (server.py). Every
// text from the database reaches the page as textContent, never as markup.

import { Stage, Figure, decodeClip, drawStill, BACKGROUND_CSS } from './figures.js';

const stage = new Stage();
let info = null;
let page = null;        // the page shown: its stop() ends its timers and figures
let generation = 0;     // bumped by each route, so a late answer of an old page is dropped

// What tests and benchmarks read of the page.
window.pgm = {
  ready: false, page: null, firstFrameMs: null, figures: 0, stage,
  background: [1, 3, 5].map((i) => parseInt(BACKGROUND_CSS.slice(i, i + 2), 16)),
};

// ----------------------------------------------------------------------------- helpers

function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === 'class') e.className = v;
    else if (k === 'text') e.textContent = v;
    else if (k.startsWith('on')) e.addEventListener(k.slice(2), v);
    else if (v !== null && v !== undefined && v !== false) e.setAttribute(k, v === true ? '' : v);
  }
  for (const c of children) if (c !== null && c !== undefined) e.append(c);
  return e;
}

class ApiError extends Error {
  constructor(body, status) {
    super(body.error || `HTTP ${status}`);
    this.sqlstate = body.sqlstate || null;
    this.hint = body.hint || null;
  }
}

function url(path, params = {}) {
  const q = new URLSearchParams();
  for (const [k, v] of Object.entries(params)) if (v !== null && v !== undefined && v !== '') q.set(k, v);
  const s = q.toString();
  return s ? `${path}?${s}` : path;
}

async function failure(response) {
  let body = {};
  try { body = await response.json(); } catch (e) { body = { error: `HTTP ${response.status}` }; }
  return new ApiError(body, response.status);
}

async function getJSON(path, params) {
  const r = await fetch(url(path, params));
  if (!r.ok) throw await failure(r);
  return r.json();
}

async function getClip(path, params) {
  const r = await fetch(url(path, params));
  if (!r.ok) throw await failure(r);
  return decodeClip(await r.arrayBuffer());
}

// Clips of a table in one request (/api/clips): a Map from key to clip.
async function getClips(table, ids) {
  const out = new Map();
  if (!ids.length) return out;
  const r = await fetch(url('/api/clips', { table, ids: ids.join(',') }));
  if (!r.ok) throw await failure(r);
  const buf = await r.arrayBuffer();
  const view = new DataView(buf);
  let at = 4;
  for (let i = 0; i < view.getUint32(0, true); i++) {
    const id = Number(view.getBigInt64(at, true));
    const length = view.getUint32(at + 8, true);
    out.set(id, decodeClip(buf.slice(at + 12, at + 12 + length)));
    at += 12 + length;
  }
  return out;
}

function showError(err) {
  const box = document.getElementById('error');
  box.replaceChildren();
  if (!err) { box.hidden = true; return; }
  box.append(el('span', { text: err.message }));
  if (err.sqlstate) box.append(' ', el('span', { class: 'sqlstate', text: `SQLSTATE ${err.sqlstate}` }));
  if (err.hint) box.append(el('span', { class: 'hint', text: err.hint }));
  box.hidden = false;
}

// Runs an async step of a page; its error goes to the banner.
async function guarded(fn) {
  try { return await fn(); } catch (err) { showError(err); return undefined; }
}

function fmt(x, digits = 3) { return x === null || x === undefined ? '' : Number(x).toFixed(digits); }

function seconds(s) { return s === null || s === undefined ? '' : `${Number(s).toFixed(2)} s`; }

function tableSelect(names, chosen) {
  const s = el('select', { name: 'table' });
  const all = names.includes(chosen) || !chosen ? names : [chosen, ...names];
  for (const n of all) s.append(el('option', { value: n, text: n, selected: n === chosen }));
  return s;
}

// The query chooser of the Query and Long takes pages: a clip of a table by key, or an upload.
function querySource(params, onChoose, most) {
  const table = tableSelect(info.libraries, params.table || info.default_table);
  const k = el('select', { name: 'k' });
  for (const n of [1, 3, 5, 8, 10, 12, 20, 50].filter((n) => n <= most)) {
    k.append(el('option', { value: n, text: String(n), selected: n === Number(params.k || 10) }));
  }
  const id = el('input', { name: 'id', type: 'number', min: 0, value: params.id || '', style: 'width:7em' });
  const files = el('input', { name: 'file', type: 'file', multiple: true, accept: '.bvh,.asf,.amc,.fbx,.glb,.gltf,.gz' });
  const fps = el('input', { name: 'fps', type: 'number', min: 1, value: '120', style: 'width:5em', title: 'frame rate of an AMC file' });
  const go = el('button', { class: 'primary', type: 'button', text: 'Use clip', onclick: () => onChoose({ table: table.value, id: id.value, k: k.value }) });
  const send = el('button', { type: 'button', text: 'Upload', onclick: () => guarded(async () => {
    if (!files.files.length) throw new ApiError({ error: 'choose a .bvh, .fbx, .glb or .gltf file, or an .asf and an .amc file' });
    const form = new FormData();
    for (const f of files.files) form.append('file', f, f.name);
    form.append('fps', fps.value);
    const r = await fetch('/api/upload', { method: 'POST', body: form });
    if (!r.ok) throw await failure(r);
    const up = await r.json();
    onChoose({ table: table.value, upload: up.upload, k: k.value });
  }) });
  return el('div', { class: 'controls' }, el('label', {}, 'top k', k),
    el('fieldset', {}, el('legend', { text: 'A clip of the library' }),
      el('label', {}, 'table', table), el('label', {}, 'key', id), go),
    el('fieldset', {}, el('legend', { text: 'Or a file (BVH, FBX, glTF, or ASF with AMC; gzipped too): not stored' }),
      el('label', {}, 'file', files), el('label', {}, 'AMC fps', fps), send));
}

// Play / pause, a scrub bar and a speed: drives `clock.phase` (0..1) or `clock.t` (seconds).
function playerControls(clock) {
  const play = el('button', { id: 'play', type: 'button', text: 'Pause' });
  const scrub = el('input', { id: 'scrub', type: 'range', min: 0, max: 1000, value: 0 });
  const speed = el('select', { id: 'speed' });
  for (const s of [0.25, 0.5, 1, 2]) speed.append(el('option', { value: s, text: `${s}x`, selected: s === 1 }));
  play.addEventListener('click', () => { clock.playing = !clock.playing; play.textContent = clock.playing ? 'Pause' : 'Play'; });
  scrub.addEventListener('input', () => { clock.playing = false; play.textContent = 'Play'; clock.phase = scrub.value / 1000; });
  speed.addEventListener('change', () => { clock.speed = Number(speed.value); });
  clock.scrub = scrub;
  return el('div', { class: 'player' }, play, el('label', {}, 'time ', scrub), el('label', {}, 'speed ', speed),
    el('span', { class: 'muted', text: 'drag a figure to orbit, wheel to zoom' }));
}

function newClock(duration) {
  return { playing: true, phase: 0, speed: 1, duration: Math.max(duration, 0.1), last: null, scrub: null };
}

// Moves a clock on by the time since its last call.
function tick(clock, now) {
  const dt = clock.last === null ? 0 : Math.min(now - clock.last, 0.25);
  clock.last = now;
  if (clock.playing) clock.phase = (clock.phase + dt * clock.speed / clock.duration) % 1;
  if (clock.scrub && clock.playing) clock.scrub.value = Math.round(clock.phase * 1000);
}

// The page of route `gen` has drawn what it shows (tests and benchmarks wait for this).
function markReady(gen) {
  if (gen !== generation) return;
  window.pgm.ready = true;
  window.pgm.readyHash = location.hash;
}

function stopStage() {
  stage.stop();
  stage.onFrame = null;
  stage.clear();
  window.pgm.ready = false;
  window.pgm.figures = 0;
}

// ----------------------------------------------------------------------------- Library

async function libraryPage(root, params, gen) {
  const data = await getJSON('/api/library', params);
  if (gen !== generation) return;
  const table = tableSelect(info.libraries, data.table);
  const label = el('select', { name: 'label' }, el('option', { value: '', text: 'every label' }));
  for (const l of data.labels) label.append(el('option', { value: l.label, text: `${l.label} (${l.clips})`, selected: l.label === params.label }));
  const column = el('select', { name: 'column' });
  for (const c of data.text_columns) column.append(el('option', { value: c, text: c, selected: c === (params.column || data.title_column) }));
  const contains = el('input', { name: 'contains', value: params.contains || '', placeholder: 'contains…' });
  const apply = () => { location.hash = url('#/library', { table: table.value, label: label.value, column: column.value, contains: contains.value }); };
  contains.addEventListener('keydown', (e) => { if (e.key === 'Enter') apply(); });
  table.addEventListener('change', () => { location.hash = url('#/library', { table: table.value }); });
  label.addEventListener('change', apply);
  const controls = el('div', { class: 'controls' }, el('label', {}, 'table', table), el('label', {}, 'label', label),
    el('label', {}, 'text column', column), el('label', {}, 'filter', contains), el('button', { type: 'button', text: 'Filter', onclick: apply }));
  const grid = el('div', { class: 'grid' });
  const canvases = new Map();
  for (const row of data.rows) {
    const c = el('canvas', { class: 'still' });
    canvases.set(row.id, c);
    grid.append(el('div', { class: 'card', 'data-id': row.id, onclick: () => { location.hash = url('#/query', { table: data.table, id: row.id }); } },
      c, el('div', { class: 'caption' }, el('div', { class: 'name', text: row.name ?? `#${row.id}`, title: row.name ?? '' }),
        el('div', { class: 'muted', text: `${row.label ?? ''} · ${seconds(row.seconds)} · #${row.id}` }))));
  }
  const last = Math.max(0, Math.ceil(data.total / data.page_rows) - 1);
  const go = (p) => { location.hash = url('#/library', { ...params, page: p }); };
  const pager = el('div', { class: 'pager' },
    el('button', { type: 'button', text: '‹ previous', disabled: data.page === 0, onclick: () => go(data.page - 1) }),
    el('span', { text: `page ${data.page + 1} of ${last + 1} · ${data.total} clips` }),
    el('button', { type: 'button', text: 'next ›', disabled: data.page >= last, onclick: () => go(data.page + 1) }));
  root.replaceChildren(controls, pager, grid);
  if (!data.rows.length) { markReady(gen); return; }
  const r = await fetch(url('/api/stills', { table: data.table, ids: data.rows.map((x) => x.id).join(',') }));
  if (!r.ok) throw await failure(r);
  const buf = await r.arrayBuffer();
  if (gen !== generation) return;
  const view = new DataView(buf);
  const count = view.getUint32(0, true);
  const head = info.joints.indexOf('head');
  for (let i = 0, at = 4; i < count; i++, at += 8 + 51 * 4) {
    const id = Number(view.getBigInt64(at, true));
    const pose = new Float32Array(buf.slice(at + 8, at + 8 + 51 * 4));
    const c = canvases.get(id);
    if (c) drawStill(c, pose, info.parents, head);
  }
  markReady(gen);
}

// ----------------------------------------------------------------------------- Query

function verdictLine(e) {
  if (!e) return null;
  const word = e.similar ? 'similar' : 'dissimilar';
  return el('div', { class: `verdict ${word}`, text: `tree: ${word} · leaf ${e.leaf} · ${Math.round(100 * e.share)}% same class` });
}

function chips(e) {
  const box = el('div', { class: 'chips' });
  for (const n of (e ? e.nodes : [])) {
    box.append(el('span', { class: `chip ${n.branch}`, title: `distance ${fmt(n.distance)} against threshold ${fmt(n.threshold)}`, text: n.name }));
  }
  return box;
}

async function queryPage(root, params, gen) {
  const source = querySource(params, (q) => { location.hash = url('#/query', q); }, info.max_k);
  if (!params.id && !params.upload) {
    root.replaceChildren(source, el('p', { class: 'note', text: 'Choose a clip of the library (the Library page links every one) or upload a file.' }));
    markReady(gen);
    return;
  }
  root.replaceChildren(source, el('p', { class: 'note', text: 'Searching…' }));
  const data = await getJSON('/api/query', params);
  if (gen !== generation) return;
  const q = data.query;
  const [query, answers] = await Promise.all([
    getClip('/api/clip', q.upload ? { upload: q.upload } : { table: data.table, id: q.id }),
    getClips(data.table, data.answers.map((a) => a.id)),
  ]);
  const clips = [query, ...data.answers.map((a) => answers.get(a.id))];
  if (gen !== generation) return;
  const clock = newClock(clips[0].seconds);
  const figuresBox = el('div', { class: 'figures' });
  const cards = [];
  const queryCard = el('div', { class: 'figure query', 'data-role': 'query' }, el('canvas', { class: 'fig' }),
    el('div', { class: 'caption' }, el('div', { class: 'title', text: `query: ${q.name ?? '#' + q.id}` }),
      el('div', { class: 'muted', text: `${q.label ?? (q.upload ? 'uploaded, not stored' : '')} · ${seconds(q.seconds)}` }),
      chips({ nodes: [] })));
  cards.push(queryCard);
  data.answers.forEach((a, i) => {
    const title = el('div', { class: 'title', text: `${i + 1}. ${a.name ?? '#' + a.id}`, title: 'make this clip the query',
      onclick: () => { location.hash = url('#/query', { table: data.table, id: a.id, k: params.k }); } });
    cards.push(el('div', { class: 'figure answer', 'data-id': a.id, 'data-role': 'answer' }, el('canvas', { class: 'fig' }),
      el('div', { class: 'caption' }, title,
        el('div', { class: 'muted', text: `${a.label ?? ''} · score ${fmt(a.score, 4)} · ${seconds(a.seconds)}` }),
        verdictLine(a.explain), chips(a.explain))));
  });
  figuresBox.append(...cards);
  const extra = [];
  if (q.upload && !info.read_only) extra.push(storeForm(data.table, q));
  const order = el('p', { class: 'note', text: `The tree asks the joints in this order: ${(data.tree_order || []).join(', ')}. `
    + 'On each answer the joints it compared are marked, green where it found them similar, red where not; figures play in step (each over its own duration).' });
  root.replaceChildren(source, playerControls(clock), order, ...extra, figuresBox);
  stopStage();
  const figures = clips.map((c, i) => new Figure(stage, cards[i].querySelector('canvas'), c, info.parents));
  figures.forEach((f) => stage.add(f));
  // The query shows the joints every answer's walk compared; each answer its own.
  const asked = new Map();
  data.answers.forEach((a, i) => {
    figures[i + 1].mark(a.explain ? a.explain.nodes : []);
    for (const n of (a.explain ? a.explain.nodes : [])) if (!asked.has(n.joint)) asked.set(n.joint, n);
  });
  figures[0].mark([...asked.values()].map((n) => ({ ...n, branch: 'similar' })));
  queryCard.querySelector('.chips').replaceWith(chips({ nodes: [...asked.values()].map((n) => ({ ...n, branch: 'similar' })) }));
  stage.onFrame = (now) => {
    tick(clock, now);
    for (const f of figures) f.setFrame(clock.phase * (f.clip.frames - 1));
  };
  stage.firstDrawn = null;
  stage.start();
  window.pgm.figures = figures.length;
  window.addEventListener('pgm-first-frame', () => {
    window.pgm.firstFrameMs = window.pgm.firstFrameMs ?? stage.firstDrawn;
    markReady(gen);
  }, { once: true });
}

function storeForm(table, q) {
  const name = el('input', { name: 'name', value: q.name || '' });
  const label = el('input', { name: 'label', value: '' });
  const done = el('span', { class: 'muted' });
  const store = el('button', { type: 'button', text: `Store in ${table}`, onclick: () => guarded(async () => {
    const r = await fetch('/api/store', { method: 'POST', headers: { 'Content-Type': 'application/json' },
      body: JSON.stringify({ upload: q.upload, table, name: name.value, label: label.value }) });
    if (!r.ok) throw await failure(r);
    const s = await r.json();
    done.textContent = `stored as #${s.id}`;
  }) });
  return el('div', { class: 'controls' }, el('label', {}, 'name', name), el('label', {}, 'label', label), store, done);
}

// ----------------------------------------------------------------------------- Long takes

function timeline(take, hits, onPick) {
  const ns = 'http://www.w3.org/2000/svg';
  const svg = document.createElementNS(ns, 'svg');
  svg.setAttribute('class', 'timeline');
  svg.setAttribute('viewBox', '0 0 1000 34');
  svg.setAttribute('preserveAspectRatio', 'none');
  const track = document.createElementNS(ns, 'rect');
  Object.entries({ class: 'track', x: 0, y: 4, width: 1000, height: 26, rx: 3 }).forEach(([k, v]) => track.setAttribute(k, v));
  svg.append(track);
  for (const h of hits) {
    const r = document.createElementNS(ns, 'rect');
    const x = (1000 * h.start) / take.frames, w = Math.max(3, (1000 * (h.end - h.start)) / take.frames);
    Object.entries({ class: 'hit', x, y: 4, width: w, height: 26, 'data-rank': h.rank }).forEach(([k, v]) => r.setAttribute(k, v));
    const tip = document.createElementNS(ns, 'title');
    tip.textContent = `hit ${h.rank}: frames ${h.start}-${h.end}, score ${fmt(h.score, 4)}`;
    r.append(tip);
    r.addEventListener('click', () => onPick(h, r));
    svg.append(r);
    const t = document.createElementNS(ns, 'text');
    t.setAttribute('x', x + 2); t.setAttribute('y', 21); t.textContent = String(h.rank);
    svg.append(t);
  }
  return svg;
}

async function takesPage(root, params, gen) {
  const segments = tableSelect(info.segments, params.segments || info.segments[0]);
  const search = (q) => { location.hash = url('#/takes', { ...q, segments: segments.value }); };
  const head = el('div', { class: 'controls' }, el('label', {}, 'segments table', segments));
  const source = querySource(params, search, info.max_hits);
  if (!info.segments.length) {
    root.replaceChildren(el('p', { class: 'note', text: 'No table here is filled by motion_segments_trigger: see the reference, "Long takes", to cut takes into segments.' }));
    markReady(gen);
    return;
  }
  if (!params.id && !params.upload) {
    root.replaceChildren(head, source, el('p', { class: 'note', text: 'Choose a query clip to find where its action happens in the takes.' }));
    markReady(gen);
    return;
  }
  root.replaceChildren(head, source, el('p', { class: 'note', text: 'Searching…' }));
  const data = await getJSON('/api/takes', { ...params, segments: segments.value });
  if (gen !== generation) return;
  const byTake = new Map(data.takes.map((t) => [t.id, { ...t, hits: [] }]));
  data.hits.forEach((h, i) => { h.rank = i + 1; byTake.get(h.take)?.hits.push(h); });
  const list = el('div', {});
  const player = el('div', {});
  for (const t of byTake.values()) {
    list.append(el('div', { class: 'take', 'data-take': t.id },
      el('div', { class: 'label', text: `${t.name ?? 'take ' + t.id} · ${t.frames} frames at ${t.fps} fps · ${t.hits.length} hit(s)` }),
      timeline(t, t.hits, (h, rect) => guarded(async () => {
        list.querySelectorAll('.hit.chosen').forEach((x) => x.classList.remove('chosen'));
        rect.classList.add('chosen');
        await playHit(player, data, t, h, gen);
      }))));
  }
  const summary = el('p', { class: 'note', text: data.hits.length
    ? `${data.hits.length} hits in ${byTake.size} take(s) of ${data.takes_table}, best first; click one to play its window with ${data.context_seconds} s of context.`
    : 'No hits: the segments table has no window of a fitting duration.' });
  root.replaceChildren(head, source, summary, list, player);
  stopStage();
  markReady(gen);
}

async function playHit(player, data, take, hit, gen) {
  const q = data.query;
  const [qclip, wclip] = await Promise.all([
    getClip('/api/clip', q.upload ? { upload: q.upload } : { table: data.query_table, id: q.id }),
    getClip('/api/take', { segments: data.segments, take: hit.take, start: hit.start, end: hit.end }),
  ]);
  if (gen !== generation) return;
  stopStage();
  const line = el('canvas', { class: 'window-line' });
  const qcard = el('div', { class: 'figure query', 'data-role': 'query' }, el('canvas', { class: 'fig' }),
    el('div', { class: 'caption' }, el('div', { class: 'title', text: `query: ${q.name ?? '#' + q.id}` }),
      el('div', { class: 'muted', text: seconds(q.seconds) })));
  const wcard = el('div', { class: 'figure', 'data-role': 'window' }, el('canvas', { class: 'fig' }), line,
    el('div', { class: 'caption' }, el('div', { class: 'title', text: `hit ${hit.rank}: ${take.name ?? 'take ' + take.id}, frames ${hit.start}-${hit.end}` }),
      el('div', { class: 'muted', text: `score ${fmt(hit.score, 4)} · grey: the context around the window` })));
  const windowSeconds = wclip.seconds;
  const clock = newClock(windowSeconds);
  player.replaceChildren(playerControls(clock), el('div', { class: 'two' }, qcard, wcard));
  const qf = new Figure(stage, qcard.querySelector('canvas'), qclip, info.parents);
  const wf = new Figure(stage, wcard.querySelector('canvas'), wclip, info.parents);
  wf.inside = [hit.start, hit.end];
  stage.add(qf); stage.add(wf);
  // The query starts where the hit's window does.
  const offset = (hit.start - wclip.firstFrame) / (wclip.fps * wclip.step);
  const drawLine = (frame) => {
    const w = line.width = line.clientWidth, h = line.height = line.clientHeight;
    const ctx = line.getContext('2d');
    ctx.fillStyle = '#e8ecf0'; ctx.fillRect(0, 0, w, h);
    const total = wclip.frames * wclip.step;
    ctx.fillStyle = '#1f6fd1';
    ctx.fillRect(w * (hit.start - wclip.firstFrame) / total, 0, w * (hit.end - hit.start) / total, h);
    ctx.fillStyle = '#d64545';
    ctx.fillRect(w * frame / wclip.frames - 1, 0, 2, h);
  };
  stage.onFrame = (now) => {
    tick(clock, now);
    const t = clock.phase * windowSeconds;
    wf.setFrame(t * wclip.fps);
    qf.setFrame((t - offset) * qclip.fps);
    drawLine(wf.frame);
  };
  stage.firstDrawn = null;
  stage.start();
  window.pgm.figures = 2;
  window.addEventListener('pgm-first-frame', () => markReady(gen), { once: true });
}

// ----------------------------------------------------------------------------- routing

const pages = { library: libraryPage, query: queryPage, takes: takesPage };

async function route() {
  const [path, query] = (location.hash.replace(/^#/, '') || '/library').split('?');
  const name = path.replace(/^\//, '') || 'library';
  const params = Object.fromEntries(new URLSearchParams(query || ''));
  const gen = ++generation;
  stopStage();
  showError(null);
  window.pgm.page = name;
  document.querySelectorAll('header nav a').forEach((a) => a.classList.toggle('active', a.dataset.page === name));
  const root = document.getElementById('page');
  const fn = pages[name] || libraryPage;
  try {
    await fn(root, params, gen);
  } catch (err) {
    // A page that failed shows its error: that is what it draws.
    showError(err);
    markReady(gen);
  }
}

async function start() {
  info = await guarded(() => getJSON('/api/info'));
  if (!info) return;
  document.getElementById('database').textContent =
    `database ${info.database} · ${info.read_only ? 'read-only' : 'storing uploads allowed'}` + (info.active_model ? ` · model ${info.active_model}` : ' · no active model');
  window.addEventListener('hashchange', route);
  await route();
}

start();
