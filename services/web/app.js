// The coordinator's page: plain JavaScript over the REST API, no framework and no build.
"use strict";

const JOBS_PER_PAGE = 20;
const POLL_MS = 1000;
const RENDERS_SHOWN = 4;
const ROBOTS_LISTED = 12;
const MEDIA = { json: "application/json", arrow: "application/vnd.apache.arrow.stream",
  arrows: "application/vnd.apache.arrow.stream", parquet: "application/vnd.apache.parquet" };

const state = { tokenRequired: false, cursors: [null], page: 0, nextCursor: null, finished: new Set() };
const $ = (selector) => document.querySelector(selector);

function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [key, value] of Object.entries(attrs)) {
    if (key === "class") node.className = value;
    else if (key.startsWith("on")) node.addEventListener(key.slice(2), value);
    else node.setAttribute(key, value);
  }
  for (const child of children.flat()) {
    if (child !== null && child !== undefined) node.append(child instanceof Node ? child : String(child));
  }
  return node;
}

function token() { return sessionStorage.getItem("morphid-token"); }

function notice(text, bad = false) {
  const box = $("#notice");
  box.textContent = text;
  box.className = bad ? "bad" : "";
  box.hidden = !text;
}

function detailText(body) {
  if (!body || body.detail === undefined) return "";
  if (typeof body.detail === "string") return body.detail;
  return body.detail.map((e) => `${(e.loc || []).join(".")}: ${e.msg}`).join("; ");
}

// Every request goes through here: the token rides along when the page has one, and a
// refusal comes back as an Error whose message is the server's own sentence.
async function api(path, { method = "GET", body, type } = {}) {
  const headers = {};
  if (token()) headers.Authorization = `Bearer ${token()}`;
  if (type) headers["Content-Type"] = type;
  const response = await fetch(path, { method, body, headers });
  const text = await response.text();
  let parsed = null;
  try { parsed = text ? JSON.parse(text) : null; } catch { parsed = null; }
  if (!response.ok) {
    let message = detailText(parsed) || `${response.status} ${response.statusText}`;
    if (response.status === 401) message = `refused: this server needs its API token (enter it at the top). ${message}`;
    if (response.status === 503) message += ` (retry after ${response.headers.get("Retry-After")} s)`;
    throw new Error(message);
  }
  return parsed;
}

const post = (path, value) => api(path, { method: "POST", body: JSON.stringify(value), type: MEDIA.json });

function time(iso) { return iso ? new Date(iso).toLocaleString() : "-"; }

function seconds(from, to) {
  if (!from) return "-";
  const s = ((to ? new Date(to) : new Date()) - new Date(from)) / 1000;
  return s < 90 ? `${s.toFixed(1)} s` : `${(s / 60).toFixed(1)} min`;
}

function fraction(value) { return value === null || value === undefined ? "-" : Number(value).toFixed(3); }

// --- token ------------------------------------------------------------------------------

async function loadServer() {
  const info = await api("/v1/server");
  state.tokenRequired = info.token_required;
  $("#version").textContent = `v${info.version}`;
  $("#token-form").hidden = !info.token_required;
  showTokenState();
}

function showTokenState() {
  const text = !state.tokenRequired ? "no token needed" : token() ? "token set" : "reads only: actions need the token";
  $("#token-state").textContent = text;
}

$("#token-form").addEventListener("submit", (event) => {
  event.preventDefault();
  sessionStorage.setItem("morphid-token", $("#token").value.trim());
  $("#token").value = "";
  showTokenState();
  notice("");
});

// --- queue ------------------------------------------------------------------------------

function progressOf(job) {
  const p = job.progress;
  const [done, total, unit] = p.epochs_total ? [p.epochs_done, p.epochs_total, "epochs"]
    : p.robots_total ? [p.robots_done, p.robots_total, "robots"] : [p.shards_done, p.shards_total, "shards"];
  const share = job.state === "succeeded" ? 1 : total ? done / total : 0;
  const bar = el("span", { class: "bar", role: "progressbar", "aria-valuenow": Math.round(share * 100) },
    el("span", { style: `width:${(share * 100).toFixed(1)}%` }));
  const eta = p.eta_s && job.state === "running" ? `, ${Math.round(p.eta_s)} s left` : "";
  return [bar, ` ${done}/${total} ${unit}${eta}`];
}

function madeBy(job) {
  const r = job.result;
  if (!r) return "-";
  if (r.model) return `${r.model}${r.version ? ` v${r.version}` : ""}`;
  if (r.dataset_id) return r.dataset_id;
  return r.results || "-";
}

