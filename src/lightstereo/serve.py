"""Watching ``lightstereo video`` live: a page on localhost that streams the left view beside the colourised
disparity (:class:`LiveServer`), and, where the installed OpenCV has a GUI, a window (:class:`LiveWindow`).

* The page is an MJPEG stream (``multipart/x-mixed-replace``, one side-by-side JPEG of left | disparity per
  frame) inside a small HTML page, served by the standard library's ``ThreadingHTTPServer``: no GUI toolkit,
  so it works on a headless robot through an SSH tunnel. Two paths exist, ``/`` and ``/stream.mjpg``;
  every other path is 404, and nothing is read from disk.
* Nothing here can hold up the pipeline: :meth:`LiveServer.publish`, called by the pipeline's writer thread,
  only stores a reference to the newest frame in a one-slot buffer (:class:`LatestFrame`). An encoder
  thread composes and JPEG-encodes the newest frame into a second slot, and each client's thread sends
  whatever is newest when its socket takes more, so a slow viewer skips frames and a stalled or vanished
  one costs nothing but its own thread.
"""
from __future__ import annotations

import os
import socket
import socketserver
import sys
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np

__all__ = ["LatestFrame", "LiveServer", "LiveWindow", "side_by_side", "parse_serve_address", "gui_backend",
           "window_refusal", "STREAM_PATH"]

STREAM_PATH = "/stream.mjpg"
_BOUNDARY = "lightstereo-frame"
_QUIET = (BrokenPipeError, ConnectionResetError, ConnectionAbortedError, TimeoutError)  # a viewer that left
_PAGE = """<!doctype html>
<html><head><meta charset="utf-8"><title>{title}</title>
<style>body{{margin:0;background:#111;color:#ccc;font:14px sans-serif;text-align:center}}
img{{max-width:100%;height:auto;display:block;margin:0 auto}}p{{margin:6px}}</style></head>
<body><p>{title}: left view | disparity (Turbo, near = red)</p>
<img src="{stream}" alt="waiting for the first frame"></body></html>
"""


class LatestFrame:
    """A one-slot buffer: the newest item and its number. Publishing never waits; a reader asks for an
    item newer than the last it saw and gets the newest, skipping any it missed."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._item = None
        self._number = 0
        self._closed = False

    def publish(self, item) -> None:
        with self._cond:
            self._item = item
            self._number += 1
            self._cond.notify_all()

    def next_after(self, seen: int, timeout: float) -> tuple[int, object] | None:
        """``(number, item)`` of the newest item once it is newer than ``seen``; None after ``timeout``
        seconds without one, or once closed."""
        with self._cond:
            self._cond.wait_for(lambda: self._number > seen or self._closed, timeout)
            if self._closed or self._number <= seen:
                return None
            return self._number, self._item

    @property
    def published(self) -> int:
        return self._number

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()


def _rgb8(image: np.ndarray) -> np.ndarray:
    """An image as uint8 RGB ``[H, W, 3]`` (grey stacked, 16-bit scaled down)."""
    if image.dtype == np.uint16:
        image = (image // 257).astype(np.uint8)
    elif image.dtype != np.uint8:
        image = np.clip(image, 0, 255).astype(np.uint8)
    if image.ndim == 2:
        image = np.repeat(image[:, :, None], 3, axis=2)
    return image[:, :, :3]


def side_by_side(left: np.ndarray, disparity_rgb: np.ndarray) -> np.ndarray:
    """The left view beside the colourised disparity, RGB uint8 ``[H, W_left + W, 3]``, ``H`` the
    disparity's (a left view of another height is resized to it)."""
    import cv2

    left = _rgb8(left)
    h = disparity_rgb.shape[0]
    if left.shape[0] != h:
        left = cv2.resize(left, (max(1, round(left.shape[1] * h / left.shape[0])), h), interpolation=cv2.INTER_AREA)
    return np.concatenate([left, _rgb8(disparity_rgb)], axis=1)


def parse_serve_address(text: str, default_host: str = "127.0.0.1") -> tuple[str, int]:
    """``[HOST:]PORT`` as ``(host, port)``; an IPv6 host goes in brackets (``[::1]:8080``). Port 0 asks the
    system for a free port.

    Raises:
        ValueError: not a port from 0 to 65535, or an empty host.
    """
    host, sep, port = text.strip().rpartition(":")
    if not sep:
        host = default_host
    elif host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    if not port.isdigit() or int(port) > 65535 or (sep and not host):
        raise ValueError(f"--serve must be [HOST:]PORT with a port from 0 to 65535 (e.g. 8080 or 0.0.0.0:8080), "
                         f"got {text!r}")
    return host, int(port)


