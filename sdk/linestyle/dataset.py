"""The synthetic training set on disk: labels, the composition rule, and a torch-free reader.

The first paper (supp. §3.1) draws every frame 68 times: one of four levels of each of suggestive
contours (SC), ridges and valleys (RV) and apparent ridges (AR), always with contours — 4 × 4 × 4 = 64
NPR drawings — plus 4 Canny edge maps of the shaded image. A label names the style and is stable
across frames and shots, so "the same label at frames a and b" is the pair the intrinsic and
reconstruction losses need (paper eqs. 3, 5, 7)::

    sc{i}-rv{j}-ar{k}   i, j, k in 0..3     contours ∪ SC(i) ∪ RV(j) ∪ AR(k)   (max of the layers)
    canny{c}            c in 0..3           Canny edges of the shaded image at threshold level c

Layout of a dataset folder (``linestyle-train dataset`` writes it)::

    DATA/manifest.json                      config, labels, shots (normalisation, NPR thresholds),
                                            frame list, code version, shard
    DATA/frames/<shot>/<time>.npz           one zip per frame (numpy ``.npz``, members compressed
                                            one by one so one drawing is read without the others;
                                            arrays cropped to the frame's non-zero bounding box):
        box.npy                 (6,) int32          y0, y1, x0, x1, H, W of the crop
        maps.npy                (6, H, W) float16   ndotv, depth, dwkr, k1_pos, k1_neg, q1
        mask.npy                (H, W) bool         coverage
        drawing/<label>.npy     (H, W) uint8        anti-aliased, ink = 255, paper = 0
        layer/<name>.npy        (H, W) uint8        optional: the 13 NPR layers it was composed from

>>> import linestyle.dataset as lsd
>>> data = lsd.open("data/")                                # doctest: +SKIP
>>> maps, mask = data.maps(0)                               # doctest: +SKIP
>>> ink = data.drawing(0, "sc1-rv2-ar0")                     # doctest: +SKIP

This module never imports torch; the training side wraps it in a ``torch.utils.data.Dataset``.
"""

from __future__ import annotations

import json
import os
import re
import zipfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .errors import DatasetError

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "LEVELS",
    "LAYER_NAMES",
    "NPR_LABELS",
    "CANNY_LABELS",
    "LABELS",
    "CHANNELS",
    "Dataset",
    "FrameMaps",
    "Style",
    "compose",
    "compose_all",
    "frame_filename",
    "open",
    "parse_label",
    "read_frame_file",
    "write_frame_file",
]

FORMAT = "linestyle-dataset"
FORMAT_VERSION = 1
LEVELS = 4
CHANNELS = ("ndotv", "depth", "dwkr", "k1_pos", "k1_neg", "q1")
# The 13 per-family layers an NPR frame is composed from (contours + 4 levels of 3 families).
LAYER_NAMES = ("contours",) + tuple(
    f"{fam}{i}" for fam in ("sc", "rv", "ar") for i in range(LEVELS)
)
NPR_LABELS = tuple(
    f"sc{i}-rv{j}-ar{k}" for i in range(LEVELS) for j in range(LEVELS) for k in range(LEVELS)
)
CANNY_LABELS = tuple(f"canny{c}" for c in range(LEVELS))
LABELS = NPR_LABELS + CANNY_LABELS

_NPR_RE = re.compile(r"sc([0-3])-rv([0-3])-ar([0-3])")
_CANNY_RE = re.compile(r"canny([0-3])")


@dataclass(frozen=True)
class Style:
    """What a label means: ``kind`` "npr" with levels (sc, rv, ar), or "canny" with ``canny``."""

    label: str
    kind: str
    sc: int | None = None
    rv: int | None = None
    ar: int | None = None
    canny: int | None = None

    @property
    def layers(self) -> tuple[str, ...]:
        """The layer names an NPR label is the union of (empty for Canny labels)."""
        if self.kind != "npr":
            return ()
        return ("contours", f"sc{self.sc}", f"rv{self.rv}", f"ar{self.ar}")


