'use strict';
// The teacher's workbench: the class (RUBIGram, timeline, preferences,
// ratings), people (enrol, photos, relabel, delete, unknown faces), a
// child's page and the class over time. Every action is a call to this
// dashboard's /api/*, which calls rubid with the signed-in teacher's token.
const $ = id => document.getElementById(id);
const el = Charts.el;
const CHANNELS = ['anger','disgust','fear','joy','sadness','surprise','neutral'];
const TABS = ['class', 'people', 'child', 'weeks'];
let rubigram = null, prefs = null, judges = [], people = [], timeline = null;
let weeks = null, childData = null, daysData = null;

let csrf = '';
// Every call is same-origin with the session cookie; a POST carries the
// session's CSRF token and a JSON body. A 401 (session ended) shows sign-in.
async function api(path, options) {
  options = Object.assign({credentials: 'same-origin'}, options || {});
  if (options.method === 'POST') {
    options.headers = Object.assign({'Content-Type': 'application/json', 'X-CSRF-Token': csrf},
                                    options.headers || {});
  }
  const r = await fetch(path, options);
  if (r.status === 401 && path !== '/api/logout') { location.reload(); }
  let body;
  try { body = await r.json(); } catch (e) { throw new Error('HTTP ' + r.status); }
  if (!r.ok) {
    const err = new Error((body.code || r.status) + ': ' + (body.error || r.statusText));
    err.body = body; err.code = body.code;
    throw err;
  }
  return body;
}
function post(path, body) { return api(path, {method: 'POST', body: JSON.stringify(body)}); }
async function logout() {
  try { await api('/api/logout', {method: 'POST', body: '{}'}); } catch (e) { /* gone already */ }
  location.reload();
}
function classroom() { return $('classroom').value.trim(); }
function common() {
  const p = new URLSearchParams();
  p.set('classroom', classroom());
  if ($('from').value.trim()) p.set('from', $('from').value.trim());
  if ($('to').value.trim()) p.set('to', $('to').value.trim());
  return p;
}
function fmt(x, d) { return Number(x).toFixed(d === undefined ? 3 : d); }
function personName(id) {
  const p = people.find(p => p.person_id === id);
  if (p) return p.name;
  const n = rubigram && rubigram.nodes.find(n => n.person_id === id);
  return n && n.name ? n.name : id;
}
const short = personName;
function roleName(r) {
  return {ROLE_TODDLER: 'child', ROLE_ADULT: 'adult', ROLE_TEACHER: 'teacher'}[r] || 'unspecified';
}
function setReady(tab, ok) { document.body.dataset['ready' + tab[0].toUpperCase() + tab.slice(1)] = ok ? 'ok' : 'error'; }
function pageUrl(changes) {
  const q = new URLSearchParams(location.search);
  for (const k in changes) { if (changes[k] === null || changes[k] === '') q.delete(k); else q.set(k, changes[k]); }
  return '?' + q.toString();
}

// ------------------------------------------------------------------ RUBIGram
async function loadRubigram() {
  $('rubigram-error').textContent = '';
  try {
    const p = common();
    p.set('weighting', $('weighting').value);
    p.set('min_support', $('min-support').value || '0');
    rubigram = await api('/api/rubigram?' + p);
    drawRubigram();
  } catch (e) { rubigram = null; $('rubigram').innerHTML = ''; $('rubigram-error').textContent = e.message; throw e; }
}
function edgeOptions() {
  return {mode: $('edge-mode').value, threshold: Number($('cc-threshold').value), k: Math.max(1, Number($('topk').value) || 1),
          layout: $('layout').value, corrected: $('corrected').checked};
}
// Draws a RUBIGram into `svg`; `positions` (id -> [0..1, 0..1]) when given.
function drawGram(svg, g, opts, positions) {
  svg.innerHTML = '';
  if (!g) return {};
  const nodes = g.nodes, n = nodes.length, W = 560, H = 470, M = 46;
  const ids = nodes.map(d => d.person_id);
  const pos01 = positions || (opts.layout === 'spectral' ? Charts.spectralLayout(ids, g.edges) : Charts.circleLayout(ids));
  const pos = {};
  for (const id of ids) {
    const p = pos01[id] || [0.5, 0.5];
    pos[id] = [M + (W - 2 * M) * p[0], M - 14 + (H - 2 * M) * p[1]];
  }
  let maxSec = 0, maxCc = 1e-12;
  nodes.forEach(d => { maxSec = Math.max(maxSec, d.seconds_with_rubi); });
  g.edges.forEach(e => { maxCc = Math.max(maxCc, Math.abs(e.chance_corrected)); });
  const shown = Charts.filterEdges(g.edges, opts.mode, opts.threshold, opts.k);
  for (const e of shown) {
    if (!pos[e.person_id_a] || !pos[e.person_id_b]) continue;
    const w = opts.corrected ? 10 * Math.abs(e.chance_corrected) / maxCc : 14 * e.p_joint;
    const [x1, y1] = pos[e.person_id_a], [x2, y2] = pos[e.person_id_b];
    const line = el('svg:line', {x1: fmt(x1, 1), y1: fmt(y1, 1), x2: fmt(x2, 1), y2: fmt(y2, 1),
      'stroke-width': fmt(Math.max(w, 0.6), 2), 'stroke-opacity': 0.75,
      class: 'edge ' + (e.chance_corrected >= 0 ? 'positive' : 'negative'),
      stroke: e.chance_corrected >= 0 ? '#d62728' : '#1f77b4'}, svg);
    el('svg:title', {}, line, short(e.person_id_a) + ' - ' + short(e.person_id_b) + ': P(x,y) = ' +
       fmt(e.p_joint) + ', chance-corrected ' + fmt(e.chance_corrected, 4));
  }
  for (const d of nodes) {
    const [x, y] = pos[d.person_id];
    const r = 6 + 16 * Math.sqrt(maxSec > 0 ? d.seconds_with_rubi / maxSec : 0);
    const c = el('svg:circle', {cx: fmt(x, 1), cy: fmt(y, 1), r: fmt(r, 1), class: 'node', fill: '#f0a030',
                                stroke: '#555', 'data-person': d.person_id}, svg);
    el('svg:title', {}, c, (d.name || d.person_id) + ': P(x) = ' + fmt(d.p) + ', ' +
       fmt(d.seconds_with_rubi / 60, 1) + ' min with RUBI');
    el('svg:text', {x: fmt(x, 1), y: fmt(y + r + 12, 1), 'text-anchor': 'middle', class: 'label'}, svg,
       d.name || d.person_id);
  }
  if (!n) el('svg:text', {x: 20, y: 30}, svg, 'No ended activity with known children in this range.');
  return {positions: pos01, shown: shown.length};
}
function drawRubigram() {
  if (!rubigram) { $('rubigram').innerHTML = ''; return; }
  const opts = edgeOptions();
  $('cc-threshold-value').textContent = fmt(opts.threshold, 3);
  $('cc-threshold').disabled = opts.mode !== 'threshold';
  $('topk').disabled = opts.mode !== 'topk';
  const r = drawGram($('rubigram'), rubigram, opts);
  $('rubigram-info').textContent = rubigram.nodes.length + ' children, ' + rubigram.total_intervals +
      ' activities, ' + fmt(rubigram.total_seconds / 60, 1) + ' min; ' + r.shown + ' of ' +
      rubigram.edges.length + ' pairs drawn';
}
function gramCsv(g) {
  const rows = [['person_a', 'name_a', 'person_b', 'name_b', 'p_joint', 'chance_corrected',
                 'intervals_together', 'seconds_together']];
  for (const e of (g ? g.edges : [])) {
    rows.push([e.person_id_a, short(e.person_id_a), e.person_id_b, short(e.person_id_b), e.p_joint,
               e.chance_corrected, e.intervals_together, e.seconds_together]);
  }
  return rows;
}

