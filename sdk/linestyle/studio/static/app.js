// linestyle studio: draw keyframes over a shading reference and watch the shot update
// (Wang, Wang & Dorsey, supplementary Fig. 3). Plain ES modules, no build step.

import { api, ApiError } from "./api.js";
import { fitStack, Layer, Sheet } from "./canvas.js";
import { Timeline } from "./timeline.js";

const $ = (id) => document.getElementById(id);
const POLL_WAIT = 10; // seconds a frame-status long poll may wait on the server
const PREFETCH = 2; // drawings fetched at once in the background
const GIVE_UP_MS = 30000; // no answer from the server for this long: say so and stop trying
const UNDO_MS = 20000; // how long "keyframe deleted · Undo" stays
const DRAFT_DELAY_MS = 300; // a draft is sent to the server this long after the last change
const STYLED_KEEP = 96; // stroke-style previews kept in memory

const state = {
  shot: null,
  width: 0,
  height: 0,
  times: [],
  version: 0, // the newest frame version the page knows of
  known: new Map(), // time -> { version, stage } (from the server)
  drawings: new Map(), // time -> { version, stage, bitmap } (fetched)
  inflight: new Map(), // time -> Promise
  references: new Map(), // refKey(kind, time) -> ImageBitmap
  refInflight: new Map(),
  drafts: new Map(), // time -> sheet state (unsaved drawings, one per frame)
  sheetTime: null,
  sheetDirty: false,
  keyframes: [], // from the server: { frame, stage, ... }
  edit: null, // the edit being measured: { jobId, frame, start, since, first, done }
  jobs: [],
  busyKeys: new Set(),
  keyJobs: new Map(), // keyframe time -> its running embedding job (progress in the panel)
  lineSet: null, // the line set drawn for (shots with line sets only)
  unsaved: { count: 0, changed: [], deleted: [] }, // what Save to shot would change
  serverDrafts: new Set(), // frames whose draft the server keeps (survives reload and restart)
  draftTimers: new Map(), // frame -> pending draft upload
  draftSync: new Map(), // frame -> the draft upload in flight (a Promise)
  pendingDrafts: new Set(), // frames whose latest sheet is not on the server yet
  lost: null, // null | "restarted" | "stopped": the server is gone, polling stopped
  styled: new Map(), // `${t}@${version}:${style}` -> ImageBitmap (stroke-style previews)
  styledInflight: new Set(),
  exports: [], // export jobs, newest first
  undo: null, // { frame, timer }: the last delete, while it can be undone
  compareKey: null,
  journalError: null,
};

let timeline;
let sheetHasInkCached = false; // sheet.isEmpty() scans pixels: remembered after every change
let sheet;
let reference;
let generated;

// -- messages ------------------------------------------------------------------------------------
function status(text, error = false) {
  const el = $("status");
  el.textContent = text;
  el.classList.toggle("error", error);
}

function message(text, error = false) {
  const box = $("messages");
  const div = document.createElement("div");
  div.textContent = text;
  if (error) div.className = "error";
  box.prepend(div);
  while (box.children.length > 6) box.lastChild.remove();
}

function failed(err, what) {
  if (err instanceof TypeError && /fetch|network/i.test(err.message)) {
    // No answer at all (the server stopped): the status line and the banner say so, once.
    if (!state.lost) status("the studio server does not answer", true);
    console.warn(what, err);
    return;
  }
  const text = err instanceof ApiError ? err.message : String(err && err.message ? err.message : err);
  message(`${what}: ${text}`, true);
  console.error(what, err);
}

function fmtFrame(t) {
  return String(Number(t));
}

function fmtSeconds(s) {
  if (s === undefined || s === null) return "–";
  return s < 1 ? `${Math.round(s * 1000)} ms` : `${s.toFixed(2)} s`;
}

// -- frames --------------------------------------------------------------------------------------
function currentTime() {
  return timeline.time;
}

function fetchDrawing(t) {
  if (state.inflight.has(t)) return state.inflight.get(t);
  const p = api
    .drawing(t)
    .then((d) => {
      const have = state.drawings.get(t);
      if (!have || d.version >= have.version) state.drawings.set(t, d);
      const known = state.known.get(t);
      if (!known || d.version > known.version) {
        state.known.set(t, { version: d.version, stage: d.stage });
      }
      return state.drawings.get(t);
    })
    .finally(() => state.inflight.delete(t));
  state.inflight.set(t, p);
  return p;
}

function fresh(t) {
  const have = state.drawings.get(t);
  const known = state.known.get(t);
  return have && (!known || have.version >= known.version);
}

function strokeStyle() {
  return $("stroke-style").value || "";
}

function showGenerated(t) {
  const d = state.drawings.get(t);
  if (d) {
    let bitmap = d.bitmap;
    let key = `${t}@${d.version}`;
    const style = strokeStyle();
    if (style) {
      const styled = state.styled.get(`${key}:${style}`);
      if (styled) {
        bitmap = styled;
        key = `${key}:${style}`;
      } else if (!timeline.playing) {
        fetchStyled(t, style);
      }
    }
    if (generated.key !== key) {
      generated.show(bitmap, key);
      generated.time = t;
      generated.version = d.version;
      generated.stage = d.stage;
      noteShown(t, d.version);
    }
  }
  updateBadge();
  if ($("compare-toggle").checked) refreshCompare();
}

/** The current frame redrawn in a stroke style (the picker's preview on the canvas). */
async function fetchStyled(t, style) {
  const want = `${t}:${style}`;
  if (state.styledInflight.has(want) || state.lost) return;
  state.styledInflight.add(want);
  try {
    const d = await api.drawing(t, style);
    state.styled.set(`${t}@${d.version}:${style}`, d.bitmap);
    while (state.styled.size > STYLED_KEEP) state.styled.delete(state.styled.keys().next().value);
    if (currentTime() === t && strokeStyle() === style) showGenerated(t);
  } catch (err) {
    failed(err, `stroke style ${style} at frame ${fmtFrame(t)}`);
  } finally {
    state.styledInflight.delete(want);
  }
}

