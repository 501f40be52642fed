"""Make the synthetic training set: per frame the geometry maps, 64 NPR drawings and 4 Canny maps.

Supp. §3.1 of the first paper: every frame drawn with one of four levels of suggestive contours,
ridges and valleys, and apparent ridges (always with contours) — 4 × 4 × 4 = 64 — plus four Canny
edge maps of the shaded image. The NPR drawings are composed from the 13 per-family layers of the
frame (max of the layers, :func:`linestyle.dataset.compose_all`), never re-extracted, so a label
means the same thresholds on every frame.

The run is resumable and shardable:

* each frame file is written atomically (temporary name, fsync, rename) by a worker and only then
  recorded in ``manifest.json`` by the main process (the manifest itself is rewritten atomically);
  a killed run leaves finished frames, possibly one unrecorded file that the next run rewrites, and
  never a half-written or duplicated frame;
* ``shard=(i, n)`` makes every n-th frame starting at i (0-based) of the full frame list; shards
  are merged by :func:`merge` or read together by :func:`linestyle.dataset.open`;
* an output folder holding another dataset (different config) is refused, never mixed.

>>> plan = plan_dataset(["shot.usdc"], size=(256, 256))       # doctest: +SKIP
>>> generate(plan, "data/", workers=2)                         # doctest: +SKIP
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import importlib
import json
import logging
import math
import multiprocessing
import os
import re
import shutil
import subprocess
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from linestyle.dataset import (
    CHANNELS,
    FORMAT,
    FORMAT_VERSION,
    LABELS,
    LAYER_NAMES,
    compose_all,
    config_difference,
    frame_filename,
    read_manifest,
    write_frame_file,
)
from linestyle.errors import DatasetError, OutputError, StageError
from linestyle.imaging import atomic_write, to_uint8

from .canny import CANNY_LEVELS, canny_drawings, shaded_image

log = logging.getLogger(__name__)

__all__ = [
    "SOURCES",
    "NPRSource",
    "Plan",
    "generate",
    "make_frame",
    "merge",
    "parse_shard",
    "plan_dataset",
]

# Frame sources: "module:attribute" of a factory ``(seq, size, renderer, info=None) -> source`` with
# ``source.sequence_info() -> dict`` (JSON-able per-sequence constants: map normalisation, NPR
# levels; measured by the main process once, then passed back as ``info`` to every worker),
# ``source.frame(t) -> (maps (6,H,W), mask (H,W), layers {13 names: (H,W)})`` and ``close()``.
SOURCES = {
    "npr": "linestyle_training.data.make:NPRSource",
    "synthetic": "linestyle_training.data.synthetic:SyntheticSource",
}
MANIFEST_INTERVAL_S = 1.0


class NPRSource:
    """The real frame source: :class:`linestyle.maps.MapMaker` maps + :func:`linestyle.npr.layers`.

    ``info`` (what :meth:`sequence_info` returned, as stored in the manifest) is passed back so every
    worker and every shard uses the very same normalisation and NPR levels.
    """

    def __init__(
        self, seq, size: tuple[int, int], renderer: str = "auto", info: dict | None = None
    ):
        from linestyle.maps import MapMaker

        self.seq = seq
        self.size = tuple(size)
        self.renderer = renderer
        info = info or {}
        self.maker = MapMaker(
            seq, self.size, renderer=renderer, normalisation=info.get("normalisation")
        )
        if info.get("npr_thresholds"):
            _set_npr_levels(seq, info["npr_thresholds"])

    def sequence_info(self) -> dict:
        from linestyle.npr import levels

        return {
            "normalisation": self.maker.normalisation.to_dict(),
            "npr_thresholds": _jsonable(dataclasses.asdict(levels.for_sequence(self.seq))),
        }

    def frame(self, t: float):
        from linestyle import npr

        maps = self.maker.maps(t)
        # One visibility buffer per frame, shared by the maps and the lines.
        layers = npr.layers(self.seq, t, self.size, renderer=self.renderer, buffer=maps.visibility)
        return maps.data, maps.mask, layers

    def close(self) -> None:
        self.maker.close()


def _set_npr_levels(seq, stored: dict) -> None:
    """Put stored NPR levels where :func:`linestyle.npr.levels.for_sequence` finds them.

    Generic over :class:`linestyle.npr.levels.Levels`' fields (the manifest holds its
    ``dataclasses.asdict``), so a field added there round-trips without a change here.
    """
    from linestyle.npr import levels

    names = {f.name for f in dataclasses.fields(levels.Levels)}
    values = {k: v for k, v in stored.items() if k in names}
    if "table" in values:
        values["table"] = {
            family: tuple(tuple(row) if isinstance(row, list) else row for row in entry)
            for family, entry in values["table"].items()
        }
    try:
        seq.cache[levels.CACHE_KEY] = levels.Levels(**values)
    except TypeError as exc:
        raise DatasetError(
            f"{seq.path}: the NPR levels recorded in this dataset do not fit this linestyle ({exc}); "
            "make the dataset in a new folder"
        ) from None


def _jsonable(value):
    """Numpy scalars/arrays and tuples → plain JSON types (for the manifest)."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value