async function loadPrefs() {
  $('prefs-error').textContent = '';
  try {
    const p = common();
    p.set('channel', $('pref-channel').value);
    p.set('threshold', $('threshold').value);
    prefs = await api('/api/preferences?' + p);
  } catch (e) { prefs = null; $('prefs-error').textContent = e.message; drawPrefs(); throw e; }
  drawPrefs(); drawRatingsForm(); fillTimelineActivities();
}
function drawPrefs(meanRanks) {
  const tb = $('prefs-table').tBodies[0]; tb.innerHTML = '';
  $('prefs-chart').innerHTML = '';
  if (!prefs) return;
  Charts.bars($('prefs-chart'), prefs.activities.map(a => ({label: a.name, values: [100 * a.normalized_count]})),
              [{name: 'share of faces with ' + $('pref-channel').value + ' > ' + $('threshold').value, color: '#f0a030'}],
              {unit: '% of faces', fmt: v => fmt(v, 0), cls: 'pref-bar'});
  for (const a of prefs.activities) {
    const tr = el('tr', {class: 'pref', 'data-activity': a.name}, tb);
    el('td', {class: 'name'}, tr, a.name);
    el('td', {}, tr, a.kind.replace('ACTIVITY_KIND_', '').toLowerCase());
    el('td', {}, tr, a.trials);
    el('td', {}, tr, fmt(a.activity_seconds / 60, 1));
    el('td', {}, tr, a.faces_seen);
    el('td', {}, tr, a.raw_count);
    const td = el('td', {}, tr);
    // CSSOM, not a style attribute: the CSP allows no inline styles.
    el('span', {class: 'bar'}, td).style.width = fmt(60 * a.normalized_count, 1) + 'px';
    td.appendChild(document.createTextNode(' ' + fmt(100 * a.normalized_count, 1) + '%'));
    el('td', {}, tr, fmt(a.per_minute, 2));
    el('td', {class: 'rank'}, tr, fmt(a.rank_normalized, 1));
    el('td', {class: 'mean-rank'}, tr, meanRanks && a.name in meanRanks ? fmt(meanRanks[a.name], 2) : '');
  }
}
function activityNames() { return prefs ? prefs.activities.map(a => a.name).sort() : []; }
function drawRatingsForm() {
  const t = $('ratings-form'), names = activityNames();
  t.tHead.innerHTML = ''; t.tBodies[0].innerHTML = '';
  const hr = el('tr', {}, t.tHead); el('th', {}, hr, 'Activity');
  judges.forEach((j, ji) => {
    const th = el('th', {}, hr);
    const inp = el('input', {value: j.judge, class: 'judge'}, th);
    inp.oninput = () => { judges[ji].judge = inp.value; };
  });
  for (const name of names) {
    const tr = el('tr', {}, t.tBodies[0]); el('td', {class: 'name'}, tr, name);
    judges.forEach((j, ji) => {
      const inp = el('input', {type: 'number', class: 'rank', step: 'any',
                               value: name in j.ranks ? j.ranks[name] : ''}, el('td', {}, tr));
      inp.oninput = () => { if (inp.value === '') delete judges[ji].ranks[name];
                            else judges[ji].ranks[name] = Number(inp.value); };
    });
  }
}
async function compare() {
  $('compare-error').textContent = '';
  const tb = $('compare-table').tBodies[0]; tb.innerHTML = '';
  const body = {classroom: $('classroom').value.trim(), threshold: Number($('threshold').value),
                score: $('score').value, judges: judges};
  if ($('from').value.trim()) body.from = $('from').value.trim();
  if ($('to').value.trim()) body.to = $('to').value.trim();
  try {
    const c = await api('/api/compare', {method: 'POST', body: JSON.stringify(body)});
    const meanRanks = {};
    c.activities.forEach((a, i) => { meanRanks[a] = c.mean_ranks[i]; });
    drawPrefs(meanRanks);
    for (const ch of c.channels) {
      const tr = el('tr', {class: 'channel'}, tb);
      el('td', {}, tr, ch.channel.replace('EXPRESSION_CHANNEL_', '').toLowerCase());
      el('td', {class: 'r'}, tr, ch.vs_mean.defined ? fmt(ch.vs_mean.r) : 'n/a');
      el('td', {}, tr, ch.vs_mean.defined ? fmt(ch.vs_mean.p_two_tailed, 4) : '');
      el('td', {}, tr, fmt(ch.mean_r_over_judges));
    }
    $('judges-agreement').textContent = c.judge_pairs.length ?
        'Judges agree with each other: mean r = ' + fmt(c.mean_pairwise_judge_r) : 'One judge.';
  } catch (e) { $('compare-error').textContent = e.message; }
}
function loadRatingsFile(file) {
  const reader = new FileReader();
  reader.onload = () => {
    try {
      const doc = JSON.parse(reader.result);
      const list = Array.isArray(doc) ? doc : doc.judges;
      if (!Array.isArray(list)) throw new Error('expected [{"judge": ..., "ranks": {...}}, ...] or {"judges": [...]}');
      judges = list.map(j => ({judge: String(j.judge), ranks: Object.assign({}, j.ranks)}));
      drawRatingsForm();
    } catch (e) { $('compare-error').textContent = 'ratings file: ' + e.message; }
  };
  reader.readAsText(file);
}

