"""The six-channel geometry maps M that GeoNet reads (paper §3.1, supplementary Fig. 2).

>>> import linestyle as ls
>>> seq = ls.open_stage("examples/shots/cesiumman_walk_skel.usdc")      # doctest: +SKIP
>>> m = ls.geometry_maps(seq, seq.time_codes[0], size=(256, 256))       # doctest: +SKIP
>>> m.data.shape, m.channels                                            # doctest: +SKIP
((6, 256, 256), ('ndotv', 'depth', 'dwkr', 'k1_pos', 'k1_neg', 'q1'))

Channels, in this order (DESIGN §4):

- ``ndotv``: N·V per pixel, from the interpolated vertex normal (the mesh's authored normals where it
  has them — hard edges split the mesh, :mod:`linestyle.stage` — else the estimated ones) and the view vector of the pixel's
  own surface point, in [0, 1]. Shading is two-sided: where the visible face turns its back to the
  camera (the inside of an open part) the normal is flipped, as a renderer would.
- ``depth``: 1 at the nearest surface point of the sequence, falling linearly to 0.1 at the farthest,
  background 0 (so background never looks like geometry).
- ``dwkr``: the derivative of the radial curvature along w (DeCarlo et al. 2003/2004; suggestive
  contours), signed.
- ``k1_pos`` = max(k1, 0) and ``k1_neg`` = max(−k1, 0), k1 the principal curvature of larger magnitude
  (ridges and valleys, Ohtake et al. 2004) — the split Neural Contours made of rtsc's curv1.
- ``q1``: the signed maximum view-dependent curvature of Judd et al. 2007 (apparent ridges).

Per-vertex values (:mod:`linestyle.curvature`, :mod:`linestyle.view`) are interpolated with the exact
barycentrics of the visibility buffer (:mod:`linestyle.raster`).

Normalisation (:class:`MapNormalisation`): each curvature channel is divided by the 90th percentile of
its *positive* values over covered pixels, computed once per sequence on a subsample of frames and kept
in ``seq.cache`` — so a frame's maps do not change when other frames change, and the maps are stable in
time. A floor (a small fraction of the sequence's typical |k1|, squared for dwkr) keeps a channel that
is empty on a shape, like k1_neg on a sphere, from blowing numerical noise up to full scale. Channels
are then clipped to ``clip`` (±4). Datasets and model bundles store the normalisation
(:meth:`MapNormalisation.to_dict`) and pass it back explicitly.
"""

from __future__ import annotations

import io
import json
import logging
import math
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import ConfigError, LineStyleError
from .jsonio import parse_json

log = logging.getLogger(__name__)

__all__ = [
    "CHANNELS",
    "CURVATURE_CHANNELS",
    "GeometryMaps",
    "MapMaker",
    "MapNormalisation",
    "contact_sheet",
    "geometry_maps",
    "geometry_maps_batch",
    "load_maps",
    "preview",
    "sequence_normalisation",
]

CACHE_NAME = "linestyle.maps"
CHANNELS = ("ndotv", "depth", "dwkr", "k1_pos", "k1_neg", "q1")
CURVATURE_CHANNELS = ("dwkr", "k1_pos", "k1_neg", "q1")
FORMAT_VERSION = 1

DEFAULT_PERCENTILE = 90.0
DEFAULT_CLIP = (-4.0, 4.0)
DEFAULT_MAX_FRAMES = 16  # frames sampled to normalise a sequence
ANALYSIS_SIZE = 256  # long side of the image the normalisation is measured at
FLOOR_FRACTION = (
    0.02  # floor of a channel's scale, as a fraction of the typical |k1| (or its square)
)
DEPTH_NEAR_VALUE, DEPTH_FAR_VALUE = 1.0, 0.1
# Colour ranges of the previews (normalised units; background is white).
PREVIEW_RANGES = {
    "ndotv": (0.0, 1.0),
    "depth": (0.0, 1.0),
    "dwkr": (-2.0, 2.0),
    "k1_pos": (0.0, 2.0),
    "k1_neg": (0.0, 2.0),
    "q1": (-2.0, 2.0),
}


class MapsError(LineStyleError):
    """Geometry maps cannot be made or read (bad normalisation, unreadable maps file)."""