async function refreshGenerated(t) {
  if (fresh(t)) {
    showGenerated(t);
    return;
  }
  showGenerated(t); // an older version meanwhile, if any
  try {
    await fetchDrawing(t);
  } catch (err) {
    failed(err, `frame ${fmtFrame(t)}`);
    return;
  }
  if (currentTime() === t) showGenerated(t);
}

function referenceKind() {
  return $("reference").value;
}

/** One name per reference image: its kind, frame and line set (prefetch checks the same). */
function refKey(kind, t) {
  return `${kind}:${t}:${state.lineSet || ""}`;
}

function fetchReference(kind, t) {
  const key = refKey(kind, t);
  if (state.references.has(key)) return Promise.resolve(state.references.get(key));
  if (state.refInflight.has(key)) return state.refInflight.get(key);
  const p = (kind === "shading" ? api.shading(t, state.lineSet) : api.map(t, kind))
    .then(({ bitmap }) => {
      state.references.set(key, bitmap);
      return bitmap;
    })
    .finally(() => state.refInflight.delete(key));
  state.refInflight.set(key, p);
  return p;
}

async function refreshReference(t) {
  const kind = referenceKind();
  const key = refKey(kind, t);
  if (reference.key === key) return;
  try {
    const bitmap = await fetchReference(kind, t);
    if (currentTime() === t && referenceKind() === kind) reference.show(bitmap, key);
  } catch (err) {
    failed(err, `reference ${kind} of frame ${fmtFrame(t)}`);
  }
}

/** Background fetching: stale drawings nearest the playhead first, then references. */
let prefetching = 0;
let prefetchFailures = 0; // in a row: back off, never a tight retry loop against a lost server
let prefetchTimer = null;
function prefetch() {
  if (state.lost || prefetchTimer !== null) return;
  while (prefetching < PREFETCH) {
    const here = currentTime();
    const order = state.times
      .filter((t) => !fresh(t) && !state.inflight.has(t) && state.known.has(t))
      .sort((a, b) => Math.abs(a - here) - Math.abs(b - here));
    let job = null;
    if (order.length) {
      const t = order[0];
      job = fetchDrawing(t).then(() => {
        if (currentTime() === t) showGenerated(t);
      });
    } else {
      const kind = referenceKind();
      const t = state.times.find(
        (s) => !state.references.has(refKey(kind, s)) && !state.refInflight.has(refKey(kind, s)),
      );
      if (t === undefined) return;
      job = fetchReference(kind, t);
    }
    prefetching += 1;
    job
      .then(() => {
        prefetchFailures = 0;
      })
      .catch(() => {
        prefetchFailures += 1;
      })
      .finally(() => {
        prefetching -= 1;
        if (prefetchFailures && prefetchTimer === null) {
          prefetchTimer = setTimeout(() => {
            prefetchTimer = null;
            prefetch();
          }, Math.min(5000, 250 * 2 ** Math.min(prefetchFailures, 5)));
        } else {
          prefetch();
        }
      });
  }
}

// -- the sheet (a drawing per frame) -------------------------------------------------------------
function stashSheet() {
  if (state.sheetTime === null) return;
  if (state.sheetDirty) {
    if (sheet.isEmpty() && !sheet.canUndo) state.drafts.delete(state.sheetTime);
    else state.drafts.set(state.sheetTime, sheet.state());
  }
}

function loadSheet(t) {
  if (state.sheetTime === t) return;
  if (state.draftTimers.has(state.sheetTime)) syncDraft(state.sheetTime); // before it is stashed
  stashSheet();
  const draft = state.drafts.get(t);
  sheet.reset(draft || null);
  state.sheetTime = t;
  state.sheetDirty = false;
  if (!draft && state.serverDrafts.has(t)) loadServerDraft(t);
  updateEditing();
}

/** A draft the server kept (from before a reload or a restart) back on the sheet. */
async function loadServerDraft(t) {
  try {
    const { bitmap } = await api.draft(t);
    if (state.sheetTime === t && sheet.isEmpty() && !sheet.canUndo) {
      sheet.restoreDraft(bitmap);
      message(`frame ${fmtFrame(t)}: your draft is back on the sheet`);
    }
  } catch (err) {
    if (err instanceof ApiError && err.status === 404) state.serverDrafts.delete(t);
    else failed(err, `draft at frame ${fmtFrame(t)}`);
  }
}

function scheduleDraft(t) {
  clearTimeout(state.draftTimers.get(t));
  state.pendingDrafts.add(t);
  state.draftTimers.set(
    t,
    setTimeout(() => syncDraft(t), DRAFT_DELAY_MS),
  );
}

/** Send the sheet of frame t (the current sheet) to the server, or drop the draft if empty;
 * one upload per frame at a time, in order (a keyframe upload waits for it: see submitKeyframe). */
function syncDraft(t) {
  clearTimeout(state.draftTimers.get(t));
  state.draftTimers.delete(t);
  if (state.sheetTime !== t) return Promise.resolve();
  const empty = sheet.isEmpty();
  const blob = empty ? null : sheet.toDraftBlob(); // the canvas is copied at the call
  const prev = state.draftSync.get(t) || Promise.resolve();
  const p = prev.then(() => sendDraft(t, empty, blob));
  state.draftSync.set(t, p);
  p.finally(() => {
    if (state.draftSync.get(t) === p) state.draftSync.delete(t);
  });
  return p;
}

async function sendDraft(t, empty, pending) {
  const blob = await pending;
  try {
    if (empty) {
      if (state.serverDrafts.has(t)) await api.deleteDraft(t);
      state.serverDrafts.delete(t);
    } else {
      await api.putDraft(t, blob);
      state.serverDrafts.add(t);
    }
    if (!state.draftTimers.has(t)) state.pendingDrafts.delete(t);
  } catch (err) {
    failed(err, `keeping the draft of frame ${fmtFrame(t)}`);
  }
  timeline.setDrafts(state.serverDrafts);
}