function fillTimelineActivities() {
  const s = $('tl-activity'), keep = s.value || new URLSearchParams(location.search).get('activity');
  s.innerHTML = '';
  for (const name of activityNames()) el('option', {value: name}, s, name);
  if (keep && activityNames().includes(keep)) s.value = keep;
}
async function loadTimeline() {
  $('timeline-error').textContent = ''; $('timeline').innerHTML = ''; timeline = null;
  if (!$('tl-activity').value) { $('timeline-info').textContent = 'No activity yet.'; return; }
  try {
    const p = common();
    p.set('activity', $('tl-activity').value); p.set('channel', $('tl-channel').value);
    p.set('bin', $('tl-bin').value);
    timeline = await api('/api/timeline?' + p);
    drawTimeline(timeline);
  } catch (e) { $('timeline-error').textContent = e.message; throw e; }
}
function drawTimeline(t) {
  const svg = $('timeline'), W = 560, H = 300, L = 44, B = 34, T = 12, Rm = 12;
  const bins = t.bins, tEnd = bins.length * t.bin_width_seconds || 1;
  const X = s => L + (W - L - Rm) * s / tEnd, Y = v => T + (H - T - B) * (1 - v);
  el('svg:line', {x1: L, y1: Y(0), x2: W - Rm, y2: Y(0), stroke: '#888'}, svg);
  el('svg:line', {x1: L, y1: Y(0), x2: L, y2: Y(1), stroke: '#888'}, svg);
  for (const v of [0, 0.25, 0.5, 0.75, 1]) {
    el('svg:text', {x: L - 6, y: Y(v) + 4, 'text-anchor': 'end'}, svg, v);
  }
  for (let k = 0; k <= 5; k++) {
    el('svg:text', {x: X(tEnd * k / 5), y: H - B + 16, 'text-anchor': 'middle'}, svg, fmt(tEnd * k / 5, 0));
  }
  el('svg:text', {x: (W + L) / 2, y: H - 4, 'text-anchor': 'middle'}, svg, 'seconds from the start');
  const pts = bins.filter(b => b.trials > 0).map(b => [b.start_offset_seconds + t.bin_width_seconds / 2, b.mean, b.std]);
  const clamp = v => Math.max(0, Math.min(1, v));
  if (pts.length) {
    const upper = pts.map(p => X(p[0]) + ',' + Y(clamp(p[1] + p[2])));
    const lower = pts.slice().reverse().map(p => X(p[0]) + ',' + Y(clamp(p[1] - p[2])));
    el('svg:polygon', {points: upper.concat(lower).join(' '), fill: '#f0a030', 'fill-opacity': 0.3,
                       class: 'band'}, svg);
    el('svg:path', {d: 'M' + pts.map(p => X(p[0]) + ',' + Y(p[1])).join(' L'), fill: 'none',
                    stroke: '#c05000', 'stroke-width': 2, class: 'mean'}, svg);
  }
  $('timeline-info').textContent = t.activity_name + ': ' + t.trials + ' trials, mean ' +
      t.channel.replace('EXPRESSION_CHANNEL_', '').toLowerCase() + ' with one standard deviation across trials';
}


