// Run: the rollout video, the attempt tree, the stage reached, path fidelity, plan timings,
// the Rerun recording, and the buttons (retarget again, export, reject).
"use strict";
DB.nav("Runs");
const page = document.getElementById("page");
const runId = Number(location.pathname.split("/").pop());
const { el } = DB;
const STAGES = ["reach", "grasp", "transport", "place"];

function videoCard(run) {
  const body = run.files["rollout.mp4"]
    ? el("video", { id: "rollout", src: run.files["rollout.mp4"], controls: true, muted: true, loop: true, playsinline: true, preload: "auto" })
    : el("div", {}, el("p", { class: "muted" }, "no rollout video in the run folder"),
        run.files["rollout.npz"] ? el("button", { class: "plain", onclick: () => DB.act(`/api/runs/${runId}/video`, {}, load) }, "render the video") : null);
  return el("div", { class: "card" }, el("h2", {}, "Rollout"), body);
}

function stagesCard(run, report) {
  const reached = report ? report.stages || {} : {};
  const rrd = run.files["run.rrd"]
    ? el("a", { href: run.files["run.rrd"], id: "rrd-link", download: `run${runId}.rrd` }, "Rerun recording (run.rrd)")
    : el("button", { class: "plain", id: "make-rrd", onclick: () => DB.act(`/api/runs/${runId}/recording`, {}, load) }, "make the Rerun recording");
  return el("div", { class: "card" },
    el("h2", {}, `Run ${run.id} `, DB.badge(run.status), run.rejected ? [" ", DB.badge("rejected")] : null),
    el("p", {}, "scene ", el("b", {}, run.scene), " · demo ", el("a", { href: `/demos/${run.demo_id}` }, run.demo),
      ` · ${run.kind} · seed ${run.seed} · config ${run.config_hash}`),
    el("div", { class: "stages", id: "stages" }, STAGES.map((s) => el("span", { class: reached[s] ? "reached" : "" }, s))),
    el("p", {}, "stage reached: ", el("b", { id: "stage" }, run.stage || (report && report.stage) || "none")),
    run.failure || (report && report.failure) ? el("p", { class: "error" }, run.failure || report.failure) : null,
    run.episodes.length ? el("p", {}, "in datasets: ", run.episodes.map((e) =>
      el("a", { href: `/datasets/${e.dataset_id}` }, `dataset ${e.dataset_id} episode ${e.episode_index} `))) : null,
    el("p", {}, rrd, el("span", { class: "muted" }, "  open with: rerun run.rrd")),
    el("p", { class: "muted" }, run.run_dir || ""));
}

function attemptNode(a, maxTime) {
  return el("li", { class: `attempt s-${a.outcome}`, "data-attempt": a.number },
    el("b", {}, `#${a.number} `), a.option, " ", DB.badge(a.outcome),
    el("span", { class: "muted" }, ` ${a.steps} steps · plan ${DB.num(a.plan_time_s)} s `),
    el("span", { class: "bar", style: `width:${Math.max(2, 120 * a.plan_time_s / maxTime)}px` }),
    a.reason ? el("span", { class: "reason" }, a.reason) : null,
    a.outcome === "backtracked" ? el("span", { class: "reason" }, "committed, then undone: a later phase failed and the search came back here") : null);
}

function treeCard(report) {
  const attempts = (report && report.attempts) || [];
  const maxTime = Math.max(1e-3, ...attempts.map((a) => a.plan_time_s || 0));
  const holds = [...new Set(attempts.map((a) => a.hold))];
  const tree = el("ul", { class: "tree", id: "attempt-tree" });
  for (const hold of holds) {
    const info = ((report.holds || [])[hold]) || {};
    const phases = el("ul", { class: "tree" });
    let group = null, last = null, seen = [];
    for (const a of attempts.filter((x) => x.hold === hold)) {
      if (!group || a.phase !== group.phase) {
        if (group && seen.includes(a.phase)) phases.append(el("li", { class: "back" }, `↩ backtracked to ${a.phase}`));
        seen.push(a.phase);
        group = { phase: a.phase, list: el("ul", { class: "tree" }) };
        phases.append(el("li", {}, el("b", {}, a.phase), group.list));
      } else if (last && last.outcome !== "committed") {
        group.list.append(el("li", { class: "back" }, "↩ state restored; next option"));
      }
      group.list.append(attemptNode(a, maxTime));
      last = a;
    }
    tree.append(el("li", {}, el("b", {}, `hold ${hold}: ${info.object || ""}`),
      el("span", { class: "muted" }, ` frames ${info.grasp_frame ?? "?"}–${info.release_frame ?? "?"}, stage ${info.stage || "none"}`), phases));
  }
  return el("div", { class: "card" }, el("h2", {}, `Attempts (${attempts.length})`),
    attempts.length ? tree : el("p", { class: "muted" }, "no attempts recorded"));
}

function table(rows) {
  return el("table", {}, rows.map(([k, v]) => el("tr", {}, el("th", {}, k), el("td", {}, v))));
}

