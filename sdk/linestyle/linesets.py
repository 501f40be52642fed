"""Line sets: a style per character or prop, each drawn with the rest of the scene occluding it.

A *line set* is a named list of prim paths (every mesh at or under a path belongs to it) or USD
collections (``/Root.collection:chars``, ``UsdCollectionAPI``); the sets are stored in the shot's
sidecar (``lineStyle:lineSets``) and every keyframe belongs to one set (``""``, shown as
``default``, is everything no set claims). Drawing a frame:

1. visibility is computed **once** for the whole scene (one visibility buffer, one set of maps);
2. every pixel belongs to the set of the face it sees; set S's maps are the scene's maps on S's
   pixels and background elsewhere — so a nearer object's pixels are background for S, never lines;
3. each set is generated from its own maps with its own keyframes' codes (all sets of a batch of
   frames go through GeoNet and the generator in one call), and its layer is cut to zero on the
   pixels of the other sets;
4. the layers are composited *over* each other in depth order (farthest set first, by the median
   view depth of its visible pixels): ``C = L + C · (1 − L)`` per layer, ink = alpha.

NPR line sets (:func:`npr_line_sets`) do the same with object-space lines: curves are extracted once
per frame for the whole mesh, split by the set of their faces, and hidden against the scene's one
visibility buffer.

>>> import linestyle as ls                                                    # doctest: +SKIP
>>> sets = ls.LineSets({"hero": ["/Root/Character"]})                         # doctest: +SKIP
>>> for f in ls.render_line_sets(seq, model, sets, keys):                     # doctest: +SKIP
...     f.composite, f.layers["hero"], f.layers["default"], f.order
"""

from __future__ import annotations

import json
import logging
import re
import time as _time
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field

import numpy as np

from .errors import LineStyleError

log = logging.getLogger(__name__)

__all__ = [
    "DEFAULT_SET",
    "DEFAULT_NAME",
    "LineSetError",
    "LineSetFrame",
    "LineSets",
    "SetAssignment",
    "composite",
    "embed_line_set",
    "npr_line_sets",
    "render_line_sets",
    "set_lines",
    "set_maps",
]

DEFAULT_SET = ""  # the default set's key (what lineStyle:keyframes:lineSets stores)
DEFAULT_NAME = "default"  # its name on the command line, in files and in layer names
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
COLLECTION_TAG = ".collection:"
CACHE_NAME = "linestyle.linesets"


class LineSetError(LineStyleError):
    """A line set is badly named, names a prim that does not exist, or overlaps another set."""


def set_key(name: str | None) -> str:
    """The stored key of a set given by name: ``"default"`` / ``""`` / None → ``""``."""
    if name is None or name == DEFAULT_NAME:
        return DEFAULT_SET
    return str(name)


def display_name(key: str) -> str:
    return DEFAULT_NAME if key == DEFAULT_SET else key


def check_name(name: str) -> str:
    """A set name usable as a file, SVG id and USD prim name, else a one-line LineSetError."""
    if not isinstance(name, str) or not _NAME.match(name):
        raise LineSetError(
            f"line set name {name!r} is not valid: use letters, digits and _ (not starting with "
            "a digit), e.g. hero or prop_cup"
        )
    if name == DEFAULT_NAME:
        raise LineSetError(
            f"{DEFAULT_NAME!r} is the name of the default set (everything no set claims); "
            "give your set another name"
        )
    return name