// ------------------------------------------------------------------ People
async function loadPeople() {
  $('people-error').textContent = '';
  try {
    people = (await api('/api/people?' + new URLSearchParams({classroom: classroom()}))).people || [];
  } catch (e) { people = []; $('people-error').textContent = e.message; drawPeople(); throw e; }
  people.sort((a, b) => a.name.localeCompare(b.name) || (a.person_id < b.person_id ? -1 : 1));
  drawPeople();
}
function drawPeople() {
  const tb = $('people-table').tBodies[0]; tb.innerHTML = '';
  for (const p of people) {
    const tr = el('tr', {class: 'person', 'data-person': p.person_id, 'data-name': p.name}, tb);
    const td = el('td', {class: 'name'}, tr);
    el('a', {href: pageUrl({view: 'child', person: p.person_id}), class: 'child-link',
             'data-person': p.person_id}, td, p.name);
    el('td', {class: 'role'}, tr, roleName(p.role));
    el('td', {class: 'photos'}, tr, p.num_images);
    el('td', {}, tr, p.enrolled_at ? p.enrolled_at.slice(0, 10) : '');
    const act = el('td', {class: 'actions'}, tr);
    const add = el('button', {class: 'add-photos', 'aria-label': 'Add photos of ' + p.name}, act, 'Add photos');
    add.onclick = () => { addPhotosFor = p; $('add-photos-input').value = ''; $('add-photos-input').click(); };
    const del = el('button', {class: 'delete danger', 'aria-label': 'Delete ' + p.name}, act, 'Delete');
    del.onclick = () => confirmDelete(p);
  }
  if (!people.length) el('td', {colspan: 5, class: 'muted'}, el('tr', {}, tb), 'Nobody is enrolled in this classroom yet.');
  // Every person picker follows the list.
  for (const sel of [$('relabel-person'), $('child-person')]) {
    const keep = sel.value;
    sel.innerHTML = '';
    if (sel.id === 'relabel-person') el('option', {value: ''}, sel, 'unknown (nobody enrolled)');
    for (const p of people) el('option', {value: p.person_id}, sel, p.name);
    if ([...sel.options].some(o => o.value === keep)) sel.value = keep;
  }
  for (const sel of document.querySelectorAll('select.cluster-person')) fillClusterPicker(sel);
}
function readPhotos(files) {
  return Promise.all([...files].map(f => new Promise((resolve, reject) => {
    const r = new FileReader();
    r.onload = () => resolve({name: f.name, data: String(r.result).replace(/^data:[^,]*,/, '')});
    r.onerror = () => reject(new Error('could not read ' + f.name));
    r.readAsDataURL(f);
  })));
}
function showPhotoResults(list, answer) {
  list.innerHTML = '';
  for (const ph of (answer && answer.photos) || []) {
    el('li', {class: ph.ok ? 'photo-ok' : 'photo-bad'}, list,
       ph.name + ': ' + (ph.ok ? 'used' : 'not used - ' + ph.reason));
  }
}
async function enrol(ev) {
  ev.preventDefault();
  $('enrol-error').textContent = ''; $('enrol-result').innerHTML = '';
  const files = $('enrol-photos').files;
  if (!files.length) { $('enrol-error').textContent = 'Choose at least one photo.'; return; }
  $('enrol-submit').disabled = true;
  try {
    const photos = await readPhotos(files);
    const answer = await post('/api/people/enroll', {classroom: classroom(), name: $('enrol-name').value.trim(),
                                                     role: $('enrol-role').value, photos});
    showPhotoResults($('enrol-result'), answer);
    el('li', {class: 'enrolled'}, $('enrol-result'), 'Enrolled ' + answer.person.name + ' from ' +
       answer.person.num_images + ' photo(s).');
    $('enrol-form').reset();
    await loadPeople();
    document.body.dataset.enrolled = answer.person.person_id;
  } catch (e) {
    showPhotoResults($('enrol-result'), e.body);
    $('enrol-error').textContent = e.message;
    document.body.dataset.enrolled = 'error';
  } finally { $('enrol-submit').disabled = false; }
}
let addPhotosFor = null;
async function addPhotos() {
  const p = addPhotosFor, files = $('add-photos-input').files;
  if (!p || !files.length) return;
  $('enrol-error').textContent = ''; $('enrol-result').innerHTML = '';
  try {
    const answer = await post('/api/people/add-photos', {person_id: p.person_id, photos: await readPhotos(files)});
    showPhotoResults($('enrol-result'), answer);
    el('li', {class: 'enrolled'}, $('enrol-result'), p.name + ' now has ' + answer.person.num_images + ' photo(s).');
    await loadPeople();
  } catch (e) { showPhotoResults($('enrol-result'), e.body); $('enrol-error').textContent = p.name + ': ' + e.message; }
}
async function confirmDelete(p) {
  // Name what goes: the person, their enrolment features and every sighting
  // (counted from their page's summary when rubid can tell).
  let seen = '';
  try {
    const s = await api('/api/person-summary?' + new URLSearchParams({person: p.person_id}));
    const acts = s.days.reduce((n, d) => n + d.activities, 0);
    seen = ' and their ' + s.sightings_read + (s.sightings_truncated ? '+' : '') + ' recorded face(s) in ' + acts +
        ' activit' + (acts === 1 ? 'y' : 'ies');
  } catch (e) { seen = ' and every face of them rubid recorded'; }
  $('confirm-title').textContent = 'Delete ' + p.name + '?';
  $('confirm-text').textContent = 'This deletes ' + p.name + ' (' + roleName(p.role) + ', ' + p.person_id +
      '): the person, their ' + p.num_images + ' enrolment photo feature(s)' + seen +
      '. They disappear from the RUBIGram, the preferences, the timelines and every page. This cannot be undone.';
  const dlg = $('confirm-delete');
  dlg.dataset.person = p.person_id;
  dlg.showModal();
}
async function doDelete() {
  const dlg = $('confirm-delete'), id = dlg.dataset.person;
  dlg.close();
  $('people-error').textContent = '';
  try {
    const r = await post('/api/people/delete', {person_id: id});
    $('status').textContent = 'deleted ' + id + ': ' + r.features_deleted + ' feature(s), ' + r.sightings_deleted + ' sighting(s)';
    if (new URLSearchParams(location.search).get('person') === id) history.replaceState(null, '', pageUrl({person: null}));
    await Promise.allSettled([loadPeople(), loadRubigram(), loadPrefs()]);
    document.body.dataset.deleted = id;
  } catch (e) { $('people-error').textContent = e.message; document.body.dataset.deleted = 'error'; }
}
async function relabel(ev) {
  ev.preventDefault();
  $('relabel-error').textContent = ''; $('relabel-result').textContent = '';
  try {
    // "s_<n>" is one sighting, "t_<n>" a whole track (every sighting of it).
    const id = $('relabel-sighting').value.trim();
    const body = id.startsWith('t_') ? {track_id: id} : {sighting_id: id};
    body.person_id = $('relabel-person').value;
    const r = await post('/api/people/relabel', body);
    $('relabel-result').textContent = (r.track_id ? 'track ' + r.track_id : r.sighting_id) + ': ' +
        (r.previous_person_id ? personName(r.previous_person_id) : 'unknown') + ' -> ' +
        (r.person_id ? personName(r.person_id) : 'unknown') + ' (' + (r.sightings_relabelled || 0) + ' sighting(s) changed)';
  } catch (e) { $('relabel-error').textContent = e.message; }
}