def load_source(name: str) -> Callable:
    """The factory of a named source (``npr``, ``synthetic``) or of ``module:attribute``."""
    spec = SOURCES.get(name, name)
    if ":" not in spec:
        raise DatasetError(
            f"unknown frame source {name!r}; use one of {', '.join(SOURCES)} or module:attribute"
        )
    module, attr = spec.split(":", 1)
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise DatasetError(f"frame source {name!r} cannot be loaded ({exc})") from None


# -- planning -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Shot:
    name: str
    path: str
    sha256: str
    time_codes: tuple[float, ...]


@dataclass
class Plan:
    """What a dataset run makes: the config (its identity), the shots and the full frame list."""

    config: dict
    shots: list[Shot]
    frames: list[tuple[str, float]] = field(default_factory=list)

    def shot(self, name: str) -> Shot:
        return next(s for s in self.shots if s.name == name)


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _shot_names(paths: Sequence[Path]) -> list[str]:
    names: list[str] = []
    for path in paths:
        base = re.sub(r"[^A-Za-z0-9_.-]+", "_", path.stem) or "shot"
        name, n = base, 2
        while name in names:
            name, n = f"{base}-{n}", n + 1
        names.append(name)
    return names


def plan_dataset(
    stages: Sequence[str | os.PathLike],
    size: tuple[int, int] = (256, 256),
    frames: str | None = None,
    camera: str | None = None,
    renderer: str = "auto",
    subdivide: int = 0,
    keep_layers: bool = False,
    source: str = "npr",
    compresslevel: int = 1,
    prim: str | None = None,
    step: int = 1,
) -> Plan:
    """Open every stage (StageError for a missing file or a stage without mesh), select its frames
    and fix the dataset's config.

    Parameters
    ----------
    stages : USD shots; each becomes a shot named after its file stem.
    size : (width, height) pixels.
    frames : ``"A:B"`` inclusive time-code range applied to every shot (default: all frames).
    step : every ``step``-th frame of that range (long shots: neighbouring frames are alike).
    camera, prim, subdivide, renderer : as for :func:`linestyle.open_stage` / ``geometry_maps``.
    keep_layers : also store the 13 NPR layers of every frame.
    source : frame source, ``npr`` (real) or ``synthetic`` (tests) or ``module:attribute``.
    compresslevel : deflate level of the frame files (1 is fast and within ~1.5× of 9 here).
    """
    import linestyle as ls

    if not stages:
        raise DatasetError("no stage given; pass one or more USD shots")
    load_source(source)
    paths = [Path(s) for s in stages]
    for path in paths:
        if not path.is_file():
            raise StageError(f"{path}: stage not found; pass the path of a .usd/.usda/.usdc file")
    names = _shot_names(paths)
    shots: list[Shot] = []
    for name, path in zip(names, paths):
        seq = ls.open_stage(path, camera=camera, prim=prim, subdivide=subdivide)
        codes = seq.select(frames, step=step)
        shots.append(Shot(name, str(path.resolve()), _sha256(path), tuple(float(t) for t in codes)))
    width, height = (int(v) for v in size)
    config = {
        "size": [width, height],
        "shots": [{"name": s.name, "sha256": s.sha256, "file": Path(s.path).name} for s in shots],
        "frames": frames,
        "step": int(step),
        "camera": camera,
        "prim": prim,
        "renderer": renderer,
        "subdivide": int(subdivide),
        "source": source,
        "keep_layers": bool(keep_layers),
        "canny_levels": [list(level) for level in CANNY_LEVELS],
        "storage": {
            "drawings": "uint8 ink=255",
            "maps": "float16",
            "compresslevel": int(compresslevel),
        },
    }
    all_frames = [(s.name, t) for s in shots for t in s.time_codes]
    return Plan(config=config, shots=shots, frames=all_frames)


