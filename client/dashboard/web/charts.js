'use strict';
// Drawing helpers of the dashboard: the RUBIGram layout, exports (SVG, PNG,
// CSV) and small SVG charts. No library: everything here runs offline.
const Charts = (() => {
  const SVGNS = 'http://www.w3.org/2000/svg';

  function el(tag, attrs, parent, text) {
    const e = tag.startsWith('svg:') ? document.createElementNS(SVGNS, tag.slice(4))
                                     : document.createElement(tag);
    for (const k in attrs || {}) e.setAttribute(k, attrs[k]);
    if (text !== undefined) e.textContent = text;
    if (parent) parent.appendChild(e);
    return e;
  }

  // Eigen-decomposition of a symmetric matrix by cyclic Jacobi rotations:
  // deterministic (no random start), fine for a classroom (n <= ~100).
  function jacobi(A) {
    const n = A.length, a = A.map(r => r.slice());
    const V = a.map((r, i) => r.map((_, j) => (i === j ? 1 : 0)));
    for (let sweep = 0; sweep < 60; sweep++) {
      let off = 0;
      for (let p = 0; p < n; p++) for (let q = p + 1; q < n; q++) off += a[p][q] * a[p][q];
      if (off < 1e-18) break;
      for (let p = 0; p < n; p++) {
        for (let q = p + 1; q < n; q++) {
          if (Math.abs(a[p][q]) < 1e-15) continue;
          const theta = (a[q][q] - a[p][p]) / (2 * a[p][q]);
          const t = Math.sign(theta || 1) / (Math.abs(theta) + Math.sqrt(theta * theta + 1));
          const c = 1 / Math.sqrt(t * t + 1), s = t * c;
          for (let k = 0; k < n; k++) {
            const akp = a[k][p], akq = a[k][q];
            a[k][p] = c * akp - s * akq; a[k][q] = s * akp + c * akq;
          }
          for (let k = 0; k < n; k++) {
            const apk = a[p][k], aqk = a[q][k];
            a[p][k] = c * apk - s * aqk; a[q][k] = s * apk + c * aqk;
          }
          for (let k = 0; k < n; k++) {
            const vkp = V[k][p], vkq = V[k][q];
            V[k][p] = c * vkp - s * vkq; V[k][q] = s * vkp + c * vkq;
          }
        }
      }
    }
    const order = a.map((r, i) => i).sort((i, j) => a[i][i] - a[j][j] || i - j);
    return order.map(i => ({value: a[i][i], vector: V.map(r => r[i])}));
  }

  // Spectral layout: the graph Laplacian of the positive chance-corrected
  // weights (children seen together more than chance attract), plus a weak
  // uniform weight that keeps the graph connected; the coordinates are the
  // eigenvectors of the 2nd and 3rd smallest eigenvalues, signs fixed so the
  // same data gives the same picture, then overlaps pushed apart.
  // Returns {id: [x, y]} in [0, 1]^2.
  function spectralLayout(ids, edges) {
    const n = ids.length, index = {};
    ids.forEach((id, i) => { index[id] = i; });
    if (n <= 2 || n > 150) return circleLayout(ids);
    const W = ids.map(() => new Array(n).fill(0));
    let maxW = 0;
    for (const e of edges) {
      const i = index[e.person_id_a], j = index[e.person_id_b];
      if (i === undefined || j === undefined) continue;
      const w = Math.max(0, e.chance_corrected);
      W[i][j] = W[j][i] = w; maxW = Math.max(maxW, w);
    }
    const base = (maxW || 1) * 0.02;
    const L = W.map((r, i) => r.map((w, j) => (i === j ? 0 : -(w + base))));
    for (let i = 0; i < n; i++) L[i][i] = -L[i].reduce((s, v) => s + v, 0);
    const eig = jacobi(L);
    const fix = v => {
      let k = 0;
      v.forEach((x, i) => { if (Math.abs(x) > Math.abs(v[k]) + 1e-12) k = i; });
      return v[k] < 0 ? v.map(x => -x) : v;
    };
    const xs = fix(eig[1].vector), ys = fix(eig[2].vector);
    let pos = ids.map((id, i) => [xs[i], ys[i]]);
    pos = normalise(pos);
    // Deterministic overlap removal: push pairs closer than `gap` apart.
    const gap = Math.min(0.14, 0.9 / Math.sqrt(n));
    for (let it = 0; it < 80; it++) {
      let moved = false;
      for (let i = 0; i < n; i++) {
        for (let j = i + 1; j < n; j++) {
          let dx = pos[j][0] - pos[i][0], dy = pos[j][1] - pos[i][1];
          let d = Math.hypot(dx, dy);
          if (d >= gap) continue;
          if (d < 1e-9) { dx = Math.cos(i + j); dy = Math.sin(i + j); d = 1; }
          const push = (gap - d) / 2;
          pos[i][0] -= dx / d * push; pos[i][1] -= dy / d * push;
          pos[j][0] += dx / d * push; pos[j][1] += dy / d * push;
          moved = true;
        }
      }
      if (!moved) break;
    }
    pos = normalise(pos);
    const out = {};
    ids.forEach((id, i) => { out[id] = pos[i]; });
    return out;
  }

  function normalise(pos) {
    const min = [Infinity, Infinity], max = [-Infinity, -Infinity];
    for (const p of pos) for (const k of [0, 1]) { min[k] = Math.min(min[k], p[k]); max[k] = Math.max(max[k], p[k]); }
    return pos.map(p => [0, 1].map(k => (max[k] - min[k] > 1e-12 ? (p[k] - min[k]) / (max[k] - min[k]) : 0.5)));
  }

  function circleLayout(ids) {
    const out = {}, n = ids.length;
    ids.forEach((id, i) => {
      const a = 2 * Math.PI * i / Math.max(n, 1) - Math.PI / 2;
      out[id] = [0.5 + 0.5 * Math.cos(a), 0.5 + 0.5 * Math.sin(a)];
    });
    return out;
  }

  // The edges to draw: |chance-corrected| >= threshold, or each child's k
  // strongest (an edge is kept when it is among either end's k).
  function filterEdges(edges, mode, threshold, k) {
    if (mode === 'all') return edges.slice();
    if (mode === 'threshold') return edges.filter(e => Math.abs(e.chance_corrected) >= threshold);
    const by = {};
    for (const e of edges) for (const id of [e.person_id_a, e.person_id_b]) (by[id] = by[id] || []).push(e);
    const keep = new Set();
    for (const id in by) {
      by[id].sort((x, y) => Math.abs(y.chance_corrected) - Math.abs(x.chance_corrected) ||
                            (x.person_id_a + x.person_id_b < y.person_id_a + y.person_id_b ? -1 : 1));
      by[id].slice(0, k).forEach(e => keep.add(e));
    }
    return edges.filter(e => keep.has(e));
  }

  // ---- exports ----
  function download(name, blob) {
    const a = el('a', {download: name});
    a.href = URL.createObjectURL(blob);
    document.body.appendChild(a); a.click(); a.remove();
    setTimeout(() => URL.revokeObjectURL(a.href), 10000);
  }
  function svgText(svg) {
    const copy = svg.cloneNode(true);
    copy.setAttribute('xmlns', SVGNS);
    const vb = svg.viewBox.baseVal;
    copy.setAttribute('width', vb.width); copy.setAttribute('height', vb.height);
    el('svg:style', {}, copy, 'text{font:11px sans-serif}');
    copy.insertBefore(el('svg:rect', {x: 0, y: 0, width: vb.width, height: vb.height, fill: '#fff'}), copy.firstChild);
    return new XMLSerializer().serializeToString(copy);
  }
  // Draws the SVG's own elements (line, rect, circle, path with M/L, polygon,
  // text) on a canvas: a PNG without loading the SVG as an image (the
  // page's Content-Security-Policy allows images only from itself).
  function svgToCanvas(svg, scale) {
    const vb = svg.viewBox.baseVal, c = document.createElement('canvas');
    c.width = vb.width * scale; c.height = vb.height * scale;
    const g = c.getContext('2d');
    g.scale(scale, scale); g.fillStyle = '#fff'; g.fillRect(0, 0, vb.width, vb.height);
    const num = (e, k, d) => (e.hasAttribute(k) ? Number(e.getAttribute(k)) : d);
    const paint = (e, defFill) => {
      const fill = e.getAttribute('fill') || defFill, stroke = e.getAttribute('stroke');
      g.globalAlpha = num(e, 'fill-opacity', 1);
      if (fill && fill !== 'none') { g.fillStyle = fill; g.fill(); }
      g.globalAlpha = num(e, 'stroke-opacity', 1);
      if (stroke && stroke !== 'none') { g.strokeStyle = stroke; g.lineWidth = num(e, 'stroke-width', 1); g.stroke(); }
      g.globalAlpha = 1;
    };
    for (const e of svg.querySelectorAll('*')) {
      const t = e.tagName.toLowerCase();
      g.beginPath();
      if (t === 'line') {
        g.moveTo(num(e, 'x1', 0), num(e, 'y1', 0)); g.lineTo(num(e, 'x2', 0), num(e, 'y2', 0));
        paint(e, 'none');
      } else if (t === 'rect') {
        g.rect(num(e, 'x', 0), num(e, 'y', 0), num(e, 'width', 0), num(e, 'height', 0)); paint(e, '#000');
      } else if (t === 'circle') {
        g.arc(num(e, 'cx', 0), num(e, 'cy', 0), num(e, 'r', 0), 0, 2 * Math.PI); paint(e, '#000');
      } else if (t === 'polygon' || t === 'path') {
        const text = t === 'polygon' ? e.getAttribute('points') : e.getAttribute('d').replace(/[ML]/g, ' ');
        const pts = text.trim().split(/\s+/).map(p => p.split(',').map(Number));
        pts.forEach((p, i) => (i ? g.lineTo(p[0], p[1]) : g.moveTo(p[0], p[1])));
        if (t === 'polygon') g.closePath();
        paint(e, t === 'polygon' ? '#000' : 'none');
      } else if (t === 'text') {
        g.font = '11px sans-serif'; g.fillStyle = e.getAttribute('fill') || '#222';
        const anchor = e.getAttribute('text-anchor');
        g.textAlign = anchor === 'middle' ? 'center' : anchor === 'end' ? 'right' : 'left';
        g.fillText(e.textContent, num(e, 'x', 0), num(e, 'y', 0));
      }
    }
    return c;
  }
  function csvText(rows) {
    const cell = v => {
      const s = v === null || v === undefined ? '' : String(v);
      return /[",\n\r]/.test(s) || /^[=+\-@]/.test(s) ? '"' + s.replace(/"/g, '""') + '"' : s;
    };
    return rows.map(r => r.map(cell).join(',')).join('\r\n') + '\r\n';
  }

  // ---- small charts ----
  // Vertical bars: groups [{label, values: [v per series]}], series colours.
  function bars(svg, groups, series, opts) {
    svg.innerHTML = '';
    const vb = svg.viewBox.baseVal, W = vb.width, H = vb.height, L = 46, B = 56, T = 18, R = 10;
    const max = opts.max || Math.max(1e-9, ...groups.flatMap(g => g.values));
    const Y = v => T + (H - T - B) * (1 - v / max);
    el('svg:line', {x1: L, y1: Y(0), x2: W - R, y2: Y(0), stroke: '#888'}, svg);
    for (let k = 0; k <= 4; k++) {
      const v = max * k / 4;
      el('svg:text', {x: L - 6, y: Y(v) + 4, 'text-anchor': 'end'}, svg, opts.fmt ? opts.fmt(v) : v.toFixed(1));
    }
    el('svg:text', {x: 4, y: 12}, svg, opts.unit || '');
    const gw = (W - L - R) / Math.max(groups.length, 1), bw = Math.min(28, gw * 0.8 / series.length);
    groups.forEach((g, gi) => {
      g.values.forEach((v, si) => {
        const x = L + gi * gw + (gw - bw * series.length) / 2 + si * bw;
        const r = el('svg:rect', {x: x.toFixed(1), y: Y(v).toFixed(1), width: bw.toFixed(1),
          height: Math.max(0, Y(0) - Y(v)).toFixed(1), fill: series[si].color, class: opts.cls || 'bar'}, svg);
        el('svg:title', {}, r, g.label + ' - ' + series[si].name + ': ' + (opts.fmt ? opts.fmt(v) : v));
      });
      const label = g.label.length > 14 ? g.label.slice(0, 13) + '…' : g.label;
      el('svg:text', {x: (L + gi * gw + gw / 2).toFixed(1), y: H - B + 14, 'text-anchor': 'middle'}, svg, label);
    });
    series.forEach((s, si) => {
      el('svg:rect', {x: L + si * 130, y: H - 18, width: 12, height: 10, fill: s.color}, svg);
      el('svg:text', {x: L + si * 130 + 16, y: H - 9}, svg, s.name);
    });
  }

  return {el, spectralLayout, circleLayout, filterEdges, download, svgText, svgToCanvas, csvText, bars,
          jacobi};
})();