function action(label, path) {
  return el("button", { type: "button", onclick: async () => {
    try { await api(path, { method: "POST" }); notice(""); refreshJobs(); } catch (e) { notice(e.message, true); }
  } }, label);
}

function jobRow(job) {
  const actions = [];
  if (["queued", "running", "failed"].includes(job.state)) actions.push(action("cancel", `/v1/jobs/${job.id}/cancel`));
  if (job.state === "failed") actions.push(action("retry", `/v1/jobs/${job.id}/retry`));
  return el("tr", { "data-job": job.id, "data-state": job.state },
    el("td", { class: "code", title: job.id }, job.id.slice(0, 12)),
    el("td", {}, job.kind),
    el("td", { class: `state-${job.state}` }, job.state),
    el("td", {}, progressOf(job)),
    el("td", {}, time(job.created_at)),
    el("td", {}, seconds(job.started_at, job.finished_at)),
    el("td", { class: "made" }, madeBy(job)),
    el("td", { class: "error" }, job.error || ""),
    el("td", {}, actions));
}

async function refreshJobs() {
  const query = new URLSearchParams({ limit: JOBS_PER_PAGE });
  const cursor = state.cursors[state.page];
  if (cursor) query.set("cursor", cursor);
  if ($("#state-filter").value) query.set("state", $("#state-filter").value);
  const page = await api(`/v1/jobs?${query}`);
  state.nextCursor = page.next_cursor;
  const ended = page.jobs.filter((j) => j.state === "succeeded" && !state.finished.has(j.id));
  ended.forEach((j) => state.finished.add(j.id));
  if (ended.length) refreshLists().catch((e) => notice(e.message, true));  // what they made shows at once
  $("#jobs tbody").replaceChildren(...page.jobs.map(jobRow));
  if (!page.jobs.length) $("#jobs tbody").append(el("tr", {}, el("td", { colspan: 9, class: "muted" }, "no jobs")));
  $("#jobs-page").textContent = `page ${state.page + 1}`;
  $("#jobs-prev").disabled = state.page === 0;
  $("#jobs-next").disabled = !state.nextCursor;
}

function turnPage(page) {
  if (page > state.page) state.cursors[page] = state.nextCursor;
  state.page = page;
  refreshJobs().catch((e) => notice(e.message, true));
}

$("#jobs-first").addEventListener("click", () => turnPage(0));
$("#jobs-prev").addEventListener("click", () => turnPage(Math.max(0, state.page - 1)));
$("#jobs-next").addEventListener("click", () => state.nextCursor && turnPage(state.page + 1));
$("#state-filter").addEventListener("change", () => { state.cursors = [null]; turnPage(0); });

$("#generate-form").addEventListener("submit", async (event) => {
  event.preventDefault();
  const f = new FormData(event.target);
  const spec = { kind: "generate", robots: Number(f.get("robots")), seed: Number(f.get("seed")),
    babbling: { trials: Number(f.get("trials")), steps: Number(f.get("steps")) } };
  try {
    const job = await post("/v1/jobs", spec);
    notice(`queued job ${job.id}`);
    turnPage(0);
  } catch (e) { notice(e.message, true); }
});

// --- datasets ---------------------------------------------------------------------------

// A render is a posture search of seconds (a dataset's robot: its stored posture) and the
// server renders only a few at once: a 503 is retried after the Retry-After it gave, a
// robot that does not stand says so.
function render(code, dataset = null, attempt = 0) {
  const box = el("div", { class: "render-box" });
  const url = dataset ? `/v1/datasets/${dataset}/robots/${code}/image.png` : `/v1/robots/${code}/image.png`;
  fetch(url).then(async (response) => {
    if (response.ok) {
      box.replaceChildren(el("img", { class: "render", alt: code, src: URL.createObjectURL(await response.blob()) }));
    } else if (response.status === 503 && attempt < 20) {
      const wait = Number(response.headers.get("Retry-After") || 5) * 1000;
      box.replaceChildren(el("div", { class: "render muted pending" }, "rendering..."));
      setTimeout(() => box.replaceWith(render(code, dataset, attempt + 1)), wait);
    } else {
      box.replaceChildren(el("div", { class: "render muted" }, detailText(await response.json()) || "no picture"));
    }
  });
  box.append(el("div", { class: "render muted pending" }, "rendering..."));
  return box;
}

