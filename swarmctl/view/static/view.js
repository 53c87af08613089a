// swarmctl view: draws the snapshots pushed on /events. Read-only: it only listens.
// Every string from the mission or the vehicles goes in through textContent or
// setAttribute on a fixed attribute name, never as markup.
"use strict";

const SVG = "http://www.w3.org/2000/svg";
const LABEL_ALL_STOPS = 60;     // above this many targets, label every 10th
const LABEL_ALL_UAVS = 16;      // above this many vehicles, names only in tooltips
const $ = (id) => document.getElementById(id);

function el(tag, attrs, text) {
  const node = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs || {})) node.setAttribute(k, String(v));
  if (text !== undefined) node.textContent = text;
  return node;
}

function withTitle(node, text) {
  node.appendChild(el("title", {}, text));
  return node;
}

function setText(node, text) {
  if (node.textContent !== text) node.textContent = text;
}

function fixed(v, digits) {
  return v === null || v === undefined ? "-" : Number(v).toFixed(digits);
}

function ms(v) {
  return v === null || v === undefined ? "-" : (v * 1000).toFixed(1);
}

function colour(sysid) {
  return `hsl(${(sysid * 137.508) % 360}, 70%, 60%)`;
}

// ---- the map ------------------------------------------------------------------------------

function bounds(doc) {
  let [e0, e1, n0, n1] = [0, 0, 0, 0];
  const grow = (e, n) => {
    if (e === null || n === null) return;
    e0 = Math.min(e0, e); e1 = Math.max(e1, e); n0 = Math.min(n0, n); n1 = Math.max(n1, n);
  };
  for (const s of doc.route.stops) grow(s.east_m, s.north_m);
  for (const v of doc.vehicles) {
    grow(v.east_m, v.north_m);
    for (const [e, n] of v.track) grow(e, n);
  }
  const size = Math.max(e1 - e0, n1 - n0, 100);
  const pad = size * 0.06;
  return { x: e0 - pad, y: -n1 - pad, w: e1 - e0 + 2 * pad, h: n1 - n0 + 2 * pad,
           size: size + 2 * pad };
}

function niceStep(size) {
  const raw = size / 6;
  const p = Math.pow(10, Math.floor(Math.log10(raw)));
  return [1, 2, 5, 10].map((k) => k * p).find((s) => s >= raw);
}

function drawGrid(box) {
  const g = $("grid");
  g.replaceChildren();
  const step = niceStep(box.size);
  for (let x = Math.ceil(box.x / step) * step; x <= box.x + box.w; x += step)
    g.appendChild(el("line", { class: "gridline", x1: x, x2: x, y1: box.y, y2: box.y + box.h }));
  for (let y = Math.ceil(box.y / step) * step; y <= box.y + box.h; y += step)
    g.appendChild(el("line", { class: "gridline", x1: box.x, x2: box.x + box.w, y1: y, y2: y }));
  setText($("scale"), `grid ${step >= 1000 ? step / 1000 + " km" : step + " m"}; east right, ` +
          "north up, from home (red square)");
}

function drawRoute(doc, box) {
  const stops = doc.route.stops;
  const font = box.size / 60;
  const r = box.size / 160;
  const path = ["M0 0", ...stops.map((s) => `L${s.east_m} ${-s.north_m}`), "Z"].join(" ");
  $("route").replaceChildren(el("path", { class: "route", d: path }));
  const g = $("stops");
  g.replaceChildren(el("rect", { class: "home", x: -r * 1.3, y: -r * 1.3, width: r * 2.6,
                                 height: r * 2.6 }));
  const labelAll = stops.length <= LABEL_ALL_STOPS;
  for (const s of stops) {
    const reached = s.reached_s !== null;
    const tip = `${s.order}. ${s.id}: ${s.task_gb} GB, ` +
                (reached ? `reached at t = ${s.reached_s} s` : "not reached yet");
    g.appendChild(withTitle(el("circle", { class: "stop" + (reached ? " reached" : ""),
                                           cx: s.east_m, cy: -s.north_m, r: r }), tip));
    if (labelAll || s.order % 10 === 0 || s.order === 1)
      g.appendChild(el("text", { class: "stop-label", x: s.east_m + r * 1.2,
                                 y: -s.north_m - r * 1.2, "font-size": font },
                       `${s.order} ${labelAll ? s.id : ""}`.trim()));
  }
}

