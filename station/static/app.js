// The station's live page: one websocket, the newest snapshot drawn on the next animation frame, controls that
// send JSON commands. Vanilla JS, no build step; nothing inline (the page's CSP forbids it).
(function () {
  "use strict";

  var HISTORY_S = 20;                 // seconds of signal shown in each plot
  var STALE_S = 2.5;                  // no snapshot for this long: "no data from the game"
  var COLOURS = ["#4fc3f7", "#ffb74d", "#aed581", "#f06292", "#ba68c8", "#fff176"];

  var state = {
    ws: null, client: null, heartbeatS: 3, heartbeatTimer: null, reconnectS: 1,
    snapshot: null, receivedAt: 0, dirty: false, mine: false, holder: null,
    plots: {}, emgMax: 100, paramGame: null, paramKeys: "", paramEdited: {}, gamesKey: "", hapticKeys: "",
    refs: 0, endArmedUntil: 0, runningGame: null, pickedGame: false
  };

  function $(id) { return document.getElementById(id); }

  function el(tag, attrs, text) {
    var node = document.createElement(tag);
    Object.keys(attrs || {}).forEach(function (k) { node.setAttribute(k, attrs[k]); });
    if (text !== undefined) { node.textContent = text; }
    return node;
  }

  // Units as a person reads them: uV is µV, deg is °.
  function unitText(unit) {
    if (!unit) { return ""; }
    return unit.replace(/uV/g, "\u00b5V").replace(/deg\/s/g, "\u00b0/s").replace(/\bdeg\b/g, "\u00b0");
  }

  function fmtNumber(v) {
    if (typeof v !== "number" || !isFinite(v)) { return "-"; }
    var a = Math.abs(v);
    return a >= 100 ? v.toFixed(0) : a >= 10 ? v.toFixed(1) : v.toFixed(2);
  }

  function fmtClock(s) {
    if (typeof s !== "number" || !isFinite(s)) { return "-"; }
    s = Math.max(0, Math.round(s));
    var m = Math.floor(s / 60), r = s % 60;
    return m + ":" + (r < 10 ? "0" : "") + r;
  }

  // -- the websocket -----------------------------------------------------------------------------------------
  function connect() {
    var scheme = location.protocol === "https:" ? "wss://" : "ws://";
    var ws = new WebSocket(scheme + location.host + "/ws");
    state.ws = ws;
    setConnection("connecting…", "");
    ws.onopen = function () { state.reconnectS = 1; setConnection("connected", "ok"); };
    ws.onmessage = function (event) {
      var message;
      try { message = JSON.parse(event.data); } catch (e) { return; }
      handle(message);
    };
    ws.onclose = function (event) {
      clearInterval(state.heartbeatTimer);
      state.mine = false;
      if (event.code === 4401) { location.href = "/login?note=expired"; return; }
      setConnection("disconnected: reconnecting…", "bad");
      updateControls();
      // A refused upgrade (401) looks like any other closed socket: ask the API whether the session still lives.
      setTimeout(function () {
        fetch("/api/sessions", { credentials: "same-origin" }).then(function (r) {
          if (r.status === 401) { location.href = "/login?note=expired"; } else { connect(); }
        }, function () { connect(); });
      }, state.reconnectS * 1000);
      state.reconnectS = Math.min(10, state.reconnectS * 2);
    };
  }

  function send(message) {
    if (!state.ws || state.ws.readyState !== WebSocket.OPEN) { return null; }
    state.refs += 1;
    message.ref = "r" + state.refs;
    state.ws.send(JSON.stringify(message));
    return message.ref;
  }

  function setConnection(text, kind) {
    var node = $("connection");
    node.textContent = text;
    node.className = "connection " + kind;
  }

  var pendingRefs = {};               // ref -> where the reply is shown

  function handle(message) {
    if (message.type === "snapshot") {
      state.snapshot = message.snapshot;
      state.receivedAt = performance.now();
      record(message.snapshot);
      if (!state.dirty) { state.dirty = true; requestAnimationFrame(draw); }
    } else if (message.type === "hello") {
      state.client = message.client;
      state.heartbeatS = message.heartbeat_s || 3;
      $("my-name").textContent = message.name;
      $("sessions-patient").textContent = message.patient || "-";
      clearInterval(state.heartbeatTimer);
      state.heartbeatTimer = setInterval(function () { send({ type: "heartbeat" }); }, state.heartbeatS * 1000);
    } else if (message.type === "lock") {
      state.mine = !!message.mine;
      state.holder = message.holder;
      updateControls();
    } else if (message.type === "control") {
      show("control-message", message.message, message.ok);
    } else if (message.type === "accepted") {
      var target = pendingRefs[message.ref] || "control-message";
      show(target, "Sent to the game…", null);
    } else if (message.type === "reply" || message.type === "error") {
      var where = pendingRefs[message.ref] || "control-message";
      delete pendingRefs[message.ref];
      show(where, message.message, message.type === "reply" ? message.ok : false);
      if (message.type === "reply" && message.ok && where === "param-message") {
        state.paramEdited = {};
        state.paramKeys = "";            // rebuild from the game's values in the next snapshot
      }
    }
  }

  function show(id, text, ok) {
    var node = $(id);
    node.textContent = text;
    node.className = "message-line " + (ok === true ? "ok" : ok === false ? "bad" : "");
  }

  function command(message, where) {
    var ref = send(message);
    if (ref === null) { show(where, "Not connected to the station.", false); return; }
    pendingRefs[ref] = where;
  }

  // -- history for the plots -----------------------------------------------------------------------------------
  function record(snap) {
    var t = snap.time_s;
    Object.keys(snap.signals || {}).forEach(function (name) {
      var s = snap.signals[name];
      var v = s.value;
      var numeric = typeof v === "number" || (Array.isArray(v) && v.length > 0 && v.every(function (x) {
        return typeof x === "number";
      }));
      var plot = state.plots[name];
      if (!plot) { plot = state.plots[name] = makePlot(name, s.unit, numeric, Array.isArray(v) ? v.length : 1); }
      plot.last = s;
      if (numeric) {
        plot.points.push([t, Array.isArray(v) ? v.slice() : [v]]);
        while (plot.points.length > 2 && t - plot.points[0][0] > HISTORY_S) { plot.points.shift(); }
        if (plot.points.length > 1 && t < plot.points[plot.points.length - 2][0]) { plot.points = [plot.points.pop()]; }
      }
    });
  }

  function makePlot(name, unit, numeric, width) {
    var card = el("div", { "class": "signal", "data-signal": name });
    var head = el("div", { "class": "signal-head" });
    head.appendChild(el("span", { "class": "signal-name" }, name));
    var value = el("span", { "class": "signal-value" }, "-");
    head.appendChild(value);
    card.appendChild(head);
    var canvas = null;
    if (numeric) {
      canvas = el("canvas", { "class": "plot", width: "300", height: "90" });
      card.appendChild(canvas);
      if (width > 1) {
        var legend = el("div", { "class": "legend" });
        ["x", "y", "z", "h", "p", "r"].slice(0, width).forEach(function (axis, i) {
          var key = el("span", {}, axis);
          key.style.color = COLOURS[i % COLOURS.length];
          legend.appendChild(key);
        });
        card.appendChild(legend);
      }
    } else {
      card.classList.add("text-signal");
    }
    $("signals").appendChild(card);
    return { card: card, value: value, canvas: canvas, unit: unit, points: [], last: null };
  }

  // -- drawing ------------------------------------------------------------------------------------------------
  function draw() {
    state.dirty = false;
    var snap = state.snapshot;
    if (!snap) { return; }
    drawFacts(snap);
    drawSignals();
    drawSkeleton(snap.skeleton);
    drawEmg(snap.signals || {});
    syncGames(snap);
    followRunningGame(snap);
    syncParameters(snap);
    syncHaptics(snap.haptics);
    updateControls();
  }

  function drawFacts(snap) {
    var patient = snap.patient || {};
    $("patient-id").textContent = patient.id || "-";
    $("patient-alias").textContent = patient.alias ? "(" + patient.alias + ")" : "";
    $("scene").textContent = snap.scene || "-";
    var game = snap.minigame;
    $("minigame-name").textContent = game ? game.name : "none";
    $("elapsed").textContent = game ? fmtClock(game.elapsed_s) : "-";
    $("remaining").textContent = game && game.remaining_s !== null ? fmtClock(game.remaining_s) : "-";
    var lost = Object.keys(snap.lost_devices || {});
    var box = $("lost-devices");
    box.hidden = lost.length === 0;
    box.textContent = lost.length ? "Device lost: " + lost.map(function (k) {
      return k + " (" + snap.lost_devices[k] + ")";
    }).join("; ") : "";
    banner(snap);
  }

  function banner(snap) {
    var node = $("banner");
    var game = snap ? snap.minigame : null;
    var stale = !snap || (performance.now() - state.receivedAt) / 1000 > STALE_S;
    var text, kind;
    if (stale) {
      text = "No data from the game"; kind = "nodata";
    } else if (game && game.sensor_lost && game.sensor_lost.length) {
      text = "SENSOR LOST: " + game.sensor_lost.join(", ") + (game.paused ? " · paused" : ""); kind = "lost";
    } else if (game && game.paused) {
      text = "PAUSED · " + game.name; kind = "paused";
    } else if (game) {
      text = "Running · " + game.name; kind = "running";
    } else {
      text = "No mini-game running · " + (snap.scene || ""); kind = "idle";
    }
    if (node.textContent !== text) { node.textContent = text; }
    node.className = "banner " + kind;
  }

  function sizeCanvas(canvas) {
    var ratio = window.devicePixelRatio || 1;
    var w = canvas.clientWidth, h = canvas.clientHeight;
    if (w && (canvas.width !== Math.round(w * ratio) || canvas.height !== Math.round(h * ratio))) {
      canvas.width = Math.round(w * ratio);
      canvas.height = Math.round(h * ratio);
    }
    var ctx = canvas.getContext("2d");
    ctx.setTransform(ratio, 0, 0, ratio, 0, 0);
    return { ctx: ctx, w: w || canvas.width, h: h || canvas.height };
  }

  function drawSignals() {
    Object.keys(state.plots).forEach(function (name) {
      var plot = state.plots[name], s = plot.last;
      var v = s.value;
      var text = Array.isArray(v) ? v.map(fmtNumber).join(", ") : typeof v === "number" ? fmtNumber(v) : String(v);
      text = s.lost ? "LOST" : text + (plot.unit ? " " + unitText(plot.unit) : "");
      if (plot.value.textContent !== text) { plot.value.textContent = text; }
      plot.card.classList.toggle("lost", !!s.lost);
      if (plot.canvas) { drawPlot(plot); }
    });
  }

  function drawPlot(plot) {
    var c = sizeCanvas(plot.canvas), ctx = c.ctx, w = c.w, h = c.h;
    ctx.clearRect(0, 0, w, h);
    var pts = plot.points;
    if (pts.length < 2) { return; }
    var lo = Infinity, hi = -Infinity;
    pts.forEach(function (p) { p[1].forEach(function (x) { if (x < lo) { lo = x; } if (x > hi) { hi = x; } }); });
    if (hi - lo < 1e-6) { hi += 0.5; lo -= 0.5; }
    var pad = (hi - lo) * 0.1;
    lo -= pad; hi += pad;
    var tEnd = pts[pts.length - 1][0], tStart = tEnd - HISTORY_S;
    var left = 46;
    ctx.fillStyle = "#aab4c0";
    ctx.font = "12px sans-serif";
    ctx.textBaseline = "top";
    ctx.fillText(fmtNumber(hi), 2, 2);
    ctx.textBaseline = "bottom";
    ctx.fillText(fmtNumber(lo), 2, h - 2);
    ctx.strokeStyle = "#2c3644";
    ctx.lineWidth = 1;
    ctx.beginPath(); ctx.moveTo(left, 0.5); ctx.lineTo(w, 0.5); ctx.moveTo(left, h - 0.5); ctx.lineTo(w, h - 0.5);
    ctx.stroke();
    ctx.lineWidth = 2;
    for (var k = 0; k < pts[pts.length - 1][1].length; k++) {
      ctx.strokeStyle = plot.last.lost ? "#ef5350" : COLOURS[k % COLOURS.length];
      ctx.beginPath();
      for (var i = 0; i < pts.length; i++) {
        var x = left + (pts[i][0] - tStart) / HISTORY_S * (w - left);
        var y = h - (pts[i][1][k] - lo) / (hi - lo) * h;
        if (i === 0) { ctx.moveTo(x, y); } else { ctx.lineTo(x, y); }
      }
      ctx.stroke();
    }
  }

  function drawSkeleton(skeleton) {
    var canvas = $("skeleton");
    var c = sizeCanvas(canvas), ctx = c.ctx, w = c.w, h = c.h;
    ctx.clearRect(0, 0, w, h);
    ctx.fillStyle = "#aab4c0";
    ctx.font = "bold 16px sans-serif";
    ctx.textBaseline = "top";
    // Facing the patient: their right side is on the viewer's left.
    ctx.fillText("R", 8, 8);
    ctx.fillText("L", w - 20, 8);
    if (!skeleton || !skeleton.joints) {
      ctx.font = "18px sans-serif";
      ctx.fillText("no skeleton tracked", 40, h / 2);
      return;
    }
    var joints = skeleton.joints, names = Object.keys(joints);
    if (!names.length) { return; }
    var minX = Infinity, maxX = -Infinity, minZ = Infinity, maxZ = -Infinity;
    names.forEach(function (n) {
      var p = joints[n];
      minX = Math.min(minX, p[0]); maxX = Math.max(maxX, p[0]); minZ = Math.min(minZ, p[2]); maxZ = Math.max(maxZ, p[2]);
    });
    // A fixed scale (2.2 m tall fits) keeps the figure still; centred on the body.
    var scale = Math.min(w / 1.4, (h - 30) / 2.2);
    var cx = (minX + maxX) / 2, floor = Math.min(0, minZ);
    function at(p) { return [w / 2 - (p[0] - cx) * scale, h - 10 - (p[2] - floor) * scale]; }
    ctx.strokeStyle = "#4fc3f7";
    ctx.lineWidth = 6;
    ctx.lineCap = "round";
    (skeleton.bones || []).forEach(function (b) {
      var a = joints[b[0]], z = joints[b[1]];
      if (!a || !z) { return; }
      var p = at(a), q = at(z);
      ctx.beginPath(); ctx.moveTo(p[0], p[1]); ctx.lineTo(q[0], q[1]); ctx.stroke();
    });
    ctx.fillStyle = "#ffffff";
    names.forEach(function (n) {
      var p = at(joints[n]);
      ctx.beginPath(); ctx.arc(p[0], p[1], n === "head" ? 16 : 5, 0, 2 * Math.PI); ctx.fill();
    });
    ctx.strokeStyle = "#3a4656";
    ctx.lineWidth = 2;
    ctx.beginPath(); ctx.moveTo(10, h - 10 + floor * scale); ctx.lineTo(w - 10, h - 10 + floor * scale); ctx.stroke();
  }

  function emgValue(signals, side) {
    var s = signals["emg.trapezius_" + side + ".rms_uv"];
    return s && typeof s.value === "number" && !s.lost ? s.value : null;
  }

  function drawEmg(signals) {
    var left = emgValue(signals, "left"), right = emgValue(signals, "right");
    state.emgMax = Math.max(state.emgMax, (left || 0) * 1.1, (right || 0) * 1.1);
    [["left", left], ["right", right]].forEach(function (pair) {
      var v = pair[1];
      $("emg-" + pair[0]).style.width = v === null ? "0%" : Math.min(100, v / state.emgMax * 100).toFixed(1) + "%";
      $("emg-" + pair[0] + "-value").textContent = v === null ? "-" : fmtNumber(v) + " \u00b5V";
    });
    var heart = signals["heart.rate_bpm"];
    $("heart").textContent = heart && typeof heart.value === "number" && !heart.lost ? heart.value.toFixed(0) : "-";
  }

  // -- controls -----------------------------------------------------------------------------------------------
  function updateControls() {
    var connected = state.ws && state.ws.readyState === WebSocket.OPEN;
    var mine = state.mine && connected;
    var game = state.snapshot ? state.snapshot.minigame : null;
    Array.prototype.forEach.call(document.querySelectorAll(".needs-lock"), function (node) {
      node.disabled = !mine;
    });
    if (mine) {
      $("pause").disabled = !game || game.paused;
      $("resume").disabled = !game || !game.paused;
      $("end").disabled = !game;
    }
    $("take").hidden = mine;
    $("take").disabled = !connected;
    $("release").hidden = !mine;
    var text = mine ? "You have control." : state.holder ? state.holder + " has control; you are watching."
      : "Nobody has control. Take control to steer the game.";
    var lock = $("lock-state");
    if (lock.textContent !== text) { lock.textContent = text; }
    lock.className = "lock-state " + (mine ? "mine" : state.holder ? "other" : "");
    document.body.classList.toggle("watching", !mine);
    if (state.endArmedUntil && performance.now() > state.endArmedUntil) {
      state.endArmedUntil = 0;
      $("end").textContent = "End the game";
    }
  }

  function syncGames(snap) {
    var games = snap.minigames || [];
    var key = games.map(function (g) { return g.id; }).join(",");
    if (key === state.gamesKey) { return; }
    state.gamesKey = key;
    [$("start-game"), $("param-game")].forEach(function (select) {
      var keep = select.value;
      select.textContent = "";
      games.forEach(function (g) { select.appendChild(el("option", { value: g.id }, g.name)); });
      if (keep && games.some(function (g) { return g.id === keep; })) { select.value = keep; }
    });
    if (!state.paramGame && games.length) { state.paramGame = games[0].id; $("param-game").value = state.paramGame; }
  }

  // The parameters shown follow the running mini-game until the person picks another one themselves.
  function followRunningGame(snap) {
    var running = snap.minigame ? snap.minigame.id : null;
    if (!running || running === state.runningGame) { return; }
    state.runningGame = running;
    if (!gameById(running)) { return; }
    $("start-game").value = running;
    if (!state.pickedGame && !Object.keys(state.paramEdited).length) {
      state.paramGame = running;
      $("param-game").value = running;
      state.paramKeys = "";
    }
  }

  function gameById(id) {
    var games = state.snapshot ? state.snapshot.minigames || [] : [];
    for (var i = 0; i < games.length; i++) { if (games[i].id === id) { return games[i]; } }
    return null;
  }

  function syncParameters(snap) {
    var game = gameById(state.paramGame);
    var box = $("param-fields");
    if (!game) { box.textContent = "No mini-game to configure."; state.paramKeys = ""; return; }
    var key = game.id + ":" + game.parameters.map(function (p) { return p.key + "=" + JSON.stringify(p.value); }).join("|");
    if (key === state.paramKeys) { return; }
    // Rebuild only when the game's values changed and this person has no edits pending (never wipe their typing).
    if (state.paramKeys && Object.keys(state.paramEdited).length) { return; }
    state.paramKeys = key;
    box.textContent = "";
    game.parameters.forEach(function (p) { box.appendChild(parameterField(p)); });
    updateControls();
  }

  function parameterField(p) {
    var id = "param-" + p.key;
    var wrap = el("div", { "class": "field" });
    var shown = p.unit && p.type !== "bool" && p.label.toLowerCase().indexOf(p.unit.toLowerCase()) < 0;
    var unit = shown ? " (" + unitText(p.unit) + ")" : "";
    var label = el("label", { "for": id }, p.label + unit);
    var input;
    if (p.type === "bool") {
      input = el("input", { id: id, type: "checkbox", "class": "needs-lock" });
      input.checked = !!p.value;
      wrap.classList.add("check");
      wrap.appendChild(input);
      wrap.appendChild(label);
    } else {
      if (p.choices && p.choices.length) {
        input = el("select", { id: id, "class": "needs-lock" });
        p.choices.forEach(function (c) { input.appendChild(el("option", { value: String(c) }, String(c))); });
        input.value = String(p.value);
      } else if (p.type === "int" || p.type === "float") {
        // step="any": HTML's step check would mark a valid value off the step's grid as invalid (a goal's 1.943 m
        // with step 0.05); the game checks the range and the type itself. The parameter's step still moves the
        // value: the arrow keys, the wheel and the - / + buttons (the browser's own spinner would step by 1).
        input = el("input", { id: id, type: "number", "class": "needs-lock", inputmode: "decimal", step: "any" });
        if (p.range) { input.min = p.range[0]; input.max = p.range[1]; }
        input.value = p.value;
        input.addEventListener("keydown", function (event) {
          if (event.key === "ArrowUp" || event.key === "ArrowDown") {
            event.preventDefault();
            nudge(input, p, event.key === "ArrowUp" ? 1 : -1);
          }
        });
        input.addEventListener("wheel", function (event) {
          if (document.activeElement !== input || !event.deltaY) { return; }
          event.preventDefault();
          nudge(input, p, event.deltaY < 0 ? 1 : -1);
        }, { passive: false });
      } else {
        input = el("input", { id: id, type: "text", "class": "needs-lock", maxlength: "200" });
        input.value = p.value === null ? "" : String(p.value);
      }
      wrap.appendChild(label);
      if (input.type === "number") {
        var row = el("div", { "class": "stepper" });
        var less = el("button", { type: "button", "class": "needs-lock step-less", "aria-label": "less",
                                  "data-step-for": p.key }, "\u2212");
        var more = el("button", { type: "button", "class": "needs-lock step-more", "aria-label": "more",
                                  "data-step-for": p.key }, "+");
        less.addEventListener("click", function () { nudge(input, p, -1); });
        more.addEventListener("click", function () { nudge(input, p, 1); });
        row.appendChild(less);
        row.appendChild(input);
        row.appendChild(more);
        wrap.appendChild(row);
      } else {
        wrap.appendChild(input);
      }
      if (p.range) { wrap.appendChild(el("span", { "class": "range" }, p.range[0] + " to " + p.range[1])); }
    }
    input.setAttribute("data-key", p.key);
    input.setAttribute("data-type", p.type);
    input.addEventListener("input", function () { state.paramEdited[p.key] = true; });
    input.addEventListener("change", function () { state.paramEdited[p.key] = true; });
    return wrap;
  }

  function decimalsOf(x) {
    var text = String(x), dot = text.indexOf(".");
    return dot < 0 ? 0 : text.length - dot - 1;
  }

  // The next value on the parameter's step grid (counted from the range's low end) above or below the current one:
  // 1.943 m with step 0.05 goes up to 1.95 and down to 1.9; never past the range.
  function nudge(input, p, direction) {
    var step = Number(p.step) || 1;
    var low = p.range ? Number(p.range[0]) : 0;
    var value = Number(input.value);
    if (input.value.trim() === "" || !isFinite(value)) { value = Number(p.value) || low; }
    var k = (value - low) / step;
    var n = direction > 0 ? Math.floor(k + 1e-6) + 1 : Math.ceil(k - 1e-6) - 1;
    var next = low + n * step;
    if (p.range) { next = Math.min(Number(p.range[1]), Math.max(low, next)); }
    input.value = String(Number(next.toFixed(Math.max(decimalsOf(step), decimalsOf(low)))));
    state.paramEdited[p.key] = true;
  }

  function parameterValues() {
    var values = {}, problems = [];
    Array.prototype.forEach.call(document.querySelectorAll("#param-fields [data-key]"), function (input) {
      var key = input.getAttribute("data-key"), type = input.getAttribute("data-type");
      if (!state.paramEdited[key]) { return; }
      if (type === "bool") { values[key] = input.checked; return; }
      if (type === "int" || type === "float") {
        var n = Number(input.value);
        if (input.value.trim() === "" || !isFinite(n)) { problems.push(key + " is not a number"); return; }
        values[key] = n;
        return;
      }
      values[key] = input.value;
    });
    return { values: values, problems: problems };
  }

  function syncHaptics(haptics) {
    var box = $("haptics");
    if (!haptics) { return; }
    var modes = Object.keys(haptics.strength || {});
    var key = String(haptics.available) + ":" + modes.join(",");
    if (key !== state.hapticKeys) {
      state.hapticKeys = key;
      box.textContent = "";
      if (!haptics.available) { box.appendChild(el("p", { "class": "hint" }, "No haptic device connected.")); }
      modes.forEach(function (mode) {
        var row = el("div", { "class": "slider-row" });
        var id = "haptic-" + mode;
        row.appendChild(el("label", { "for": id }, mode));
        var input = el("input", { id: id, type: "range", min: "0", max: "1", step: "0.05", "class": "needs-lock",
                                  "data-mode": mode });
        var out = el("output", { "for": id, id: id + "-value" }, "-");
        input.addEventListener("input", function () {
          input.setAttribute("data-busy", "1");
          out.textContent = Math.round(Number(input.value) * 100) + " %";
        });
        input.addEventListener("change", function () {
          command({ type: "set_haptic_strength", mode: mode, value: Number(input.value) }, "control-message");
          setTimeout(function () { input.removeAttribute("data-busy"); }, 1500);
        });
        row.appendChild(input);
        row.appendChild(out);
        box.appendChild(row);
      });
      updateControls();
    }
    modes.forEach(function (mode) {
      var input = $("haptic-" + mode);
      if (!input || input.getAttribute("data-busy")) { return; }
      var v = haptics.strength[mode];
      if (String(v) !== input.value) { input.value = v; }
      $("haptic-" + mode + "-value").textContent = Math.round(v * 100) + " %";
    });
  }

  // -- sessions tab ------------------------------------------------------------------------------------------
  function loadSessions() {
    fetch("/api/sessions", { credentials: "same-origin" }).then(function (r) {
      if (r.status === 401) { location.href = "/login?note=expired"; return null; }
      return r.json();
    }).then(function (data) {
      if (!data) { return; }
      var body = document.querySelector("#sessions-table tbody");
      body.textContent = "";
      $("sessions-note").textContent = data.note || (data.sessions.length ? "" : "No sessions recorded yet.");
      data.sessions.forEach(function (row, i) {
        var tr = el("tr");
        var games = Object.keys(row.plays || {}).map(function (g) { return g + " \u00d7" + row.plays[g]; });
        [String(i + 1), row.started ? row.started.replace("T", " ").slice(0, 16) : "?", row.week,
          row.closed ? "yes" : "cut off", games.join(", ") || "-"].forEach(function (text) {
          tr.appendChild(el("td", {}, text));
        });
        body.appendChild(tr);
      });
    }, function () { $("sessions-note").textContent = "Could not load the sessions."; });
  }

  function bind() {
    Array.prototype.forEach.call(document.querySelectorAll(".tab"), function (tab) {
      tab.addEventListener("click", function () {
        Array.prototype.forEach.call(document.querySelectorAll(".tab"), function (t) {
          t.classList.toggle("active", t === tab);
          $(t.getAttribute("data-panel")).hidden = t !== tab;
        });
        if (tab.id === "tab-sessions") { loadSessions(); }
      });
    });
    $("take").addEventListener("click", function () { command({ type: "take_control" }, "control-message"); });
    $("release").addEventListener("click", function () { command({ type: "release_control" }, "control-message"); });
    $("pause").addEventListener("click", function () { command({ type: "pause" }, "control-message"); });
    $("resume").addEventListener("click", function () { command({ type: "resume" }, "control-message"); });
    $("end").addEventListener("click", function () {
      // Two presses: ending a game by a slip of the finger would cost the patient their run.
      if (!state.endArmedUntil) {
        state.endArmedUntil = performance.now() + 4000;
        $("end").textContent = "Press again to end";
        return;
      }
      state.endArmedUntil = 0;
      $("end").textContent = "End the game";
      command({ type: "end" }, "control-message");
    });
    $("start").addEventListener("click", function () {
      var game = $("start-game").value;
      if (game) { command({ type: "start_minigame", game: game }, "control-message"); }
    });
    $("param-game").addEventListener("change", function () {
      state.paramGame = $("param-game").value;
      state.pickedGame = true;
      state.paramEdited = {};
      state.paramKeys = "";
      if (state.snapshot) { syncParameters(state.snapshot); }
    });
    $("param-reset").addEventListener("click", function () {
      state.paramEdited = {};
      state.paramKeys = "";
      show("param-message", "", null);
      if (state.snapshot) { syncParameters(state.snapshot); }
    });
    $("param-form").addEventListener("submit", function (event) {
      event.preventDefault();
      var found = parameterValues();
      if (found.problems.length) { show("param-message", found.problems.join("; "), false); return; }
      if (!Object.keys(found.values).length) { show("param-message", "Nothing changed.", null); return; }
      command({ type: "set_parameters", game: state.paramGame, values: found.values }, "param-message");
    });
    // The banner turns to "no data" when snapshots stop, even though nothing new arrives to draw.
    setInterval(function () { if (state.snapshot) { banner(state.snapshot); } updateControls(); }, 1000);
  }

  document.addEventListener("DOMContentLoaded", function () { bind(); connect(); });
}());