// Unknown-face clusters, each with a few faces (when rubid keeps thumbnails).
let thumbnailsOn = null;
function faceImg(parent, sighting, alt) {
  const img = el('img', {src: '/api/thumbnail?' + new URLSearchParams({sighting}), alt, width: 72, height: 72,
                         class: 'face', loading: 'lazy'}, parent);
  img.onerror = () => { img.replaceWith(el('span', {class: 'face missing'}, null, 'no picture')); };
  return img;
}
async function probeThumbnails(sighting) {
  if (thumbnailsOn !== null || !sighting) return thumbnailsOn;
  const r = await fetch('/api/thumbnail?' + new URLSearchParams({sighting}), {credentials: 'same-origin'});
  if (r.ok) { thumbnailsOn = true; return true; }
  let body = {};
  try { body = await r.json(); } catch (e) { /* not JSON */ }
  thumbnailsOn = body.code === 'FAILED_PRECONDITION' ? false : null;
  return thumbnailsOn;
}
function fillClusterPicker(sel) {
  const keep = sel.value;
  sel.innerHTML = '';
  el('option', {value: ''}, sel, 'a new person (type the name)');
  for (const p of people) el('option', {value: p.person_id}, sel, p.name);
  if ([...sel.options].some(o => o.value === keep)) sel.value = keep;
}
async function loadClusters() {
  $('clusters-error').textContent = ''; $('clusters').innerHTML = ''; $('thumbs-note').textContent = '';
  let answer;
  try { answer = await api('/api/clusters?' + new URLSearchParams({classroom: classroom()})); }
  catch (e) {
    $('clusters-error').textContent = e.code === 'FAILED_PRECONDITION'
        ? 'Grouping unknown faces is off in rubid (faces.cluster_unknown).' : e.message;
    if (e.code === 'FAILED_PRECONDITION' || e.code === 'NOT_FOUND') return;
    throw e;
  }
  const first = answer.clusters.length ? answer.clusters[0].sighting_ids[0] : '';
  const on = await probeThumbnails(first);
  $('thumbs-note').textContent = on === false ? 'Faces are not shown: rubid does not keep thumbnails (privacy.store_thumbnails).' : '';
  if (!answer.clusters.length) {
    el('p', {class: 'muted'}, $('clusters'), 'No group of unknown faces (' + answer.faces_considered + ' unknown faces looked at).');
  }
  answer.clusters.forEach((c, ci) => {
    const box = el('div', {class: 'cluster', 'data-cluster': c.cluster_id, role: 'group',
                           'aria-label': 'Unknown group ' + (ci + 1)}, $('clusters'));
    el('div', {class: 'muted'}, box, c.size + ' faces, ' + c.first_seen.slice(0, 16).replace('T', ' ') +
       ' to ' + c.last_seen.slice(0, 16).replace('T', ' ') + ', in ' + c.activity_ids.length + ' activit' +
       (c.activity_ids.length === 1 ? 'y' : 'ies'));
    if (on) {
      const faces = el('div', {class: 'gallery'}, box);
      c.sighting_ids.slice(0, 6).forEach(s => faceImg(faces, s, 'unknown face ' + s));
    }
    const form = el('form', {class: 'controls name-form'}, box);
    const pid = 'cluster-person-' + ci, nid = 'cluster-name-' + ci;
    el('label', {for: pid}, form, 'This is');
    const sel = el('select', {id: pid, class: 'cluster-person'}, form);
    fillClusterPicker(sel);
    el('label', {for: nid, class: 'sr'}, form, 'Name of the new person');
    const name = el('input', {id: nid, class: 'cluster-name', placeholder: 'name', autocomplete: 'off'}, form);
    sel.onchange = () => { name.disabled = !!sel.value; };
    el('button', {type: 'submit', class: 'name-cluster'}, form, 'Name them');
    const out = el('div', {class: 'cluster-result', 'aria-live': 'polite'}, box);
    form.onsubmit = async ev => {
      ev.preventDefault();
      const body = {classroom: classroom(), sighting_ids: c.sighting_ids};
      if (sel.value) body.person_id = sel.value; else { body.new_name = name.value.trim(); body.role = 'toddler'; }
      try {
        const r = await post('/api/clusters/label', body);
        out.textContent = r.sightings_relabelled + ' faces are now ' + r.person.name +
            (r.person_created ? ' (newly enrolled)' : '');
        box.dataset.named = r.person.person_id;
        await Promise.allSettled([loadPeople(), loadRubigram()]);
      } catch (e) { out.textContent = e.message; out.className = 'cluster-result error'; }
    };
  });
}

