"""Files of a line-set render: the composite, a PNG layer per set, SVG groups, USD curve scopes.

Layout under the output folder ``OUT`` (frame names as :func:`linestyle.render.frame_filename`):

- ``OUT/frame.0012.png`` — the composite, black ink on white (what a render without sets writes);
- ``OUT/<set>/frame.0012.png`` — each set's layer, black ink with alpha = ink (RGBA), so the
  layers composited *over* each other farthest first give the composite;
- ``OUT/frame.0012.layers.json`` — ``{"order": [farthest … nearest], "layers": {set: file}}``;
- ``OUT/frame.0012.svg`` (``--svg``) — one ``<g id="<set>" data-line-set="<set>">`` per set, in
  compositing order;
- the ``--usd-curves`` layer — ``/LineStyle/LineSets/<set>/Strokes``, one time-sampled
  ``BasisCurves`` per set under a ``Scope`` per set.

Everything is written atomically.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

__all__ = [
    "layer_path",
    "lines_svg",
    "strokes_svg",
    "write_frame_layers",
    "write_line_set_curves",
]


def layer_path(out: Path, name: str, t: float) -> Path:
    from .render import frame_filename

    return Path(out) / name / frame_filename(t)


def write_frame_layers(out: Path, t: float, composite, layers: Mapping, order: Sequence[str]):
    """Write the composite, every layer (RGBA) and the frame's layer manifest; returns paths."""
    from .imaging import atomic_write, write_drawing
    from .render import frame_filename

    out = Path(out)
    written = [write_drawing(out / frame_filename(t), composite)]
    for name, ink in layers.items():
        written.append(write_drawing(layer_path(out, name, t), ink, transparent=True))
    manifest = {
        "time": float(t),
        "order": list(order),
        "layers": {n: f"{n}/{frame_filename(t)}" for n in layers},
    }
    with atomic_write(out / frame_filename(t, ext="layers.json"), "w") as f:
        json.dump(manifest, f, indent=1)
    return written


def _svg_head(size) -> list[str]:
    w, h = int(size[0]), int(size[1])
    return [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}">',
        f'<rect width="{w}" height="{h}" fill="white"/>',
    ]


def strokes_svg(groups: Mapping[str, Sequence], size, order: Sequence[str] | None = None) -> str:
    """SVG of variable-width strokes, one ``<g id=set>`` per set (in ``order``, farthest first)."""
    from .strokes.render import outline

    parts = _svg_head(size)
    for name in order or list(groups):
        parts.append(
            f'<g id={quoteattr(name)} data-line-set={quoteattr(name)} fill="black" '
            'stroke="none" fill-rule="nonzero">'
        )
        for s in groups.get(name, ()):
            poly = outline(s)
            xy = [f"{x:.2f} {y:.2f}" for x, y in poly]
            attrs = f'd="M{xy[0]}L{" ".join(xy[1:])}Z"'
            if getattr(s, "id", None) is not None:
                attrs += f" data-id={quoteattr(str(s.id))}"
            parts.append(f"<path {attrs}/>")
        parts.append("</g>")
    parts.append("</svg>")
    return "\n".join(parts) + "\n"


def lines_svg(groups: Mapping, size, order: Sequence[str] | None = None, width=None) -> str:
    """SVG of NPR polylines (:class:`linestyle.npr.LineSet` per set), one ``<g id=set>`` each."""
    from .npr.draw import default_width

    width = default_width(size) if width is None else float(width)
    parts = _svg_head(size)
    for name in order or list(groups):
        lines = groups[name]
        parts.append(
            f'<g id={quoteattr(name)} data-line-set={quoteattr(name)} fill="none" stroke="black" '
            f'stroke-width="{width:g}" stroke-linecap="round" stroke-linejoin="round">'
        )
        for i, poly in enumerate(lines.polylines()):
            p = poly[:-1] if lines.closed[i] else poly
            coords = " L".join(f"{x:.2f} {y:.2f}" for x, y in p)
            parts.append(f'<path d="M{coords}{" Z" if lines.closed[i] else ""}"/>')
        parts.append("</g>")
    parts.append("</svg>")
    return "\n".join(parts) + "\n"


