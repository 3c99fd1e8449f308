#pragma once
// Internal to the report stage: the page's WebGL viewer (plain JavaScript, no library), embedded by
// report.cpp. Reads the JSON in <script id="viewer-data"> ({"glb": base64, "layers": [{name,
// legend, rgb: base64 of sRGB bytes, 3 per vertex}]}), parses the GLB (12-byte header, JSON chunk,
// BIN chunk), draws every triangle primitive of every mesh (node transforms are ignored: ctmesh's
// GLBs have one node without one) with POSITION, NORMAL (computed when absent) and COLOR_0,
// orthographic camera fitted to the bounding box. Shading as render.h: Lambert + ambient with the
// light fixed to the camera, two-sided, in linear RGB, encoded to sRGB in the fragment shader
// (glTF colours are linear; a WebGL canvas is shown as sRGB).
//
// The GLB frame (exporters/gltf.h): +X patient left, +Y superior, +Z anterior. The camera starts
// in the anterior view (looking along −Z), as render::View::kAnterior does.

namespace ctmesh::report::detail {

inline constexpr const char* kViewerJs = R"JS(
(function () {
  'use strict';
  var statusEl = document.getElementById('viewer-status');
  function setStatus(s) {
    statusEl.textContent = s;
    statusEl.setAttribute('data-status', s.split(' ')[0]);
  }
  window.addEventListener('error', function (e) { setStatus('error ' + e.message); });

  function b64(s) {
    var bin = atob(s), u = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; i++) u[i] = bin.charCodeAt(i);
    return u;
  }

  function parseGlb(bytes) {
    var dv = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
    if (bytes.byteLength < 20 || dv.getUint32(0, true) !== 0x46546C67) throw new Error('not a GLB file');
    if (dv.getUint32(4, true) !== 2) throw new Error('GLB version ' + dv.getUint32(4, true));
    var total = Math.min(dv.getUint32(8, true), bytes.byteLength), off = 12, json = null, bin = null;
    while (off + 8 <= total) {
      var len = dv.getUint32(off, true), type = dv.getUint32(off + 4, true);
      var chunk = bytes.subarray(off + 8, off + 8 + len);
      if (type === 0x4E4F534A) json = JSON.parse(new TextDecoder().decode(chunk));
      else if (type === 0x004E4942 && !bin) bin = chunk;
      off += 8 + len + ((4 - len % 4) % 4);
    }
    if (!json) throw new Error('GLB without a JSON chunk');
    return { json: json, bin: bin };
  }

  var COMPONENTS = { SCALAR: 1, VEC2: 2, VEC3: 3, VEC4: 4 };
  var TYPES = { 5120: Int8Array, 5121: Uint8Array, 5122: Int16Array, 5123: Uint16Array, 5125: Uint32Array, 5126: Float32Array };

  // Accessor -> typed array of count * components, de-interleaved; normalized integers -> [0, 1] floats.
  function readAccessor(g, index) {
    var a = g.json.accessors[index];
    var T = TYPES[a.componentType], n = COMPONENTS[a.type];
    if (!T || !n) throw new Error('accessor ' + index + ': unsupported type');
    var out = new T(a.count * n);
    if (a.bufferView !== undefined) {
      if (!g.bin) throw new Error('GLB without a BIN chunk');
      var bv = g.json.bufferViews[a.bufferView];
      var size = T.BYTES_PER_ELEMENT, stride = bv.byteStride || size * n;
      var base = g.bin.byteOffset + (bv.byteOffset || 0) + (a.byteOffset || 0);
      var dv = new DataView(g.bin.buffer);
      var get = { 1: a.componentType === 5120 ? 'getInt8' : 'getUint8',
                  2: a.componentType === 5122 ? 'getInt16' : 'getUint16',
                  4: a.componentType === 5126 ? 'getFloat32' : 'getUint32' }[size];
      for (var i = 0; i < a.count; i++)
        for (var k = 0; k < n; k++) out[i * n + k] = dv[get](base + i * stride + k * size, true);
    }
    if (a.normalized && T !== Float32Array) {
      var max = { 5121: 255, 5123: 65535, 5120: 127, 5122: 32767 }[a.componentType];
      var f = new Float32Array(out.length);
      for (var j = 0; j < out.length; j++) f[j] = Math.max(out[j] / max, -1);
      return { data: f, n: n, count: a.count };
    }
    return { data: out, n: n, count: a.count };
  }

  function vertexNormals(pos, idx) {
    var nor = new Float32Array(pos.length);
    for (var t = 0; t < idx.length; t += 3) {
      var a = idx[t] * 3, b = idx[t + 1] * 3, c = idx[t + 2] * 3;
      var ux = pos[b] - pos[a], uy = pos[b + 1] - pos[a + 1], uz = pos[b + 2] - pos[a + 2];
      var vx = pos[c] - pos[a], vy = pos[c + 1] - pos[a + 1], vz = pos[c + 2] - pos[a + 2];
      var nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
      [a, b, c].forEach(function (o) { nor[o] += nx; nor[o + 1] += ny; nor[o + 2] += nz; });
    }
    return nor;
  }

  var VS = 'attribute vec3 aPos; attribute vec3 aNor; attribute vec3 aCol;' +
    'uniform mat3 uR; uniform vec3 uC; uniform vec3 uS; varying vec3 vN; varying vec3 vC;' +
    'void main() { vec3 p = uR * (aPos - uC); vN = uR * aNor; vC = aCol;' +
    '  gl_Position = vec4(p.x * uS.x, p.y * uS.y, -p.z * uS.z, 1.0); }';
  var FS = 'precision mediump float; varying vec3 vN; varying vec3 vC; uniform vec3 uL; uniform vec2 uK;' +
    'void main() { vec3 n = normalize(vN); if (!gl_FrontFacing) n = -n;' +
    '  vec3 c = clamp(vC * (uK.x + uK.y * max(dot(n, uL), 0.0)), 0.0, 1.0);' +
    '  vec3 s = mix(c * 12.92, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(0.0031308, c));' +
    '  gl_FragColor = vec4(s, 1.0); }';

  function compile(gl, type, src) {
    var s = gl.createShader(type);
    gl.shaderSource(s, src);
    gl.compileShader(s);
    if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error('shader: ' + gl.getShaderInfoLog(s));
    return s;
  }

  function srgbToLinear(c) { return c <= 0.04045 ? c / 12.92 : Math.pow((c + 0.055) / 1.055, 2.4); }

  function main() {
    var dataEl = document.getElementById('viewer-data');
    if (!dataEl) return;
    var data = JSON.parse(dataEl.textContent);
    var canvas = document.getElementById('viewer');
    var gl = canvas.getContext('webgl2', { preserveDrawingBuffer: true, antialias: true }) ||
             canvas.getContext('webgl', { preserveDrawingBuffer: true, antialias: true });
    if (!gl) throw new Error('WebGL is not available in this browser');
    var uintIndices = (typeof WebGL2RenderingContext !== 'undefined' && gl instanceof WebGL2RenderingContext) ||
                      !!gl.getExtension('OES_element_index_uint');

    var g = parseGlb(b64(data.glb));
    var prims = [], lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
    var triangles = 0, vertices = 0, fileColours = false;
    (g.json.meshes || []).forEach(function (mesh) {
      mesh.primitives.forEach(function (p) {
        if (p.mode !== undefined && p.mode !== 4) return;
        var pos = readAccessor(g, p.attributes.POSITION).data;
        var count = pos.length / 3, idx;
        if (p.indices !== undefined) idx = readAccessor(g, p.indices).data;
        else { idx = new Uint32Array(count); for (var i = 0; i < count; i++) idx[i] = i; }
        if (!(idx instanceof Uint16Array) && !(idx instanceof Uint32Array)) idx = Uint32Array.from(idx);
        if (idx instanceof Uint32Array && !uintIndices) throw new Error('32-bit indices need WebGL2 or OES_element_index_uint');
        var nor = p.attributes.NORMAL !== undefined ? readAccessor(g, p.attributes.NORMAL).data : vertexNormals(pos, idx);
        var col = null;
        if (p.attributes.COLOR_0 !== undefined) {
          var c = readAccessor(g, p.attributes.COLOR_0);
          col = new Float32Array(count * 3);
          for (var v = 0; v < count; v++) for (var k = 0; k < 3; k++) col[v * 3 + k] = c.data[v * c.n + k];
          fileColours = true;
        }
        for (var q = 0; q < pos.length; q += 3)
          for (var a = 0; a < 3; a++) { lo[a] = Math.min(lo[a], pos[q + a]); hi[a] = Math.max(hi[a], pos[q + a]); }
        var buf = function (target, arr) { var b = gl.createBuffer(); gl.bindBuffer(target, b); gl.bufferData(target, arr, gl.STATIC_DRAW); return b; };
        prims.push({ pos: buf(gl.ARRAY_BUFFER, pos), nor: buf(gl.ARRAY_BUFFER, nor),
                     col: buf(gl.ARRAY_BUFFER, col || new Float32Array(count * 3)), fileCol: col, count: count,
                     idx: buf(gl.ELEMENT_ARRAY_BUFFER, idx), n: idx.length,
                     type: idx instanceof Uint32Array ? gl.UNSIGNED_INT : gl.UNSIGNED_SHORT });
        triangles += idx.length / 3;
        vertices += count;
      });
    });
    if (!prims.length) throw new Error('the GLB has no triangle primitive');

    var prog = gl.createProgram();
    gl.attachShader(prog, compile(gl, gl.VERTEX_SHADER, VS));
    gl.attachShader(prog, compile(gl, gl.FRAGMENT_SHADER, FS));
    gl.bindAttribLocation(prog, 0, 'aPos');  // attribute 0 always enabled (aCol may be a constant)
    gl.linkProgram(prog);
    if (!gl.getProgramParameter(prog, gl.LINK_STATUS)) throw new Error('program: ' + gl.getProgramInfoLog(prog));
    gl.useProgram(prog);
    var loc = {};
    ['aPos', 'aNor', 'aCol'].forEach(function (n) { loc[n] = gl.getAttribLocation(prog, n); });
    ['uR', 'uC', 'uS', 'uL', 'uK'].forEach(function (n) { loc[n] = gl.getUniformLocation(prog, n); });

    var centre = [0, 1, 2].map(function (a) { return 0.5 * (lo[a] + hi[a]); });
    var radius = 0.5 * Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]) || 1;
    var state = { yaw: 0, pitch: 0, zoom: 1, mode: fileColours ? 'file' : 'plain' };