def parse_label(label: str) -> Style:
    """Parse ``sc{i}-rv{j}-ar{k}`` or ``canny{c}``; raise DatasetError for anything else."""
    m = _NPR_RE.fullmatch(str(label))
    if m:
        i, j, k = (int(g) for g in m.groups())
        return Style(str(label), "npr", sc=i, rv=j, ar=k)
    m = _CANNY_RE.fullmatch(str(label))
    if m:
        return Style(str(label), "canny", canny=int(m.group(1)))
    raise DatasetError(
        f"unknown style label {label!r}; labels are sc{{i}}-rv{{j}}-ar{{k}} or canny{{c}} with 0..3"
    )


def compose(layers: Mapping[str, np.ndarray], label: str) -> np.ndarray:
    """The NPR drawing of ``label``: the pixel-wise max of contours ∪ SC(i) ∪ RV(j) ∪ AR(k).

    ``layers`` maps the 13 :data:`LAYER_NAMES` to (H,W) arrays (float ink = 1 or uint8 ink = 255);
    the result has their dtype. Canny labels are not composed from layers (DatasetError).
    """
    style = parse_label(label)
    if style.kind != "npr":
        raise DatasetError(f"{label}: Canny drawings are not composed from NPR layers")
    missing = [name for name in style.layers if name not in layers]
    if missing:
        raise DatasetError(f"{label}: the layers {', '.join(missing)} are missing")
    a, b, c, d = (np.asarray(layers[name]) for name in style.layers)
    return np.maximum(np.maximum(a, b), np.maximum(c, d))


def compose_all(layers: Mapping[str, np.ndarray]) -> np.ndarray:
    """All 64 NPR drawings at once, (64, H, W) in :data:`NPR_LABELS` order (same dtype as layers).

    Vectorised: contours ∪ SC(i) for the 4 i, then ∪ RV(j) (16), then ∪ AR(k) (64); equal to
    :func:`compose` label by label.
    """
    missing = [name for name in LAYER_NAMES if name not in layers]
    if missing:
        raise DatasetError(f"the NPR layers {', '.join(missing)} are missing")
    contours = np.asarray(layers["contours"])
    sc = np.stack([np.asarray(layers[f"sc{i}"]) for i in range(LEVELS)])
    rv = np.stack([np.asarray(layers[f"rv{j}"]) for j in range(LEVELS)])
    ar = np.stack([np.asarray(layers[f"ar{k}"]) for k in range(LEVELS)])
    h, w = contours.shape
    out = np.empty((LEVELS, LEVELS, LEVELS, h, w), dtype=contours.dtype)
    c_sc = np.maximum(contours[None], sc)  # (4, H, W)
    c_sc_rv = np.maximum(c_sc[:, None], rv[None])  # (4, 4, H, W)
    np.maximum(c_sc_rv[:, :, None], ar[None, None], out=out)
    return out.reshape(LEVELS**3, h, w)


# -- frame files ----------------------------------------------------------------------------------
def format_time(t: float) -> str:
    """A time code as a file-name stem: ``12`` → ``"0012"``, ``12.5`` → ``"0012.5"``."""
    t = float(t)
    sign = "m" if t < 0 else ""
    t = abs(t)
    whole = int(np.floor(t + 1e-9))
    frac = t - whole
    if frac < 1e-6:
        return f"{sign}{whole:04d}"
    return f"{sign}{whole:04d}" + f"{frac:.4f}".rstrip("0")[1:]


def frame_filename(shot: str, t: float) -> str:
    """The path of a frame file relative to the dataset folder."""
    return f"frames/{shot}/{format_time(t)}.npz"


def _array_bytes(array: np.ndarray) -> bytes:
    import io

    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.ascontiguousarray(array), allow_pickle=False)
    return buf.getvalue()


def _bounding_box(*stacks: np.ndarray) -> tuple[int, int, int, int]:
    """(y0, y1, x0, x1) of the pixels that are non-zero in any (C,H,W) stack; (0,0,0,0) if none."""
    rows = np.zeros(stacks[0].shape[-2], bool)
    cols = np.zeros(stacks[0].shape[-1], bool)
    for stack in stacks:
        nonzero = np.asarray(stack).reshape((-1,) + stack.shape[-2:]) != 0
        rows |= nonzero.any(axis=(0, 2))
        cols |= nonzero.any(axis=(0, 1))
    if not rows.any():
        return 0, 0, 0, 0
    y = np.flatnonzero(rows)
    x = np.flatnonzero(cols)
    return int(y[0]), int(y[-1]) + 1, int(x[0]), int(x[-1]) + 1


