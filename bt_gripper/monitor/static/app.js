// The monitor page: one websocket from the server, the tree, plots, tactile image and log.
import { Plot } from "/static/plot.js";

const $ = (id) => document.getElementById(id);
// The run's token, from the URL the terminal printed: sent with every control and the stream.
const token = new URLSearchParams(location.search).get("token") || "";
const STATUS_WORDS = { RUNNING: "running", SUCCESS: "succeeded", FAILURE: "failed", INVALID: "idle" };
let hello = null;
let rows = [];
let col = {};
let dirty = false;
let ws = null;

const plots = {};
window.monitorPlots = plots; // the browser test reads the plots' tick labels

function note(text) { $("note").textContent = text; }

function makePlots(columns) {
  col = Object.fromEntries(columns.map((c, i) => [c, i]));
  plots.area = new Plot($("plot-area"), {
    yLabel: "px",
    band: { center: col.c_desired_px, rel: 0.05, color: "rgba(46,157,72,0.18)" },
    lines: [
      { label: "contact area", color: "#1f6fd1", y: col.area_px },
      { label: "c_desired", color: "#2e9d48", y: col.c_desired_px, dash: [4, 3] },
    ],
  });
  plots.width = new Plot($("plot-width"), {
    yLabel: "mm",
    lines: [
      { label: "width", color: "#1f6fd1", y: col.width_mm },
      { label: "MPC target", color: "#d2691e", y: col.target_width_mm, dash: [4, 3] },
    ],
  });
  plots.fingers = new Plot($("plot-fingers"), {
    yLabel: "mm", y2: { label: "deg" },
    lines: [
      { label: "left mm", color: "#1f6fd1", y: col.left_mm },
      { label: "right mm", color: "#7aa9e8", y: col.right_mm },
      { label: "left deg", color: "#c0392b", y: col.left_deg, axis: 2, dash: [4, 3] },
      { label: "right deg", color: "#e69a8f", y: col.right_deg, axis: 2, dash: [4, 3] },
    ],
  });
}

function buildTree(nodes) {
  const ul = $("tree");
  ul.innerHTML = "";
  for (const n of nodes) {
    const li = document.createElement("li");
    li.dataset.path = n.path;
    li.dataset.status = "INVALID";
    li.style.paddingLeft = 4 + n.depth * 14 + "px";
    const what = n.skill ? n.skill : n.kind;
    li.innerHTML = `<span class="st"></span><span class="name"></span><span class="kind"></span><span class="fb"></span>`;
    li.querySelector(".name").textContent = n.name;
    li.querySelector(".kind").textContent = what !== n.name ? what : "";
    li.title = n.path;
    ul.appendChild(li);
  }
}

function onState(s) {
  $("tick").textContent = String(s.tick);
  $("tree-time").textContent = s.t.toFixed(3);
  $("tick").dataset.tick = String(s.tick);
  $("tree-time").dataset.t = String(s.t);
  const running = new Set(s.running);
  for (const li of $("tree").children) {
    const p = li.dataset.path;
    const status = s.status[p] || "INVALID";
    const feedback = s.feedback[p] || "";
    li.dataset.status = status;
    li.classList.toggle("on-path", running.has(p));
    const fb = li.querySelector(".fb");
    fb.textContent = feedback;
    fb.title = feedback; // a row is cut at the panel's edge: the whole text on hover
    li.title = `${p}: ${STATUS_WORDS[status] || status}` + (feedback ? `\n${feedback}` : "");
  }
  const bb = $("blackboard");
  bb.innerHTML = "";
  for (const [k, v] of Object.entries(s.blackboard)) {
    const tr = bb.insertRow();
    tr.insertCell().textContent = k;
    tr.insertCell().textContent = typeof v === "string" ? v : JSON.stringify(v);
  }
  const badge = $("run-state");
  badge.className = "badge";
  if (s.ended) { badge.textContent = "ended: " + s.outcome; badge.classList.add("ended"); }
  else if (s.mode === "replay") { badge.textContent = "replay"; badge.classList.add("ended"); }
  else if (s.paused) { badge.textContent = s.held ? "paused" : "pausing"; badge.classList.add("paused"); }
  else { badge.textContent = "running"; badge.classList.add("live"); }
  badge.dataset.paused = String(!!s.paused);
  badge.dataset.held = String(!!s.held); // the run waits at this tick
  const live = hello && hello.mode === "live" && hello.controls && !s.ended;
  for (const id of ["btn-pause", "btn-step", "btn-continue", "btn-halt"]) $(id).disabled = !live;
}