class _Handler(BaseHTTPRequestHandler):
    """``/``: the page; ``/stream.mjpg``: the stream; anything else: 404."""

    server: _Server
    timeout = 30.0  # seconds a send or a request line may take: a viewer stalled longer than that is let go
    server_version = "lightstereo"
    sys_version = ""

    def setup(self) -> None:
        super().setup()
        with self.server.lock:
            self.server.connections.add(self.connection)

    def finish(self) -> None:
        with self.server.lock:
            self.server.connections.discard(self.connection)
        try:
            super().finish()
        except _QUIET:
            pass

    def do_GET(self) -> None:  # noqa: N802 - http.server's name
        path = self.path.split("?", 1)[0]
        if path in ("/", "/index.html"):
            body = _PAGE.format(title=self.server.title, stream=STREAM_PATH).encode()
            self.send_response(200)
            self.send_header("Content-Type", "text/html; charset=utf-8")
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(body)
        elif path == STREAM_PATH:
            self._stream()
        else:
            self.send_error(404)

    def _stream(self) -> None:
        self.send_response(200)
        self.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={_BOUNDARY}")
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        jpegs, seen = self.server.jpegs, 0
        while True:
            got = jpegs.next_after(seen, 0.5)
            if got is None:
                if jpegs.closed:
                    return
                continue
            seen, jpeg = got
            self.wfile.write(f"--{_BOUNDARY}\r\nContent-Type: image/jpeg\r\nContent-Length: {len(jpeg)}\r\n\r\n"
                             .encode() + jpeg + b"\r\n")

    def handle(self) -> None:
        try:
            super().handle()
        except _QUIET:
            self.close_connection = True
        except OSError:  # the socket shut down by LiveServer.close
            if not self.server.closing:
                raise
            self.close_connection = True

    def log_message(self, format, *args) -> None:  # noqa: A002 - http.server's signature
        pass  # one line per request would bury the command's own output


class _Server(ThreadingHTTPServer):
    daemon_threads = True  # a viewer's thread never keeps the process alive

    def __init__(self, address: tuple[str, int], family: int) -> None:
        self.address_family = family  # read by TCPServer.__init__ when it makes the socket
        super().__init__(address, _Handler)

    def server_bind(self) -> None:
        # HTTPServer.server_bind looks the host's name up (socket.getfqdn), which can stall without DNS.
        socketserver.TCPServer.server_bind(self)
        self.server_name, self.server_port = self.server_address[:2]

    def handle_error(self, request, client_address) -> None:
        exc = sys.exc_info()[1]
        if not isinstance(exc, _QUIET):
            print(f"warning: live view: {type(exc).__name__}: {exc}", file=sys.stderr)


class LiveServer:
    """An HTTP server on ``host:port`` showing the frames given to :meth:`publish` as they come.

    Args:
        host: the address to bind: 127.0.0.1 (this machine only) unless told otherwise.
        port: the TCP port; 0 asks the system for a free one (:attr:`port` then says which).
        quality: JPEG quality, 1-100.
        title: the page's title.

    Raises:
        ValueError: the address cannot be bound (a port in use, a privileged port, an unknown host).

    The socket is bound on construction; :meth:`start` starts serving, :meth:`close` (or leaving the
    ``with`` block) stops it and lets every viewer go.
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 0, quality: int = 80,
                 title: str = "lightstereo video") -> None:
        try:
            family = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0][0]
            self._server = _Server((host, port), family)
        except OSError as exc:
            reason = exc.strerror or str(exc)
            raise ValueError(f"cannot serve on {_hostport(host, port)}: {reason[0].lower() + reason[1:]}") from None
        self._server.title = title
        self._server.jpegs = LatestFrame()
        self._server.connections = set()
        self._server.lock = threading.Lock()
        self._server.closing = False
        self.quality = int(quality)
        self.host, self.port = host, self._server.server_address[1]
        self._raw = LatestFrame()
        self._threads: list[threading.Thread] = []

    @property
    def url(self) -> str:
        return f"http://{_hostport(self.host, self.port)}/"

    @property
    def frames_encoded(self) -> int:
        return self._server.jpegs.published

    @property
    def viewers(self) -> int:
        """Connections open now (the page's and the stream's)."""
        with self._server.lock:
            return len(self._server.connections)

    def start(self) -> LiveServer:
        for target, name in ((lambda: self._server.serve_forever(poll_interval=0.1), "lightstereo-serve"),
                             (self._encode, "lightstereo-jpeg")):
            thread = threading.Thread(target=target, name=name, daemon=True)
            thread.start()
            self._threads.append(thread)
        return self

    def publish(self, left: np.ndarray, disparity_rgb: np.ndarray) -> None:
        """Offer a frame: the left view and its colourised disparity (RGB uint8). Only a reference is kept
        (neither array may be changed afterwards); never waits."""
        self._raw.publish((left, disparity_rgb))

    def _encode(self) -> None:
        import cv2

        seen = 0
        while not self._raw.closed:
            got = self._raw.next_after(seen, 0.5)
            if got is None:
                continue
            seen, (left, disparity_rgb) = got
            bgr = cv2.cvtColor(side_by_side(left, disparity_rgb), cv2.COLOR_RGB2BGR)
            ok, jpeg = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, self.quality])
            if ok:
                self._server.jpegs.publish(jpeg.tobytes())

    def close(self) -> None:
        """Stop serving; every viewer's connection is closed."""
        if self._server.closing:
            return
        self._server.closing = True
        self._raw.close()
        self._server.jpegs.close()
        if self._threads:
            self._server.shutdown()
        with self._server.lock:
            connections = list(self._server.connections)
        for conn in connections:  # a viewer stalled in a send is woken up
            try:
                conn.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
        self._server.server_close()
        for thread in self._threads:
            thread.join(timeout=2.0)

    def __enter__(self) -> LiveServer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _hostport(host: str, port: int) -> str:
    return f"[{host}]:{port}" if ":" in host else f"{host}:{port}"


