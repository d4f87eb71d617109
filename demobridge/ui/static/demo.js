// Demo: the perception overlay video, the hand and object tracks over time with the
// detected holds shaded on the timeline, and the demo's runs.
"use strict";
DB.nav("Scenes");
const page = document.getElementById("page");
const demoId = Number(location.pathname.split("/").pop());
const { el } = DB;
const COLOURS = ["#2f5bd3", "#c9252d", "#1a7f37", "#b35900", "#7b3fc4", "#0f8b8d", "#8a6d00", "#d63384", "#495057"];

// Line plot of `series` (name -> values, null for gaps) over `t`, holds as shaded spans.
function plot(canvas, t, series, holds) {
  const ratio = window.devicePixelRatio || 1;
  const width = canvas.clientWidth, height = canvas.clientHeight;
  canvas.width = width * ratio; canvas.height = height * ratio;
  const g = canvas.getContext("2d");
  g.scale(ratio, ratio);
  const pad = { l: 48, r: 10, t: 10, b: 26 };
  const values = Object.values(series).flat().filter((v) => v !== null);
  let lo = Math.min(...values), hi = Math.max(...values);
  if (!(hi > lo)) { lo -= 0.1; hi += 0.1; }
  const t0 = t[0], t1 = t[t.length - 1] || 1;
  const x = (s) => pad.l + (width - pad.l - pad.r) * (s - t0) / (t1 - t0 || 1);
  const y = (v) => height - pad.b - (height - pad.t - pad.b) * (v - lo) / (hi - lo);
  for (const h of holds) {
    g.fillStyle = "rgba(26,127,55,0.12)";
    g.fillRect(x(h.grasp_t), pad.t, x(h.release_t) - x(h.grasp_t), height - pad.t - pad.b);
    g.fillStyle = "#1a7f37"; g.font = "11px sans-serif";
    g.fillText(`hold: ${h.object}`, x(h.grasp_t) + 3, pad.t + 12);
  }
  g.strokeStyle = "#d9dde5"; g.fillStyle = "#667085"; g.font = "11px sans-serif"; g.lineWidth = 1;
  for (let k = 0; k <= 4; k++) {
    const v = lo + (hi - lo) * k / 4;
    g.beginPath(); g.moveTo(pad.l, y(v)); g.lineTo(width - pad.r, y(v)); g.stroke();
    g.fillText(v.toFixed(2), 4, y(v) + 4);
  }
  for (let k = 0; k <= 5; k++) {
    const s = t0 + (t1 - t0) * k / 5;
    g.fillText(`${s.toFixed(1)} s`, x(s) - 12, height - 8);
  }
  Object.entries(series).forEach(([, vals], i) => {
    g.strokeStyle = COLOURS[i % COLOURS.length]; g.lineWidth = 1.6; g.beginPath();
    let drawing = false;
    vals.forEach((v, k) => {
      if (v === null) { drawing = false; return; }
      if (drawing) g.lineTo(x(t[k]), y(v)); else g.moveTo(x(t[k]), y(v));
      drawing = true;
    });
    g.stroke();
  });
}

async function load() {
  try {
    const demo = await DB.api(`/api/demos/${demoId}`);
    const canvas = el("canvas", { class: "plot", id: "tracks" });
    const axis = el("select", { id: "axis" }, ["z", "x", "y"].map((a) => el("option", { value: a }, `${a} (m, world)`)));
    const legend = el("div", { class: "legend" });
    const draw = () => {
      const chosen = Object.fromEntries(Object.entries(demo.tracks).filter(([k]) => k.endsWith(` ${axis.value}`)));
      legend.replaceChildren(...Object.keys(chosen).map((k, i) => el("span", {}, el("i", { style: `background:${COLOURS[i % COLOURS.length]}` }), k)));
      plot(canvas, demo.t, chosen, demo.holds.holds);
    };
    axis.addEventListener("change", draw);
    const holds = demo.holds.holds;
    const overlay = demo.files["overlay.mp4"]
      ? el("video", { id: "overlay", src: demo.files["overlay.mp4"], controls: true, muted: true, preload: "auto" })
      : el("p", { class: "muted" }, "no perception overlay (this demo was not perceived from a recording)");
    const made = el("span", { id: "new-run" });
    const retarget = el("span", {}, el("button", { id: "retarget", onclick: () => DB.act(`/api/demos/${demoId}/retarget`, {}, (snap) => {
      const id = DB.lastJson(snap).run_id;
      if (id) made.replaceChildren(" new run: ", DB.runLink(id));
    }) }, "retarget this demo"), made);
    page.replaceChildren(el("h1", {}, `Demo ${demo.name}`),
      el("p", { class: "muted" }, `${demo.kind} · scene ${demo.scene} · ${demo.frames} frames at ${demo.fps} fps · ${demo.source || ""}`),
      el("div", { class: "row" },
        el("div", { class: "card" }, el("h2", {}, "Perception overlay"), overlay),
        el("div", { class: "card" }, el("h2", {}, "Detected holds"),
          holds.length ? el("table", { id: "holds" }, el("tr", {}, ["object", "grasp", "release"].map((h) => el("th", {}, h))),
            holds.map((h) => el("tr", {}, el("td", {}, h.object), el("td", {}, `frame ${h.grasp_frame} (${DB.num(h.grasp_t)} s)`),
              el("td", {}, `frame ${h.release_frame} (${DB.num(h.release_t)} s)`))))
            : el("p", { class: "muted" }, "no holds yet: they are detected when the demo is retargeted"),
          demo.holds.run_id ? el("p", { class: "muted" }, "from ", DB.runLink(demo.holds.run_id)) : null,
          el("h2", { style: "margin-top:10px" }, "Runs"),
          demo.runs.length ? demo.runs.map((r) => el("div", {}, DB.runLink(r.id), " ", DB.badge(r.status), ` ${r.stage || ""}`)) : retarget)),
      el("div", { class: "card" }, el("h2", {}, "Tracks over time"), el("form", { class: "inline" }, "axis ", axis), legend, canvas));
    draw();
  } catch (error) { DB.fail(page, error); }
}
load();
