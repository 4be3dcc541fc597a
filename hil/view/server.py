"""The view's web server: the standard library's ``http.server`` (a thread per connection), no new
dependency. The page is four requests (``/``, ``/app.js``, ``/style.css``, ``/events``) and a
JSON snapshot (``/state``); a library's routing, templating or websocket machinery would add a
pinned dependency and buy nothing here, and server-sent events are a plain chunk of text.

What it answers: ``GET`` and ``HEAD`` of its own paths; anything else is refused with the status
that says why: an unknown path 404, another method 405, a request line that is not HTTP 400 (the
standard library's parser), a ``Host`` that is not this loopback address 421 (a page served from
elsewhere cannot read the view through DNS rebinding), more than :data:`MAX_STREAMS` event streams
503. It binds to 127.0.0.1 unless told otherwise.
"""

from __future__ import annotations

import http.server
import ipaddress
import select
import socket
import threading
from importlib import resources
from typing import Any

from hil.view.sampler import Hub, Stream

DEFAULT_HOST = "127.0.0.1"
#: Event streams served at once, at most.
MAX_STREAMS = 8
#: A connection idle this long is closed [s]; an event stream gets a keep-alive comment as often.
IDLE_S = 15.0
#: path -> (file in hil/view/static, content type)
STATIC: dict[str, tuple[str, str]] = {
    "/": ("index.html", "text/html; charset=utf-8"),
    "/app.js": ("app.js", "text/javascript; charset=utf-8"),
    "/style.css": ("style.css", "text/css; charset=utf-8"),
}
_SECURITY_HEADERS = (("X-Content-Type-Options", "nosniff"), ("Cache-Control", "no-store"),
                     ("Content-Security-Policy", "default-src 'self'"))


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


class _Handler(http.server.BaseHTTPRequestHandler):
    server: ViewServer
    timeout = IDLE_S
    server_version = "icddr-hil-view"
    sys_version = ""
    #: a request line without a version gets a status line too (not an HTTP/0.9 bare body)
    default_request_version = "HTTP/1.0"
    error_message_format = "%(code)d %(message)s\n"
    error_content_type = "text/plain; charset=utf-8"

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002  (the base's name)
        return  # no access log on the run's terminal

    def __getattr__(self, name: str) -> Any:
        # do_POST, do_PUT, do_FOO...: every method but GET and HEAD is refused with 405
        if name.startswith("do_"):
            return self._not_allowed
        raise AttributeError(name)

    def _not_allowed(self) -> None:
        self.send_response(405)
        self.send_header("Allow", "GET, HEAD")
        self._end(b"405 method not allowed: only GET and HEAD\n")

    def _end(self, body: bytes, content_type: str = "text/plain; charset=utf-8") -> None:
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        for k, v in _SECURITY_HEADERS:
            self.send_header(k, v)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _refuse(self, code: int, why: str) -> None:
        self.send_response(code)
        self.close_connection = True
        self._end(f"{code} {why}\n".encode())

    def _host_ok(self) -> bool:
        if not self.server.loopback_only:
            return True
        host = self.headers.get("Host", "")
        name = host.rsplit(":", 1)[0] if not host.endswith("]") else host
        return _is_loopback(name)

    def do_HEAD(self) -> None:
        self.do_GET()

    def do_GET(self) -> None:
        if not self._host_ok():
            self._refuse(421, "misdirected request: the view answers only to its loopback address")
            return
        path = self.path.split("?", 1)[0]
        if path in STATIC:
            name, ctype = STATIC[path]
            self.send_response(200)
            self._end(self.server.static(name), ctype)
        elif path == "/state":
            self.send_response(200)
            self._end(self.server.hub.data or b"{}", "application/json")
        elif path == "/events" and self.command == "GET":
            self._events()
        else:
            self._refuse(404, "not found")

    def _events(self) -> None:
        """Headers, then the socket goes to the hub, which pushes every snapshot without
        blocking (:class:`~hil.view.sampler.Stream`); this thread only watches for the browser
        leaving and sends a keep-alive comment when the stream is idle."""
        srv = self.server
        if not srv.streams.acquire(blocking=False):
            self._refuse(503, f"busy: at most {MAX_STREAMS} event streams")
            return
        self.close_connection = True
        try:
            self.send_response(200)
            self.send_header("Content-Type", "text/event-stream")
            for k, v in _SECURITY_HEADERS:
                self.send_header(k, v)
            self.end_headers()
            self.wfile.flush()
            sock = self.connection
            sock.setblocking(False)
            stream = Stream(sock)
            srv.hub.add(stream)
            try:
                while not stream.gone.is_set() and not srv.hub.closed.is_set():
                    readable, _, _ = select.select([sock], [], [], IDLE_S)
                    if readable:
                        try:
                            if not sock.recv(4096):
                                break  # the browser closed the stream
                        except BlockingIOError:
                            pass
                    else:
                        stream.offer(b": keep-alive\n\n")
            finally:
                srv.hub.remove(stream)
                stream.gone.set()
        except OSError:
            pass  # the browser went away
        finally:
            srv.streams.release()


class ViewServer(http.server.ThreadingHTTPServer):
    """Serves the page and the hub's snapshots from a daemon thread (:meth:`start`)."""

    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, hub: Hub, host: str = DEFAULT_HOST, port: int = 0) -> None:
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self.address_family = family
        super().__init__((host, port), _Handler)
        self.hub = hub
        self.loopback_only = _is_loopback(host)
        self.streams = threading.BoundedSemaphore(MAX_STREAMS)
        self._files: dict[str, bytes] = {}
        self._thread = threading.Thread(target=self.serve_forever, name="hil-view-server",
                                        kwargs={"poll_interval": 0.5}, daemon=True)

    @property
    def url(self) -> str:
        host, port = self.server_address[:2]
        name = host.decode() if isinstance(host, bytes) else str(host)
        shown = f"[{name}]" if ":" in name else name
        return f"http://{shown}:{port}/"

    def static(self, name: str) -> bytes:
        data = self._files.get(name)
        if data is None:
            data = self._files[name] = resources.files("hil.view").joinpath(
                "static", name).read_bytes()
        return data

    def start(self) -> ViewServer:
        self._thread.start()
        return self

    def stop(self) -> None:
        self.hub.close()
        self.shutdown()
        self.server_close()