def write_line_set_curves(
    path: str | os.PathLike,
    frames: Mapping[str, Sequence[tuple[float, Sequence]]],
    size: tuple[int, int],
    camera: Callable[[float], object],
    fps: float = 24.0,
    up_axis: str = "Y",
    distance: float | None = None,
) -> Path:
    """Strokes per set and frame as ``/LineStyle/LineSets/<set>/Strokes`` BasisCurves (world
    space, on a plane ``distance`` in front of each frame's camera; cubic Béziers through the stroke
    points, as :func:`linestyle.usd.curves.write_curves`)."""
    from pxr import Gf, Usd, UsdGeom, Vt

    from .errors import OutputError
    from .usd.curves import _frame_arrays
    from .usd.layers import save_layer

    path = Path(path)
    if path.suffix.lower() not in (".usda", ".usdc", ".usd"):
        raise OutputError(f"{path}: the curves layer must be a .usda, .usdc or .usd file")
    times = sorted({float(t) for items in frames.values() for t, _ in items})
    if not times:
        raise OutputError(f"{path}: no frames to write")
    if distance is None:
        near = float(camera(times[0]).clipping_range[0])
        distance = 2.0 * near if near > 0 else 0.1
    stage = Usd.Stage.CreateInMemory()
    stage.SetTimeCodesPerSecond(float(fps))
    stage.SetFramesPerSecond(float(fps))
    stage.SetStartTimeCode(times[0])
    stage.SetEndTimeCode(times[-1])
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z if up_axis.upper() == "Z" else UsdGeom.Tokens.y)
    root = UsdGeom.Xform.Define(stage, "/LineStyle")
    stage.SetDefaultPrim(root.GetPrim())
    UsdGeom.Scope.Define(stage, "/LineStyle/LineSets")
    for name, items in frames.items():
        UsdGeom.Scope.Define(stage, f"/LineStyle/LineSets/{name}")
        curves = UsdGeom.BasisCurves.Define(stage, f"/LineStyle/LineSets/{name}/Strokes")
        curves.CreateTypeAttr(UsdGeom.Tokens.cubic)
        curves.CreateBasisAttr(UsdGeom.Tokens.bezier)
        curves.CreateWrapAttr(UsdGeom.Tokens.nonperiodic)
        pts_attr, cnt_attr = curves.CreatePointsAttr(), curves.CreateCurveVertexCountsAttr()
        ext_attr, widths = curves.CreateExtentAttr(), curves.CreateWidthsAttr()
        curves.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
        prim = curves.GetPrim()
        prim.SetCustomDataByKey("linestyle:imageSize", Gf.Vec2i(int(size[0]), int(size[1])))
        prim.SetCustomDataByKey("linestyle:lineSet", name)
        UsdGeom.Gprim(prim).CreateDisplayColorAttr(Vt.Vec3fArray([Gf.Vec3f(0.0, 0.0, 0.0)]))
        for t, strokes in sorted(items, key=lambda x: x[0]):
            t = float(t)
            cam = camera(t)
            pts, counts, w = _frame_arrays(strokes, cam, size, distance, "bezier")
            c2w = np.asarray(cam.camera_to_world, dtype=np.float64)
            pts = pts @ c2w[:3, :3].T + c2w[:3, 3]
            w = w * float(np.cbrt(abs(np.linalg.det(c2w[:3, :3]))))
            pts_attr.Set(Vt.Vec3fArray.FromNumpy(pts.astype(np.float32)), t)
            cnt_attr.Set(Vt.IntArray.FromNumpy(counts.astype(np.int32)), t)
            widths.Set(Vt.FloatArray.FromNumpy(w.astype(np.float32)), t)
            lo = pts.min(axis=0) - w.max() / 2 if len(pts) else np.zeros(3)
            hi = pts.max(axis=0) + w.max() / 2 if len(pts) else np.zeros(3)
            ext_attr.Set(Vt.Vec3fArray([Gf.Vec3f(*lo.tolist()), Gf.Vec3f(*hi.tolist())]), t)
    save_layer(stage.GetRootLayer(), path)
    return path


