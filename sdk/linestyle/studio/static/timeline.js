// The timeline: the shot's frames as a track with keyframe markers and a playhead; scrub by
// dragging, play / pause at the shot's fps.
//
// Each frame also shows how current its generated drawing is (a thin band under the track):
// grey = not generated yet, amber = the StyleNet code z0 (quick preview), green = refined.

// grey-blue = drawn with the bundle's preset (there are no keyframes yet). A small dot above the
// track marks a frame with a draft on its sheet.
const BAND = {
  none: "#d9d6cf",
  stale: "#c8c3b8",
  z0: "#e0a43a",
  refined: "#4f9a5a",
  preset: "#9aa7b8",
};

export class Timeline {
  constructor(canvas, times, fps) {
    this.canvas = canvas;
    this.times = times; // USD time codes, ascending
    this.fps = fps > 0 ? fps : 24;
    this.index = 0;
    this.keyframes = new Set(); // time codes
    this.quality = new Map(); // time -> "stale" | "z0" | "refined" | "preset"
    this.drafts = new Set(); // time codes with a draft on the sheet
    this.playing = false;
    this.onchange = null; // (index, source) => void
    this.onplay = null; // (playing) => void
    this._raf = null;
    this._last = 0;
    this._acc = 0;
    this._bind();
    new ResizeObserver(() => this.draw()).observe(canvas);
    this.draw();
  }

  get time() {
    return this.times[this.index];
  }

  get length() {
    return this.times.length;
  }

  indexOf(t) {
    let best = 0;
    for (let i = 1; i < this.times.length; i += 1) {
      if (Math.abs(this.times[i] - t) < Math.abs(this.times[best] - t)) best = i;
    }
    return best;
  }

  seek(index, source = "seek") {
    const n = this.times.length;
    const i = Math.min(Math.max(Math.round(index), 0), n - 1);
    const moved = i !== this.index;
    this.index = i;
    this.draw();
    if (moved && this.onchange) this.onchange(i, source);
  }

  step(delta) {
    this.seek(this.index + delta, "step");
  }

  /** The previous / next keyframe from the playhead (or the first / last frame). */
  jumpKey(direction) {
    const keys = [...this.keyframes].sort((a, b) => a - b);
    const t = this.time;
    const target =
      direction > 0 ? keys.find((k) => k > t + 1e-6) : keys.reverse().find((k) => k < t - 1e-6);
    if (target !== undefined) this.seek(this.indexOf(target), "key");
    else this.seek(direction > 0 ? this.length - 1 : 0, "key");
  }

  setKeyframes(times) {
    this.keyframes = new Set(times);
    this.draw();
  }

  setQuality(map) {
    this.quality = map;
    this.draw();
  }

  setDrafts(times) {
    this.drafts = new Set(times);
    this.draw();
  }

  // -- playback ------------------------------------------------------------------------------
  play() {
    if (this.playing) return;
    this.playing = true;
    this._last = performance.now();
    this._acc = 0;
    const tick = (now) => {
      if (!this.playing) return;
      this._acc += (now - this._last) / 1000;
      this._last = now;
      const frame = 1 / this.fps;
      if (this._acc >= frame) {
        const steps = Math.floor(this._acc / frame);
        this._acc -= steps * frame;
        // Never skip more than one frame per tick: a slow fetch shows every frame, late.
        const next = (this.index + 1) % this.length;
        this.index = next;
        this.draw();
        if (this.onchange) this.onchange(next, "play");
      }
      this._raf = requestAnimationFrame(tick);
    };
    this._raf = requestAnimationFrame(tick);
    if (this.onplay) this.onplay(true);
  }

  pause() {
    if (!this.playing) return;
    this.playing = false;
    if (this._raf) cancelAnimationFrame(this._raf);
    this._raf = null;
    this.draw();
    if (this.onplay) this.onplay(false);
  }

  toggle() {
    if (this.playing) this.pause();
    else this.play();
  }

  // -- drawing -------------------------------------------------------------------------------
  _geometry() {
    const w = this.canvas.clientWidth || 600;
    const h = this.canvas.clientHeight || 48;
    const left = 10;
    const right = w - 10;
    const n = Math.max(1, this.times.length - 1);
    return { w, h, left, right, x: (i) => left + ((right - left) * i) / n };
  }