function sheetHasInk() {
  return !sheet.isEmpty();
}

function updateEditing() {
  const ink = sheetHasInkCached;
  $("stack").classList.toggle("editing", ink && $("show-sheet").checked);
  $("undo").disabled = !sheet.canUndo;
  $("redo").disabled = !sheet.canRedo;
  $("clear").disabled = !ink;
  updateBadge();
}

function updateBadge() {
  const t = currentTime();
  const key = keyAt(t);
  const badge = $("badge");
  const parts = [];
  const d = state.drawings.get(t);
  if (key) parts.push(`keyframe ${fmtFrame(t)} · ${key.stage === "queued" ? "embedding" : key.stage}`);
  else if (!state.keyframes.length) parts.push(`preset ${state.shot.default_preset || ""}`.trim());
  else if (d && d.stage) parts.push(d.stage === "z0" ? "in-between · z0 preview" : "in-between · refined");
  const style = strokeStyle();
  if (style) parts.push(generated.key && generated.key.endsWith(`:${style}`) ? `${style} strokes (preview)` : `${style} strokes…`);
  if (sheetHasInkCached && state.sheetTime === t) parts.push("my drawing");
  badge.textContent = parts.join(" · ");
  badge.classList.toggle("key", Boolean(key));
}

// -- keyframes -----------------------------------------------------------------------------------
function keyAt(t) {
  return state.keyframes.find((k) => Math.abs(k.frame - t) < 1e-6) || null;
}

async function refreshKeyframes() {
  if (state.lost) return;
  try {
    const { keyframes, unsaved } = await api.keyframes();
    state.keyframes = keyframes;
    if (unsaved) setUnsaved(unsaved);
  } catch (err) {
    failed(err, "keyframes");
    return;
  }
  renderKeyframes();
}

function setUnsaved(u) {
  state.unsaved = u;
  const el = $("unsaved");
  el.hidden = !u.count;
  el.textContent = u.count ? `${u.count} unsaved change${u.count === 1 ? "" : "s"}` : "";
  el.title = u.count
    ? `not in the shot yet — keyframes ${[...u.changed, ...u.deleted.map((t) => `${t} (deleted)`)]
        .map(String)
        .join(", ")}; they are kept in the output folder's journal until you save`
    : "";
  $("save").classList.toggle("unsaved", Boolean(u.count));
}

function renderKeyframes() {
  const list = $("key-list");
  list.replaceChildren();
  const here = currentTime();
  for (const k of state.keyframes) {
    const li = document.createElement("li");
    li.dataset.frame = String(k.frame);
    if (Math.abs(k.frame - here) < 1e-6) li.classList.add("current");
    const go = document.createElement("button");
    go.className = "goto";
    go.textContent = fmtFrame(k.frame);
    go.title = `go to frame ${fmtFrame(k.frame)}`;
    go.addEventListener("click", () => timeline.seek(timeline.indexOf(k.frame), "key"));
    const stage = document.createElement("span");
    stage.className = `stage ${k.stage}`;
    stage.textContent = keyStageText(k);
    if (k.saved === false) {
      const tag = document.createElement("span");
      tag.className = "tag-unsaved";
      tag.textContent = "unsaved";
      tag.title = "not in the shot's sidecar yet: Save to shot";
      stage.append(" ", tag);
    }
    const edit = document.createElement("button");
    edit.textContent = Math.abs(k.frame - here) < 1e-6 && sheetHasInkCached ? "Replace" : "Edit";
    edit.className = "key-edit";
    edit.title = "Edit: put the keyframe's drawing on the sheet · Replace: embed the sheet instead";
    edit.disabled = !k.has_drawing && edit.textContent === "Edit";
    edit.addEventListener("click", () => {
      if (edit.textContent === "Replace") submitKeyframe(k.frame);
      else editKeyframe(k.frame);
    });
    const del = document.createElement("button");
    del.textContent = "Delete";
    del.className = "key-delete";
    del.title = `delete the keyframe at frame ${fmtFrame(k.frame)}`;
    del.addEventListener("click", () => deleteKeyframe(k.frame));
    li.append(go, stage, edit, del);
    list.append(li);
  }
  $("key-empty").hidden = state.keyframes.length > 0;
  timeline.setKeyframes(state.keyframes.map((k) => k.frame));
  $("add-key").textContent = keyAt(here) ? "Replace keyframe (K)" : "Add keyframe (K)";
  updateBadge();
  if ($("compare-toggle").checked) refreshCompare();
}

function keyStageText(k) {
  const labels = { queued: "embedding…", z0: "z0 preview · refining", refined: "refined" };
  let text = labels[k.stage] || k.stage;
  const job = state.keyJobs.get(k.frame);
  if (job && k.stage !== "refined") text += ` ${Math.round(job.progress * 100)}%`;
  if (k.stage === "refined" && k.report && k.report.final_loss !== undefined) {
    text += ` · loss ${Number(k.report.final_loss).toFixed(3)}`;
  }
  if (k.unpaired_ink !== null && k.unpaired_ink !== undefined && k.unpaired_ink >= 0.05) {
    text += ` · ${Math.round(k.unpaired_ink * 100)} % unpaired ink`;
  }
  return text;
}

async function editKeyframe(t) {
  timeline.seek(timeline.indexOf(t), "key");
  try {
    const { bitmap } = await api.keyDrawing(t);
    loadSheet(t);
    sheet.loadInk(bitmap);
    message(`frame ${fmtFrame(t)}: the keyframe's drawing is on the sheet; edit it, then press K`);
  } catch (err) {
    failed(err, `keyframe ${fmtFrame(t)}`);
  }
}

