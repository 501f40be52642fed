"""The studio's guard: a local server that only the person who launched it can drive.

Threats, and what stops each (docs/studio-api.md, "Security"):

- **Other machines** — the server binds 127.0.0.1 unless told otherwise.
- **Other local users and web pages** — a per-launch token (``secrets.token_urlsafe``) is printed
  in the URL and required on every request: ``?token=``, ``Authorization: Bearer``, or
  ``X-LineStyle-Token``. Opening the page with ``?token=`` also sets an HttpOnly, SameSite=Strict
  cookie so the page's own static files and ``<img>`` loads work; the cookie is accepted for GET/HEAD
  only — a state-changing request must carry the token itself, so a forged cross-site form cannot.
- **DNS rebinding** — a page on ``evil.example`` whose name re-resolves to 127.0.0.1 sends
  ``Host: evil.example``: the Host header must be on an allow-list (loopback names + the bound host).
- **Cross-site requests** — a request with a foreign ``Origin`` (or ``Sec-Fetch-Site: cross-site``)
  is refused; state-changing requests also refuse ``Origin: null``. No CORS headers are ever sent.
- **Files** — no path from the client is used as a file path: frames are numbers, channels and labels
  come from fixed sets, static files are looked up by exact name in a listing of the package's
  ``static/`` folder, exports are named by the server.
- **Resource abuse** — request bodies over ``max_body`` bytes are refused (by ``Content-Length`` and
  while streaming), images over ``max_image_side`` / ``max_image_pixels`` are refused from their
  header, before any pixel is decoded.
"""

from __future__ import annotations

import hmac
import io
import json
import secrets
from dataclasses import dataclass, field
from urllib.parse import parse_qs, urlsplit

from ..errors import LineStyleError

__all__ = [
    "LOOPBACK_HOSTS",
    "SecurityConfig",
    "SecurityMiddleware",
    "StudioHTTPError",
    "decode_image",
    "new_token",
]

LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "[::1]")
SAFE_METHODS = ("GET", "HEAD", "OPTIONS")
TOKEN_HEADER = "x-linestyle-token"
DEFAULT_MAX_BODY = 8 * 1024 * 1024  # bytes of one request body (a drawing upload)
DEFAULT_MAX_IMAGE_SIDE = 4096  # pixels per side of an uploaded drawing
DEFAULT_MAX_IMAGE_PIXELS = 4096 * 4096
IMAGE_FORMATS = ("PNG", "JPEG", "WEBP")


class StudioHTTPError(LineStyleError):
    """An API error with its HTTP status (the message is the JSON ``error``)."""

    def __init__(self, status: int, message: str, headers: dict | None = None):
        super().__init__(message)
        self.status = int(status)
        self.headers = dict(headers or {})


def new_token() -> str:
    """A fresh per-launch token (32 URL-safe characters, 192 bits)."""
    return secrets.token_urlsafe(24)


@dataclass
class SecurityConfig:
    """What the guard allows.

    token : the per-launch token.
    port : the port the server listens on (Host / Origin must name it); None accepts any port.
    hosts : host names (without port) allowed in ``Host``; default the loopback names.
    max_body, max_image_side, max_image_pixels : upload limits.
    """

    token: str
    port: int | None = None
    hosts: tuple[str, ...] = LOOPBACK_HOSTS
    max_body: int = DEFAULT_MAX_BODY
    max_image_side: int = DEFAULT_MAX_IMAGE_SIDE
    max_image_pixels: int = DEFAULT_MAX_IMAGE_PIXELS
    extra_origins: tuple[str, ...] = field(default_factory=tuple)

    @property
    def cookie_name(self) -> str:
        # Cookies are not port-isolated: name it by port so two studios do not clobber each other.
        return f"linestyle_token_{self.port}" if self.port else "linestyle_token"

    def host_allowed(self, host: str | None) -> bool:
        if not host:
            return False
        host = host.strip().lower()
        name, port = _split_host(host)
        if name not in {h.lower() for h in self.hosts}:
            return False
        if port is None or self.port is None:
            return True
        return port == self.port

    def origin_allowed(self, origin: str) -> bool:
        origin = origin.strip().lower()
        if origin in {o.lower() for o in self.extra_origins}:
            return True
        try:
            parts = urlsplit(origin)
        except ValueError:
            return False
        if parts.scheme not in ("http", "https") or parts.path not in ("", "/"):
            return False
        return self.host_allowed(parts.netloc)

    def token_ok(self, candidate: str | None) -> bool:
        if not candidate:
            return False
        return hmac.compare_digest(candidate.encode("utf-8", "replace"), self.token.encode())


