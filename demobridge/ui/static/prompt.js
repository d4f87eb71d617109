// Prompt: a recording's reference frame; click (a point) or drag (a box) to prompt an object,
// see the mask the perception backend returns, save the prompts and run perceive.
"use strict";
DB.nav("Prompt");
const page = document.getElementById("page");
const { el } = DB;
const recName = decodeURIComponent(location.pathname.split("/")[2] || "");
const prompts = {}; // name -> {box|click, mask: {url, pixels, bbox}}

function uploadCard(recordings) {
  const name = el("input", { id: "rec-name", placeholder: "recording name" });
  const inputs = {
    left: el("input", { type: "file", multiple: true, id: "up-left" }),
    right: el("input", { type: "file", multiple: true, id: "up-right" }),
    calib: el("input", { type: "file", id: "up-calib" }),
    landmarks: el("input", { type: "file", id: "up-landmarks" }),
    mesh: el("input", { type: "file", multiple: true, id: "up-mesh" }),
  };
  const status = el("div", { class: "muted" });
  const go = el("button", { onclick: async (e) => {
    e.preventDefault();
    try {
      const { name: made } = await DB.post("/api/recordings", { name: name.value });
      for (const [slot, input] of Object.entries(inputs)) {
        for (const file of input.files) {
          status.textContent = `uploading ${slot}: ${file.name}`;
          await DB.upload(`/api/recordings/${made}/upload?slot=${slot}&filename=${encodeURIComponent(file.name)}`, file);
        }
      }
      location.href = `/prompt/${made}`;
    } catch (error) { status.textContent = error.message; }
  } }, "Upload");
  return el("div", { class: "card" }, el("h2", {}, "Recordings"),
    recordings.length ? el("ul", { id: "recordings" }, recordings.map((r) => el("li", {},
      el("a", { href: `/prompt/${r.name}` }, r.name), r.perceived ? el("span", { class: "muted" }, " (perceived)") : null)))
      : el("p", { class: "muted" }, "no recording yet"),
    el("details", {}, el("summary", {}, "new recording…"),
      el("table", {}, [["name", name], ["left view (video or images)", inputs.left], ["right view", inputs.right],
        ["stereo calibration (.yaml)", inputs.calib], ["hand landmarks (.npz, optional)", inputs.landmarks],
        ["object meshes NAME.obj (optional)", inputs.mesh]].map(([k, v]) => el("tr", {}, el("th", {}, k), el("td", {}, v)))),
      go, status));
}

function drawBoxes(canvas, image, drag) {
  const g = canvas.getContext("2d");
  canvas.width = image.naturalWidth; canvas.height = image.naturalHeight;
  g.lineWidth = 2; g.font = "14px sans-serif";
  for (const [name, p] of Object.entries(prompts)) {
    g.strokeStyle = g.fillStyle = "#ffd400";
    if (p.box) { const [x0, y0, x1, y1] = p.box; g.strokeRect(x0, y0, x1 - x0, y1 - y0); g.fillText(name, x0 + 3, y0 + 15); }
    if (p.click) { const [x, y] = p.click; g.beginPath(); g.arc(x, y, 5, 0, 7); g.fill(); g.fillText(name, x + 8, y - 6); }
  }
  if (drag) { g.strokeStyle = "#00e5ff"; const [x0, y0, x1, y1] = drag; g.strokeRect(x0, y0, x1 - x0, y1 - y0); }
}