async function submitKeyframe(t = currentTime()) {
  if (state.busyKeys.has(t)) return;
  loadSheet(t);
  if (!sheetHasInk() && keyAt(t)) {
    message(`frame ${fmtFrame(t)} is a keyframe: Edit puts its drawing on the sheet; K replaces it`);
    return;
  }
  if (!sheetHasInk()) {
    // Nothing drawn: offer to pin the frame as it looks now (its generated drawing).
    const ok = await ask(
      `The sheet at frame ${fmtFrame(t)} is empty. Make a keyframe from this frame's generated drawing?`,
      "Use the generated drawing",
    );
    if (!ok) {
      message(`frame ${fmtFrame(t)}: no keyframe added (draw on the sheet, then press K)`);
      return;
    }
    await startFromFrame();
    if (!sheetHasInk()) {
      message(`frame ${fmtFrame(t)}: draw something first`, true);
      return;
    }
  }
  state.busyKeys.add(t);
  const replace = Boolean(keyAt(t));
  try {
    // A draft upload of this sheet must not land after the keyframe (which retires the draft).
    clearTimeout(state.draftTimers.get(t));
    state.draftTimers.delete(t);
    await (state.draftSync.get(t) || Promise.resolve());
    const blob = await sheet.toBlob();
    const start = performance.now();
    const since = state.version;
    const res = replace ? await api.replaceKeyframe(t, blob) : await api.addKeyframe(t, blob);
    state.edit = { jobId: res.job.id, frame: t, start, since, first: null, job: res.job };
    $("t-first").textContent = "…";
    $("t-z0").textContent = "…";
    $("t-refined").textContent = "…";
    message(`frame ${fmtFrame(t)}: keyframe ${replace ? "replaced" : "added"}; embedding…`);
    // The drawing now lives in the keyframe: clear the sheet to watch the shot update (the server
    // dropped the frame's draft when it took the keyframe).
    state.drafts.delete(t);
    clearTimeout(state.draftTimers.get(t));
    state.draftTimers.delete(t);
    state.pendingDrafts.delete(t);
    state.serverDrafts.delete(t);
    timeline.setDrafts(state.serverDrafts);
    sheet.reset(null);
    state.sheetDirty = false;
    sheetHasInkCached = false;
    updateEditing();
    await refreshKeyframes();
    watchJob(res.job.id);
  } catch (err) {
    failed(err, `keyframe at frame ${fmtFrame(t)}`);
  } finally {
    state.busyKeys.delete(t);
  }
}

async function deleteKeyframe(t) {
  try {
    const res = await api.deleteKeyframe(t);
    state.edit = {
      jobId: res.job.id,
      frame: t,
      start: performance.now(),
      since: state.version,
      first: null,
      job: res.job,
    };
    message(`frame ${fmtFrame(t)}: keyframe deleted (Undo brings it back)`);
    offerUndo(t);
    await refreshKeyframes();
    watchJob(res.job.id);
  } catch (err) {
    failed(err, `delete keyframe ${fmtFrame(t)}`);
  }
}

function offerUndo(t) {
  if (state.undo) clearTimeout(state.undo.timer);
  state.undo = { frame: t, timer: setTimeout(closeUndo, UNDO_MS) };
  $("toast-text").textContent = `Keyframe ${fmtFrame(t)} deleted.`;
  $("toast").hidden = false;
}

function closeUndo() {
  if (state.undo) clearTimeout(state.undo.timer);
  state.undo = null;
  $("toast").hidden = true;
}

async function undoDelete() {
  const u = state.undo;
  if (!u) return false;
  closeUndo();
  try {
    const res = await api.restoreKeyframe(u.frame);
    message(`frame ${fmtFrame(u.frame)}: keyframe restored`);
    await refreshKeyframes();
    watchJob(res.job.id);
  } catch (err) {
    failed(err, `undo the delete at frame ${fmtFrame(u.frame)}`);
  }
  return true;
}

/** A modal question with two answers; resolves true for the first. */
function ask(text, yes = "OK", no = "Cancel") {
  const dlg = $("confirm");
  $("confirm-text").textContent = text;
  $("confirm-yes").textContent = yes;
  $("confirm-no").textContent = no;
  dlg.returnValue = "";
  return new Promise((resolve) => {
    dlg.addEventListener("close", () => resolve(dlg.returnValue === "yes"), { once: true });
    dlg.showModal();
    $("confirm-yes").focus();
  });
}

/** The first regenerated frame on screen after an edit: the edit-to-preview time. */
function noteShown(t, version) {
  const e = state.edit;
  if (!e || e.first !== null || version <= e.since) return;
  e.first = (performance.now() - e.start) / 1000;
  $("t-first").textContent = fmtSeconds(e.first);
  window.studio.lastPreviewSeconds = e.first;
}

// -- jobs ----------------------------------------------------------------------------------------
const watched = new Set();
async function watchJob(id, { onDone } = {}) {
  if (watched.has(id)) return;
  watched.add(id);
  let lastPhase = null;
  try {
    for (;;) {
      let job;
      try {
        job = await api.job(id);
      } catch (err) {
        failed(err, `job ${id}`);
        return;
      }
      showJob(job);
      if (job.phase !== lastPhase) {
        lastPhase = job.phase;
        if (job.kind !== "export" && job.kind !== "initial") refreshKeyframes();
      }
      if (["done", "cancelled", "failed"].includes(job.state)) {
        if (job.state === "failed") message(`${job.kind}: ${job.error}`, true);
        else if (job.state === "done" && job.kind !== "export" && job.kind !== "initial") {
          const at = job.frame !== null && job.frame !== undefined ? ` frame ${fmtFrame(job.frame)}` : "";
          message(`${job.kind}${at}: shot up to date (${(job.result || {}).frames || 0} frames drawn)`);
        }
        if (job.kind !== "export") refreshKeyframes();
        if (onDone) onDone(job);
        return;
      }
      await new Promise((r) => setTimeout(r, 200));
    }
  } finally {
    watched.delete(id);
  }
}

/** The progress line of a job: it names the frame the job works on now (job.focus), and the
 * edited frame only when that is another one. */
