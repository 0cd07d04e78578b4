// The browser input page: keyboard and gamepad -> /api/ws/input; /api/ws/state -> readout.
//
// Input is sent at 30 Hz while the user drives ({"signal": x, "toggle": bool}); when idle
// the page sends one {"signal": 0} and then {"type": "ping"} once a second. The loop's
// deadman holds the arm if messages stop; on top of that the page itself sends signal 0
// as soon as it loses focus or is hidden, and the server releases the input when the
// stream drops. Both streams reconnect with exponential backoff.
"use strict";

(() => {
  const SEND_HZ = 30;
  const PING_EVERY_MS = 1000;
  const DEADZONE = 0.15;
  const BACKOFF_MIN_MS = 500;
  const BACKOFF_MAX_MS = 8000;
  const KEY_SIGN = { ArrowUp: +1, ArrowRight: +1, ArrowDown: -1, ArrowLeft: -1 };

  const $ = (id) => document.getElementById(id);
  const params = new URLSearchParams(location.search);
  const wsBase = (location.protocol === "https:" ? "wss://" : "ws://") + location.host;

  // ---- state ------------------------------------------------------------------------
  const held = new Set();          // arrow keys currently down (on the pad)
  let toggleQueued = false;        // a toggle waiting to be sent
  let lastGamepadButton = false;   // for the press edge of button A
  let wasActive = false;           // sent a non-idle message last time
  let lastSentMs = 0;
  let lastAttended = null;         // for spoken feedback
  let inputSource = null;

  // ---- a WebSocket that comes back ------------------------------------------------------
  function reconnecting(url, indicator, { onOpen, onMessage, onClose }) {
    let ws = null;
    let backoff = BACKOFF_MIN_MS;
    const connect = () => {
      ws = new WebSocket(url);
      ws.onopen = () => {
        backoff = BACKOFF_MIN_MS;
        indicator.className = "conn up";
        if (onOpen) onOpen();
      };
      ws.onmessage = (ev) => {
        let msg;
        try { msg = JSON.parse(ev.data); } catch { return; }
        if (onMessage) onMessage(msg);
      };
      ws.onclose = () => {
        indicator.className = "conn down";
        if (onClose) onClose();
        setTimeout(connect, backoff);
        backoff = Math.min(BACKOFF_MAX_MS, backoff * 2);
      };
      ws.onerror = () => ws.close();
    };
    connect();
    return {
      send(obj) {
        if (ws && ws.readyState === WebSocket.OPEN) { ws.send(JSON.stringify(obj)); return true; }
        return false;
      },
    };
  }

  // ---- the input pad: keyboard ---------------------------------------------------------
  const pad = $("pad");
  const keyEl = { ArrowUp: $("key-up"), ArrowDown: $("key-down"), ArrowLeft: $("key-left"), ArrowRight: $("key-right") };

  function releaseAll() {
    held.clear();
    for (const el of Object.values(keyEl)) el.classList.remove("down");
    $("key-space").classList.remove("down");
  }

  pad.addEventListener("keydown", (ev) => {
    if (ev.key in KEY_SIGN) {
      ev.preventDefault();
      held.add(ev.key);
      keyEl[ev.key].classList.add("down");
    } else if (ev.key === " " || ev.code === "Space") {
      ev.preventDefault();
      if (!ev.repeat) toggleQueued = true;
      $("key-space").classList.add("down");
    }
  });
  pad.addEventListener("keyup", (ev) => {
    if (ev.key in KEY_SIGN) {
      held.delete(ev.key);
      keyEl[ev.key].classList.remove("down");
    } else if (ev.key === " " || ev.code === "Space") {
      $("key-space").classList.remove("down");
    }
  });
  pad.addEventListener("focus", () => {
    pad.classList.add("focused");
    $("pad-hint").textContent = "Driving: hold the arrow keys";
  });
  pad.addEventListener("blur", () => {
    pad.classList.remove("focused");
    $("pad-hint").textContent = "Click here to drive";
    releaseAll();
  });
  pad.addEventListener("mousedown", () => pad.focus());

  // Keys stop reaching the pad when the window loses focus (another window, or the
  // dashboard iframe): stop at once rather than wait for the deadman.
  window.addEventListener("blur", () => { releaseAll(); sendNow(); });
  document.addEventListener("visibilitychange", () => {
    if (document.hidden) { releaseAll(); sendNow(); }
  });

  // ---- gamepad -----------------------------------------------------------------------
  function withDeadzone(a) {
    const m = Math.abs(a);
    return m < DEADZONE ? 0 : Math.sign(a) * Math.min(1, (m - DEADZONE) / (1 - DEADZONE));
  }

  function readGamepad() {
    const pads = navigator.getGamepads ? Array.from(navigator.getGamepads()).filter(Boolean) : [];
    const gp = pads[0];
    if (!gp) {
      $("gamepad-status").textContent = "no gamepad";
      return { signal: 0, toggle: false };
    }
    $("gamepad-status").textContent = "gamepad: " + gp.id.split("(")[0].trim().slice(0, 24);
    // Left stick: up or right is +1, as the arrow keys.
    const up = withDeadzone(-(gp.axes[1] || 0));
    const right = withDeadzone(gp.axes[0] || 0);
    const signal = Math.abs(up) >= Math.abs(right) ? up : right;
    const pressed = Boolean(gp.buttons[0] && gp.buttons[0].pressed);
    const toggle = pressed && !lastGamepadButton;
    lastGamepadButton = pressed;
    return { signal, toggle };
  }

  // ---- sending -------------------------------------------------------------------------
  const input = reconnecting(`${wsBase}/api/ws/input?source=browser`, $("conn-input"), {
    onMessage(msg) {
      if (msg.type === "status" || msg.type === "pong") showAccepted(msg);
      else if (msg.type === "error") showNotice(msg.detail || "the server refused a message", true);
    },
    // The server released the input; keys held across a reconnect must be pressed again.
    onClose() { wasActive = false; releaseAll(); showSignal(0); },
  });

  function currentInput() {
    // Keys arrive only while the pad has focus; the gamepad counts while the page (or
    // the dashboard inside it) has focus and is visible.
    const focused = document.visibilityState === "visible" && document.hasFocus();
    let signal = 0;
    for (const k of held) signal += KEY_SIGN[k];
    signal = Math.max(-1, Math.min(1, signal));
    const gp = readGamepad();
    if (signal === 0 && focused) signal = gp.signal;
    const toggle = toggleQueued || (focused && gp.toggle);
    toggleQueued = false;
    return { signal, toggle };
  }

  function sendNow() {
    input.send({ signal: 0, toggle: false });
    wasActive = false;
    lastSentMs = performance.now();
    showSignal(0);
  }

  function tick() {
    const { signal, toggle } = currentInput();
    const now = performance.now();
    const active = signal !== 0 || toggle;
    if (active || wasActive) {
      // One last zero after activity, so the arm stops now, not at the deadman.
      input.send({ signal, toggle });
      lastSentMs = now;
    } else if (now - lastSentMs >= PING_EVERY_MS) {
      input.send({ type: "ping" });
      lastSentMs = now;
    }
    wasActive = active;
    showSignal(signal);
  }
  setInterval(tick, 1000 / SEND_HZ);

  // ---- display ---------------------------------------------------------------------------
  function bar(el, s) {
    const w = Math.min(1, Math.abs(s)) * 50;
    el.style.width = w + "%";
    el.style.left = (s >= 0 ? 50 : 50 - w) + "%";
  }

  function showSignal(s) {
    bar($("signal-bar"), s);
    $("signal-value").textContent = (s >= 0 ? "+" : "") + s.toFixed(2);
  }

  function showNotice(text, bad = false) {
    const n = $("input-notice");
    n.hidden = !text;
    n.textContent = text || "";
    n.className = bad ? "notice bad" : "notice";
  }

  function showAccepted(msg) {
    inputSource = msg.input_source;
    if (msg.accepted) showNotice("");
    else showNotice(`The arm follows “${msg.input_source}”, not this page. Press “Drive from this browser”.`);
    updateSourceButtons();
  }

  function updateSourceButtons() {
    const mine = inputSource === "browser";
    $("use-browser").disabled = mine;
    $("use-browser").textContent = mine ? "This browser is driving" : "Drive from this browser";
  }

  const jointName = (j) => String(j).replace(/_/g, " ");

  function speak(text) {
    if (!$("speak").checked || !("speechSynthesis" in window)) return;
    window.speechSynthesis.cancel();  // only the newest joint matters
    const u = new SpeechSynthesisUtterance(text);
    u.rate = 1.15;
    window.speechSynthesis.speak(u);
  }

  // The task line in the dashboard's words (app/live/dashboard/_status.py): one status.
  function targetLabel(t) {
    return { start: "start barrier", turn: "turn barrier" }[t] || `waypoint ${t}`;
  }

  function taskLine(s) {
    const t = s.task || {};
    const parts = [];
    const circuit = (t.circuit || 0) + (t.in_circuit ? 1 : 0);
    parts.push(`circuit ${circuit}` + (t.in_circuit ? "" : " (waiting for the start)"));
    if (t.target !== undefined && t.target !== null) parts.push(`target ${targetLabel(t.target)}`);
    if (t.holding) parts.push("holding");
    if (t.touching) parts.push("touching a wall");
    parts.push(`toggles ${t.toggles || 0}`);
    if (t.contacts !== undefined) parts.push(`contacts ${t.contacts}`);
    if (!s.running) parts.push("stopped");
    return `${t.name || ""}: ${parts.join(" · ")}`;
  }

  let faultShown = null;

  function showFault(fault, help) {
    const box = $("fault");
    box.hidden = !fault;
    if (!fault) { faultShown = null; return; }
    $("fault-title").textContent = "Fault: " + fault;
    if (help) $("fault-help").textContent = help;
    else if (faultShown !== fault) $("fault-help").textContent =
      "The arm stopped and holds still for safety. Make sure it is free, then press Reset fault.";
    faultShown = fault;
  }

  function showState(s) {
    $("attended").textContent = jointName(s.attended);
    if (lastAttended !== null && s.attended !== lastAttended) speak(jointName(s.attended));
    lastAttended = s.attended;
    const mode = $("mode");
    mode.textContent = String(s.mode).toUpperCase();
    mode.className = s.mode === "dpcc" ? "chip dpcc" : "chip";
    const engaged = $("engaged");
    engaged.textContent = s.dpcc_engaged ? "DPCC engaged" : "DPCC idle";
    engaged.className = s.dpcc_engaged ? "chip on" : "chip";
    const source = $("source");
    source.textContent = "input " + s.input_source;
    source.className = s.input_source === "browser" ? "chip mine" : "chip";
    if (s.input_source !== inputSource) {
      inputSource = s.input_source;
      updateSourceButtons();
      if (inputSource === "browser") showNotice("");
    }
    bar($("state-signal-bar"), Number(s.signal) || 0);
    $("task-line").textContent = taskLine(s);
    showFault(s.fault, null);
  }

  // ---- the session: what to do now, progress, fault help (GET /api/session, 2 Hz) ------------
  async function pollSession() {
    try {
      const r = await fetch("/api/session");
      if (r.ok) {
        const v = await r.json();
        $("next-step").textContent = v.next_step;
        const p = v.plan;
        $("progress").textContent = p ? `${p.progress} · ${p.participant} / ${p.session} · ${p.state}` : "";
        showFault(v.fault, v.fault_help);
      }
    } catch (e) { /* the state stream shows the connection */ }
    setTimeout(pollSession, 500);
  }
  pollSession();

  $("fault-reset").addEventListener("click", async () => {
    // A simulated arm has no hardware to fix: end its injected fault too (409 on a real arm).
    await fetch("/api/fault/clear-injected", { method: "POST" }).catch(() => null);
    const r = await fetch("/api/fault/reset", { method: "POST" }).catch(() => null);
    if (!r || !r.ok) { showNotice("Could not reset the fault: the API did not answer", true); return; }
    const v = await r.json();
    if (v.fault) showNotice(`The fault came back at once: ${v.fault}`, true);
    else showFault(null, null);
  });

  reconnecting(`${wsBase}/api/ws/state?hz=10`, $("conn-state"), { onMessage: showState });

  // ---- choosing the input source ----------------------------------------------------------
  async function setSource(source) {
    try {
      const r = await fetch("/api/settings", {
        method: "PATCH",
        headers: { "Content-Type": "application/json" },
        body: JSON.stringify({ input_source: source }),
      });
      if (!r.ok) {
        const body = await r.json().catch(() => ({}));
        const d = Array.isArray(body.detail) ? body.detail.map((e) => e.msg).join("; ") : body.detail;
        showNotice(`Could not select ${source}: ${d || r.status}`, true);
        return;
      }
      const s = await r.json();
      inputSource = s.input_source;
      showNotice("");
      updateSourceButtons();
    } catch (e) {
      showNotice(`Could not reach the API: ${e}`, true);
    }
  }
  $("use-browser").addEventListener("click", async () => { await setSource("browser"); pad.focus(); });
  $("use-sim").addEventListener("click", () => setSource("sim"));

  // ---- the dashboard iframe ----------------------------------------------------------------
  async function loadDashboard() {
    const note = $("dashboard-note");
    if (params.get("dashboard") === "off") {
      document.body.classList.add("no-dashboard");
      $("readout").hidden = false;  // no dashboard beside it: this page shows the status
      $("dashboard-link").hidden = true;
      return;
    }
    try {
      const h = await (await fetch("/api/health")).json();
      if (!h.viser_port) {
        note.hidden = false;
        note.textContent = "The dashboard is not running (the API reports no viser port).";
        return;
      }
      const url = `${location.protocol}//${location.hostname}:${h.viser_port}/`;
      $("dashboard").src = url;
      $("dashboard-link").href = url;
    } catch (e) {
      note.hidden = false;
      note.textContent = `Could not reach the API: ${e}`;
      setTimeout(loadDashboard, 2000);
    }
  }
  loadDashboard();
})();
