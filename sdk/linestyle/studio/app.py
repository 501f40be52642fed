"""The studio's HTTP API (Starlette): JSON for state, PNG for images — see docs/studio-api.md.

``create_app(stage, model, output_dir, token=None, ...)`` returns an ASGI app; ``linestyle studio``
serves it with uvicorn. Every route sits behind :class:`~linestyle.studio.security.SecurityMiddleware`.
"""

from __future__ import annotations

import asyncio
import json
import logging
import mimetypes
import os
from pathlib import Path

from ..errors import LineStyleError, OutputError
from .security import (
    DEFAULT_MAX_BODY,
    LOOPBACK_HOSTS,
    SecurityConfig,
    SecurityMiddleware,
    StudioHTTPError,
    new_token,
)
from .session import DEFAULT_LABEL, StudioSession, encode_png

log = logging.getLogger(__name__)

__all__ = ["STATIC_DIR", "create_app"]

STATIC_DIR = Path(__file__).resolve().parent / "static"
API_VERSION = 1
MAX_WAIT = 30.0  # seconds a long poll may wait


def _json(data, status: int = 200, headers: dict | None = None):
    from starlette.responses import Response

    body = json.dumps(data, default=_default).encode()
    h = {"cache-control": "no-store", **(headers or {})}
    return Response(body, status_code=status, media_type="application/json", headers=h)


def _default(value):
    import numpy as np

    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(type(value).__name__)


def _png(data: bytes, etag: str | None = None, extra: dict | None = None, request=None):
    from starlette.responses import Response

    headers = {"cache-control": "no-cache", **(extra or {})}
    if etag is not None:
        headers["etag"] = etag
        if request is not None and request.headers.get("if-none-match") == etag:
            return Response(status_code=304, headers=headers)
    return Response(data, media_type="image/png", headers=headers)


def _flag(value: str | None) -> bool:
    return str(value).lower() in ("1", "true", "yes", "on")


def _static_files() -> dict[str, Path]:
    """Exact relative names → files under STATIC_DIR (the only files the page may load)."""
    files: dict[str, Path] = {}
    if not STATIC_DIR.is_dir():
        return files
    root = STATIC_DIR.resolve()
    for dirpath, dirnames, filenames in os.walk(root, followlinks=False):
        dirnames[:] = [d for d in dirnames if not d.startswith(".")]
        for name in filenames:
            if name.startswith("."):
                continue
            path = Path(dirpath) / name
            if path.is_symlink():
                continue
            files[path.relative_to(root).as_posix()] = path
    return files