# --------------------------------------------------------------------------------------------------
# Plain data
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MapNormalisation:
    """How raw per-pixel quantities become map values; stored with maps, datasets and bundles.

    Attributes
    ----------
    scales : channel → divisor for each curvature channel (``dwkr`` in 1/length², the others in
        1/length): the 90th percentile of the channel's positive values, at least ``floors``.
    depth_range : (nearest, farthest) view depth of the sequence, mapped to 1 and 0.1.
    clip : (lo, hi) range the curvature channels are clipped to after scaling.
    percentile : the percentile used (90 in the paper).
    floors : channel → the floor that was applied (informative).
    frames : time codes the statistics were measured on.
    """

    scales: dict
    depth_range: tuple[float, float]
    clip: tuple[float, float] = DEFAULT_CLIP
    percentile: float = DEFAULT_PERCENTILE
    floors: dict = field(default_factory=dict)
    frames: tuple[float, ...] = ()

    def __post_init__(self):
        missing = [c for c in CURVATURE_CHANNELS if c not in self.scales]
        if missing:
            raise MapsError(f"map normalisation lacks scales for {', '.join(missing)}")
        bad = [c for c in CURVATURE_CHANNELS if not (float(self.scales[c]) > 0)]
        if bad:
            raise MapsError(f"map normalisation scales must be > 0 (got {bad})")
        near, far = self.depth_range
        if not (math.isfinite(near) and math.isfinite(far) and far >= near >= 0):
            raise MapsError(f"map normalisation depth_range {self.depth_range} is not (near ≤ far)")
        if not self.clip[0] < self.clip[1]:
            raise MapsError(f"map normalisation clip {self.clip} is empty")

    def to_dict(self) -> dict:
        return {
            "format": FORMAT_VERSION,
            "channels": list(CHANNELS),
            "scales": {c: float(self.scales[c]) for c in CURVATURE_CHANNELS},
            "depth_range": [float(v) for v in self.depth_range],
            "clip": [float(v) for v in self.clip],
            "percentile": float(self.percentile),
            "floors": {c: float(v) for c, v in self.floors.items()},
            "frames": [float(t) for t in self.frames],
        }

    @classmethod
    def from_dict(cls, data: dict) -> MapNormalisation:
        try:
            return cls(
                scales={c: float(data["scales"][c]) for c in CURVATURE_CHANNELS},
                depth_range=tuple(float(v) for v in data["depth_range"]),
                clip=tuple(float(v) for v in data.get("clip", DEFAULT_CLIP)),
                percentile=float(data.get("percentile", DEFAULT_PERCENTILE)),
                floors={c: float(v) for c, v in data.get("floors", {}).items()},
                frames=tuple(float(t) for t in data.get("frames", ())),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise MapsError(
                f"map normalisation is malformed ({type(exc).__name__}: {exc})"
            ) from None

    def apply(self, raw: dict) -> dict:
        """Normalise raw per-pixel arrays ``{channel: values}`` (any shape) into map values."""
        lo, hi = self.clip
        out = {"ndotv": np.clip(raw["ndotv"], 0.0, 1.0)}
        near, far = self.depth_range
        span = max(far - near, 1e-12 * max(abs(far), 1.0))
        t = (np.asarray(raw["depth"]) - near) / span
        out["depth"] = np.clip(
            DEPTH_NEAR_VALUE + (DEPTH_FAR_VALUE - DEPTH_NEAR_VALUE) * t,
            DEPTH_FAR_VALUE,
            DEPTH_NEAR_VALUE,
        )
        for c in CURVATURE_CHANNELS:
            out[c] = np.clip(np.asarray(raw[c]) / self.scales[c], lo, hi)
        return out


@dataclass(frozen=True, eq=False)
class GeometryMaps:
    """The geometry maps of one frame.

    Attributes
    ----------
    data : (6, H, W) float32 in the order of ``channels``; 0 on background.
    mask : (H, W) bool coverage (the pixels that see the mesh).
    channels : ``("ndotv", "depth", "dwkr", "k1_pos", "k1_neg", "q1")``.
    scales : channel → divisor that was applied (curvature channels).
    clip : (lo, hi) the curvature channels were clipped to.
    time : the frame's time code.
    size : (width, height).
    visibility : the frame's :class:`~linestyle.raster.VisibilityBuffer` (None when loaded from disk).
    normalisation : the full :class:`MapNormalisation`.
    """

    data: np.ndarray
    mask: np.ndarray
    channels: tuple[str, ...]
    scales: dict
    clip: tuple[float, float]
    time: float
    size: tuple[int, int]
    visibility: object = field(default=None, repr=False)
    normalisation: MapNormalisation | None = field(default=None, repr=False)

    def __getitem__(self, channel: str) -> np.ndarray:
        """One channel, ``(H, W)``."""
        try:
            return self.data[self.channels.index(channel)]
        except ValueError:
            raise KeyError(
                f"no channel {channel!r}; channels are {', '.join(self.channels)}"
            ) from None

    def save(self, path: str | os.PathLike, visibility: bool = False, motion=None) -> Path:
        """Write an ``.npz`` atomically: data, mask, channels, time, size, normalisation (JSON);
        with ``visibility`` also face_id, barycentric, depth_raw; ``motion (H, W, 2)`` if given."""
        from .imaging import atomic_write

        arrays = {
            "data": self.data.astype(np.float32, copy=False),
            "mask": self.mask,
            "channels": np.array(self.channels),
            "time": np.float64(self.time),
            "size": np.array(self.size, np.int64),
            "normalisation": np.array(
                json.dumps(self.normalisation.to_dict() if self.normalisation else None)
            ),
        }
        if visibility and self.visibility is not None:
            arrays["face_id"] = self.visibility.face_id.astype(np.int32)
            arrays["barycentric"] = self.visibility.barycentric
            arrays["depth_raw"] = self.visibility.depth
        if motion is not None:
            arrays["motion"] = np.asarray(motion, np.float32)
        buffer = io.BytesIO()
        np.savez_compressed(buffer, **arrays)
        path = Path(path)
        with atomic_write(path) as handle:
            handle.write(buffer.getvalue())
        return path


def load_maps(path: str | os.PathLike) -> GeometryMaps:
    """Read maps written by :meth:`GeometryMaps.save` (or ``linestyle maps``)."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            norm = parse_json(str(z["normalisation"]), f"{path}:normalisation", MapsError)
            normalisation = MapNormalisation.from_dict(norm) if norm else None
            return GeometryMaps(
                data=z["data"],
                mask=z["mask"],
                channels=tuple(str(c) for c in z["channels"]),
                scales=dict(normalisation.scales) if normalisation else {},
                clip=tuple(normalisation.clip) if normalisation else DEFAULT_CLIP,
                time=float(z["time"]),
                size=tuple(int(v) for v in z["size"]),
                normalisation=normalisation,
            )
    except FileNotFoundError:
        raise MapsError(f"{path}: maps file not found") from None
    except (OSError, KeyError, ValueError) as exc:
        raise MapsError(
            f"{path}: not a linestyle maps file ({exc}); write it with `linestyle maps`"
        ) from None


# --------------------------------------------------------------------------------------------------
# Raw per-pixel quantities
# --------------------------------------------------------------------------------------------------


def _raw_channels(frame, vbuf, cache: dict | None, curv=None, vq=None) -> dict:
    """Unnormalised per-covered-pixel quantities ``{channel: (k,)}`` in ``vbuf.pixels`` order
    (``curv`` / ``vq``: the frame's curvature and view quantities, if already computed)."""
    from . import curvature, view
    from .raster.barycentric import pixel_plane_coordinates

    k = vbuf.pixels.size
    if k == 0:
        return {c: np.zeros(0) for c in CHANNELS}
    curv = curvature.of_frame(frame, cache) if curv is None else curv
    vq = view.quantities(frame, curv) if vq is None else vq
    per_vertex = np.empty((len(frame.vertices), 6), np.float32)
    per_vertex[:, :3] = curv.normals
    authored = getattr(frame, "normals", None)
    if authored is not None:  # the DCC's normals shade (N·V) where the mesh has them
        has = np.isfinite(authored).all(axis=1)
        per_vertex[has, :3] = authored[has]
    per_vertex[:, 3] = curv.k1
    per_vertex[:, 4] = vq.dwkr
    per_vertex[:, 5] = vq.q1
    values = vbuf.interpolate_covered(per_vertex)  # (k, 6) float32

    # N·V per pixel: the interpolated normal against the view vector of the pixel's own point,
    # which is the reversed ray through the pixel centre — computed in camera space.
    camera = frame.camera
    # (Explicit component arithmetic: a BLAS matmul of (k, 3) by (3, 3) is slower and threads.)
    rot = camera.world_to_camera[:3, :3]
    wx, wy, wz = values[:, 0], values[:, 1], values[:, 2]
    nx, ny, nz = (
        np.float32(rot[i, 0]) * wx + np.float32(rot[i, 1]) * wy + np.float32(rot[i, 2]) * wz
        for i in range(3)
    )
    length = np.sqrt(nx * nx + ny * ny + nz * nz)
    if camera.orthographic:
        ndotv = nz / length
    else:
        width = vbuf.size[0]
        row, col = np.divmod(vbuf.pixels, width)
        xs, ys = pixel_plane_coordinates(camera, vbuf.size)
        qx, qy = xs.astype(np.float32)[col], ys.astype(np.float32)[row]
        # to the eye: −(qx, qy, −1) / |q|
        ndotv = (nz - nx * qx - ny * qy) / (length * np.sqrt(qx * qx + qy * qy + 1.0))
    # Two-sided: a visible face turned away from the camera shows its inside.
    ndotv = np.where(vbuf.front, ndotv, -ndotv)

    k1 = values[:, 3]
    return {
        "ndotv": ndotv,
        "depth": vbuf.depths,
        "dwkr": values[:, 4],
        "k1_pos": np.maximum(k1, 0.0),
        "k1_neg": np.maximum(-k1, 0.0),
        "q1": values[:, 5],
    }


def _assemble(vbuf, raw: dict, normalisation: MapNormalisation) -> GeometryMaps:
    width, height = vbuf.size
    data = np.zeros((len(CHANNELS), height * width), np.float32)
    if vbuf.pixels.size:
        normalised = normalisation.apply(raw)
        for i, c in enumerate(CHANNELS):
            data[i, vbuf.pixels] = normalised[c]
        bad = ~np.isfinite(data)
        if bad.any():  # never hand NaN to a network
            log.warning("t=%g: %d non-finite map values set to 0", vbuf.time, int(bad.sum()))
            data[bad] = 0.0
    return GeometryMaps(
        data=data.reshape(len(CHANNELS), height, width),
        mask=vbuf.mask,
        channels=CHANNELS,
        scales=dict(normalisation.scales),
        clip=tuple(normalisation.clip),
        time=vbuf.time,
        size=tuple(vbuf.size),
        visibility=vbuf,
        normalisation=normalisation,
    )


# --------------------------------------------------------------------------------------------------
# Sequence normalisation
# --------------------------------------------------------------------------------------------------


def analysis_size(size: tuple[int, int]) -> tuple[int, int]:
    """The size the normalisation is measured at: ``size`` with its long side capped at 256."""
    width, height = size
    scale = min(1.0, ANALYSIS_SIZE / max(width, height))
    return max(8, round(width * scale)), max(8, round(height * scale))


def sample_times(time_codes: list[float], max_frames: int = DEFAULT_MAX_FRAMES) -> list[float]:
    """Up to ``max_frames`` evenly spaced time codes, first and last included."""
    codes = list(time_codes)
    if len(codes) <= max_frames:
        return codes
    idx = np.unique(np.round(np.linspace(0, len(codes) - 1, max_frames)).astype(int))
    return [codes[i] for i in idx]


def normalisation_from_samples(
    samples: Iterable[dict],
    percentile: float = DEFAULT_PERCENTILE,
    clip: tuple[float, float] = DEFAULT_CLIP,
    frames: tuple[float, ...] = (),
) -> MapNormalisation:
    """A :class:`MapNormalisation` from raw per-pixel quantities of several frames."""
    samples = [s for s in samples if s["depth"].size]
    if not samples:
        raise MapsError("the mesh covers no pixel in the sampled frames; check the camera")
    depth = np.concatenate([s["depth"] for s in samples])
    abs_k1 = np.concatenate([s["k1_pos"] + s["k1_neg"] for s in samples])  # |k1|
    # The typical curvature of the shape sets the floors; a flat shape falls back to its extent.
    typical = float(np.percentile(abs_k1, percentile)) if abs_k1.size else 0.0
    if not typical > 0:
        typical = 1.0 / max(float(depth.max() - depth.min()), 1e-6)
    floors = {
        "dwkr": FLOOR_FRACTION * typical**2,
        "k1_pos": FLOOR_FRACTION * typical,
        "k1_neg": FLOOR_FRACTION * typical,
        "q1": FLOOR_FRACTION * typical,
    }
    covered = depth.size
    scales = {}
    for c in CURVATURE_CHANNELS:
        values = np.concatenate([s[c] for s in samples])
        positive = values[values > 0]
        # A handful of positive pixels is noise, not a distribution.
        if positive.size >= max(16, 1e-4 * covered):
            scales[c] = max(float(np.percentile(positive, percentile)), floors[c])
        else:
            scales[c] = floors[c]
    return MapNormalisation(
        scales=scales,
        depth_range=(float(depth.min()), float(depth.max())),
        clip=tuple(clip),
        percentile=float(percentile),
        floors=floors,
        frames=tuple(float(t) for t in frames),
    )


def _fmt_times(times) -> str:
    times = [float(t) for t in times]
    if not times:
        return "none"
    return f"{times[0]:g}" if len(times) == 1 else f"{times[0]:g}..{times[-1]:g}"


def sequence_normalisation(
    seq,
    size: tuple[int, int] = (256, 256),
    renderer: str = "auto",
    times: list[float] | None = None,
    max_frames: int = DEFAULT_MAX_FRAMES,
    percentile: float = DEFAULT_PERCENTILE,
    clip: tuple[float, float] = DEFAULT_CLIP,
    rasterizer=None,
) -> MapNormalisation:
    """The sequence's :class:`MapNormalisation`, measured once and cached in ``seq.cache``.

    Measured at :func:`analysis_size` of ``size`` on ``times`` (default: :func:`sample_times`);
    ``rasterizer`` is reused when it has that size.
    """
    from .raster import Rasterizer

    size = analysis_size(tuple(size))
    times = sample_times(seq.time_codes, max_frames) if times is None else list(times)
    key = (CACHE_NAME, "normalisation", size, tuple(times), float(percentile), tuple(clip))
    cached = seq.cache.get(key)
    if cached is not None:
        return cached
    own = rasterizer is None or tuple(rasterizer.size) != size
    raster = Rasterizer(size, renderer) if own else rasterizer
    try:
        samples = []
        for t in times:
            frame = seq.frame(t)
            samples.append(_raw_channels(frame, raster.render(frame), seq.cache))
    finally:
        if own:
            raster.close()
    try:
        norm = normalisation_from_samples(samples, percentile, clip, tuple(times))
    except MapsError as exc:
        camera = getattr(seq, "camera_path", None) or "the automatic camera"
        raise MapsError(
            f"{seq.path}: {exc} (through {camera}, frames {_fmt_times(times)}): check its aim and "
            "clipping range"
        ) from None
    log.debug("%s: map normalisation %s", seq.path, norm.to_dict())
    seq.cache[key] = norm
    return norm


# --------------------------------------------------------------------------------------------------
# Making maps
# --------------------------------------------------------------------------------------------------


def _coerce_normalisation(value) -> MapNormalisation | None:
    if value is None or isinstance(value, MapNormalisation):
        return value
    if isinstance(value, dict):
        return MapNormalisation.from_dict(value)
    raise ConfigError(f"normalisation must be a MapNormalisation or its dict, not {type(value)}")


class MapMaker:
    """Geometry maps for many frames of one sequence, reusing one rasterizer.

    Parameters
    ----------
    seq : the :class:`~linestyle.stage.Sequence`.
    size : (width, height), N or "WxH".
    renderer : "auto", "gl" or "embree".
    normalisation : a :class:`MapNormalisation` (or its dict) to use instead of measuring the
        sequence — what datasets and model bundles pass back.
    rasterizer : an existing :class:`~linestyle.raster.Rasterizer` of this size to share.
    """

    def __init__(
        self, seq, size=(256, 256), renderer: str = "auto", normalisation=None, rasterizer=None
    ):
        from .imaging import parse_size
        from .raster import Rasterizer

        try:
            self.size = parse_size(size)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        self.seq = seq
        self.renderer = renderer
        self._own = rasterizer is None
        self.rasterizer = Rasterizer(self.size, renderer) if rasterizer is None else rasterizer
        self._normalisation = _coerce_normalisation(normalisation)

    @property
    def normalisation(self) -> MapNormalisation:
        if self._normalisation is None:
            self._normalisation = sequence_normalisation(
                self.seq, self.size, self.renderer, rasterizer=self.rasterizer
            )
        return self._normalisation

    def maps(self, t: float) -> GeometryMaps:
        """The :class:`GeometryMaps` at time code ``t``."""
        norm = self.normalisation
        frame = self.seq.frame(t)
        vbuf = self.rasterizer.render(frame)
        return _assemble(vbuf, _raw_channels(frame, vbuf, self.seq.cache), norm)

    __call__ = maps

    def iter(self, times: Iterable[float] | None = None) -> Iterator[GeometryMaps]:
        for t in self.seq.time_codes if times is None else times:
            yield self.maps(t)

    def close(self) -> None:
        if self._own:
            self.rasterizer.close()

    def __enter__(self) -> MapMaker:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _shared_rasterizer(seq, size, renderer):
    from .imaging import parse_size
    from .raster import Rasterizer

    try:
        size = parse_size(size)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    key = (CACHE_NAME, "rasterizer", size, renderer)
    raster = seq.cache.get(key)
    if raster is None:
        raster = seq.cache[key] = Rasterizer(size, renderer)
    return raster


def geometry_maps(
    seq, t: float, size=(256, 256), renderer: str = "auto", normalisation=None
) -> GeometryMaps:
    """The geometry maps of ``seq`` at time code ``t``.

    The rasterizer is kept in ``seq.cache`` so that calling this frame after frame does not pay for a
    new GL context each time; the normalisation is the sequence's (measured once) unless given.
    """
    raster = _shared_rasterizer(seq, size, renderer)
    return MapMaker(seq, raster.size, renderer, normalisation, rasterizer=raster).maps(t)


def geometry_maps_batch(
    seq,
    times: Iterable[float] | None = None,
    size=(256, 256),
    renderer: str = "auto",
    normalisation=None,
) -> Iterator[GeometryMaps]:
    """Maps for many frames (default: all), one rasterizer for all of them."""
    with MapMaker(seq, size, renderer, normalisation) as maker:
        yield from maker.iter(times)


# --------------------------------------------------------------------------------------------------
# Previews
# --------------------------------------------------------------------------------------------------


def _label(image: np.ndarray, text: str) -> np.ndarray:
    from PIL import Image, ImageDraw

    img = Image.fromarray(image)
    draw = ImageDraw.Draw(img)
    draw.rectangle((0, 0, 7 * len(text) + 6, 14), fill=(255, 255, 255))
    draw.text((3, 2), text, fill=(0, 0, 0))
    return np.asarray(img)


_LUT_SIZE = 1024


def _lut() -> np.ndarray:
    from .imaging import colormap

    if not hasattr(_lut, "table"):
        _lut.table = colormap(np.linspace(0.0, 1.0, _LUT_SIZE, dtype=np.float32)[None], 0.0, 1.0)[0]
    return _lut.table


def channel_image(maps: GeometryMaps, channel: str) -> np.ndarray:
    """One channel colour-mapped blue (low) → red (high), background white: (H, W, 3) uint8.

    The ramp is :func:`linestyle.imaging.colormap`'s, tabulated (a table lookup is ~20× faster)."""
    lo, hi = PREVIEW_RANGES[channel]
    t = np.clip((maps[channel] - lo) * ((_LUT_SIZE - 1) / (hi - lo)), 0, _LUT_SIZE - 1)
    out = _lut()[np.rint(np.nan_to_num(t)).astype(np.intp)]
    out[~maps.mask] = 255
    return out


def preview(maps: GeometryMaps, columns: int = 3, labels: bool = True) -> np.ndarray:
    """All channels colour-mapped in a grid (default 3 × 2), like supp. Fig. 2: (H', W', 3) uint8."""
    tiles = []
    for c in maps.channels:
        tile = channel_image(maps, c)
        tiles.append(_label(tile, c) if labels else tile)
    return _grid(tiles, columns)


def contact_sheet(all_maps: list[GeometryMaps], labels: bool = True) -> np.ndarray:
    """One row per frame, one column per channel: (rows·H, 6·W, 3) uint8."""
    rows = []
    for m in all_maps:
        tiles = [channel_image(m, c) for c in m.channels]
        if labels:
            tiles[0] = _label(tiles[0], f"t={m.time:g}")
            if not rows:
                tiles = [tiles[0]] + [_label(t, c) for t, c in zip(tiles[1:], m.channels[1:])]
        rows.append(np.concatenate(tiles, axis=1))
    return np.concatenate(rows, axis=0)


def _grid(tiles: list[np.ndarray], columns: int) -> np.ndarray:
    h, w = tiles[0].shape[:2]
    rows = math.ceil(len(tiles) / columns)
    out = np.full((rows * h, columns * w, 3), 255, np.uint8)
    for i, tile in enumerate(tiles):
        r, c = divmod(i, columns)
        out[r * h : (r + 1) * h, c * w : (c + 1) * w] = tile
    return out