function onLog(m) {
  const ol = $("log");
  if (m.reset) ol.innerHTML = "";
  for (const e of m.items) {
    const li = document.createElement("li");
    li.className = e.kind;
    li.innerHTML = `<span class="t"></span><span class="k"></span><span class="x"></span>`;
    li.querySelector(".t").textContent = e.t.toFixed(2) + " s";
    li.querySelector(".k").textContent = e.kind;
    li.querySelector(".x").textContent = e.text;
    ol.appendChild(li);
  }
}

function onTactile(m) {
  const img = $("tactile");
  if (m.jpg) img.src = "data:image/jpeg;base64," + m.jpg; else img.removeAttribute("src");
  img.dataset.seq = String(m.seq);
  $("tactile-info").textContent = m.jpg
    ? `t = ${m.t.toFixed(2)} s` + (m.area_px !== null ? `, contact ${m.area_px} px` : "") : "no frame yet";
}

function connect() {
  const proto = location.protocol === "https:" ? "wss" : "ws";
  ws = new WebSocket(`${proto}://${location.host}/ws` + (token ? `?token=${encodeURIComponent(token)}` : ""));
  ws.onmessage = (ev) => {
    const m = JSON.parse(ev.data);
    if (m.type === "hello") {
      hello = m;
      $("tree-name").textContent = m.tree;
      $("mode").textContent = m.mode === "replay" ? "replay" : `live, ${m.rate_hz} Hz`;
      buildTree(m.nodes);
      makePlots(m.columns);
      if (m.mode === "replay") {
        $("controls").hidden = true;
        $("replay").hidden = false;
        const s = $("slider");
        s.max = String(m.duration_s);
        s.step = String(1 / m.rate_hz);
        s.value = String(m.duration_s);
      }
    } else if (m.type === "state") onState(m);
    else if (m.type === "series") { rows = m.reset ? m.rows : rows.concat(m.rows); dirty = true; }
    else if (m.type === "log") onLog(m);
    else if (m.type === "tactile") onTactile(m);
  };
  ws.onclose = (ev) => {
    const badge = $("run-state");
    if (!badge.textContent.startsWith("ended")) { badge.textContent = "disconnected"; badge.className = "badge"; }
    if (ev.reason) note(`the server closed the stream: ${ev.reason}`);
    else if (!hello) note("the server refused the stream or is gone: open the URL printed in the terminal");
    for (const id of ["btn-pause", "btn-step", "btn-continue", "btn-halt"]) $(id).disabled = true;
  };
}

async function control(action) {
  let r;
  try {
    r = await fetch("/api/control", {
      method: "POST",
      // a custom header: another site's page could not even send it without asking first
      headers: { "Content-Type": "application/json", "X-Monitor-Token": token },
      body: JSON.stringify({ action }),
    });
  } catch (e) {
    note("the monitor does not answer (the run has ended?)");
    return;
  }
  if (r.ok) { note(""); return; }
  let why = r.statusText;
  try { why = (await r.json()).error || why; } catch (e) { /* not JSON: the status says it */ }
  note(`${action}: ${why}`);
}

$("btn-pause").onclick = () => control("pause");
$("btn-step").onclick = () => control("step");
$("btn-continue").onclick = () => control("continue");
$("btn-halt").onclick = () => { if (confirm("Halt the tree and safe-stop the robot?")) control("halt"); };

// replay: the slider scrubs; Play moves it at real time
let seekTimer = null;
$("slider").oninput = () => {
  clearTimeout(seekTimer);
  seekTimer = setTimeout(() => ws.send(JSON.stringify({ seek: Number($("slider").value) })), 60);
};
let playing = null;
$("btn-play").onclick = () => {
  if (playing) { clearInterval(playing); playing = null; $("btn-play").textContent = "Play"; return; }
  const s = $("slider");
  if (Number(s.value) >= Number(s.max)) s.value = "0";
  $("btn-play").textContent = "Stop";
  playing = setInterval(() => {
    const v = Math.min(Number(s.max), Number(s.value) + 0.2);
    s.value = String(v);
    ws.send(JSON.stringify({ seek: v }));
    if (v >= Number(s.max)) $("btn-play").click();
  }, 200);
};

function frame() {
  if (dirty && plots.area) {
    for (const p of Object.values(plots)) { p.setRows(rows); p.draw(); }
    dirty = false;
  }
  requestAnimationFrame(frame);
}
requestAnimationFrame(frame);
if (!token) note("this URL has no token: the controls need the URL printed in the terminal");
connect();
