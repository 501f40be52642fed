"""Build hook: refuse to build a wheel without the USD schema plugin (all metadata is in pyproject.toml).

``sdk/linestyle/usd_plugin`` is a real folder; a checkout that lost it (or replaced it by a symlink
text file, as Git for Windows does with ``core.symlinks=false``) would build a wheel whose sidecars
cannot register ``LineStyleAPI``. Fail loudly instead.
"""

from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

PLUGIN = Path(__file__).resolve().parent / "sdk" / "linestyle" / "usd_plugin"
REQUIRED = ("plugInfo.json", "schema.usda", "generatedSchema.usda")


def check_plugin(folder: Path = PLUGIN) -> None:
    missing = [name for name in REQUIRED if not (folder / name).is_file()]
    if not folder.is_dir() or folder.is_symlink() or missing:
        raise SystemExit(
            f"error: {folder} must be a real folder holding {', '.join(REQUIRED)} "
            f"(missing: {', '.join(missing) or 'the folder itself'}); restore it from git "
            "before building the wheel"
        )


class CheckedBuildPy(build_py):
    def run(self):
        check_plugin()
        super().run()


setup(cmdclass={"build_py": CheckedBuildPy})
