// The static explorer: draws the recordings of explorer-data.json (lambert_tutorial/figures/static_explorer.py).
// window.explorer.state() returns the numbers drawn last, for tests and for a reader's console.
"use strict";

const VIEW = 7, CELLS = 49, VISION = 98;
const HEAD_COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728"];  // tab10, as the library's figures
let data = null, drawn = [], timer = null;
const $ = (id) => document.getElementById(id);

function decodeAttention(text) {  // base64 of little-endian uint16 fixed point -> Float64Array of weights
  const bytes = Uint8Array.from(atob(text), (c) => c.charCodeAt(0));
  const ints = new Uint16Array(bytes.buffer);
  return Float64Array.from(ints, (v) => v / data.fixed_point);
}

function option(select, value, text) {
  const o = document.createElement("option");
  o.value = value; o.textContent = text; select.appendChild(o);
}

function episodes() {  // the chosen scene's episode of each model under the chosen mission
  const scene = data.scenes[+$("scene").value];
  const k = +$("mission").value;
  return data.models.map((m) => scene.played[m.label][k]);
}

function row(ep, t, layer, head) {  // [CLS] weights over the 98 view tokens and the words, of one head or the mean
  const words = ep.mission.split(" ").length, width = VISION + words, heads = data.heads;
  if (!ep.decoded) ep.decoded = decodeAttention(ep.attention);
  const at = (h) => ep.decoded.subarray(((t * data.layers + layer) * heads + h) * width,
                                        ((t * data.layers + layer) * heads + h + 1) * width);
  if (head >= 0) return Array.from(at(head));
  const mean = new Array(width).fill(0);
  for (let h = 0; h < heads; h++) at(h).forEach((v, i) => { mean[i] += v / heads; });
  return mean;
}

function heat(canvas, weights, top, px) {  // a 7x7 map, white for 0, dark for `top`; the agent's cell marked
  const ctx = canvas.getContext("2d");
  canvas.width = canvas.height = VIEW * px;
  weights.forEach((w, i) => {
    const s = Math.min(1, w / top);
    ctx.fillStyle = `rgb(${Math.round(255 - 200 * s)}, ${Math.round(255 - 230 * s)}, ${Math.round(255 - 120 * s)})`;
    ctx.fillRect((i % VIEW) * px, Math.floor(i / VIEW) * px, px, px);
  });
  ctx.strokeStyle = "#ccc";
  for (let k = 0; k <= VIEW; k++) {
    ctx.beginPath(); ctx.moveTo(k * px, 0); ctx.lineTo(k * px, VIEW * px); ctx.stroke();
    ctx.beginPath(); ctx.moveTo(0, k * px); ctx.lineTo(VIEW * px, k * px); ctx.stroke();
  }
  ctx.fillStyle = "#17becf"; ctx.beginPath();  // the agent: row 6, column 3, facing up
  const x = 3 * px + px / 2, y = 6 * px + px / 2;
  ctx.moveTo(x, y - px / 3); ctx.lineTo(x - px / 3, y + px / 3); ctx.lineTo(x + px / 3, y + px / 3); ctx.fill();
}

function bars(canvas, values, labels, top, colors, w, h) {  // vertical bars with their labels under them
  const ctx = canvas.getContext("2d");
  canvas.width = w; canvas.height = h;
  ctx.font = "10px sans-serif"; ctx.textAlign = "center";
  const slot = w / values.length, base = h - 28;
  values.forEach((v, i) => {
    const height = Math.max(0, (v / top) * (base - 14));
    ctx.fillStyle = colors[i % colors.length];
    ctx.fillRect(i * slot + slot * 0.15, base - height, slot * 0.7, height);
    ctx.fillStyle = "#222";
    ctx.fillText(v.toFixed(2), i * slot + slot / 2, base - height - 3);
    ctx.fillText(labels[i], i * slot + slot / 2, base + 12);
  });
}

function panel(parent, title, canvas) {
  const div = document.createElement("div");
  div.className = "panel"; div.textContent = title; div.appendChild(canvas); parent.appendChild(div);
}