// The report's path-fidelity keys (retarget/coordinator/reach.py) in words; unknown keys show as they are.
const FIDELITY_LABELS = {
  ndtw: "nDTW against the demonstration",
  ndtw_reachable: "nDTW against its reachable version",
  max_deviation_m: "largest deviation (m)",
  altered_fraction: "share of poses the reach rules moved",
  max_alteration_m: "largest move by the reach rules (m)",
  max_time_stretch: "largest time stretch (robot / person)",
  time_stretch: "time stretch (robot / person)",
  demo_peak_tilt_deg: "demonstrated peak tilt (deg)",
  executed_peak_tilt_deg: "executed peak tilt (deg)",
  followed_demo: "followed the demonstrated path",
  planner_deviation_m: "planner's deviation from its reference (m)",
  max_planner_deviation_m: "largest planner deviation from the reference (m)",
  execution_deviation_m: "execution's deviation from the plan (m)",
  max_execution_deviation_m: "largest execution deviation from the plan (m)",
};
const label = (key) => FIDELITY_LABELS[key] || key;

function numbersCard(run, report) {
  const fidelity = (report && report.path_fidelity) || {};
  const times = (report && report.times_s) || run.times || {};
  const top = Object.entries(fidelity).filter(([, v]) => v === null || typeof v !== "object").map(([k, v]) => [label(k), v === null ? "n/a" : DB.num(v, 4)]);
  const holds = Object.entries(fidelity.holds || {}).map(([k, h]) =>
    [`hold ${k}`, Object.entries(h).map(([a, b]) => `${label(a)}: ${typeof b === "number" ? DB.num(b, 3) : b === null ? "n/a" : b ? "yes" : "no"}`).join(" · ")]);
  return el("div", { class: "card" },
    el("h2", {}, "Path fidelity"), top.length ? el("div", { id: "fidelity" }, table([...top, ...holds])) : el("p", { class: "muted" }, "none (nothing was carried)"),
    el("h2", { style: "margin-top:10px" }, "Timings (s)"), el("div", { id: "timings" }, table(Object.entries(times).map(([k, v]) => [k, DB.num(v, 3)]))));
}

async function actionsCard(run) {
  const [configs, datasets] = await Promise.all([DB.api("/api/configs"), DB.api("/api/datasets")]);
  const pick = (kind) => el("select", { id: `${kind}-config` }, configs.filter((c) => c.kind === kind).map((c) => el("option", { value: c.id }, c.label)));
  const planner = pick("planner"), coordinator = pick("coordinator");
  const seed = el("input", { id: "seed", type: "number", min: 0, placeholder: "seed (default: next)", style: "width:150px" });
  const result = el("div", { id: "rerun-result" });
  const rerun = el("button", { id: "rerun", onclick: (e) => { e.preventDefault();
    DB.act(`/api/runs/${runId}/rerun`, { planner: planner.value, coordinator: coordinator.value, seed: seed.value }, (snap) => {
      const ids = DB.lastJson(snap).run_ids || [];
      result.replaceChildren("new run: ", ...ids.map(DB.runLink));
    }); } }, "Retarget again");
  const kind = el("select", {}, ["planner", "coordinator"].map((k) => el("option", { value: k }, k)));
  const name = el("input", { placeholder: "name, e.g. loose" });
  const text = el("textarea", {});
  const fill = async () => { text.value = await DB.api(`/api/configs/text?id=default:${kind.value}`); };
  kind.addEventListener("change", fill);
  fill();
  const editor = el("details", {}, el("summary", {}, "new config…"),
    el("form", { class: "inline" }, kind, name, el("button", { class: "plain", onclick: async (e) => {
      e.preventDefault();
      try { await DB.post("/api/configs", { kind: kind.value, name: name.value, text: text.value }); load(); }
      catch (error) { alert(error.message); } } }, "save")), text);
  const target = el("select", { id: "dataset" }, datasets.map((d) => el("option", { value: d.id }, `${d.repo_id} (${d.episodes})`)),
    el("option", { value: "" }, "new dataset…"));
  const newName = el("input", { id: "dataset-name", placeholder: "new dataset name" });
  const exportable = run.status === "validated" && !run.rejected;
  const exportButton = el("button", { id: "export", disabled: !exportable, onclick: (e) => { e.preventDefault();
    DB.act(`/api/runs/${runId}/export`, target.value ? { dataset_id: Number(target.value) } : { name: newName.value }, load); } }, "Export to dataset");
  const reject = el("button", { id: "reject", class: run.rejected ? "plain" : "danger", onclick: (e) => { e.preventDefault();
    DB.act(`/api/runs/${runId}/reject`, { undo: run.rejected }, load); } }, run.rejected ? "Accept again" : "Mark rejected");
  return el("div", { class: "card" }, el("h2", {}, "Actions"),
    el("form", { class: "inline" }, planner, coordinator, seed, rerun), result, editor,
    el("form", { class: "inline" }, target, newName, exportButton,
      exportable ? null : el("span", { class: "muted" }, "only validated, not rejected runs are exported")),
    el("form", { class: "inline" }, reject, el("span", { class: "muted" }, "a rejected run is never exported")));
}

async function load() {
  try {
    const run = await DB.api(`/api/runs/${runId}`);
    const report = run.report;
    page.replaceChildren(el("h1", {}, `Run ${run.id}`),
      el("div", { class: "row" }, videoCard(run), stagesCard(run, report)),
      el("div", { class: "row" }, treeCard(report), numbersCard(run, report)),
      await actionsCard(run));
  } catch (error) { DB.fail(page, error); }
}
load();