  draw() {
    const c = this.canvas;
    const dpr = window.devicePixelRatio || 1;
    const g = this._geometry();
    if (c.width !== Math.round(g.w * dpr) || c.height !== Math.round(g.h * dpr)) {
      c.width = Math.round(g.w * dpr);
      c.height = Math.round(g.h * dpr);
    }
    const ctx = c.getContext("2d");
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.clearRect(0, 0, g.w, g.h);
    const n = this.times.length;
    const trackY = 14;
    const bandY = g.h - 6;
    // track
    ctx.fillStyle = "#efece6";
    ctx.fillRect(g.left - 4, trackY - 6, g.right - g.left + 8, 12);
    // per-frame quality band
    const cell = (g.right - g.left) / Math.max(1, n - 1);
    for (let i = 0; i < n; i += 1) {
      const q = this.quality.get(this.times[i]) || "none";
      ctx.fillStyle = BAND[q] || BAND.none;
      ctx.fillRect(g.x(i) - cell / 2, bandY, Math.max(1, cell - 0.5), 4);
    }
    // ticks
    ctx.strokeStyle = "#a9a398";
    ctx.lineWidth = 1;
    ctx.fillStyle = "#6b665d";
    ctx.font = "10px system-ui, sans-serif";
    ctx.textAlign = "center";
    const labelEvery = Math.max(1, Math.ceil((n * 28) / Math.max(1, g.right - g.left)));
    for (let i = 0; i < n; i += 1) {
      const x = Math.round(g.x(i)) + 0.5;
      const major = i % labelEvery === 0;
      ctx.beginPath();
      ctx.moveTo(x, trackY + 6);
      ctx.lineTo(x, trackY + (major ? 12 : 9));
      ctx.stroke();
      if (major) ctx.fillText(String(this.times[i]), x, trackY + 23);
    }
    // keyframe markers: diamonds on the track
    for (const t of this.keyframes) {
      const x = g.x(this.indexOf(t));
      ctx.fillStyle = "#c0392b";
      ctx.strokeStyle = "#fff";
      ctx.beginPath();
      ctx.moveTo(x, trackY - 6);
      ctx.lineTo(x + 5, trackY);
      ctx.lineTo(x, trackY + 6);
      ctx.lineTo(x - 5, trackY);
      ctx.closePath();
      ctx.fill();
      ctx.stroke();
    }
    // drafts: small dots above the track
    ctx.fillStyle = "#55504a";
    for (const t of this.drafts) {
      ctx.beginPath();
      ctx.arc(g.x(this.indexOf(t)), 3, 2, 0, Math.PI * 2);
      ctx.fill();
    }
    // playhead
    const px = g.x(this.index);
    ctx.strokeStyle = this.playing ? "#2c6fbb" : "#1d1b18";
    ctx.lineWidth = 2;
    ctx.beginPath();
    ctx.moveTo(px, 2);
    ctx.lineTo(px, trackY + 10);
    ctx.stroke();
    c.setAttribute("aria-valuemax", String(Math.max(0, n - 1)));
    c.setAttribute("aria-valuenow", String(this.index));
    c.setAttribute("aria-valuetext", `frame ${this.times[this.index]}`);
  }

  _bind() {
    const c = this.canvas;
    const toIndex = (ev) => {
      const r = c.getBoundingClientRect();
      const g = this._geometry();
      const u = (ev.clientX - r.left - g.left) / Math.max(1, g.right - g.left);
      return u * (this.times.length - 1);
    };
    let dragging = false;
    c.addEventListener("pointerdown", (ev) => {
      dragging = true;
      c.setPointerCapture(ev.pointerId);
      this.pause();
      this.seek(toIndex(ev), "scrub");
    });
    c.addEventListener("pointermove", (ev) => {
      if (dragging) this.seek(toIndex(ev), "scrub");
    });
    const stop = (ev) => {
      dragging = false;
      if (c.hasPointerCapture(ev.pointerId)) c.releasePointerCapture(ev.pointerId);
    };
    c.addEventListener("pointerup", stop);
    c.addEventListener("pointercancel", stop);
    // The focused timeline is a slider: the keys act on it (and nowhere else).
    c.addEventListener("keydown", (ev) => {
      if (ev.ctrlKey || ev.metaKey || ev.altKey) return;
      const keys = {
        ArrowRight: () => (ev.shiftKey ? this.jumpKey(1) : this.step(1)),
        ArrowUp: () => this.step(1),
        ArrowLeft: () => (ev.shiftKey ? this.jumpKey(-1) : this.step(-1)),
        ArrowDown: () => this.step(-1),
        PageUp: () => this.step(10),
        PageDown: () => this.step(-10),
        Home: () => this.seek(0),
        End: () => this.seek(this.length - 1),
        " ": () => this.toggle(),
      };
      const act = keys[ev.key];
      if (!act) return;
      ev.preventDefault();
      if (ev.key !== " ") this.pause();
      act();
    });
  }
}
