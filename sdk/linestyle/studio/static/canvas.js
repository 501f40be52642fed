// The drawing surface: a stack of layers at the model's resolution, scaled to fit the window.
//
//   paper (white)  <  reference (shading or a geometry-map preview, adjustable opacity)
//                  <  generated drawing (multiplied over, so its white paper is transparent)
//                  <  sheet (the artist's keyframe drawing, transparent with black ink)
//
// The sheet is drawn at `scale` times the model's resolution so that strokes look smooth on a large
// screen; `toBlob()` gives it back at the model's resolution, black ink on white (DESIGN §4).

const HISTORY_LIMIT = 64;

function clamp(v, lo, hi) {
  return Math.min(Math.max(v, lo), hi);
}

/** The artist's drawing on one keyframe: pen, eraser, width, pressure, undo / redo, clear. */
export class Sheet {
  constructor(canvas, width, height, scale) {
    this.canvas = canvas;
    this.width = width; // model pixels
    this.height = height;
    this.scale = scale; // sheet pixels per model pixel
    canvas.width = width * scale;
    canvas.height = height * scale;
    this.ctx = canvas.getContext("2d", { willReadFrequently: true });
    this.ctx.lineCap = "round";
    this.ctx.lineJoin = "round";
    this.tool = "pen"; // "pen" | "eraser"
    this.lineWidth = 1.0; // model pixels
    this.undoStack = [];
    this.redoStack = [];
    this.stroke = null;
    this.strokes = 0; // strokes drawn since the sheet was loaded (for tests and the status line)
    this.onchange = null;
    this.enabled = true;
    this._bindPointer();
  }

  // -- history -------------------------------------------------------------------------------
  _snapshot() {
    return this.ctx.getImageData(0, 0, this.canvas.width, this.canvas.height);
  }

  _push() {
    this.undoStack.push(this._snapshot());
    if (this.undoStack.length > HISTORY_LIMIT) this.undoStack.shift();
    this.redoStack = [];
  }

  _changed(kind) {
    if (this.onchange) this.onchange(kind);
  }

  get canUndo() {
    return this.undoStack.length > 0;
  }

  get canRedo() {
    return this.redoStack.length > 0;
  }

  undo() {
    if (!this.undoStack.length) return false;
    this.redoStack.push(this._snapshot());
    this.ctx.putImageData(this.undoStack.pop(), 0, 0);
    this._changed("undo");
    return true;
  }

  redo() {
    if (!this.redoStack.length) return false;
    this.undoStack.push(this._snapshot());
    this.ctx.putImageData(this.redoStack.pop(), 0, 0);
    this._changed("redo");
    return true;
  }

  clear() {
    if (this.isEmpty()) return;
    this._push();
    this.ctx.clearRect(0, 0, this.canvas.width, this.canvas.height);
    this._changed("clear");
  }

  /** Forget everything (a new frame's sheet): no undo across frames. */
  reset(state = null) {
    this.undoStack = [];
    this.redoStack = [];
    this.strokes = 0;
    this.ctx.clearRect(0, 0, this.canvas.width, this.canvas.height);
    if (state) {
      this.ctx.putImageData(state.image, 0, 0);
      this.undoStack = state.undo.slice();
      this.redoStack = state.redo.slice();
      this.strokes = state.strokes;
    }
    this._changed("reset");
  }

  /** Everything needed to come back to this sheet later (kept per frame by the app). */
  state() {
    return {
      image: this._snapshot(),
      undo: this.undoStack.slice(),
      redo: this.redoStack.slice(),
      strokes: this.strokes,
    };
  }

  isEmpty() {
    const data = this.ctx.getImageData(0, 0, this.canvas.width, this.canvas.height).data;
    for (let i = 3; i < data.length; i += 4) if (data[i] > 8) return false;
    return true;
  }

