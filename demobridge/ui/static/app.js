// DemoBridge UI: helpers every page uses (fetching, DOM building, the job panel).
// Data is only ever written with textContent, never as HTML.
"use strict";

const DB = {};

DB.api = async function (path, options = {}) {
  const response = await fetch(path, options);
  const type = response.headers.get("content-type") || "";
  const body = type.includes("json") ? await response.json() : await response.text();
  if (!response.ok) {
    const message = (body && body.error) || response.statusText;
    throw new Error(`${response.status}: ${message}`);
  }
  return body;
};

// Every state-changing request carries the action header (the server refuses others).
DB.post = function (path, body = {}) {
  return DB.api(path, {
    method: "POST",
    headers: { "Content-Type": "application/json", "X-DemoBridge": "1" },
    body: JSON.stringify(body),
  });
};

DB.upload = function (path, file) {
  return DB.api(path, { method: "POST", headers: { "X-DemoBridge": "1" }, body: file });
};

// el("a", {href: "/runs/1", class: "x"}, "text", child, ...)
DB.el = function (tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [key, value] of Object.entries(attrs || {})) {
    if (value === null || value === undefined || value === false) continue;
    if (key.startsWith("on")) node.addEventListener(key.slice(2), value);
    else if (key === "class") node.className = value;
    else node.setAttribute(key, value === true ? "" : value);
  }
  for (const child of children.flat()) {
    if (child === null || child === undefined || child === false) continue;
    node.append(child instanceof Node ? child : document.createTextNode(String(child)));
  }
  return node;
};

DB.badge = (text, kind) => DB.el("span", { class: `badge s-${kind || text}` }, text);
DB.num = (x, digits = 2) => (x === null || x === undefined ? "-" : Number(x).toFixed(digits));
DB.when = (t) => (t ? new Date(t * 1000).toLocaleString() : "-");
DB.runLink = (id) => DB.el("a", { href: `/runs/${id}`, class: "run-link" }, `run ${id}`);

DB.fail = function (where, error) {
  where.replaceChildren(DB.el("p", { class: "error" }, String(error.message || error)));
};

DB.nav = function (here) {
  const header = DB.el("header", {},
    DB.el("span", { class: "brand" }, "DemoBridge"),
    ...[["/", "Scenes"], ["/runs", "Runs"], ["/datasets", "Datasets"], ["/prompt", "Prompt"]].map(
      ([href, label]) => DB.el("a", { href, class: label === here ? "here" : "" }, label)),
    DB.el("span", { class: "store", id: "store-root" }));
  document.body.prepend(header);
  document.body.append(DB.el("div", { id: "jobs" }));
  DB.api("/api/store").then((s) => {
    const counts = Object.entries(s.counts).filter(([, n]) => n).map(([k, n]) => `${n} ${k}`);
    document.getElementById("store-root").textContent = `${s.root} · ${counts.join(", ") || "no runs"}`;
  }).catch(() => {});
};

// Follow a job's progress (server-sent events) in the job panel; resolves when it is over.
DB.follow = function (job) {
  const box = DB.el("div", { class: "job", "data-job": job.id });
  const status = DB.el("span", {}, DB.badge(job.status));
  const progress = DB.el("div", { class: "progress" });
  const log = DB.el("pre", {});
  box.append(DB.el("div", {}, DB.el("b", {}, job.title), " ", status), progress,
    DB.el("details", {}, DB.el("summary", { class: "muted" }, "log"), log));
  document.getElementById("jobs").prepend(box);
  return new Promise((resolve) => {
    const source = new EventSource(`/api/jobs/${job.id}/events`);
    source.onmessage = (message) => {
      const snap = JSON.parse(message.data);
      status.replaceChildren(DB.badge(snap.status));
      for (const event of snap.events) {
        if (event.kind === "progress") progress.textContent = event.text;
        else log.textContent += `${event.kind === "command" ? "▸ " : ""}${event.text}\n`;
      }
      log.scrollTop = log.scrollHeight;
      if (["done", "failed", "cancelled"].includes(snap.status)) {
        source.close();
        if (snap.status === "done") setTimeout(() => box.remove(), 8000);
        resolve(snap);
      }
    };
  });
};

// POST an action, follow its job, then call `after(snapshot)`.
DB.act = async function (path, body, after) {
  try {
    const { job } = await DB.post(path, body);
    const snap = await DB.follow(job);
    if (after) await after(snap);
    return snap;
  } catch (error) {
    alert(error.message);
    return null;
  }
};

DB.lastJson = function (snap) {
  const lines = (snap.result || "").trim().split("\n").reverse();
  for (const line of lines) {
    try { return JSON.parse(line); } catch (e) { /* not JSON */ }
  }
  return {};
};
