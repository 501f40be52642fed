"""The ``lineStyle:*`` attributes of the codeless ``LineStyleAPI`` schema, read and written directly.

The schema (``usd_plugin/schema.usda``) is registered when ``linestyle`` is imported before pxr builds
its schema registry. A DCC that initialised its own pxr first cannot register it any more (``ApplyAPI``
then fails with "Cannot find a valid schema"), so nothing here relies on the plugin: the API name is
added with ``prim.AddAppliedSchema`` (plain ``apiSchemas`` metadata), the attributes are created with
their schema types and variability, and unauthored values fall back to :data:`FALLBACKS`, which equal
the schema's fallbacks (a test holds them equal). The files written are the same with or without
the plugin.
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import KeyframeError
from ..jsonio import parse_json
from ..keyframes import Keyframes

log = logging.getLogger(__name__)

__all__ = [
    "API_NAME",
    "FALLBACKS",
    "SCHEMA_VERSION",
    "StyleSettings",
    "apply_api",
    "find_style_prim",
    "has_api",
    "plugin_registered",
    "read_keyframes",
    "read_settings",
    "write_keyframes",
    "write_settings",
]

API_NAME = "LineStyleAPI"
SCHEMA_VERSION = 2  # bump when the meaning or layout of the lineStyle:* attributes changes
# Version history (readers accept every version up to SCHEMA_VERSION; writers author the newest):
#   1  keyframes (times, codes, drawings, hashes, reports) and settings
#   2  + lineStyle:keyframes:modelFingerprints (issue 22); the optional appearances (#24) and line
#      sets (#28) attributes. A version-1 layer loads unchanged (see _migrate_v1_fingerprints) and is saved as 2.

SCHEMA_VERSION_ATTR = "lineStyle:schemaVersion"
MODEL_ATTR = "lineStyle:model"
CAMERA_REL = "lineStyle:camera"
RESOLUTION_ATTR = "lineStyle:resolution"
STROKE_STYLE_ATTR = "lineStyle:strokeStyle"
INTERPOLATION_ATTR = "lineStyle:interpolation"
EXTRAPOLATION_ATTR = "lineStyle:extrapolation"
CODE_DIM_ATTR = "lineStyle:keyframes:codeDim"
TIMES_ATTR = "lineStyle:keyframes:times"
CODES_ATTR = "lineStyle:keyframes:codes"
DRAWINGS_ATTR = "lineStyle:keyframes:drawings"
HASHES_ATTR = "lineStyle:keyframes:drawingHashes"
REPORTS_ATTR = "lineStyle:keyframes:reports"
APPEARANCES_ATTR = "lineStyle:keyframes:appearances"
KEY_LINE_SETS_ATTR = "lineStyle:keyframes:lineSets"  # per keyframe: its line set ("" = default)
LINE_SETS_ATTR = "lineStyle:lineSets"  # JSON {name: [prim or collection paths]}
FINGERPRINTS_ATTR = "lineStyle:keyframes:modelFingerprints"  # per keyframe: model fingerprint

#: fingerprint (:func:`linestyle.render.model_fingerprint`) of the default model shipped while the
#: schema was at version 1 (the 7619-step lite model). Version-1 keyframes without a lineStyle:model
#: setting were embedded with it, which is what lets them be re-embedded when the default changes.
LEGACY_DEFAULT_FINGERPRINT = "9c661bbef53f7d06489b47897023eb5c76f6cea4b87dd7834ea38d6bb52f4cd8"

# Fallback values, identical to usd_plugin/schema.usda (used when the plugin is not registered).
FALLBACKS = {
    SCHEMA_VERSION_ATTR: 2,
    MODEL_ATTR: None,  # no fallback: the bundled default model
    RESOLUTION_ATTR: (256, 256),
    STROKE_STYLE_ATTR: "",
    INTERPOLATION_ATTR: "linear",
    EXTRAPOLATION_ATTR: "hold",
    CODE_DIM_ATTR: 0,
    TIMES_ATTR: (),
    CODES_ATTR: (),
    DRAWINGS_ATTR: (),
    HASHES_ATTR: (),
    REPORTS_ATTR: (),
    FINGERPRINTS_ATTR: (),
    APPEARANCES_ATTR: (),
    KEY_LINE_SETS_ATTR: (),
    LINE_SETS_ATTR: "",
}


def _type_names():
    from pxr import Sdf

    t = Sdf.ValueTypeNames
    return {
        SCHEMA_VERSION_ATTR: t.Int,
        MODEL_ATTR: t.Asset,
        RESOLUTION_ATTR: t.Int2,
        STROKE_STYLE_ATTR: t.String,
        INTERPOLATION_ATTR: t.Token,
        EXTRAPOLATION_ATTR: t.Token,
        CODE_DIM_ATTR: t.Int,
        TIMES_ATTR: t.DoubleArray,
        CODES_ATTR: t.FloatArray,
        DRAWINGS_ATTR: t.AssetArray,
        HASHES_ATTR: t.StringArray,
        REPORTS_ATTR: t.StringArray,
        FINGERPRINTS_ATTR: t.StringArray,
        APPEARANCES_ATTR: t.StringArray,
        KEY_LINE_SETS_ATTR: t.StringArray,
        LINE_SETS_ATTR: t.String,
    }


@dataclass
class StyleSettings:
    """The non-keyframe settings of a ``LineStyleAPI`` prim (None: not authored)."""

    model: str | None = None  # model bundle path (absolute once read from a layer)
    camera: str | None = None  # camera prim path
    size: tuple[int, int] | None = None  # (width, height)
    stroke_style: str | None = None
    line_sets: dict | None = None  # {name: [paths]} (lineStyle:lineSets), None: no sets
    schema_version: int = SCHEMA_VERSION
    prim: str | None = None  # path of the prim holding the schema
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {
            "model": self.model,
            "camera": self.camera,
            "size": list(self.size) if self.size else None,
            "stroke_style": self.stroke_style,
            "line_sets": self.line_sets,
            "schema_version": self.schema_version,
            "prim": self.prim,
        }


def plugin_registered() -> bool:
    """Whether pxr's schema registry knows ``LineStyleAPI`` in this process."""
    from pxr import Usd

    return Usd.SchemaRegistry().FindAppliedAPIPrimDefinition(API_NAME) is not None