async function refreshDatasets() {
  const datasets = await api("/v1/datasets");
  $("#dataset-list tbody").replaceChildren(...datasets.map((d) => el("tr", { class: "pick", "data-dataset": d.id,
    onclick: () => showDataset(d.id).catch((e) => notice(e.message, true)) },
  el("td", { class: "code" }, d.id), el("td", { class: "num" }, d.robots), el("td", { class: "num" }, d.trials),
  el("td", { class: "num" }, d.shards), el("td", { class: "num" }, `${(d.bytes / 1e6).toFixed(2)} MB`),
  el("td", {}, time(d.created_at)))));
  if (!datasets.length) $("#dataset-list tbody").append(el("tr", {}, el("td", { colspan: 6, class: "muted" }, "no datasets")));
}

async function showDataset(id) {
  const [dataset, page] = await Promise.all([api(`/v1/datasets/${id}`), api(`/v1/datasets/${id}/robots?limit=${ROBOTS_LISTED}`)]);
  const counts = dataset.info.counts;
  const rejected = Object.entries(counts.rejected);
  $("#dataset-detail").replaceChildren(
    el("h3", {}, `${id}: ${counts.robots} robots, ${counts.trials} trials`),
    el("p", {}, "Rejected configurations: ",
      rejected.length ? rejected.map(([why, n]) => `${why} ${n}`).join(", ") : "none",
      `; dropped for falls: ${counts.dropped_for_falls}.`),
    el("div", { class: "robots" }, page.robots.map((robot, k) => el("div", { class: "robot", "data-code": robot.code },
      k < RENDERS_SHOWN ? render(robot.code, id) : null,
      el("div", { class: "code" }, `#${robot.robot_index} ${robot.code}`),
      el("button", { type: "button", onclick: () => identifyRobot(id, robot.code) }, "identify")))),
    el("p", { class: "muted" }, `${page.robots.length} of ${page.total} robots listed`));
}

// --- models -----------------------------------------------------------------------------

async function refreshModels() {
  const models = await api("/v1/models");
  $("#model-list tbody").replaceChildren(...models.map((m) => el("tr", { class: "pick", "data-model": m.name,
    onclick: () => showModel(m.name).catch((e) => notice(e.message, true)) },
  el("td", { class: "code" }, m.name), el("td", {}, m.versions.join(", ")), el("td", {}, m.architecture),
  el("td", { class: "num" }, fraction(m.metrics?.leg_acc)), el("td", { class: "num" }, fraction(m.metrics?.jnt_acc_mean)),
  el("td", { class: "num" }, fraction(m.metrics?.exact_rate)))));
  if (!models.length) $("#model-list tbody").append(el("tr", {}, el("td", { colspan: 6, class: "muted" }, "no models")));
  const select = $("#identify-model");
  const chosen = select.value;
  select.replaceChildren(el("option", { value: "" }, "none"), ...models.map((m) => el("option", { value: m.name }, m.name)));
  select.value = models.some((m) => m.name === chosen) ? chosen : "";
}

function tableIRow(label, leg, joints, mean) {
  return el("tr", {}, el("th", {}, label), el("td", { class: "num" }, fraction(leg)),
    (joints || Array(6).fill(null)).map((v) => el("td", { class: "num" }, fraction(v))), el("td", { class: "num" }, fraction(mean)));
}

async function showModel(name) {
  const report = await api(`/v1/models/${name}/report`);
  const { windows, robots } = report.evaluation;
  const paper = report.paper;
  const version = report.model.version;
  const head = el("tr", {}, el("th", {}, ""), el("th", { class: "num" }, "Leg"),
    [1, 2, 3, 4, 5, 6].map((j) => el("th", { class: "num" }, `Jnt ${j}`)), el("th", { class: "num" }, "mean"));
  $("#model-detail").replaceChildren(
    el("h3", {}, `${name} v${version} (${paper.model}) on ${robots.count} held-out robots, beside the paper's Table I`),
    el("table", { id: "table-i" }, el("thead", {}, head), el("tbody", {},
      tableIRow("Acc, ours per window", windows.leg_acc, windows.jnt_acc, windows.jnt_acc_mean),
      tableIRow("Acc, ours per robot", robots.leg_acc, robots.jnt_acc, robots.jnt_acc_mean),
      tableIRow(`Acc, paper ${paper.model}`, paper.leg_acc, paper.jnt_acc, paper.jnt_acc_mean),
      tableIRow("Err-Dist, ours per window", null, windows.err_dist_mean, windows.err_dist_mean_all),
      tableIRow(`Err-Dist, paper ${paper.model}`, null, paper.err_dist_mean, paper.err_dist_mean_all))),
    el("p", {}, `Exact robots (all 7 heads right): ${fraction(robots.exact_rate)} per robot. `, report.training.stop_summary, "."),
    el("div", { class: "plots" }, Object.keys(report.figures).map((figure) => el("img", { alt: figure,
      src: `/v1/models/${name}/figures/${figure}?version=${version}` }))));
}

