"""The sidecar layer: a shot's style keyframes in ``<shot>.linestyle.usda``, never in the shot itself.

The sidecar sublayers the shot by a relative path and holds an ``over`` of the shot's default prim
(else a ``/LineStyle`` scope) with ``LineStyleAPI`` applied and the ``lineStyle:*`` attributes
authored. The artist's own layers are opened read-only and never saved, so they stay byte-identical;
the sidecar can be versioned beside the shot, opened in any DCC (it composes the whole shot) and
read by every process of a render farm, which then uses exactly the same float32 codes.

It copies the shot's stage metadata (time range, time codes / frames per second, up axis, meters
per unit, default prim): a stage only reads those from its root layer, and without them a host
opening the sidecar would see no frame range or rescale the shot's time samples. Every save
refreshes them; a load warns when the shot's range changed since.

>>> from linestyle.usd import load_keyframes, save_keyframes       # doctest: +SKIP
>>> save_keyframes("shot.usdc", keys, model="bundle/")             # doctest: +SKIP
PosixPath('shot.linestyle.usda')
>>> load_keyframes("shot.usdc")                                     # doctest: +SKIP
Keyframes([18, 84], z_dim=64)
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path

from ..errors import KeyframeError, OutputError, StageError, usd_reason
from ..keyframes import Keyframes
from . import schema
from .layers import layer_lock, save_layer

log = logging.getLogger(__name__)

__all__ = [
    "SIDECAR_SUFFIX",
    "LineStyle",
    "find_sidecar",
    "is_sidecar",
    "load_keyframes",
    "load_style",
    "save_keyframes",
    "shot_of",
    "sidecar_lock",
    "sidecar_path",
]

SIDECAR_SUFFIX = ".linestyle.usda"
SIDECAR_MARKER = "linestyleSidecar"  # customLayerData key marking a sidecar layer
STYLE_PRIM = "/LineStyle"  # used when the shot has no default prim
_STAGE_METADATA = (
    "startTimeCode",
    "endTimeCode",
    "timeCodesPerSecond",
    "framesPerSecond",
    "upAxis",
    "metersPerUnit",
    "defaultPrim",
)


@dataclass
class LineStyle:
    """Everything the ``LineStyleAPI`` prim of a shot holds."""

    keyframes: Keyframes
    settings: schema.StyleSettings
    shot: Path  # the shot layer the keyframes belong to
    sidecar: Path | None  # the layer they were read from; None when authored in the shot itself


# -- paths -------------------------------------------------------------------------------------


def _path_of(shot_or_seq) -> Path:
    path = getattr(shot_or_seq, "path", shot_or_seq)
    return Path(os.fspath(path))


def sidecar_path(shot: str | os.PathLike) -> Path:
    """Where the sidecar of ``shot`` lives: ``shot.usdc`` → ``shot.linestyle.usda`` beside it."""
    shot = Path(os.fspath(shot))
    if shot.name.endswith(SIDECAR_SUFFIX):
        return shot
    return shot.with_name(shot.stem + SIDECAR_SUFFIX)


def sidecar_lock(shot_or_sidecar, sidecar: str | os.PathLike | None = None):
    """The advisory lock of a shot's sidecar (:func:`linestyle.usd.layer_lock`): hold it around a
    read-modify-write of the keyframes so the CLI, a studio and concurrent studio requests never
    write one sidecar at once. :func:`save_keyframes` takes it itself (it is re-entrant)."""
    path = _path_of(shot_or_sidecar)
    side = Path(os.fspath(sidecar)) if sidecar is not None else sidecar_path(path)
    return layer_lock(side)


def is_sidecar(path: str | os.PathLike) -> bool:
    """Whether ``path`` is a linestyle sidecar layer (by name, else by its layer marker)."""
    path = Path(os.fspath(path))
    if path.name.endswith(SIDECAR_SUFFIX):
        return True
    if path.suffix not in (".usda", ".usd") or not path.is_file():  # sidecars are text layers
        return False
    layer = _open_layer(path, quiet=True)
    return bool(layer is not None and layer.customLayerData.get(SIDECAR_MARKER))


def find_sidecar(shot: str | os.PathLike) -> Path | None:
    """The sidecar of ``shot`` if it exists (``shot`` itself when it is a sidecar), else None."""
    shot = _path_of(shot)
    if is_sidecar(shot):
        return shot if shot.is_file() else None
    candidate = sidecar_path(shot)
    return candidate if candidate.is_file() else None


def shot_of(sidecar: str | os.PathLike) -> Path | None:
    """The shot a sidecar sublayers (its first sublayer, as an absolute path), or None."""
    layer = _open_layer(Path(os.fspath(sidecar)))
    if layer is None or not layer.subLayerPaths:
        return None
    return Path(layer.ComputeAbsolutePath(layer.subLayerPaths[0]))


def _open_layer(path: Path, quiet: bool = False):
    """Open a layer fresh from disk (reloading a clean cached copy that may be stale)."""
    from .._usd import require_usd

    require_usd("reading or writing a sidecar layer")
    from pxr import Sdf, Tf

    try:
        layer = Sdf.Layer.Find(os.path.abspath(path))
        if layer is not None:
            # A dirty cached copy is a save that failed half-way: the file on disk is the truth.
            layer.Reload(force=layer.dirty)
        if layer is None:
            layer = Sdf.Layer.FindOrOpen(os.path.abspath(path))
    except Tf.ErrorException as exc:
        if quiet:
            return None
        raise KeyframeError(
            f"{path}: not a readable USD layer ({usd_reason(exc)}); restore it from version "
            "control or delete it to start again"
        ) from None
    if layer is None and not quiet:
        raise KeyframeError(f"{path}: not a readable USD layer; restore it or delete it")
    return layer


def _same_file(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.realpath(a) == os.path.realpath(b)


def _shot_and_sidecar(shot, sidecar) -> tuple[Path, Path]:
    """Resolve (shot layer, sidecar path) from a shot, a sidecar or a Sequence of either."""
    path = _path_of(shot)
    if sidecar is None and is_sidecar(path) and path.is_file():
        real_shot = shot_of(path)
        if real_shot is None:
            raise KeyframeError(
                f"{path}: sidecar sublayers no shot; delete it and add keyframes again"
            )
        return real_shot, path
    if sidecar is None:
        return path, sidecar_path(path)
    sidecar = Path(os.fspath(sidecar))
    if sidecar.suffix not in (".usda", ".usd"):
        raise KeyframeError(f"{sidecar}: a sidecar is a text layer; name it *.usda")
    return path, sidecar


# -- metadata ----------------------------------------------------------------------------------


def _copy_stage_metadata(shot_layer, sidecar_layer) -> None:
    src, dst = shot_layer.pseudoRoot, sidecar_layer.pseudoRoot
    for key in _STAGE_METADATA:
        if src.HasInfo(key):
            value = src.GetInfo(key)
            if not dst.HasInfo(key) or dst.GetInfo(key) != value:
                dst.SetInfo(key, value)
        elif dst.HasInfo(key):
            dst.ClearInfo(key)


def _stale_metadata(shot_layer, sidecar_layer) -> list[str]:
    src, dst = shot_layer.pseudoRoot, sidecar_layer.pseudoRoot
    stale = []
    for key in _STAGE_METADATA:
        a = src.GetInfo(key) if src.HasInfo(key) else None
        b = dst.GetInfo(key) if dst.HasInfo(key) else None
        if a != b:
            stale.append(key)
    return stale


# -- reading -----------------------------------------------------------------------------------


def load_style(shot_or_seq, sidecar: str | os.PathLike | None = None) -> LineStyle | None:
    """Keyframes and settings of a shot (or a Sequence, or a sidecar path), or None if it has none.

    Looks in ``sidecar`` if given, else in the shot's sidecar (``<shot>.linestyle.usda``), else in
    the shot's own layers (a pipeline may have merged the keyframes into the shot).
    """
    from .._usd import require_usd

    require_usd("reading or writing a sidecar layer")
    from pxr import Usd

    path = _path_of(shot_or_seq)
    if sidecar is not None:
        sidecar = Path(os.fspath(sidecar))
        if not sidecar.is_file():
            raise KeyframeError(f"{sidecar}: sidecar not found; check --sidecar")
        found = sidecar
    else:
        found = find_sidecar(path)
    if found is None:
        if not path.exists():
            raise StageError(f"{path}: file not found; check the path of the shot")
        target, shot = path, path
    else:
        target = found
        shot = shot_of(found) or path
        if not shot.exists():
            raise KeyframeError(
                f"{found}: the shot it sublayers ({shot}) is missing; move the sidecar next to it"
            )
        stale = _stale_metadata(_open_layer(shot), _open_layer(found))
        if stale:
            log.warning(
                "%s: %s differ(s) from the shot %s; re-save the keyframes to refresh the sidecar",
                found,
                ", ".join(stale),
                shot.name,
            )
    layer = _open_layer(target)
    try:
        stage = Usd.Stage.Open(layer, Usd.Stage.LoadNone)
    except Exception as exc:  # Tf.ErrorException: a broken sublayer chain
        raise KeyframeError(f"{target}: cannot be composed ({usd_reason(exc)})") from None
    prim = schema.find_style_prim(stage)
    if prim is None:
        if found is not None:
            log.warning("%s: no prim with %s; no keyframes", found, schema.API_NAME)
        return None
    source = str(target)
    return LineStyle(
        keyframes=schema.read_keyframes(prim, source),
        settings=schema.read_settings(prim, source),
        shot=shot,
        sidecar=found,
    )


def load_keyframes(shot_or_seq, sidecar: str | os.PathLike | None = None) -> Keyframes | None:
    """The keyframes stored for a shot, a Sequence or a sidecar; None when it has none yet.

    A sidecar whose last keyframe was removed gives an empty :class:`Keyframes` (not None).
    """
    style = load_style(shot_or_seq, sidecar)
    return None if style is None else style.keyframes


# -- writing -----------------------------------------------------------------------------------


def _shot_time_codes(shot_or_seq, shot: Path) -> list[float]:
    seq_path = getattr(shot_or_seq, "path", None)
    codes = getattr(shot_or_seq, "time_codes", None)
    if seq_path is not None and codes:
        return list(codes)
    from ..stage import open_stage

    return list(open_stage(shot).time_codes)


def save_keyframes(
    shot,
    keyframes: Keyframes,
    sidecar: str | os.PathLike | None = None,
    *,
    model: str | os.PathLike | None = None,
    size: tuple[int, int] | None = None,
    stroke_style: str | None = None,
    camera: str | None = None,
    z_dim: int | None = None,
    line_sets=None,
) -> Path:
    """Write ``keyframes`` (all of them, replacing those stored) to the shot's sidecar layer.

    Parameters
    ----------
    shot : the shot file, its sidecar, or a Sequence opened from either.
    keyframes : the complete keyframe set (an empty one leaves a valid sidecar without keyframes).
    sidecar : where to write (default ``<shot>.linestyle.usda`` beside the shot).
    model, size, stroke_style, camera : settings to store; None keeps what is stored, "" clears.
    line_sets : the shot's line sets (:class:`linestyle.linesets.LineSets` or ``{name: [paths]}``)
        to store, replacing the stored ones; None keeps them, ``{}`` removes them. Every keyframe's
        line set must be defined (KeyframeError otherwise).
    z_dim : the model's code length, checked against the codes (KeyframeError if they differ).

    Returns the sidecar path. Keyframes outside the shot, codes of another length than the stored
    ones or ``z_dim``, and a sidecar written by a newer schema version raise KeyframeError; the shot's
    files are only read.
    """
    if not isinstance(keyframes, Keyframes):
        raise KeyframeError(f"expected a Keyframes, got {type(keyframes).__name__}")
    shot_path, side = _shot_and_sidecar(shot, sidecar)
    if not shot_path.is_file():
        raise StageError(f"{shot_path}: file not found; check the path of the shot")
    if side.exists() and _same_file(shot_path, side):
        raise KeyframeError(f"{side}: is the shot itself; give the sidecar another name")
    if z_dim is not None:
        keyframes.check_z_dim(z_dim)
    if len(keyframes):
        codes = _shot_time_codes(shot, shot_path)
        keyframes.check_range(codes[0], codes[-1], str(shot_path))

    with layer_lock(side):
        try:
            _write_sidecar(
                shot, shot_path, side, keyframes, model, size, stroke_style, camera, line_sets
            )
        except BaseException:
            _forget_unsaved(side)
            raise
    log.debug("%s: %d keyframe(s) saved", side, len(keyframes))
    return side


def _forget_unsaved(side: Path) -> None:
    """After a failed save, bring the cached sidecar layer back to what is on disk (or empty it)."""
    from .._usd import require_usd

    require_usd("reading or writing a sidecar layer")
    from pxr import Sdf, Tf

    layer = Sdf.Layer.Find(os.path.abspath(side))
    if layer is None or not layer.dirty:
        return
    try:
        if side.is_file():
            layer.Reload(force=True)
        else:
            layer.Clear()
    except Tf.ErrorException:
        pass


def _write_sidecar(
    shot, shot_path, side, keyframes, model, size, stroke_style, camera, line_sets=None
) -> None:
    """The read-modify-write of :func:`save_keyframes`, under the sidecar's lock."""
    from .._usd import require_usd

    require_usd("reading or writing a sidecar layer")
    from pxr import Sdf, Usd

    shot_layer = _open_layer(shot_path)
    shot_ref = os.path.relpath(os.path.abspath(shot_path), os.path.abspath(side.parent))
    shot_ref = shot_ref.replace(os.sep, "/")
    shot_ref = shot_ref if shot_ref.startswith("../") else "./" + shot_ref
    if side.exists():
        layer = _open_layer(side)
        subs = [layer.ComputeAbsolutePath(p) for p in layer.subLayerPaths]
        if not any(_same_file(s, shot_path) for s in subs):
            raise KeyframeError(
                f"{side}: does not sublayer {shot_path}; it belongs to another shot — pass "
                "--sidecar with a new file"
            )
    else:
        if not side.parent.is_dir():
            raise OutputError(f"{side.parent}: folder does not exist; create it or pick another")
        layer = Sdf.Layer.Find(os.path.abspath(side))
        if layer is not None:  # a cached layer whose file was deleted
            layer.Clear()
        else:
            layer = Sdf.Layer.New(Sdf.FileFormat.FindByExtension("usda"), os.path.abspath(side))
        layer.subLayerPaths.append(shot_ref)
        layer.comment = (
            f"linestyle style keyframes for {shot_ref}. Written by `linestyle keyframes`; "
            "the shot itself is never modified."
        )
    data = dict(layer.customLayerData)
    if not data.get(SIDECAR_MARKER):
        data[SIDECAR_MARKER] = True
        layer.customLayerData = data
    _copy_stage_metadata(shot_layer, layer)

    stage = Usd.Stage.Open(layer, Usd.Stage.LoadNone)
    stage.SetEditTarget(Usd.EditTarget(layer))
    prim = schema.find_style_prim(stage)
    if prim is not None:
        stored = schema.read_keyframes(prim, str(side))  # refuses a newer schema version
        if stored.z_dim is not None and keyframes.z_dim is not None and len(keyframes):
            if stored.z_dim != keyframes.z_dim and model is None:
                raise KeyframeError(
                    f"{side}: stored codes have {stored.z_dim} values (z_dim) but the new ones "
                    f"have {keyframes.z_dim}; embed with the sidecar's model or pass its new model"
                )
    else:
        default = stage.GetDefaultPrim()
        prim = (
            stage.OverridePrim(default.GetPath())
            if default
            else stage.DefinePrim(STYLE_PRIM, "Scope")
        )
    if camera:
        from pxr import UsdGeom

        cam = stage.GetPrimAtPath(camera) if Sdf.Path.IsValidPathString(camera) else None
        if not cam or not cam.IsA(UsdGeom.Camera):
            raise KeyframeError(
                f"{shot_path}: {camera} is not a camera prim; list the cameras with `linestyle info`"
            )
    if line_sets is not None:
        defined = set(line_sets.names if hasattr(line_sets, "names") else line_sets)
    elif schema.has_api(prim):
        defined = set(schema.read_settings(prim, str(side)).line_sets or {})
    else:
        defined = set()
    for key in keyframes:
        if key.line_set and key.line_set not in defined:
            t = int(key.time) if float(key.time).is_integer() else key.time
            raise KeyframeError(
                f"{side}: keyframe at frame {t} belongs to line set {key.line_set!r}, which is not "
                f"defined; define it first (`linestyle keyframes line-set {shot_path.name} "
                f"{key.line_set} /Root/Prim`)"
            )
    layer_dir = Path(layer.realPath).parent
    schema.write_keyframes(prim, keyframes, layer_dir)
    schema.write_settings(prim, layer_dir, model, size, stroke_style, camera, line_sets)
    save_layer(layer)