def has_api(prim) -> bool:
    """Whether ``LineStyleAPI`` is applied to ``prim`` — read from the ``apiSchemas`` metadata, so the
    answer is right whether or not the plugin is registered (``prim.HasAPI`` needs the plugin)."""
    if not prim or not prim.IsValid():
        return False
    op = prim.GetMetadata("apiSchemas")
    if op is None:
        return False
    return API_NAME in op.ApplyOperations([])


def apply_api(prim) -> None:
    """Apply ``LineStyleAPI`` to ``prim`` in the current edit target and author the schema version."""
    if not has_api(prim):
        prim.AddAppliedSchema(API_NAME)
    _set(prim, SCHEMA_VERSION_ATTR, SCHEMA_VERSION)


def find_style_prim(stage):
    """The prim holding ``LineStyleAPI``: the default prim, else the first root prim that has it."""
    default = stage.GetDefaultPrim()
    if default and has_api(default):
        return default
    for prim in stage.GetPseudoRoot().GetAllChildren():
        if has_api(prim):
            return prim
    return None


# -- low level ---------------------------------------------------------------------------------


def _get(prim, name: str):
    attr = prim.GetAttribute(name)
    if attr and attr.HasAuthoredValue():
        expected = _type_names().get(name)
        if expected is not None and attr.GetTypeName().type != expected.type:
            raise KeyframeError(
                f"{prim.GetStage().GetRootLayer().identifier}: {prim.GetPath()}.{name} is authored "
                f"as {attr.GetTypeName()}, expected {expected}; the layer is damaged — restore it "
                "from version control or re-add the keyframes"
            )
        value = attr.Get()
        if value is not None:
            if expected is not None and not isinstance(value, type(expected.defaultValue)):
                raise KeyframeError(
                    f"{prim.GetStage().GetRootLayer().identifier}: {prim.GetPath()}.{name} holds "
                    f"a {type(value).__name__}, expected {expected}; the layer is damaged — "
                    "restore it from version control or re-add the keyframes"
                )
            return value
    return FALLBACKS[name]


