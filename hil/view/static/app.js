// The IC DDR HIL view: draws each snapshot the server pushes on /events (server-sent events).
// Hand-written, no library, nothing fetched but this server's own files.
"use strict";

const COLOURS = ["#c33", "#36c", "#393", "#a6c"];
let updates = 0;
let last = null;

function $(id) { return document.getElementById(id); }
function fmt(v, digits) { return v === null || v === undefined ? "-" : Number(v).toFixed(digits); }

function text(el, s) { if (el.textContent !== s) el.textContent = s; }

function drawArm(arm) {
  const c = $("arm"), g = c.getContext("2d");
  g.clearRect(0, 0, c.width, c.height);
  const scale = c.width / 2 / 0.7, ox = c.width / 2, oy = c.height / 2;
  g.strokeStyle = "#ccd"; g.lineWidth = 1;
  g.beginPath(); g.arc(ox, oy, 0.64 * scale, 0, 2 * Math.PI); g.stroke();
  g.beginPath(); g.moveTo(0, oy); g.lineTo(c.width, oy); g.moveTo(ox, 0); g.lineTo(ox, c.height); g.stroke();
  if (!arm) return;
  const px = (p) => [ox + p[0] * scale, oy - p[1] * scale];
  const e = px(arm.elbow), t = px(arm.tip);
  g.lineCap = "round"; g.lineWidth = 10;
  g.strokeStyle = COLOURS[0]; g.beginPath(); g.moveTo(ox, oy); g.lineTo(e[0], e[1]); g.stroke();
  g.strokeStyle = COLOURS[1]; g.beginPath(); g.moveTo(e[0], e[1]); g.lineTo(t[0], t[1]); g.stroke();
  g.fillStyle = "#222";
  for (const p of [[ox, oy], e, t]) { g.beginPath(); g.arc(p[0], p[1], 5, 0, 2 * Math.PI); g.fill(); }
  g.font = "12px sans-serif";
  g.fillText("tip (" + fmt(arm.tip[0], 3) + ", " + fmt(arm.tip[1], 3) + ") m", 6, c.height - 8);
}

// series: [[t_s, angle_deg, reference_deg|null, demand|null], ...] per node
function drawPlot(id, nodes, column, withReference, tEnd, window_s, gap_s) {
  const c = $(id), g = c.getContext("2d");
  const W = c.width, H = c.height, L = 50, B = 18;
  g.clearRect(0, 0, W, H);
  let lo = Infinity, hi = -Infinity;
  for (const n of nodes) for (const p of n.series) {
    for (const k of withReference ? [column, 2] : [column]) {
      const v = p[k]; if (v === null) continue; if (v < lo) lo = v; if (v > hi) hi = v;
    }
  }
  if (!isFinite(lo)) { lo = -1; hi = 1; }
  if (hi - lo < 1e-6) { lo -= 1; hi += 1; }
  const pad = 0.05 * (hi - lo); lo -= pad; hi += pad;
  const t0 = tEnd - window_s;
  const X = (t) => L + (t - t0) / window_s * (W - L - 4);
  const Y = (v) => 4 + (hi - v) / (hi - lo) * (H - B - 8);
  g.strokeStyle = "#ddd"; g.fillStyle = "#555"; g.font = "11px sans-serif"; g.lineWidth = 1;
  for (let i = 0; i <= 4; i++) {
    const v = lo + (hi - lo) * i / 4, y = Y(v);
    g.beginPath(); g.moveTo(L, y); g.lineTo(W, y); g.stroke();
    g.fillText(v.toFixed(Math.abs(hi - lo) < 10 ? 2 : 0), 2, y + 4);
  }
  g.fillText(fmt(t0, 1) + " s", L, H - 4); g.fillText(fmt(tEnd, 1) + " s", W - 50, H - 4);
  nodes.forEach((n, i) => {
    const line = (k, dash) => {
      g.setLineDash(dash); g.strokeStyle = COLOURS[i % COLOURS.length]; g.lineWidth = 1.5;
      g.beginPath(); let pen = false, tPrev = -Infinity;
      for (const p of n.series) {
        // no line across a gap: frames the view dropped, or a reference that ended
        if (p[k] === null || p[0] - tPrev > gap_s) pen = false;
        tPrev = p[0];
        if (p[k] === null) continue;
        const x = X(p[0]), y = Y(p[k]);
        if (pen) g.lineTo(x, y); else g.moveTo(x, y);
        pen = true;
      }
      g.stroke(); g.setLineDash([]);
    };
    line(column, []);
    if (withReference) line(2, [4, 3]);
    g.fillStyle = COLOURS[i % COLOURS.length];
    g.fillText("axis " + n.node + (withReference ? " (dashed: reference)" : ""), L + 8 + 170 * i, 14);
  });
  c.dataset.tEnd = String(tEnd);
  c.dataset.points = String(nodes.reduce((s, n) => s + n.series.length, 0));
}

