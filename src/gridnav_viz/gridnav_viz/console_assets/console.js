// The lab console's page: one WebSocket to the console node, sections of JSON in, controls out.
// Everything it draws comes from the node (gridnav_viz.console_model); it fetches nothing else.
"use strict";

const SVG = "http://www.w3.org/2000/svg";
const $ = (id) => document.getElementById(id);
// What tests and the benchmark read: frames drawn, clicks with their times, the replies.
const stats = window.gridnavConsole = {frames: 0, framesReceived: 0, lastFrame: null, frameLog: [],
                                       clicks: [], replies: [], sections: {}, connected: false};
let socket = null;
let nextId = 1;
let meta = null;
let armedUntil = 0;

// ------------------------------------------------------------------ the socket
function connect() {
  setLink("connecting");
  socket = new WebSocket(`ws://${location.host}/ws`);
  socket.binaryType = "arraybuffer";
  socket.onopen = () => { stats.connected = true; setLink("open"); };
  socket.onclose = (event) => {
    stats.connected = false;
    // A refused handshake (the console restarted with a new token, or the cookie is gone) closes at once.
    setLink(event.code === 1006 && !stats.everOpened ? "refused" : "closed");
    setTimeout(connect, 1000);
  };
  socket.onmessage = (event) => {
    stats.everOpened = true;
    if (typeof event.data === "string") onText(JSON.parse(event.data));
    else onFrame(event.data);
  };
}

function setLink(state) {
  const el = $("link");
  el.dataset.link = state;
  el.textContent = state === "refused" ? "needs the token: open the URL the console printed" : state;
}

function send(control) {
  const id = nextId++;
  if (!socket || socket.readyState !== WebSocket.OPEN) {
    showReply({control, success: false, message: "not connected to the console"});
    return id;
  }
  socket.send(JSON.stringify({type: "control", control, id}));
  return id;
}

function onText(msg) {
  if (msg.type === "sections") {
    for (const [name, value] of Object.entries(msg.sections)) {
      stats.sections[name] = value;
      (RENDER[name] || (() => {}))(value);
    }
  } else if (msg.type === "reply") {
    msg.receivedAt = performance.timeOrigin + performance.now();
    stats.replies.push(msg);
    showReply(msg);
  }
}

function showReply(msg) {
  const el = $("reply");
  el.textContent = `${msg.control}: ${msg.success ? "" : "refused: "}${msg.message || (msg.success ? "done" : "")}`;
  el.className = "reply" + (msg.success ? " ok" : "");
}

// ------------------------------------------------------------------ the camera
let decoding = false;
let waiting = null;   // the newest frame that came while one was being decoded

function onFrame(buffer) {
  stats.framesReceived += 1;
  if (decoding) { waiting = buffer; return; }   // draw the newest, never a backlog
  decode(buffer);
}

function decode(buffer) {
  decoding = true;
  const view = new DataView(buffer);
  const number = view.getUint32(0, true), stamp = view.getFloat64(4, true);
  createImageBitmap(new Blob([new Uint8Array(buffer, 12)], {type: "image/jpeg"})).then((bitmap) => {
    const canvas = $("camera");
    if (canvas.width !== bitmap.width || canvas.height !== bitmap.height) {
      canvas.width = bitmap.width; canvas.height = bitmap.height;
    }
    canvas.getContext("2d").drawImage(bitmap, 0, 0);
    bitmap.close();
    if (stats.lastFrame !== number) {
      stats.frames += 1;
      stats.lastFrame = number;
      stats.frameLog.push([number, stamp, performance.timeOrigin + performance.now()]);
      if (stats.frameLog.length > 2000) stats.frameLog.splice(0, 1000);
    }
  }).catch(() => {}).finally(() => {
    decoding = false;
    if (waiting) { const next = waiting; waiting = null; decode(next); }
  });
}

setInterval(() => {   // the rate drawn over the last 2 s
  const now = performance.timeOrigin + performance.now();
  const recent = stats.frameLog.filter((f) => now - f[2] <= 2000).length;
  $("camera-rate").textContent = `${(recent / 2).toFixed(1)} frames/s`;
  renderAges();
}, 500);

// ------------------------------------------------------------------ drawing
function el(tag, attrs = {}, parent = null) {
  const node = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, v);
  if (parent) parent.appendChild(node);
  return node;
}

function fmt(value, digits = 3) {
  return value === null || value === undefined ? "-" : Number(value).toFixed(digits);
}