    // Colour layers: sRGB bytes -> linear floats, only for a single primitive of matching size.
    var layers = (data.layers || []).map(function (l) {
      var bytes = b64(l.rgb), lin = new Float32Array(bytes.length);
      for (var i = 0; i < bytes.length; i++) lin[i] = srgbToLinear(bytes[i] / 255);
      return { name: l.name, legend: l.legend, rgb: lin, ok: prims.length === 1 && bytes.length === prims[0].count * 3 };
    });

    function setColours(mode) {
      state.mode = mode;
      prims.forEach(function (p) {
        var arr = null;
        if (mode === 'file') arr = p.fileCol;
        else if (mode.indexOf('layer') === 0) arr = layers[+mode.slice(5)].rgb;
        p.useCol = !!arr;
        if (arr) { gl.bindBuffer(gl.ARRAY_BUFFER, p.col); gl.bufferData(gl.ARRAY_BUFFER, arr, gl.STATIC_DRAW); }
      });
      var legend = document.getElementById('viewer-legend');
      if (legend) legend.textContent = mode.indexOf('layer') === 0 ? layers[+mode.slice(5)].legend : (mode === 'file' ? 'colours stored in the GLB (COLOR_0)' : 'no colours');
      Array.prototype.forEach.call(document.querySelectorAll('#viewer-buttons button[data-mode]'), function (b) {
        b.className = b.getAttribute('data-mode') === mode ? 'on' : '';
      });
      draw();
    }

