"""The live view's web server: one page, its two assets, the run's data as JSON and server-sent events.

A :class:`LiveServer` runs two kinds of threads beside the tracking loop:
the HTTP server's (one per request; a viewer's event stream holds one) and
one ticker, which five times a second takes the rows the loop added to the
:class:`~mmbvel.live.LiveState`, turns them into records, and sends them to
every viewer; about once a second the run's warnings and status; and, when
someone is watching, at most three times a second the latest frame and its
spectrum as JPEGs. The tracking loop only appends references.

Routes (GET and HEAD only; anything else is 404, nothing is read from the
file system by a request's path):

``/``                 the page
``/static/live.js``   its script
``/static/live.css``  its style sheet
``/api/state``        the run so far as JSON (what a new viewer starts from)
``/api/events``       the event stream: ``hello`` (the state), ``rows``,
                      ``status``, ``image``

Safety: the server binds to 127.0.0.1 unless told otherwise. With a token
(required for a host that is not a loopback address) every request must
carry it, as ``?token=`` or the cookie the page's first load sets; without
one, a request must name a loopback host in its Host header (a page of
another site cannot reach the server through a rebound DNS name).
"""

from __future__ import annotations

import hmac
import http.server
import ipaddress
import json
import queue
import secrets
import socket
import socketserver
import threading
import time
from http import cookies
from importlib import resources
from urllib.parse import parse_qs, urlsplit

from ._images import data_url, frame_picture, spectrum_picture
from ._state import LiveState, RunDigest, record_from_row

__all__ = ["DEFAULT_PORT", "LiveServer", "is_loopback", "parse_address"]

DEFAULT_PORT = 8765
_TICK = 0.2  # s between the ticker's rounds
_STATUS_EVERY = 1.0  # s between status refreshes
_IMAGE_EVERY = 0.33  # s: the pictures at most three times a second
_KEEPALIVE = 10.0  # s: a comment line on an idle stream, so a dead viewer is noticed
_QUEUE = 512  # messages a slow viewer may fall behind before it is dropped
_COOKIE = "mmbvel_token"
_ASSETS = {"/": ("index.html", "text/html; charset=utf-8"),
           "/static/live.js": ("live.js", "text/javascript; charset=utf-8"),
           "/static/live.css": ("live.css", "text/css; charset=utf-8")}
_HEADERS = {"Cache-Control": "no-store", "X-Content-Type-Options": "nosniff", "Referrer-Policy": "no-referrer",
            "Content-Security-Policy": "default-src 'self'; img-src 'self' data:; connect-src 'self'"}


def parse_address(text: str, *, default_host: str = "127.0.0.1") -> tuple[str, int]:
    """``[HOST:]PORT`` as ``(host, port)``; an IPv6 host in brackets (``[::1]:8765``).

    Parameters
    ----------
    text : str
        ``PORT``, ``HOST:PORT``, ``:PORT`` or ``[IPV6]:PORT``; port 0 picks a free one.
    default_host : str
        The host when none is named.

    Returns
    -------
    (str, int)

    Raises
    ------
    ValueError
        For a port that is not a number from 0 to 65535, or an empty host.

    Examples
    --------
    >>> parse_address("8765"), parse_address("0.0.0.0:80"), parse_address("[::1]:9000")
    (('127.0.0.1', 8765), ('0.0.0.0', 80), ('::1', 9000))
    """
    text = str(text).strip()
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = "", text
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    elif ":" in host:
        raise ValueError(f"{text!r}: an IPv6 host goes in brackets, [::1]:PORT")
    if sep and not host and not text.startswith(":"):
        raise ValueError(f"{text!r}: the host is empty")
    try:
        number = int(port)
    except ValueError:
        raise ValueError(f"{text!r}: the port {port!r} is not a number ([HOST:]PORT)") from None
    if not 0 <= number <= 65535:
        raise ValueError(f"{text!r}: the port must be 0-65535")
    return host or default_host, number


def is_loopback(host: str) -> bool:
    """Whether ``host`` is ``localhost`` or a loopback address (127.0.0.0/8, ::1).

    Examples
    --------
    >>> is_loopback("127.0.0.1"), is_loopback("localhost"), is_loopback("0.0.0.0"), is_loopback("example.org")
    (True, True, False, False)
    """
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class _HTTPServer(http.server.ThreadingHTTPServer):
    daemon_threads = True
    block_on_close = False

    def __init__(self, address, handler, live):
        self.address_family = socket.AF_INET6 if ":" in address[0] else socket.AF_INET
        self.live = live
        super().__init__(address, handler)

    def server_bind(self):
        # not HTTPServer's: it looks the host's name up (getfqdn), which can take seconds
        socketserver.TCPServer.server_bind(self)
        self.server_name, self.server_port = self.server_address[:2]