def parse_shard(text: str | tuple[int, int] | None) -> tuple[int, int] | None:
    """``"i/n"`` (0-based, i < n) → (i, n); DatasetError for anything else."""
    if text is None or isinstance(text, tuple):
        return text
    m = re.fullmatch(r"\s*(\d+)\s*/\s*(\d+)\s*", str(text))
    if not m:
        raise DatasetError(f"shard {text!r} is not i/n (e.g. 0/4: the first of 4 parts, 0-based)")
    i, n = int(m.group(1)), int(m.group(2))
    if n < 1 or not 0 <= i < n:
        raise DatasetError(f"shard {text!r}: i must be 0..n-1 with n >= 1 (e.g. 0/4 .. 3/4)")
    return i, n


def shard_frames(frames: Sequence[tuple[str, float]], shard: tuple[int, int] | None) -> list:
    """The frames of shard (i, n): every n-th frame of the full list starting at i."""
    if shard is None:
        return list(frames)
    i, n = shard
    return list(frames[i::n])


# -- one frame ------------------------------------------------------------------------------------
def make_frame(maps: np.ndarray, mask: np.ndarray, layers: dict) -> np.ndarray:
    """The 68 drawings of one frame as (68, H, W) uint8 (ink = 255) in :data:`LABELS` order.

    The layers are quantised first: rounding is monotone, so the max of quantised layers equals the
    quantised max of the float layers, and composing in uint8 moves 4× fewer bytes.
    """
    quantised = {name: to_uint8(layers[name]) for name in LAYER_NAMES}
    shape = quantised["contours"].shape
    out = np.empty((len(LABELS),) + shape, np.uint8)
    out[:64] = compose_all(quantised)
    out[64:] = to_uint8(canny_drawings(shaded_image(maps, mask)))
    return out


# Worker state (one per process; spawned workers rebuild it from the payload).
_STATE: dict = {}


def _worker_init(payload: dict) -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    _STATE.clear()
    _STATE.update(payload)
    _STATE["sources"] = {}


def _source_for(shot: str):
    sources = _STATE["sources"]
    if shot not in sources:
        import linestyle as ls

        config = _STATE["config"]
        seq = ls.open_stage(
            _STATE["paths"][shot],
            camera=config["camera"],
            prim=config.get("prim"),
            subdivide=config["subdivide"],
        )
        factory = load_source(config["source"])
        sources[shot] = factory(
            seq, tuple(config["size"]), config["renderer"], info=_STATE["info"].get(shot)
        )
    return sources[shot]


def _work(task: tuple[str, float]) -> dict:
    shot, t = task
    config = _STATE["config"]
    start = time.perf_counter()
    source = _source_for(shot)
    maps, mask, layers = source.frame(t)
    drawings = make_frame(maps, mask, layers)
    rel = frame_filename(shot, t)
    path = Path(_STATE["out"]) / rel
    try:
        nbytes = write_frame_file(
            path,
            maps,
            mask,
            drawings,
            LABELS,
            layers={n: layers[n] for n in LAYER_NAMES} if config["keep_layers"] else None,
            compresslevel=config["storage"]["compresslevel"],
        )
    except OSError as exc:
        raise OutputError(
            f"{path}: cannot write the frame ({exc.strerror or exc}); free space or fix "
            "permissions, then rerun the same command to resume"
        ) from None
    entry = {
        "shot": shot,
        "time": float(t),
        "file": rel,
        "bytes": int(nbytes),
        "seconds": round(time.perf_counter() - start, 4),
    }
    return {"entry": entry}


# -- manifests ------------------------------------------------------------------------------------
def code_version() -> dict:
    """linestyle's version and, when run from a git checkout, the commit (and whether it is dirty)."""
    import linestyle

    version = {"linestyle": linestyle.__version__, "git": None}
    root = Path(__file__).resolve().parents[3]
    if (root / ".git").exists():
        with contextlib.suppress(OSError, subprocess.SubprocessError):
            sha = subprocess.run(
                ["git", "-C", str(root), "rev-parse", "HEAD"],
                capture_output=True,
                text=True,
                timeout=5,
            ).stdout.strip()
            version["git"] = sha or None
    return version


