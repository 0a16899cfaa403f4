// The dashboard's pages. Everything they need is in these strings: no CDN,
// no fonts, nothing fetched from elsewhere, so they work on a classroom
// network with no internet. Scripts and styles are files of their own
// (/static/...) because the Content-Security-Policy allows only 'self': no
// inline script, no inline style. The dashboard reads its state from the URL
// (?classroom=..&from=..&to=..) so a link (or the browser test) opens a ready
// view.
#include "client/dashboard/dashboard_page.h"

#include <string>

namespace rubi::dashboard {

const char* PageHtml() {
  return R"HTML(<!doctype html>
<html lang="en"><head><meta charset="utf-8">
<title>RUBI classroom dashboard</title>
<meta name="viewport" content="width=device-width, initial-scale=1">
<link rel="stylesheet" href="/static/dashboard.css">
</head>
<body data-view="dashboard">
<header><h1>RUBI classroom dashboard</h1>
<label>Classroom <input id="classroom"></label>
<label>From <input id="from" placeholder="2024-03-01T09:00:00Z"></label>
<label>To <input id="to" placeholder="(open)"></label>
<button id="load">Load</button><span id="status"></span>
<span class="grow"></span><span id="who"></span><button id="logout">Sign out</button></header>
<main>
<section id="rubigram-section"><h2>RUBIGram: who plays with whom</h2>
<label>Weighting <select id="weighting"><option value="intervals">activities</option>
<option value="seconds">seconds</option></select></label>
<label>Min support <input id="min-support" class="w50" type="number" min="0" value="0"></label>
<label><input type="checkbox" id="corrected" checked> chance-corrected</label>
<div class="legend muted"><span class="sw-pos"></span>together more than chance
<span class="sw-neg"></span>less than chance; node size = time with RUBI</div>
<svg id="rubigram" width="560" height="470" viewBox="0 0 560 470"></svg>
<div id="rubigram-info" class="muted"></div><div id="rubigram-error" class="error"></div></section>
<section id="timeline-section"><h2>Expression over an activity</h2>
<label>Activity <select id="tl-activity"></select></label>
<label>Channel <select id="tl-channel"></select></label>
<label>Bin (s) <input id="tl-bin" class="w60" type="number" value="5" min="0.1" step="any"></label>
<svg id="timeline" width="560" height="300" viewBox="0 0 560 300"></svg>
<div id="timeline-info" class="muted"></div><div id="timeline-error" class="error"></div></section>
<section id="prefs-section" class="wide"><h2>Activity preferences (faces with joy &gt; threshold) and the teachers' ratings</h2>
<label>Channel <select id="pref-channel"></select></label>
<label>Threshold <input id="threshold" class="w60" type="number" value="0.95" step="0.01"></label>
<table id="prefs-table"><thead><tr><th>Activity</th><th>Kind</th><th>Trials</th><th>Minutes</th>
<th>Faces</th><th>Raw count</th><th>Share of faces</th><th>Per min</th><th>Rank</th>
<th>Teachers' mean rank</th></tr></thead><tbody></tbody></table>
<div id="prefs-error" class="error"></div>
<h2 class="gap">Teachers' ratings (1 = liked least)</h2>
<button id="add-judge">Add judge</button>
<label>or load a JSON file <input type="file" id="ratings-file" accept=".json,application/json"></label>
<label>Score <select id="score"><option value="raw_count">raw count</option>
<option value="normalized">share of faces</option><option value="per_minute">per minute</option></select></label>
<button id="compare">Compare</button>
<table id="ratings-form"><thead></thead><tbody></tbody></table>
<table id="compare-table"><thead><tr><th>Channel</th><th>r vs mean ranking</th><th>p (two-tailed)</th>
<th>mean r over judges</th></tr></thead><tbody></tbody></table>
<div id="judges-agreement" class="muted"></div><div id="compare-error" class="error"></div></section>
</main>
<script src="/static/dashboard.js"></script></body></html>
)HTML";
}

std::string LoginHtml(bool password) {
  std::string html = R"HTML(<!doctype html>
<html lang="en"><head><meta charset="utf-8">
<title>RUBI classroom dashboard - sign in</title>
<meta name="viewport" content="width=device-width, initial-scale=1">
<link rel="stylesheet" href="/static/dashboard.css">
</head>
<body data-view="login" data-password="@PASSWORD@">
<header><h1>RUBI classroom dashboard</h1></header>
<main class="login"><section>
<h2>Sign in</h2>
<form id="login-form">
<label for="token">Your rubid token (the one <code>rubictl credential new</code> made for you)</label>
<input id="token" name="token" type="password" autocomplete="off" spellcheck="false" required>
<button id="sign-in" type="submit">Sign in</button>
</form>
<form id="password-form" hidden>
<p class="muted">or with the user name and password your school gave you:</p>
<label for="username">User name</label>
<input id="username" name="username" autocomplete="username" spellcheck="false">
<label for="password">Password</label>
<input id="password" name="password" type="password" autocomplete="current-password">
<button id="sign-in-password" type="submit">Sign in</button>
</form>
<div id="login-error" class="error"></div>
<p class="muted">The page shows only the classrooms your credential may see; it keeps you signed in
until you sign out, after a while without use, or at the end of the day.</p>
</section></main>
<script src="/static/login.js"></script></body></html>
)HTML";
  const std::string marker = "@PASSWORD@";
  html.replace(html.find(marker), marker.size(), password ? "on" : "off");
  return html;
}

