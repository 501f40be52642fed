"""The ``linestyle`` command line: a thin shell over the SDK.

Every module in this package that defines a module-level ``command`` (a click command or group) is a
sub-command; adding ``linestyle foo`` means adding ``cli/foo.py``. Heavy imports stay inside the
command functions so ``linestyle --help`` is instant. A :class:`~linestyle.errors.LineStyleError`
is printed as one line and exits with status 2 — never a traceback.
"""

from __future__ import annotations

import functools
import importlib
import importlib.util
import logging
import pkgutil
import sys
from pathlib import Path

import click

from ..errors import LineStyleError


def require_modules(cmd: click.Command, modules: tuple[str, ...], install: str, prog: str) -> None:
    """Make ``cmd`` (every leaf of a group) refuse to run — one line with ``install``, exit 2, before
    it does anything — when one of ``modules`` is not installed. ``--help`` still works: click
    answers it before the callback runs."""
    if isinstance(cmd, click.Group):
        for sub in cmd.commands.values():
            require_modules(sub, modules, install, prog)
        return
    original = cmd.callback
    if original is None or getattr(original, "_requires", None) == modules:
        return

    @functools.wraps(original)
    def checked(*args, **kwargs):
        missing = [m for m in modules if importlib.util.find_spec(m) is None]
        if missing:
            from ..errors import MissingDependencyError

            raise MissingDependencyError(
                f"{prog} {cmd.name} needs the training toolkit ({', '.join(missing)} not "
                f"installed); install it with {install}"
            )
        return original(*args, **kwargs)

    checked._requires = modules  # type: ignore[attr-defined]
    cmd.callback = checked


class _Group(click.Group):
    """Discovers sub-commands and turns user errors into one line and exit status 2.

    ``requires`` (modules) and ``install`` (the install line): every sub-command refuses to run
    without those modules (``linestyle-train`` without ``linestyle[train]``)."""

    requires: tuple[str, ...] = ()
    install: str = ""

    def _discover(self) -> None:
        if getattr(self, "_discovered", False):
            return
        # The package that defines this group's callback holds its sub-command modules.
        package = sys.modules[self.callback.__module__]
        self._discovered = True
        for info in sorted(pkgutil.iter_modules(package.__path__), key=lambda m: m.name):
            if info.name.startswith("_"):
                continue
            module = importlib.import_module(f"{package.__name__}.{info.name}")
            cmd = getattr(module, "command", None)
            if isinstance(cmd, click.Command):
                if self.requires:
                    require_modules(cmd, self.requires, self.install, self.name or "")
                self.add_command(cmd)

    def list_commands(self, ctx):
        self._discover()
        return super().list_commands(ctx)

    def get_command(self, ctx, name):
        self._discover()
        return super().get_command(ctx, name)

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except LineStyleError as exc:
            click.echo(f"error: {exc}", err=True)
            sys.exit(exc.exit_code)
        except OSError as exc:  # an I/O failure outside the checked boundaries: still one line
            where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
            click.echo(
                f"error: {where}{exc.strerror or exc}; check the path and free space", err=True
            )
            sys.exit(2)
        except MemoryError:
            click.echo("error: out of memory; use a smaller --size or fewer frames", err=True)
            sys.exit(2)


class FiniteFloat(click.ParamType):
    """A float that must be finite (``nan``/``inf`` refused) and within optional bounds;
    ``min_open`` makes the lower bound exclusive (``FiniteFloat(0, min_open=True)`` is "> 0")."""

    name = "number"

    def __init__(self, min: float | None = None, max: float | None = None, min_open: bool = False):
        self.min, self.max, self.min_open = min, max, min_open

    def convert(self, value, param, ctx):
        import math

        if isinstance(value, float) and math.isfinite(value):
            number = value
        else:
            try:
                number = float(value)
            except (TypeError, ValueError):
                self.fail(f"{value!r} is not a number", param, ctx)
        if not math.isfinite(number):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        if self.min is not None and (number <= self.min if self.min_open else number < self.min):
            self.fail(
                f"{number:g} must be {'>' if self.min_open else '>='} {self.min:g}", param, ctx
            )
        if self.max is not None and number > self.max:
            self.fail(f"{number:g} must be <= {self.max:g}", param, ctx)
        return number


POSITIVE = FiniteFloat(0.0, min_open=True)  # > 0 and finite
FINITE = FiniteFloat()
THREADS = click.IntRange(0, 1024)


def setup_logging(quiet: bool = False, verbose: bool = False) -> None:
    level = logging.WARNING if quiet else (logging.DEBUG if verbose else logging.INFO)
    logging.basicConfig(level=level, format="%(levelname)s: %(message)s", force=True)
    # The command line owns its process: PyOpenGL's INFO note about its missing accelerator is not
    # news to a user (the SDK itself never configures loggers).
    logging.getLogger("OpenGL").setLevel(logging.WARNING)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="linestyle")