class LineSets:
    """Named line sets, in definition order: ``{name: [prim or collection paths]}``.

    The default set (everything else) is implicit and always first in :attr:`keys`.
    """

    def __init__(self, sets: Mapping[str, Iterable[str]] | LineSets | None = None):
        self._sets: dict[str, tuple[str, ...]] = {}
        if isinstance(sets, LineSets):
            sets = sets.to_dict()
        for name, paths in (sets or {}).items():
            self.define(name, paths)

    # -- editing ------------------------------------------------------------------------------
    def define(self, name: str, paths: Iterable[str]) -> None:
        """Set (or replace) the paths of set ``name``."""
        check_name(name)
        if isinstance(paths, str):
            paths = [paths]
        clean = []
        for p in paths:
            p = str(p).strip()
            prim = p.split(COLLECTION_TAG, 1)[0]
            if not prim.startswith("/") or (COLLECTION_TAG in p and not p.split(COLLECTION_TAG)[1]):
                raise LineSetError(
                    f"line set {name!r}: {p!r} is not an absolute prim path (/Root/Hero) or a "
                    "collection path (/Root.collection:heroes)"
                )
            if p not in clean:
                clean.append(p)
        if not clean:
            raise LineSetError(f"line set {name!r} has no paths; give at least one prim path")
        self._sets[name] = tuple(clean)

    def remove(self, name: str) -> tuple[str, ...]:
        if name not in self._sets:
            raise LineSetError(f"no line set {name!r}; sets are {self._have()}")
        return self._sets.pop(name)

    # -- inspection ---------------------------------------------------------------------------
    @property
    def names(self) -> list[str]:
        """User set names, in definition order (without the default set)."""
        return list(self._sets)

    @property
    def keys(self) -> list[str]:
        """``[""] + names``: the default set first."""
        return [DEFAULT_SET] + self.names

    def __contains__(self, name) -> bool:
        return set_key(name) == DEFAULT_SET or name in self._sets

    def __getitem__(self, name: str) -> tuple[str, ...]:
        return self._sets[name]

    def __len__(self) -> int:
        return len(self._sets)

    def __bool__(self) -> bool:
        return bool(self._sets)

    def __eq__(self, other) -> bool:
        return isinstance(other, LineSets) and self.to_dict() == other.to_dict()

    __hash__ = None

    def __repr__(self) -> str:
        return f"LineSets({self.to_dict()!r})"

    def _have(self) -> str:
        return ", ".join([DEFAULT_NAME] + self.names)

    def check(self, name: str | None, where: str = "") -> str:
        """The key of set ``name`` if it is defined (or the default), else a LineSetError."""
        key = set_key(name)
        if key != DEFAULT_SET and key not in self._sets:
            prefix = f"{where}: " if where else ""
            raise LineSetError(
                f"{prefix}no line set {name!r} (sets: {self._have()}); define it with "
                f"`linestyle keyframes line-set STAGE {name} /Root/Prim`"
            )
        return key

    # -- JSON (lineStyle:lineSets) ------------------------------------------------------------
    def to_dict(self) -> dict[str, list[str]]:
        return {k: list(v) for k, v in self._sets.items()}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=False)

    @classmethod
    def from_json(cls, text: str, source: str = "lineStyle:lineSets") -> LineSets:
        if not text:
            return cls()
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise LineSetError(f"{source}: line sets are not valid JSON ({exc.msg})") from None
        if not isinstance(data, dict) or not all(isinstance(v, list) for v in data.values()):
            raise LineSetError(f"{source}: line sets must be a JSON object {{name: [paths]}}")
        try:
            return cls(data)
        except LineSetError as exc:
            raise LineSetError(f"{source}: {exc}") from None

    @classmethod
    def of_shot(cls, shot_or_seq, sidecar=None) -> LineSets:
        """The line sets stored in a shot's sidecar (empty when it has none)."""
        from .usd import load_style

        style = load_style(shot_or_seq, sidecar)
        if style is None or not style.settings.line_sets:
            return cls()
        return cls(style.settings.line_sets)

    # -- resolution against a stage -----------------------------------------------------------
    def assign(self, seq) -> SetAssignment:
        """Which set each mesh of ``seq`` belongs to (cached on the sequence)."""
        key = (CACHE_NAME, "assignment", self.to_json())
        cached = seq.cache.get(key)
        if cached is None:
            cached = seq.cache[key] = _assign(self, seq)
        return cached


@dataclass(frozen=True)
class SetAssignment:
    """The sets of one shot: ``keys[i]`` is set i (0 = default); ``mesh_set`` maps mesh paths."""

    keys: tuple[str, ...]
    mesh_set: dict = field(hash=False)

    @property
    def names(self) -> list[str]:
        return [display_name(k) for k in self.keys]

    def index(self, key: str) -> int:
        return self.keys.index(set_key(key))

    def face_labels(self, frame, cache: dict | None = None) -> np.ndarray:
        """(m,) int16 set index of every face of ``frame`` (0 for meshes of no set)."""
        ranges = tuple((r.path, r.face_start, r.face_stop) for r in frame.meshes)
        ck = (CACHE_NAME, "faces", self.keys, ranges, len(frame.faces))
        if cache is not None and ck in cache:
            return cache[ck]
        labels = np.zeros(len(frame.faces), np.int16)
        for path, a, b in ranges:
            labels[a:b] = self.mesh_set.get(path, 0)
        if cache is not None:
            cache[ck] = labels
        return labels

    def pixel_labels(self, frame, face_id: np.ndarray, cache: dict | None = None) -> np.ndarray:
        """(H, W) int16 set index of every pixel, −1 on background."""
        faces = self.face_labels(frame, cache)
        out = np.full(face_id.shape, -1, np.int16)
        covered = face_id >= 0
        out[covered] = faces[face_id[covered]]
        return out