// --- identify ---------------------------------------------------------------------------

const SVG_NS = "http://www.w3.org/2000/svg";
const LEG_COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728"];

function svg(tag, attrs = {}, ...children) {
  const node = document.createElementNS(SVG_NS, tag);
  for (const [key, value] of Object.entries(attrs)) node.setAttribute(key, value);
  for (const child of children.flat()) {
    if (child !== null && child !== undefined) node.append(child instanceof Node ? child : String(child));
  }
  return node;
}

// One code's evidence: each leg's lowest point over time against the ground, the noise's
// band shaded. A true code has two legs in the band in every frame and none under it.
function clearanceChart(entry, clearance) {
  const [width, height, pad] = [720, 140, 28];
  const rows = entry.heights_mm;
  const values = rows.flat();
  const noise = clearance.noise_mm;
  const band = clearance.stance_stds * noise;
  const low = Math.max(-15 * noise, Math.min(-3 * noise, Math.min(...values) - 2));
  const high = Math.max(band * 2, Math.max(...values));
  const x = (i) => pad + ((width - 2 * pad) * i) / Math.max(rows.length - 1, 1);
  const y = (v) => pad / 2 + ((height - pad) * (high - Math.max(low, Math.min(high, v)))) / (high - low);
  const legs = LEG_COLOURS.map((colour, leg) => svg("polyline", { class: "leg", fill: "none", stroke: colour,
    "stroke-width": 1, points: rows.map((r, i) => `${x(i).toFixed(1)},${y(r[leg]).toFixed(1)}`).join(" ") }));
  return svg("svg", { viewBox: `0 0 ${width} ${height}`, class: "clearance-chart", "data-code": entry.code },
    svg("rect", { x: pad, y: y(band), width: width - 2 * pad, height: y(-band) - y(band), fill: "#e6e6e6" }),
    svg("line", { x1: pad, x2: width - pad, y1: y(0), y2: y(0), stroke: "black", "stroke-width": 0.8 }),
    legs,
    svg("text", { x: pad, y: 10, "font-size": 10 }, `${entry.name} ${entry.code}`),
    svg("text", { x: width - pad, y: height - 4, "font-size": 9, "text-anchor": "end" },
      `${(rows.length * clearance.substep_s).toFixed(0)} s`));
}

function clearancePanel(clearance) {
  return el("div", { class: "clearance", id: "identify-clearance" },
    el("p", { class: "muted" }, `each leg's lowest point against the ground, mm (grey: +-${clearance.stance_stds} noise stds; `,
      LEG_COLOURS.map((colour, leg) => el("span", { style: `color:${colour}` }, ` leg ${leg + 1}`)), ")"),
    clearance.codes.map((entry) => clearanceChart(entry, clearance)));
}

// identify's body asks for the evidence's curves: a JSON body as a field, any other in the query
async function askingClearance(body, type) {
  if (type !== MEDIA.json) return { path: "/v1/identify?clearance=true", body };
  const text = typeof body === "string" ? body : await body.text();
  try {
    return { path: "/v1/identify", body: JSON.stringify({ ...JSON.parse(text), clearance: true }) };
  } catch {
    return { path: "/v1/identify", body: text };  // not JSON: the server names the problem
  }
}

function candidates(leg, k) {
  return el("table", { class: "legs" }, el("thead", {}, el("tr", {}, el("th", {}, `leg ${k + 1}`),
    ["face", "c1", "c2", "c3", "score"].map((h) => el("th", { class: "num" }, h)))),
  el("tbody", {}, leg.map((c, rank) => el("tr", {}, el("td", {}, rank + 1),
    [c.face, c.c1, c.c2, c.c3].map((v) => el("td", { class: "num" }, v)), el("td", { class: "num" }, c.score.toFixed(1))))));
}