function jobLine(job) {
  const has = (v) => v !== null && v !== undefined;
  const focus = has(job.focus) ? job.focus : job.frame;
  const where = has(focus) ? `frame ${fmtFrame(focus)}: ` : "";
  const why =
    has(job.frame) && has(focus) && job.frame !== focus
      ? ` (${job.kind} of frame ${fmtFrame(job.frame)})`
      : ` (${job.kind})`;
  return `${where}${job.state === "running" ? job.phase : job.state}${job.message ? ` — ${job.message}` : ""}${why}`;
}

function showJob(job) {
  $("job-bar").style.width = `${Math.round(job.progress * 100)}%`;
  const has = (v) => v !== null && v !== undefined;
  const focus = has(job.focus) ? job.focus : job.frame;
  const finished = ["done", "cancelled", "failed"].includes(job.state);
  if (["add", "replace", "refine", "restore"].includes(job.kind)) {
    // The progress belongs to the keyframe being worked on, which need not be the edited one.
    for (const [t, j] of state.keyJobs) if (j.id === job.id && (finished || t !== focus)) state.keyJobs.delete(t);
    if (!finished && has(focus) && keyAt(focus)) state.keyJobs.set(focus, job);
    for (const li of $("key-list").children) {
      const k = keyAt(Number(li.dataset.frame));
      if (k) li.querySelector(".stage").firstChild.textContent = keyStageText(k);
    }
  }
  $("job-text").textContent = jobLine(job);
  const e = state.edit;
  if (e && e.jobId === job.id) {
    const tm = job.timings || {};
    if (tm.first_frame !== undefined && e.first !== null) {
      $("t-first").textContent = `${fmtSeconds(e.first)} · server ${fmtSeconds(tm.first_frame)}`;
    }
    if (tm.z0_done !== undefined) $("t-z0").textContent = fmtSeconds(tm.z0_done);
    if (tm.refined_done !== undefined) $("t-refined").textContent = fmtSeconds(tm.refined_done);
    if (job.state === "cancelled") $("t-refined").textContent = "superseded";
    e.job = job;
  }
}

// -- frame updates from the server (long polling) ------------------------------------------------
function applyStatus(s) {
  for (const f of s.frames) {
    const have = state.known.get(f.frame);
    if (!have || f.version >= have.version) {
      state.known.set(f.frame, { version: f.version, stage: f.stage });
    }
  }
  state.version = Math.max(state.version, s.version);
  if (s.unsaved) {
    const before = state.unsaved.count;
    setUnsaved(s.unsaved);
    if (before !== s.unsaved.count) refreshKeyframes();
  }
  if (s.journal_error && s.journal_error !== state.journalError) message(s.journal_error, true);
  state.journalError = s.journal_error || null;
  // Without keyframes every frame is drawn with the bundle's preset: not "refined" work.
  const preset = !state.keyframes.length;
  const quality = new Map();
  for (const [t, k] of state.known) {
    quality.set(t, k.stage === "pending" ? "none" : preset ? "preset" : k.stage);
  }
  timeline.setQuality(quality);
  const c = s.stages || {};
  $("frame-stages").textContent = preset
    ? `frames: ${c.refined || 0} drawn with the preset ${state.shot.default_preset || ""} · ${c.pending || 0} pending`
    : `frames: ${c.refined || 0} refined · ${c.z0 || 0} z0 · ${c.pending || 0} pending`;
  if (s.frames.some((f) => f.frame === currentTime())) refreshGenerated(currentTime());
  for (const job of s.jobs || []) {
    if (job.kind !== "export" && !watched.has(job.id)) watchJob(job.id);
  }
  if (!(s.jobs || []).length && !watched.size) {
    $("job-bar").style.width = "0%";
    $("job-text").textContent = "idle";
  }
  prefetch();
}

async function pollFrames() {
  let failures = 0;
  let since = 0;
  while (!state.lost) {
    try {
      const s = await api.frameStatus(state.version, POLL_WAIT);
      applyStatus(s);
      failures = 0;
    } catch (err) {
      if (err instanceof ApiError && (err.status === 401 || err.status === 403)) {
        // A server answers but refuses this page's token: it is a new server (a restart).
        lostServer("restarted");
        return;
      }
      failures += 1;
      if (failures === 1) since = performance.now();
      if (performance.now() - since > GIVE_UP_MS) {
        lostServer("stopped");
        return;
      }
      status(`the studio server does not answer; trying again (${failures})…`, true);
      await new Promise((r) => setTimeout(r, Math.min(2000, 250 * failures)));
      continue;
    }
    if (failures === 0) status(readyText());
  }
}

/** The server is gone: one line saying what to do, and no more requests (no endless retry). */
function lostServer(why) {
  state.lost = why;
  timeline.pause();
  const shot = state.shot ? state.shot.shot : "SHOT";
  const text =
    why === "restarted"
      ? "The studio server was restarted: open the address it printed (it ends in ?token=…); this page's link no longer works. Your keyframes and drafts were kept."
      : `The studio server stopped: run linestyle studio ${shot} again and open the address it prints.`;
  $("banner-text").textContent = text;
  $("banner-retry").hidden = why !== "stopped";
  $("banner").hidden = false;
  status(why === "restarted" ? "server restarted" : "server stopped", true);
  window.studio.lost = why;
  window.studio.lostAt = Date.now();
}

function reconnect() {
  state.lost = null;
  $("banner").hidden = true;
  window.studio.lost = null;
  status("reconnecting…");
  pollFrames();
}

function readyText() {
  const s = state.shot;
  return `${s.frames.length} frames · ${s.fps} fps · ${state.width}×${state.height}`;
}

// -- start from ... ------------------------------------------------------------------------------
function nprLabel() {
  return `sc${$("npr-sc").value}-rv${$("npr-rv").value}-ar${$("npr-ar").value}`;
}

async function startFromNPR() {
  const t = currentTime();
  try {
    const { bitmap } = await api.npr(t, nprLabel());
    loadSheet(t);
    sheet.loadInk(bitmap);
    message(`frame ${fmtFrame(t)}: NPR ${nprLabel()} on the sheet`);
  } catch (err) {
    failed(err, `NPR of frame ${fmtFrame(t)}`);
  }
}

