#!/usr/bin/env python3
"""Build the linestyle Blender extension zip(s).

    python integrations/blender/build_extension.py -o dist/            # wheels for this platform
    python integrations/blender/build_extension.py -o dist/ --platform linux-x64 --platform windows-x64
    python integrations/blender/build_extension.py -o dist/ --no-wheels  # SDK from a checkout (dev)

The extension's wheels are the linestyle SDK (built from this checkout) and its runtime dependencies
for Blender's Python (3.13), resolved per platform by ``pip download``; ``usd-core`` is never bundled
(Blender's own ``pxr`` is used) and neither is ``numpy`` (Blender ships it). Blender installs the
wheels without resolving dependencies, so the SDK wheel's ``usd-core`` requirement is inert there.
The zip is built and validated by Blender's own ``blender_ext.py build --split-platforms`` (found in
the ``bpy`` module or a Blender install; ``--blender-ext PATH`` to point at it).
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
SOURCE = HERE / "linestyle_blender"
PYTHON_VERSION = "3.13"
NEVER = {"usd-core", "numpy"}  # Blender provides pxr and numpy
# pyrender pins PyOpenGL==3.1.0, which has no wheel: take pyrender alone and its dependencies here
# (PyOpenGL >= 3.1.4 also fixes OSMesa, see docs/DESIGN.md §6).
NO_DEPS = {"pyrender": ["freetype-py", "networkx", "pyglet>=1.4.10,<2", "PyOpenGL>=3.1.4", "six"]}
PLATFORM_TAGS = {
    "linux-x64": ["manylinux_2_28_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64"],
    "linux-arm64": ["manylinux_2_28_aarch64", "manylinux_2_17_aarch64"],
    "macos-arm64": ["macosx_11_0_arm64", "macosx_12_0_arm64", "macosx_14_0_arm64"],
    "macos-x64": ["macosx_10_15_x86_64", "macosx_11_0_x86_64"],
    "windows-x64": ["win_amd64"],
}


# Environment markers are evaluated for the target platform, not the machine building the zip.
MARKER_ENV = {
    "linux-x64": {
        "sys_platform": "linux",
        "platform_system": "Linux",
        "platform_machine": "x86_64",
    },
    "linux-arm64": {
        "sys_platform": "linux",
        "platform_system": "Linux",
        "platform_machine": "aarch64",
    },
    "macos-arm64": {
        "sys_platform": "darwin",
        "platform_system": "Darwin",
        "platform_machine": "arm64",
    },
    "macos-x64": {
        "sys_platform": "darwin",
        "platform_system": "Darwin",
        "platform_machine": "x86_64",
    },
    "windows-x64": {
        "sys_platform": "win32",
        "platform_system": "Windows",
        "platform_machine": "AMD64",
    },
}


def runtime_requirements(platform: str | None = None) -> list[str]:
    """The SDK's runtime dependencies from pyproject.toml, without usd-core and numpy; with
    ``platform``, those whose environment marker holds there (markers stripped)."""
    import tomllib

    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    name = re.compile(r"^\s*([A-Za-z0-9_.\-]+)")
    deps = [d for d in deps if name.match(d).group(1).lower() not in NEVER]
    if platform is None:
        return deps
    try:
        from packaging.markers import Marker
    except ImportError:
        from pip._vendor.packaging.markers import Marker
    env = {
        "python_version": PYTHON_VERSION,
        "python_full_version": PYTHON_VERSION + ".0",
        "implementation_name": "cpython",
        "platform_python_implementation": "CPython",
        "os_name": "nt" if platform.startswith("windows") else "posix",
        **MARKER_ENV[platform],
    }
    out = []
    for dep in deps:
        spec, _, marker = dep.partition(";")
        if not marker.strip() or Marker(marker.strip()).evaluate(env):
            out.append(spec.strip())
    return out


def find_blender_ext() -> Path:
    try:
        import bpy  # noqa: F401  (the PyPI module knows where its scripts are)

        base = Path(bpy.utils.resource_path("LOCAL"))
    except ImportError:
        exe = shutil.which("blender")
        if exe is None:
            raise SystemExit("no bpy module and no blender on PATH; pass --blender-ext") from None
        out = subprocess.run(
            [
                exe,
                "-b",
                "--python-expr",
                "import bpy;print('LOCAL=' + bpy.utils.resource_path('LOCAL'))",
            ],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        base = Path(re.search(r"LOCAL=(.*)", out).group(1).strip())
    path = base / "scripts" / "addons_core" / "bl_pkg" / "cli" / "blender_ext.py"
    if not path.is_file():
        raise SystemExit(f"{path}: Blender's extension builder is not there; pass --blender-ext")
    return path


def download_wheels(folder: Path, platforms: list[str]) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(folder), str(ROOT)],
        check=True,
    )
    name = re.compile(r"^\s*([A-Za-z0-9_.\-]+)")
    for plat in platforms:
        reqs = runtime_requirements(plat)
        alone = [r for r in reqs if name.match(r).group(1).lower() in NO_DEPS]
        rest = [r for r in reqs if r not in alone]
        rest += [d for r in alone for d in NO_DEPS[name.match(r).group(1).lower()]]
        tags = [a for tag in PLATFORM_TAGS[plat] for a in ("--platform", tag)]
        common = [
            sys.executable,
            "-m",
            "pip",
            "download",
            "-q",
            "--only-binary=:all:",
            "--python-version",
            PYTHON_VERSION,
            *tags,
            "-d",
            str(folder),
        ]
        subprocess.run([*common, *rest], check=True)
        if alone:
            subprocess.run([*common, "--no-deps", *alone], check=True)
    for whl in folder.glob("*.whl"):
        dist = whl.name.split("-")[0].lower().replace("_", "-")
        if dist in NEVER:
            whl.unlink()
    return sorted(folder.glob("*.whl"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-o", "--output", type=Path, default=ROOT / "dist")
    ap.add_argument("--platform", action="append", choices=sorted(PLATFORM_TAGS))
    ap.add_argument("--no-wheels", action="store_true", help="no bundled SDK (development build)")
    ap.add_argument("--blender-ext", type=Path, default=None)
    args = ap.parse_args(argv)
    builder = args.blender_ext or find_blender_ext()
    with tempfile.TemporaryDirectory() as tmp:
        stage = Path(tmp) / "linestyle"
        shutil.copytree(SOURCE, stage, ignore=shutil.ignore_patterns("__pycache__"))
        manifest = (stage / "blender_manifest.toml").read_text()
        split = []
        if not args.no_wheels:
            platforms = args.platform or [default_platform()]
            wheels = download_wheels(stage / "wheels", platforms)
            listing = ",\n".join(f'  "./wheels/{w.name}"' for w in wheels)
            plats = ", ".join(f'"{p}"' for p in platforms)
            manifest = manifest.replace(
                "\nlicense =", f"\nplatforms = [{plats}]\nwheels = [\n{listing},\n]\n\nlicense ="
            )
            split = ["--split-platforms"]
        (stage / "blender_manifest.toml").write_text(manifest)
        args.output.mkdir(parents=True, exist_ok=True)
        subprocess.run(
            [
                sys.executable,
                str(builder),
                "build",
                "--source-dir",
                str(stage),
                "--output-dir",
                str(args.output),
                *split,
            ],
            check=True,
        )
    return 0


def default_platform() -> str:
    import platform

    machine = platform.machine().lower()
    arm = machine in ("arm64", "aarch64")
    if sys.platform.startswith("linux"):
        return "linux-arm64" if arm else "linux-x64"
    if sys.platform == "darwin":
        return "macos-arm64" if arm else "macos-x64"
    return "windows-x64"


if __name__ == "__main__":
    sys.exit(main())