def write_frame_file(
    path: str | os.PathLike,
    maps: np.ndarray,
    mask: np.ndarray,
    drawings: np.ndarray,
    labels: Sequence[str] = LABELS,
    layers: Mapping[str, np.ndarray] | None = None,
    compresslevel: int = 1,
) -> int:
    """Write one frame atomically (temporary name, fsync, rename); return its size in bytes.

    ``maps`` (6,H,W) is stored as float16, ``mask`` as bool, ``drawings`` (len(labels),H,W) as uint8
    (float input in [0,1] is rounded to ink = 255). Every array is cropped to the bounding box of
    everything non-zero in the frame (``box.npy`` = y0, y1, x0, x1, H, W; outside it all is 0, so
    the crop is lossless) and deflated member by member (``compresslevel`` 1: sparse line drawings
    compress ~40× at a fraction of level 6's time).
    """
    from .imaging import atomic_write, to_uint8

    drawings = np.asarray(drawings)
    if drawings.dtype != np.uint8:
        drawings = to_uint8(drawings)
    if drawings.shape[0] != len(labels):
        raise ValueError(f"{len(labels)} labels for {drawings.shape[0]} drawings")
    maps16 = np.asarray(maps, dtype=np.float16)
    mask = np.asarray(mask, dtype=bool)
    stored_layers = {}
    for name, layer in (layers or {}).items():
        layer = np.asarray(layer)
        stored_layers[name] = layer if layer.dtype == np.uint8 else to_uint8(layer)
    height, width = mask.shape
    stacks = [maps16, mask[None], drawings] + [v[None] for v in stored_layers.values()]
    y0, y1, x0, x1 = _bounding_box(*stacks)
    crop = (slice(y0, y1), slice(x0, x1))
    members: list[tuple[str, np.ndarray]] = [
        ("box.npy", np.array([y0, y1, x0, x1, height, width], np.int32)),
        ("maps.npy", maps16[(slice(None),) + crop]),
        ("mask.npy", mask[crop]),
    ]
    members += [(f"drawing/{label}.npy", drawings[i][crop]) for i, label in enumerate(labels)]
    members += [(f"layer/{name}.npy", layer[crop]) for name, layer in stored_layers.items()]
    path = Path(path)
    with atomic_write(path) as handle:
        with zipfile.ZipFile(handle, "w", zipfile.ZIP_DEFLATED, compresslevel=compresslevel) as zf:
            for name, array in members:
                info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                zf.writestr(info, _array_bytes(array), compresslevel=compresslevel)
    return path.stat().st_size


def _uncrop(array: np.ndarray, box: np.ndarray) -> np.ndarray:
    y0, y1, x0, x1, height, width = (int(v) for v in box)
    if (y0, y1, x0, x1) == (0, height, 0, width):
        return array
    out = np.zeros(array.shape[:-2] + (height, width), array.dtype)
    out[..., y0:y1, x0:x1] = array
    return out


def read_frame_file(path: str | os.PathLike, names: Iterable[str] | None = None) -> dict:
    """Read members of a frame file (all when ``names`` is None) as a dict name → full-size array.

    Names are without ``.npy`` (``"maps"``, ``"mask"``, ``"drawing/sc0-rv0-ar0"``).
    """
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as npz:
            keys = [k for k in npz.files if k != "box"] if names is None else list(names)
            box = npz["box"] if "box" in npz.files else None
            got = {key: npz[key] for key in keys}
    except FileNotFoundError:
        raise DatasetError(
            f"{path}: frame file missing; rerun `linestyle-train dataset` on this folder to finish it"
        ) from None
    except KeyError as exc:
        raise DatasetError(f"{path}: no member {exc.args[0]!r} in this frame file") from None
    except (zipfile.BadZipFile, ValueError, OSError) as exc:
        raise DatasetError(
            f"{path}: unreadable frame file ({exc}); delete it and rerun `linestyle-train dataset`"
        ) from None
    if box is not None:
        got = {key: _uncrop(value, box) for key, value in got.items()}
    return got


