"""The studio: a local web server for interactive keyframe authoring (paper §5, supp. Fig. 3).

``linestyle studio shot.usdc`` opens the shot with a model, prints a URL with a per-launch token and
serves a JSON + PNG API (docs/studio-api.md) and the page in ``static/``. The artist draws over a
shading reference, adds the drawing as a keyframe, and the shot updates progressively: StyleNet's
code first (the edited frame back in well under a second), then the L-BFGS-refined code.

>>> from linestyle.studio import create_app                       # doctest: +SKIP
>>> app = create_app("shot.usdc", "bundle/", "out/studio")        # doctest: +SKIP
>>> app.state.token                                                # doctest: +SKIP

Modules: :mod:`.app` (routes), :mod:`.session` (frames, keyframes, progressive update, export),
:mod:`.jobs` (background jobs, cancellation), :mod:`.security` (token, Host / Origin checks,
upload limits). Needs the ``[studio]`` extra (starlette, uvicorn, python-multipart).
"""

from __future__ import annotations

__all__ = ["create_app", "StudioSession", "JobManager", "SecurityConfig"]


def __getattr__(name: str):
    if name == "create_app":
        from .app import create_app

        return create_app
    if name == "StudioSession":
        from .session import StudioSession

        return StudioSession
    if name == "JobManager":
        from .jobs import JobManager

        return JobManager
    if name == "SecurityConfig":
        from .security import SecurityConfig

        return SecurityConfig
    raise AttributeError(f"module 'linestyle.studio' has no attribute {name!r}")