# ------------------------------------------------------------------------------------------- window

def gui_backend(build_information: str | None = None) -> str | None:
    """The GUI backend of the installed OpenCV (``GTK3``, ``QT5``, ``WIN32UI``, ``COCOA``, ...), or None for
    a build without one (a headless one, as lightstereo installs), read from ``cv2.getBuildInformation()``."""
    if build_information is None:
        import cv2

        build_information = cv2.getBuildInformation()
    lines = build_information.splitlines()
    for i, line in enumerate(lines):
        key, _, value = line.strip().partition(":")
        if key != "GUI":
            continue
        value = value.strip()
        if value:  # OpenCV 4.5 and later: "GUI: GTK3", or "GUI: NONE"
            return None if value.upper() == "NONE" else value
        # Older builds list each toolkit on the lines below: "GTK+: YES (ver 3.22.30)".
        indent = len(line) - len(line.lstrip())
        for sub in lines[i + 1:]:
            if len(sub) - len(sub.lstrip()) <= indent:
                break
            name, _, state = sub.strip().partition(":")
            if state.strip().upper().startswith("YES"):
                return name.strip()
        return None
    return None


def window_refusal(build_information: str | None = None, environ: dict | None = None) -> str | None:
    """Why ``--show`` cannot open a window here (one line), or None when it can."""
    backend = gui_backend(build_information)
    if backend is None:
        return ("--show needs OpenCV with a GUI, and this one has none (a headless build): use --serve PORT "
                "and open http://localhost:PORT in a browser")
    if "COCOA" in backend.upper():
        return "--show cannot open a window from the pipeline's threads on macOS: use --serve PORT"
    environ = os.environ if environ is None else environ
    if (sys.platform.startswith("linux") and not environ.get("DISPLAY") and not environ.get("WAYLAND_DISPLAY")):
        return "--show needs a display and none is set ($DISPLAY): use --serve PORT"
    return None


class LiveWindow:
    """A window (``cv2.imshow``) showing the frames given to :meth:`publish`, the newest each time; its own
    thread owns the window, so the pipeline never waits for it. ``q``, Esc or the window's close button
    closes it (the run goes on)."""

    def __init__(self, title: str = "lightstereo video: left | disparity") -> None:
        self.title = title
        self.shown = 0
        self.error: str | None = None
        self._frames = LatestFrame()
        self._thread = threading.Thread(target=self._show, name="lightstereo-window", daemon=True)

    def start(self) -> LiveWindow:
        self._thread.start()
        return self

    def publish(self, left: np.ndarray, disparity_rgb: np.ndarray) -> None:
        """As :meth:`LiveServer.publish`."""
        self._frames.publish((left, disparity_rgb))

    def _show(self) -> None:
        import cv2

        seen = 0
        try:
            cv2.namedWindow(self.title, cv2.WINDOW_NORMAL)
            while True:
                got = self._frames.next_after(seen, 0.03)
                if got is not None:
                    seen, (left, disparity_rgb) = got
                    cv2.imshow(self.title, cv2.cvtColor(side_by_side(left, disparity_rgb), cv2.COLOR_RGB2BGR))
                    self.shown += 1
                elif self._frames.closed:
                    break
                if (cv2.waitKey(1) & 0xFF) in (ord("q"), 27):
                    break
                if self.shown and cv2.getWindowProperty(self.title, cv2.WND_PROP_VISIBLE) < 1:
                    return  # closed with the mouse
            cv2.destroyWindow(self.title)
        except cv2.error as exc:
            self.error = str(exc).strip().splitlines()[-1] if str(exc).strip() else "cv2.error"
            print(f"warning: --show: the window failed ({self.error}); the outputs are still written", file=sys.stderr)

    def close(self) -> None:
        self._frames.close()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)

    def __enter__(self) -> LiveWindow:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