def _split_host(host: str) -> tuple[str, int | None]:
    """``"127.0.0.1:8765"`` → ("127.0.0.1", 8765); ``"[::1]:80"`` → ("[::1]", 80)."""
    if host.startswith("["):
        end = host.find("]")
        if end < 0:
            return host, None
        name, rest = host[: end + 1], host[end + 1 :]
        if rest.startswith(":") and rest[1:].isdigit():
            return name, int(rest[1:])
        return name, None if not rest else -1
    if host.count(":") == 1:
        name, port = host.split(":")
        return name, int(port) if port.isdigit() else -1
    return host, None


class _BodyTooLarge(Exception):
    pass


def _json_response(status: int, message: str, headers: dict | None = None):
    body = json.dumps({"error": message}).encode()
    raw = [
        (b"content-type", b"application/json"),
        (b"content-length", str(len(body)).encode()),
        (b"cache-control", b"no-store"),
        (b"x-content-type-options", b"nosniff"),
    ]
    for k, v in (headers or {}).items():
        raw.append((k.lower().encode(), v.encode()))
    return {"type": "http.response.start", "status": status, "headers": raw}, {
        "type": "http.response.body",
        "body": body,
    }


def _is_navigation(scope) -> bool:
    """A browser loading a page (not the page's own fetches)."""
    if scope.get("method", "GET").upper() != "GET":
        return False
    headers = {
        k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope.get("headers", [])
    }
    mode = headers.get("sec-fetch-mode")
    if mode is not None:
        return mode == "navigate"
    return "text/html" in headers.get("accept", "")


def _html_response(status: int, message: str, headers: dict | None = None):
    import html

    page = (
        '<!doctype html><html lang="en"><head><meta charset="utf-8">'
        '<meta name="referrer" content="no-referrer"><title>linestyle studio</title></head>'
        '<body style="font: 16px system-ui, sans-serif; max-width: 42em; margin: 3em auto; '
        'color: #1d1b18"><h1 style="font-size: 20px">linestyle studio</h1>'
        f'<p role="alert">{html.escape(message)}.</p><p style="color: #55504a">Each start of '
        "<code>linestyle studio</code> prints a new address ending in <code>?token=…</code>; "
        "only that address opens the studio.</p></body></html>"
    ).encode()
    raw = [
        (b"content-type", b"text/html; charset=utf-8"),
        (b"content-length", str(len(page)).encode()),
        (b"cache-control", b"no-store"),
        (b"x-content-type-options", b"nosniff"),
        (b"x-frame-options", b"DENY"),
        (b"referrer-policy", b"no-referrer"),
        (b"content-security-policy", b"default-src 'none'; style-src 'unsafe-inline'"),
    ]
    for k, v in (headers or {}).items():
        raw.append((k.lower().encode(), v.encode()))
    return {"type": "http.response.start", "status": status, "headers": raw}, {
        "type": "http.response.body",
        "body": page,
    }


# Sent with every response: no framing (clickjacking), no referrer (the token is in the URL), no
# MIME sniffing; the page may only load its own scripts and images.
SECURITY_HEADERS = (
    (b"x-content-type-options", b"nosniff"),
    (b"x-frame-options", b"DENY"),
    (b"referrer-policy", b"no-referrer"),
    (b"cross-origin-resource-policy", b"same-origin"),
    (
        b"content-security-policy",
        b"default-src 'self'; img-src 'self' data: blob:; style-src 'self' 'unsafe-inline'; "
        b"connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'self'",
    ),
)