const char* PageCss() {
  return R"CSS(body{font-family:system-ui,sans-serif;margin:0;background:#f6f7f9;color:#222}
header{background:#2d4059;color:#fff;padding:10px 18px;display:flex;gap:12px;align-items:center;flex-wrap:wrap}
header h1{font-size:18px;margin:0 18px 0 0}
header input{width:150px}
main{display:grid;grid-template-columns:1fr 1fr;gap:14px;padding:14px}
section{background:#fff;border:1px solid #dde;border-radius:6px;padding:10px 14px}
section h2{font-size:16px;margin:2px 0 8px}
.wide{grid-column:1 / span 2}
table{border-collapse:collapse;font-size:13px;width:100%}
th,td{border-bottom:1px solid #eee;padding:3px 6px;text-align:right}
th:first-child,td:first-child,td.name{text-align:left}
.error{color:#b00020;font-size:13px;white-space:pre-wrap}
.muted{color:#777;font-size:12px}
.bar{display:inline-block;height:9px;background:#f0a030;vertical-align:middle}
svg text{font-size:11px}
input.rank{width:46px}
.legend span{display:inline-block;width:22px;height:4px;margin:0 4px 2px 10px;vertical-align:middle}
.w50{width:50px}
.w60{width:60px}
input.judge{width:70px}
h2.gap{margin-top:14px}
.sw-pos{background:#d62728}
.sw-neg{background:#1f77b4}
.grow{flex:1}
#who{font-size:13px}
main.login{display:block;max-width:560px;margin:40px auto}
main.login label{display:block;margin:6px 0}
main.login input{width:100%;box-sizing:border-box;font-family:monospace}
main.login button{margin-top:10px}
)CSS";
}

const char* PageJs() {
  return R"JS('use strict';
const $ = id => document.getElementById(id);
const CHANNELS = ['anger','disgust','fear','joy','sadness','surprise','neutral'];
const SVGNS = 'http://www.w3.org/2000/svg';
let rubigram = null, prefs = null, judges = [];

function el(tag, attrs, parent, text) {
  const e = tag.startsWith('svg:') ? document.createElementNS(SVGNS, tag.slice(4))
                                   : document.createElement(tag);
  for (const k in attrs || {}) e.setAttribute(k, attrs[k]);
  if (text !== undefined) e.textContent = text;
  if (parent) parent.appendChild(e);
  return e;
}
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
  if (!r.ok) throw new Error((body.code || r.status) + ': ' + (body.error || r.statusText));
  return body;
}
async function logout() {
  try { await api('/api/logout', {method: 'POST', body: '{}'}); } catch (e) { /* gone already */ }
  location.reload();
}
function common() {
  const p = new URLSearchParams();
  p.set('classroom', $('classroom').value.trim());
  if ($('from').value.trim()) p.set('from', $('from').value.trim());
  if ($('to').value.trim()) p.set('to', $('to').value.trim());
  return p;
}
function fmt(x, d) { return Number(x).toFixed(d === undefined ? 3 : d); }
function short(id) {
  const n = rubigram && rubigram.nodes.find(n => n.person_id === id);
  return n && n.name ? n.name : id.slice(0, 8);
}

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
function drawRubigram() {
  const svg = $('rubigram'); svg.innerHTML = '';
  if (!rubigram) return;
  const nodes = rubigram.nodes, n = nodes.length, cx = 280, cy = 235, R = 180;
  const corrected = $('corrected').checked;
  $('rubigram-info').textContent = n + ' children, ' + rubigram.total_intervals + ' activities, ' +
      fmt(rubigram.total_seconds / 60, 1) + ' min';
  const pos = {}; let maxSec = 0;
  nodes.forEach((d, i) => {
    const a = 2 * Math.PI * i / Math.max(n, 1) - Math.PI / 2;
    pos[d.person_id] = [cx + R * Math.cos(a), cy + R * Math.sin(a)];
    maxSec = Math.max(maxSec, d.seconds_with_rubi);
  });
  let maxCc = 1e-12;
  rubigram.edges.forEach(e => { maxCc = Math.max(maxCc, Math.abs(e.chance_corrected)); });
  for (const e of rubigram.edges) {
    const w = corrected ? 10 * Math.abs(e.chance_corrected) / maxCc : 14 * e.p_joint;
    if (w < 0.3) continue;
    const [x1, y1] = pos[e.person_id_a], [x2, y2] = pos[e.person_id_b];
    const line = el('svg:line', {x1, y1, x2, y2, 'stroke-width': fmt(w, 2), 'stroke-opacity': 0.75,
      class: 'edge ' + (e.chance_corrected >= 0 ? 'positive' : 'negative'),
      stroke: e.chance_corrected >= 0 ? '#d62728' : '#1f77b4'}, svg);
    el('svg:title', {}, line, short(e.person_id_a) + ' - ' + short(e.person_id_b) + ': P(x,y) = ' +
       fmt(e.p_joint) + ', chance-corrected ' + fmt(e.chance_corrected, 4));
  }
  for (const d of nodes) {
    const [x, y] = pos[d.person_id];
    const r = 6 + 18 * Math.sqrt(maxSec > 0 ? d.seconds_with_rubi / maxSec : 0);
    const c = el('svg:circle', {cx: x, cy: y, r: fmt(r, 1), class: 'node', fill: '#f0a030',
                                stroke: '#555', 'data-person': d.person_id}, svg);
    el('svg:title', {}, c, (d.name || d.person_id) + ': P(x) = ' + fmt(d.p) + ', ' +
       fmt(d.seconds_with_rubi / 60, 1) + ' min with RUBI');
    el('svg:text', {x: x, y: y + r + 12, 'text-anchor': 'middle', class: 'label'}, svg,
       d.name || d.person_id.slice(0, 8));
  }
  if (!n) el('svg:text', {x: 20, y: 30}, svg, 'No ended activity with known children in this range.');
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
  if (!prefs) return;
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
  $('timeline-error').textContent = ''; $('timeline').innerHTML = '';
  if (!$('tl-activity').value) { $('timeline-info').textContent = 'No activity yet.'; return; }
  try {
    const p = common();
    p.set('activity', $('tl-activity').value); p.set('channel', $('tl-channel').value);
    p.set('bin', $('tl-bin').value);
    drawTimeline(await api('/api/timeline?' + p));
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

async function loadAll() {
  $('status').textContent = 'loading...';
  const results = await Promise.allSettled([loadRubigram(), loadPrefs()]);
  await loadTimeline().catch(() => {});
  const failed = results.filter(r => r.status === 'rejected').length;
  $('status').textContent = failed ? failed + ' view(s) failed' : 'loaded ' + new Date().toLocaleTimeString();
  document.body.dataset.ready = failed ? 'error' : 'ok';
}

for (const id of ['tl-channel', 'pref-channel']) {
  for (const c of CHANNELS) el('option', {value: c}, $(id), c);
  $(id).value = 'joy';
}
const q = new URLSearchParams(location.search);
for (const k of ['classroom', 'from', 'to']) if (q.get(k)) $(k).value = q.get(k);
judges = [{judge: 'Teacher 1', ranks: {}}];
$('load').onclick = loadAll;
$('weighting').onchange = () => loadRubigram().catch(() => {});
$('min-support').onchange = () => loadRubigram().catch(() => {});
$('corrected').onchange = drawRubigram;
$('pref-channel').onchange = () => loadPrefs().catch(() => {});
$('threshold').onchange = () => loadPrefs().catch(() => {});
$('tl-activity').onchange = $('tl-channel').onchange = $('tl-bin').onchange = () => loadTimeline().catch(() => {});
$('add-judge').onclick = () => { judges.push({judge: 'Teacher ' + (judges.length + 1), ranks: {}}); drawRatingsForm(); };
$('ratings-file').onchange = e => { if (e.target.files[0]) loadRatingsFile(e.target.files[0]); };
$('compare').onclick = compare;
$('logout').onclick = logout;
api('/api/session').then(s => {
  csrf = s.csrf_token;
  $('who').textContent = 'signed in' + (s.user ? ' as ' + s.user : '');
  if (q.get('classroom')) return loadAll();
}).catch(e => { $('status').textContent = e.message; document.body.dataset.ready = 'error'; });
)JS";
}

const char* LoginJs() {
  return R"JS('use strict';
const $ = id => document.getElementById(id);
async function signIn(ev, body, clear) {
  ev.preventDefault();
  $('login-error').textContent = '';
  try {
    const r = await fetch('/api/login', {method: 'POST', credentials: 'same-origin',
                                         headers: {'Content-Type': 'application/json'},
                                         body: JSON.stringify(body)});
    let answer = {};
    try { answer = await r.json(); } catch (e) { /* not JSON */ }
    if (!r.ok) throw new Error((answer.code || r.status) + ': ' + (answer.error || r.statusText));
    clear.forEach(id => { $(id).value = ''; });
    location.reload();  // the same URL, now with a session: the dashboard
  } catch (e) {
    $('login-error').textContent = e.message;
    document.body.dataset.ready = 'error';
  }
}
$('login-form').addEventListener('submit', ev =>
  signIn(ev, {token: $('token').value.trim()}, ['token']));
if (document.body.dataset.password === 'on') {
  $('password-form').hidden = false;
  $('password-form').addEventListener('submit', ev =>
    signIn(ev, {username: $('username').value, password: $('password').value}, ['password']));
}
document.body.dataset.ready = 'login';
)JS";
}

}  // namespace rubi::dashboard