class LiveServer:
    """The live view of a run, served beside it.

    Parameters
    ----------
    state : LiveState
        What the tracking loop adds to.
    host : str
        Where to listen (127.0.0.1 by default: this machine only).
    port : int
        The port (0: a free one, see :attr:`url`).
    token : str, optional
        Every request must carry it. Required for a host that is not a
        loopback address: ``"auto"`` (the default) makes a random one there
        and none on a loopback host.
    window : float
        Seconds of rows a new viewer gets for its plots.

    Raises
    ------
    OSError
        From :meth:`start`, when the address cannot be listened on (a port
        in use, a host that is not this machine's).

    Examples
    --------
    >>> from mmbvel.live import LiveState
    >>> with LiveServer(LiveState(), port=0) as server:
    ...     server.url.startswith("http://127.0.0.1:")
    True
    """

    def __init__(self, state: LiveState, *, host: str = "127.0.0.1", port: int = DEFAULT_PORT,
                 token: str | None = "auto", window: float = 60.0):
        if token == "auto":
            token = None if is_loopback(host) else secrets.token_urlsafe(18)
        if token is None and not is_loopback(host):
            raise ValueError(f"a server on {host} (not a loopback address) needs a token")
        if token is not None and not token:
            raise ValueError("the token is empty")
        self.state = state
        self.digest = RunDigest(window=window)
        self.host, self.port, self.token = host, int(port), token
        self.assets = {route: (resources.files(__package__).joinpath("static", name).read_bytes(), kind)
                       for route, (name, kind) in _ASSETS.items()}
        self._subscribers = set()
        self._stopped = threading.Event()
        self._httpd = None
        self._threads = []
        self._last_image = None  # the latest image event's bytes, for a viewer that comes in
        self._image_seq = None  # the frame it shows
        self._status = None

    # ---------------------------------------------------------------- life
    def start(self) -> LiveServer:
        """Listen, and start the server's and the ticker's threads; returns self."""
        self._httpd = _HTTPServer((self.host, self.port), _Handler, self)
        self.port = self._httpd.server_address[1]
        self._threads = [threading.Thread(target=self._httpd.serve_forever, kwargs={"poll_interval": 0.2},
                                          name="mmbvel-live-http", daemon=True),
                         threading.Thread(target=self._tick_forever, name="mmbvel-live-ticker", daemon=True)]
        for th in self._threads:
            th.start()
        return self

    def stop(self) -> None:
        """Stop serving: the viewers' streams end, the port is closed."""
        if self._stopped.is_set() or self._httpd is None:
            self._stopped.set()
            return
        self._stopped.set()
        self._httpd.shutdown()
        with self.digest.lock:
            for sub in list(self._subscribers):
                self._close_subscriber(sub)
        for th in self._threads:
            th.join(timeout=5)
        self._httpd.server_close()

    def wait(self) -> None:
        """Block until :meth:`stop` (from another thread) or Ctrl-C (KeyboardInterrupt)."""
        while not self._stopped.wait(0.5):
            pass

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    @property
    def url(self) -> str:
        """The page's address (with ``?token=`` when there is a token)."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/" + (f"?token={self.token}" if self.token else "")

    @property
    def viewers(self) -> int:
        """How many event streams are open."""
        return len(self._subscribers)

    # ---------------------------------------------------------------- ticker
    def _tick_forever(self) -> None:
        last_status = last_image = 0.0
        while not self._stopped.wait(_TICK):
            now = time.monotonic()
            self.tick(status=now - last_status >= _STATUS_EVERY, image=now - last_image >= _IMAGE_EVERY)
            if now - last_status >= _STATUS_EVERY:
                last_status = now
            if now - last_image >= _IMAGE_EVERY:
                last_image = now

    def tick(self, *, status: bool = True, image: bool = True) -> None:
        """One round of the ticker: the new rows to every viewer, and the status and the pictures when due."""
        rows = self.state.take()
        picture = self._picture() if image and self._subscribers else None
        with self.digest.lock:
            if rows:
                records = self.digest.ingest([r if isinstance(r, list) else record_from_row(r) for r in rows])
                self._broadcast(_event("rows", {"rows": records, "counts": self.digest.counts()}))
            if status:
                now = self.status()
                if now != self._status:
                    self._status = now
                    self._broadcast(_event("status", now))
            if picture is not None:
                self._last_image = _event("image", picture)
                self._broadcast(self._last_image)

    def status(self) -> dict:
        """The run's information, warnings, status lines and whether it has finished."""
        lines = []
        if self.state.status is not None:
            try:
                lines = [str(s) for s in self.state.status()]
            except Exception as exc:  # a status that cannot be read now is shown, not raised
                lines = [f"status unavailable: {type(exc).__name__}: {exc}"]
        return {"info": self.state.info, "lines": lines, **self.state.notes()}

    def _picture(self) -> dict | None:
        """The latest frame and its spectrum as data URLs with the ridge slopes, if it is new; else None."""
        latest = self.state.latest_frame()
        if latest is None or latest[0] == self._image_seq:
            return None
        seq, t, frame, est = latest
        self._image_seq = seq
        try:
            frame_jpg, spectrum_jpg = frame_picture(frame), spectrum_picture(frame)
        except Exception:  # a frame that cannot be drawn is not the run's problem
            return None
        valid = est is not None and est.valid
        return {"seq": seq, "t": t, "shape": list(frame.shape[:2]), "frame": data_url(frame_jpg),
                "spectrum": data_url(spectrum_jpg), "gamma1": est.gamma1 if valid else None,
                "gamma2": est.gamma2 if valid else None}

    # ---------------------------------------------------------------- viewers
    def subscribe(self) -> tuple[queue.Queue, bytes]:
        """A new viewer's queue, and its first events (the state so far, the latest picture)."""
        sub = queue.Queue(maxsize=_QUEUE)
        with self.digest.lock:
            first = _event("hello", self.snapshot()) + (self._last_image or b"")
            self._subscribers.add(sub)
        return sub, first

    def unsubscribe(self, sub) -> None:
        with self.digest.lock:
            self._subscribers.discard(sub)

    def snapshot(self) -> dict:
        """The run so far: :meth:`RunDigest.snapshot` and :meth:`status`."""
        with self.digest.lock:
            return {**self.digest.snapshot(), "status": self._status or self.status()}

    def _broadcast(self, message: bytes) -> None:
        for sub in list(self._subscribers):
            try:
                sub.put_nowait(message)
            except queue.Full:  # a viewer that stopped reading: its stream is ended
                self._close_subscriber(sub)

    def _close_subscriber(self, sub) -> None:
        self._subscribers.discard(sub)
        try:
            while True:
                sub.get_nowait()
        except queue.Empty:
            pass
        sub.put_nowait(None)


