"""``linestyle keyframes list|add|remove STAGE``: the style keyframes stored in a shot's sidecar layer."""

from __future__ import annotations

import json
from pathlib import Path

import click

from . import FINITE, camera_option, subdivide_option

_sidecar_option = click.option(
    "--sidecar",
    default=None,
    type=click.Path(path_type=Path),
    metavar="PATH",
    help="Sidecar layer to use (default: <shot>.linestyle.usda beside the shot).",
)
_frame_option = click.option(
    "--frame",
    "-f",
    "frame",
    required=True,
    type=FINITE,
    metavar="T",
    help="Time code of the keyframe.",
)


_line_set_option = click.option(
    "--line-set",
    "line_set",
    default=None,
    metavar="NAME",
    help="Line set the keyframe belongs to (default: the default set, everything no set claims).",
)


def _fmt(t: float) -> str:
    return str(int(t)) if float(t).is_integer() else f"{t:g}"


@click.group("keyframes")
def keyframes() -> None:
    """List, add and remove the style keyframes of a shot.

    Keyframes live in a sidecar layer, <shot>.linestyle.usda, which sublayers the shot: the shot's own
    files are never rewritten, and any DCC or render-farm process that opens the sidecar sees the
    whole shot plus the keyframes (codes included).

    \b
    Examples:
      linestyle keyframes add shot.usdc --frame 18 --drawing key18.png --model bundle/
      linestyle keyframes add shot.usdc --frame 84 --code z84.npy
      linestyle keyframes list shot.usdc
      linestyle keyframes remove shot.usdc --frame 18
      linestyle keyframes line-set shot.usdc hero /Root/Characters/Hero
      linestyle keyframes add shot.usdc --frame 18 --drawing hero18.png --line-set hero
    """


@keyframes.command("list")
@click.argument("stage", type=click.Path(path_type=Path))
@_sidecar_option
@click.option("--json", "as_json", is_flag=True, help="Print the keyframes and settings as JSON.")
def list_command(stage: Path, sidecar: Path | None, as_json: bool) -> None:
    """Show the keyframes and line-style settings stored for STAGE.

    \b
    Examples:
      linestyle keyframes list shot.usdc
      linestyle keyframes list shot.usdc --json > keys.json
    """
    import numpy as np

    from ..usd import load_style

    style = load_style(stage, sidecar=sidecar)
    if as_json:
        payload = {"shot": None, "sidecar": None, "settings": None, "keyframes": None}
        if style is not None:
            payload = {
                "shot": str(style.shot),
                "sidecar": str(style.sidecar) if style.sidecar else None,
                "settings": style.settings.to_dict(),
                "line_sets": style.settings.line_sets or {},
                "keyframes": style.keyframes.to_dict(),
            }
        click.echo(json.dumps(payload, indent=2))
        return
    if style is None:
        click.echo(f"{stage}: no keyframes (add one with `linestyle keyframes add`)")
        return
    keys, s = style.keyframes, style.settings
    where = style.sidecar or style.shot
    mode = ("eased" if keys.ease else "linear") + f", {keys.extrapolate} outside"
    click.echo(f"{where}: {len(keys)} keyframe(s), z_dim {keys.z_dim or '-'}, {mode}")
    if s.model or s.camera or s.size or s.stroke_style:
        parts = [
            f"model {s.model}" if s.model else None,
            f"camera {s.camera}" if s.camera else None,
            f"size {s.size[0]}x{s.size[1]}" if s.size else None,
            f"stroke style {s.stroke_style}" if s.stroke_style else None,
        ]
        click.echo("  " + ", ".join(p for p in parts if p))
    for name, paths in (s.line_sets or {}).items():
        n = sum(1 for k in keys if k.line_set == name)
        click.echo(f"  line set {name}: {', '.join(paths)}  ({n} keyframe(s))")
    for key in keys:
        norm = float(np.linalg.norm(key.code))
        source = key.drawing or "code"
        extra = ""
        if key.report and "final_loss" in key.report:
            extra = f"  loss {key.report['final_loss']:.4g}"
        where_set = f"  [{key.line_set}]" if key.line_set else ""
        click.echo(f"  frame {_fmt(key.time):>6}  |z| {norm:8.4f}  {source}{extra}{where_set}")


def _load_model(model_path: Path | None):
    from ..errors import BundleError

    try:
        from .. import load_model
    except (ImportError, AttributeError):
        raise BundleError(
            "loading a model bundle is not available in this build; pass --code code.npy"
        ) from None
    try:
        return load_model(model_path) if model_path is not None else load_model()
    except ImportError as exc:
        raise BundleError(
            f"loading a model bundle is not available in this build ({exc}); pass --code code.npy"
        ) from None