async function promptCard(rec) {
  const frame = el("input", { id: "frame", type: "number", min: 0, value: (rec.prompts && rec.prompts.frame) || 0, style: "width:80px" });
  const objectName = el("input", { id: "object-name", value: "object1", style: "width:140px" });
  const list = el("table", { id: "prompt-list" });
  const message = el("div", { id: "prompt-message", class: "muted" });
  const wrap = el("div", { class: "stage-wrap", id: "stage" });
  const image = el("img", { class: "frame", id: "reference", draggable: "false", alt: "reference frame" });
  const canvas = el("canvas", {});
  const masks = el("div", {});
  wrap.append(image, masks, canvas);
  const toPixel = (event) => {
    const r = image.getBoundingClientRect();
    return [Math.round((event.clientX - r.left) * image.naturalWidth / r.width),
      Math.round((event.clientY - r.top) * image.naturalHeight / r.height)];
  };
  const refresh = () => {
    drawBoxes(canvas, image, null);
    masks.replaceChildren(...Object.values(prompts).filter((p) => p.mask).map((p) => el("img", { class: "mask", src: p.mask.url, alt: "" })));
    list.replaceChildren(el("tr", {}, ["object", "prompt", "mask", ""].map((h) => el("th", {}, h))),
      ...Object.entries(prompts).map(([name, p]) => el("tr", { "data-object": name }, el("td", {}, name),
        el("td", {}, p.box ? `box ${p.box.join(", ")}` : `click ${p.click.join(", ")}`),
        el("td", { class: p.error ? "error" : "" }, p.error || (p.mask ? `${p.mask.pixels} px` : "…")),
        el("td", {}, el("button", { class: "plain", onclick: () => { delete prompts[name]; refresh(); } }, "remove")))));
  };
  const ask = async (name, prompt) => {
    const isNew = !(name in prompts);
    prompts[name] = { ...prompt };
    refresh();
    try {
      const answer = await DB.post(`/api/recordings/${rec.name}/mask`, { frame: Number(frame.value), name, ...prompt });
      prompts[name].mask = { url: `${answer.url}?v=${Date.now()}`, pixels: answer.pixels, bbox: answer.bbox };
      message.textContent = `${name}: ${answer.pixels} px mask in ${answer.time_s} s`;
    } catch (error) { prompts[name].error = error.message; }
    refresh();
    if (isNew) objectName.value = `object${Object.keys(prompts).length + 1}`;
  };
  let start = null;
  image.addEventListener("mousedown", (e) => { e.preventDefault(); start = toPixel(e); });
  image.addEventListener("mousemove", (e) => { if (start) { const p = toPixel(e); drawBoxes(canvas, image, [start[0], start[1], p[0], p[1]]); } });
  image.addEventListener("mouseup", (e) => {
    if (!start) return;
    const end = toPixel(e), name = objectName.value.trim();
    const [x0, x1] = [Math.min(start[0], end[0]), Math.max(start[0], end[0])];
    const [y0, y1] = [Math.min(start[1], end[1]), Math.max(start[1], end[1])];
    start = null;
    ask(name, x1 - x0 < 5 && y1 - y0 < 5 ? { click: end } : { box: [x0, y0, x1, y1] });
  });
  const loadFrame = async () => {
    message.textContent = "computing the reference frame's depth and table…";
    try {
      const info = await DB.post(`/api/recordings/${rec.name}/reference?frame=${Number(frame.value)}`);
      image.onload = refresh;
      image.src = `${info.image}?v=${Date.now()}`;
      message.textContent = `frame ${info.frame} of ${info.frames}, ${info.width}x${info.height} px: click an object, or drag a box around it`;
    } catch (error) { message.textContent = error.message; }
  };
  const demoLink = el("span", { id: "demo-link" });
  const save = el("button", { id: "save-prompts", onclick: async () => {
    const objects = Object.fromEntries(Object.entries(prompts).map(([n, p]) => [n, p.box ? { box: p.box } : { click: p.click }]));
    try { const out = await DB.post(`/api/recordings/${rec.name}/prompts`, { frame: Number(frame.value), objects }); message.textContent = `saved ${out.file}`; }
    catch (error) { message.textContent = error.message; }
  } }, "Save prompts");
  const perceive = el("button", { id: "perceive", onclick: () => DB.act(`/api/recordings/${rec.name}/perceive`, {}, (snap) => {
    const out = DB.lastJson(snap);
    if (out.demo_id) demoLink.replaceChildren("demo: ", el("a", { href: `/demos/${out.demo_id}` }, out.name || `demo ${out.demo_id}`));
  }) }, "Perceive");
  if (rec.prompts) for (const [n, p] of Object.entries(rec.prompts.objects)) prompts[n] = { ...p };
  const card = el("div", { class: "card" }, el("h2", {}, `Recording ${rec.name}`),
    el("p", { class: "muted" }, ["left", "right", "calib", "landmarks"].map((k) => `${k} ${rec[k] ? "✓" : "✗"}`).join(" · "),
      rec.meshes.length ? ` · meshes ${rec.meshes.join(", ")}` : " · no meshes (geometry: reconstruct)"),
    el("form", { class: "inline", onsubmit: (e) => { e.preventDefault(); loadFrame(); } }, "reference frame ", frame,
      el("button", { class: "plain", id: "load-frame" }, "load"), " object name ", objectName),
    message, wrap, list, el("form", { class: "inline", onsubmit: (e) => e.preventDefault() }, save, perceive, demoLink));
  loadFrame();
  return card;
}

async function load() {
  try {
    const recordings = await DB.api("/api/recordings");
    const parts = [el("h1", {}, "Prompt")];
    if (recName) parts.push(await promptCard(await DB.api(`/api/recordings/${encodeURIComponent(recName)}`)));
    parts.push(uploadCard(recordings));
    page.replaceChildren(...parts);
  } catch (error) { DB.fail(page, error); }
}
load();