# -- manifests ------------------------------------------------------------------------------------
def read_manifest(folder: str | os.PathLike) -> dict:
    """Load and check ``folder/manifest.json`` (DatasetError if it is not a linestyle dataset)."""
    folder = Path(folder)
    path = folder / "manifest.json"
    if not folder.is_dir():
        raise DatasetError(
            f"{folder}: no such dataset folder; make one with `linestyle-train dataset`"
        )
    if not path.is_file():
        raise DatasetError(
            f"{folder}: not a dataset (no manifest.json); make one with `linestyle-train dataset`"
        )
    from .jsonio import read_json

    manifest = read_json(path, DatasetError, advice="remake the dataset")
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise DatasetError(f"{path}: not a linestyle dataset manifest")
    version = manifest.get("format_version")
    if version != FORMAT_VERSION:
        raise DatasetError(
            f"{path}: dataset format version {version}, this linestyle reads {FORMAT_VERSION}; "
            "regenerate it with `linestyle-train dataset`"
        )
    return manifest


def config_difference(a: Mapping, b: Mapping) -> str | None:
    """The first key whose value differs between two configs, as ``"key: A ≠ B"`` (None if equal)."""
    for key in sorted(set(a) | set(b)):
        va, vb = a.get(key), b.get(key)
        if json.dumps(va, sort_keys=True) != json.dumps(vb, sort_keys=True):
            return f"{key}: {_short(va)} ≠ {_short(vb)}"
    return None


def _short(value, limit: int = 60) -> str:
    text = json.dumps(value, sort_keys=True)
    return text if len(text) <= limit else text[: limit - 1] + "…"


class FrameMaps(NamedTuple):
    """Geometry maps of one dataset frame: ``data`` (6,H,W) float32 and ``mask`` (H,W) bool."""

    data: np.ndarray
    mask: np.ndarray