def _assign(sets: LineSets, seq) -> SetAssignment:
    from pxr import Sdf, Usd

    stage = seq.stage
    meshes = [s.path for s in seq._sources]
    owner: dict[str, int] = {}
    where = str(seq.path)
    for i, name in enumerate(sets.names, start=1):
        members: set[str] = set()
        for p in sets[name]:
            if COLLECTION_TAG in p:
                if not Sdf.Path.IsValidPathString(p):
                    raise LineSetError(f"{where}: line set {name!r}: {p!r} is not a valid path")
                coll = Usd.CollectionAPI.GetCollection(stage, Sdf.Path(p))
                if not coll:
                    raise LineSetError(
                        f"{where}: line set {name!r}: no collection {p} on the stage; list the "
                        "prim's collections in a DCC or use prim paths"
                    )
                query = coll.ComputeMembershipQuery()
                rule = coll.GetExpansionRuleAttr().Get()
                for m in meshes:
                    mp = Sdf.Path(m)
                    hit = query.IsPathIncluded(mp)
                    if not hit and rule == Usd.Tokens.explicitOnly:
                        hit = any(query.IsPathIncluded(a) for a in mp.GetPrefixes()[:-1])
                    if hit:
                        members.add(m)
            else:
                if not Sdf.Path.IsValidPathString(p):
                    raise LineSetError(f"{where}: line set {name!r}: {p!r} is not a valid path")
                prim = stage.GetPrimAtPath(p)
                if not prim or not prim.IsValid():
                    raise LineSetError(
                        f"{where}: line set {name!r}: no prim at {p}; fix the path with "
                        f"`linestyle keyframes line-set STAGE {name} PATH...`"
                    )
                members.update(m for m in meshes if m == p or m.startswith(p.rstrip("/") + "/"))
        if not members:
            log.warning("%s: line set %r holds no render mesh; its layer stays empty", where, name)
        for m in sorted(members):
            if m in owner:
                other = sets.names[owner[m] - 1]
                raise LineSetError(
                    f"{where}: mesh {m} is in line sets {other!r} and {name!r}; a mesh belongs "
                    "to one set — narrow one of their paths"
                )
            owner[m] = i
    return SetAssignment(tuple(sets.keys), owner)


# --------------------------------------------------------------------------------------------------
# Maps, compositing
# --------------------------------------------------------------------------------------------------


def set_maps(data: np.ndarray, labels: np.ndarray, index: int) -> np.ndarray:
    """The scene's maps ``(6, H, W)`` on the pixels of set ``index``, background (0) elsewhere."""
    return np.where((labels == index)[None], data, np.float32(0.0)).astype(np.float32, copy=False)


def composite(layers: Iterable[np.ndarray], shape: tuple[int, int] | None = None) -> np.ndarray:
    """Layers (ink = alpha, farthest first) composited *over* each other: ``C = L + C (1 − L)``."""
    out = None
    for layer in layers:
        layer = np.clip(np.asarray(layer, np.float32), 0.0, 1.0)
        out = layer.copy() if out is None else layer + out * (1.0 - layer)
    if out is None:
        return np.zeros(shape or (1, 1), np.float32)
    return out


def depth_order(labels: np.ndarray, depth: np.ndarray, n: int) -> list[int]:
    """Set indices farthest first, by the median view depth of their visible pixels (sets not
    seen at all come first: their layers are empty)."""
    flat = labels.reshape(-1)
    seen = flat >= 0
    return _depth_order_compact(flat[seen], np.asarray(depth).reshape(-1)[seen], n)


def _depth_order_compact(labels: np.ndarray, depths: np.ndarray, n: int) -> list[int]:
    """:func:`depth_order` from the covered pixels' set labels and depths (compact arrays)."""
    med = np.full(n, np.inf)
    for i in range(n):
        sel = labels == i
        if sel.any():
            med[i] = float(np.median(depths[sel]))
    # farthest first; unseen (inf) before everything
    return sorted(range(n), key=lambda i: (-med[i], i))


def clip_layer(layer: np.ndarray, labels: np.ndarray, index: int) -> np.ndarray:
    """Set ``index``'s drawing with no ink on the pixels of any other set."""
    others = (labels >= 0) & (labels != index)
    return np.where(others, np.float32(0.0), np.asarray(layer, np.float32))