def _set(prim, name: str, value) -> None:
    from pxr import Sdf

    # CreateAttribute in every case, so the spec written is the same with or without the plugin.
    attr = prim.CreateAttribute(
        name, _type_names()[name], custom=False, variability=Sdf.VariabilityUniform
    )
    if not attr.Set(value):
        raise KeyframeError(f"{prim.GetPath()}: cannot write {name}")


def _authoring_layer_dir(attr) -> Path | None:
    """Folder of the strongest layer authoring ``attr`` (relative asset paths are anchored there)."""
    stack = attr.GetPropertyStack()
    if stack:
        real = stack[0].layer.realPath
        if real:
            return Path(real).parent
    return None


def _resolve_asset(attr, asset) -> str | None:
    text = asset.path if asset is not None else ""
    if not text:
        return None
    if asset.resolvedPath:
        return str(asset.resolvedPath)
    if os.path.isabs(text):
        return text
    anchor = _authoring_layer_dir(attr)
    return os.path.normpath(str(anchor / text)) if anchor is not None else text


def _anchored(path: str | os.PathLike | None, layer_dir: Path) -> str:
    """An asset path for ``path`` relative to ``layer_dir`` when it can be (portable sidecars)."""
    if path is None or os.fspath(path) == "":
        return ""
    absolute = os.path.abspath(os.fspath(path))
    try:
        rel = os.path.relpath(absolute, layer_dir)
    except ValueError:  # another drive on Windows
        return absolute.replace(os.sep, "/")
    rel = rel.replace(os.sep, "/")
    return rel if rel.startswith("../") else "./" + rel


def _check_version(prim, source: str) -> int:
    version = int(_get(prim, SCHEMA_VERSION_ATTR))
    if version > SCHEMA_VERSION:
        raise KeyframeError(
            f"{source}: {prim.GetPath()} was written by a newer linestyle (lineStyle schema version "
            f"{version}, this one reads up to {SCHEMA_VERSION}); upgrade linestyle to use it"
        )
    return version


# -- migration ---------------------------------------------------------------------------------


def _migrate_v1_fingerprints(prim, n: int) -> list[str]:
    """Model fingerprints of a version-1 prim's keyframes (version 1 did not store them).

    Without a ``lineStyle:model`` setting, version-1 codes came from the default model shipped
    then (:data:`LEGACY_DEFAULT_FINGERPRINT`); with one, from that bundle — unknown here (""),
    and such codes are used as they are, as version 1 did. Saving writes version 2 with these."""
    model_attr = prim.GetAttribute(MODEL_ATTR)
    if model_attr and model_attr.HasAuthoredValue() and model_attr.Get().path:
        return [""] * n
    return [LEGACY_DEFAULT_FINGERPRINT] * n


# -- keyframes ---------------------------------------------------------------------------------