def _embed(seq, t: float, drawing_path: Path, model, size, line_sets=None, line_set=None):
    """Embed a drawing at frame ``t`` with the model: (code, report as dict, stroke appearance as
    dict or None). With a line set, on that set's maps only (ink off the set is ignored, with a
    one-line notice). The stroke appearance is learned here once, so renders and farm workers read
    it from the sidecar (``lineStyle:keyframes:appearances``) instead of re-deriving it."""
    from ..errors import BundleError, DrawingError
    from ..imaging import read_drawing

    if not drawing_path.is_file():
        raise DrawingError(f"{drawing_path}: drawing not found (frame {_fmt(t)}); check the path")
    if not hasattr(model, "embed"):
        raise BundleError(f"model {getattr(model, 'path', '')} cannot embed drawings; pass --code")
    try:
        from .. import geometry_maps
    except (ImportError, AttributeError):
        raise BundleError(
            "geometry maps are not available in this build, so drawings cannot be embedded; "
            "pass --code code.npy"
        ) from None
    from ..selection import bands_for

    drawing = read_drawing(drawing_path, size=size)
    _set_bands = bands_for(model, seq, t, size) if hasattr(model, "generate") else {}
    if line_set:
        from ..linesets import embed_at

        try:
            z, report, _, drawing, maps = embed_at(
                seq, model, t, drawing, line_sets, line_set, size
            )
        except DrawingError as exc:
            raise DrawingError(f"{drawing_path}: frame {_fmt(t)}: {exc}") from None
        # the appearance below is learned from what the code was: the set's ink on its maps
        code, report = z, report.as_dict() if hasattr(report, "as_dict") else report
    else:
        maps = geometry_maps(seq, t, size=size)
        result = model.embed(drawing, maps, **bands_for(model, seq, t, size))
        code, report = result if isinstance(result, tuple) else (result, None)
        if report is not None and hasattr(report, "as_dict"):
            report = report.as_dict()
    appearance = None
    if hasattr(model, "generate") and hasattr(model, "encode_geometry"):
        from ..embed import keyframe_appearance

        app = keyframe_appearance(model, drawing, maps, code, **_set_bands)
        appearance = app.to_dict()
        click.echo(f"{drawing_path}: stroke appearance {app.summary()}", err=True)
    return code, report, appearance


def _read_code(path: Path):
    import numpy as np

    from ..errors import KeyframeError

    try:
        if path.suffix == ".json":
            from ..jsonio import read_json

            data = read_json(path, KeyframeError, max_bytes=1 << 24, allow_nan=False,
                             advice="give a JSON list of numbers or a .npy")  # fmt: skip
            if not isinstance(data, list) or not all(
                isinstance(v, int | float) and not isinstance(v, bool) for v in data
            ):
                raise KeyframeError(f"{path}: a JSON code is a flat list of numbers")
            code = np.asarray(data, dtype=np.float32)
        else:
            code = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise KeyframeError(
            f"{path}: code file not found; give a .npy written by `linestyle embed`"
        ) from None
    except (OSError, ValueError, EOFError) as exc:
        reason = " ".join(str(exc).split())[:160]
        raise KeyframeError(f"{path}: not a readable .npy code ({reason})") from None
    if not isinstance(code, np.ndarray) or not (
        np.issubdtype(code.dtype, np.floating) or np.issubdtype(code.dtype, np.integer)
    ):
        raise KeyframeError(f"{path}: the code is not an array of numbers; give one from `embed`")
    if code.ndim == 2 and code.shape[0] == 1:  # a batch of one, as model.embed can return
        code = code[0]
    if code.ndim != 1:
        raise KeyframeError(
            f"{path}: the code has shape {code.shape}; a style code is one vector (z_dim,)"
        )
    return np.asarray(code, dtype=np.float32)


