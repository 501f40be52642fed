"""Build the API reference (``docs/api/*.md``) from the docstrings: ``make docs``.

One Markdown page per public module: the module docstring, then every public class (with its public
methods) and function, each with its signature and docstring. Public = listed in ``__all__`` (or,
without one, not starting with ``_`` and defined in that module). Run from the repository root:
``python docs/api/build.py docs/api``.
"""

from __future__ import annotations

import importlib
import inspect
import sys
from pathlib import Path

MODULES = [
    "linestyle",
    "linestyle.stage",
    "linestyle.maps",
    "linestyle.raster",
    "linestyle.npr",
    "linestyle.model",
    "linestyle.bundle",
    "linestyle.embed",
    "linestyle.selection",
    "linestyle.keyframes",
    "linestyle.render",
    "linestyle.manifest",
    "linestyle.imaging",
    "linestyle.errors",
    "linestyle.strokes",
    "linestyle.strokes.pipeline",
    "linestyle.strokes.coherence",
    "linestyle.usd",
    "linestyle.usd.curves",
]


def _doc(obj) -> str:
    return inspect.cleandoc(inspect.getdoc(obj) or "").strip()


def _signature(obj) -> str:
    try:
        return str(inspect.signature(obj))
    except (TypeError, ValueError):
        return "(...)"


def _public(module) -> list[str]:
    names = getattr(module, "__all__", None)
    if names is None:
        names = [
            n
            for n, v in vars(module).items()
            if not n.startswith("_") and getattr(v, "__module__", None) == module.__name__
        ]
    return sorted(names)


def module_page(name: str) -> str:
    module = importlib.import_module(name)
    out = [f"# `{name}`", "", _doc(module), ""]
    for attr in _public(module):
        try:
            obj = getattr(module, attr)
        except AttributeError:
            continue
        if inspect.ismodule(obj):
            out += [f"## module `{name}.{attr}`", "", (_doc(obj).split("\n\n")[0]), ""]
        elif inspect.isclass(obj):
            out += [f"## class `{attr}{_signature(obj)}`", "", _doc(obj), ""]
            for meth, value in sorted(vars(obj).items()):
                if meth.startswith("_") or not (callable(value) or isinstance(value, property)):
                    continue
                target = value.fget if isinstance(value, property) else value
                sig = "" if isinstance(value, property) else _signature(target)
                doc = _doc(target)
                out += [f"### `{attr}.{meth}{sig}`", "", doc or "(no docstring)", ""]
        elif callable(obj):
            out += [f"## `{attr}{_signature(obj)}`", "", _doc(obj) or "(no docstring)", ""]
        else:
            text = repr(obj)
            if isinstance(obj, Path):  # no machine-specific paths in the reference
                root = Path(importlib.import_module("linestyle").__file__).parent
                try:
                    text = f"<linestyle>/{obj.resolve().relative_to(root.resolve()).as_posix()}"
                except ValueError:
                    text = obj.name
            out += [f"## `{attr}` = `{text}`"[:200], ""]
    return "\n".join(out).rstrip() + "\n"


def build(folder: Path) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    index = [
        "# linestyle API reference",
        "",
        "Built from the docstrings by `make docs` (`docs/api/build.py`); do not edit by hand.",
        "",
    ]
    for name in MODULES:
        page = folder / f"{name}.md"
        page.write_text(module_page(name))
        written.append(page)
        first = _doc(importlib.import_module(name)).split("\n")[0]
        index.append(f"- [`{name}`]({name}.md) — {first}")
    (folder / "index.md").write_text("\n".join(index) + "\n")
    return [folder / "index.md", *written]


if __name__ == "__main__":
    target = Path(sys.argv[1] if len(sys.argv) > 1 else "docs/api")
    for path in build(target):
        print(path)