// ------------------------------------------------------------------ A child
async function loadChild() {
  $('child-error').textContent = '';
  const id = $('child-person').value;
  for (const t of ['child-partners', 'child-joy-table']) $(t).tBodies[0].innerHTML = '';
  $('child-top').innerHTML = ''; $('child-bottom').innerHTML = '';
  if (!id) { $('child-info').textContent = 'Nobody enrolled yet.'; childData = null; return; }
  const p = new URLSearchParams({person: id, faces: 6});
  if ($('from').value.trim()) p.set('from', $('from').value.trim());
  if ($('to').value.trim()) p.set('to', $('to').value.trim());
  try {
    const [s] = await Promise.all([api('/api/person-summary?' + p), rubigram ? null : loadRubigram()]);
    childData = s;
  } catch (e) { childData = null; $('child-error').textContent = e.message; throw e; }
  const s = childData;
  $('child-title').textContent = s.name + "'s page";
  $('child-info').textContent = s.sightings_read + ' faces recorded' + (s.sightings_truncated ? ' (the first 20,000 read)' : '') +
      '; joyful = joy above ' + s.threshold;
  Charts.bars($('child-days'), s.days.map(d => ({label: d.day.slice(5), values: [d.seconds / 60]})),
              [{name: 'minutes with RUBI', color: '#f0a030'}], {unit: 'minutes', fmt: v => fmt(v, 1), cls: 'day'});
  // Partners: the RUBIGram's edges of this child, strongest either way.
  const tb = $('child-partners').tBodies[0];
  const mine = (rubigram ? rubigram.edges : []).filter(e => e.person_id_a === id || e.person_id_b === id);
  const pos = mine.filter(e => e.chance_corrected > 0).sort((a, b) => b.chance_corrected - a.chance_corrected).slice(0, 3);
  const neg = mine.filter(e => e.chance_corrected < 0).sort((a, b) => a.chance_corrected - b.chance_corrected).slice(0, 3);
  for (const e of pos.concat(neg)) {
    const other = e.person_id_a === id ? e.person_id_b : e.person_id_a;
    const tr = el('tr', {class: 'partner ' + (e.chance_corrected > 0 ? 'positive' : 'negative'), 'data-person': other}, tb);
    el('td', {class: 'name'}, tr, personName(other));
    el('td', {}, tr, (e.chance_corrected > 0 ? '+' : '') + fmt(e.chance_corrected, 4));
    el('td', {}, tr, e.intervals_together + ' activities');
  }
  if (!pos.length && !neg.length) el('td', {colspan: 3, class: 'muted'}, el('tr', {}, tb), 'No partner in this range.');
  const acts = s.activities.filter(a => a.child_faces > 0 || a.class_faces > 0);
  Charts.bars($('child-joy'), acts.map(a => ({label: a.name, values: [100 * a.child_share, 100 * a.class_share]})),
              [{name: s.name, color: '#d62728'}, {name: 'the class', color: '#7f9fbf'}],
              {unit: '% joyful faces', fmt: v => fmt(v, 0), cls: 'joy'});
  const jt = $('child-joy-table').tBodies[0];
  for (const a of acts) {
    const tr = el('tr', {class: 'joy', 'data-activity': a.name}, jt);
    el('td', {class: 'name'}, tr, a.name);
    el('td', {}, tr, a.child_faces);
    el('td', {}, tr, fmt(100 * a.child_share, 1) + '%');
    el('td', {}, tr, fmt(a.child_mean_joy, 3));
    el('td', {}, tr, a.class_faces);
    el('td', {}, tr, fmt(100 * a.class_share, 1) + '%');
  }
  $('child-faces-note').textContent = s.thumbnails_enabled ? (s.top_joy.length ? '' : 'No stored face of this child in the range.')
      : 'Faces are not shown: rubid does not keep thumbnails (privacy.store_thumbnails).';
  for (const [list, box] of [[s.top_joy, $('child-top')], [s.bottom_joy, $('child-bottom')]]) {
    for (const f of list) {
      const fig = el('figure', {class: 'face-card', 'data-sighting': f.sighting_id}, box);
      faceImg(fig, f.sighting_id, s.name + ', joy ' + fmt(f.joy, 2));
      el('figcaption', {}, fig, 'joy ' + fmt(f.joy, 2) + ' - ' + f.activity_name + ', ' +
         f.capture_time.slice(0, 16).replace('T', ' '));
    }
  }
}