@dataclass
class LineSetFrame:
    """One frame drawn per line set.

    composite : (H, W) float32 ink — the layers composited in :attr:`order`
    layers : set name → (H, W) float32 ink of that set alone ("default" for the default set)
    order : set names, farthest first (the compositing order of this frame)
    masks : set name → (H, W) bool, the pixels the set is seen on
    """

    time: float
    composite: np.ndarray
    layers: dict
    order: list
    masks: dict


# --------------------------------------------------------------------------------------------------
# Rendering with the model
# --------------------------------------------------------------------------------------------------


class _SetGeometry:
    """Per frame: the scene's maps, the pixel labels and depth, cached on the sequence."""

    def __init__(self, seq, size, renderer, assignment: SetAssignment):
        from .maps import MapMaker

        self.seq = seq
        self.assignment = assignment
        self.maker = MapMaker(seq, size, renderer=renderer)
        self._frames: dict[float, tuple] = {}
        #: the maps' face-id images, so the NPR pass of line selection does not render them again
        self.face_ids: dict[float, np.ndarray] = {}

    def get(self, t: float):
        """``(maps (6, H, W), labels (H, W), order)`` of frame ``t``: the scene's maps, the pixels'
        sets and the sets farthest first — from the visibility buffer's compact arrays (covered
        pixels only; no dense depth image)."""
        hit = self._frames.get(t)
        if hit is None:
            maps = self.maker.maps(t)
            vbuf = maps.visibility
            frame = self.seq.frame(t)
            faces = self.assignment.face_labels(frame, self.seq.cache)
            seen = faces[vbuf.face_id.reshape(-1)[vbuf.pixels]]
            labels = np.full(vbuf.face_id.size, -1, np.int16)
            labels[vbuf.pixels] = seen
            labels = labels.reshape(vbuf.face_id.shape)
            order = _depth_order_compact(seen, vbuf.depths, len(self.assignment.keys))
            hit = self._frames[t] = (maps.data, labels, order)
            self.face_ids[t] = vbuf.face_id
        return hit

    @classmethod
    def of(cls, seq, size, renderer, assignment) -> _SetGeometry:
        key = (CACHE_NAME, "geometry", tuple(size), renderer, assignment.keys)
        geo = seq.cache.get(key)
        if geo is None or geo.assignment is not assignment:
            geo = seq.cache[key] = cls(seq, size, renderer, assignment)
        return geo


class SetGeometryCache:
    """A :class:`linestyle.render.GeometryCache` seen through one line set: ``maps(t)`` are the
    scene's maps on the set's pixels (background elsewhere), ``geometry`` is GeoNet of those, and
    ``labels(t)`` the pixel labels of the frame (the studio draws one set at a time with it)."""

    def __init__(self, base, assignment: SetAssignment, index: int):
        self.base = base
        self.seq = base.seq
        self.model = base.model
        self.size = base.size
        self.assignment = assignment
        self.index = int(index)
        self._labels: dict[float, np.ndarray] = {}
        self._g: dict[float, np.ndarray] = {}

    def labels(self, t: float) -> np.ndarray:
        hit = self._labels.get(t)
        if hit is None:
            frame = self.seq.frame(t)
            ids = self.base.maker.rasterizer.render(frame).face_id  # as the maps see it
            hit = self._labels[t] = self.assignment.pixel_labels(frame, ids, self.seq.cache)
        return hit

    def maps(self, t: float) -> np.ndarray:
        return set_maps(self.base.maps(t), self.labels(t), self.index)

    def maps_batch(self, times) -> np.ndarray:
        return np.stack([self.maps(t) for t in times])

    def bands(self, times, stats=None, codes=None) -> np.ndarray:
        """The frames' line-selection bands on this set's pixels only (:mod:`linestyle.selection`)."""
        from .selection import mask_bands

        base = self.base.bands(times, stats, codes)
        return np.stack(
            [mask_bands(b, self.labels(t) == self.index) for b, t in zip(base, times, strict=True)]
        )

    def geometry(self, times, stats=None) -> np.ndarray | None:
        missing = [t for t in times if t not in self._g]
        if missing:
            if getattr(self.model, "uses_geometry", True):
                g = self.model.encode_geometry(self.maps_batch(missing))
            else:
                g = [None] * len(missing)
            for t, gi in zip(missing, g, strict=True):
                self._g[t] = gi
        gs = [self._g[t] for t in times]
        return None if gs[0] is None else np.stack(gs)


