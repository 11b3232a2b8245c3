// The operator's view of a Phoenix run (view/server.py sends the data).
// Read-only: the page sends nothing to the server; it draws what it is sent.
// Tank frame as in the paper's Figure 8: X up, Y to the right, the cylinder
// at the origin; a heading psi points (cos psi, sin psi) in (X, Y).
"use strict";
(function () {
  const PINGS_SHOWN = 300;     // sonar returns drawn (the newest)
  const VOLT_WINDOW_S = 60;    // simulated s of thruster voltages plotted
  const V_MAX = 24;            // V, full scale of the voltage plots
  const LIVE_LAG_S = 0.15;     // wall s the live picture runs behind the newest tick
  const TRAIL_STEP_S = 0.5;    // simulated s between drawn points of the tracks
  const BEAM_AGE_S = 1.0;      // a return older than this is not the head's current beam
  const MARGIN_PX = 24;
  const REC_FRAMES = 5000;     // frame intervals and time steps kept in window.phoenixView

  const $ = (id) => document.getElementById(id);
  const tank = $("tank"), g = tank.getContext("2d");
  const volts = $("volts"), gv = volts.getContext("2d");

  let hello = null, C = {}, P = {}, F = {}, PL = {};
  let ticks = [], pings = [], fixes = [], plans = [];
  let phaseTh = {};            // each phase's eq 27 completion (the mission's own), by phase name
  let segs = [];               // [first tick index, phase] of each run of ticks in one phase
  let rtf = null, ended = false, closed = false;
  let tDisp = null, lastNow = null, playing = false;
  // what the page has shown, for the browser tests and for anyone curious
  // plansDrawn/stepsDrawn: frames with a planned path / a set-point step drawn; planPoints: most
  // points of a path drawn; spOffPath: farthest the set-point was from the path drawn (m);
  // thresholds: the eq 27 thresholds shown, by phase ([x m, y m, psi rad, "mission" or "defaults"])
  // ended: the server sent the run's end (its last batch: every tick it took is in `ticks`)
  const rec = { phases: [], markerMoves: 0, marker: null, frames: 0, ticks: 0, mode: null, ended: false,
                plansDrawn: 0, stepsDrawn: 0, planPoints: 0, spOffPath: 0, thresholds: {},
                drawnFrames: 0, maxGapMs: 0, maxStepS: 0, gapsMs: [], stepsS: [] };
  // drawnFrames, maxGapMs, maxStepS: frames drawn with data, the longest wall time between two
  // of them (ms) and the largest step of the shown simulated time from one to the next (s);
  // gapsMs, stepsS: the first REC_FRAMES of each
  window.phoenixView = rec;

  function connect() {
    const ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws");
    ws.onopen = () => { $("status").textContent = "connected"; };
    ws.onmessage = (ev) => take(JSON.parse(ev.data));
    ws.onclose = () => {
      closed = true;
      $("status").textContent = hello && hello.mode === "live"
        ? "run over (the view server stopped)" : "disconnected";
    };
  }

  function take(m) {
    if (m.kind === "hello") {
      hello = m; rec.mode = m.mode;
      m.tick_columns.forEach((k, i) => { C[k] = i; });
      m.ping_columns.forEach((k, i) => { P[k] = i; });
      m.fix_columns.forEach((k, i) => { F[k] = i; });
      m.plan_columns.forEach((k, i) => { PL[k] = i; });
      $("source").textContent = (m.mode === "replay" ? "replay of " : "live: ") + m.source;
      $("replay").hidden = m.mode !== "replay";
      $("window").textContent = VOLT_WINDOW_S;
      if (m.mode === "replay") $("status").textContent = "replay";
    } else if (m.kind === "reset") {
      ticks = []; pings = []; fixes = []; plans = []; phaseTh = {}; segs = []; tDisp = null;
    } else if (m.kind === "data") {
      for (const r of m.ticks) {
        if (!segs.length || segs[segs.length - 1][1] !== r[C.phase]) segs.push([ticks.length, r[C.phase]]);
        ticks.push(r);
      }
      for (const r of m.pings) pings.push(r);
      for (const r of m.fixes) fixes.push(r);
      for (const r of m.plans) plans.push(r);
      if (m.thresholds) phaseTh = m.thresholds;
      rec.plans = plans.length;
      rtf = m.rtf; ended = m.ended; rec.ended = ended;
      rec.ticks = ticks.length;
      if (hello && hello.mode === "replay" && ticks.length) {
        $("slider").max = ticks[ticks.length - 1][C.t];
        if (tDisp === null) tDisp = ticks[0][C.t];
      }
    }
  }

  // index of the last row of `rows` whose column `col` is <= t (-1: none)
  function upTo(rows, col, t) {
    let lo = 0, hi = rows.length;
    while (lo < hi) { const mid = (lo + hi) >> 1; if (rows[mid][col] <= t + 1e-9) lo = mid + 1; else hi = mid; }
    return lo - 1;
  }

  function lerpAngle(a, b, f) {
    let d = b - a;
    while (d > Math.PI) d -= 2 * Math.PI;
    while (d < -Math.PI) d += 2 * Math.PI;
    return a + d * f;
  }

  function frame(now) {
    const dt = lastNow === null ? 0 : Math.min(0.5, (now - lastNow) / 1000);
    const tPrevFrame = tDisp;
    if (lastNow !== null && tPrevFrame !== null && ticks.length) {
      rec.maxGapMs = Math.max(rec.maxGapMs, now - lastNow);
      rec.drawnFrames += 1;
      if (rec.gapsMs.length < REC_FRAMES) rec.gapsMs.push(Math.round(now - lastNow));
    }
    lastNow = now;
    if (hello && ticks.length) {
      const t0 = ticks[0][C.t], tEnd = ticks[ticks.length - 1][C.t];
      if (hello.mode === "live") {
        const r = rtf && rtf > 0 ? rtf : 1;
        const target = ended || closed ? tEnd : tEnd - r * LIVE_LAG_S;
        if (tDisp === null || target - tDisp > 4 * r * LIVE_LAG_S + 1 || target < tDisp - 1) tDisp = Math.max(t0, target);
        else if (target > tDisp) tDisp += (target - tDisp) * Math.min(1, dt / LIVE_LAG_S);
      } else {
        if (playing) {
          tDisp += dt * Number($("speed").value);
          if (tDisp >= tEnd) { tDisp = tEnd; setPlaying(false); }
        }
        $("slider").value = tDisp;
      }
      tDisp = Math.min(Math.max(tDisp, t0), tEnd);
      rec.shownT = tDisp; rec.lastT = tEnd;   // the picture's time and the newest tick's, sim s
      if (tPrevFrame !== null && tDisp > tPrevFrame) {
        rec.maxStepS = Math.max(rec.maxStepS, tDisp - tPrevFrame);
        if (rec.stepsS.length < REC_FRAMES) rec.stepsS.push(+(tDisp - tPrevFrame).toFixed(3));
      }
      draw(tDisp);
    } else {
      drawTank(null);
    }
    rec.frames += 1;
    requestAnimationFrame(frame);
  }

  function setPlaying(on) {
    playing = on;
    $("play").textContent = on ? "pause" : "play";
  }

  // -- geometry -----------------------------------------------------------
  let S = null;   // tank-to-screen transform
  function transform() {
    const w = hello.scene.walls, W = tank.width, H = tank.height;
    const k = Math.min((W - 2 * MARGIN_PX) / (w.y_max_m - w.y_min_m), (H - 2 * MARGIN_PX) / (w.x_max_m - w.x_min_m));
    S = {
      k,
      x: (Y) => MARGIN_PX + (Y - w.y_min_m) * k,               // screen x of tank Y
      y: (X) => H - MARGIN_PX - (X - w.x_min_m) * k,           // screen y of tank X
    };
  }
  // canvas angle of tank direction a (rad): screen vector (sin a, -cos a)
  const canvasAngle = (a) => a - Math.PI / 2;

  function drawTank(row) {
    g.clearRect(0, 0, tank.width, tank.height);
    if (!hello) return;
    if (!S) transform();
    const w = hello.scene.walls;
    g.lineWidth = 1;
    g.strokeStyle = "#e4e4e4";
    for (let X = Math.ceil(w.x_min_m); X <= w.x_max_m; X++) { g.beginPath(); g.moveTo(S.x(w.y_min_m), S.y(X)); g.lineTo(S.x(w.y_max_m), S.y(X)); g.stroke(); }
    for (let Y = Math.ceil(w.y_min_m); Y <= w.y_max_m; Y++) { g.beginPath(); g.moveTo(S.x(Y), S.y(w.x_min_m)); g.lineTo(S.x(Y), S.y(w.x_max_m)); g.stroke(); }
    g.strokeStyle = "#333"; g.lineWidth = 3;
    g.strokeRect(S.x(w.y_min_m), S.y(w.x_max_m), (w.y_max_m - w.y_min_m) * S.k, (w.x_max_m - w.x_min_m) * S.k);
    g.fillStyle = "#888";
    g.font = "11px sans-serif";
    g.fillText("X (m) up, Y (m) right; grid 1 m", S.x(w.y_min_m) + 4, S.y(w.x_min_m) - 4);
    // cylinder and keep-out
    g.fillStyle = "#999";
    g.beginPath(); g.arc(S.x(0), S.y(0), hello.scene.cylinder_radius_m * S.k, 0, 2 * Math.PI); g.fill();
    g.strokeStyle = "#c00"; g.lineWidth = 1; g.setLineDash([5, 4]);
    g.beginPath(); g.arc(S.x(0), S.y(0), hello.scene.keep_out_radius_m * S.k, 0, 2 * Math.PI); g.stroke();
    g.setLineDash([]);
  }

  function vehicle(X, Y, psi, fill, stroke) {
    const L = 0.5, B = 0.25;          // m: a symbol, not the hull
    const c = Math.cos(psi), s = Math.sin(psi);
    const pt = (xb, yb) => [S.x(Y + xb * s + yb * c), S.y(X + xb * c - yb * s)];
    const pts = [pt(L / 2, 0), pt(-L / 2, B / 2), pt(-L / 3, 0), pt(-L / 2, -B / 2)];
    g.beginPath(); g.moveTo(...pts[0]); for (const p of pts.slice(1)) g.lineTo(...p); g.closePath();
    if (fill) { g.fillStyle = fill; g.fill(); }
    g.strokeStyle = stroke; g.lineWidth = 2; g.stroke();
  }

  function draw(t) {
    const i = upTo(ticks, C.t, t);
    if (i < 0) { drawTank(null); return; }
    const a = ticks[i], b = ticks[Math.min(i + 1, ticks.length - 1)];
    const span = b[C.t] - a[C.t], f = span > 0 ? (t - a[C.t]) / span : 0;
    const lerp = (k) => a[C[k]] + (b[C[k]] - a[C[k]]) * f;
    const X = lerp("X"), Y = lerp("Y"), psi = lerpAngle(a[C.psi], b[C.psi], f);
    const Xh = lerp("X_hat"), Yh = lerp("Y_hat");
    drawTank(a);
    const sc = hello.scene;

    // tracks
    const dtTick = sc.dt_s || 0.1, step = Math.max(1, Math.round(TRAIL_STEP_S / dtTick));
    // the estimate means something from the first fix on (before it: 0, 0)
    const firstFix = fixes.length ? Math.max(0, upTo(ticks, C.t, fixes[0][F.t_applied]) + 1) : Infinity;
    const haveEst = i >= firstFix;
    for (const [kx, ky, col, j0] of [["X", "Y", "rgba(20,80,200,0.55)", 0], ["X_hat", "Y_hat", "rgba(200,100,0,0.35)", firstFix]]) {
      if (j0 > i) continue;
      g.strokeStyle = col; g.lineWidth = 1.2; g.beginPath();
      for (let j = j0; j <= i; j += step) { const r = ticks[j]; if (j === j0) g.moveTo(S.x(r[C[ky]]), S.y(r[C[kx]])); else g.lineTo(S.x(r[C[ky]]), S.y(r[C[kx]])); }
      g.lineTo(S.x(kx === "X" ? Y : Yh), S.y(kx === "X" ? X : Xh)); g.stroke();
    }

    // sonar head, its sector and the newest returns
    const hx = X + sc.sonar_x_m * Math.cos(psi) - sc.sonar_y_m * Math.sin(psi);
    const hy = Y + sc.sonar_x_m * Math.sin(psi) + sc.sonar_y_m * Math.cos(psi);
    const R = sc.sonar_max_range_m * S.k;
    if (a[C.head_center] !== null && a[C.head_width] !== null && a[C.head_width] > 0) {
      const c = psi + a[C.head_center], hw = a[C.head_width] / 2;
      g.fillStyle = "rgba(240,200,40,0.16)";
      g.beginPath(); g.moveTo(S.x(hy), S.y(hx)); g.arc(S.x(hy), S.y(hx), R, canvasAngle(c - hw), canvasAngle(c + hw)); g.closePath(); g.fill();
    }
    const j = upTo(pings, P.t, t);
    for (let k = Math.max(0, j - PINGS_SHOWN + 1); k <= j; k++) {
      const p = pings[k], age = (j - k) / PINGS_SHOWN;
      g.fillStyle = `rgba(30,150,50,${(1 - 0.8 * age).toFixed(2)})`;
      g.fillRect(S.x(p[P.y]) - 1.5, S.y(p[P.x]) - 1.5, 3, 3);
    }
    if (j >= 0 && t - pings[j][P.t] < BEAM_AGE_S) {
      g.strokeStyle = "rgba(30,150,50,0.8)"; g.lineWidth = 1;
      g.beginPath(); g.moveTo(S.x(hy), S.y(hx)); g.lineTo(S.x(pings[j][P.y]), S.y(pings[j][P.x])); g.stroke();
    }

    // fixes
    const nf = upTo(fixes, F.t_applied, t) + 1;
    g.strokeStyle = "#a0a"; g.lineWidth = 1.5;
    for (let k = 0; k < nf; k++) {
      const x = S.x(fixes[k][F.Y_v]), y = S.y(fixes[k][F.X_v]);
      g.beginPath(); g.moveTo(x - 4, y); g.lineTo(x + 4, y); g.moveTo(x, y - 4); g.lineTo(x, y + 4); g.stroke();
    }

    // set-point and the planned path it moves along (the guidance's plan of this
    // visit of the phase), or the step the set-point made (paper mode, or before a plan)
    const Xc = a[C.X_com], Yc = a[C.Y_com], pc = a[C.psi_com];
    const moving = a[C.mode] === "hold";      // a horizontal set-point in force
    let planText = "-";
    if (moving) {
      // the plan of this visit of the phase: the telemetry's phase (the execution level's)
      // follows the tactical level's a tick or so late, so a plan may come just before
      // the phase's first tick, but not before the previous phase began
      const si = upTo(segs, 0, i), seg = segs[si], p = plans[upTo(plans, PL.t, a[C.t])];
      const tPrev = si > 0 ? ticks[segs[si - 1][0]][C.t] : -Infinity;
      if (p && p[PL.t] > tPrev && p[PL.phase] === a[C.phase]) {
        drawPlan(p[PL.path_X], p[PL.path_Y], Xc, Yc);
        planText = `${p[PL.kind]}${p[PL.replan] ? " (again)" : ""}, ${p[PL.duration_s].toFixed(1)} s from t = ${p[PL.t].toFixed(1)} s`;
      } else {
        // from the estimate at the step (the truth when there was no estimate yet)
        const r0 = ticks[seg[0]], est = seg[0] >= firstFix;
        const X0 = r0[C[est ? "X_hat" : "X"]], Y0 = r0[C[est ? "Y_hat" : "Y"]];
        drawStep(X0, Y0, Xc, Yc);
        planText = `step at t = ${ticks[seg[0]][C.t].toFixed(1)} s (no planned path)`;
      }
      g.strokeStyle = "#c00"; g.lineWidth = 1.5;
      g.beginPath(); g.arc(S.x(Yc), S.y(Xc), 7, 0, 2 * Math.PI); g.stroke();
      g.beginPath(); g.moveTo(S.x(Yc), S.y(Xc)); g.lineTo(S.x(Yc + 0.35 * Math.sin(pc)), S.y(Xc + 0.35 * Math.cos(pc))); g.stroke();
    }

    // the vehicle: estimate (outline) under the truth (filled)
    if (haveEst) vehicle(Xh, Yh, psi, null, "#c60");
    vehicle(X, Y, psi, "rgba(20,80,200,0.85)", "#124");
    g.fillStyle = "#fc0"; g.beginPath(); g.arc(S.x(hy), S.y(hx), 3, 0, 2 * Math.PI); g.fill();

    // readouts
    const phase = a[C.phase] || "(before the start)";
    $("phase").textContent = phase;
    if (rec.phases[rec.phases.length - 1] !== phase) rec.phases.push(phase);
    if (!rec.marker || Math.hypot(rec.marker[0] - X, rec.marker[1] - Y) > 1e-4) {
      if (rec.marker) rec.markerMoves += 1;
      rec.marker = [X, Y];
    }
    $("mode").textContent = a[C.mode] || "-";
    $("time").textContent = `t = ${t.toFixed(1)} s` + (hello.mode === "replay" ? ` of ${ticks[ticks.length - 1][C.t].toFixed(1)} s` : "");
    $("rtf").textContent = hello.mode === "replay" ? `${$("speed").value}x (replay)` : (rtf ? rtf.toFixed(1) : "-");
    $("fixes").textContent = String(nf);
    $("plan").textContent = planText;
    $("dist").textContent = moving ? `${Math.hypot(Xc - X, Yc - Y).toFixed(2)} m (estimate ${Math.hypot(Xc - Xh, Yc - Yh).toFixed(2)} m)` : "-";
    drawSigma(nf, a[C.phase]);
    drawVolts(i, t);
  }

  // a planned path (points xs, ys, m): whole path light, the rest from the set-point (Xc, Yc) on dark
  function drawPlan(xs, ys, Xc, Yc) {
    let near = 0, dmin = Infinity;
    for (let q = 0; q < xs.length; q++) {
      const d = Math.hypot(xs[q] - Xc, ys[q] - Yc);
      if (d < dmin) { dmin = d; near = q; }
    }
    // distance of the set-point from the polyline (segments next to the nearest point)
    let off = dmin;
    for (const q of [near - 1, near]) {
      if (q < 0 || q + 1 >= xs.length) continue;
      const dx = xs[q + 1] - xs[q], dy = ys[q + 1] - ys[q], L2 = dx * dx + dy * dy;
      const u = L2 > 0 ? Math.min(1, Math.max(0, ((Xc - xs[q]) * dx + (Yc - ys[q]) * dy) / L2)) : 0;
      off = Math.min(off, Math.hypot(xs[q] + u * dx - Xc, ys[q] + u * dy - Yc));
    }
    rec.plansDrawn += 1; rec.planPoints = Math.max(rec.planPoints, xs.length); rec.spOffPath = Math.max(rec.spOffPath, off);
    const line = (q0, col, w) => {
      g.strokeStyle = col; g.lineWidth = w; g.beginPath();
      g.moveTo(S.x(ys[q0]), S.y(xs[q0]));
      for (let q = q0 + 1; q < xs.length; q++) g.lineTo(S.x(ys[q]), S.y(xs[q]));
      g.stroke();
    };
    line(0, "rgba(204,0,0,0.25)", 3);
    g.strokeStyle = "rgba(204,0,0,0.85)"; g.lineWidth = 2; g.beginPath();
    g.moveTo(S.x(Yc), S.y(Xc));
    for (let q = near + 1; q < xs.length; q++) g.lineTo(S.x(ys[q]), S.y(xs[q]));
    g.stroke();
    const e = xs.length - 1;
    g.fillStyle = "#c00"; g.fillRect(S.x(ys[e]) - 3, S.y(xs[e]) - 3, 6, 6);
  }

  // the paper's set-point step: from where the vehicle was (X0, Y0) when it stepped to the set-point
  function drawStep(X0, Y0, Xc, Yc) {
    rec.stepsDrawn += 1;
    const x0 = S.x(Y0), y0 = S.y(X0), x1 = S.x(Yc), y1 = S.y(Xc), L = Math.hypot(x1 - x0, y1 - y0);
    g.strokeStyle = "#c00"; g.lineWidth = 1.5; g.setLineDash([6, 4]);
    g.beginPath(); g.moveTo(x0, y0); g.lineTo(x1, y1); g.stroke(); g.setLineDash([]);
    if (L > 20) {
      const ux = (x1 - x0) / L, uy = (y1 - y0) / L, bx = x1 - 10 * ux, by = y1 - 10 * uy;
      g.beginPath(); g.moveTo(x1 - 7 * ux, y1 - 7 * uy); g.lineTo(bx - 8 * ux - 5 * uy, by - 8 * uy + 5 * ux);
      g.moveTo(x1 - 7 * ux, y1 - 7 * uy); g.lineTo(bx - 8 * ux + 5 * uy, by - 8 * uy - 5 * ux); g.stroke();
      g.fillStyle = "#c00"; g.font = "12px sans-serif"; g.fillText("step", (x0 + x1) / 2 + 6, (y0 + y1) / 2 - 6);
    }
  }

  function drawSigma(nf, phase) {
    const own = phaseTh[phase], th = own || hello.scene.thresholds;
    const src = own ? "mission" : "defaults";
    rec.thresholds[phase] = [th.sigma_x_m, th.sigma_y_m, th.sigma_psi_rad, src];
    $("thsrc").textContent = own ? "the mission's own" : "the defaults (config/mission_defaults.json)";
    let fx = null;
    for (let k = nf - 1; k >= 0; k--) {
      const row = ticks[upTo(ticks, C.t, fixes[k][F.t_detect])];
      if (row && row[C.phase] === phase) { fx = fixes[k]; }
      break;
    }
    const rows = [["x", "sigma_x", th.sigma_x_m, "m"], ["y", "sigma_y", th.sigma_y_m, "m"], ["psi", "sigma_psi", th.sigma_psi_rad, "rad"]];
    const box = $("sigma");
    if (!box.children.length) {
      for (let q = 0; q < rows.length; q++) {
        const bar = document.createElement("div"); bar.className = "bar";
        for (const cls of ["fill", "thr", "txt"]) { const e = document.createElement(cls === "txt" ? "span" : "div"); e.className = cls; bar.appendChild(e); }
        box.appendChild(bar);
      }
    }
    rows.forEach(([name, col, thr, unit], q) => {
      const v = fx ? fx[F[col]] : null;
      const [fill, , txt] = box.children[q].children;
      fill.style.width = `${(100 * (v === null ? 0 : Math.min(1, v / (2 * thr)))).toFixed(1)}%`;
      fill.className = v !== null && v >= thr ? "fill over" : "fill";
      txt.textContent = v === null ? `${name}: no fix in this phase yet (< ${+thr.toPrecision(3)} ${unit})` : `${name}: ${v.toFixed(3)} / ${+thr.toPrecision(3)} ${unit}`;
    });
  }

  function drawVolts(i, t) {
    const W = volts.width, H = volts.height, names = ["v_ls", "v_rs", "v_blr", "v_slr", "v_vert"];
    const h = H / names.length, t0 = t - VOLT_WINDOW_S;
    gv.clearRect(0, 0, W, H);
    let j0 = Math.max(0, upTo(ticks, C.t, t0));
    const stride = Math.max(1, Math.floor((i - j0) / W));
    names.forEach((n, q) => {
      const y0 = q * h + h / 2, sy = (v) => y0 - (v / V_MAX) * (h / 2 - 4);
      gv.strokeStyle = "#ddd"; gv.lineWidth = 1;
      gv.beginPath(); gv.moveTo(0, y0); gv.lineTo(W, y0); gv.stroke();
      gv.strokeStyle = "#15c"; gv.lineWidth = 1.3; gv.beginPath();
      for (let j = j0; j <= i; j += stride) {
        const x = ((ticks[j][C.t] - t0) / VOLT_WINDOW_S) * W, v = ticks[j][C[n]] ?? 0;
        if (j === j0) gv.moveTo(x, sy(v)); else gv.lineTo(x, sy(v));
      }
      gv.stroke();
      gv.fillStyle = "#333"; gv.font = "11px monospace";
      gv.fillText(`${n} ${(ticks[i][C[n]] ?? 0).toFixed(1)} V`, 4, q * h + 12);
    });
    gv.fillStyle = "#999"; gv.fillText(`+-${V_MAX} V`, W - 50, 12);
  }

  $("play").addEventListener("click", () => {
    if (!ticks.length) return;
    if (!playing && tDisp >= ticks[ticks.length - 1][C.t]) tDisp = ticks[0][C.t];
    setPlaying(!playing);
  });
  $("slider").addEventListener("input", () => { tDisp = Number($("slider").value); });

  connect();
  requestAnimationFrame(frame);
})();