// ------------------------------------------------------------------ Over time
function isoDay(d) { return d.toISOString().slice(0, 10); }
function weekRange(day) {
  const start = new Date(day + 'T00:00:00Z'), end = new Date(start.getTime() + 7 * 86400000);
  return {from: start.toISOString().replace('.000', ''), to: end.toISOString().replace('.000', '')};
}
async function loadWeeks() {
  $('weeks-error').textContent = '';
  const a = $('week-a').value, b = $('week-b').value;
  if (!a || !b) { $('weeks-error').textContent = 'Choose the first day of both weeks.'; return; }
  const get = async (path, range, extra) => {
    const p = new URLSearchParams(Object.assign({classroom: classroom()}, range, extra || {}));
    return api(path + '?' + p);
  };
  const ra = weekRange(a), rb = weekRange(b);
  try {
    const [ga, gb, pa, pb] = await Promise.all([
      get('/api/rubigram', ra, {weighting: $('weighting').value}), get('/api/rubigram', rb, {weighting: $('weighting').value}),
      get('/api/preferences', ra, {threshold: $('threshold').value}), get('/api/preferences', rb, {threshold: $('threshold').value})]);
    weeks = {a, b, ga, gb, pa, pb};
  } catch (e) { weeks = null; $('weeks-error').textContent = e.message; throw e; }
  drawWeeks();
}
function drawWeeks() {
  if (!weeks) return;
  const {a, b, ga, gb, pa, pb} = weeks, opts = edgeOptions();
  $('week-a-title').textContent = 'RUBIGram, week of ' + a;
  $('week-b-title').textContent = 'RUBIGram, week of ' + b;
  // One layout for both weeks (from their union), so a child stays in place.
  const ids = [...new Set(ga.nodes.concat(gb.nodes).map(n => n.person_id))].sort();
  const union = ga.edges.concat(gb.edges);
  const positions = opts.layout === 'spectral' ? Charts.spectralLayout(ids, union) : Charts.circleLayout(ids);
  drawGram($('rubigram-a'), ga, opts, positions);
  drawGram($('rubigram-b'), gb, opts, positions);
  const key = e => [e.person_id_a, e.person_id_b].sort().join('|');
  const pairs = {};
  for (const [g, k] of [[ga, 'a'], [gb, 'b']]) for (const e of g.edges) (pairs[key(e)] = pairs[key(e)] || {})[k] = e.chance_corrected;
  const rows = Object.entries(pairs).map(([k, v]) => ({k, a: v.a || 0, b: v.b || 0, d: (v.b || 0) - (v.a || 0)}))
      .sort((x, y) => Math.abs(y.d) - Math.abs(x.d) || (x.k < y.k ? -1 : 1)).slice(0, 10);
  const tb = $('weeks-changes').tBodies[0]; tb.innerHTML = '';
  for (const r of rows) {
    const [x, y] = r.k.split('|');
    const tr = el('tr', {class: 'change'}, tb);
    el('td', {class: 'name'}, tr, personName(x) + ' - ' + personName(y));
    el('td', {}, tr, fmt(r.a, 4)); el('td', {}, tr, fmt(r.b, 4));
    el('td', {class: r.d >= 0 ? 'up' : 'down'}, tr, (r.d >= 0 ? '+' : '') + fmt(r.d, 4));
  }
  if (!rows.length) el('td', {colspan: 4, class: 'muted'}, el('tr', {}, tb), 'No pair in either week.');
  const names = [...new Set(pa.activities.concat(pb.activities).map(x => x.name))].sort();
  const share = (p, n) => { const x = p.activities.find(y => y.name === n); return x ? x.normalized_count : null; };
  const pt = $('weeks-prefs').tBodies[0]; pt.innerHTML = '';
  for (const n of names) {
    const va = share(pa, n), vb = share(pb, n);
    const tr = el('tr', {class: 'pref-change', 'data-activity': n}, pt);
    el('td', {class: 'name'}, tr, n);
    el('td', {}, tr, va === null ? 'not run' : fmt(100 * va, 1) + '%');
    el('td', {}, tr, vb === null ? 'not run' : fmt(100 * vb, 1) + '%');
    el('td', {}, tr, va === null || vb === null ? '' : ((vb - va) >= 0 ? '+' : '') + fmt(100 * (vb - va), 1) + ' points');
  }
}
// Minutes with RUBI per child per day over From/To: one summary per child.
async function loadDays() {
  $('days-error').textContent = '';
  const kids = people.filter(p => p.role === 'ROLE_TODDLER').slice(0, 60);
  const p = {};
  if ($('from').value.trim()) p.from = $('from').value.trim();
  if ($('to').value.trim()) p.to = $('to').value.trim();
  try {
    const all = await Promise.all(kids.map(k => api('/api/person-summary?' + new URLSearchParams(Object.assign({person: k.person_id, faces: 0}, p)))));
    daysData = all;
  } catch (e) { daysData = null; $('days-error').textContent = e.message; throw e; }
  const days = [...new Set(daysData.flatMap(s => s.days.map(d => d.day)))].sort();
  const palette = ['#f0a030', '#d62728', '#1f77b4', '#2ca02c', '#9467bd', '#8c564b', '#e377c2', '#7f7f7f', '#bcbd22', '#17becf'];
  Charts.bars($('days-chart'), days.map(day => ({label: day.slice(5), values: daysData.map(s => {
    const d = s.days.find(x => x.day === day); return d ? d.seconds / 60 : 0; })})),
    daysData.map((s, i) => ({name: s.name, color: palette[i % palette.length]})),
    {unit: 'minutes with RUBI', fmt: v => fmt(v, 1), cls: 'child-day'});
}

// ------------------------------------------------------------------ Exports
function prefsRows() {
  const rows = [['activity', 'kind', 'trials', 'activity_seconds', 'faces_seen', 'raw_count', 'normalized_count',
                 'per_minute', 'rank_normalized']];
  for (const a of (prefs ? prefs.activities : [])) {
    rows.push([a.name, a.kind, a.trials, a.activity_seconds, a.faces_seen, a.raw_count, a.normalized_count,
               a.per_minute, a.rank_normalized]);
  }
  return rows;
}
const EXPORTS = {
  'rubigram': {svg: 'rubigram', csv: () => gramCsv(rubigram)},
  'timeline': {svg: 'timeline', csv: () => [['start_offset_seconds', 'mean', 'std', 'trials', 'trials_running', 'sightings']]
      .concat((timeline ? timeline.bins : []).map(b => [b.start_offset_seconds, b.mean, b.std, b.trials, b.trials_running, b.sightings]))},
  'prefs': {svg: 'prefs-chart', csv: prefsRows},
  'child-days': {svg: 'child-days', csv: () => [['day', 'seconds', 'activities']]
      .concat((childData ? childData.days : []).map(d => [d.day, d.seconds, d.activities]))},
  'child-joy': {svg: 'child-joy', csv: () => [['activity', 'child_faces', 'child_share', 'child_mean_joy', 'class_faces', 'class_share']]
      .concat((childData ? childData.activities : []).map(a => [a.name, a.child_faces, a.child_share, a.child_mean_joy, a.class_faces, a.class_share]))},
  'rubigram-a': {svg: 'rubigram-a', csv: () => gramCsv(weeks && weeks.ga)},
  'rubigram-b': {svg: 'rubigram-b', csv: () => gramCsv(weeks && weeks.gb)},
  'weeks-prefs': {csv: () => [...$('weeks-prefs').rows].map(r => [...r.cells].map(c => c.textContent))},
  'days-chart': {svg: 'days-chart', csv: () => [['person_id', 'name', 'day', 'seconds', 'activities']]
      .concat((daysData || []).flatMap(s => s.days.map(d => [s.person_id, s.name, d.day, d.seconds, d.activities])))},
};
// The exported text of a chart (also what the browser test checks).
function exportText(chart, format) {
  const x = EXPORTS[chart];
  if (format === 'csv') return Charts.csvText(x.csv());
  return Charts.svgText($(x.svg));
}
function exportChart(chart, format) {
  const name = 'rubi-' + chart + '-' + (classroom() || 'classroom');
  if (format === 'png') {
    Charts.svgToCanvas($(EXPORTS[chart].svg), 2).toBlob(b => Charts.download(name + '.png', b));
  } else {
    Charts.download(name + '.' + format, new Blob([exportText(chart, format)],
                    {type: format === 'csv' ? 'text/csv' : 'image/svg+xml'}));
  }
}
window.rubiDashboard = {exportText, pngOf: chart => Charts.svgToCanvas($(EXPORTS[chart].svg), 1).toDataURL('image/png')};