const RENDER = {
  meta(m) {
    meta = m;
    $("grid").setAttribute("viewBox", `0 0 ${m.cols} ${m.rows}`);
    $("grid").style.aspectRatio = `${m.cols} / ${m.rows}`;
    const cells = $("cells");
    if (cells.childElementCount !== m.rows * m.cols) {
      cells.replaceChildren();
      for (let r = 0; r < m.rows; r++) for (let c = 0; c < m.cols; c++) {
        el("rect", {x: c, y: r, width: 1, height: 1, class: "cell", "data-r": r, "data-c": c}, cells);
      }
    }
    $("next_episode").hidden = !m.reset_available;
    if (stats.sections.grid) RENDER.grid(stats.sections.grid);
    if (stats.sections.status) RENDER.status(stats.sections.status);
  },

  grid(g) {
    if (!meta) return;
    const obstacles = new Set(g.obstacles.map(([r, c]) => `${r},${c}`));
    const goal = new Set(g.goal.map(([r, c]) => `${r},${c}`));
    const agent = g.agent ? `${g.agent[0]},${g.agent[1]}` : null;
    for (const rect of $("cells").children) {
      const key = `${rect.dataset.r},${rect.dataset.c}`;
      rect.classList.toggle("obstacle", obstacles.has(key));
      rect.classList.toggle("goal", goal.has(key));
      rect.classList.toggle("agent", key === agent);
    }
    $("grid-info").textContent = g.known ? `${g.obstacles.length} obstacles, agent at ${g.agent ? g.agent.join(", ") : "-"}`
                                         : "no grid state yet";
    $("grid").dataset.known = g.known;
  },

  robot(r) {
    const robot = $("robot"), action = $("robot-action");
    if (!r.position) { robot.setAttribute("visibility", "hidden"); action.setAttribute("visibility", "hidden"); }
    else {
      const {x, y, theta} = r.position;
      robot.setAttribute("visibility", "visible");
      robot.setAttribute("transform", `translate(${x} ${y})`);
      const facing = $("robot-facing");
      if (theta === null) facing.setAttribute("visibility", "hidden");
      else {   // theta: clockwise from north (up on the page)
        facing.setAttribute("visibility", "visible");
        facing.setAttribute("x2", 0.45 * Math.sin(theta));
        facing.setAttribute("y2", -0.45 * Math.cos(theta));
      }
      if (r.action && meta) {
        const [dr, dc] = meta.deltas[r.action.action];
        const n = Math.hypot(dr, dc);
        action.setAttribute("visibility", "visible");
        action.setAttribute("x1", x); action.setAttribute("y1", y);
        action.setAttribute("x2", x + 0.7 * dc / n); action.setAttribute("y2", y + 0.7 * dr / n);
      } else action.setAttribute("visibility", "hidden");
    }
    renderQ(r.q);
  },

  path(p) {
    $("path").setAttribute("points", p.points.map(([x, y]) => `${x},${y}`).join(" "));
  },

  episodes(e) {
    $("episode-count").textContent = e.count;
    $("episodes-source").textContent = `from the ${e.source}`;
    $("success-rate").textContent = e.success_rate === null ? "-" : `${(100 * e.success_rate).toFixed(0)}%`;
    $("mean-ratio").textContent = fmt(e.mean_ratio);
    $("outcomes").textContent = Object.entries(e.outcomes).map(([o, n]) => `${o} ${n}`).join(" · ");
    const strip = $("outcome-strip");
    strip.replaceChildren();
    const shown = e.history.slice(-100);
    shown.forEach((rec, i) => el("rect", {x: i, y: 0, width: 0.9, height: 6, class: `o-${rec.outcome}`}, strip));
    strip.setAttribute("viewBox", `0 0 ${Math.max(shown.length, 20)} 6`);
    const ratios = e.history.filter((rec) => rec.ratio !== null).slice(-100);
    $("ratio-line").setAttribute("points", line(ratios.map((rec, i) => [i, rec.ratio]), 30, 1.0, 1.6));
    $("ratio-chart").setAttribute("viewBox", `0 0 ${Math.max(ratios.length - 1, 1)} 30`);
  },

  training(t) {
    const evals = t.evals.filter((row) => row.accuracy !== null);
    const last = evals[evals.length - 1];
    const progress = t.progress;
    const parts = [];
    if (last) parts.push(`test accuracy ${(100 * last.accuracy).toFixed(1)}% at episode ${last.episodes}`);
    if (progress) parts.push(`episode ${progress.episodes}, epsilon ${fmt(progress.epsilon, 2)}`);
    if (t.done) parts.push("done");
    $("training-info").textContent = parts.join("; ") || "no trainer/progress yet";
    const xmax = Math.max(1, ...evals.map((row) => row.episodes));
    $("accuracy-line").setAttribute("points", evals.map((row) => `${100 * row.episodes / xmax},${40 - 40 * row.accuracy}`).join(" "));
  },

  nodes(n) {
    stats.nodesNow = n.now;
    const body = $("nodes").tBodies[0];
    body.replaceChildren();
    for (const node of n.nodes) {
      const tr = document.createElement("tr");
      tr.dataset.node = node.name;
      tr.dataset.at = node.at;
      for (const [text, cls] of [[node.name, ""], [node.level_name, "level"], [node.message, ""], ["", "age"]]) {
        const td = document.createElement("td");
        td.textContent = text;
        if (cls) td.className = cls;
        if (cls === "level") td.dataset.level = node.level_name;
        tr.appendChild(td);
      }
      body.appendChild(tr);
    }
    stats.nodesReceivedAt = Date.now() / 1000;
    renderAges();
  },

  status(s) {
    const badge = $("bridge-status");
    badge.textContent = s.bridge === null ? "no bridge heard" : s.bridge;
    badge.dataset.status = s.bridge || "";
    const agent = $("agent-status");
    agent.textContent = s.agent_paused === null ? "?" : s.agent_paused ? "paused" : "running";
    agent.dataset.agent = s.agent_paused === null ? "" : s.agent_paused ? "paused" : "running";
    const release = $("release");
    release.disabled = !s.estop;
    if (!s.estop) disarm();
  },

  controls(c) {
    const list = $("control-log");
    list.replaceChildren();
    for (const entry of c.log.slice().reverse()) {
      const li = document.createElement("li");
      li.className = entry.success ? "done" : "refused";
      li.textContent = `${new Date(entry.at * 1000).toLocaleTimeString()} ${entry.control}: ` +
                       `${entry.success ? "" : "refused: "}${entry.message}`;
      list.appendChild(li);
    }
  },
};