async function startFromFrame() {
  const t = currentTime();
  try {
    const d = fresh(t) ? state.drawings.get(t) : await fetchDrawing(t);
    // (the drawing as generated: a stroke-style preview is not what the model makes)
    loadSheet(t);
    sheet.loadInk(d.bitmap);
  } catch (err) {
    failed(err, `frame ${fmtFrame(t)}`);
  }
}

// -- export and save -----------------------------------------------------------------------------
async function exportShot(kind) {
  const style = $("stroke-style").value || null;
  try {
    // "as generated" is asked for by name: the server's default is the sidecar's stroke style
    const res = await api.exportShot(kind, style || "keyframe");
    message(`export ${kind}${style ? ` (${style})` : ""} started`);
    state.exports.unshift(res.job);
    renderExports();
    watchJob(res.job.id, {
      onDone: async (job) => {
        const i = state.exports.findIndex((j) => j.id === job.id);
        if (i >= 0) state.exports[i] = job;
        renderExports();
        if (job.state !== "done") return;
        const r = job.result || {};
        const files = r.files || [];
        message(`export ${kind}: ${files.length} file(s) in ${r.folder} — Download in Exports`);
        window.studio.lastExport = job;
      },
    });
  } catch (err) {
    failed(err, `export ${kind}`);
  }
}

function renderExports() {
  const list = $("export-list");
  list.replaceChildren();
  for (const job of state.exports.slice(0, 8)) {
    const li = document.createElement("li");
    const r = job.result || {};
    const files = r.files || [];
    const label = document.createElement("span");
    const kind = (r.kind || (job.message && job.message.split(" ")[0]) || "export").toUpperCase();
    label.textContent =
      job.state === "done"
        ? `${kind}${r.stroke_style ? ` · ${r.stroke_style}` : ""} · ${files.length} file${files.length === 1 ? "" : "s"}`
        : `${job.kind} · ${job.state}`;
    li.append(label);
    if (job.state === "done" && files.length) {
      const btn = document.createElement("button");
      btn.className = "download";
      btn.textContent = files.length === 1 ? "Download" : "Download .zip";
      btn.title = files.length === 1 ? files[0] : `${files.length} files in one ZIP`;
      btn.addEventListener("click", () => download(job));
      li.append(btn);
    }
    list.append(li);
  }
  $("export-empty").hidden = state.exports.length > 0;
}

async function download(job) {
  const files = (job.result || {}).files || [];
  try {
    const { blob, name } = files.length === 1 ? await api.jobFile(job.id, 0) : await api.jobArchive(job.id);
    const a = document.createElement("a");
    a.href = URL.createObjectURL(blob);
    a.download = name;
    document.body.append(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(a.href), 10000);
    window.studio.lastDownload = { name, size: blob.size };
  } catch (err) {
    failed(err, "download");
  }
}

async function save() {
  try {
    const r = await api.save();
    if (r.unsaved) setUnsaved(r.unsaved);
    refreshKeyframes();
    let text = `saved ${r.keyframes.length} keyframe(s) to ${r.sidecar}`;
    if (r.unrefined && r.unrefined.length) {
      text += ` (not refined yet: ${r.unrefined.map(fmtFrame).join(", ")})`;
    }
    message(text);
    window.studio.lastSave = r;
  } catch (err) {
    failed(err, "save");
  }
}

// -- compare: the artist's drawing beside what the model generated -------------------------------
function pct(v) {
  return `${Math.round(v * 100)} %`;
}

function paint(canvas, bitmap, white = true) {
  canvas.width = state.width;
  canvas.height = state.height;
  const c = canvas.getContext("2d");
  c.clearRect(0, 0, canvas.width, canvas.height);
  if (white) {
    c.fillStyle = "#fff";
    c.fillRect(0, 0, canvas.width, canvas.height);
  }
  if (bitmap) c.drawImage(bitmap, 0, 0, canvas.width, canvas.height);
}

async function refreshCompare() {
  const on = $("compare-toggle").checked;
  $("compare").hidden = !on;
  $("stack").hidden = on;
  if (!on) {
    state.compareKey = null;
    return;
  }
  const t = currentTime();
  const k = keyAt(t);
  const info = $("cmp-info");
  if (!k || !k.has_drawing) {
    state.compareKey = null;
    for (const id of ["cmp-mine", "cmp-dropped", "cmp-generated"]) paint($(id), null, id !== "cmp-dropped");
    info.textContent = `Frame ${fmtFrame(t)} is not a keyframe: go to one (Shift+← / Shift+→) to compare.`;
    window.studio.compared = null;
    return;
  }
  const d = state.drawings.get(t);
  const key = `${t}@${d ? d.version : 0}@${k.revision}@${k.stage}@${k.code_hash}@${k.unpaired_ink}`;
  if (state.compareKey === key) return;
  state.compareKey = key;
  try {
    const [mine, gen, cmp, dropped] = await Promise.all([
      api.keyDrawing(t),
      fresh(t) ? Promise.resolve(state.drawings.get(t)) : fetchDrawing(t),
      api.compare(t),
      api.dropped(t),
    ]);
    if (state.compareKey !== key) return;
    paint($("cmp-mine"), mine.bitmap);
    paint($("cmp-dropped"), dropped.bitmap, false);
    $("cmp-dropped").hidden = !$("show-dropped").checked;
    paint($("cmp-generated"), gen.bitmap);
    const loss = (v) => (v === null || v === undefined ? "–" : Number(v).toFixed(4));
    const parts = [
      `keyframe ${fmtFrame(t)} (${k.stage})`,
      `embedding loss ${loss(cmp.loss)} (StyleNet start ${loss(cmp.z0_loss)})`,
      `${pct(cmp.dropped_ink)} of your ink is not reproduced (red)`,
      `${pct(cmp.added_ink)} of the generated ink is not in your drawing`,
    ];
    if (cmp.unpaired_ink !== null && cmp.unpaired_ink !== undefined) {
      parts.push(`${pct(cmp.unpaired_ink)} unpaired ink: these strokes cannot be reproduced at other frames`);
    }
    info.textContent = parts.join(" · ");
    window.studio.compared = cmp;
  } catch (err) {
    state.compareKey = null;
    failed(err, `compare keyframe ${fmtFrame(t)}`);
  }
}