function draw() {
  const eps = episodes(), layer = +$("layer").value, head = +$("head").value;
  const longest = Math.max(...eps.map((e) => e.actions.length));
  $("step").max = longest - 1;
  const step = Math.min(+$("step").value, longest - 1);
  $("step-readout").textContent = step;
  const rows = eps.map((ep) => row(ep, Math.min(step, ep.actions.length - 1), layer, head));
  const nWords = eps[0].mission.split(" ").length;
  const top = (from, to) => Math.max(1e-12, ...rows.flatMap((r) => r.slice(from, to)));
  const scales = {type: top(0, CELLS), color: top(CELLS, VISION), words: top(VISION, VISION + nWords)};
  const holder = $("models");
  holder.innerHTML = "";
  drawn = [];
  eps.forEach((ep, m) => {
    const t = Math.min(step, ep.actions.length - 1), model = data.models[m], r = rows[m];
    const box = document.createElement("div");
    box.className = "model";
    const action = data.actions[ep.actions[t]];
    const reward = ep.rewarded ? ep.rewards[t].toFixed(2) : "0 (unrewarded: the scene holds no such thing)";
    box.innerHTML = `<h2>${model.label}</h2><p class="source">${model.source}</p>
      <p class="line">told <b>${ep.mission}</b>; step ${t + 1}/${ep.actions.length}${step > t ? " (its episode is over)" : ""}:
      <code class="action">${action}</code> (pi ${ep.probs[t][ep.actions[t]].toFixed(2)}), V(o) ${ep.values[t].toFixed(3)}, reward ${reward}</p>
      <p class="line">episode: <code class="episode-actions">${ep.actions.map((a) => data.actions[a]).join(" ")}</code>,
      return ${ep.rewards.reduce((a, b) => a + b, 0).toFixed(2)}</p>`;
    const pictures = document.createElement("div");
    pictures.className = "pictures";
    const frame = document.createElement("canvas");
    frame.className = "frame";
    const image = new Image();
    image.onload = () => {
      frame.width = image.width; frame.height = image.height;
      const ctx = frame.getContext("2d");
      ctx.drawImage(image, 0, 0);
      const [x0, y0, x1, y1] = ep.view_boxes[t];
      ctx.strokeStyle = "gold"; ctx.lineWidth = 3; ctx.strokeRect(x0, y0, x1 - x0, y1 - y0);
    };
    image.src = "data:image/png;base64," + ep.frames[t];
    panel(pictures, "frame, the view outlined", frame);
    const typeMap = document.createElement("canvas"), colorMap = document.createElement("canvas");
    typeMap.className = "attention-type"; colorMap.className = "attention-color";
    heat(typeMap, r.slice(0, CELLS), scales.type, 16);
    heat(colorMap, r.slice(CELLS, VISION), scales.color, 16);
    panel(pictures, `type (top ${scales.type.toFixed(3)})`, typeMap);
    panel(pictures, `color (top ${scales.color.toFixed(3)})`, colorMap);
    const words = document.createElement("canvas");
    words.className = "attention-words";
    bars(words, r.slice(VISION), ep.mission.split(" "), scales.words, [head >= 0 ? HEAD_COLORS[head] : "#555"], 220, 110);
    panel(pictures, "words", words);
    const pi = document.createElement("canvas");
    pi.className = "policy";
    bars(pi, ep.probs[t], data.actions, 1, ["#999"], 300, 110);
    panel(pictures, "pi(a|o)", pi);
    box.appendChild(pictures);
    holder.appendChild(box);
    drawn.push({label: model.label, step: t, layer, head, mission: ep.mission, action, probs: ep.probs[t],
                value: ep.values[t], type: r.slice(0, CELLS), color: r.slice(CELLS, VISION), words: r.slice(VISION),
                scales});
  });
}

function fillMissions() {
  const scene = data.scenes[+$("scene").value];
  $("mission").innerHTML = "";
  scene.missions.forEach((m, k) => option($("mission"), k, k === 0 ? `${m} (its own)` : m));
  $("step").value = 0;
}

async function start() {
  data = await (await fetch("explorer-data.json")).json();
  data.scenes.forEach((s, k) => option($("scene"), k, `${s.task.replace("MiniGrid-", "").replace("-v0", "")}, seed ${s.seed}`));
  for (let l = 0; l < data.layers; l++) option($("layer"), l, `layer ${l + 1}`);
  $("layer").value = Math.min(1, data.layers - 1);  // the paper's layer 2
  option($("head"), -1, "mean of the heads");
  for (let h = 0; h < data.heads; h++) option($("head"), h, `head ${h + 1}`);
  fillMissions();
  $("scene").addEventListener("change", () => { fillMissions(); draw(); });
  for (const id of ["mission", "layer", "head"]) $(id).addEventListener("change", draw);
  $("step").addEventListener("input", draw);
  $("play").addEventListener("click", () => {
    if (timer) { clearInterval(timer); timer = null; $("play").textContent = "play"; return; }
    $("play").textContent = "stop";
    timer = setInterval(() => { $("step").value = (+$("step").value + 1) % (+$("step").max + 1); draw(); }, 900);
  });
  draw();
  document.body.dataset.ready = "1";
}

window.explorer = {state: () => JSON.parse(JSON.stringify(drawn))};
start();