class LineSetStrokes:
    """Vector outputs of a line-set render: per set, each layer vectorised (and restyled with
    ``style``), tracked with the shot's motion; grouped SVGs and the USD curve scopes.

    ``style="keyframe"`` redraws each set's strokes in the appearance learned from *that set's*
    keyframes (``keyframes``: set name → :class:`linestyle.Keyframes`); a set whose keyframes
    have no appearance keeps its strokes as generated.

    Chunk-safe stroke identity (as :class:`linestyle.strokes.pipeline.RenderStrokes`): each set's
    tracking restarts at that set's ``anchors`` (set name → anchor times,
    :func:`linestyle.strokes.coherence.anchor_times` of the set's keyframes); a farm chunk feeds
    the drawn frames from the earliest segment anchor (:func:`replay_times`), and frames no output
    frame holds (``holds``) are tracked, not written. With ``store_dir`` each set's strokes are kept
    per frame (``store_dir/<set>/frame.NNNN.npz``) and :meth:`finish` writes the curve scopes from
    every stored frame under a lock, so the last chunk of a farm render leaves the same layer as
    one run."""

    def __init__(
        self,
        seq,
        size,
        names,
        style=None,
        svg_dir=None,
        usd_path=None,
        boil=False,
        renderer="auto",
        holds=None,
        keyframes=None,
        anchors=None,
        store_dir=None,
    ):
        from .strokes.pipeline import Restyler, SequenceMotion

        self.seq = seq
        self.size = tuple(size)
        self.style = style
        self.svg_dir = Path(svg_dir) if svg_dir is not None else None
        self.usd_path = Path(usd_path) if usd_path is not None else None
        self.store_dir = Path(store_dir) if store_dir is not None else None
        self.holds = holds
        self.names = list(names)
        self.anchors = (
            {n: sorted(float(a) for a in anchors.get(n, ())) for n in self.names}
            if anchors is not None
            else None
        )
        self.restylers = {}
        self.appearance = set()
        for n in names:
            keys = (keyframes or {}).get(n)
            if style == "keyframe":
                from .strokes.appearance import AppearanceStyler, appearances_of

                apps = appearances_of(keys) if keys is not None else {}
                if apps:
                    self.restylers[n] = AppearanceStyler(
                        apps,
                        self.size,
                        extrapolate=getattr(keys, "extrapolate", "hold"),
                        ease=bool(getattr(keys, "ease", False)),
                        boil=boil,
                    )
                    self.appearance.add(n)
                else:
                    self.restylers[n] = Restyler(None, boil=boil)
            else:
                self.restylers[n] = Restyler(style, boil=boil)
        self.motion = SequenceMotion(seq, self.size, renderer)
        self.strokes: dict[str, dict[float, list]] = {n: {} for n in names}
        self.replayed: list[float] = []  # drawn frames tracked but not written (chunk replay)
        self._previous = None
        self._tracked: dict[str, float | None] = dict.fromkeys(self.names)

    def _restart(self, name: str, t: float) -> None:
        """Restart set ``name``'s tracking at its anchors (and on the first frame it sees)."""
        from .strokes.coherence import segment_index

        if self.anchors is None:
            return
        anchors = self.anchors[name]
        if not anchors:
            return
        if self._tracked[name] is None or t in anchors:
            self.restylers[name].restart(segment_index(t, anchors))
            self._tracked[name] = None

    def frame(self, frame):
        """Vectorise one :class:`~linestyle.linesets.LineSetFrame`; returns it with restyled
        layers and composite when a stroke style is set."""
        from .imaging import atomic_write
        from .linesets import LineSetFrame, composite
        from .render import frame_filename
        from .strokes.pipeline import save_frame_strokes
        from .strokes.render import rasterise

        t = float(frame.time)
        for name in self.names:
            self._restart(name, t)
        needs_motion = any(self._tracked[n] is not None for n in self.names)
        mv = self.motion(self._previous, t) if needs_motion and self._previous is not None else None
        self._previous = t
        shown = [u for u, h in self.holds.items() if h == t] if self.holds is not None else [t]
        layers = dict(frame.layers)
        groups = {}
        for name, ink in frame.layers.items():
            motion = mv if self._tracked.get(name) is not None else None
            if name in self.appearance:
                strokes = self.restylers[name].drawing(ink, motion, t)
                level = self.restylers[name].darkness
            else:
                strokes = self.restylers[name].drawing(ink, motion)
                level = 1.0
            self._tracked[name] = t
            groups[name] = strokes
            if not shown:
                continue
            self.strokes[name][t] = strokes
            if self.store_dir is not None:
                for u in shown:
                    save_frame_strokes(self.store_dir / name, u, strokes)
            if name in self.appearance or self.style not in (None, "keyframe"):
                layers[name] = (
                    rasterise(strokes, self.size, level) if strokes else np.zeros_like(ink)
                )
        if not shown:
            self.replayed.append(t)
            return frame
        if self.svg_dir is not None:
            text = strokes_svg(groups, self.size, frame.order)
            for u in shown:
                with atomic_write(self.svg_dir / frame_filename(u, ext="svg"), "w") as f:
                    f.write(text)
        if self.style is None or (self.style == "keyframe" and not self.appearance):
            return frame
        comp = composite([layers[n] for n in frame.order], frame.composite.shape)
        return LineSetFrame(t, comp, layers, frame.order, frame.masks)

    def finish(self, times=None):
        self.motion.close()
        if self.usd_path is None:
            return None
        write = lambda frames: write_line_set_curves(  # noqa: E731
            self.usd_path,
            frames,
            self.size,
            lambda t: self.seq.frame(t).camera,
            fps=self.seq.fps,
            up_axis=str(getattr(self.seq, "up_axis", "Y")),
        )
        if self.store_dir is not None:
            from .strokes.pipeline import _store_lock, load_stored_strokes

            with _store_lock(self.store_dir):
                out = {n: load_stored_strokes(self.store_dir / n) for n in self.names}
                return write(out) if any(out.values()) else None
        holds = self.holds or {}
        out = {}
        for name, per in self.strokes.items():
            ts = list(times) if times is not None else sorted(per)
            out[name] = [(u, per[holds.get(u, u)]) for u in ts if holds.get(u, u) in per]
        return write(out)