def set_keyframes(keyframes, sets: LineSets, fallback, where: str = "", quiet=False) -> dict:
    """``{set key: Keyframes}`` for every set: its own keyframes, else the default set's, else
    ``fallback`` (a Keyframes, e.g. a bundle preset held over the shot)."""
    from .keyframes import Keyframes

    keys = keyframes if keyframes is not None else Keyframes()
    present = set(keys.line_sets) if len(keys) else set()
    for name in set() if quiet else present - set(sets.keys):
        log.warning("%s: keyframes of line set %r, which is not defined, are not used", where, name)
    default = keys.of_set(DEFAULT_SET) if DEFAULT_SET in present else fallback
    out = {}
    for k in sets.keys:
        if k in present:
            out[k] = keys.of_set(k)
        else:
            if k != DEFAULT_SET and not quiet:
                log.info("%s: line set %r has no keyframes; it takes the default set's", where, k)
            out[k] = default
    return out


def _set_tiles(per_frame, pairs, tile: int):
    """The model-size tiles of every (frame, set) pair of a working frame larger than the model.

    Returns ``(crops (T, 6, tile, tile), owner [(pair index, tile index)], layout)`` where
    ``layout[p] = (origins, weights, padded work size)``. A tile that holds no pixel of the set
    is not run (its maps are all background: the set draws nothing there) — the per-set pass is
    masked to the tiles the set is seen in."""
    from .delivery import crop_tiles, pad_to_tiles, tile_origins, tile_weights

    crops, owner, layout = [], [], []
    for p, (j, i) in enumerate(pairs):
        data, labels, _ = per_frame[j]
        maps = pad_to_tiles(set_maps(data, labels, i), tile)
        mine = np.zeros(maps.shape[1:], bool)
        mine[: labels.shape[0], : labels.shape[1]] = labels == i
        work = (maps.shape[2], maps.shape[1])
        origins = tile_origins(work, tile)
        layout.append((origins, tile_weights(origins, work, tile), work))
        for k, (x, y) in enumerate(origins):
            if mine[y : y + tile, x : x + tile].any():
                owner.append((p, k))
                crops.append(crop_tiles(maps, [(x, y)], tile)[0])
    return (np.stack(crops) if crops else None), owner, layout


def _run_model(model, maps, z, stats):
    """GeoNet and the generator on a batch of model-size maps, timed into ``stats``."""
    t0 = _time.perf_counter()
    g = model.encode_geometry(maps) if getattr(model, "uses_geometry", True) else None
    t1 = _time.perf_counter()
    out = model.generate(g, z, maps if getattr(model, "needs_maps", True) else None)
    stats.geonet += t1 - t0
    stats.generate += _time.perf_counter() - t1
    return np.asarray(out, np.float32)


def generate_sets(model, per_frame, pairs, z, stats=None) -> list[np.ndarray]:
    """The working-size drawing of every (frame j, set i) pair, all in one batch.

    ``per_frame[j] = (maps (6, h, w), labels (h, w), …)`` of the scene; ``z[p]`` the code of
    pair ``p``. At the model's size each pair is one sample of set i's maps; a larger working frame
    runs model-size tiles (:mod:`linestyle.delivery`), only those that hold a pixel of the set,
    and blends them (the skipped tiles see only background and draw nothing)."""
    from .delivery import blend_tiles
    from .render import RenderStats

    stats = stats if stats is not None else RenderStats()
    tile = int(min(model.size))
    h, w = per_frame[pairs[0][0]][1].shape
    if (w, h) == tuple(model.size):
        # each pair's set maps multiplied straight into the batch (no per-set copy, no stack;
        # 4x faster than np.where / copyto(where=) here), + 0 turning the −0 of masked negatives
        # into the 0 of background
        c = per_frame[pairs[0][0]][0].shape[0]
        maps = np.empty((len(pairs), c, h, w), np.float32)
        for p, (j, i) in enumerate(pairs):
            mask = (per_frame[j][1] == i).astype(np.float32)
            np.multiply(per_frame[j][0], mask[None], out=maps[p])
        maps += np.float32(0.0)
        return list(_run_model(model, maps, np.asarray(z, np.float32), stats))
    crops, owner, layout = _set_tiles(per_frame, pairs, tile)
    zt = np.asarray(z, np.float32)[[p for p, _ in owner]]
    drawings = _run_model(model, crops, zt, stats) if crops is not None else []
    tiles = [np.zeros((len(lay[0]), tile, tile), np.float32) for lay in layout]
    for (p, k), d in zip(owner, drawings, strict=True):
        tiles[p][k] = d
    return [
        blend_tiles(tiles[p], layout[p][0], layout[p][1], layout[p][2])[:h, :w]
        for p in range(len(pairs))
    ]


