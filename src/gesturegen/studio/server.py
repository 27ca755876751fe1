"""Serving the studio with uvicorn, and opening the page in the browser once it is up."""

from __future__ import annotations

import logging
import threading
import time
import webbrowser
from collections.abc import Callable

log = logging.getLogger(__name__)

Ready = Callable[[str, object], None]
"""``on_ready(url, server)``: called once the server listens (``server``: the uvicorn server;
setting its ``should_exit`` stops it)."""


def page_url(host: str, port: int) -> str:
    """The address a browser opens for a server on ``host:port`` (a wildcard host becomes
    localhost)."""
    if host in ("", "0.0.0.0"):
        host = "127.0.0.1"
    elif host == "::":
        host = "::1"
    if ":" in host:
        host = f"[{host}]"
    return f"http://{host}:{port}/"


def _bound_port(server, default: int) -> int:
    """The port the server listens on (the real one when it was started on port 0)."""
    for s in getattr(server, "servers", None) or ():
        for sock in getattr(s, "sockets", None) or ():
            return int(sock.getsockname()[1])
    return default


def run_studio(
    app,
    host: str = "127.0.0.1",
    port: int = 8770,
    *,
    open_browser: bool = True,
    on_ready: Ready | None = None,
    log_level: str = "info",
) -> None:
    """Serve the studio app until interrupted (Ctrl-C) or stopped by ``on_ready``'s server.

    Args:
        app: the app of :func:`~gesturegen.studio.app.create_studio_app`.
        host, port: where to listen (port 0: any free port).
        open_browser: open the page with :func:`webbrowser.open` once the server is up.
        on_ready: called with the page's URL and the uvicorn server once it is up.
        log_level: uvicorn's log level.
    """
    import uvicorn

    config = uvicorn.Config(app, host=host, port=port, lifespan="on", log_level=log_level)
    server = uvicorn.Server(config)

    def when_up() -> None:
        while not server.started:
            if server.should_exit:
                return
            time.sleep(0.05)
        url = page_url(host, _bound_port(server, port))
        log.info("gesturegen studio on %s (Ctrl-C to stop)", url)
        if open_browser:
            try:
                opened = webbrowser.open(url)
            except Exception as exc:  # a broken browser setup must not stop the server
                log.debug("webbrowser.open failed: %s", exc)
                opened = False
            if not opened:
                log.info("no browser could be opened: open %s yourself", url)
        if on_ready is not None:
            on_ready(url, server)

    threading.Thread(target=when_up, name="studio-ready", daemon=True).start()
    server.run()