@click.option("-q", "--quiet", is_flag=True, help="Silence messages and progress bars.")
@click.option("-v", "--verbose", is_flag=True, help="Debug messages.")
@click.pass_context
def main(ctx: click.Context, quiet: bool, verbose: bool) -> None:
    """linestyle: line-drawing animation of USD shots in your own style.

    \b
    Examples:
      linestyle info examples/shots/cesiumman_walk_skel.usdc
      linestyle render shot.usd -o out/ --keyframe 18=key18.png --keyframe 84=key84.png
    """
    ctx.ensure_object(dict)
    ctx.obj["quiet"] = quiet
    setup_logging(quiet, verbose)


def quiet(ctx: click.Context | None = None) -> bool:
    """Whether ``--quiet`` was given on the main command (progress bars check this)."""
    ctx = ctx or click.get_current_context(silent=True)
    while ctx is not None:
        if ctx.obj and "quiet" in ctx.obj:
            return bool(ctx.obj["quiet"])
        ctx = ctx.parent
    return False


class LineProgress:
    """Progress as one line per item on stderr (``label: 3/24``), for farm logs and pipes, where a
    redrawn bar would be one unreadable line. The same interface as ``click.progressbar``."""

    def __init__(self, iterable=None, label: str = "", length: int | None = None, file=None):
        self.iterable = iterable
        self.label = label or "progress"
        self.length = (
            length
            if length is not None
            else (len(iterable) if hasattr(iterable, "__len__") else None)
        )
        self.pos = 0
        self.file = file if file is not None else sys.stderr

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return None

    def update(self, n: int = 1) -> None:
        self.pos += n
        total = f"/{self.length}" if self.length is not None else ""
        print(f"{self.label}: {self.pos}{total}", file=self.file, flush=True)

    def __iter__(self):
        for item in self.iterable:
            yield item
            self.update(1)


def progress(iterable=None, label: str = "", length: int | None = None):
    """Progress on stderr that honours ``--quiet``: a click bar on a terminal, one line per item
    otherwise (farm logs)."""
    if not quiet() and not sys.stderr.isatty():
        return LineProgress(iterable, label=label, length=length, file=sys.stderr)
    return click.progressbar(
        iterable, label=label, length=length, show_pos=True, hidden=quiet(), file=sys.stderr
    )


def deprecated_alias(old: str, new: str, dest: str, **kwargs):
    """A hidden ``old`` spelling of option ``new`` kept for one release: its value arrives in the
    command as ``dest`` (default None); :func:`use_alias` merges it and warns on stderr."""
    return click.option(old, dest, default=None, hidden=True, **kwargs)


def use_alias(value, alias, old: str, new: str, default=None):
    """``value`` of ``new``, or the deprecated ``old`` spelling's ``alias`` when only that was given
    (a one-line deprecation note on stderr)."""
    if alias is None:
        return value
    click.echo(f"warning: {old} is deprecated and will be removed; use {new}", err=True)
    if value is not None and value != default and value != alias:
        raise click.UsageError(f"{old} (deprecated) and {new} disagree; give {new} only")
    return alias


json_option = click.option(
    "--json", "as_json", is_flag=True, help="Print the result as JSON on stdout."
)


def echo_result(text: str, data: dict | None = None, as_json: bool = False) -> None:
    """A command's result on stdout: ``data`` as JSON with ``--json``, else ``text`` (unless
    ``--quiet``). Progress and messages go to stderr."""
    if as_json:
        import json

        click.echo(json.dumps(data if data is not None else {}, indent=2, default=str))
    elif not quiet():
        click.echo(text)


# Options shared by many sub-commands.
camera_option = click.option(
    "--camera",
    default=None,
    metavar="PRIM",
    help="Camera prim path (default: the stage's camera, else automatic).",
)
subdivide_option = click.option(
    "--subdivide",
    default="auto",
    show_default=True,
    metavar="auto|0..4",
    help="Subdivision-surface levels for catmullClark (and loop) meshes: auto refines each cage "
    "to within 0.5% of the smooth surface a renderer shows; 0 draws the coarse cage.",
)
frames_option = click.option(
    "--frames",
    default=None,
    metavar="A:B",
    help="Frame range, inclusive (default: the whole shot).",
)
size_option = click.option(
    "--size", default="256", show_default=True, metavar="N|WxH", help="Output size in pixels."
)
model_option = click.option(
    "--model",
    "model_path",
    default=None,
    type=click.Path(path_type=Path),
    help="Model bundle (folder or .zip); default the bundled model.",
)
renderer_option = click.option(
    "--renderer",
    type=click.Choice(["auto", "gl", "embree"]),
    default="auto",
    show_default=True,
    help="Visibility backend: OpenGL (EGL) or embree ray casting.",
)


def output_option(help: str, dest: str | None = None):
    """The required ``-o/--output PATH`` option (a ``pathlib.Path``), passed as ``dest`` (default
    ``output``)."""
    names = ("-o", "--output") + ((dest,) if dest else ())
    return click.option(*names, required=True, type=click.Path(path_type=Path), help=help)


def parse_size_option(text: str) -> tuple[int, int]:
    from ..imaging import parse_size

    try:
        return parse_size(text)
    except ValueError as exc:
        raise click.BadParameter(str(exc), param_hint="--size") from None


if __name__ == "__main__":  # pragma: no cover
    main()