class Dataset:
    """A dataset folder (or several shard folders of one dataset) opened for reading.

    Attributes
    ----------
    frames : list of (shot, time) in a stable order (shot order of the config, then time).
    labels : the 68 style labels, :data:`LABELS`.
    manifest : the (merged) manifest dict.
    size : (width, height) in pixels.
    """

    def __init__(self, folders: Sequence[Path], manifests: Sequence[dict]):
        self.folders = list(folders)
        first = manifests[0]
        for folder, manifest in zip(self.folders[1:], manifests[1:]):
            diff = config_difference(first["config"], manifest["config"])
            if diff:
                raise DatasetError(
                    f"{folder}: not a shard of the same dataset as {self.folders[0]} ({diff})"
                )
        entries: dict[tuple[str, float], tuple[Path, dict]] = {}
        for folder, manifest in zip(self.folders, manifests):
            for entry in manifest.get("frames", []):
                key = (str(entry["shot"]), float(entry["time"]))
                entries.setdefault(key, (folder, entry))
        order = {name: i for i, name in enumerate(first.get("shots", {}))}
        keys = sorted(entries, key=lambda k: (order.get(k[0], len(order)), k[0], k[1]))
        self.frames: list[tuple[str, float]] = keys
        self._files = [entries[k][0] / entries[k][1]["file"] for k in keys]
        self._entries = [entries[k][1] for k in keys]
        self.labels: list[str] = list(first.get("labels", LABELS))
        self._label_index = {label: i for i, label in enumerate(self.labels)}
        self.size: tuple[int, int] = tuple(first["config"]["size"])
        self.channels: list[str] = list(first.get("channels", CHANNELS))
        shots: dict = {}
        for manifest in manifests:
            for name, info in manifest.get("shots", {}).items():
                shots.setdefault(name, info)
        merged = dict(first)
        merged["shots"] = shots
        merged["frames"] = self._entries
        merged["shard"] = None if len(manifests) > 1 else first.get("shard")
        self.manifest = merged

    # -- container ------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.frames)

    def __repr__(self) -> str:
        shots = sorted({s for s, _ in self.frames})
        w, h = self.size
        return f"Dataset({len(self)} frames, {len(self.labels)} labels, {w}x{h}, shots={shots})"

    @property
    def shots(self) -> list[str]:
        """Shot names in config order."""
        return list(self.manifest.get("shots", {}))

    def shot_frames(self, shot: str) -> list[int]:
        """Indices of the frames of one shot."""
        return [i for i, (s, _) in enumerate(self.frames) if s == shot]

    def index(self, shot: str, time: float) -> int:
        """Index of frame (shot, time); DatasetError if the dataset lacks it."""
        for i, (s, t) in enumerate(self.frames):
            if s == shot and abs(t - float(time)) < 1e-6:
                return i
        raise DatasetError(f"{self.folders[0]}: no frame {time} of shot {shot!r} in this dataset")

    def path(self, i: int) -> Path:
        """The frame file of frame ``i``."""
        return self._files[i]

    def normalisation(self, shot: str) -> dict:
        """The per-sequence map normalisation (scales, clips) of ``shot`` as stored."""
        return dict(self.manifest["shots"][shot].get("normalisation") or {})

    def label_index(self, label: str) -> int:
        try:
            return self._label_index[label]
        except KeyError:
            parse_label(label)
            raise DatasetError(
                f"{self.folders[0]}: label {label!r} is not in this dataset"
            ) from None

    # -- arrays ---------------------------------------------------------------------------------
    def maps(self, i: int) -> FrameMaps:
        """Geometry maps of frame ``i``: (6,H,W) float32 and the (H,W) bool mask."""
        got = read_frame_file(self._files[i], ["maps", "mask"])
        return FrameMaps(got["maps"].astype(np.float32), got["mask"].astype(bool))

    def drawing(self, i: int, label: str) -> np.ndarray:
        """Drawing ``label`` of frame ``i`` as (H,W) float32, ink = 1.0, paper = 0.0."""
        return self.drawing_uint8(i, label).astype(np.float32) * np.float32(1.0 / 255.0)

    def drawing_uint8(self, i: int, label: str) -> np.ndarray:
        """Drawing ``label`` of frame ``i`` as stored: (H,W) uint8, ink = 255."""
        self.label_index(label)
        return read_frame_file(self._files[i], [f"drawing/{label}"])[f"drawing/{label}"]

    def read(self, i: int, labels: Sequence[str] = (), maps: bool = True) -> dict:
        """Several members of frame ``i`` in one file open: ``{"maps", "mask", label: ink...}``.

        Drawings are float32 ink = 1; maps float32.
        """
        for label in labels:
            self.label_index(label)
        names = (["maps", "mask"] if maps else []) + [f"drawing/{label}" for label in labels]
        got = read_frame_file(self._files[i], names)
        out: dict = {}
        if maps:
            out["maps"] = got["maps"].astype(np.float32)
            out["mask"] = got["mask"].astype(bool)
        for label in labels:
            out[label] = got[f"drawing/{label}"].astype(np.float32) * np.float32(1.0 / 255.0)
        return out

    def drawings(self, i: int) -> np.ndarray:
        """All drawings of frame ``i`` as (n_labels, H, W) float32 in :attr:`labels` order."""
        names = [f"drawing/{label}" for label in self.labels]
        got = read_frame_file(self._files[i], names)
        return np.stack([got[n] for n in names]).astype(np.float32) * np.float32(1.0 / 255.0)

    def layers(self, i: int) -> dict[str, np.ndarray]:
        """The stored NPR layers of frame ``i`` (only when made with ``--keep-layers``)."""
        if not self.manifest["config"].get("keep_layers"):
            raise DatasetError(
                f"{self.folders[0]}: made without --keep-layers; its NPR layers are not stored"
            )
        names = [f"layer/{name}" for name in LAYER_NAMES]
        got = read_frame_file(self._files[i], names)
        return {n.split("/", 1)[1]: got[n].astype(np.float32) / 255.0 for n in names}


def open(folders: str | os.PathLike | Sequence[str | os.PathLike]) -> Dataset:  # noqa: A001
    """Open a dataset folder, or several shard folders of one dataset (``--shard i/n`` outputs).

    Frames present in several folders are read from the first. Raises DatasetError for a folder
    that is not a dataset or shards of different datasets.
    """
    if isinstance(folders, (str, os.PathLike)):
        folders = [folders]
    paths = [Path(f) for f in folders]
    if not paths:
        raise DatasetError("no dataset folder given")
    manifests = [read_manifest(p) for p in paths]
    return Dataset(paths, manifests)
