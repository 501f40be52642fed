"""The studio's journal: every keyframe and every draft on disk as it is made, so no work is lost.

A studio session keeps its keyframes (the artist's drawing, the StyleNet code z0, the refined code
and the embedding report) in memory until *Save to shot* writes the sidecar. The journal mirrors
that state into the output folder after every change, so a Ctrl+C, a crash or a closed terminal
loses nothing; the next ``linestyle studio`` of the same shot with the same output folder starts
from it.

Layout (one folder per shot, so one output folder can serve several shots)::

    <output>/journal/<shot stem>-<8 hex of the shot's resolved path>/
        manifest.json            what the session holds: shot, model, keyframes (codes inline)
        drawing-<sha16>.npy      a keyframe's drawing, float32 (H, W), ink = 1, exactly as embedded
        drafts/draft.NNNN.png    the sheet of a frame that is not a keyframe yet (the page's PNG)

Every file is written with :func:`linestyle.imaging.atomic_write` (temporary name, fsync, rename).
Drawings are named by their content and written before the manifest that refers to them, and the
manifest is renamed into place last, so the folder always holds one complete state: the one before
the change or the one after it. Drawings no manifest refers to are removed after the manifest is
written. Codes are stored as JSON numbers (a float32 widened to a double prints and parses back to
the same bits), drawings as ``.npy`` (lossless: the restored drawing has the same sha256).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import threading
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

__all__ = ["FORMAT", "Journal", "model_id", "shot_key"]

FORMAT = 1
MANIFEST = "manifest.json"


def shot_key(shot_path) -> str:
    """``<stem>-<8 hex>``: the journal folder name of a shot (its resolved path decides)."""
    path = Path(str(shot_path))
    try:
        resolved = str(path.resolve())
    except OSError:
        resolved = str(path.absolute())
    stem = "".join(c if c.isalnum() or c in "-_" else "_" for c in path.name.split(".")[0])
    return f"{stem or 'shot'}-{hashlib.sha256(resolved.encode()).hexdigest()[:8]}"


def model_id(model) -> str:
    """The model's fingerprint (:func:`linestyle.render.model_fingerprint`: a hash of the bundle's
    file checksums): codes are only meaningful for the model that made them."""
    from ..render import model_fingerprint

    return model_fingerprint(model)


def _code_list(code) -> list[float] | None:
    if code is None:
        return None
    return [float(v) for v in np.asarray(code, np.float32).reshape(-1)]


def _code_array(values) -> np.ndarray | None:
    if values is None:
        return None
    return np.asarray(values, np.float64).astype(np.float32)


class Journal:
    """The journal folder of one shot under ``output_dir/journal/``.

    ``write(state, drawings)`` records a state (a dict, see :meth:`StudioSession._journal_state`)
    and the drawings it names; ``load()`` gives the last complete state back (None when there is
    none or it cannot be read — a damaged journal is reported and ignored, never fatal).
    """

    def __init__(self, output_dir: str | os.PathLike, shot_path):
        self.folder = Path(output_dir) / "journal" / shot_key(shot_path)
        self.drafts_folder = self.folder / "drafts"
        self._lock = threading.Lock()
        self.writes = 0  # manifests written by this process (tests and the status line)

    @property
    def manifest_path(self) -> Path:
        return self.folder / MANIFEST

    # -- keyframes --------------------------------------------------------------------------
    def write(self, state: dict, drawings: dict[str, np.ndarray]) -> None:
        """Write ``drawings`` (sha256 → array) that are not on disk yet, then the manifest."""
        from ..imaging import atomic_write

        with self._lock:
            keep = set()
            for digest, drawing in drawings.items():
                name = f"drawing-{digest[:16]}.npy"
                keep.add(name)
                path = self.folder / name
                if path.is_file():
                    continue
                with atomic_write(path) as fh:
                    np.save(fh, np.ascontiguousarray(drawing, np.float32), allow_pickle=False)
            data = json.dumps({"format": FORMAT, **state}, indent=1, default=_jsonable)
            with atomic_write(self.manifest_path) as fh:
                fh.write(data.encode())
            self.writes += 1
            for old in self.folder.glob("drawing-*.npy"):
                if old.name not in keep:
                    try:
                        old.unlink()
                    except OSError as exc:  # pragma: no cover - best effort
                        log.debug("journal: cannot remove %s: %s", old, exc)

    def load(self) -> dict | None:
        """The last state written, with drawings loaded (``keyframes[i]["drawing"]``), or None."""
        path = self.manifest_path
        if not path.is_file():
            return None
        try:
            state = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            log.warning(
                "%s: the studio journal cannot be read (%s); starting without it", path, exc
            )
            return None
        if not isinstance(state, dict) or state.get("format") != FORMAT:
            log.warning("%s: not a studio journal of format %d; ignored", path, FORMAT)
            return None
        for key in state.get("keyframes", []):
            key["code"] = _code_array(key.get("code"))
            key["z0"] = _code_array(key.get("z0"))
            name = key.get("drawing_file")
            key["drawing"] = None
            if name:
                try:
                    key["drawing"] = np.load(self.folder / Path(name).name, allow_pickle=False)
                except (OSError, ValueError) as exc:
                    log.warning("journal drawing %s: %s", name, exc)
        return state

    # -- drafts -----------------------------------------------------------------------------
    @staticmethod
    def _draft_name(t: float) -> str:
        from ..render import frame_filename

        return frame_filename(t, prefix="draft")

    def put_draft(self, t: float, data: bytes) -> None:
        from ..imaging import atomic_write

        with atomic_write(self.drafts_folder / self._draft_name(t)) as fh:
            fh.write(data)

    def draft(self, t: float) -> bytes | None:
        path = self.drafts_folder / self._draft_name(t)
        try:
            return path.read_bytes()
        except FileNotFoundError:
            return None

    def drop_draft(self, t: float) -> bool:
        try:
            (self.drafts_folder / self._draft_name(t)).unlink()
            return True
        except FileNotFoundError:
            return False

    def draft_times(self, times) -> list[float]:
        """The frames among ``times`` that have a draft on disk."""
        if not self.drafts_folder.is_dir():
            return []
        names = {p.name for p in self.drafts_folder.glob("draft.*.png")}
        return [t for t in times if self._draft_name(t) in names]


def encode_key(rec, drawing_file: str | None) -> dict:
    """One keyframe record as it goes into the manifest."""
    return {
        "frame": rec.time,
        "stage": rec.stage,
        "refine": rec.refine,
        "source": rec.source,
        "revision": rec.revision,
        "drawing_hash": rec.drawing_hash,
        "drawing_path": rec.drawing_path,
        "drawing_file": drawing_file,
        "code": _code_list(rec.code),
        "z0": _code_list(rec.z0),
        "report": rec.report,
        "appearance": rec.appearance,
        "unpaired_ink": rec.unpaired_ink,
    }


def _jsonable(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(type(value).__name__)
