// Scenes: each scene with a rendered view of its spec, its demos and their runs.
"use strict";
DB.nav("Scenes");
const page = document.getElementById("page");

function sceneCard(scene) {
  const { el } = DB;
  const view = scene.view
    ? el("img", { class: "view", src: `${scene.view}?t=${Date.now()}`, alt: `view of ${scene.name}` })
    : el("p", { class: "muted" }, "no rendered view yet");
  const render = el("button", { class: "plain", onclick: () =>
    DB.act(`/api/scenes/${scene.id}/render`, {}, load) }, scene.view ? "render again" : "render view");
  const demos = el("table", {},
    el("tr", {}, el("th", {}, "demo"), el("th", {}, "kind"), el("th", {}, "runs")),
    scene.demos.map((d) => el("tr", {},
      el("td", {}, el("a", { href: `/demos/${d.id}` }, d.name)),
      el("td", {}, d.kind),
      el("td", {}, d.runs.length ? d.runs.map((r) => el("span", {},
        el("a", { href: `/runs/${r.id}` }, `#${r.id}`), " ",
        DB.badge(r.rejected ? "rejected" : r.status), " ")) : el("span", { class: "muted" }, "none")))));
  return el("div", { class: "card scene", "data-scene": scene.name },
    el("h2", {}, scene.name, " ", el("span", { class: "muted" }, scene.env_id)),
    scene.spec_path ? el("div", { class: "muted" }, scene.spec_path) : null,
    view, el("div", {}, render), demos);
}

async function load() {
  try {
    const scenes = await DB.api("/api/scenes");
    page.replaceChildren(DB.el("h1", {}, "Scenes"),
      scenes.length ? DB.el("div", { class: "grid" }, scenes.map(sceneCard))
        : DB.el("p", { class: "muted" }, "The store has no scenes yet: add a demo (Prompt page, or `demobridge store add-demo`)."));
  } catch (error) { DB.fail(page, error); }
}
load();
