"""``linestyle studio STAGE``: the interactive keyframe studio, served on this machine."""

from __future__ import annotations

import logging
from pathlib import Path

import click

from . import (
    THREADS,
    FiniteFloat,
    camera_option,
    model_option,
    quiet,
    renderer_option,
    subdivide_option,
)

log = logging.getLogger(__name__)


@click.command("studio")
@click.argument("stage", type=click.Path(path_type=Path))
@model_option
@camera_option
@subdivide_option
@click.option("--port", default=8765, show_default=True, type=click.IntRange(0, 65535),
              help="Port to listen on (0: any free port).")  # fmt: skip
@click.option(
    "--host",
    default="127.0.0.1",
    show_default=True,
    help="Address to bind. Anything but a loopback address exposes the studio to the network.",
)
@click.option(
    "--allow-host",
    "allow_hosts",
    multiple=True,
    metavar="NAME",
    help="Another host name the browser may use in the URL (repeatable; DNS-rebinding allow-list).",
)
@click.option(
    "--output",
    "output",
    default=None,
    type=click.Path(file_okay=False, path_type=Path),
    help="Folder for exports and keyframe drawings (default: ./<shot>-studio).",
)
@click.option("--no-browser", is_flag=True, help="Do not open a web browser.")
@click.option(
    "--budget",
    default=10.0,
    show_default=True,
    type=FiniteFloat(0.1, 600),
    help="Seconds of L-BFGS refinement per keyframe.",
)
@click.option("--style", default=None, metavar="PRESET",
              help="Bundle preset for frames before the first keyframe.")  # fmt: skip
@click.option("--size", default=None, metavar="N|WxH",
              help="Resolution of the drawings (default: the sidecar's, else the model's).")  # fmt: skip
@click.option("--stroke-style", "stroke_style", default=None, metavar="NAME",
              help="Stroke style of exports (default: the sidecar's, else the raw drawing).")  # fmt: skip
@renderer_option
@click.option("--threads", default=0, type=THREADS, help="ONNX Runtime threads (0: all cores).")
def studio_command(
    stage, model_path, camera, port, host, allow_hosts, output, no_browser, budget, style,
    renderer, threads, size=None, stroke_style=None, subdivide="auto",
):  # fmt: skip
    """Open STAGE in the studio: draw keyframes over a shading reference and watch the shot update.

    The server binds 127.0.0.1 and prints a URL with a per-launch token; only that URL opens it.
    Keyframes are saved to the shot's sidecar layer (<shot>.linestyle.usda) with "save"; exports go
    to --output. The API is documented in docs/studio-api.md.

    \b
    Examples:
      linestyle studio examples/shots/spot_turntable.usdc --model tests/data/tiny_model
      linestyle studio shot.usdc --port 9000 --no-browser --output out/studio
    """
    try:
        import uvicorn
    except ImportError:
        from ..errors import ConfigError

        raise ConfigError(
            "the studio needs the [studio] extra: pip install 'linestyle[studio]'"
        ) from None
    from ..stage import open_stage
    from ..studio.app import create_app
    from ..studio.security import LOOPBACK_HOSTS
    from . import parse_size_option
    from ._settings import shot_settings

    size = parse_size_option(size) if size else None

    # flag > sidecar > default for model, camera, resolution, stroke style, interpolation and
    # extrapolation (cli/_settings.py, as render does); a missing sidecar model exits 2 before the
    # stage is opened. create_app resolves the rest with the same helper.
    chosen = shot_settings(stage, model=model_path, camera=camera, size=size,
                           stroke_style=stroke_style)  # fmt: skip
    seq = open_stage(stage, camera=camera, subdivide=subdivide)
    model = chosen.load_model(threads=threads or None)
    out = output or Path.cwd() / f"{Path(stage).name.split('.')[0]}-studio"
    # Bind and listen now, on the socket the server will serve: the URL is printed only once a
    # client can connect, and port 0 resolves to the port actually held (Host / Origin checks use it).
    sock = listening_socket(host, port)
    port = sock.getsockname()[1]
    hosts = list(LOOPBACK_HOSTS) + list(allow_hosts)
    loopback = host in ("127.0.0.1", "localhost", "::1")
    if not loopback:
        click.echo(
            f"warning: binding {host} exposes the studio to other machines; the token is the "
            "only guard and the connection is not encrypted",
            err=True,
        )
        if host not in ("0.0.0.0", "::"):
            hosts.append(host)
    app = create_app(
        seq,
        model,
        out,
        port=port,
        hosts=tuple(hosts),
        embed_budget=budget,
        style=style,
        renderer=renderer,
        size=size,
        stroke_style=stroke_style,
        camera=camera,
    )
    shown = "127.0.0.1" if host in ("0.0.0.0", "::") else host
    shown = f"[{shown}]" if ":" in shown else shown
    url = f"http://{shown}:{port}/?token={app.state.token}"
    click.echo(f"linestyle studio: {seq.path} ({len(seq)} frames) with {model.path}")
    click.echo(f"open {url}")
    click.echo("press Ctrl+C to stop", err=True)
    if not no_browser:
        import threading
        import webbrowser

        threading.Timer(1.0, lambda: webbrowser.open(url)).start()
    config = uvicorn.Config(
        app,
        log_level="warning" if quiet() else "info",
        access_log=False,  # the access log would print the token of every request
        server_header=False,
    )
    try:
        uvicorn.Server(config).run(sockets=[sock])
    except KeyboardInterrupt:
        # uvicorn re-raises the Ctrl+C it shut down on: the shutdown was clean (keyframes are in
        # the journal), so exit 0 without click's "Aborted!".
        pass
    finally:
        sock.close()


def listening_socket(host: str, port: int):
    """A TCP socket bound to ``host:port`` and already listening (port 0: any free port).

    Raises OutputError in one line when the address is taken or cannot be bound.
    """
    import socket

    from ..errors import OutputError

    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except socket.gaierror as exc:
        raise OutputError(f"--host {host}: not an address of this machine ({exc})") from None
    family, kind, proto, _, address = infos[0]
    sock = socket.socket(family, kind, proto)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        if family == socket.AF_INET6:
            sock.setsockopt(socket.IPPROTO_IPV6, socket.IPV6_V6ONLY, 1)
        sock.bind(address)
        sock.listen(128)
        sock.set_inheritable(True)
    except OSError as exc:
        sock.close()
        raise OutputError(
            f"{host}:{port}: cannot listen ({exc.strerror or exc}); pick another --port (0: any)"
        ) from None
    return sock


command = studio_command