_FALLBACK_PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>linestyle studio</title></head>
<body style="font-family: sans-serif; max-width: 40em; margin: 2em auto">
<h1>linestyle studio</h1>
<p>The studio's web page is not installed in this build (<code>linestyle/studio/static/</code> has
no <code>index.html</code>); the HTTP API is running. See <code>docs/studio-api.md</code>;
<a href="api/shot">api/shot</a> describes the shot.</p>
</body></html>
"""


def create_app(
    stage,
    model,
    output_dir: str | os.PathLike,
    token: str | None = None,
    *,
    port: int | None = None,
    hosts: tuple[str, ...] | list[str] = LOOPBACK_HOSTS,
    max_body: int = DEFAULT_MAX_BODY,
    max_image_side: int = 4096,
    max_image_pixels: int = 4096 * 4096,
    embed_budget: float = 10.0,
    embed_steps: int = 100,
    style: str | None = None,
    renderer: str = "auto",
    warm: bool = True,
    size: tuple[int, int] | None = None,
    stroke_style: str | None = None,
    camera: str | None = None,
):
    """The studio app for one shot and one model.

    Parameters
    ----------
    stage : a :class:`linestyle.Sequence` or the path of a USD shot.
    model : a :class:`linestyle.Model` or the path of a bundle (None: the bundled default).
    output_dir : folder for exports and saved keyframe drawings (created when first written).
    token : the per-launch token (default: a new random one; ``app.state.token``).
    port : the port the server listens on — Host and Origin headers must name it (None: any port).
    hosts : host names allowed in the Host header (DNS-rebinding defence).
    max_body, max_image_side, max_image_pixels : upload limits (bytes; pixels).
    embed_budget, embed_steps : L-BFGS refinement time budget (s) and iterations per keyframe.
    style : bundle preset for frames before the first keyframe (default: the bundle's default).
    warm : draw every frame in the background at start-up.
    size, stroke_style, camera : the shot's settings; None: the sidecar's (``lineStyle:resolution``,
        ``lineStyle:strokeStyle``, ``lineStyle:camera``), else the model's resolution, raw drawings
        and the stage's camera order. The model, interpolation and extrapolation are read from the
        sidecar the same way (:func:`linestyle.cli._settings.shot_settings`, as ``render`` does); a
        sidecar naming a missing model bundle raises BundleError.

    The app's ``state`` holds ``session`` (:class:`StudioSession`), ``token`` and ``config``.
    """
    from starlette.applications import Starlette
    from starlette.concurrency import run_in_threadpool
    from starlette.requests import Request
    from starlette.responses import HTMLResponse, Response, StreamingResponse
    from starlette.routing import Route

    from ..cli._settings import shot_settings

    if not hasattr(stage, "time_codes"):
        from ..stage import open_stage

        stage = open_stage(stage, camera=camera)  # the camera order: flag > sidecar > stage
    # flag > sidecar > default, with the same helper as render and embed
    flag_model = None if model is None or isinstance(model, (str, os.PathLike)) else model
    chosen = shot_settings(
        stage.path,
        model=model if flag_model is None else flag_model.path,
        camera=camera,
        size=size,
        stroke_style=stroke_style,
    )
    model = flag_model or chosen.load_model()
    config = SecurityConfig(
        token=token or new_token(),
        port=port,
        hosts=tuple(hosts),
        max_body=int(max_body),
        max_image_side=int(max_image_side),
        max_image_pixels=int(max_image_pixels),
    )
    session = StudioSession(
        stage,
        model,
        output_dir,
        embed_budget=embed_budget,
        embed_steps=embed_steps,
        style=style,
        renderer=renderer,
        security=config,
        warm=warm,
        size=chosen.size,
        stroke_style=chosen.stroke_style,
        extrapolate=chosen.extrapolate,
        ease=chosen.ease,
    )

    def frame_of(request: Request) -> float:
        return session.frame_time(request.path_params["t"])

    # -- shot and frames -------------------------------------------------------------------
    async def shot(request: Request):
        styles = await run_in_threadpool(session.stroke_styles)
        m = model.manifest
        prov = m.get("provenance", {})
        return _json(
            {
                "api": API_VERSION,
                "shot": Path(str(stage.path)).name,
                "frames": session.times,
                "first": session.times[0],
                "last": session.times[-1],
                "fps": stage.fps,
                "resolution": list(session.size),  # the drawings the page shows and uploads
                "delivery_resolution": list(session.delivery_size),  # exports and saves
                "camera": getattr(stage, "camera_path", None),
                "keyframes": session.keyframe_list(),
                "line_sets": session.line_set_names,
                "line_set": session.active_set_name,
                "presets": sorted(model.presets),
                "default_preset": session.style_name,
                "stroke_styles": list(styles),
                "stroke_style": session.stroke_style,
                "interpolation": "ease" if session.ease else "linear",
                "extrapolation": session.extrapolate,
                "channels": list(model.channels),
                "npr_label": {"default": DEFAULT_LABEL, "pattern": "sc{0-3}-rv{0-3}-ar{0-3}"},
                "model": {
                    "name": Path(str(model.path)).name,
                    "config": prov.get("config_name"),
                    "resolution": model.resolution,
                    "z_dim": model.z_dim,
                    "gradient": model.has_gradient,
                },
                "embedding": {"time_budget": session.embed_budget, "steps": session.embed_steps},
                "limits": {
                    "max_upload_bytes": config.max_body,
                    "max_image_side": config.max_image_side,
                    "max_image_pixels": config.max_image_pixels,
                },
                "export_kinds": ["png", "gif", "svg"],
                "version": session.version,
                "unsaved": session.unsaved(),
                "restored": session.restored,
                "notices": list(session.notices),
                "drafts": session.draft_times(),
            }
        )

    async def shading(request: Request):
        t = frame_of(request)
        data = await run_in_threadpool(lambda: encode_png(session.shading(t)))
        return _png(data, extra={"cache-control": "max-age=3600"})

    async def map_png(request: Request):
        t = frame_of(request)
        channel = request.path_params["channel"]
        data = await run_in_threadpool(lambda: encode_png(session.map_preview(t, channel)))
        return _png(data, extra={"cache-control": "max-age=3600"})

    async def npr_png(request: Request):
        from .session import encode_drawing

        t = frame_of(request)
        label = request.query_params.get("label", DEFAULT_LABEL)
        transparent = _flag(request.query_params.get("transparent"))
        data = await run_in_threadpool(lambda: encode_drawing(session.npr(t, label), transparent))
        return _png(data, extra={"cache-control": "max-age=3600"})

    async def drawing_png(request: Request):
        t = frame_of(request)
        transparent = _flag(request.query_params.get("transparent"))
        style = request.query_params.get("stroke_style") or None
        data, version, stage_name = await run_in_threadpool(
            session.drawing_png, t, transparent, style
        )
        variant = ("-a" if transparent else "") + (f"-{style}" if style else "")
        etag = f'"f{t:g}-v{version}{variant}"'
        return _png(
            data,
            etag,
            {"x-linestyle-version": str(version), "x-linestyle-stage": stage_name},
            request,
        )

    async def frames_status(request: Request):
        since = _int_param(request, "since", 0)
        wait = min(max(_float_param(request, "wait", 0.0), 0.0), MAX_WAIT)
        if wait > 0:
            deadline = asyncio.get_running_loop().time() + wait
            while session.version <= since and asyncio.get_running_loop().time() < deadline:
                await asyncio.sleep(0.05)
        return _json(session.status(since))

    async def events(request: Request):
        """Server-sent events: ``frames`` (changed frames) and ``jobs`` (active jobs)."""
        since = _int_param(request, "since", 0)
        timeout = min(max(_float_param(request, "timeout", 0.0), 0.0), 3600.0)

        async def stream():
            nonlocal since
            loop = asyncio.get_running_loop()
            end = loop.time() + timeout if timeout else None
            last_jobs = None
            yield b"retry: 1000\n\n"
            while end is None or loop.time() < end:
                if await request.is_disconnected():
                    break
                status = session.status(since)
                if status["frames"]:
                    payload = {"version": status["version"], "frames": status["frames"]}
                    yield f"event: frames\ndata: {json.dumps(payload)}\n\n".encode()
                    since = status["version"]
                jobs = json.dumps(status["jobs"], default=_default)
                if jobs != last_jobs:
                    yield f"event: jobs\ndata: {jobs}\n\n".encode()
                    last_jobs = jobs
                await asyncio.sleep(0.1)

        return StreamingResponse(
            stream(), media_type="text/event-stream", headers={"cache-control": "no-store"}
        )

    # -- keyframes -----------------------------------------------------------------------
    async def list_keyframes(request: Request):
        return _json({"keyframes": session.keyframe_list(), "unsaved": session.unsaved()})

    async def _upload(request: Request, need_frame: bool):
        ctype = request.headers.get("content-type", "")
        if not ctype.startswith("multipart/form-data"):
            raise StudioHTTPError(
                415, "send the drawing as multipart/form-data (fields: frame, drawing)"
            )
        try:
            form = await request.form(max_files=1, max_fields=8, max_part_size=config.max_body)
        except StudioHTTPError:
            raise
        except Exception as exc:  # multipart parse errors
            if type(exc).__name__ == "_BodyTooLarge":
                raise
            raise StudioHTTPError(400, f"malformed multipart upload ({exc})") from None
        try:
            upload = form.get("drawing")
            if upload is None or isinstance(upload, str):
                raise StudioHTTPError(400, "the upload has no 'drawing' file field (a PNG)")
            data = await upload.read()
            frame_text = form.get("frame")
            refine = form.get("refine")
        finally:
            await form.close()
        t = None
        if need_frame:
            if frame_text is None or not isinstance(frame_text, str):
                raise StudioHTTPError(400, "the upload has no 'frame' field (a frame number)")
            t = session.frame_time(frame_text, status=400)
        refine = True if refine is None else _flag(refine)
        drawing = await run_in_threadpool(session.read_upload, data)
        return t, drawing, refine

    async def add_keyframe(request: Request):
        t, drawing, refine = await _upload(request, need_frame=True)
        job = await run_in_threadpool(session.add_keyframe, t, drawing, refine, False)
        return _json({"job": job.to_dict(), "keyframe": _key(t)}, status=202)

    async def replace_keyframe(request: Request):
        t = frame_of(request)
        if t not in session.records:
            raise StudioHTTPError(404, f"no keyframe at frame {t:g} to replace")
        _, drawing, refine = await _upload(request, need_frame=False)
        job = await run_in_threadpool(session.add_keyframe, t, drawing, refine, True)
        return _json({"job": job.to_dict(), "keyframe": _key(t)}, status=202)

    async def delete_keyframe(request: Request):
        t = frame_of(request)
        job = await run_in_threadpool(session.delete_keyframe, t)
        return _json({"job": job.to_dict(), "deleted": t, "undo": f"api/keyframes/{t:g}/restore"},
                     status=202)  # fmt: skip

    async def restore_keyframe(request: Request):
        t = frame_of(request)
        job = await run_in_threadpool(session.restore_keyframe, t)
        return _json({"job": job.to_dict(), "keyframe": _key(t)}, status=202)

    async def compare_keyframe(request: Request):
        t = frame_of(request)
        info, _ = await run_in_threadpool(session.compare, t)
        return _json(info)

    async def dropped_png(request: Request):
        import numpy as np

        t = frame_of(request)
        _, dropped = await run_in_threadpool(session.compare, t)
        rgba = np.zeros(dropped.shape + (4,), np.uint8)
        rgba[dropped] = (214, 40, 40, 255)
        return _png(encode_png(rgba))

    # -- drafts (the sheet of a frame that is not a keyframe yet) ------------------------------
    async def list_drafts(request: Request):
        return _json({"drafts": session.draft_times()})

    async def get_draft(request: Request):
        t = frame_of(request)
        return _png(await run_in_threadpool(session.draft, t))

    async def put_draft(request: Request):
        t = frame_of(request)
        if not request.headers.get("content-type", "").startswith("image/png"):
            raise StudioHTTPError(415, "send the draft as the request body, Content-Type image/png")
        data = await request.body()
        await run_in_threadpool(session.put_draft, t, data)
        return _json({"draft": t})

    async def delete_draft(request: Request):
        t = frame_of(request)
        return _json({"draft": t, "deleted": await run_in_threadpool(session.drop_draft, t)})

    async def refine_keyframe(request: Request):
        t = frame_of(request)
        job = session.refine_keyframe(t)
        return _json({"job": job.to_dict(), "keyframe": _key(t)}, status=202)

    async def key_drawing(request: Request):
        from .session import encode_drawing

        t = frame_of(request)
        transparent = _flag(request.query_params.get("transparent"))
        data = encode_drawing(session.key_drawing(t), transparent)
        return _png(data)

    def _key(t: float) -> dict | None:
        with session.lock:
            rec = session.records.get(t)
            return rec.to_dict() if rec is not None else None

    # -- jobs ------------------------------------------------------------------------------
    def job_of(request: Request):
        job_id = request.path_params["job"]
        job = session.jobs.get(job_id) if len(job_id) <= 64 else None
        if job is None:
            raise StudioHTTPError(404, f"no job {job_id[:64]!r}")
        return job

    async def list_jobs(request: Request):
        active = _flag(request.query_params.get("active"))
        return _json({"jobs": [j.to_dict() for j in session.jobs.list(active_only=active)]})

    async def get_job(request: Request):
        return _json(job_of(request).to_dict())

    async def cancel_job(request: Request):
        job = job_of(request)
        session.jobs.cancel(job.id)
        return _json(job.to_dict())

    def export_files(job) -> list[Path]:
        files = (job.result or {}).get("files") if job.kind == "export" else None
        if not files:
            raise StudioHTTPError(404, f"job {job.id} has no files (not a finished export)")
        return [session.output_dir / f for f in files]  # names the server chose and recorded

    async def job_archive(request: Request):
        """Every file of an export job in one ZIP (stored: PNG and GIF are compressed already)."""
        import tempfile
        import zipfile

        job = job_of(request)
        paths = export_files(job)
        stem = Path((job.result or {}).get("files")[0]).parts[0].split(".")[0]

        def build():
            spool = tempfile.SpooledTemporaryFile(max_size=64 * 1024 * 1024)
            with zipfile.ZipFile(spool, "w") as zf:
                for path in paths:
                    kind = zipfile.ZIP_DEFLATED if path.suffix == ".svg" else zipfile.ZIP_STORED
                    zf.write(path, path.relative_to(session.output_dir).as_posix(), kind)
            spool.seek(0)
            return spool

        spool = await run_in_threadpool(build)

        def chunks():
            try:
                while block := spool.read(1 << 20):
                    yield block
            finally:
                spool.close()

        return StreamingResponse(
            chunks(),
            media_type="application/zip",
            headers={"content-disposition": f'attachment; filename="{stem}.zip"',
                     "cache-control": "no-store"},
        )  # fmt: skip

    async def job_file(request: Request):
        job = job_of(request)
        files = (job.result or {}).get("files") if job.kind == "export" else None
        try:
            n = int(request.path_params["n"])
        except ValueError:
            n = -1
        if not files or not 0 <= n < len(files):
            raise StudioHTTPError(404, f"job {job.id} has no file #{request.path_params['n']}")
        path = session.output_dir / files[n]  # a name the server chose and recorded
        media = mimetypes.guess_type(path.name)[0] or "application/octet-stream"
        if path.suffix == ".svg":
            media = "image/svg+xml"
        data = await run_in_threadpool(path.read_bytes)
        return Response(
            data,
            media_type=media,
            headers={"content-disposition": f'attachment; filename="{path.name}"'},
        )

    # -- export and save ----------------------------------------------------------------------
    async def export(request: Request):
        body = await _json_body(request)
        kind = body.get("kind")
        stroke_style = body.get("stroke_style") or None
        if not isinstance(kind, str):
            raise StudioHTTPError(400, 'give the export kind: {"kind": "png" | "gif" | "svg"}')
        if stroke_style is not None and not isinstance(stroke_style, str):
            raise StudioHTTPError(400, "stroke_style must be a style name")
        job = await run_in_threadpool(session.export, kind, stroke_style)
        return _json({"job": job.to_dict()}, status=202)

    async def select_line_set(request: Request):
        body = await _json_body(request)
        name = body.get("name")
        if not isinstance(name, str) or not name:
            raise StudioHTTPError(400, 'give the line set: {"name": "hero"} ("default": the rest)')
        job = await run_in_threadpool(session.select_line_set, name)
        return _json(
            {
                "line_set": session.active_set_name,
                "keyframes": session.keyframe_list(),
                "job": job.to_dict(),
            },
            status=202,
        )

    async def save(request: Request):
        result = await run_in_threadpool(session.save)
        return _json(result)

    # -- the page ------------------------------------------------------------------------------
    async def index(request: Request):
        page = _static_files().get("index.html")
        if page is None:
            return HTMLResponse(_FALLBACK_PAGE, headers={"cache-control": "no-store"})
        return Response(
            page.read_bytes(), media_type="text/html", headers={"cache-control": "no-store"}
        )

    async def static(request: Request):
        name = request.path_params["name"]
        path = _static_files().get(name)  # exact-name lookup; the client's text is never a path
        if path is None:
            raise StudioHTTPError(404, f"no static file {name[:80]!r}")
        media = mimetypes.guess_type(path.name)[0] or "application/octet-stream"
        if path.suffix in (".js", ".mjs"):
            media = "text/javascript"
        return Response(path.read_bytes(), media_type=media, headers={"cache-control": "no-cache"})

    routes = [
        Route("/", index, methods=["GET"]),
        Route("/static/{name:path}", static, methods=["GET"]),
        Route("/api/shot", shot, methods=["GET"]),
        Route("/api/frame/{t}/shading.png", shading, methods=["GET"]),
        Route("/api/frame/{t}/maps/{channel}.png", map_png, methods=["GET"]),
        Route("/api/frame/{t}/npr.png", npr_png, methods=["GET"]),
        Route("/api/frame/{t}/drawing.png", drawing_png, methods=["GET"]),
        Route("/api/frames/status", frames_status, methods=["GET"]),
        Route("/api/events", events, methods=["GET"]),
        Route("/api/keyframes", list_keyframes, methods=["GET"]),
        Route("/api/keyframes", add_keyframe, methods=["POST"]),
        Route("/api/keyframes/{t}", replace_keyframe, methods=["PUT"]),
        Route("/api/keyframes/{t}", delete_keyframe, methods=["DELETE"]),
        Route("/api/keyframes/{t}/drawing.png", key_drawing, methods=["GET"]),
        Route("/api/keyframes/{t}/refine", refine_keyframe, methods=["POST"]),
        Route("/api/keyframes/{t}/restore", restore_keyframe, methods=["POST"]),
        Route("/api/keyframes/{t}/compare", compare_keyframe, methods=["GET"]),
        Route("/api/keyframes/{t}/dropped.png", dropped_png, methods=["GET"]),
        Route("/api/drafts", list_drafts, methods=["GET"]),
        Route("/api/drafts/{t}", get_draft, methods=["GET"]),
        Route("/api/drafts/{t}", put_draft, methods=["PUT"]),
        Route("/api/drafts/{t}", delete_draft, methods=["DELETE"]),
        Route("/api/jobs/{job}/archive.zip", job_archive, methods=["GET"]),
        Route("/api/jobs", list_jobs, methods=["GET"]),
        Route("/api/jobs/{job}", get_job, methods=["GET"]),
        Route("/api/jobs/{job}/cancel", cancel_job, methods=["POST"]),
        Route("/api/jobs/{job}/files/{n}", job_file, methods=["GET"]),
        Route("/api/export", export, methods=["POST"]),
        Route("/api/save", save, methods=["POST"]),
        Route("/api/line-set", select_line_set, methods=["POST"]),
    ]

    async def http_error(request, exc: StudioHTTPError):
        return _json({"error": str(exc)}, status=exc.status, headers=exc.headers)

    async def user_error(request, exc: LineStyleError):
        # An output that cannot be written (disk full, read-only folder) is the server's storage,
        # not the request: 507 Insufficient Storage, with the one-line reason.
        status = 507 if isinstance(exc, OutputError) else 400
        return _json({"error": str(exc)}, status=status)

    async def not_found(request, exc):
        from starlette.exceptions import HTTPException

        status = exc.status_code if isinstance(exc, HTTPException) else 404
        detail = exc.detail if isinstance(exc, HTTPException) else "not found"
        return _json({"error": detail}, status=status)

    from contextlib import asynccontextmanager

    @asynccontextmanager
    async def lifespan(app):
        try:
            yield
        finally:
            session.close()

    from starlette.exceptions import HTTPException
    from starlette.middleware import Middleware

    app = Starlette(
        routes=routes,
        middleware=[Middleware(SecurityMiddleware, config=config)],
        exception_handlers={
            StudioHTTPError: http_error,
            LineStyleError: user_error,
            HTTPException: not_found,
        },
        lifespan=lifespan,
    )
    app.state.session = session
    app.state.token = config.token
    app.state.config = config
    return app


def _int_param(request, name: str, default: int) -> int:
    value = request.query_params.get(name)
    if value is None:
        return default
    try:
        return int(value)
    except ValueError:
        raise StudioHTTPError(
            400, f"query parameter {name}={value[:20]!r} is not an integer"
        ) from None


def _float_param(request, name: str, default: float) -> float:
    value = request.query_params.get(name)
    if value is None:
        return default
    try:
        out = float(value)
    except ValueError:
        raise StudioHTTPError(
            400, f"query parameter {name}={value[:20]!r} is not a number"
        ) from None
    if out != out or out in (float("inf"), float("-inf")):
        raise StudioHTTPError(400, f"query parameter {name} must be finite")
    return out


class _BadBody(LineStyleError):
    """A request body that is not a small JSON document (answered 400)."""


async def _json_body(request) -> dict:
    ctype = request.headers.get("content-type", "")
    raw = await request.body()
    if not raw:
        return {}
    if not ctype.startswith("application/json"):
        raise StudioHTTPError(415, "send a JSON body (Content-Type: application/json)")
    from ..jsonio import parse_json

    # Depth-limited: a deeply nested body is a 400, never a RecursionError (500).
    body = parse_json(raw, "request body", _BadBody, max_depth=32, advice="send a flat JSON object")
    if not isinstance(body, dict):
        raise StudioHTTPError(400, "the request body must be a JSON object")
    return body