def _write_manifest(out: Path, manifest: dict) -> None:
    manifest = dict(manifest)
    frames = sorted(
        manifest["frames"].values(), key=lambda e: manifest["_order"][e["shot"], e["time"]]
    )
    manifest.pop("_order")
    manifest["frames"] = frames
    if frames:
        manifest["bytes_per_frame"] = int(np.mean([e["bytes"] for e in frames]))
        manifest["seconds_per_frame"] = float(np.median([e["seconds"] for e in frames]))
    manifest["complete"] = len(frames) == manifest["expected_frames"]
    with atomic_write(out / "manifest.json", "w") as handle:
        json.dump(manifest, handle, indent=1)
        handle.write("\n")


def _claim(out: Path, plan: Plan, shard: tuple[int, int] | None) -> dict:
    """Check ``out`` is new, empty or holds this dataset (same config and shard); return the
    recorded frames {(shot, time): entry} whose files exist."""
    shard_info = None if shard is None else {"index": shard[0], "count": shard[1]}
    if (out / "manifest.json").is_file():
        old = read_manifest(out)
        diff = config_difference(old.get("config", {}), plan.config)
        if diff:
            raise DatasetError(
                f"{out}: holds a different dataset ({diff}); choose another -o or rerun with the "
                "options it was made with"
            )
        if old.get("shard") != shard_info:
            raise DatasetError(
                f"{out}: holds shard {_shard_text(old.get('shard'))}, not {_shard_text(shard_info)}; "
                "give each shard its own folder"
            )
        done = {}
        for entry in old.get("frames", []):
            if (out / entry["file"]).is_file():
                done[entry["shot"], float(entry["time"])] = entry
        return done
    if out.exists():
        if not out.is_dir():
            raise DatasetError(f"{out}: exists and is not a folder; choose another -o")
        if any(p.name != ".lock" for p in out.iterdir()):
            raise DatasetError(
                f"{out}: folder is not empty and holds no dataset; choose an empty or new folder"
            )
    return {}


def _shard_text(info) -> str:
    return "none (a full run)" if not info else f"{info['index']}/{info['count']}"


def _remove_temporaries(out: Path) -> None:
    frames = out / "frames"
    if frames.is_dir():
        for tmp in frames.rglob(".*.tmp"):
            with contextlib.suppress(OSError):
                tmp.unlink()


@contextlib.contextmanager
def _lock(out: Path):
    """An exclusive lock on the output folder (a second concurrent run is refused)."""
    try:
        import fcntl
    except ImportError:  # Windows: no advisory locks; one run per folder is on the user
        out.mkdir(parents=True, exist_ok=True)
        yield
        return
    try:
        out.mkdir(parents=True, exist_ok=True)
        handle = open(out / ".lock", "w")
    except OSError as exc:
        raise OutputError(f"{out}: cannot write here ({exc.strerror}); choose another -o") from None
    try:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise DatasetError(
                f"{out}: another `linestyle-train dataset` is writing here; wait for it or choose "
                "another -o"
            ) from None
        yield
    finally:
        handle.close()