function drawFleet(doc, box) {
  const tracks = $("tracks");
  const fleet = $("fleet");
  tracks.replaceChildren();
  fleet.replaceChildren();
  const size = box.size / 70;
  const font = box.size / 65;
  const labelAll = doc.vehicles.length <= LABEL_ALL_UAVS;
  for (const v of doc.vehicles) {
    if (v.track.length > 1)
      tracks.appendChild(el("polyline", {
        class: "track", stroke: colour(v.sysid),
        points: v.track.map(([e, n]) => `${e},${-n}`).join(" ") }));
    if (v.east_m === null) continue;
    const x = v.east_m, y = -v.north_m;
    const heading = v.heading_deg === null ? 0 : v.heading_deg;
    const s = v.role === "leader" ? size * 1.4 : size;
    const uav = el("path", {
      class: "uav" + (v.lost ? " lost" : ""), fill: colour(v.sysid), "data-sysid": v.sysid,
      d: `M0 ${-s} L${s * 0.6} ${s * 0.7} L0 ${s * 0.35} L${-s * 0.6} ${s * 0.7} Z`,
      transform: `translate(${x} ${y}) rotate(${heading})` });
    fleet.appendChild(withTitle(uav, `sysid ${v.sysid} (${v.role}): ${v.mode}, ` +
      `${v.status}, link ${v.link}, battery ${fixed(v.battery_pct, 0)} %, ` +
      `heading ${fixed(v.heading_deg, 0)} deg`));
    if (v.lost) {
      const k = s * 1.3;
      fleet.appendChild(el("path", { class: "lost-mark", "stroke-width": 2.5 * box.px,
        d: `M${x - k} ${y - k} L${x + k} ${y + k} M${x - k} ${y + k} L${x + k} ${y - k}` }));
    }
    if (labelAll || v.role === "leader" || v.lost)
      fleet.appendChild(el("text", { class: "uav-label", x: x + s, y: y - s,
                                     "font-size": font }, String(v.sysid)));
  }
}

// Stroke widths in screen pixels, set in map units (metres per pixel) on each layer.
const STROKES = { grid: 1, route: 1.5, tracks: 1, stops: 0.5, fleet: 0.6 };

function drawMap(doc) {
  const box = bounds(doc);
  const svg = $("map");
  svg.setAttribute("viewBox", `${box.x} ${box.y} ${box.w} ${box.h}`);
  box.px = Math.max(box.w / (svg.clientWidth || 1), box.h / (svg.clientHeight || 1));
  for (const [layer, width] of Object.entries(STROKES))
    $(layer).setAttribute("stroke-width", width * box.px);
  $("route").setAttribute("stroke-dasharray", `${6 * box.px} ${4 * box.px}`);
  drawGrid(box);
  drawRoute(doc, box);
  drawFleet(doc, box);
}

// ---- the tables ---------------------------------------------------------------------------

function keyedRow(tbody, key, attr, columns) {
  let row = tbody.querySelector(`tr[${attr}="${CSS.escape(key)}"]`);
  if (row === null) {
    row = document.createElement("tr");
    row.setAttribute(attr, key);
    for (const name of columns) {
      const td = document.createElement("td");
      td.className = name;
      row.appendChild(td);
    }
    tbody.appendChild(row);
  }
  return row;
}

function cell(row, name, text, state) {
  const td = row.querySelector(`td.${name}`);
  setText(td, text);
  const cls = name + (state ? ` ${name}-${state}` : "") +
              (["sysid", "mode", "target", "status", "task", "pipeline"].includes(name) ? " text" : "");
  if (td.className !== cls) td.className = cls;
}

const VEHICLE_COLUMNS = ["sysid", "mode", "target", "items", "battery", "link", "bus", "status"];