// ------------------------------------------------------------------ Views
async function loadAll() {
  $('status').textContent = 'loading...';
  const results = await Promise.allSettled([loadRubigram(), loadPrefs(), loadPeople()]);
  await loadTimeline().catch(() => {});
  const failed = results.filter(r => r.status === 'rejected').length;
  $('status').textContent = failed ? failed + ' view(s) failed' : 'loaded ' + new Date().toLocaleTimeString();
  document.body.dataset.ready = failed ? 'error' : 'ok';
  const tab = new URLSearchParams(location.search).get('view') || 'class';
  if (tab !== 'class') await openTab(tab);
}
async function openTab(tab, push) {
  if (!TABS.includes(tab)) tab = 'class';
  for (const t of TABS) {
    $('view-' + t).hidden = t !== tab;
    $('tab-' + t).setAttribute('aria-pressed', t === tab ? 'true' : 'false');
  }
  if (push) history.pushState(null, '', pageUrl({view: tab === 'class' ? null : tab}));
  document.body.dataset.tab = tab;
  let ok = true;
  try {
    if (tab === 'people') {
      const r = await Promise.allSettled([loadPeople(), loadClusters()]);
      ok = r.every(x => x.status === 'fulfilled');
    } else if (tab === 'child') {
      if (!people.length) await loadPeople();
      const want = new URLSearchParams(location.search).get('person');
      if (want && [...$('child-person').options].some(o => o.value === want)) $('child-person').value = want;
      await loadChild();
    } else if (tab === 'weeks') {
      if (!people.length) await loadPeople();
      const r = await Promise.allSettled([loadDays(), $('week-a').value && $('week-b').value ? loadWeeks() : null]);
      ok = r.every(x => x.status === 'fulfilled');
    }
  } catch (e) { ok = false; }
  setReady(tab, ok);
}

for (const id of ['tl-channel', 'pref-channel']) {
  for (const c of CHANNELS) el('option', {value: c}, $(id), c);
  $(id).value = 'joy';
}
const q = new URLSearchParams(location.search);
for (const k of ['classroom', 'from', 'to']) if (q.get(k)) $(k).value = q.get(k);
for (const k of ['week-a', 'week-b']) if (q.get(k)) $(k).value = q.get(k);
judges = [{judge: 'Teacher 1', ranks: {}}];
$('load').onclick = () => { history.replaceState(null, '', pageUrl({classroom: classroom(), from: $('from').value.trim(), to: $('to').value.trim()})); loadAll(); };
$('weighting').onchange = () => loadRubigram().catch(() => {});
$('min-support').onchange = () => loadRubigram().catch(() => {});
for (const id of ['corrected', 'edge-mode', 'layout', 'topk']) $(id).onchange = () => { drawRubigram(); drawWeeks(); };
$('cc-threshold').oninput = () => { drawRubigram(); drawWeeks(); };
$('pref-channel').onchange = () => loadPrefs().catch(() => {});
$('threshold').onchange = () => loadPrefs().catch(() => {});
$('tl-activity').onchange = $('tl-channel').onchange = $('tl-bin').onchange = () => loadTimeline().catch(() => {});
$('add-judge').onclick = () => { judges.push({judge: 'Teacher ' + (judges.length + 1), ranks: {}}); drawRatingsForm(); };
$('ratings-file').onchange = e => { if (e.target.files[0]) loadRatingsFile(e.target.files[0]); };
$('compare').onclick = compare;
$('logout').onclick = logout;
$('enrol-form').onsubmit = enrol;
$('add-photos-input').onchange = addPhotos;
$('relabel-form').onsubmit = relabel;
$('confirm-yes').onclick = doDelete;
$('confirm-no').onclick = () => $('confirm-delete').close();
$('child-person').onchange = () => {
  history.replaceState(null, '', pageUrl({person: $('child-person').value}));
  loadChild().then(() => setReady('child', true), () => setReady('child', false));
};
$('weeks-load').onclick = () => {
  history.replaceState(null, '', pageUrl({'week-a': $('week-a').value, 'week-b': $('week-b').value}));
  loadWeeks().then(() => setReady('weeks', true), () => setReady('weeks', false));
};
for (const b of document.querySelectorAll('nav .tab')) b.onclick = () => openTab(b.dataset.tab, true);
document.addEventListener('click', ev => {
  const a = ev.target.closest('a.child-link');
  if (!a) return;
  ev.preventDefault();
  history.pushState(null, '', pageUrl({view: 'child', person: a.dataset.person}));
  openTab('child');
});
window.addEventListener('popstate', () => openTab(new URLSearchParams(location.search).get('view') || 'class'));
for (const box of document.querySelectorAll('.exports')) {
  for (const b of box.querySelectorAll('button')) {
    b.setAttribute('aria-label', 'Export ' + box.dataset.chart + ' as ' + b.dataset.format.toUpperCase());
    b.onclick = () => exportChart(box.dataset.chart, b.dataset.format);
  }
}
for (const t of TABS) $('tab-' + t).setAttribute('aria-pressed', t === 'class' ? 'true' : 'false');
api('/api/session').then(s => {
  csrf = s.csrf_token;
  $('who').textContent = 'signed in' + (s.user ? ' as ' + s.user : '');
  if (q.get('classroom')) return loadAll();
}).catch(e => { $('status').textContent = e.message; document.body.dataset.ready = 'error'; });
