// mmbvel live view: the run's event stream drawn on canvases. No libraries, nothing fetched but this server's.
"use strict";
(function () {
  const F = { t: 0, u: 1, v: 2, su: 3, sv: 4, valid: 5, slip: 6, dist: 7, q: 8, x: 9, y: 10, heading: 11, reason: 12 };
  const COLOURS = { u: "#1f6fd1", v: "#d9730d", slip: "#2a9d5c", bad: "#c62f2f", ridge1: "#2ee62e", ridge2: "#00c8ff" };
  const MAX_PATH = 20000;
  const token = new URLSearchParams(location.search).get("token");
  const query = token ? "?token=" + encodeURIComponent(token) : "";
  const S = { recent: [], path: [], last: null, counts: null, status: null, image: null, unit: "km/h",
              choice: "60", keep: 61, pending: false, pictures: true, frameImg: null, spectrumImg: null };
  const $ = (id) => document.getElementById(id);

  function fmt(x, digits) { return x === null || x === undefined || !isFinite(x) ? "\u2013" : x.toFixed(digits); }

  function slipSigma(r) {
    // the slip angle atan2(v, u): its sigma from those of u and v (in degrees)
    const u = r[F.u], v = r[F.v], su = r[F.su], sv = r[F.sv];
    if (u === null || v === null || su === null || sv === null) return null;
    const n = u * u + v * v;
    return n > 0 ? (180 / Math.PI) * Math.sqrt(v * v * su * su + u * u * sv * sv) / n : null;
  }

  // ------------------------------------------------------------------ the data
  function hello(snap) {
    S.recent = snap.recent || [];
    S.path = snap.path || [];
    S.last = snap.last;
    S.counts = snap.counts;
    if (snap.status) status(snap.status);
    numbers();
    schedule();
  }

  function rows(msg) {
    for (const r of msg.rows) {
      S.recent.push(r);
      if (r[F.x] !== null && r[F.y] !== null) S.path.push([r[F.t], r[F.x], r[F.y]]);
      S.last = r;
    }
    if (S.path.length > MAX_PATH) S.path = S.path.filter((_, i) => i % 2 === 0 || i === S.path.length - 1);
    const tEnd = S.last ? S.last[F.t] : 0;
    let drop = 0;
    while (drop < S.recent.length && S.recent[drop][F.t] < tEnd - S.keep) drop++;
    if (drop) S.recent.splice(0, drop);
    S.counts = msg.counts;
    numbers();
    schedule();
  }

  function status(st) {
    S.status = st;
    const info = st.info || {};
    S.unit = info.speed_unit || "km/h";
    for (const el of document.querySelectorAll(".unit")) el.textContent = S.unit;
    $("mode").textContent = info.mode === "view" ? "view" : "live";
    if (info.mode === "view" && S.keep !== Infinity) {  // a finished run: all of it, and the whole drive at first
      S.keep = Infinity; $("window").value = S.choice = "all"; schedule();
    }
    $("input").textContent = [info.input, info.method, info.vc ? "vc " + info.vc + " " + S.unit : ""].filter(Boolean).join(" \u00b7 ");
    const state = $("runstate");
    state.textContent = st.finished !== null ? "finished" : "running";
    state.className = "pill " + (st.finished !== null ? "finished" : "running");
    if (!S.frameImg) S.pictures = true;
    list($("lines"), st.lines || []);
    const warnings = (st.warnings || []).slice();
    if (st.more_warnings) warnings.push(st.more_warnings + " further warnings (see the terminal)");
    list($("warnings"), warnings);
    const summary = $("summary");
    summary.hidden = !st.finished;
    summary.textContent = st.finished || "";
  }

  function list(ul, items) {
    ul.replaceChildren(...items.map((text) => { const li = document.createElement("li"); li.textContent = text; return li; }));
  }

  function image(msg) {
    S.image = msg;
    const f = new Image(), s = new Image();
    let loaded = 0;
    const done = () => { if (++loaded === 2) { S.frameImg = f; S.spectrumImg = s; S.pictures = true; schedule(); } };
    f.onload = done; s.onload = done;
    f.src = msg.frame; s.src = msg.spectrum;
    $("frame-caption").textContent = "latest frame, t = " + fmt(msg.t, 2) + " s (" + msg.shape[1] + " x " + msg.shape[0] + " px)";
  }

  function numbers() {
    const r = S.last;
    if (!r) return;
    const valid = r[F.valid];
    $("u").textContent = fmt(r[F.u], 2);
    $("v").textContent = fmt(r[F.v], 2);
    $("sigma-u").textContent = fmt(r[F.su], 2);
    $("sigma-v").textContent = fmt(r[F.sv], 2);
    $("speed").textContent = valid ? fmt(Math.hypot(r[F.u], r[F.v]), 2) : "\u2013";
    $("slip").textContent = fmt(r[F.slip], 2);
    $("quality").textContent = fmt(r[F.q], 2);
    $("distance").textContent = fmt(r[F.dist], 1);
    const v = $("valid");
    v.textContent = valid ? "valid" : "not valid";
    v.className = valid ? "yes" : "no";
    const c = S.counts;
    if (c) {
      $("valid-share").textContent = c.valid + " of " + c.frames + " valid (" + fmt(c.frames ? 100 * c.valid / c.frames : 0, 1) + " %)";
      $("reason").textContent = c.last_invalid ? "t = " + fmt(c.last_invalid[0], 2) + " s: " + c.last_invalid[1] : "none";
    }
    $("clock").textContent = "t = " + fmt(r[F.t], 2) + " s";
  }

  // ------------------------------------------------------------------ drawing
  function schedule() {
    if (S.pending) return;
    S.pending = true;
    requestAnimationFrame(() => { S.pending = false; draw(); });
  }

  function draw() {
    plot($("plot-u"), "u", (r) => r[F.u], (r) => r[F.su], COLOURS.u, S.unit);
    plot($("plot-v"), "v", (r) => r[F.v], (r) => r[F.sv], COLOURS.v, S.unit);
    plot($("plot-slip"), "slip", (r) => r[F.slip], slipSigma, COLOURS.slip, "deg");
    drawPath($("path"));
    if (S.pictures) { S.pictures = false; drawPictures(); }  // only when there is a new picture (or a resize)
  }

  function context(canvas) {
    // the canvas's backing store at the display's resolution; drawing in CSS pixels
    const dpr = window.devicePixelRatio || 1, w = canvas.clientWidth, h = canvas.clientHeight;
    if (canvas.width !== Math.round(w * dpr) || canvas.height !== Math.round(h * dpr)) {
      canvas.width = Math.round(w * dpr); canvas.height = Math.round(h * dpr);
    }
    const ctx = canvas.getContext("2d");
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.clearRect(0, 0, w, h);
    return [ctx, w, h];
  }

  function niceStep(span, count) {
    const raw = span / Math.max(count, 1), p = Math.pow(10, Math.floor(Math.log10(raw)));
    for (const m of [1, 2, 5, 10]) if (m * p >= raw) return m * p;
    return 10 * p;
  }

  function plot(canvas, name, value, sigma, colour, unit) {
    const [ctx, w, h] = context(canvas);
    const L = 52, R = 18, T = 18, B = 20, pw = w - L - R, ph = h - T - B;
    // the window fills from the left until the drive is longer than it, then scrolls
    const tLast = S.last ? S.last[F.t] : 0, tFirst = S.recent.length ? S.recent[0][F.t] : tLast;
    const win = S.choice === "all" ? span() : +S.choice;
    const t0 = Math.max(tLast - win, tFirst), tEnd = t0 + win;
    const pts = S.recent.filter((r) => r[F.t] >= t0);
    let lo = Infinity, hi = -Infinity;
    for (const r of pts) {
      const y = value(r), s = sigma(r) || 0;
      if (r[F.valid] && y !== null) { lo = Math.min(lo, y - s); hi = Math.max(hi, y + s); }
    }
    if (!isFinite(lo)) { lo = -1; hi = 1; }
    const minSpan = unit === "deg" ? 1 : 0.5, mid = (lo + hi) / 2;
    if (hi - lo < minSpan) { lo = mid - minSpan / 2; hi = mid + minSpan / 2; }
    const pad = 0.08 * (hi - lo); lo -= pad; hi += pad;
    const X = (t) => L + (t - t0) / win * pw, Y = (y) => T + (hi - y) / (hi - lo) * ph;
    // grid and ticks
    ctx.font = "11px system-ui, sans-serif"; ctx.lineWidth = 1; ctx.strokeStyle = "#e6e9ef"; ctx.fillStyle = "#667085";
    const ys = niceStep(hi - lo, 5);
    ctx.textAlign = "right"; ctx.textBaseline = "middle";
    for (let y = Math.ceil(lo / ys) * ys; y <= hi; y += ys) {
      ctx.beginPath(); ctx.moveTo(L, Y(y)); ctx.lineTo(L + pw, Y(y)); ctx.stroke();
      ctx.fillText(+y.toFixed(6) + "", L - 5, Y(y));
    }
    const xs = niceStep(win, 6);
    ctx.textAlign = "center"; ctx.textBaseline = "top";
    for (let t = Math.ceil(t0 / xs) * xs; t <= tEnd; t += xs) {
      ctx.beginPath(); ctx.moveTo(X(t), T); ctx.lineTo(X(t), T + ph); ctx.stroke();
      ctx.fillText(t.toFixed(0) + " s", X(t), T + ph + 4);
    }
    ctx.strokeStyle = "#b8c0cc"; ctx.strokeRect(L, T, pw, ph);
    // the valid runs: a band of +-1 sigma and the line; a break at an invalid row or a gap in time
    const runs = [];
    let run = [];
    for (let i = 0; i < pts.length; i++) {
      const r = pts[i], ok = r[F.valid] && value(r) !== null;
      const gap = i > 0 && r[F.t] - pts[i - 1][F.t] > 0.5;
      if (!ok || gap) { if (run.length) runs.push(run); run = []; }
      if (ok) run.push(r);
    }
    if (run.length) runs.push(run);
    ctx.save();
    ctx.beginPath(); ctx.rect(L, T, pw, ph); ctx.clip();
    ctx.globalAlpha = 0.2; ctx.fillStyle = colour;
    for (const rn of runs) {
      ctx.beginPath();
      rn.forEach((r, i) => { const p = [X(r[F.t]), Y(value(r) + (sigma(r) || 0))]; i ? ctx.lineTo(...p) : ctx.moveTo(...p); });
      for (let i = rn.length - 1; i >= 0; i--) ctx.lineTo(X(rn[i][F.t]), Y(value(rn[i]) - (sigma(rn[i]) || 0)));
      ctx.closePath(); ctx.fill();
    }
    ctx.globalAlpha = 1; ctx.strokeStyle = colour; ctx.lineWidth = 1.6;
    for (const rn of runs) {
      ctx.beginPath();
      rn.forEach((r, i) => { const p = [X(r[F.t]), Y(value(r))]; i ? ctx.lineTo(...p) : ctx.moveTo(...p); });
      if (rn.length === 1) ctx.arc(X(rn[0][F.t]), Y(value(rn[0])), 1.5, 0, 2 * Math.PI);
      ctx.stroke();
    }
    // the invalid frames: red ticks along the bottom
    ctx.strokeStyle = COLOURS.bad; ctx.lineWidth = 1;
    for (const r of pts) if (!r[F.valid]) { ctx.beginPath(); ctx.moveTo(X(r[F.t]), T + ph); ctx.lineTo(X(r[F.t]), T + ph - 6); ctx.stroke(); }
    ctx.restore();
    ctx.fillStyle = "#1d2330"; ctx.textAlign = "left"; ctx.textBaseline = "top"; ctx.font = "600 12px system-ui, sans-serif";
    const last = S.last && S.last[F.valid] ? value(S.last) : null;
    ctx.fillText(name + " (" + unit + ")" + (last !== null ? "   " + fmt(last, 2) : ""), L + 4, 2);
  }

  function drawPath(canvas) {
    const [ctx, w, h] = context(canvas);
    const pts = S.path;
    ctx.font = "11px system-ui, sans-serif"; ctx.fillStyle = "#667085";
    if (!pts.length) { ctx.fillText("no path yet", 10, 20); return; }
    let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
    for (const p of pts) { x0 = Math.min(x0, p[1]); x1 = Math.max(x1, p[1]); y0 = Math.min(y0, p[2]); y1 = Math.max(y1, p[2]); }
    const span = Math.max(x1 - x0, y1 - y0, 1), pad = 16;
    const k = Math.min((w - 2 * pad) / Math.max(x1 - x0, span * 0.05, 1e-9), (h - 2 * pad) / Math.max(y1 - y0, span * 0.05, 1e-9));
    const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
    const X = (x) => w / 2 + (x - cx) * k, Y = (y) => h / 2 - (y - cy) * k;  // y (left) up
    const step = niceStep(Math.max(w, h) / k, 6);
    ctx.strokeStyle = "#eef0f4"; ctx.lineWidth = 1;
    for (let gx = Math.floor((cx - w / 2 / k) / step) * step; X(gx) <= w; gx += step) { ctx.beginPath(); ctx.moveTo(X(gx), 0); ctx.lineTo(X(gx), h); ctx.stroke(); }
    for (let gy = Math.floor((cy - h / 2 / k) / step) * step; Y(gy) >= 0; gy += step) { ctx.beginPath(); ctx.moveTo(0, Y(gy)); ctx.lineTo(w, Y(gy)); ctx.stroke(); }
    ctx.fillText("grid " + +step.toPrecision(3) + " m", 6, h - 6);
    ctx.strokeStyle = "#3b4a66"; ctx.lineWidth = 2; ctx.beginPath();
    pts.forEach((p, i) => (i ? ctx.lineTo(X(p[1]), Y(p[2])) : ctx.moveTo(X(p[1]), Y(p[2]))));
    ctx.stroke();
    ctx.fillStyle = COLOURS.slip; ctx.beginPath(); ctx.arc(X(pts[0][1]), Y(pts[0][2]), 4, 0, 2 * Math.PI); ctx.fill();
    const end = pts[pts.length - 1], hd = S.last && S.last[F.heading] !== null ? S.last[F.heading] : 0;
    ctx.save(); ctx.translate(X(end[1]), Y(end[2])); ctx.rotate(-hd);
    ctx.fillStyle = COLOURS.bad; ctx.beginPath(); ctx.moveTo(9, 0); ctx.lineTo(-5, 5); ctx.lineTo(-5, -5); ctx.closePath(); ctx.fill();
    ctx.restore();
    $("path-caption").textContent = "dead-reckoned path: " + fmt(S.last ? S.last[F.dist] : 0, 1) + " m; at x = " + fmt(end[1], 1) + " m, y = " + fmt(end[2], 1) + " m (x forward at the start, y left)";
  }

  function drawPictures() {
    const fc = $("frame"), sc = $("spectrum");
    if (!S.frameImg) {
      for (const c of [fc, sc]) {
        const [ctx] = context(c);
        ctx.fillStyle = "#aab"; ctx.font = "12px system-ui, sans-serif";
        ctx.fillText(S.status && S.status.info && S.status.info.mode === "view" ? "no frames in a finished run's folder" : "no frame yet", 10, 20);
      }
      return;
    }
    fc.style.aspectRatio = S.frameImg.width + " / " + S.frameImg.height;
    let [ctx, w, h] = context(fc);
    ctx.drawImage(S.frameImg, 0, 0, w, h);
    [ctx, w, h] = context(sc);
    ctx.drawImage(S.spectrumImg, 0, 0, w, h);
    // omega_y = gamma omega_x through the centre, both axes -1/2 to 1/2 cycles/px, omega_y down
    const m = S.image, lines = [[m.gamma1, COLOURS.ridge1, "\u03b31"], [m.gamma2, COLOURS.ridge2, "\u03b32"]];
    ctx.lineWidth = 1.6; ctx.font = "12px system-ui, sans-serif";
    let row = 0;
    for (const [g, colour, label] of lines) {
      if (g === null || g === undefined) continue;
      const th = isFinite(g) ? Math.atan(g) : Math.sign(g) * Math.PI / 2, dx = 0.75 * Math.cos(th), dy = 0.75 * Math.sin(th);
      ctx.strokeStyle = colour; ctx.globalAlpha = 0.85;
      ctx.beginPath(); ctx.moveTo((0.5 - dx) * w, (0.5 - dy) * h); ctx.lineTo((0.5 + dx) * w, (0.5 + dy) * h); ctx.stroke();
      ctx.globalAlpha = 1; ctx.fillStyle = "rgba(0,0,0,0.55)"; ctx.fillRect(4, 4 + 17 * row, 98, 16);
      ctx.fillStyle = colour; ctx.fillText(label + " = " + fmt(g, 3), 8, 16 + 17 * row);
      row++;
    }
    if (m.gamma1 === null) {
      ctx.fillStyle = "rgba(255,255,255,0.85)"; ctx.fillRect(w / 2 - 50, h / 2 - 11, 100, 22);
      ctx.fillStyle = "#1d2330"; ctx.textAlign = "center"; ctx.fillText("not valid", w / 2, h / 2 + 4); ctx.textAlign = "left";
    }
  }

  // ------------------------------------------------------------------ the stream
  function connect() {
    const es = new EventSource("api/events" + query);
    const on = (name, fn) => es.addEventListener(name, (e) => fn(JSON.parse(e.data)));
    on("hello", hello); on("rows", rows); on("status", status); on("image", image);
    es.onopen = () => { if (S.status) status(S.status); };
    es.onerror = () => { const st = $("runstate"); st.textContent = "connection lost, retrying"; st.className = "pill lost"; };
  }

  function span() {
    return S.recent.length > 1 ? Math.max(S.recent[S.recent.length - 1][F.t] - S.recent[0][F.t], 1) : 60;
  }
  $("window").addEventListener("change", (e) => { S.choice = e.target.value; schedule(); });
  window.addEventListener("resize", () => { S.pictures = true; schedule(); });
  connect();
})();