  /** Replace the sheet by a black-on-white image (an NPR drawing, a generated frame); undoable. */
  loadInk(bitmap) {
    this._push();
    const w = this.canvas.width;
    const h = this.canvas.height;
    const tmp = document.createElement("canvas");
    tmp.width = w;
    tmp.height = h;
    const t = tmp.getContext("2d", { willReadFrequently: true });
    t.imageSmoothingEnabled = true;
    t.imageSmoothingQuality = "high";
    t.fillStyle = "#fff";
    t.fillRect(0, 0, w, h);
    t.drawImage(bitmap, 0, 0, w, h);
    const img = t.getImageData(0, 0, w, h);
    const px = img.data;
    for (let i = 0; i < px.length; i += 4) {
      const lum = 0.299 * px[i] + 0.587 * px[i + 1] + 0.114 * px[i + 2];
      px[i] = 0;
      px[i + 1] = 0;
      px[i + 2] = 0;
      px[i + 3] = 255 - lum; // ink = 1 - paper
    }
    this.ctx.putImageData(img, 0, 0);
    this._changed("load");
  }

  /** The sheet as it is (sheet resolution, ink in the alpha channel): a draft to keep. */
  toDraftBlob() {
    return new Promise((resolve) => this.canvas.toBlob(resolve, "image/png"));
  }

  /** Put a kept draft back (not undoable: it is where this sheet starts from). */
  restoreDraft(bitmap) {
    this.ctx.globalCompositeOperation = "source-over";
    this.ctx.clearRect(0, 0, this.canvas.width, this.canvas.height);
    this.ctx.drawImage(bitmap, 0, 0, this.canvas.width, this.canvas.height);
    this._changed("draft");
  }

  /** The drawing at the model's resolution as a PNG blob: black ink on white paper. */
  toBlob() {
    const out = document.createElement("canvas");
    out.width = this.width;
    out.height = this.height;
    const o = out.getContext("2d");
    o.fillStyle = "#fff";
    o.fillRect(0, 0, out.width, out.height);
    o.imageSmoothingEnabled = true;
    o.imageSmoothingQuality = "high";
    // Halve step by step: a box filter per step keeps thin strokes instead of dropping them.
    let src = this.canvas;
    let w = this.canvas.width;
    let h = this.canvas.height;
    while (w / 2 >= this.width && h / 2 >= this.height && (w > this.width || h > this.height)) {
      const half = document.createElement("canvas");
      half.width = Math.max(this.width, Math.round(w / 2));
      half.height = Math.max(this.height, Math.round(h / 2));
      const hc = half.getContext("2d");
      hc.imageSmoothingEnabled = true;
      hc.imageSmoothingQuality = "high";
      hc.drawImage(src, 0, 0, half.width, half.height);
      src = half;
      w = half.width;
      h = half.height;
    }
    o.drawImage(src, 0, 0, out.width, out.height);
    return new Promise((resolve) => out.toBlob(resolve, "image/png"));
  }

  // -- strokes -------------------------------------------------------------------------------
  _toSheet(ev) {
    const r = this.canvas.getBoundingClientRect();
    return {
      x: ((ev.clientX - r.left) * this.canvas.width) / r.width,
      y: ((ev.clientY - r.top) * this.canvas.height) / r.height,
      // A mouse reports 0.5 while a button is down; only pens and touch give real pressure.
      p: ev.pointerType === "mouse" || !(ev.pressure > 0) ? 1.0 : clamp(ev.pressure, 0.05, 1.0),
    };
  }

  _width(p) {
    // Pressure thins the line down to a quarter of the chosen width.
    return Math.max(0.5, this.lineWidth * this.scale * (0.25 + 0.75 * p));
  }

  _style() {
    const c = this.ctx;
    c.globalCompositeOperation = this.tool === "eraser" ? "destination-out" : "source-over";
    c.strokeStyle = "#000";
    c.fillStyle = "#000";
  }

  _dot(pt) {
    const c = this.ctx;
    this._style();
    c.beginPath();
    c.arc(pt.x, pt.y, this._width(pt.p) / 2, 0, Math.PI * 2);
    c.fill();
  }