    function draw() {
      var cy = Math.cos(state.yaw), sy = Math.sin(state.yaw), cp = Math.cos(state.pitch), sp = Math.sin(state.pitch);
      // R = Rx(pitch) * Ry(yaw), column-major for uniformMatrix3fv.
      var R = [cy, sp * sy, -cp * sy, 0, cp, sp, sy, -sp * cy, cp * cy];
      var aspect = canvas.width / canvas.height, half = radius * 1.05 / state.zoom;
      gl.viewport(0, 0, canvas.width, canvas.height);
      gl.clearColor(1, 1, 1, 1);
      gl.enable(gl.DEPTH_TEST);
      gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
      gl.uniformMatrix3fv(loc.uR, false, R);
      gl.uniform3fv(loc.uC, centre);
      gl.uniform3f(loc.uS, 1 / (half * Math.max(aspect, 1)), aspect < 1 ? aspect / half : 1 / half, 1 / (radius * 1.01));
      var L = [-0.35, 0.45, 1.0], ln = Math.hypot(L[0], L[1], L[2]);
      gl.uniform3f(loc.uL, L[0] / ln, L[1] / ln, L[2] / ln);
      gl.uniform2f(loc.uK, 0.25, 0.75);
      prims.forEach(function (p) {
        gl.bindBuffer(gl.ARRAY_BUFFER, p.pos);
        gl.enableVertexAttribArray(loc.aPos);
        gl.vertexAttribPointer(loc.aPos, 3, gl.FLOAT, false, 0, 0);
        gl.bindBuffer(gl.ARRAY_BUFFER, p.nor);
        gl.enableVertexAttribArray(loc.aNor);
        gl.vertexAttribPointer(loc.aNor, 3, gl.FLOAT, false, 0, 0);
        if (p.useCol) {
          gl.bindBuffer(gl.ARRAY_BUFFER, p.col);
          gl.enableVertexAttribArray(loc.aCol);
          gl.vertexAttribPointer(loc.aCol, 3, gl.FLOAT, false, 0, 0);
        } else {
          gl.disableVertexAttribArray(loc.aCol);
          gl.vertexAttrib3f(loc.aCol, 0.8, 0.8, 0.8);
        }
        gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, p.idx);
        gl.drawElements(gl.TRIANGLES, p.n, p.type, 0);
      });
    }

    // Buttons: colour modes and standard views.
    var buttons = document.getElementById('viewer-buttons');
    function addButton(label, attrs, onclick) {
      var b = document.createElement('button');
      b.textContent = label;
      Object.keys(attrs).forEach(function (k) { b.setAttribute(k, attrs[k]); });
      b.addEventListener('click', onclick);
      buttons.appendChild(b);
    }
    if (fileColours) addButton('file colours', { 'data-mode': 'file' }, function () { setColours('file'); });
    layers.forEach(function (l, i) {
      if (l.ok) addButton(l.name, { 'data-mode': 'layer' + i }, function () { setColours('layer' + i); });
    });
    addButton('plain', { 'data-mode': 'plain' }, function () { setColours('plain'); });
    [['anterior', 0, 0], ['left', -Math.PI / 2, 0], ['posterior', Math.PI, 0], ['right', Math.PI / 2, 0],
     ['superior', 0, Math.PI / 2]].forEach(function (v) {
      addButton(v[0], { 'data-view': v[0] }, function () { state.yaw = v[1]; state.pitch = v[2]; state.zoom = 1; draw(); });
    });

    // Orbit (drag), zoom (wheel), reset (double click).
    var drag = null;
    canvas.addEventListener('pointerdown', function (e) { drag = [e.clientX, e.clientY]; canvas.setPointerCapture(e.pointerId); });
    canvas.addEventListener('pointerup', function () { drag = null; });
    canvas.addEventListener('pointermove', function (e) {
      if (!drag) return;
      state.yaw += (e.clientX - drag[0]) * 0.01;
      state.pitch = Math.max(-Math.PI / 2, Math.min(Math.PI / 2, state.pitch + (e.clientY - drag[1]) * 0.01));
      drag = [e.clientX, e.clientY];
      draw();
    });
    canvas.addEventListener('wheel', function (e) {
      e.preventDefault();
      state.zoom = Math.max(0.1, Math.min(50, state.zoom * Math.exp(-e.deltaY * 0.001)));
      draw();
    }, { passive: false });
    canvas.addEventListener('dblclick', function () { state.yaw = 0; state.pitch = 0; state.zoom = 1; draw(); });

    // Initial colours: "#mode=plain|file|layerN" in the address when valid, else the file's, else layer 0.
    var first = layers.findIndex(function (l) { return l.ok; });
    var mode = fileColours ? 'file' : (first >= 0 ? 'layer' + first : 'plain');
    var m = /mode=(plain|file|layer\d+)/.exec(location.hash);
    if (m && (m[1] === 'plain' || (m[1] === 'file' && fileColours) ||
              (m[1].indexOf('layer') === 0 && layers[+m[1].slice(5)] && layers[+m[1].slice(5)].ok))) mode = m[1];
    setColours(mode);

    // Self-check: count pixels that differ from the white background, and sum the red channel
    // over them (tells colour modes apart).
    var w = canvas.width, h = canvas.height, px = new Uint8Array(w * h * 4), nonblank = 0, red = 0;
    gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, px);
    for (var i = 0; i < px.length; i += 4)
      if (px[i] !== 255 || px[i + 1] !== 255 || px[i + 2] !== 255) { nonblank++; red += px[i]; }
    setStatus('ok mode=' + mode + ' triangles=' + triangles + ' vertices=' + vertices + ' nonblank=' + nonblank +
              ' pixels=' + (w * h) + ' mean_red=' + (nonblank ? (red / nonblank).toFixed(2) : 0));
  }

  try { main(); } catch (e) { setStatus('error ' + e.message); throw e; }
})();
)JS";

}  // namespace ctmesh::report::detail