// -- navigation ----------------------------------------------------------------------------------
function onFrame(index, source) {
  const t = state.times[index];
  $("frame-no").textContent = fmtFrame(t);
  loadSheet(t); // every frame has its own sheet (and undo history)
  refreshGenerated(t);
  refreshReference(t);
  renderKeyframes();
  if ($("compare-toggle").checked) refreshCompare();
  prefetch();
}

function setTool(tool) {
  sheet.tool = tool;
  $("tool-pen").classList.toggle("active", tool === "pen");
  $("tool-eraser").classList.toggle("active", tool === "eraser");
  $("tool-pen").setAttribute("aria-pressed", String(tool === "pen"));
  $("tool-eraser").setAttribute("aria-pressed", String(tool === "eraser"));
  $("stack").classList.toggle("eraser", tool === "eraser");
}

function setWidth(w) {
  const v = Math.min(6, Math.max(0.5, w));
  sheet.lineWidth = v;
  $("width").value = String(v);
  $("width-out").textContent = v.toFixed(2).replace(/\.?0+$/, "") || "0";
}

const CONTROLS = "button, input, select, textarea, a[href], summary, [tabindex], [contenteditable]";

/** The focused control, if any: while one has the keyboard focus its keys act on it. */
function focusedControl() {
  const el = document.activeElement;
  if (!el || el === document.body || el === document.documentElement) return null;
  return el.matches(CONTROLS) ? el : null;
}

function bindKeys() {
  window.addEventListener("keydown", (ev) => {
    if (ev.defaultPrevented || document.querySelector("dialog[open]")) return;
    const control = focusedControl();
    if (control) {
      // Space presses the button, arrows move the slider, letters type: shortcuts wait.
      if (ev.key === "Escape") control.blur();
      return;
    }
    const ctrl = ev.ctrlKey || ev.metaKey;
    const key = ev.key;
    if (ctrl && (key === "s" || key === "S")) {
      ev.preventDefault();
      save();
      return;
    }
    if (ctrl && (key === "z" || key === "Z")) {
      ev.preventDefault();
      if (ev.shiftKey) sheet.redo();
      else if (!sheet.undo() && !(state.undo && undoDelete())) {
        message("nothing to undo on this frame's sheet");
      }
      return;
    }
    if (ctrl && (key === "y" || key === "Y")) {
      ev.preventDefault();
      sheet.redo();
      return;
    }
    if (ctrl || ev.altKey) return;
    switch (key) {
      case " ":
        ev.preventDefault();
        timeline.toggle();
        break;
      case "ArrowRight":
        ev.preventDefault();
        timeline.pause();
        if (ev.shiftKey) timeline.jumpKey(1);
        else timeline.step(1);
        break;
      case "ArrowLeft":
        ev.preventDefault();
        timeline.pause();
        if (ev.shiftKey) timeline.jumpKey(-1);
        else timeline.step(-1);
        break;
      case "Home":
        ev.preventDefault();
        timeline.seek(0);
        break;
      case "End":
        ev.preventDefault();
        timeline.seek(state.times.length - 1);
        break;
      case "k":
      case "K":
        ev.preventDefault();
        timeline.pause();
        submitKeyframe();
        break;
      case "b":
      case "B":
        setTool("pen");
        break;
      case "e":
      case "E":
        setTool("eraser");
        break;
      case "[":
        setWidth(sheet.lineWidth - 0.25);
        break;
      case "]":
        setWidth(sheet.lineWidth + 0.25);
        break;
      case "c":
      case "C":
        $("compare-toggle").checked = !$("compare-toggle").checked;
        refreshCompare();
        break;
      case "?":
        ev.preventDefault();
        $("shortcuts").showModal();
        break;
      default:
    }
  });
}

function bindControls() {
  $("play").addEventListener("click", () => timeline.toggle());
  $("tool-pen").addEventListener("click", () => setTool("pen"));
  $("tool-eraser").addEventListener("click", () => setTool("eraser"));
  $("width").addEventListener("input", (ev) => setWidth(Number(ev.target.value)));
  $("undo").addEventListener("click", () => sheet.undo());
  $("redo").addEventListener("click", () => sheet.redo());
  $("clear").addEventListener("click", () => sheet.clear());
  $("from-npr").addEventListener("click", startFromNPR);
  $("from-frame").addEventListener("click", startFromFrame);
  $("add-key").addEventListener("click", () => submitKeyframe());
  $("save").addEventListener("click", save);
  for (const kind of ["png", "gif", "svg"]) {
    $(`export-${kind}`).addEventListener("click", () => exportShot(kind));
  }
  const opacity = () => {
    const v = Number($("ref-opacity").value);
    $("ref-out").textContent = String(v);
    $("layer-reference").style.opacity = String(v / 100);
  };
  $("ref-opacity").addEventListener("input", opacity);
  opacity();
  $("reference").addEventListener("change", () => {
    reference.key = null;
    refreshReference(currentTime());
    prefetch();
  });
  $("show-generated").addEventListener("change", (ev) => {
    $("layer-generated").hidden = !ev.target.checked;
  });
  $("show-sheet").addEventListener("change", (ev) => {
    $("layer-sheet").style.visibility = ev.target.checked ? "visible" : "hidden";
    updateEditing();
  });
  // Sliders, buttons and check boxes used with the pointer give the keyboard back to the shortcuts
  // (a keyboard user who tabbed to one keeps it: its keys act on it).
  document.addEventListener(
    "pointerup",
    () =>
      setTimeout(() => {
        const el = document.activeElement;
        if (el && el.matches("input[type=range], button, input[type=checkbox]") && !el.closest("dialog")) el.blur();
      }, 0),
    true,
  );
  $("help").addEventListener("click", () => $("shortcuts").showModal());
  $("toast-undo").addEventListener("click", undoDelete);
  $("banner-retry").addEventListener("click", reconnect);
  $("compare-toggle").addEventListener("change", refreshCompare);
  $("show-dropped").addEventListener("change", (ev) => {
    $("cmp-dropped").hidden = !ev.target.checked;
  });
  $("stroke-style").addEventListener("change", () => showGenerated(currentTime()));
  window.addEventListener("beforeunload", (ev) => {
    if (needsLeavePrompt()) {
      ev.preventDefault();
      ev.returnValue = ""; // the browser asks "Leave site? Changes you made may not be saved."
    }
  });
  $("layer-sheet").addEventListener("pointerdown", (ev) => {
    const hint = $("pressure-hint");
    if (ev.pointerType === "pen" || ev.pointerType === "touch") {
      hint.textContent = `pressure: ${ev.pointerType} ${ev.pressure.toFixed(2)}`;
    } else {
      hint.textContent = "pressure: mouse (constant width)";
    }
  });
}