  _segment(a, b, c) {
    // Quadratic through the midpoints: a smooth line through the sampled points.
    const ctx = this.ctx;
    this._style();
    const m1 = { x: (a.x + b.x) / 2, y: (a.y + b.y) / 2 };
    const m2 = { x: (b.x + c.x) / 2, y: (b.y + c.y) / 2 };
    ctx.lineWidth = this._width((a.p + b.p + c.p) / 3);
    ctx.beginPath();
    ctx.moveTo(m1.x, m1.y);
    ctx.quadraticCurveTo(b.x, b.y, m2.x, m2.y);
    ctx.stroke();
  }

  begin(pt) {
    this._push();
    this.stroke = [pt, pt];
    this._dot(pt);
  }

  extend(pt) {
    const s = this.stroke;
    if (!s) return;
    const last = s[s.length - 1];
    if (Math.hypot(pt.x - last.x, pt.y - last.y) < 0.35 * this.scale) return;
    s.push(pt);
    const n = s.length;
    this._segment(s[n - 3], s[n - 2], s[n - 1]);
  }

  end() {
    const s = this.stroke;
    if (!s) return;
    const n = s.length;
    if (n >= 2) this._segment(s[n - 2], s[n - 1], s[n - 1]);
    this.ctx.globalCompositeOperation = "source-over";
    this.stroke = null;
    this.strokes += 1;
    this._changed("stroke");
  }

  _bindPointer() {
    const el = this.canvas;
    el.addEventListener("pointerdown", (ev) => {
      if (!this.enabled || (ev.pointerType === "mouse" && ev.button !== 0)) return;
      ev.preventDefault();
      try {
        el.setPointerCapture(ev.pointerId);
      } catch {
        // a pointer the browser does not track (synthetic events): draw without capture
      }
      this.begin(this._toSheet(ev));
    });
    el.addEventListener("pointermove", (ev) => {
      if (!this.stroke) return;
      const events = ev.getCoalescedEvents ? ev.getCoalescedEvents() : [ev];
      for (const e of events.length ? events : [ev]) this.extend(this._toSheet(e));
    });
    const finish = (ev) => {
      if (!this.stroke) return;
      if (el.hasPointerCapture(ev.pointerId)) el.releasePointerCapture(ev.pointerId);
      this.end();
    };
    el.addEventListener("pointerup", finish);
    el.addEventListener("pointercancel", finish);
    el.addEventListener("contextmenu", (ev) => ev.preventDefault());
  }
}

/** Draws a bitmap into a canvas of the model's resolution (the reference and generated layers). */
export class Layer {
  constructor(canvas, width, height) {
    this.canvas = canvas;
    canvas.width = width;
    canvas.height = height;
    this.ctx = canvas.getContext("2d");
    this.key = null; // what is shown (for tests and to skip redundant draws)
  }

  show(bitmap, key = null) {
    const c = this.ctx;
    c.imageSmoothingEnabled = true;
    c.imageSmoothingQuality = "high";
    c.clearRect(0, 0, this.canvas.width, this.canvas.height);
    if (bitmap) c.drawImage(bitmap, 0, 0, this.canvas.width, this.canvas.height);
    this.key = key;
  }

  clear() {
    this.show(null, null);
  }

  /** A cheap fingerprint of what is on the layer (tests compare frames by it). */
  checksum() {
    const d = this.ctx.getImageData(0, 0, this.canvas.width, this.canvas.height).data;
    let h = 2166136261;
    for (let i = 0; i < d.length; i += 1) h = Math.imul(h ^ d[i], 16777619) >>> 0;
    return h.toString(16);
  }
}

/** Keeps the stack of layers at the model's aspect ratio, as large as the container allows. */
export function fitStack(stack, container, width, height) {
  const fit = () => {
    const r = container.getBoundingClientRect();
    const pad = 16;
    const s = Math.max(0.1, Math.min((r.width - pad) / width, (r.height - pad) / height));
    stack.style.width = `${Math.floor(width * s)}px`;
    stack.style.height = `${Math.floor(height * s)}px`;
  };
  new ResizeObserver(fit).observe(container);
  fit();
  return fit;
}