class _DeliveryFrame:
    """One frame at delivery size: the pixel labels and each set's own visible mesh lines (one
    curve extraction for the whole scene, split by set), kept for the frame being drawn."""

    def __init__(self, seq, t, size, assignment, renderer):
        from .delivery import SNAP_FAMILIES

        every = {f: 0 for f in SNAP_FAMILIES}
        chosen = {nm: every for nm in assignment.names}
        self.labels, self.vbuf, self.lines = set_lines(seq, t, size, assignment, chosen, renderer)


def render_line_sets(
    seq,
    model,
    line_sets: LineSets | Mapping,
    keyframes=None,
    size: tuple[int, int] | None = None,
    times: Iterable[float] | None = None,
    step: int = 1,
    renderer: str = "auto",
    batch: int = 8,
    style: str | None = None,
    stats=None,
) -> Iterator[LineSetFrame]:
    """Render a shot per line set: an iterator of :class:`LineSetFrame` in time order.

    ``keyframes`` holds the keyframes of every set (:attr:`linestyle.Keyframe.line_set`); default:
    the shot's sidecar. A set without keyframes takes the default set's; without any, the bundle's
    preset ``style`` (or its default) is held over the shot. ``step`` renders on twos as
    :func:`linestyle.render`.

    ``size`` is any (width, height) up to 4096 a side, as :func:`linestyle.render`: the sets are
    generated at the model's pixel density (the working size, in model-size tiles; a set is run
    only on the tiles it is seen in) and each layer is drawn at ``size`` from its vectorised
    strokes, snapped to that set's own visible mesh lines, then cut to the set's pixels at
    ``size`` (:mod:`linestyle.delivery`).
    """
    from .delivery import check_size, deliver, working_size
    from .keyframes import Keyframes
    from .render import RenderStats, hold_times, preset_code
    from .selection import add_selected, frame_bands, generator_codes, mask_bands

    sets = line_sets if isinstance(line_sets, LineSets) else LineSets(line_sets)
    size = check_size(tuple(size or model.size))
    work = working_size(size, model.size, seq.camera(seq.time_codes[0]))
    delivered = tuple(size) != tuple(model.size)
    assignment = sets.assign(seq)
    where = str(seq.path)
    if keyframes is None and style is None:
        from .usd import load_keyframes

        keyframes = load_keyframes(seq.path)
    elif keyframes is not None and not isinstance(keyframes, Keyframes):
        keyframes = Keyframes(dict(keyframes))
    fallback = Keyframes({float(seq.time_codes[0]): preset_code(model, style)})
    per_set = set_keyframes(keyframes, sets, fallback, where)
    for k in per_set.values():
        k.check_z_dim(model.z_dim, str(model.path))
        k.check_shot(seq)
    times = list(seq.time_codes if times is None else [seq.check_time(t) for t in times])
    holds = hold_times(seq, times, step)
    drawn_times = sorted(set(holds.values()))
    geo = _SetGeometry.of(seq, work, renderer, assignment)
    stats = stats if stats is not None else RenderStats()
    n = len(sets.keys)
    names = assignment.names
    drawn: dict[float, LineSetFrame] = {}
    pending = list(times)
    for start in range(0, len(drawn_times), batch):
        chunk = drawn_times[start : start + batch]
        t0 = _time.perf_counter()
        per_frame = [geo.get(t) for t in chunk]
        stats.maps += _time.perf_counter() - t0
        # one batch of (frame, set) pairs; sets seen on no pixel of a frame are skipped
        pairs = [
            (j, i)
            for j, (_, labels, _) in enumerate(per_frame)
            for i in range(n)
            if (labels == i).any()
        ]
        layers = {}
        if pairs:
            codes = {k: per_set[k].codes_at(chunk) for k in sets.keys}
            z = np.stack([codes[sets.keys[i]][j] for j, i in pairs])
            out = generate_sets(model, per_frame, pairs, generator_codes(model, z), stats)
            # the families any set draws, so each frame's NPR pass runs once for all its sets
            groups = (
                model.selection.groups(model.selection_weights(z))
                if getattr(model, "selection", None) is not None
                else ()
            )
            for p, ((j, i), d) in enumerate(zip(pairs, out, strict=True)):
                if getattr(model, "needs_bands", lambda c: False)(z[p]):
                    # the set's selected NPR lines, on its own pixels (issue 22 line selection)
                    t1 = _time.perf_counter()
                    bands = frame_bands(seq, chunk[j], work, renderer, groups,
                                        buffer=geo.face_ids.get(chunk[j]))  # fmt: skip
                    bands = mask_bands(bands, per_frame[j][1] == i)
                    d = add_selected(model, d[None], z[p][None], bands[None])[0]
                    stats.extra["selection_s"] = stats.extra.get("selection_s", 0.0) + (
                        _time.perf_counter() - t1
                    )
                layers[(j, i)] = clip_layer(d, per_frame[j][1], i)
        h, w = size[1], size[0]
        for j, t in enumerate(chunk):
            _, labels, seen_order = per_frame[j]
            order = [names[i] for i in seen_order]
            if delivered:
                t1 = _time.perf_counter()
                full = _DeliveryFrame(seq, t, size, assignment, renderer)
                labels = full.labels
                for i in range(n):
                    if (j, i) in layers:
                        d = deliver(layers[(j, i)], size, seq, t, renderer, stats=stats.extra,
                                    lines=full.lines[names[i]])  # fmt: skip
                        layers[(j, i)] = clip_layer(d, labels, i)
                stats.extra["deliver_s"] = stats.extra.get("deliver_s", 0.0) + (
                    _time.perf_counter() - t1
                )
            lay = {
                names[i]: layers[(j, i)] if (j, i) in layers else np.zeros((h, w), np.float32)
                for i in range(n)
            }
            drawn[t] = LineSetFrame(
                time=t,
                composite=composite([lay[nm] for nm in order], (h, w)),
                layers=lay,
                order=order,
                masks={names[i]: labels == i for i in range(n)},
            )
        while pending and holds[pending[0]] in drawn:
            t = pending.pop(0)
            f = drawn[holds[t]]
            stats.frames += 1
            yield f if f.time == t else LineSetFrame(t, f.composite, f.layers, f.order, f.masks)
        needed = {holds[t] for t in pending}
        for t in list(drawn):
            if t not in needed:
                del drawn[t]