function renderNodes(s) {
  const body = $("nodes").tBodies[0];
  while (body.rows.length > s.nodes.length) body.deleteRow(-1);
  s.nodes.forEach((n, i) => {
    const row = body.rows[i] || body.insertRow();
    row.dataset.node = n.node;
    while (row.cells.length < 5) row.insertCell();
    const cells = [String(n.node), n.nmt, n.drive, n.mode, fmt(n.angle_deg, 2)];
    cells.forEach((v, k) => text(row.cells[k], v));
    row.cells[1].className = "nmt";
    row.cells[2].className = "drive state-" + n.drive;
  });
  text($("master-nmt"), s.master_nmt);
}

function renderLoad(load) {
  const box = $("load");
  const rows = [["all", load.total]].concat(Object.entries(load.by_sender).map(
    ([k, v]) => [k === "master" ? "master" : "axis " + k, v]));
  box.replaceChildren(...rows.map(([name, v]) => {
    const r = document.createElement("div"); r.className = "barrow";
    const a = document.createElement("span"); a.textContent = name;
    const bb = document.createElement("span"); bb.className = "barbox";
    const bar = document.createElement("div"); bar.className = "bar";
    bar.style.width = Math.min(100, 100 * v).toFixed(1) + "%"; bb.appendChild(bar);
    const p = document.createElement("span"); p.textContent = (100 * v).toFixed(1) + " %";
    r.append(a, bb, p); return r;
  }));
}

function renderTiming(s) {
  const rows = [["SDO round trip [ms]", s.sdo_round_trip_ms]];
  for (const n of s.nodes) rows.push(["axis " + n.node + " SYNC to FEEDBACK [ms]", n.sync_to_feedback_ms]);
  const body = $("timing").tBodies[0];
  const html = [["", "last", "mean", "max"]].concat(rows.map(([k, v]) =>
    [k, fmt(v.last, 3), fmt(v.mean, 3), fmt(v.max, 3)]));
  for (const n of s.nodes) html.push(["axis " + n.node + " heartbeat jitter [ms]", fmt(n.heartbeat_jitter_ms, 3), "", ""]);
  while (body.rows.length > html.length) body.deleteRow(-1);
  html.forEach((r, i) => {
    const row = body.rows[i] || body.insertRow();
    while (row.cells.length < 4) row.insertCell();
    r.forEach((v, k) => text(row.cells[k], v));
  });
}

function renderLines(id, lines) {
  const ul = $(id);
  ul.replaceChildren(...lines.slice().reverse().map((l) => {
    const li = document.createElement("li"); li.textContent = l; return li;
  }));
}

// one injection or clear of a live rig: {n, t_s, tick, command, kind, params, window_s, open_ended}
function injectionLine(e) {
  const head = "#" + e.n + " " + fmt(e.t_s, 6) + " s ";
  if (e.command !== "inject") return head + e.command + ": every injected fault removed";
  const args = Object.entries(e.params).map(([k, v]) => k + "=" + JSON.stringify(v)).join(" ");
  const w = e.window_s;
  // no --until: open-ended (a one-shot kind such as a stall acts once at its start)
  const win = !w ? "" : e.open_ended ? " from " + fmt(w[0], 6) + " s, no end given"
    : " window " + fmt(w[0], 6) + " .. " + fmt(w[1], 6) + " s";
  return head + "inject " + e.kind + (args ? " " + args : "") + win;
}

function render(s) {
  last = s;
  updates += 1;
  document.body.dataset.updates = String(updates);
  text($("source"), s.source);
  text($("time"), fmt(s.t_s, 3));
  text($("frames"), String(s.frames));
  text($("dropped"), String(s.dropped));
  text($("malformed"), String(s.malformed));
  const st = $("status");
  text(st, s.done ? "finished" : "live"); st.className = "status " + (s.done ? "done" : "live");
  drawArm(s.arm);
  renderNodes(s);
  drawPlot("plot-angles", s.nodes, 1, true, s.t_s, s.window_s, s.gap_s);
  drawPlot("plot-demand", s.nodes, 3, false, s.t_s, s.window_s, s.gap_s);
  renderLoad(s.load);
  renderTiming(s);
  renderLines("emcy", s.emcy.map((e) => fmt(e.t_s, 4) + " axis " + e.node + " " + e.error_code +
    " reg " + e.error_register + " " + e.fault + " info " + e.info));
  renderLines("sdo", s.sdo);
  renderLines("injections", (s.injections || []).map(injectionLine));
  text($("trace"), ($("cyclic").checked ? s.trace : s.events).slice().reverse().join("\n"));
}

function connect() {
  const es = new EventSource("/events");
  es.onmessage = (e) => render(JSON.parse(e.data));
  es.onerror = () => { const st = $("status"); text(st, "reconnecting"); st.className = "status"; };
}

window.addEventListener("DOMContentLoaded", () => {
  $("cyclic").addEventListener("change", () => { if (last) render(last); });
  drawArm(null);
  connect();
});