def _event(name: str, data) -> bytes:
    """One server-sent event (JSON data on one line)."""
    return f"event: {name}\ndata: {json.dumps(data, separators=(',', ':'), allow_nan=False)}\n\n".encode()


class _Handler(http.server.BaseHTTPRequestHandler):
    server_version = "mmbvel-live"
    sys_version = ""

    def log_message(self, format, *args):  # noqa: A002 - the base class's name
        pass  # the run's terminal is for the run

    def do_HEAD(self):
        self.do_GET(head=True)

    def do_GET(self, head: bool = False):
        live: LiveServer = self.server.live
        url = urlsplit(self.path)
        query = parse_qs(url.query)
        code = self._refused(live, query)
        if code:
            return self._send(code, b"refused: open the address mmbvel printed (with its ?token=)\n",
                              "text/plain; charset=utf-8", head=head)
        extra = {}
        if live.token and query.get("token") and url.path == "/":
            extra["Set-Cookie"] = f"{_COOKIE}={live.token}; Path=/; HttpOnly; SameSite=Strict"
        if url.path in live.assets:
            body, kind = live.assets[url.path]
            return self._send(200, body, kind, head=head, extra=extra)
        if url.path == "/api/state":
            return self._send(200, json.dumps(live.snapshot(), allow_nan=False).encode(), "application/json",
                              head=head)
        if url.path == "/api/events" and not head:
            return self._stream(live)
        return self._send(404, b"not found\n", "text/plain; charset=utf-8", head=head)

    def _refused(self, live: LiveServer, query) -> int:
        """401 without the token, 403 for a foreign Host without a token set; 0: served."""
        if live.token is None:
            host = (self.headers.get("Host") or "").strip()
            name = host[1:host.find("]")] if host.startswith("[") else host.rsplit(":", 1)[0]
            return 0 if is_loopback(name) else 403
        given = (query.get("token") or [""])[0]
        if not given:
            jar = cookies.SimpleCookie()
            try:
                jar.load(self.headers.get("Cookie") or "")
            except cookies.CookieError:
                pass
            given = jar[_COOKIE].value if _COOKIE in jar else ""
        return 0 if hmac.compare_digest(given.encode(), live.token.encode()) else 401

    def _send(self, code: int, body: bytes, kind: str, *, head: bool = False, extra=None) -> None:
        self.send_response(code)
        for key, value in {**_HEADERS, **(extra or {})}.items():
            self.send_header(key, value)
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        if not head:
            self.wfile.write(body)

    def _stream(self, live: LiveServer) -> None:
        """The event stream of one viewer, until it goes away or the server stops."""
        sub, first = live.subscribe()
        try:
            self.send_response(200)
            for key, value in _HEADERS.items():
                self.send_header(key, value)
            self.send_header("Content-Type", "text/event-stream")
            self.end_headers()
            self.wfile.write(b"retry: 1000\n\n" + first)
            while True:
                try:
                    message = sub.get(timeout=_KEEPALIVE)
                except queue.Empty:
                    message = b": keepalive\n\n"
                if message is None:
                    break
                self.wfile.write(message)
        except (BrokenPipeError, ConnectionResetError, ConnectionAbortedError, TimeoutError):
            pass
        finally:
            live.unsubscribe(sub)