# --------------------------------------------------------------------------------------------------
# Embedding a keyframe drawn for one set
# --------------------------------------------------------------------------------------------------


def set_drawing(drawing: np.ndarray, labels: np.ndarray, index: int, reach: float):
    """The part of ``drawing`` within ``reach`` px of set ``index``'s pixels, and the fraction of
    its ink that lies outside (ignored)."""
    from scipy import ndimage

    own = labels == index
    if own.any():
        near = ndimage.distance_transform_edt(~own) <= reach
    else:
        near = own
    d = np.asarray(drawing, np.float32)
    total = float(d.sum())
    kept = np.where(near, d, np.float32(0.0))
    ignored = 1.0 - float(kept.sum()) / total if total > 0 else 0.0
    return kept, ignored


def embed_line_set(model, drawing, maps, labels, index: int, name: str = "", **kw):
    """Embed a keyframe drawn for set ``index`` on that set's maps only.

    ``maps``: the scene's :class:`~linestyle.maps.GeometryMaps` (or ``(6, H, W)``) at the
    keyframe; ``labels``: :meth:`SetAssignment.pixel_labels` of the same frame. Ink farther than
    two stroke widths from the set's pixels is ignored (logged in one line). Returns ``(z, report,
    ignored_fraction)``.
    """
    from .embed import embed, training_stroke_width
    from .errors import DrawingError

    data = maps.data if hasattr(maps, "data") else np.asarray(maps, np.float32)
    label = display_name(name)
    if not (labels == index).any():
        raise DrawingError(
            f"line set {label!r} is not seen at this frame (no pixel of it is visible); draw its "
            "keyframe at a frame where it shows"
        )
    reach = 2.0 * training_stroke_width(model.size) + 1.0
    target, ignored = set_drawing(drawing, labels, index, reach)
    if float(target.max(initial=0.0)) < 0.05:
        raise DrawingError(
            f"the drawing has no ink on line set {label!r} (all of it lies on other objects or "
            "the background); draw over the set's own object"
        )
    if ignored > 0.005:
        log.warning(
            "line set %r: %.1f%% of the drawing's ink lies outside the set and was ignored",
            label,
            100.0 * ignored,
        )
    if kw.get("bands") is not None:  # line selection is fitted on the set's own NPR lines
        from .selection import mask_bands

        kw["bands"] = mask_bands(kw["bands"], labels == index)
    z, report = embed(model, target, set_maps(data, labels, index), **kw)
    return z, report, ignored