def read_keyframes(prim, source: str | None = None) -> Keyframes:
    """The keyframes stored on a ``LineStyleAPI`` prim (an empty set when none are authored)."""
    source = source or str(prim.GetStage().GetRootLayer().identifier)
    version = _check_version(prim, source)
    where = f"{source}: {prim.GetPath()}"
    times = np.asarray(_get(prim, TIMES_ATTR), dtype=np.float64).reshape(-1)
    codes = np.asarray(_get(prim, CODES_ATTR), dtype=np.float32).reshape(-1)
    code_dim = int(_get(prim, CODE_DIM_ATTR))
    n = len(times)
    if n and code_dim <= 0:
        raise KeyframeError(
            f"{where}: {n} keyframe(s) but {CODE_DIM_ATTR} is {code_dim}; the layer is damaged — "
            "restore it from version control or re-add the keyframes"
        )
    if codes.size != n * code_dim:
        raise KeyframeError(
            f"{where}: {CODES_ATTR} holds {codes.size} values, expected {n} keyframe(s) x "
            f"{code_dim}; the layer is damaged — restore it from version control or re-add them"
        )
    key_sets = [str(v) for v in _get(prim, KEY_LINE_SETS_ATTR)]
    key_sets = (key_sets + [""] * n)[:n]
    for name in set(key_sets):
        own = times[[i for i in range(n) if key_sets[i] == name]]
        if len(own) > 1 and np.any(np.diff(np.sort(own)) <= 0):
            label = f" of line set {name!r}" if name else ""
            raise KeyframeError(
                f"{where}: {TIMES_ATTR}{label} repeats a time; the layer is damaged"
            )
    if n > 1 and np.any(np.diff(times) < 0):
        raise KeyframeError(f"{where}: {TIMES_ATTR} is not increasing; the layer is damaged")
    drawings_attr = prim.GetAttribute(DRAWINGS_ATTR)
    drawings = list(_get(prim, DRAWINGS_ATTR))
    hashes = list(_get(prim, HASHES_ATTR))
    reports = list(_get(prim, REPORTS_ATTR))
    appearances = list(_get(prim, APPEARANCES_ATTR))
    fingerprints = [str(v) for v in _get(prim, FINGERPRINTS_ATTR)]
    if version < 2:
        fingerprints = _migrate_v1_fingerprints(prim, n)
    fingerprints = (fingerprints + [""] * n)[:n]
    interpolation = str(_get(prim, INTERPOLATION_ATTR))
    extrapolation = str(_get(prim, EXTRAPOLATION_ATTR))
    if interpolation not in ("linear", "ease"):
        raise KeyframeError(f"{where}: unknown {INTERPOLATION_ATTR} {interpolation!r}")
    if extrapolation not in ("hold", "linear"):
        raise KeyframeError(f"{where}: unknown {EXTRAPOLATION_ATTR} {extrapolation!r}")
    keys = Keyframes(
        z_dim=code_dim if code_dim > 0 else None,
        extrapolate=extrapolation,
        ease=interpolation == "ease",
    )
    codes = codes.reshape(n, code_dim) if n else codes
    for i in range(n):
        drawing = _resolve_asset(drawings_attr, drawings[i]) if i < len(drawings) else None
        digest = str(hashes[i]) if i < len(hashes) and hashes[i] else None
        report = None
        if i < len(reports) and reports[i]:
            try:
                report = parse_json(str(reports[i]), where, KeyframeError, max_bytes=1 << 22)
            except KeyframeError:
                log.warning("%s: keyframe %g has an unreadable embedding report", where, times[i])
        appearance = None
        if i < len(appearances) and appearances[i]:
            try:
                appearance = json.loads(appearances[i])
            except json.JSONDecodeError:
                raise KeyframeError(
                    f"{where}: keyframe {times[i]:g} has an unreadable stroke appearance "
                    f"({APPEARANCES_ATTR}); re-add the keyframe drawing to learn it again"
                ) from None
        try:
            keys.add(
                float(times[i]),
                codes[i],
                drawing,
                digest,
                report,
                appearance,
                line_set=key_sets[i],
                model_fingerprint=fingerprints[i] or None,
            )
        except KeyframeError as exc:
            raise KeyframeError(f"{where}: {exc}") from None
    return keys


def write_keyframes(prim, keyframes: Keyframes, layer_dir: Path) -> None:
    """Author ``keyframes`` on ``prim`` (all of them; an empty set leaves empty arrays)."""
    from pxr import Sdf, Vt

    apply_api(prim)
    n = len(keyframes)
    dim = keyframes.z_dim or 0
    codes = keyframes.codes.reshape(-1) if n else np.zeros(0, np.float32)
    _set(prim, CODE_DIM_ATTR, int(dim))
    _set(prim, TIMES_ATTR, Vt.DoubleArray([float(t) for t in keyframes.times]))
    _set(prim, CODES_ATTR, Vt.FloatArray.FromNumpy(np.ascontiguousarray(codes, np.float32)))
    _set(
        prim,
        DRAWINGS_ATTR,
        Sdf.AssetPathArray([Sdf.AssetPath(_anchored(k.drawing, layer_dir)) for k in keyframes]),
    )
    _set(prim, HASHES_ATTR, Vt.StringArray([k.drawing_hash or "" for k in keyframes]))
    _set(
        prim,
        REPORTS_ATTR,
        Vt.StringArray(
            [
                json.dumps(k.report, sort_keys=True) if k.report is not None else ""
                for k in keyframes
            ]
        ),
    )
    _set(
        prim,
        APPEARANCES_ATTR,
        Vt.StringArray(
            [
                json.dumps(k.appearance, sort_keys=True) if k.appearance is not None else ""
                for k in keyframes
            ]
        ),
    )
    _set(
        prim,
        FINGERPRINTS_ATTR,
        Vt.StringArray([k.model_fingerprint or "" for k in keyframes]),
    )
    if any(k.line_set for k in keyframes):
        _set(prim, KEY_LINE_SETS_ATTR, Vt.StringArray([k.line_set for k in keyframes]))
    elif prim.GetAttribute(KEY_LINE_SETS_ATTR):  # optional: absent when all are the default set's
        prim.RemoveProperty(KEY_LINE_SETS_ATTR)
    _set(prim, INTERPOLATION_ATTR, "ease" if keyframes.ease else "linear")
    _set(prim, EXTRAPOLATION_ATTR, keyframes.extrapolate)


