// The review page: one sample at a time from /api/queue/next, decisions by keyboard or buttons.
// Keys: a accept, r reject (then 1-9 or type a reason), 1-5 relabel (the machine label = accept),
// e edit the caption (Ctrl+Enter accepts with it, Esc leaves), u undo, s skip, j next, k previous.
"use strict";

const $ = (id) => document.getElementById(id);
const view = { config: null, sample: null, history: [], at: -1, rejecting: false, zoom: 1 };

function say(text, isError = false) {
  const status = $("status");
  status.textContent = text;
  status.className = isError ? "error" : "";
}

async function api(path, body) {
  const options = body === undefined ? {} : {
    method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) };
  const response = await fetch(path, options);
  const data = await response.json().catch(() => ({}));
  if (!response.ok) throw new Error(data.detail || `${response.status} ${response.statusText}`);
  return data;
}

function reviewer() {
  const name = $("reviewer").value.trim();
  if (!name) throw new Error("enter your reviewer name first");
  localStorage.setItem("drivemrp-reviewer", name);
  return name;
}

function filters() {
  const query = new URLSearchParams({ reviewer: reviewer() });
  for (const [key, id] of [["label", "f-label"], ["source", "f-source"], ["split", "f-split"],
                           ["decision", "f-decision"]]) {
    if ($(id).value) query.set(key, $(id).value);
  }
  return query;
}

function showProgress(progress) {
  const share = progress.total ? progress.reviewed / progress.total : 0;
  $("progress-bar").style.width = `${(100 * share).toFixed(1)}%`;
  $("progress-text").textContent = `${progress.reviewed} / ${progress.total} reviewed, ${progress.in_doubt} in doubt`;
  $("label-counts").textContent = Object.entries(progress.per_label)
    .map(([name, c]) => `${name}: ${c.reviewed}/${c.total}`).join("   ");
}

function cell(row, text) {
  const td = document.createElement("td");
  td.textContent = text;
  row.appendChild(td);
}

function render(sample) {
  view.sample = sample;
  $("sample").dataset.sampleId = sample.id;
  $("sample-id").textContent = `${sample.id}  (${sample.split}, ${sample.source}, queue #${sample.queue_position + 1})`;
  $("doubt").textContent = sample.doubt ? `in doubt: ${sample.doubt}` : "";
  $("label").textContent = sample.label;
  $("verdicts").textContent = Object.entries(sample.verdicts)
    .map(([who, e]) => `${who}: ${e.decision}${e.label ? " -> " + e.label : ""}`).join("; ");
  $("flags").replaceChildren(...Object.entries(sample.labels).map(([name, on]) => {
    const span = document.createElement("span");
    span.className = on ? "flag on" : "flag";
    span.textContent = name;
    return span;
  }));
  $("rules").tBodies[0].replaceChildren(...sample.rules.map((rule) => {
    const row = document.createElement("tr");
    if (rule.fired) row.className = "fired";
    cell(row, rule.rule); cell(row, rule.fired ? "yes" : "no"); cell(row, rule.text);
    return row;
  }));
  $("features").tBodies[0].replaceChildren(...Object.entries(sample.features).map(([name, value]) => {
    const row = document.createElement("tr");
    cell(row, name); cell(row, String(value));
    return row;
  }));
  $("caption").value = sample.caption;
  $("img-bev").src = sample.images.bev || "";
  $("img-front").src = sample.images.front_view || "";
  $("img-front").parentElement.hidden = !sample.images.front_view;
}

async function open(id, remember = true) {
  const sample = await api(`/api/samples/${encodeURIComponent(id)}`);
  if (remember) {
    view.history = view.history.slice(0, view.at + 1);
    view.history.push(id);
    view.at = view.history.length - 1;
  }
  render(sample);
}

async function next() {
  try {
    const query = filters();
    if (query.get("decision") && query.get("decision") !== "undecided" && view.sample) {
      query.set("after", view.sample.id);
    }
    const answer = await api(`/api/queue/next?${query}`);
    showProgress(answer.progress);
    if (answer.id === null) {
      $("sample").dataset.sampleId = "";
      say("nothing left to review under these filters");
      return;
    }
    await open(answer.id);
  } catch (error) {
    say(error.message, true);
  }
}

async function decide(decision, extra = {}) {
  if (!view.sample) return;
  try {
    const body = { reviewer: reviewer(), decision, fingerprint: view.sample.fingerprint, ...extra };
    const caption = $("caption").value;
    if (caption !== view.sample.caption && decision !== "skip") body.caption = caption;
    await api(`/api/samples/${encodeURIComponent(view.sample.id)}/decisions`, body);
    say(`${view.sample.id}: ${decision}${extra.label ? " -> " + extra.label : ""}${extra.reason ? " (" + extra.reason + ")" : ""}`);
    closeReject();
    if (view.at < view.history.length - 1) {
      await forward();
    } else {
      await next();
    }
  } catch (error) {
    say(error.message, true);
  }
}

function relabel(index) {
  const label = view.config.labels[index];
  if (!label || !view.sample) return;
  if (label === view.sample.label) decide("accept");
  else decide("relabel", { label });
}

async function undo() {
  try {
    const answer = await api("/api/undo", { reviewer: reviewer() });
    say(`undid the decision on ${answer.sample_id}`);
    await open(answer.sample_id);
  } catch (error) {
    say(error.message, true);
  }
}

async function back() {
  if (view.at <= 0) return say("no earlier sample in this session");
  view.at -= 1;
  await open(view.history[view.at], false).catch((error) => say(error.message, true));
}