function identifyAnswer(answer, trueCode) {
  const verdict = answer.certified ? el("span", { class: "yes" }, `certified by ${answer.evidence.join(" and ")}`)
    : el("span", { class: "no" }, `not certified: ${answer.stopped.replaceAll("_", " ")}`);
  const replay = answer.replay_error === null ? ""
    : `; replay error ${answer.replay_error.toFixed(2)} (threshold ${answer.threshold.toFixed(2)}, ${answer.replays} replays)`;
  return el("div", { class: "answer", id: "identify-answer" },
    el("h3", {}, "identify (no model)"),
    el("div", { class: "code", id: "identified-code" }, answer.code),
    trueCode ? el("div", {}, trueCode === answer.code ? el("span", { class: "yes" }, "the dataset's code")
      : el("span", { class: "no" }, `the dataset says ${trueCode}`)) : null,
    el("p", {}, verdict, ` (margin ${answer.margin_nats.toFixed(0)} nats, support ${answer.support_rms.toFixed(2)} noise stds, tilt ${answer.tilt_nats.toFixed(1)} nats,`,
      ` camera ${(1000 * answer.time_offset_s).toFixed(0)} ms late${replay}; ${answer.trials} trials,`,
      ` ${answer.seconds.toFixed(1)} CPU s)`),
    render(answer.code),
    answer.clearance ? clearancePanel(answer.clearance) : null,
    answer.legs.map(candidates));
}

function classifierAnswer(name, answer) {
  return el("div", { class: "answer", id: "classifier-answer" },
    el("h3", {}, `classifier ${answer.model} v${answer.version}`),
    el("div", { class: "code" }, answer.code),
    el("p", {}, `confidence ${fraction(answer.confidence)} over ${answer.windows} windows`),
    el("table", {}, el("tbody", {}, [answer.leg, ...answer.joints].map((h) => el("tr", {}, el("th", {}, h.head),
      el("td", { class: "num" }, h.value), el("td", { class: "num" }, fraction(h.probability)))))));
}

async function classify(name, body, type) {
  if (!name) return null;
  if (type === MEDIA.parquet) return el("p", { class: "muted" }, "the classifier takes JSON or Arrow bodies, not Parquet");
  try {
    return classifierAnswer(name, await api(`/v1/models/${name}/predict`, { method: "POST", body, type }));
  } catch (e) {
    return el("p", { class: "error" }, `classifier: ${e.message}`);
  }
}

async function identify(body, type, trueCode) {
  const out = $("#identify-result");
  const model = $("#identify-model").value;
  out.replaceChildren(el("p", { class: "muted", id: "identify-running" }, "identifying (seconds of physics)..."));
  try {
    const asked = await askingClearance(body, type);
    const [answer, classifier] = await Promise.all([
      api(asked.path, { method: "POST", body: asked.body, type }), classify(model, body, type)]);
    out.replaceChildren(el("div", { class: "answers" }, identifyAnswer(answer, trueCode), classifier));
  } catch (e) {
    out.replaceChildren(el("p", { class: "error", id: "identify-error" }, e.message));
  }
}

async function identifyRobot(datasetId, code) {
  location.hash = "identify";
  try {
    const recording = await api(`/v1/datasets/${datasetId}/robots/${code}/recording`);
    await identify(JSON.stringify(recording), MEDIA.json, code);
  } catch (e) { notice(e.message, true); }
}

function identifyFile(file) {
  const type = MEDIA[file.name.split(".").pop().toLowerCase()];
  if (!type) {
    $("#identify-result").replaceChildren(el("p", { class: "error" }, `${file.name}: send a .json, .arrow or .parquet file`));
    return;
  }
  identify(file, type, null);
}

const drop = $("#drop");
drop.addEventListener("dragover", (event) => { event.preventDefault(); drop.classList.add("over"); });
drop.addEventListener("dragleave", () => drop.classList.remove("over"));
drop.addEventListener("drop", (event) => {
  event.preventDefault();
  drop.classList.remove("over");
  if (event.dataTransfer.files.length) identifyFile(event.dataTransfer.files[0]);
});
$("#recording-file").addEventListener("change", (event) => {
  if (event.target.files.length) identifyFile(event.target.files[0]);
  event.target.value = "";
});

// --- start ------------------------------------------------------------------------------

async function poll() {
  if (document.visibilityState === "visible") {
    try { await refreshJobs(); } catch (e) { notice(e.message, true); }
  }
  setTimeout(poll, POLL_MS);
}

async function refreshLists() {
  await Promise.all([refreshDatasets(), refreshModels()]);
}

loadServer()
  .then(() => Promise.all([refreshJobs(), refreshLists()]))
  .catch((e) => notice(e.message, true))
  .finally(() => {
    setTimeout(poll, POLL_MS);
    setInterval(() => refreshLists().catch((e) => notice(e.message, true)), 10 * POLL_MS);
  });