function drawVehicles(doc) {
  const tbody = $("vehicles").tBodies[0];
  for (const v of doc.vehicles) {
    const row = keyedRow(tbody, String(v.sysid), "data-sysid", VEHICLE_COLUMNS);
    row.className = v.lost ? "lost" : (v.failsafe ? "failsafe" : "");
    cell(row, "sysid", `${v.sysid}${v.role === "leader" ? " L" : ""}`);
    cell(row, "mode", `${v.mode}${v.armed ? " armed" : ""}`);
    cell(row, "target", v.target || "");
    cell(row, "items", `${v.items_reached}/${v.items}`);
    cell(row, "battery", fixed(v.battery_pct, 0));
    cell(row, "link", v.link + (v.heard_ago_s !== null && v.link !== "ok"
                                ? ` ${v.heard_ago_s} s` : ""), v.link);
    cell(row, "bus", v.bus || "-", v.bus);
    const why = v.failsafe || v.reason;
    cell(row, "status", v.lost ? `lost${why ? ": " + why : ""}`
                               : v.status + (why ? `: ${why}` : ""), v.lost ? "lost" : v.status);
  }
}

const TASK_COLUMNS = ["task", "policy", "pipeline", "status", "aoi", "wall", "deadline", "model",
                      "reassigned"];

function pipeline(stages) {
  return stages.length ? stages.map((s) => `${s.sysid}: (${s.first}, ${s.last}]`).join(" → ")
                       : "none";
}

function drawTasks(dnn) {
  const tbody = $("tasks").tBodies[0];
  const swapped = new Set(dnn.swaps.map((s) => s.task));
  for (const t of dnn.rows) {
    const row = keyedRow(tbody, t.task, "data-task", TASK_COLUMNS);
    row.className = swapped.has(t.task) ? "swap" : "";
    cell(row, "task", t.task);
    cell(row, "policy", `v${t.policy_version}`);
    cell(row, "pipeline", pipeline(t.stages) +
         (t.planned === null ? "" : ` (planned ${pipeline(t.planned)})`));
    cell(row, "status", t.status, t.status);
    cell(row, "model", t.completed_model ? "all blocks" : "incomplete");
    cell(row, "reassigned", String(t.reassigned));
    cell(row, "deadline", ms(t.deadline_model_s));
    cell(row, "aoi", ms(t.aoi_model_s));
    cell(row, "wall", ms(t.latency_wall_s));
  }
}

// ---- the header ---------------------------------------------------------------------------

function drawHeader(doc) {
  setText($("mission"), doc.mission);
  document.title = `${doc.mission}: swarmctl view`;
  const state = $("state");
  setText(state, doc.state);
  state.className = `badge ${doc.state}`;
  setText($("clock"), fixed(doc.t_s, 1));
  const p = doc.progress;
  setText($("targets"), `${p.targets_reached}/${p.targets}`);
  $("progress").value = p.items ? p.items_reached / p.items : 0;
  setText($("done"), `${p.vehicles_done}/${doc.vehicles.length}`);
  setText($("lost"), String(p.vehicles_lost));
  const d = doc.dnn;
  if (d === null) {
    setText($("policy"), "none (no DNN stage)");
    return;
  }
  setText($("policy"), d.policy + (d.learned_policy ? "" : " (not learned)"));
  setText($("version"), d.policy_version === null ? "-" : String(d.policy_version));
  setText($("dnn"), `${d.completed}/${d.tasks} done, ${d.reassigned} re-planned, ` +
          `${d.lost} lost; AoI model mean ${ms(d.aoi_model_mean_s)} ms, wall mean ` +
          `${ms(d.latency_wall_mean_s)} ms`);
  setText($("swaps"), d.swaps.map((s) => `policy swap v${s.from} → v${s.to} at task ${s.task}`)
                              .join("; "));
}

function render(doc) {
  drawHeader(doc);
  drawMap(doc);
  drawVehicles(doc);
  if (doc.dnn !== null) drawTasks(doc.dnn);
}

const events = new EventSource("/events");
events.onmessage = (message) => {
  const doc = JSON.parse(message.data);
  render(doc);
  if (doc.state === "ended") events.close();
};
events.onerror = () => {
  if (events.readyState !== EventSource.CLOSED) setText($("state"), "reconnecting");
};
