// The studio's HTTP API (docs/studio-api.md), seen from the page.
//
// The per-launch token arrives in the page's URL (?token=...). It is kept in this module's memory
// only and sent in the X-LineStyle-Token header of every request: never in a query string, never
// in storage. (EventSource cannot send headers, so frame updates come by long polling.)

const TOKEN_HEADER = "X-LineStyle-Token";

const token = new URLSearchParams(window.location.search).get("token") || "";

export class ApiError extends Error {
  constructor(status, message) {
    super(message);
    this.status = status;
  }
}

/** A frame number as the API spells it in paths ("12", "12.5"). */
export function frameText(t) {
  return Number.isInteger(t) ? String(t) : String(Number(t));
}

async function request(method, path, { json, form, png, signal, accept } = {}) {
  const headers = { [TOKEN_HEADER]: token };
  let body;
  if (json !== undefined) {
    headers["Content-Type"] = "application/json";
    body = JSON.stringify(json);
  } else if (form !== undefined) {
    body = form; // the browser sets the multipart boundary
  } else if (png !== undefined) {
    headers["Content-Type"] = "image/png";
    body = png;
  }
  if (accept) headers.Accept = accept;
  const res = await fetch(path, {
    method,
    headers,
    body,
    signal,
    cache: "no-store",
    credentials: "same-origin",
    referrerPolicy: "no-referrer",
  });
  if (!res.ok) {
    let message = `${res.status} ${res.statusText}`;
    try {
      const data = await res.json();
      if (data && data.error) message = data.error;
    } catch {
      // not JSON: keep the status line
    }
    throw new ApiError(res.status, message);
  }
  return res;
}

async function getJSON(path, opts) {
  return (await request("GET", path, opts)).json();
}

async function sendJSON(method, path, json) {
  return (await request(method, path, { json })).json();
}

/** A PNG from the API as an ImageBitmap, with the response headers (versions, stages). */
async function getImage(path, opts) {
  const res = await request("GET", path, { ...opts, accept: "image/png" });
  const blob = await res.blob();
  const bitmap = await createImageBitmap(blob);
  return { bitmap, headers: res.headers };
}

function drawingForm(blob, frame) {
  const form = new FormData();
  if (frame !== undefined) form.append("frame", frameText(frame));
  form.append("drawing", blob, "drawing.png");
  return form;
}

export const api = {
  hasToken: () => token.length > 0,

  shot: () => getJSON("api/shot"),

  /** Frames whose drawing changed since `version` (waits up to `wait` s for a change). */
  frameStatus: (since, wait = 0, signal) =>
    getJSON(`api/frames/status?since=${since | 0}&wait=${wait}`, { signal }),

  shading: (t, lineSet) =>
    getImage(
      `api/frame/${frameText(t)}/shading.png` +
        (lineSet ? `?line_set=${encodeURIComponent(lineSet)}` : ""),
    ),
  map: (t, channel) =>
    getImage(`api/frame/${frameText(t)}/maps/${encodeURIComponent(channel)}.png`),
  npr: (t, label) =>
    getImage(`api/frame/${frameText(t)}/npr.png?label=${encodeURIComponent(label)}`),
  /** The generated drawing of frame t (redrawn in a stroke style when `strokeStyle` is given). */
  drawing: async (t, strokeStyle) => {
    const q = strokeStyle ? `?stroke_style=${encodeURIComponent(strokeStyle)}` : "";
    const { bitmap, headers } = await getImage(`api/frame/${frameText(t)}/drawing.png${q}`);
    return {
      bitmap,
      version: Number(headers.get("x-linestyle-version") || 0),
      stage: headers.get("x-linestyle-stage") || "",
    };
  },

  keyframes: () => getJSON("api/keyframes"),
  keyDrawing: (t) => getImage(`api/keyframes/${frameText(t)}/drawing.png`),
  addKeyframe: async (t, blob) =>
    (await request("POST", "api/keyframes", { form: drawingForm(blob, t) })).json(),
  replaceKeyframe: async (t, blob) =>
    (await request("PUT", `api/keyframes/${frameText(t)}`, { form: drawingForm(blob) })).json(),
  deleteKeyframe: async (t) =>
    (await request("DELETE", `api/keyframes/${frameText(t)}`)).json(),
  restoreKeyframe: (t) => sendJSON("POST", `api/keyframes/${frameText(t)}/restore`, {}),
  compare: (t) => getJSON(`api/keyframes/${frameText(t)}/compare`),
  dropped: (t) => getImage(`api/keyframes/${frameText(t)}/dropped.png`),

  drafts: () => getJSON("api/drafts"),
  draft: (t) => getImage(`api/drafts/${frameText(t)}`),
  putDraft: async (t, blob) =>
    (await request("PUT", `api/drafts/${frameText(t)}`, { png: blob })).json(),
  deleteDraft: async (t) => (await request("DELETE", `api/drafts/${frameText(t)}`)).json(),

  job: (id) => getJSON(`api/jobs/${encodeURIComponent(id)}`),
  cancelJob: (id) => sendJSON("POST", `api/jobs/${encodeURIComponent(id)}/cancel`, {}),
  jobFile: async (id, n) => {
    const res = await request("GET", `api/jobs/${encodeURIComponent(id)}/files/${n | 0}`);
    const disposition = res.headers.get("content-disposition") || "";
    const m = /filename="([^"]+)"/.exec(disposition);
    return { blob: await res.blob(), name: m ? m[1] : `file-${n}` };
  },
  jobArchive: async (id) => {
    const res = await request("GET", `api/jobs/${encodeURIComponent(id)}/archive.zip`);
    const disposition = res.headers.get("content-disposition") || "";
    const m = /filename="([^"]+)"/.exec(disposition);
    return { blob: await res.blob(), name: m ? m[1] : "export.zip" };
  },

  exportShot: (kind, strokeStyle) =>
    sendJSON("POST", "api/export", { kind, stroke_style: strokeStyle || null }),
  save: () => sendJSON("POST", "api/save", {}),
  selectLineSet: (name) => sendJSON("POST", "api/line-set", { name }),
};
