// viewgrasp episode viewer: a small self-contained 3D renderer (WebGL 1, canvas-2D fallback).
// Reads the JSON in <script id="vg-data">: layers of points, lines and triangles in the world
// frame (metres, z up), orbit target and framing spheres. No external code, no network.
// Status for tests: document.title becomes "viewgrasp:ok:<webgl|2d>" after the first frame, or
// "viewgrasp:error:<message>" on any uncaught error; body[data-canvas-rect] = "x,y,w,h" (CSS px).
(function () {
  "use strict";

  function fail(msg) {
    document.title = "viewgrasp:error:" + msg;
    var el = document.getElementById("vg-error");
    if (el) {
      el.textContent = "viewer error: " + msg;
      el.style.display = "block";
    }
  }
  window.addEventListener("error", function (ev) {
    fail(ev.message || String(ev.error));
  });
  window.addEventListener("unhandledrejection", function (ev) {
    fail("unhandled rejection: " + String(ev.reason));
  });
  var consoleError = console.error;
  console.error = function () {
    fail("console.error: " + Array.prototype.slice.call(arguments).join(" "));
    consoleError.apply(console, arguments);
  };

  // ---------- data ----------
  function decode(b64, Type) {
    var bin = atob(b64);
    var bytes = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    return new Type(bytes.buffer);
  }

  var DATA = JSON.parse(document.getElementById("vg-data").textContent);
  var layers = DATA.layers.map(function (L) {
    var out = {
      name: L.name,
      group: L.group,
      kind: L.kind,
      size: L.size || 1,
      color: L.color || [0.5, 0.5, 0.5, 1],
      positions: decode(L.positions, Float32Array),
      colors: L.colors ? decode(L.colors, Uint8Array) : null,
    };
    if (L.kind === "tris") {
      // de-index into flat-shaded triangles with face normals (no index extension needed)
      var idx = decode(L.indices, Uint32Array);
      var src = out.positions;
      var pos = new Float32Array(idx.length * 3);
      var nrm = new Float32Array(idx.length * 3);
      for (var t = 0; t < idx.length; t += 3) {
        var a = idx[t] * 3, b = idx[t + 1] * 3, c = idx[t + 2] * 3;
        var ux = src[b] - src[a], uy = src[b + 1] - src[a + 1], uz = src[b + 2] - src[a + 2];
        var vx = src[c] - src[a], vy = src[c + 1] - src[a + 1], vz = src[c + 2] - src[a + 2];
        var nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
        var len = Math.sqrt(nx * nx + ny * ny + nz * nz) || 1;
        for (var k = 0; k < 3; k++) {
          var s = idx[t + k] * 3, d = (t + k) * 3;
          pos[d] = src[s]; pos[d + 1] = src[s + 1]; pos[d + 2] = src[s + 2];
          nrm[d] = nx / len; nrm[d + 1] = ny / len; nrm[d + 2] = nz / len;
        }
      }
      out.positions = pos;
      out.normals = nrm;
    }
    out.count = out.positions.length / 3;
    return out;
  });

  // ---------- camera (orbit about a target, z up) ----------
  var view = {};
  function frame(which) {
    var f = DATA.framing[which] || DATA.framing.all;
    view.target = f.center.slice();
    view.dist = f.radius / Math.sin((22.5 * Math.PI) / 180) * 1.05;
    view.az = DATA.initial_view.azimuth_deg * Math.PI / 180;
    view.el = DATA.initial_view.elevation_deg * Math.PI / 180;
  }
  // the URL hash may ask for a framing and a renderer: page.html#framing=object&renderer=2d
  var hashFraming = /framing=(object|all)/.exec(location.hash);
  var initialFraming = hashFraming ? hashFraming[1] : DATA.initial_view.framing;
  frame(initialFraming);

  function eye() {
    var ce = Math.cos(view.el);
    return [
      view.target[0] + view.dist * ce * Math.cos(view.az),
      view.target[1] + view.dist * ce * Math.sin(view.az),
      view.target[2] + view.dist * Math.sin(view.el),
    ];
  }
  function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
  function cross(a, b) {
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  }
  function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
  function norm(a) { var l = Math.sqrt(dot(a, a)) || 1; return [a[0] / l, a[1] / l, a[2] / l]; }

  // column-major 4x4 matrices, as WebGL wants them
  function viewMatrix() {
    var e = eye();
    var f = norm(sub(view.target, e));
    var s = norm(cross(f, [0, 0, 1]));
    var u = cross(s, f);
    return [s[0], u[0], -f[0], 0, s[1], u[1], -f[1], 0, s[2], u[2], -f[2], 0,
      -dot(s, e), -dot(u, e), dot(f, e), 1];
  }
  function projMatrix(aspect) {
    var fy = 1 / Math.tan((22.5 * Math.PI) / 180);
    var n = view.dist * 0.01, fa = view.dist * 20;
    return [fy / aspect, 0, 0, 0, 0, fy, 0, 0, 0, 0, (fa + n) / (n - fa), -1,
      0, 0, (2 * fa * n) / (n - fa), 0];
  }
  function mul(a, b) {
    var o = new Array(16);
    for (var c = 0; c < 4; c++)
      for (var r = 0; r < 4; r++) {
        var v = 0;
        for (var k = 0; k < 4; k++) v += a[k * 4 + r] * b[c * 4 + k];
        o[c * 4 + r] = v;
      }
    return o;
  }

  // ---------- page state ----------
  var visible = {};
  var meshAlpha = DATA.mesh_alpha;
  var canvas = document.getElementById("vg-canvas");
  var overlay = document.getElementById("vg-overlay");
  var wrap = document.getElementById("vg-wrap");
  var mode = /renderer=2d/.test(location.hash) ? "2d" : "webgl";
  var renderer = null;
  var fallbackNote = "";

  function size() {
    var dpr = window.devicePixelRatio || 1;
    var w = Math.max(1, wrap.clientWidth), h = Math.max(1, wrap.clientHeight);
    [canvas, overlay].forEach(function (c) {
      c.width = Math.round(w * dpr);
      c.height = Math.round(h * dpr);
      c.style.width = w + "px";
      c.style.height = h + "px";
    });
    var r = canvas.getBoundingClientRect();
    document.body.setAttribute("data-canvas-rect",
      [Math.round(r.left), Math.round(r.top), Math.round(r.width), Math.round(r.height)].join(","));
  }

  // ---------- WebGL renderer ----------
  function makeWebGL() {
    var gl = canvas.getContext("webgl", { antialias: true, preserveDrawingBuffer: true }) ||
      canvas.getContext("experimental-webgl", { preserveDrawingBuffer: true });
    if (!gl) return null;
    function shader(type, src) {
      var s = gl.createShader(type);
      gl.shaderSource(s, src);
      gl.compileShader(s);
      if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
      return s;
    }
    function program(vs, fs) {
      var p = gl.createProgram();
      gl.attachShader(p, shader(gl.VERTEX_SHADER, vs));
      gl.attachShader(p, shader(gl.FRAGMENT_SHADER, fs));
      gl.linkProgram(p);
      if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(p));
      return p;
    }
    var lit = program(
      "attribute vec3 a_pos; attribute vec3 a_nrm; uniform mat4 u_mvp; varying vec3 v_nrm;" +
      "void main(){ v_nrm = a_nrm; gl_Position = u_mvp * vec4(a_pos, 1.0); }",
      "precision mediump float; uniform vec4 u_color; uniform vec3 u_light; varying vec3 v_nrm;" +
      "void main(){ float d = abs(dot(normalize(v_nrm), u_light));" +
      " gl_FragColor = vec4(u_color.rgb * (0.35 + 0.65 * d), u_color.a); }");
    var flat = program(
      "attribute vec3 a_pos; attribute vec3 a_col; uniform mat4 u_mvp; uniform float u_size;" +
      "varying vec3 v_col; void main(){ v_col = a_col; gl_PointSize = u_size;" +
      " gl_Position = u_mvp * vec4(a_pos, 1.0); }",
      "precision mediump float; varying vec3 v_col; uniform float u_round;" +
      "void main(){ if (u_round > 0.5) { vec2 q = gl_PointCoord - vec2(0.5);" +
      " if (dot(q, q) > 0.25) discard; } gl_FragColor = vec4(v_col, 1.0); }");
    var loc = {
      lit: { pos: gl.getAttribLocation(lit, "a_pos"), nrm: gl.getAttribLocation(lit, "a_nrm"),
        mvp: gl.getUniformLocation(lit, "u_mvp"), color: gl.getUniformLocation(lit, "u_color"),
        light: gl.getUniformLocation(lit, "u_light") },
      flat: { pos: gl.getAttribLocation(flat, "a_pos"), col: gl.getAttribLocation(flat, "a_col"),
        mvp: gl.getUniformLocation(flat, "u_mvp"), size: gl.getUniformLocation(flat, "u_size"),
        round: gl.getUniformLocation(flat, "u_round") },
    };
    function buffer(data) {
      var b = gl.createBuffer();
      gl.bindBuffer(gl.ARRAY_BUFFER, b);
      gl.bufferData(gl.ARRAY_BUFFER, data, gl.STATIC_DRAW);
      return b;
    }
    layers.forEach(function (L) {
      L.gl = { pos: buffer(L.positions) };
      if (L.normals) L.gl.nrm = buffer(L.normals);
      if (L.colors) L.gl.col = buffer(L.colors);
    });
    gl.enable(gl.DEPTH_TEST);
    gl.clearColor(1, 1, 1, 1);
    var dpr = window.devicePixelRatio || 1;

    function draw(mvp, light) {
      gl.viewport(0, 0, canvas.width, canvas.height);
      gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
      var opaque = layers.filter(function (L) { return visible[L.group] && !isTransparent(L); });
      var clear = layers.filter(function (L) { return visible[L.group] && isTransparent(L); });
      gl.disable(gl.BLEND);
      gl.depthMask(true);
      opaque.forEach(function (L) { drawLayer(L, mvp, light, 1); });
      gl.enable(gl.BLEND);
      gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA);
      gl.depthMask(false);
      clear.forEach(function (L) { drawLayer(L, mvp, light, meshAlpha); });
      gl.depthMask(true);
    }
    function drawLayer(L, mvp, light, alpha) {
      if (L.kind === "tris") {
        gl.useProgram(lit);
        gl.uniformMatrix4fv(loc.lit.mvp, false, mvp);
        gl.uniform3fv(loc.lit.light, light);
        var c = L.color;
        gl.uniform4f(loc.lit.color, c[0], c[1], c[2], L.group === "mesh" ? alpha : c[3]);
        gl.bindBuffer(gl.ARRAY_BUFFER, L.gl.pos);
        gl.enableVertexAttribArray(loc.lit.pos);
        gl.vertexAttribPointer(loc.lit.pos, 3, gl.FLOAT, false, 0, 0);
        gl.bindBuffer(gl.ARRAY_BUFFER, L.gl.nrm);
        gl.enableVertexAttribArray(loc.lit.nrm);
        gl.vertexAttribPointer(loc.lit.nrm, 3, gl.FLOAT, false, 0, 0);
        // push surfaces back a little so cloud points lying on them are not hidden
        gl.enable(gl.POLYGON_OFFSET_FILL);
        gl.polygonOffset(1, 1);
        gl.drawArrays(gl.TRIANGLES, 0, L.count);
        gl.disable(gl.POLYGON_OFFSET_FILL);
        gl.disableVertexAttribArray(loc.lit.nrm);
        return;
      }
      gl.useProgram(flat);
      gl.uniformMatrix4fv(loc.flat.mvp, false, mvp);
      gl.uniform1f(loc.flat.size, L.size * dpr);
      gl.uniform1f(loc.flat.round, L.kind === "points" && L.size > 4 ? 1 : 0);
      gl.bindBuffer(gl.ARRAY_BUFFER, L.gl.pos);
      gl.enableVertexAttribArray(loc.flat.pos);
      gl.vertexAttribPointer(loc.flat.pos, 3, gl.FLOAT, false, 0, 0);
      if (L.gl.col) {
        gl.bindBuffer(gl.ARRAY_BUFFER, L.gl.col);
        gl.enableVertexAttribArray(loc.flat.col);
        gl.vertexAttribPointer(loc.flat.col, 3, gl.UNSIGNED_BYTE, true, 0, 0);
      } else {
        gl.disableVertexAttribArray(loc.flat.col);
        gl.vertexAttrib3f(loc.flat.col, L.color[0], L.color[1], L.color[2]);
      }
      gl.drawArrays(L.kind === "points" ? gl.POINTS : gl.LINES, 0, L.count);
      gl.disableVertexAttribArray(loc.flat.col);
    }
    return { name: "webgl", draw: draw };
  }

  function isTransparent(L) { return L.kind === "tris" && L.group === "mesh" && meshAlpha < 0.999; }

  // ---------- canvas-2D renderer (painter's algorithm) ----------
  function make2D() {
    var ctx = canvas.getContext("2d");
    if (!ctx) return null;
    var dpr = window.devicePixelRatio || 1;
    function rgb(c, k) {
      return "rgb(" + Math.round(255 * Math.min(1, c[0] * k)) + "," +
        Math.round(255 * Math.min(1, c[1] * k)) + "," + Math.round(255 * Math.min(1, c[2] * k)) + ")";
    }
    function colorOf(L, i) {
      if (!L.colors) return rgb(L.color, 1);
      return "rgb(" + L.colors[3 * i] + "," + L.colors[3 * i + 1] + "," + L.colors[3 * i + 2] + ")";
    }
    function draw(mvp, light) {
      var W = canvas.width, H = canvas.height;
      ctx.setTransform(1, 0, 0, 1, 0, 0);
      ctx.globalAlpha = 1;
      ctx.fillStyle = "#ffffff";
      ctx.fillRect(0, 0, W, H);
      var items = [];  // [depth, kind, layer, index, sx..., sy...]
      layers.forEach(function (L) {
        if (!visible[L.group]) return;
        var P = L.positions, n = L.count;
        var sx = new Float32Array(n), sy = new Float32Array(n), sw = new Float32Array(n);
        for (var i = 0; i < n; i++) {
          var x = P[3 * i], y = P[3 * i + 1], z = P[3 * i + 2];
          var w = mvp[3] * x + mvp[7] * y + mvp[11] * z + mvp[15];
          sw[i] = w;
          if (w <= 1e-6) continue;
          sx[i] = ((mvp[0] * x + mvp[4] * y + mvp[8] * z + mvp[12]) / w + 1) * 0.5 * W;
          sy[i] = (1 - (mvp[1] * x + mvp[5] * y + mvp[9] * z + mvp[13]) / w) * 0.5 * H;
        }
        var step = L.kind === "tris" ? 3 : L.kind === "lines" ? 2 : 1;
        for (var j = 0; j + step <= n; j += step) {
          var depth = 0, ok = true;
          for (var k = 0; k < step; k++) {
            if (sw[j + k] <= 1e-6) ok = false;
            depth += sw[j + k];
          }
          if (ok) items.push({ d: depth / step, L: L, j: j, sx: sx, sy: sy });
        }
      });
      items.sort(function (a, b) { return b.d - a.d; });
      ctx.lineWidth = dpr;
      items.forEach(function (it) {
        var L = it.L, j = it.j, sx = it.sx, sy = it.sy;
        if (L.kind === "tris") {
          var N = L.normals;
          var lam = Math.abs(N[3 * j] * light[0] + N[3 * j + 1] * light[1] + N[3 * j + 2] * light[2]);
          ctx.globalAlpha = L.group === "mesh" ? meshAlpha : L.color[3];
          ctx.fillStyle = rgb(L.color, 0.35 + 0.65 * lam);
          ctx.beginPath();
          ctx.moveTo(sx[j], sy[j]);
          ctx.lineTo(sx[j + 1], sy[j + 1]);
          ctx.lineTo(sx[j + 2], sy[j + 2]);
          ctx.closePath();
          ctx.fill();
          ctx.globalAlpha = 1;
        } else if (L.kind === "lines") {
          ctx.strokeStyle = colorOf(L, j);
          ctx.beginPath();
          ctx.moveTo(sx[j], sy[j]);
          ctx.lineTo(sx[j + 1], sy[j + 1]);
          ctx.stroke();
        } else {
          var r = L.size * dpr;
          ctx.fillStyle = colorOf(L, j);
          if (r > 4) {
            ctx.beginPath();
            ctx.arc(sx[j], sy[j], r / 2, 0, 2 * Math.PI);
            ctx.fill();
          } else {
            ctx.fillRect(sx[j] - r / 2, sy[j] - r / 2, r, r);
          }
        }
      });
    }
    return { name: "2d", draw: draw };
  }

  // ---------- labels on the overlay ----------
  function drawLabels(mvp) {
    var ctx = overlay.getContext("2d");
    var W = overlay.width, H = overlay.height, dpr = window.devicePixelRatio || 1;
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.clearRect(0, 0, W, H);
    ctx.font = Math.round(11 * dpr) + "px sans-serif";
    ctx.textBaseline = "bottom";
    DATA.labels.forEach(function (lab) {
      if (!visible[lab.group]) return;
      var x = lab.pos[0], y = lab.pos[1], z = lab.pos[2];
      var w = mvp[3] * x + mvp[7] * y + mvp[11] * z + mvp[15];
      if (w <= 1e-6) return;
      var px = ((mvp[0] * x + mvp[4] * y + mvp[8] * z + mvp[12]) / w + 1) * 0.5 * W;
      var py = (1 - (mvp[1] * x + mvp[5] * y + mvp[9] * z + mvp[13]) / w) * 0.5 * H;
      ctx.fillStyle = "rgba(255,255,255,0.75)";
      var tw = ctx.measureText(lab.text).width;
      ctx.fillRect(px + 3 * dpr, py - 13 * dpr, tw + 4 * dpr, 13 * dpr);
      ctx.fillStyle = lab.color || "#222";
      ctx.fillText(lab.text, px + 5 * dpr, py);
    });
  }

  // ---------- drawing ----------
  var pending = false;
  function render() {
    pending = false;
    var aspect = canvas.width / Math.max(1, canvas.height);
    var mvp = mul(projMatrix(aspect), viewMatrix());
    var light = norm(sub(eye(), view.target));
    renderer.draw(mvp, light);
    drawLabels(mvp);
  }
  function requestRender() {
    if (!pending) {
      pending = true;
      window.requestAnimationFrame(render);
    }
  }

  function start() {
    size();
    if (mode === "webgl") {
      var why = "no WebGL context";
      try {
        renderer = makeWebGL();
      } catch (err) {
        why = err && err.message ? err.message : String(err);
        renderer = null;
      }
      if (!renderer) {
        // a canvas that tried WebGL cannot give a 2D context: swap in a fresh one
        var fresh = canvas.cloneNode(false);
        canvas.parentNode.replaceChild(fresh, canvas);
        canvas = fresh;
        size();
        mode = "2d";
        fallbackNote = " (WebGL unavailable: " + why + ")";
      }
    }
    if (!renderer) renderer = make2D();
    if (!renderer) throw new Error("neither WebGL nor canvas 2D is available");
    document.getElementById("vg-renderer").textContent =
      (renderer.name === "webgl" ? "WebGL" : "canvas 2D (painter's sort)") + fallbackNote;

    document.querySelectorAll("input[data-group]").forEach(function (box) {
      visible[box.getAttribute("data-group")] = box.checked;
      box.addEventListener("change", function () {
        visible[box.getAttribute("data-group")] = box.checked;
        requestRender();
      });
    });
    var alpha = document.getElementById("vg-alpha");
    alpha.value = String(meshAlpha);
    alpha.addEventListener("input", function () {
      meshAlpha = parseFloat(alpha.value);
      requestRender();
    });
    document.querySelectorAll("button[data-frame]").forEach(function (b) {
      b.addEventListener("click", function () {
        frame(b.getAttribute("data-frame"));
        requestRender();
      });
    });

    // orbit: drag; pan: right drag or shift drag; zoom: wheel; reset: double click
    var drag = null;
    overlay.addEventListener("contextmenu", function (ev) { ev.preventDefault(); });
    overlay.addEventListener("pointerdown", function (ev) {
      drag = { x: ev.clientX, y: ev.clientY, pan: ev.button === 2 || ev.shiftKey };
      try {
        overlay.setPointerCapture(ev.pointerId);
      } catch (err) {
        // synthetic events (the self-test) have no active pointer to capture
      }
    });
    overlay.addEventListener("pointermove", function (ev) {
      if (!drag) return;
      var dx = ev.clientX - drag.x, dy = ev.clientY - drag.y;
      drag.x = ev.clientX;
      drag.y = ev.clientY;
      if (drag.pan) {
        var f = norm(sub(view.target, eye()));
        var s = norm(cross(f, [0, 0, 1]));
        var u = cross(s, f);
        var k = (view.dist * 0.83) / Math.max(1, wrap.clientHeight);
        for (var i = 0; i < 3; i++) view.target[i] += (-dx * s[i] + dy * u[i]) * k;
      } else {
        view.az -= dx * 0.008;
        view.el = Math.max(-1.55, Math.min(1.55, view.el + dy * 0.008));
      }
      requestRender();
    });
    overlay.addEventListener("pointerup", function () { drag = null; });
    overlay.addEventListener("wheel", function (ev) {
      ev.preventDefault();
      view.dist *= Math.exp(ev.deltaY * 0.0012);
      requestRender();
    }, { passive: false });
    overlay.addEventListener("dblclick", function () {
      // the URL hash may ask for a framing and a renderer: page.html#framing=object&renderer=2d
  var hashFraming = /framing=(object|all)/.exec(location.hash);
  var initialFraming = hashFraming ? hashFraming[1] : DATA.initial_view.framing;
  frame(initialFraming);
      requestRender();
    });
    window.addEventListener("resize", function () {
      size();
      requestRender();
    });

    render();  // first frame synchronously, so a headless screenshot has it
    var status = "viewgrasp:ok:" + mode;
    if (/selftest/.test(location.hash)) status += ":" + selfTest();
    if (document.title.indexOf("viewgrasp:error") !== 0) document.title = status;
  }

  // #selftest: drag, right-drag and wheel through the real event handlers, then check the view
  function selfTest() {
    var r = overlay.getBoundingClientRect();
    var x = r.left + r.width / 2, y = r.top + r.height / 2;
    function pointer(type, dx, button) {
      overlay.dispatchEvent(new PointerEvent(type, { clientX: x + dx, clientY: y + dx / 2,
        button: button, pointerId: 1, bubbles: true }));
    }
    var before = { az: view.az, el: view.el, dist: view.dist, target: view.target.slice() };
    pointer("pointerdown", 0, 0);
    pointer("pointermove", 60, 0);
    pointer("pointerup", 60, 0);
    var orbited = view.az !== before.az && view.el !== before.el;
    pointer("pointerdown", 0, 2);
    pointer("pointermove", 40, 2);
    pointer("pointerup", 40, 2);
    var panned = view.target[0] !== before.target[0] || view.target[1] !== before.target[1];
    overlay.dispatchEvent(new WheelEvent("wheel", { deltaY: 300, bubbles: true, cancelable: true }));
    var zoomed = view.dist > before.dist;
    render();
    if (!(orbited && panned && zoomed)) {
      throw new Error("self-test: orbit " + orbited + ", pan " + panned + ", zoom " + zoomed);
    }
    return "interaction";
  }

  try {
    start();
  } catch (err) {
    fail(err && err.message ? err.message : String(err));
  }
})();
