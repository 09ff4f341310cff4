// lapshape report viewer: decodes the page's data block (base64 little-endian buffers), draws
// the meshes with three.js, builds the controls, sorts and filters the cohort table, and in
// self-test mode (#selftest) checks its own rendering and writes the result into #selftest.
(function () {
  "use strict";
  var T0 = performance.now();
  var errors = [];
  window.addEventListener("error", function (e) { errors.push("error: " + (e.message || e)); });
  window.addEventListener("unhandledrejection", function (e) { errors.push("unhandled rejection: " + e.reason); });
  var cerr = console.error;
  console.error = function () { errors.push("console.error: " + Array.prototype.join.call(arguments, " ")); return cerr.apply(console, arguments); };
  var SELFTEST = location.hash.indexOf("selftest") >= 0;
  var D = JSON.parse(document.getElementById("lapshape-data").textContent);

  function bytes(s) { var b = atob(s), u = new Uint8Array(b.length); for (var i = 0; i < b.length; i++) u[i] = b.charCodeAt(i); return u; }
  function f32(s) { return new Float32Array(bytes(s).buffer); }
  function u32(s) { return new Uint32Array(bytes(s).buffer); }
  function el(tag, attrs, text) { var e = document.createElement(tag); for (var k in attrs || {}) e.setAttribute(k, attrs[k]); if (text != null) e.textContent = text; return e; }
  function fmt(v) { var a = Math.abs(v); return a === 0 ? "0" : (a >= 1e4 || a < 1e-3) ? v.toExponential(1) : v.toPrecision(3); }

  function webglAvailable() {
    try { var c = document.createElement("canvas"); return !!(window.WebGLRenderingContext && (c.getContext("webgl2") || c.getContext("webgl"))); }
    catch (e) { return false; }
  }

  // ---- colour maps
  var LUT = {};
  if (D.luts) for (var k in D.luts) LUT[k] = bytes(D.luts[k]);
  var GREY = [0.78, 0.78, 0.78], NAN = [0.25, 0.25, 0.25];
  function lutColour(name, t, out, o) {
    var L = LUT[name], i = Math.max(0, Math.min(255, Math.round(t * 255))) * 3;
    out[o] = L[i] / 255; out[o + 1] = L[i + 1] / 255; out[o + 2] = L[i + 2] / 255;
  }
  function mapColours(map, n, threshold) {
    var c = new Float32Array(n * 3), i;
    if (map.kind === "categorical") {
      if (!map._codes) map._codes = bytes(map.codes);
      for (i = 0; i < n; i++) {
        var cat = map.categories[map._codes[i]];
        var col = cat ? cat.colour : [64, 64, 64];
        c[3 * i] = col[0] / 255; c[3 * i + 1] = col[1] / 255; c[3 * i + 2] = col[2] / 255;
      }
      return c;
    }
    if (!map._v) map._v = f32(map.values);
    var v = map._v, lo = map.min, hi = map.max, lut = map.kind === "diverging" ? "bwr" : "viridis";
    for (i = 0; i < n; i++) {
      var x = v[i];
      if (!isFinite(x)) { c.set(NAN, 3 * i); continue; }
      if (threshold > 0 && Math.abs(x) < threshold) { c.set(GREY, 3 * i); continue; }
      lutColour(lut, (x - lo) / (hi - lo), c, 3 * i);
    }
    return c;
  }
  function legend(box, map, threshold) {
    box.innerHTML = "";
    if (!map) return;
    box.appendChild(el("div", {}, map.label + (map.unit ? " (" + map.unit + ")" : "")));
    if (map.kind === "categorical") {
      map.categories.forEach(function (cat) {
        var row = el("div"), sw = el("span", { "class": "swatch" });
        sw.style.background = "rgb(" + cat.colour.join(",") + ")";
        row.appendChild(sw); row.appendChild(document.createTextNode(cat.label)); box.appendChild(row);
      });
      return;
    }
    var cv = el("canvas", { width: 256, height: 1 }), g = cv.getContext("2d"), img = g.createImageData(256, 1);
    var lut = map.kind === "diverging" ? "bwr" : "viridis", tmp = [0, 0, 0];
    for (var i = 0; i < 256; i++) {
      var val = map.min + (map.max - map.min) * i / 255;
      if (threshold > 0 && Math.abs(val) < threshold) tmp = GREY.slice(); else lutColour(lut, i / 255, tmp, 0);
      img.data[4 * i] = tmp[0] * 255; img.data[4 * i + 1] = tmp[1] * 255; img.data[4 * i + 2] = tmp[2] * 255; img.data[4 * i + 3] = 255;
    }
    g.putImageData(img, 0, 0); box.appendChild(cv);
    var ticks = el("div", { "class": "ticks" });
    [map.min, (map.min + map.max) / 2, map.max].forEach(function (t) { ticks.appendChild(el("span", {}, fmt(t))); });
    box.appendChild(ticks);
  }

  // ---- three.js scene
  function Viewer(canvas) {
    var r = new THREE.WebGLRenderer({ canvas: canvas, antialias: true, preserveDrawingBuffer: true });
    r.setPixelRatio(1);
    r.setClearColor(0xffffff, 1);
    this.renderer = r;
    this.scene = new THREE.Scene();
    this.camera = new THREE.PerspectiveCamera(30, 1, 0.01, 1e6);
    this.scene.add(new THREE.AmbientLight(0xffffff, 0.55));
    var light = new THREE.DirectionalLight(0xffffff, 1.6);
    this.camera.add(light); light.position.set(0.3, 0.5, 1);
    this.scene.add(this.camera);
    this.controls = new THREE.OrbitControls(this.camera, canvas);
    var self = this;
    this.controls.addEventListener("change", function () { self.render(); });
    window.addEventListener("resize", function () { self.resize(); self.render(); });
    this.meshes = {};
    this.box = new THREE.Box3();
  }
  Viewer.prototype.add = function (key, positions, index, colour, opacity, visible) {
    var g = new THREE.BufferGeometry();
    g.setAttribute("position", new THREE.BufferAttribute(positions, 3));
    g.setIndex(new THREE.BufferAttribute(index, 1));
    g.computeVertexNormals();
    var n = positions.length / 3, col = new Float32Array(n * 3);
    for (var i = 0; i < n; i++) { col[3 * i] = colour[0] / 255; col[3 * i + 1] = colour[1] / 255; col[3 * i + 2] = colour[2] / 255; }
    g.setAttribute("color", new THREE.BufferAttribute(col, 3));
    var m = new THREE.MeshPhongMaterial({ vertexColors: true, side: THREE.DoubleSide, shininess: 20, transparent: opacity < 1, opacity: opacity, depthWrite: opacity >= 1 });
    var mesh = new THREE.Mesh(g, m);
    mesh.visible = visible;
    mesh.userData.base = col.slice();
    this.scene.add(mesh);
    this.meshes[key] = mesh;
    g.computeBoundingBox(); this.box.union(g.boundingBox);
    return mesh;
  };
  Viewer.prototype.setColours = function (key, colours) {
    var a = this.meshes[key].geometry.getAttribute("color");
    a.array.set(colours || this.meshes[key].userData.base); a.needsUpdate = true;
  };
  Viewer.prototype.setOpacity = function (key, o) {
    var m = this.meshes[key].material; m.opacity = o; m.transparent = o < 1; m.depthWrite = o >= 1; m.needsUpdate = true;
  };
  Viewer.prototype.frame = function () {
    var s = this.box.getBoundingSphere(new THREE.Sphere());
    var d = s.radius / Math.sin((this.camera.fov / 2) * Math.PI / 180) * 1.05;
    this.camera.position.set(s.center.x, s.center.y + d, s.center.z); // anterior (+y) view, z up
    this.camera.up.set(0, 0, 1);
    this.camera.near = d / 100; this.camera.far = d * 10; this.camera.updateProjectionMatrix();
    this.controls.target.copy(s.center); this.controls.update();
  };
  Viewer.prototype.resize = function () {
    var c = this.renderer.domElement, w = c.clientWidth || 640, h = c.clientHeight || 480;
    this.renderer.setSize(w, h, false); this.camera.aspect = w / h; this.camera.updateProjectionMatrix();
  };
  Viewer.prototype.render = function () { this.renderer.render(this.scene, this.camera); };
  // RGB of a square of side s at the canvas centre (drawing buffer preserved).
  Viewer.prototype.pixels = function (s) {
    this.render();
    var gl = this.renderer.getContext(), w = gl.drawingBufferWidth, h = gl.drawingBufferHeight;
    var px = new Uint8Array(s * s * 4);
    gl.readPixels(Math.floor(w / 2 - s / 2), Math.floor(h / 2 - s / 2), s, s, gl.RGBA, gl.UNSIGNED_BYTE, px);
    return px;
  };

  function foreground(px) { var n = 0; for (var i = 0; i < px.length; i += 4) if (px[i] < 250 || px[i + 1] < 250 || px[i + 2] < 250) n++; return n / (px.length / 4); }
  function differ(a, b) { var n = 0; for (var i = 0; i < a.length; i++) if (Math.abs(a[i] - b[i]) > 8) n++; return n / a.length; }

  // ---- mesh pages (fit, stats)
  function meshPage() {
    var box = document.querySelector(".viewer");
    if (!webglAvailable()) {
      box.classList.add("nowebgl");
      document.getElementById("nowebgl").classList.remove("hidden");
      return { webgl: false };
    }
    var v = new Viewer(document.getElementById("view"));
    v.resize();
    var faces = {};
    for (var k in D.buffers) faces[k] = u32(D.buffers[k]);
    var controls = document.getElementById("controls"), legendBox = document.getElementById("legend");
    var nOf = {};
    D.layers.forEach(function (L) {
      var pos = f32(L.positions);
      nOf[L.key] = pos.length / 3;
      v.add(L.key, pos, faces[L.faces], L.colour, L.opacity, L.visible);
      var row = el("label"), cb = el("input", { type: "checkbox", id: "show-" + L.key });
      cb.checked = L.visible;
      cb.addEventListener("change", function () { v.meshes[L.key].visible = cb.checked; v.render(); });
      var op = el("input", { type: "range", min: 0, max: 1, step: 0.05, value: L.opacity, id: "opacity-" + L.key, title: "opacity" });
      op.addEventListener("input", function () { v.setOpacity(L.key, +op.value); v.render(); });
      row.appendChild(cb); row.appendChild(document.createTextNode(" " + L.label + " ")); row.appendChild(op);
      controls.appendChild(row);
    });
    var state = { map: null, threshold: 0 };
    var sel = el("select", { id: "colour-map" });
    sel.appendChild(el("option", { value: "" }, "solid colour"));
    D.maps.forEach(function (m) { sel.appendChild(el("option", { value: m.key }, m.label)); });
    var selRow = el("label", {}, "colour "); selRow.appendChild(sel); controls.appendChild(selRow);
    var thr = null, thrText = null;
    if (D.kind === "stats") {
      var trow = el("label", {}, "threshold |v| ≥ ");
      thr = el("input", { type: "range", min: 0, max: 1, step: 0.01, value: 0, id: "threshold" });
      thrText = el("span", {}, "0");
      trow.appendChild(thr); trow.appendChild(thrText); controls.appendChild(trow);
      thr.addEventListener("input", function () { apply(sel.value, +thr.value * maxAbs(state.map)); });
    }
    function maxAbs(m) { return m && m.kind !== "categorical" ? Math.max(Math.abs(m.min), Math.abs(m.max)) : 0; }
    function apply(key, threshold) {
      var m = D.maps.filter(function (x) { return x.key === key; })[0] || null;
      state.map = m; state.threshold = threshold || 0;
      var layer = m ? m.layer : (D.kind === "fit" ? "fitted" : "mean");
      v.setColours(layer, m ? mapColours(m, nOf[layer], state.threshold) : null);
      legend(legendBox, m, state.threshold);
      if (thrText) thrText.textContent = fmt(state.threshold);
      v.render();
    }
    sel.addEventListener("change", function () { if (thr) thr.value = 0; apply(sel.value, 0); });
    // Landmarks.
    if (D.landmarks && D.landmarks.length) {
      var s = v.box.getBoundingSphere(new THREE.Sphere()).radius * 0.02;
      var group = new THREE.Group(), geo = new THREE.SphereGeometry(s, 12, 8), mat = new THREE.MeshPhongMaterial({ color: 0xd62728 });
      D.landmarks.forEach(function (l) { var m = new THREE.Mesh(geo, mat); m.position.set(l.position[0], l.position[1], l.position[2]); group.add(m); });
      v.scene.add(group); v.meshes.landmarks = group;
      var lrow = el("label"), lcb = el("input", { type: "checkbox", id: "show-landmarks" }); lcb.checked = true;
      lcb.addEventListener("change", function () { group.visible = lcb.checked; v.render(); });
      lrow.appendChild(lcb); lrow.appendChild(document.createTextNode(" landmarks (" + D.landmarks.length + ")")); controls.appendChild(lrow);
    }
    v.frame();
    sel.value = D.defaultMap || "";
    apply(sel.value, 0);
    v.pixels(1); // first frame finished (readPixels waits for the GPU)
    var firstFrame = performance.now();
    return { webgl: true, viewer: v, select: sel, apply: apply, threshold: thr, firstFrameMs: firstFrame, sinceScriptMs: firstFrame - T0 };
  }

  function modesViewer() {
    if (!D.modes || !D.modes.length || !webglAvailable()) return null;
    var v = new Viewer(document.getElementById("modes"));
    v.resize();
    var base = f32(D.modeMesh.positions), pos = base.slice();
    var mesh = v.add("mode", pos, u32(D.buffers[D.modeMesh.faces]), [200, 200, 200], 1, true);
    var vecs = D.modes.map(function (m) { return f32(m.vectors); });
    var box = document.getElementById("mode-controls");
    var sel = el("select", { id: "mode" });
    D.modes.forEach(function (m, i) { sel.appendChild(el("option", { value: i }, "mode " + m.mode)); });
    var k = el("input", { type: "range", min: 0, max: 3, step: 0.1, value: 2, id: "mode-k" });
    var play = el("input", { type: "checkbox", id: "mode-play" }); play.checked = !SELFTEST;
    var kText = el("span", {}, "±2 σ");
    [["mode ", sel], ["k ", k], ["", kText], [" animate ", play]].forEach(function (p) { var l = el("label", {}, p[0]); l.appendChild(p[1]); box.appendChild(l); });
    var t0 = performance.now();
    function set(phase) {
      var d = vecs[+sel.value], a = +k.value * phase, geo = mesh.geometry, p = geo.getAttribute("position");
      for (var i = 0; i < base.length; i++) p.array[i] = base[i] + a * d[i];
      p.needsUpdate = true; geo.computeVertexNormals();
      // colour by the displacement along the mode (signed by the normal component), bwr
      var nrm = geo.getAttribute("normal").array, c = geo.getAttribute("color"), n = base.length / 3, m = 0, i2, s;
      for (i2 = 0; i2 < n; i2++) m = Math.max(m, Math.hypot(d[3 * i2], d[3 * i2 + 1], d[3 * i2 + 2]));
      for (i2 = 0; i2 < n; i2++) {
        s = (d[3 * i2] * nrm[3 * i2] + d[3 * i2 + 1] * nrm[3 * i2 + 1] + d[3 * i2 + 2] * nrm[3 * i2 + 2]) * Math.sign(a || 1) / (m || 1);
        lutColour("bwr", 0.5 + 0.5 * s, c.array, 3 * i2);
      }
      c.needsUpdate = true;
      kText.textContent = "±" + (+k.value).toFixed(1) + " σ";
      v.render();
    }
    function tick() { if (play.checked) set(Math.sin(2 * Math.PI * (performance.now() - t0) / 3000)); requestAnimationFrame(tick); }
    sel.addEventListener("change", function () { set(1); }); k.addEventListener("input", function () { set(1); });
    v.frame(); set(1);
    if (!SELFTEST) requestAnimationFrame(tick);
    return { viewer: v, set: set };
  }

  // ---- cohort table
  function cohortTable() {
    var table = document.getElementById("cohort"), body = table.tBodies[0];
    var filter = document.getElementById("filter"), only = document.getElementById("only-flagged"), shown = document.getElementById("shown");
    function cell(r, c) { var td = r.cells[c]; var v = td.getAttribute("data-v"); return v == null ? td.textContent : v; }
    function sortBy(c, dir) {
      var rows = Array.prototype.slice.call(body.rows);
      var numeric = rows.every(function (r) { var x = cell(r, c); return x === "" || !isNaN(+x); });
      rows.sort(function (a, b) {
        var x = cell(a, c), y = cell(b, c);
        if (numeric) { if (x === "") return 1; if (y === "") return -1; return dir * (x - y); }
        return dir * x.localeCompare(y);
      });
      rows.forEach(function (r) { body.appendChild(r); });
      Array.prototype.forEach.call(table.tHead.rows[0].cells, function (th) { th.classList.remove("asc", "desc"); });
      table.tHead.rows[0].cells[c].classList.add(dir > 0 ? "asc" : "desc");
    }
    Array.prototype.forEach.call(table.tHead.rows[0].cells, function (th) {
      if (!th.classList.contains("sortable")) return;
      th.addEventListener("click", function () { sortBy(+th.getAttribute("data-col"), th.classList.contains("asc") ? -1 : 1); });
    });
    function applyFilter() {
      var q = filter.value.toLowerCase(), n = 0;
      Array.prototype.forEach.call(body.rows, function (r) {
        var show = (!q || r.textContent.toLowerCase().indexOf(q) >= 0) && (!only.checked || r.classList.contains("flagged") || r.classList.contains("failed"));
        r.style.display = show ? "" : "none"; if (show) n++;
      });
      shown.textContent = n + " of " + body.rows.length + " shown";
    }
    filter.addEventListener("input", applyFilter); only.addEventListener("change", applyFilter); applyFilter();
    return { sortBy: sortBy, cell: cell, body: body, filter: filter, applyFilter: applyFilter };
  }

  // ---- self-test
  function report(res) {
    res.errors = errors.slice();
    res.pass = res.errors.length === 0 && res.checks.every(function (c) { return c.ok; });
    var pre = document.getElementById("selftest");
    pre.textContent = "LAPSHAPE-SELFTEST " + JSON.stringify(res) + " END-SELFTEST";
    pre.classList.remove("hidden");
    document.title = (res.pass ? "SELFTEST PASS " : "SELFTEST FAIL ") + document.title;
  }
  function check(list, name, ok, value) { list.push({ name: name, ok: !!ok, value: value }); }

  function run() {
    var res = { kind: D.kind, checks: [] }, c = res.checks;
    if (D.kind === "cohort") {
      var t = cohortTable();
      if (!SELFTEST) return;
      check(c, "rows", t.body.rows.length === D.n, t.body.rows.length);
      var col = 4; // Dice
      t.sortBy(col, 1);
      var vals = Array.prototype.map.call(t.body.rows, function (r) { return t.cell(r, col); }).filter(function (x) { return x !== ""; }).map(Number);
      check(c, "sorted ascending by Dice", vals.every(function (x, i) { return i === 0 || vals[i - 1] <= x; }), vals);
      t.sortBy(col, -1);
      var desc = Array.prototype.map.call(t.body.rows, function (r) { return t.cell(r, col); }).filter(function (x) { return x !== ""; }).map(Number);
      check(c, "sorted descending by Dice", desc.every(function (x, i) { return i === 0 || desc[i - 1] >= x; }) && desc.length === vals.length, desc);
      t.sortBy(1, 1);
      var ids = Array.prototype.map.call(t.body.rows, function (r) { return t.cell(r, 1); });
      check(c, "sorted by id", ids.every(function (x, i) { return i === 0 || ids[i - 1].localeCompare(x) <= 0; }), ids);
      t.filter.value = ids[0]; t.applyFilter();
      var vis = Array.prototype.filter.call(t.body.rows, function (r) { return r.style.display !== "none"; }).length;
      check(c, "filter by id", vis >= 1 && vis < ids.length, vis);
      t.filter.value = ""; t.applyFilter();
      var imgs = document.querySelectorAll("#cohort img");
      check(c, "thumbnails", imgs.length === D.pages.filter(Boolean).length && imgs.length > 0, imgs.length);
      return report(res);
    }
    var p = meshPage();
    var mv = D.kind === "stats" ? modesViewer() : null;
    if (!SELFTEST) return;
    res.webgl = p.webgl;
    if (!p.webgl) {
      // Checked once the page (and its data-URI image) has loaded.
      window.addEventListener("load", function () {
        var img = document.querySelector("img.fallback"), cv = document.getElementById("view");
        check(c, "fallback image decoded and shown", img && img.naturalWidth > 0 && img.offsetWidth > 0, img ? img.naturalWidth : 0);
        check(c, "canvas hidden", getComputedStyle(cv).display === "none", getComputedStyle(cv).display);
        check(c, "tables still there", document.querySelectorAll("table tr").length > 3, document.querySelectorAll("table tr").length);
        report(res);
      });
      return;
    }
    res.firstFrameMs = Math.round(p.firstFrameMs);
    res.scriptToFrameMs = Math.round(p.sinceScriptMs);
    var v = p.viewer, S = 40;
    var a = v.pixels(S);
    check(c, "mesh in the centre", foreground(a) > 0.9, foreground(a));
    // The map that differs most from the default one among (up to) six others: some map must
    // change the picture (on a small cohort two statistic maps may both be near zero).
    var other = D.maps.map(function (m) { return m.key; }).filter(function (k) { return k !== p.select.value; });
    var second = null, best = -1;
    other.slice(0, 6).forEach(function (k) {
      p.select.value = k; p.apply(k, 0);
      var dd = differ(a, v.pixels(S));
      if (dd > best) { best = dd; second = k; }
    });
    check(c, "colour maps differ (" + D.defaultMap + " vs " + second + ")", best > 0.2, best);
    p.select.value = D.defaultMap; p.apply(D.defaultMap, 0);
    var a2 = v.pixels(S);
    check(c, "colour map restored", differ(a, a2) < 0.02, differ(a, a2));
    if (D.kind === "fit") {
      var box = document.getElementById("show-fitted");
      box.click();
      var off = v.pixels(S);
      check(c, "toggle fitted off changes the picture", differ(a, off) > 0.2, differ(a, off));
      var tg = document.getElementById("show-target");
      if (tg) { tg.click(); var t1 = v.pixels(S); check(c, "target surface shown", foreground(t1) > 0.5, foreground(t1)); tg.click(); }
      box.click();
      var on = v.pixels(S);
      check(c, "toggle back restores it", differ(a, on) < 0.02, differ(a, on));
    } else {
      p.threshold.value = 1; p.threshold.dispatchEvent(new Event("input"));
      var th = v.pixels(S);
      check(c, "threshold greys the map", differ(a, th) > 0.05, differ(a, th));
      if (mv) {
        var m0 = mv.viewer.pixels(S); mv.set(-1); var m1 = mv.viewer.pixels(S);
        check(c, "mode shape drawn", foreground(m0) > 0.5, foreground(m0));
        check(c, "mode −kσ differs from +kσ", differ(m0, m1) > 0.02, differ(m0, m1));
      }
    }
    report(res);
  }
  try { run(); } catch (e) { errors.push("exception: " + e + " " + (e.stack || "")); if (SELFTEST) report({ kind: D.kind, checks: [] }); }
})();