function line(points, height, lo, hi) {
  return points.map(([x, y]) => `${x},${height - height * (Math.min(Math.max(y, lo), hi) - lo) / (hi - lo)}`).join(" ");
}

function renderAges() {
  if (stats.nodesReceivedAt === undefined) return;
  const now = stats.nodesNow + (Date.now() / 1000 - stats.nodesReceivedAt);   // the node's clock
  for (const tr of $("nodes").tBodies[0].rows) {
    const age = Math.max(0, now - Number(tr.dataset.at));
    tr.querySelector(".age").textContent = `${age.toFixed(0)} s`;
    tr.classList.toggle("stale", age > 5);   // about once a second is what every node reports
  }
}

let shownQ = null;

function renderQ(q) {
  const key = JSON.stringify(q);
  if (key === shownQ) return;   // the pose changes 15 times a second, the Q-values once a move
  shownQ = key;
  const bars = $("q-bars"), body = $("q-table").tBodies[0];
  bars.replaceChildren(); body.replaceChildren();
  $("q-greedy").textContent = q && q.greedy !== null ? `best ${q.headings[q.greedy]}` : "";
  if (!q || !meta) return;
  const known = q.q.filter((v) => v !== null);
  const lo = Math.min(...known), hi = Math.max(...known);
  q.q.forEach((value, k) => {
    const [dr, dc] = meta.deltas[k];
    const n = Math.hypot(dr, dc);
    const size = value === null ? 0 : hi > lo ? 0.2 + 0.6 * (value - lo) / (hi - lo) : 0.5;
    el("line", {x1: 0, y1: 0, x2: size * dc / n, y2: size * dr / n, class: k === q.greedy ? "greedy" : ""}, bars);
    el("text", {x: 1.02 * dc / n, y: 1.02 * dr / n}, bars).textContent = q.headings[k];
    const tr = document.createElement("tr");
    for (const text of [q.headings[k], fmt(value)]) {
      const td = document.createElement("td"); td.textContent = text; tr.appendChild(td);
    }
    body.appendChild(tr);
  });
}

// ------------------------------------------------------------------ the controls
function disarm() {
  armedUntil = 0;
  const release = $("release");
  release.classList.remove("armed");
  release.textContent = "Release";
}

function control(id, handler) {
  $(id).addEventListener("click", (event) => {
    // The moment of the click, on the wall clock the console's benchmark compares with the serial line.
    stats.clicks.push({control: id, at: performance.timeOrigin + event.timeStamp});
    handler(event);
  });
}

control("estop", () => send("estop"));
// A release is two deliberate clicks: the first arms it for 5 s, the second sends it.
control("release", () => {
  const release = $("release");
  if (Date.now() < armedUntil) {
    disarm();
    send("release");
  } else {
    armedUntil = Date.now() + 5000;
    release.classList.add("armed");
    release.textContent = "Click again to release";
    setTimeout(() => { if (Date.now() >= armedUntil) disarm(); }, 5100);
  }
});
control("pause", () => send("pause"));
control("resume", () => send("resume"));
control("next_episode", () => send("next_episode"));
// Space stops, as in bringup's terminal, wherever the focus is: a focused button (Resume, say)
// must not take the Space that a person pressed to stop the robot (buttons act on Space's keyup).
document.addEventListener("keydown", (event) => {
  if (event.code !== "Space") return;
  event.preventDefault();
  event.stopPropagation();
  if (!event.repeat) $("estop").click();
}, true);
document.addEventListener("keyup", (event) => {
  if (event.code === "Space") { event.preventDefault(); event.stopPropagation(); }
}, true);

connect();