class SecurityMiddleware:
    """ASGI middleware enforcing :class:`SecurityConfig` on every HTTP request (and refusing
    websockets, which the studio does not use)."""

    def __init__(self, app, config: SecurityConfig):
        self.app = app
        self.config = config

    async def __call__(self, scope, receive, send):
        if scope["type"] == "lifespan":
            await self.app(scope, receive, send)
            return
        if scope["type"] != "http":  # websockets: not served
            await send({"type": "websocket.close", "code": 1008})
            return
        refusal = self._check(scope)
        if refusal is not None:
            # A browser opening an address (an old tab's URL after a restart) gets a page that
            # says what to do; API clients get JSON. Same status either way.
            respond = _html_response if _is_navigation(scope) else _json_response
            start, body = respond(*refusal)
            await send(start)
            await send(body)
            return

        limit = self.config.max_body
        received = 0
        started = False

        async def limited_receive():
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    raise _BodyTooLarge()
            return message

        async def guarded_send(message):
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
                headers = list(message.get("headers", []))
                names = {k.lower() for k, _ in headers}
                headers += [(k, v) for k, v in SECURITY_HEADERS if k not in names]
                cookie = scope.get("linestyle.set_cookie")
                if cookie:
                    headers.append((b"set-cookie", cookie.encode()))
                message = {**message, "headers": headers}
            await send(message)

        try:
            await self.app(scope, limited_receive, guarded_send)
        except _BodyTooLarge:
            if started:
                raise
            start, body = _json_response(413, self._too_large())
            await send(start)
            await send(body)

    def _too_large(self) -> str:
        return (
            f"request body is larger than {self.config.max_body} bytes; upload a smaller "
            "drawing (PNG at the model's resolution is plenty)"
        )

    def _check(self, scope) -> tuple[int, str, dict | None] | None:
        """None if the request may proceed, else (status, message, headers)."""
        cfg = self.config
        headers = {}
        for k, v in scope.get("headers", []):
            headers.setdefault(k.decode("latin-1").lower(), v.decode("latin-1"))
        method = scope.get("method", "GET").upper()
        host = headers.get("host")
        if not cfg.host_allowed(host):
            return (
                403,
                f"host {host!r} is not allowed; open the studio at http://127.0.0.1:"
                f"{cfg.port or '<port>'}/ (the URL the server printed)",
                None,
            )
        origin = headers.get("origin")
        if origin is not None:
            if origin.strip().lower() == "null":
                if method not in SAFE_METHODS:
                    return 403, "requests from an opaque origin ('null') are not allowed", None
            elif not cfg.origin_allowed(origin):
                return 403, f"origin {origin!r} is not allowed to use this studio", None
        if headers.get("sec-fetch-site") == "cross-site":
            return 403, "cross-site requests are not allowed", None
        length = headers.get("content-length")
        if length is not None:
            try:
                too_big = int(length) > cfg.max_body
            except ValueError:
                return 400, "bad Content-Length", None
            if too_big:
                return 413, self._too_large(), None

        query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
        query_token = (query.get("token") or [None])[0]
        header_token = headers.get(TOKEN_HEADER)
        auth = headers.get("authorization", "")
        bearer = auth[7:].strip() if auth[:7].lower() == "bearer " else None
        cookie_token = _cookie(headers.get("cookie", ""), cfg.cookie_name)
        explicit = [t for t in (query_token, header_token, bearer) if t]
        # The cookie only stands in for a missing token: a stale one (from the previous launch on
        # this port) next to the right explicit token is ignored, and replaced below.
        cookie_ok = cookie_token and method in SAFE_METHODS
        candidates = explicit or ([cookie_token] if cookie_ok else [])
        if not candidates:
            hint = (
                "a state-changing request must send the token in the X-LineStyle-Token header"
                if cookie_token
                else "open the URL the studio printed (it ends in ?token=...)"
            )
            return 401, f"missing token; {hint}", {"www-authenticate": "Bearer"}
        if not all(cfg.token_ok(t) for t in candidates):
            return (
                403,
                "wrong token: the studio was restarted or this is an old link; open the URL the "
                "studio printed when it started (it ends in ?token=...)",
                None,
            )
        if query_token and method in SAFE_METHODS and query_token != cookie_token:
            scope["linestyle.set_cookie"] = (
                f"{cfg.cookie_name}={cfg.token}; HttpOnly; SameSite=Strict; Path=/"
            )
        return None


def _cookie(header: str, name: str) -> str | None:
    for part in header.split(";"):
        key, _, value = part.strip().partition("=")
        if key == name:
            return value or None
    return None


def decode_image(data: bytes, config: SecurityConfig):
    """Open uploaded bytes as a PIL image after checking the format and size from its header.

    Raises StudioHTTPError 400 (not an image / not PNG, JPEG or WebP / truncated) or 413 (too large).
    """
    from PIL import Image, UnidentifiedImageError

    if not data:
        raise StudioHTTPError(400, "the drawing file is empty; upload a PNG")
    try:
        img = Image.open(io.BytesIO(data))
    except Image.DecompressionBombError:
        raise StudioHTTPError(
            413, f"the drawing has more pixels than {config.max_image_pixels}; upload a smaller one"
        ) from None
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError, EOFError):
        raise StudioHTTPError(
            400, "the upload is not a readable image; upload a PNG (or JPEG / WebP)"
        ) from None
    if img.format not in IMAGE_FORMATS:
        raise StudioHTTPError(
            400, f"{img.format} images are not accepted; upload a PNG (or JPEG / WebP)"
        )
    width, height = img.size
    side, pixels = config.max_image_side, config.max_image_pixels
    if width > side or height > side or width * height > pixels:
        raise StudioHTTPError(
            413,
            f"the drawing is {width}x{height} pixels; the limit is {side} per side and "
            f"{pixels} pixels in all",
        )
    if width == 0 or height == 0:
        raise StudioHTTPError(400, "the drawing has no pixels")
    try:
        img.load()
    except (OSError, ValueError, SyntaxError, EOFError, Image.DecompressionBombError):
        raise StudioHTTPError(
            400, "the image cannot be decoded (truncated or corrupt); save it again as PNG"
        ) from None
    return img
