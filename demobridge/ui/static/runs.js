// Runs: every run of the store, newest first, filtered by status; refreshed every few seconds.
"use strict";
DB.nav("Runs");
const page = document.getElementById("page");
const STATUSES = ["", "validated", "failed", "error", "running", "pending"];
const filter = DB.el("select", { id: "status-filter", onchange: load },
  STATUSES.map((s) => DB.el("option", { value: s }, s || "any status")));
const table = DB.el("table", { id: "runs" });
page.replaceChildren(DB.el("h1", {}, "Runs"), DB.el("form", { class: "inline" }, "show ", filter), table);

async function load() {
  const { el } = DB;
  try {
    const runs = await DB.api(`/api/runs?status=${encodeURIComponent(filter.value)}`);
    table.replaceChildren(
      el("tr", {}, ["run", "scene", "demo", "kind", "seed", "status", "stage", "attempts", "time (s)", "failure"]
        .map((h) => el("th", {}, h))),
      ...runs.reverse().map((r) => el("tr", { "data-run": r.id },
        el("td", {}, DB.runLink(r.id)), el("td", {}, r.scene),
        el("td", {}, el("a", { href: `/demos/${r.demo_id}` }, r.demo)), el("td", {}, r.kind),
        el("td", {}, r.seed), el("td", {}, DB.badge(r.status), r.rejected ? [" ", DB.badge("rejected")] : null),
        el("td", {}, r.stage || "-"), el("td", {}, r.attempts ?? "-"), el("td", {}, DB.num(r.total_s, 1)),
        el("td", { class: "muted" }, r.failure || ""))));
    if (!runs.length) table.append(el("tr", {}, el("td", { colspan: 10, class: "muted" }, "no runs")));
  } catch (error) { DB.fail(table, error); }
}
load();
setInterval(load, 4000);