async function forward() {
  if (view.at < view.history.length - 1) {
    view.at += 1;
    await open(view.history[view.at], false).catch((error) => say(error.message, true));
  } else {
    await decide("skip");
  }
}

function openReject() {
  view.rejecting = true;
  $("reject-panel").hidden = false;
}

function closeReject() {
  view.rejecting = false;
  $("reject-panel").hidden = true;
  $("reject-free").value = "";
}

async function showStats() {
  try {
    const stats = await api("/api/stats");
    const kappa = stats.agreement.cohen_kappa;
    $("stats-text").textContent = [
      `reviewed ${stats.reviewed} of ${stats.samples} (complete ${stats.complete})`,
      `verdicts: ${JSON.stringify(stats.verdicts)}`,
      `rejected by reason: ${JSON.stringify(stats.rejected_by_reason)}`,
      `relabelled: ${JSON.stringify(stats.relabelled)}`,
      `agreement: ${stats.agreement.pairs} samples seen twice, Cohen's kappa ${kappa === null ? "-" : kappa.toFixed(3)}`,
      `confusion (rows: first reviewer, columns: second):`,
      ...Object.entries(stats.agreement.confusion).map(([row, cols]) => `  ${row}: ${JSON.stringify(cols)}`),
    ].join("\n");
    $("stats-dialog").showModal();
  } catch (error) {
    say(error.message, true);
  }
}

function zoomImage(img) {
  if (!img.src) return;
  view.zoom = 2;
  $("zoom-img").src = img.src;
  $("zoom-img").style.transform = `scale(${view.zoom})`;
  $("zoom").hidden = false;
}

document.addEventListener("keydown", (event) => {
  const typing = ["INPUT", "TEXTAREA", "SELECT"].includes(document.activeElement.tagName);
  if (event.key === "Escape") {
    document.activeElement.blur();
    closeReject();
    $("zoom").hidden = true;
    return;
  }
  if (document.activeElement === $("caption") && event.key === "Enter" && event.ctrlKey) {
    event.preventDefault();
    document.activeElement.blur();
    decide("accept");
    return;
  }
  if (view.rejecting && !typing && /^[1-9]$/.test(event.key)) {
    const reason = view.config.reject_reasons[Number(event.key) - 1];
    if (reason) decide("reject", { reason });
    return;
  }
  if (typing) return;
  const actions = { a: () => decide("accept"), r: openReject, u: undo, s: () => decide("skip"),
                    j: forward, ArrowRight: forward, k: back, ArrowLeft: back,
                    e: () => $("caption").focus() };
  if (actions[event.key]) {
    event.preventDefault();
    actions[event.key]();
  } else if (/^[1-5]$/.test(event.key)) {
    relabel(Number(event.key) - 1);
  }
});

$("reject-free").addEventListener("keydown", (event) => {
  if (event.key === "Enter" && event.target.value.trim()) decide("reject", { reason: event.target.value.trim() });
});

async function start() {
  view.config = await api("/api/config");
  $("dataset").textContent = `${view.config.dataset} (${view.config.samples} samples)`;
  $("reviewer").value = view.config.default_reviewer || localStorage.getItem("drivemrp-reviewer") || "";
  for (const [id, values] of [["f-label", view.config.labels], ["f-source", view.config.sources],
                              ["f-split", view.config.splits]]) {
    for (const value of values) $(id).add(new Option(value, value));
  }
  $("relabel-buttons").replaceChildren(...view.config.labels.map((label, i) => {
    const button = document.createElement("button");
    button.textContent = `${i + 1} ${label}`;
    button.id = `btn-label-${label}`;
    button.addEventListener("click", () => relabel(i));
    return button;
  }));
  $("reject-reasons").replaceChildren(...view.config.reject_reasons.map((reason) => {
    const item = document.createElement("li");
    const button = document.createElement("button");
    button.textContent = reason;
    button.addEventListener("click", () => decide("reject", { reason }));
    item.appendChild(button);
    return item;
  }));
  $("btn-accept").addEventListener("click", () => decide("accept"));
  $("btn-reject").addEventListener("click", openReject);
  $("btn-undo").addEventListener("click", undo);
  $("btn-skip").addEventListener("click", () => decide("skip"));
  $("btn-prev").addEventListener("click", back);
  $("btn-next").addEventListener("click", forward);
  $("stats-link").addEventListener("click", (event) => { event.preventDefault(); showStats(); });
  $("stats-close").addEventListener("click", () => $("stats-dialog").close());
  for (const id of ["f-label", "f-source", "f-split", "f-decision"]) {
    $(id).addEventListener("change", () => { view.sample = null; next(); });
  }
  $("reviewer").addEventListener("change", () => { say(""); next(); });
  $("reviewer").addEventListener("keydown", (event) => { if (event.key === "Enter") event.target.blur(); });
  for (const id of ["f-label", "f-source", "f-split", "f-decision"]) {   // keys go back to the review at once
    $(id).addEventListener("change", () => $(id).blur());
  }
  for (const id of ["img-bev", "img-front"]) $(id).addEventListener("click", (e) => zoomImage(e.target));
  $("zoom").addEventListener("click", () => { $("zoom").hidden = true; });
  $("zoom").addEventListener("wheel", (event) => {
    event.preventDefault();
    view.zoom = Math.min(8, Math.max(0.5, view.zoom * (event.deltaY < 0 ? 1.2 : 1 / 1.2)));
    $("zoom-img").style.transform = `scale(${view.zoom})`;
  }, { passive: false });
  if ($("reviewer").value) await next();
  else say("enter your reviewer name to start");
}

start().catch((error) => say(error.message, true));
