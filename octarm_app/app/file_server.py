"""Downloads over plain HTTP, beside viser's websocket: `FileServer`.

viser sends a file to the browser as websocket messages of 1 MB, each
compressed, decoded and shown as progress by the page: for a 51 MB recording
that took 9-18 s on a 2-core machine, while the same bytes over plain HTTP
took 0.2 s (benchmarks/README.md, "Downloads"). So a download is offered here
instead: the server registers a stream under an unguessable one-time token and
the page fetches ``/download/TOKEN`` from this port in a hidden frame, which
the browser saves as a file (``Content-Disposition: attachment``).

Nothing a client sends is used as anything but a key of that table: a path
that is not ``/download/`` and a known token is a 404, a token works once and
expires after `OFFER_SECONDS`, and the server binds the same interface as the
app (loopback unless the user asked otherwise).
"""

from __future__ import annotations

import logging
import secrets
import socket
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

log = logging.getLogger(__name__)

OFFER_SECONDS = 120.0  # an offer not fetched by then is forgotten
MAX_OFFERS = 8  # offers waiting at once (each holds only a function, not data)
PREFIX = "/download/"


class _IPv6Server(ThreadingHTTPServer):
    address_family = socket.AF_INET6


@dataclass(frozen=True)
class Offer:
    filename: str  # what the browser saves it as (a constant of the app, never a client's text)
    content_type: str
    stream: Callable[[], Iterator[bytes]]  # called once, when the browser fetches it
    expires: float  # time.monotonic()


class FileServer:
    """A small threaded HTTP server that serves each offered stream once, to whoever holds its token."""

    def __init__(self, host: str, port: int = 0):
        self._offers: dict[str, Offer] = {}
        self._lock = threading.Lock()
        self.active = threading.Semaphore(1)  # one transfer at a time: each formats on a core
        server_class = _IPv6Server if ":" in host else ThreadingHTTPServer
        self._httpd = server_class((host, port), _handler_for(self))
        self._thread = threading.Thread(
            target=self._httpd.serve_forever, name="octarm-downloads", daemon=True
        )

    @property
    def port(self) -> int:
        return self._httpd.server_address[1]

    def start(self) -> FileServer:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._httpd.shutdown()
        self._httpd.server_close()

    def offer(self, filename: str, content_type: str, stream: Callable[[], Iterator[bytes]]) -> str:
        """Register a stream; returns the path (``/download/TOKEN``) that fetches it once."""
        token = secrets.token_urlsafe(32)
        now = time.monotonic()
        with self._lock:
            for key in [k for k, o in self._offers.items() if o.expires < now]:
                del self._offers[key]
            while len(self._offers) >= MAX_OFFERS:  # the oldest offer makes room
                del self._offers[next(iter(self._offers))]
            self._offers[token] = Offer(filename, content_type, stream, now + OFFER_SECONDS)
        return PREFIX + token

    def take(self, path: str) -> Offer | None:
        """The offer a request path names, removed from the table; None for anything else."""
        if not path.startswith(PREFIX):
            return None
        token = path[len(PREFIX) :]
        with self._lock:
            offer = self._offers.pop(token, None)
        if offer is None or offer.expires < time.monotonic():
            return None
        return offer


def _handler_for(files: FileServer) -> type[BaseHTTPRequestHandler]:
    class Handler(BaseHTTPRequestHandler):
        protocol_version = "HTTP/1.1"  # chunked transfer: the file's size is not known in advance

        def do_GET(self) -> None:
            offer = files.take(self.path)
            if offer is None:
                self.send_error(HTTPStatus.NOT_FOUND)
                return
            with files.active:
                self.send_response(HTTPStatus.OK)
                self.send_header("Content-Type", offer.content_type)
                self.send_header("Content-Disposition", f'attachment; filename="{offer.filename}"')
                self.send_header("Cache-Control", "no-store")
                self.send_header("Transfer-Encoding", "chunked")
                self.end_headers()
                try:
                    for piece in offer.stream():
                        if piece:
                            self.wfile.write(b"%x\r\n%b\r\n" % (len(piece), piece))
                    self.wfile.write(b"0\r\n\r\n")
                except (BrokenPipeError, ConnectionResetError):  # the browser went away: nothing to do
                    pass
                except Exception:  # the file is incomplete: end the connection without the final chunk
                    log.exception("download of %s failed", offer.filename)
                    self.close_connection = True

        def do_POST(self) -> None:
            self.send_error(HTTPStatus.METHOD_NOT_ALLOWED)

        do_PUT = do_DELETE = do_PATCH = do_POST  # noqa: N815

        def log_message(self, format, *args) -> None:  # quiet: the app prints its own lines
            pass

    return Handler


def fetch_script(port: int, path: str) -> str:
    """HTML that makes the page fetch ``path`` from this server's ``port`` in a hidden frame.

    The page knows the host it was loaded from (``location.hostname``), the
    server may not (a container, a tunnel), so the frame's address is built in
    the page. The HTML is the app's own text: ``path`` is a server-made token.
    """
    assert path.startswith(PREFIX) and all(c.isalnum() or c in "-_/" for c in path), path
    js = (
        "var f=document.createElement('iframe');f.style.display='none';"
        f"f.src=location.protocol+'//'+location.hostname+':{int(port)}{path}';"
        "document.body.appendChild(f);setTimeout(function(){f.remove();},600000);"
    )
    return f'<img src="data:," alt="" style="display:none" onerror="this.remove();{js}">'
