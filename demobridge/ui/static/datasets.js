// Datasets: each LeRobot dataset of the store, its episodes linked to their source runs, and
// the button that exports the validated runs it does not hold yet.
"use strict";
DB.nav("Datasets");
const page = document.getElementById("page");
const { el } = DB;
const selected = Number(location.pathname.split("/")[2]) || null;

async function detail(id) {
  const ds = await DB.api(`/api/datasets/${id}`);
  const pending = ds.not_exported.length;
  return el("div", { class: "card", id: "dataset-detail" },
    el("h2", {}, ds.repo_id, el("span", { class: "muted" }, ` · ${ds.episodes} episodes · cameras ${ds.cameras.join(", ")} · ${ds.image_size.join("x")} px`)),
    el("p", { class: "muted" }, ds.root),
    el("form", { class: "inline" },
      el("button", { id: "export-pending", disabled: !pending, onclick: (e) => { e.preventDefault();
        DB.act(`/api/datasets/${id}/export`, { cameras: ds.cameras }, load); } },
      `Export the ${pending} validated run(s) not yet in it`),
      pending ? el("span", { class: "muted" }, "runs ", ds.not_exported.map((r) => [DB.runLink(r), " "])) : null),
    el("table", { id: "episodes" },
      el("tr", {}, ["episode", "source run", "scene", "demo", "status", "fingerprint"].map((h) => el("th", {}, h))),
      ds.episodes_list.map((e) => el("tr", {},
        el("td", {}, e.episode_index), el("td", {}, DB.runLink(e.run_id)),
        el("td", {}, e.run ? e.run.scene : "?"), el("td", {}, e.run ? e.run.demo : "?"),
        el("td", {}, e.run ? [DB.badge(e.run.status), e.run.rejected ? [" ", DB.badge("rejected")] : null] : "-"),
        el("td", { class: "muted" }, e.fingerprint.slice(0, 12))))));
}

async function load() {
  try {
    const datasets = await DB.api("/api/datasets");
    const name = el("input", { id: "new-dataset", placeholder: "name, e.g. mug_v1" });
    const make = el("button", { onclick: (e) => { e.preventDefault();
      DB.act("/api/datasets", { name: name.value }, load); } }, "New dataset from the validated runs");
    const list = el("table", { id: "datasets" },
      el("tr", {}, ["dataset", "episodes", "root"].map((h) => el("th", {}, h))),
      datasets.map((d) => el("tr", {}, el("td", {}, el("a", { href: `/datasets/${d.id}` }, d.repo_id)),
        el("td", {}, d.episodes), el("td", { class: "muted" }, d.root))));
    const shown = selected || (datasets[0] && datasets[0].id);
    page.replaceChildren(el("h1", {}, "Datasets"),
      el("div", { class: "card" }, datasets.length ? list : el("p", { class: "muted" }, "no dataset yet"),
        el("form", { class: "inline" }, name, make)),
      shown ? await detail(shown) : "");
  } catch (error) { DB.fail(page, error); }
}
load();