@keyframes.command("add")
@click.argument("stage", type=click.Path(path_type=Path))
@_frame_option
@click.option(
    "--drawing",
    "-d",
    default=None,
    type=click.Path(path_type=Path),
    metavar="D.png",
    help="Drawing at that frame, embedded with the model.",
)
@click.option(
    "--code",
    "-c",
    "code_path",
    default=None,
    type=click.Path(path_type=Path),
    metavar="CODE.npy",
    help="A style code to store as it is (from `linestyle embed`).",
)
@click.option(
    "--model",
    "model_path",
    default=None,
    type=click.Path(path_type=Path),
    metavar="BUNDLE",
    help="Model bundle (default: the sidecar's, else the bundled one); stored in the sidecar.",
)
@camera_option
@subdivide_option
@click.option(
    "--size",
    default=None,
    metavar="N|WxH",
    help="Resolution to store (default: the model's when embedding).",
)
@click.option("--stroke-style", default=None, metavar="NAME", help="Stroke style to store.")
@click.option("--ease/--linear", default=None, help="Ease between keyframes (smoothstep) or not.")
@click.option(
    "--extrapolate",
    type=click.Choice(["hold", "linear"]),
    default=None,
    help="Outside the keyframes: hold the end codes or extrapolate linearly.",
)
@_line_set_option
@_sidecar_option
def add_command(
    stage,
    frame,
    drawing,
    code_path,
    model_path,
    camera,
    size,
    stroke_style,
    ease,
    extrapolate,
    line_set,
    sidecar,
    subdivide="auto",
) -> None:
    """Add (or replace) the keyframe at --frame, from a drawing or a stored code.

    With --line-set NAME the keyframe belongs to that line set (`linestyle keyframes line-set`):
    its drawing is embedded on the set's own maps, with the rest of the scene as background, and
    ink that lies off the set is ignored (a one-line notice says how much).

    \b
    Examples:
      linestyle keyframes add shot.usdc --frame 18 --drawing key18.png --model bundle/
      linestyle keyframes add shot.usdc --frame 84 --code z84.npy --ease
      linestyle keyframes add shot.usdc --frame 18 --drawing hero18.png --line-set hero
    """
    from ..errors import KeyframeError
    from ..keyframes import Keyframes, check_time_in_range, file_sha256
    from ..render import model_fingerprint
    from ..usd import load_style, save_keyframes, sidecar_lock
    from . import parse_size_option

    if (drawing is None) == (code_path is None):
        raise click.UsageError("give exactly one of --drawing D.png or --code code.npy")
    style = load_style(stage, sidecar=sidecar) if (sidecar is None or sidecar.exists()) else None
    keys = style.keyframes.copy() if style is not None else Keyframes()
    from ..linesets import LineSets, display_name

    line_sets = LineSets(style.settings.line_sets if style is not None else None)
    set_key = line_sets.check(line_set, str(stage)) if line_set is not None else ""
    stored_model = style.settings.model if style is not None else None
    size_wh = parse_size_option(size) if size else None
    model = None
    if drawing is not None or model_path is not None:
        chosen = (
            model_path if model_path is not None else (Path(stored_model) if stored_model else None)
        )
        model = _load_model(chosen)
        z_dim = int(model.z_dim)
        if len(keys) and keys.z_dim != z_dim:
            raise KeyframeError(
                f"{stage}: stored keyframes have {keys.z_dim}-value codes but the model uses "
                f"{z_dim}; remove them or use the model they were embedded with"
            )
    if drawing is not None:
        from ..stage import open_stage

        seq = open_stage(
            stage,
            camera=camera or (style.settings.camera if style else None),
            subdivide=subdivide,
        )
        check_time_in_range(frame, seq.time_codes[0], seq.time_codes[-1], str(stage))
        t = seq.check_time(frame)  # embedding needs the geometry of an actual frame
        embed_size = size_wh or (style.settings.size if style and style.settings.size else None)
        embed_size = embed_size or tuple(int(v) for v in model.size)
        code, report, appearance = _embed(seq, t, drawing, model, embed_size, line_sets, set_key)
        add_args = dict(
            t=t,
            code=code,
            drawing=drawing.resolve(),
            drawing_hash=file_sha256(drawing),
            report=report,
            line_set=set_key,
            appearance=appearance,
            model_fingerprint=model_fingerprint(model),
        )
        keys.add(**add_args)
        size_wh = size_wh or embed_size
    else:
        code = _read_code(code_path)
        if model is not None and code.reshape(-1).size != int(model.z_dim):
            raise KeyframeError(
                f"{code_path}: code has {code.reshape(-1).size} values but the model uses "
                f"{int(model.z_dim)} (z_dim); embed the drawing with this model"
            )
        add_args = dict(t=frame, code=code, line_set=set_key)
        try:
            keys.add(**add_args)
        except KeyframeError as exc:
            raise KeyframeError(f"{code_path}: {exc}") from None
    # The read-modify-write of the sidecar under its lock, on what is stored *now*: a studio or
    # another `keyframes add` that saved while this one was embedding keeps its keyframes.
    with sidecar_lock(stage, sidecar):
        fresh = (
            load_style(stage, sidecar=sidecar) if (sidecar is None or sidecar.exists()) else None
        )
        keys = fresh.keyframes.copy() if fresh is not None else Keyframes()
        previous = keys.add(**add_args)
        if ease is not None:
            keys.ease = ease
        if extrapolate is not None:
            keys.extrapolate = extrapolate
        path = save_keyframes(
            stage,
            keys,
            sidecar,
            model=model_path.resolve() if model_path is not None else None,
            size=size_wh,
            stroke_style=stroke_style,
            camera=camera,
            z_dim=int(model.z_dim) if model is not None else None,
        )
    verb = "replaced" if previous is not None else "added"
    of_set = f" of line set {display_name(set_key)}" if set_key else ""
    click.echo(
        f"{verb} keyframe at frame {_fmt(frame)}{of_set} in {path} ({len(keys)} keyframe(s))"
    )