def embed_at(seq, model, t: float, drawing: np.ndarray, sets: LineSets, name: str, size, **kw):
    """Embed ``drawing`` (ink = 1, at ``size``) as set ``name``'s keyframe at frame ``t``.

    Returns ``(z, report, ignored_fraction, set_drawing, set_maps)`` — the last two are what the
    code was embedded from (the drawing less the ink off the set; the set's maps)."""
    from .embed import training_stroke_width
    from .maps import geometry_maps

    key = sets.check(name, str(seq.path))
    assignment = sets.assign(seq)
    maps = geometry_maps(seq, t, size=size)
    labels = assignment.pixel_labels(seq.frame(t), maps.visibility.face_id, seq.cache)
    index = assignment.index(key)
    from .selection import bands_for

    kw = {**bands_for(model, seq, t, size), **kw}
    z, report, ignored = embed_line_set(model, drawing, maps, labels, index, key, **kw)
    reach = 2.0 * training_stroke_width(model.size) + 1.0
    target, _ = set_drawing(drawing, labels, index, reach)
    return z, report, ignored, target, set_maps(maps.data, labels, index)


# --------------------------------------------------------------------------------------------------
# NPR line sets
# --------------------------------------------------------------------------------------------------


def set_lines(seq, t: float, size, assignment: SetAssignment, chosen, renderer="auto"):
    """Each set's visible NPR lines at frame ``t``: ``(labels, vbuf, {name: LineSet})``.

    ``chosen`` maps set names to ``{family: level}``. Curves are extracted once for the whole mesh
    (the union of the families chosen), split by the set of their faces and hidden against the
    scene's one visibility buffer ``vbuf``; ``labels`` are the pixels' sets at ``size``."""
    from .npr.context import FrameContext
    from .npr.extract import check_lines, curve_levels, family_curves, min_length, rasterizer
    from .npr.levels import for_sequence
    from .npr.lineset import LineSet
    from .npr.visibility import visible_lines

    names = assignment.names
    families = set()
    for sel in chosen.values():
        families.update(check_lines(list(sel)))
    frame = seq.frame(t)
    vbuf = rasterizer(seq, size, renderer).render(frame)
    labels = assignment.pixel_labels(frame, vbuf.face_id, seq.cache)
    if not len(frame.faces):
        return labels, vbuf, {nm: LineSet.empty(size) for nm in names}
    ctx = FrameContext(frame, for_sequence(seq), seq.cache)
    from .npr.extract import LINE_CHOICES

    ordered = [f for f in LINE_CHOICES if f in families]  # the extractor's own family order
    curves = family_curves(ctx, ordered)
    levels = curve_levels(ctx, curves)
    face_set = assignment.face_labels(frame, seq.cache)
    lines = {}
    for i, nm in enumerate(names):
        parts = [c.split(face_set[c.face] == i, lev) for c, lev in zip(curves, levels)]
        vis = visible_lines(
            [p[0] for p in parts],
            [p[1] for p in parts],
            frame,
            size,
            vbuf.face_id,
            min_length(size),
            seq.cache,
        )
        sel = dict(chosen[nm])
        if "contours" in sel:
            sel.setdefault("boundaries", sel["contours"])
        lines[nm] = vis.select(sel) if len(vis) else vis
    return labels, vbuf, lines


def npr_line_sets(
    seq,
    t: float,
    size: tuple[int, int],
    line_sets: LineSets | Mapping,
    selections: Mapping[str, Mapping[str, int]],
    renderer: str = "auto",
    width: float | None = None,
):
    """NPR line drawings per set at frame ``t``: ``(frame: LineSetFrame, lines: {name: LineSet})``.

    ``selections`` maps set names (``"default"`` for the default set) to ``{family: level}``;
    a set missing from it uses ``selections["*"]`` if given, else contours only. Curves are
    extracted once for the whole mesh, split by the set of their faces and hidden against the
    scene's one visibility buffer (:func:`set_lines`); layers are clipped to zero on the other
    sets' pixels and composited farthest first, as :func:`render_line_sets`.
    """
    from .npr import draw as draw_lines

    sets = line_sets if isinstance(line_sets, LineSets) else LineSets(line_sets)
    assignment = sets.assign(seq)
    names = assignment.names
    n = len(names)
    fallback = selections.get("*", {"contours": 0, "boundaries": 0})
    chosen = {nm: dict(selections.get(nm, fallback)) for nm in names}
    labels, vbuf, lines = set_lines(seq, t, size, assignment, chosen, renderer)
    h, w = size[1], size[0]
    layers = {}
    for i, nm in enumerate(names):
        ink = draw_lines(lines[nm], width=width) if len(lines[nm]) else np.zeros((h, w), np.float32)
        layers[nm] = clip_layer(ink, labels, i)
    order = [names[i] for i in depth_order(labels, vbuf.depth, n)]
    result = LineSetFrame(
        time=float(t),
        composite=composite([layers[nm] for nm in order], (h, w)),
        layers=layers,
        order=order,
        masks={names[i]: labels == i for i in range(n)},
    )
    return result, lines
