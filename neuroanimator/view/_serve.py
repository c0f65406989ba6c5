"""`serve`: the viewer page on localhost, until Ctrl-C."""

from __future__ import annotations

import functools
import http.server
import threading
from pathlib import Path

from .._errors import NeuroAnimatorError


class _Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, format, *args):  # one line per request would bury the address
        pass


def server(page: str | Path, *, port: int = 8000, host: str = "127.0.0.1") -> http.server.ThreadingHTTPServer:
    """A server of `page`'s folder on `host:port` (0: any free port), not yet serving."""
    page = Path(page)
    handler = functools.partial(_Quiet, directory=str(page.parent))
    try:
        return http.server.ThreadingHTTPServer((host, port), handler)
    except OSError as e:
        raise NeuroAnimatorError(f"cannot serve on {host}:{port}: {e.strerror or e}") from None


def serve(page: str | Path, *, port: int = 8000, host: str = "127.0.0.1", ready=None) -> None:
    """Serve `page` at http://host:port/NAME until interrupted (Ctrl-C ends it quietly);
    `ready(url)` is called once it listens."""
    httpd = server(page, port=port, host=host)
    url = f"http://{host}:{httpd.server_address[1]}/{Path(page).name}"
    if ready is not None:
        ready(url)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        thread.join()
    except KeyboardInterrupt:
        pass
    finally:
        httpd.shutdown()
        httpd.server_close()