/** Keyframes not saved to the shot, or a draft not on the server yet: closing would lose them. */
function needsLeavePrompt() {
  if (state.pendingDrafts.size) return true;
  return state.unsaved.count > 0 && state.lost !== "restarted";
}

// -- start ---------------------------------------------------------------------------------------
async function main() {
  window.studio = { ready: false, state };
  if (!api.hasToken()) {
    status("no token in the URL: open the address `linestyle studio` printed", true);
    return;
  }
  let shot;
  try {
    shot = await api.shot();
  } catch (err) {
    status(`cannot reach the studio: ${err.message}`, true);
    return;
  }
  state.shot = shot;
  [state.width, state.height] = shot.resolution;
  state.times = shot.frames;
  state.keyframes = shot.keyframes || [];
  $("shot-name").textContent = `${shot.shot} · ${shot.model.name}`;
  $("shot-name").title = `model ${shot.model.name} (${shot.model.config || "?"}, z ${shot.model.z_dim})`;
  $("fps").textContent = String(shot.fps);
  $("frame-of").textContent = ` / ${fmtFrame(shot.last)}`;
  document.title = `${shot.shot} — linestyle studio`;

  for (const fam of ["sc", "rv", "ar"]) {
    const sel = $(`npr-${fam}`);
    for (let i = 0; i < 4; i += 1) sel.append(new Option(String(i), String(i)));
  }
  const m = /^sc(\d)-rv(\d)-ar(\d)$/.exec((shot.npr_label && shot.npr_label.default) || "");
  [$("npr-sc").value, $("npr-rv").value, $("npr-ar").value] = m ? m.slice(1) : ["1", "1", "0"];

  const styles = shot.stroke_styles || [];
  if (styles.length) {
    for (const s of styles) $("stroke-style").append(new Option(s, s));
    if (styles.includes(shot.stroke_style)) $("stroke-style").value = shot.stroke_style; // the sidecar's
    $("stroke-style-box").hidden = false;
  }
  // Line sets: pick the set you draw for; the server draws the others faded.
  state.lineSet = shot.line_set || null;
  if ((shot.line_sets || []).length > 1) {
    for (const name of shot.line_sets) $("line-set").append(new Option(name, name));
    $("line-set").value = shot.line_set;
    $("line-set-box").hidden = false;
    $("line-set").addEventListener("change", async (ev) => {
      try {
        const res = await api.selectLineSet(ev.target.value);
        state.lineSet = res.line_set;
        state.keyframes = res.keyframes || [];
        reference.key = null;
        renderKeyframes();
        refreshReference(currentTime());
        status(`drawing for line set ${res.line_set}`);
      } catch (err) {
        failed(err, "line set");
      }
    });
  }
  const channels = new Set(shot.channels || []);
  for (const opt of $("reference").options) {
    if (opt.value !== "shading" && channels.size && !channels.has(opt.value)) opt.disabled = true;
  }

  // Draw at a multiple of the model's resolution so strokes look smooth when scaled up; the
  // keyframe is uploaded at the model's resolution.
  const scale = Math.max(1, Math.ceil(512 / Math.max(state.width, state.height)));
  reference = new Layer($("layer-reference"), state.width, state.height);
  generated = new Layer($("layer-generated"), state.width, state.height);
  sheet = new Sheet($("layer-sheet"), state.width, state.height, scale);
  sheet.onchange = (kind) => {
    const edit = kind !== "reset" && kind !== "draft";
    if (edit) state.sheetDirty = true;
    sheetHasInkCached = sheetHasInk();
    updateEditing();
    if (edit) {
      renderKeyframes();
      if (state.sheetTime !== null) scheduleDraft(state.sheetTime);
    }
  };
  fitStack($("stack"), $("stage-box"), state.width, state.height);

  timeline = new Timeline($("timeline"), state.times, shot.fps);
  timeline.onchange = onFrame;
  timeline.onplay = (playing) => {
    $("play").textContent = playing ? "❚❚" : "▶";
    $("play").classList.toggle("playing", playing);
    $("play").setAttribute("aria-label", playing ? "pause" : "play");
  };

  bindControls();
  bindKeys();
  setTool("pen");
  setWidth(1);

  Object.assign(window.studio, {
    timeline,
    sheet,
    lost: null,
    needsLeavePrompt,
    jobLine,
    generated,
    reference,
    currentTime,
    shown: () => ({
      time: generated.time,
      version: generated.version,
      stage: generated.stage,
      checksum: generated.checksum(),
    }),
  });

  setUnsaved(shot.unsaved || { count: 0, changed: [], deleted: [] });
  state.serverDrafts = new Set(shot.drafts || []);
  timeline.setDrafts(state.serverDrafts);
  for (const note of shot.notices || []) message(note);
  onFrame(0, "start");
  renderKeyframes();
  renderExports();
  status(readyText());
  window.studio.ready = true;
  pollFrames();
}

main();