# -- settings ----------------------------------------------------------------------------------


def read_settings(prim, source: str | None = None) -> StyleSettings:
    """Model, camera, size and stroke style of a ``LineStyleAPI`` prim (None where unauthored)."""
    source = source or str(prim.GetStage().GetRootLayer().identifier)
    version = _check_version(prim, source)
    settings = StyleSettings(schema_version=version, prim=str(prim.GetPath()))
    model_attr = prim.GetAttribute(MODEL_ATTR)
    if model_attr and model_attr.HasAuthoredValue():
        settings.model = _resolve_asset(model_attr, model_attr.Get())
    rel = prim.GetRelationship(CAMERA_REL)
    if rel:
        targets = rel.GetTargets()
        settings.camera = str(targets[0]) if targets else None
    res = prim.GetAttribute(RESOLUTION_ATTR)
    if res and res.HasAuthoredValue():
        value = res.Get()
        settings.size = (int(value[0]), int(value[1]))
    stroke = prim.GetAttribute(STROKE_STYLE_ATTR)
    if stroke and stroke.HasAuthoredValue():
        settings.stroke_style = str(stroke.Get()) or None
    sets = prim.GetAttribute(LINE_SETS_ATTR)
    if sets and sets.HasAuthoredValue() and sets.Get():
        from ..linesets import LineSetError, LineSets

        try:
            settings.line_sets = LineSets.from_json(str(sets.Get()), LINE_SETS_ATTR).to_dict()
        except LineSetError as exc:
            raise KeyframeError(
                f"{source}: {prim.GetPath()}: {exc}; fix it with `linestyle keyframes line-set`"
            ) from None
    return settings


def write_settings(
    prim,
    layer_dir: Path,
    model: str | os.PathLike | None = None,
    size: tuple[int, int] | None = None,
    stroke_style: str | None = None,
    camera: str | None = None,
    line_sets=None,
) -> None:
    """Author the given settings on ``prim``; None leaves a setting as it is, "" clears it
    (``line_sets``: a :class:`linestyle.linesets.LineSets` or ``{name: [paths]}``; empty clears)."""
    from pxr import Gf, Sdf

    apply_api(prim)
    if model is not None:
        if os.fspath(model) == "":
            _clear(prim, MODEL_ATTR)
        else:
            _set(prim, MODEL_ATTR, Sdf.AssetPath(_anchored(model, layer_dir)))
    if size is not None:
        width, height = (int(v) for v in size)
        if width <= 0 or height <= 0:
            raise KeyframeError(f"size {width}x{height} must be positive")
        _set(prim, RESOLUTION_ATTR, Gf.Vec2i(width, height))
    if stroke_style is not None:
        if stroke_style == "":
            _clear(prim, STROKE_STYLE_ATTR)
        else:
            _set(prim, STROKE_STYLE_ATTR, str(stroke_style))
    if camera is not None:
        rel = prim.CreateRelationship(CAMERA_REL, custom=False)
        rel.SetTargets([Sdf.Path(camera)] if camera else [])
    if line_sets is not None:
        from ..linesets import LineSets

        sets = line_sets if isinstance(line_sets, LineSets) else LineSets(line_sets or {})
        if sets:
            _set(prim, LINE_SETS_ATTR, sets.to_json())
        elif prim.GetAttribute(LINE_SETS_ATTR):
            prim.RemoveProperty(LINE_SETS_ATTR)


def _clear(prim, name: str) -> None:
    attr = prim.GetAttribute(name)
    if attr:
        attr.Clear()