# -- the run --------------------------------------------------------------------------------------
def generate(
    plan: Plan,
    out: str | os.PathLike,
    workers: int = 1,
    shard: tuple[int, int] | str | None = None,
    progress: Callable[[int], None] | None = None,
    on_start: Callable[[int, int], None] | None = None,
) -> dict:
    """Make (or finish) the dataset of ``plan`` in ``out``; return the final manifest.

    ``workers`` > 1 uses that many spawned processes over frames. ``progress(n)`` is called with
    the number of frames just finished; ``on_start(todo, total)`` once before the first frame.
    """
    out = Path(out)
    shard = parse_shard(shard)
    if workers < 1:
        raise DatasetError(f"--workers {workers}: give 1 or more")
    # Claim the folder before taking the lock (the lock file would make a new folder non-empty).
    done = _claim(out, plan, shard)
    with _lock(out):
        _remove_temporaries(out)
        mine = shard_frames(plan.frames, shard)
        order = {key: i for i, key in enumerate(plan.frames)}
        old_shots: dict = {}
        version = code_version()
        resumed: list = []
        if (out / "manifest.json").is_file():
            old = read_manifest(out)
            old_shots = old.get("shots", {})
            resumed = list(old.get("resumed_with", []))
            if old.get("code_version") and old["code_version"] != version:
                log.warning(
                    "%s: started with linestyle %s (git %s), resumed with %s (git %s); frames of "
                    "both are mixed if the line extraction changed in between",
                    out,
                    old["code_version"].get("linestyle"),
                    old["code_version"].get("git"),
                    version["linestyle"],
                    version["git"],
                )
                resumed.append(version)
                version = old["code_version"]
        manifest = {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "config": plan.config,
            "code_version": version,
            "resumed_with": resumed,
            "labels": list(LABELS),
            "layers": list(LAYER_NAMES),
            "channels": list(CHANNELS),
            "shard": None if shard is None else {"index": shard[0], "count": shard[1]},
            "shots": {
                s.name: {
                    "stage": s.path,
                    "time_codes": list(s.time_codes),
                    **{
                        k: v
                        for k, v in old_shots.get(s.name, {}).items()
                        if k in old_shots[s.name].get("sequence_keys", ()) or k == "sequence_keys"
                    },
                }
                for s in plan.shots
            },
            "expected_frames": len(mine),
            "frames": {k: v for k, v in done.items() if k in order},
            "_order": order,
        }
        todo = [key for key in mine if key not in done]
        if on_start is not None:
            on_start(len(todo), len(mine))
        _write_manifest(out, manifest)
        payload = {
            "config": plan.config,
            "out": str(out),
            "paths": {s.name: s.path for s in plan.shots},
            "info": {},
        }
        last_write = time.monotonic()

        def record(entry: dict) -> None:
            nonlocal last_write
            manifest["frames"][entry["shot"], entry["time"]] = entry
            if progress is not None:
                progress(1)
            if time.monotonic() - last_write >= MANIFEST_INTERVAL_S:
                _write_manifest(out, manifest)
                last_write = time.monotonic()

        _worker_init(payload)
        try:
            # Per-sequence constants (normalisation, NPR levels), measured once here and passed to
            # every worker; a resumed run reuses the recorded ones.
            for shot in dict.fromkeys(name for name, _ in todo):
                info = manifest["shots"][shot]
                if "sequence_keys" in info:
                    payload["info"][shot] = {k: info[k] for k in info["sequence_keys"]}
                    continue
                source = _source_for(shot)
                measured = _jsonable(source.sequence_info())
                payload["info"][shot] = measured
                info.update(measured)
                info["sequence_keys"] = list(measured)
                _write_manifest(out, manifest)
            if workers == 1 or len(todo) <= 1:
                for task in todo:
                    record(_work(task)["entry"])
            else:
                _close_sources()
                ctx = multiprocessing.get_context("spawn")
                with ctx.Pool(
                    min(workers, len(todo)), initializer=_worker_init, initargs=(payload,)
                ) as pool:
                    # chunksize 1: a kill loses at most one frame per worker.
                    for result in pool.imap_unordered(_work, todo, chunksize=1):
                        record(result["entry"])
        finally:
            _close_sources()
            _write_manifest(out, manifest)
    return read_manifest(out)


def _close_sources() -> None:
    for source in _STATE.get("sources", {}).values():
        with contextlib.suppress(Exception):
            source.close()
    _STATE.get("sources", {}).clear()


# -- looking at it --------------------------------------------------------------------------------
PREVIEW_LABELS = (
    "sc0-rv0-ar0",
    "sc3-rv0-ar0",
    "sc0-rv3-ar0",
    "sc0-rv0-ar3",
    "sc3-rv3-ar3",
    "canny0",
    "canny3",
)