@keyframes.command("remove")
@click.argument("stage", type=click.Path(path_type=Path))
@_frame_option
@_line_set_option
@_sidecar_option
def remove_command(stage: Path, frame: float, line_set: str | None, sidecar: Path | None) -> None:
    """Remove the keyframe at --frame (the sidecar stays, possibly with no keyframes).

    \b
    Example:
      linestyle keyframes remove shot.usdc --frame 18
    """
    from ..usd import sidecar_lock

    with sidecar_lock(stage, sidecar):  # read-modify-write: one writer of the sidecar at a time
        _remove(stage, frame, line_set, sidecar)


def _remove(stage: Path, frame: float, line_set: str | None, sidecar: Path | None) -> None:
    from ..errors import KeyframeError
    from ..usd import load_style, save_keyframes

    style = load_style(stage, sidecar=sidecar)
    if style is None:
        raise KeyframeError(f"{stage}: has no keyframes to remove")
    keys = style.keyframes.copy()
    from ..linesets import LineSets

    key = LineSets(style.settings.line_sets).check(line_set, str(stage)) if line_set else ""
    try:
        keys.remove(frame, key)
    except KeyframeError as exc:
        raise KeyframeError(f"{style.sidecar or style.shot}: {exc}") from None
    path = save_keyframes(stage, keys, sidecar if sidecar is not None else style.sidecar)
    click.echo(f"removed keyframe at frame {_fmt(frame)} from {path} ({len(keys)} left)")


@keyframes.command("line-set")
@click.argument("stage", type=click.Path(path_type=Path))
@click.argument("name", required=False)
@click.argument("paths", nargs=-1)
@click.option(
    "--remove", is_flag=True, help="Remove the line set NAME (it must have no keyframes)."
)
@_sidecar_option
def line_set_command(stage, name, paths, remove, sidecar) -> None:
    """Define, replace, remove or list the line sets of STAGE.

    A line set is a name and prim paths (every mesh at or under them) or collection paths
    (/Root.collection:heroes); it is drawn in the style of its own keyframes (`keyframes add
    --line-set NAME`) with the rest of the scene occluding it, and rendered as a layer of its own
    (`linestyle render --line-sets`). Meshes no set claims form the default set. Without NAME the
    sets are listed.

    \b
    Examples:
      linestyle keyframes line-set shot.usdc hero /Root/Characters/Hero
      linestyle keyframes line-set shot.usdc props /Root/Props/Cup /Root.collection:props
      linestyle keyframes line-set shot.usdc props --remove
      linestyle keyframes line-set shot.usdc
    """
    from ..errors import KeyframeError
    from ..keyframes import Keyframes
    from ..linesets import LineSets, check_name
    from ..stage import open_stage
    from ..usd import load_style, save_keyframes

    style = load_style(stage, sidecar=sidecar) if (sidecar is None or sidecar.exists()) else None
    sets = LineSets(style.settings.line_sets if style is not None else None)
    keys = style.keyframes.copy() if style is not None else Keyframes()
    if name is None:
        if not sets:
            click.echo(f"{stage}: no line sets (one style for the whole shot)")
        for n in sets.names:
            click.echo(f"{n}: {' '.join(sets[n])}")
        return
    check_name(name)
    if remove:
        if paths:
            raise click.UsageError("give either paths or --remove, not both")
        held = [k for k in keys if k.line_set == name]
        if held:
            raise KeyframeError(
                f"{stage}: line set {name!r} has {len(held)} keyframe(s); remove them first "
                f"(`linestyle keyframes remove {stage} --frame {_fmt(held[0].time)} --line-set "
                f"{name}`)"
            )
        sets.remove(name)
        verb = "removed"
    else:
        if not paths:
            raise click.UsageError(f"give the prim or collection paths of line set {name!r}")
        verb = "replaced" if name in sets.names else "defined"
        sets.define(name, paths)
        shot = style.shot if style is not None else stage
        sets.assign(open_stage(shot))  # every path must exist; a mesh in one set only
    path = save_keyframes(stage, keys, sidecar, line_sets=sets)
    click.echo(f"{verb} line set {name} in {path} ({len(sets)} set(s))")


command = keyframes