def preview(
    folder: str | os.PathLike | Sequence, path: str | os.PathLike, per_shot: int = 1
) -> Path:
    """A contact sheet PNG: per shot, the middle frame's shading and a few labelled drawings."""
    from linestyle.dataset import open as open_dataset
    from linestyle.imaging import write_png

    data = open_dataset(folder)
    rows = []
    for shot in data.shots:
        ids = data.shot_frames(shot)
        for j in range(per_shot):
            if not ids:
                break
            i = ids[min(len(ids) - 1, (j + 1) * len(ids) // (per_shot + 1))]
            maps, mask = data.maps(i)
            tiles = [np.where(mask, 0.2 + 0.8 * np.clip(maps[0], 0, 1), 1.0)]
            tiles += [1.0 - data.drawing(i, label) for label in PREVIEW_LABELS]
            tiles = [np.pad(t, 2, constant_values=0.6) for t in tiles]
            rows.append(np.concatenate(tiles, axis=1))
    if not rows:
        raise DatasetError(f"{data.folders[0]}: no frame to preview yet")
    return write_png(path, to_uint8(np.concatenate(rows, axis=0)))


# -- merging shards -------------------------------------------------------------------------------
def merge(folders: Sequence[str | os.PathLike], out: str | os.PathLike) -> dict:
    """Merge shard folders of one dataset into ``out`` (new, empty, or a part of the same dataset).

    Frame files are hard-linked when possible, else copied atomically. Returns the merged manifest;
    ``complete`` says whether every frame of the full dataset is there.
    """
    out = Path(out)
    if not folders:
        raise DatasetError("no shard folder given; pass the folders written with --shard i/n")
    sources = [Path(f) for f in folders]
    manifests = [read_manifest(f) for f in sources]
    config = manifests[0]["config"]
    for folder, manifest in zip(sources[1:], manifests[1:]):
        diff = config_difference(config, manifest["config"])
        if diff:
            raise DatasetError(
                f"{folder}: not a shard of the same dataset as {sources[0]} ({diff})"
            )
    existing: dict = {}
    if (out / "manifest.json").is_file():
        old = read_manifest(out)
        diff = config_difference(old["config"], config)
        if diff:
            raise DatasetError(f"{out}: holds a different dataset ({diff}); choose another -o")
        existing = {(e["shot"], float(e["time"])): e for e in old["frames"]}
    elif out.exists() and any(p.name != ".lock" for p in out.iterdir()):
        raise DatasetError(f"{out}: folder is not empty and holds no dataset; choose another -o")
    shots: dict = {}
    for manifest in manifests:
        for name, info in manifest["shots"].items():
            have = shots.setdefault(name, dict(info))
            for key in info.get("sequence_keys", ()):
                if key in have and not _close_enough(have[key], info[key]):
                    raise DatasetError(
                        f"shot {name}: shards disagree on {key} (made with different renderers or "
                        "linestyle versions?); regenerate them alike"
                    )
                have.setdefault(key, info[key])
            if "sequence_keys" in info:
                have.setdefault("sequence_keys", info["sequence_keys"])
    order_list = [(name, float(t)) for name, info in shots.items() for t in info["time_codes"]]
    order = {key: i for i, key in enumerate(order_list)}
    frames = dict(existing)
    with _lock(out):
        for folder, manifest in zip(sources, manifests):
            for entry in manifest["frames"]:
                key = (entry["shot"], float(entry["time"]))
                if key in frames:
                    continue
                src, dst = folder / entry["file"], out / entry["file"]
                if not src.is_file():
                    raise DatasetError(f"{src}: recorded frame file missing; rerun that shard")
                _link_or_copy(src, dst)
                frames[key] = entry
        manifest = dict(manifests[0])
        manifest.update(
            {
                "shard": None,
                "shots": shots,
                "expected_frames": len(order_list),
                "frames": frames,
                "_order": order,
                "merged_from": [str(f) for f in sources],
            }
        )
        _write_manifest(out, manifest)
    return read_manifest(out)


def _close_enough(a, b, rtol: float = 1e-3) -> bool:
    """JSON values equal, numbers to a relative tolerance (shards may use different backends)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_close_enough(a[k], b[k], rtol) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_close_enough(x, y, rtol) for x, y in zip(a, b))
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return math.isclose(a, b, rel_tol=rtol, abs_tol=1e-12)
    return a == b


def _link_or_copy(src: Path, dst: Path) -> None:
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_name(f".{dst.name}.merge.tmp")
    with contextlib.suppress(FileNotFoundError):
        tmp.unlink()
    try:
        os.link(src, tmp)
    except OSError:
        shutil.copyfile(src, tmp)
    os.replace(tmp, dst)
