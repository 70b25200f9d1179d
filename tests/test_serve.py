"""Watching ``lightstereo video`` live: the page and its MJPEG stream (only those two paths, on 127.0.0.1
unless told), viewers that stall or vanish without holding anything up, the window where OpenCV has a
GUI and the one-line refusal where it has none, and the page rendered in a headless browser."""
from __future__ import annotations

import http.client
import os
import shutil
import socket
import subprocess
import threading
import time
import warnings

import cv2
import numpy as np
import pytest

import lightstereo.serve as serve
from lightstereo.cli import main
from lightstereo.serve import LatestFrame, LiveServer, gui_backend, parse_serve_address, side_by_side, window_refusal

# test_video's options, and the network alone: untrained and small, for speed only
FAST = ["--device", "cpu", "--backend", "torch", "--max-disp", "48", "--scale", "1", "--denoise", "off", "--rows", "off",
        "--refine", "off"]


def _get(port: int, path: str, method: str = "GET") -> tuple[int, str, bytes]:
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    try:
        conn.request(method, path)
        response = conn.getresponse()
        return response.status, response.getheader("Content-Type", ""), response.read()
    finally:
        conn.close()


def _stream(port: int, timeout: float = 10.0) -> tuple[socket.socket, object]:
    """A viewer of the stream: the socket and a file to read the parts from, headers read."""
    sock = socket.create_connection(("127.0.0.1", port), timeout=timeout)
    sock.sendall(b"GET /stream.mjpg HTTP/1.0\r\n\r\n")
    f = sock.makefile("rb")
    status = f.readline()
    assert status.split()[1] == b"200", status
    headers = {}
    while (line := f.readline().strip()):
        key, _, value = line.decode().partition(":")
        headers[key.lower()] = value.strip()
    assert headers["content-type"].startswith("multipart/x-mixed-replace; boundary=")
    return sock, f


def _next_jpeg(f) -> np.ndarray:
    """One part of the stream, decoded (BGR)."""
    assert f.readline().strip() == b"--lightstereo-frame"
    headers = {}
    while (line := f.readline().strip()):
        key, _, value = line.decode().partition(":")
        headers[key.lower()] = value.strip()
    assert headers["content-type"] == "image/jpeg"
    data = f.read(int(headers["content-length"]))
    assert f.read(2) == b"\r\n"
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    assert image is not None
    return image


def _let_go(sock: socket.socket) -> bool:
    """True once the server has closed ``sock`` (its end reached, or a reset); False if it is still open
    after 10 s."""
    sock.settimeout(10)
    try:
        while sock.recv(1 << 20):
            pass
        return True
    except TimeoutError:
        return False
    except OSError:  # reset
        return True
    finally:
        sock.close()


def _frame(h: int, w: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.integers(0, 256, (h, w, 3), dtype=np.uint8), rng.integers(0, 256, (h, w, 3), dtype=np.uint8)


def test_latest_frame_gives_the_newest_and_skips_the_rest():
    slot = LatestFrame()
    assert slot.next_after(0, 0.01) is None
    for i in range(5):
        slot.publish(f"frame {i}")
    assert slot.next_after(0, 0.01) == (5, "frame 4")  # a slow reader skips to the newest
    assert slot.next_after(5, 0.01) is None
    slot.close()
    assert slot.next_after(0, 1.0) is None and slot.closed


def test_side_by_side_puts_the_left_view_beside_the_disparity():
    disparity = np.zeros((4, 6, 3), np.uint8)
    disparity[..., 2] = 200
    grey16 = np.full((8, 10), 257 * 100, np.uint16)  # 16-bit grey at twice the height: scaled to uint8, resized
    out = side_by_side(grey16, disparity)
    assert out.shape == (4, 5 + 6, 3) and out.dtype == np.uint8
    assert (out[:, :5] == 100).all() and (out[:, 5:] == disparity).all()


def test_serve_address_parsing_and_refusals():
    assert parse_serve_address("8080") == ("127.0.0.1", 8080)
    assert parse_serve_address("0") == ("127.0.0.1", 0)
    assert parse_serve_address("0.0.0.0:9000") == ("0.0.0.0", 9000)
    assert parse_serve_address("[::1]:8080") == ("::1", 8080)
    for bad in ("", "abc", "70000", "-1", ":8080", "host:", "8080:x"):
        with pytest.raises(ValueError, match="--serve must be"):
            parse_serve_address(bad)


def test_page_stream_and_nothing_else_on_localhost():
    with LiveServer(port=0) as server:
        server.start()
        host, port = server._server.socket.getsockname()[:2]
        assert (host, server.host) == ("127.0.0.1", "127.0.0.1") and port == server.port > 0
        assert server.url == f"http://127.0.0.1:{port}/"
        status, kind, body = _get(port, "/")
        assert status == 200 and kind.startswith("text/html") and b'<img src="/stream.mjpg"' in body
        for path in ("/nothing", "/stream.mjpg/x", "/../../etc/passwd", "/src/", "/favicon.ico"):
            assert _get(port, path)[0] == 404, path
        assert _get(port, "/", "POST")[0] == 501
        sock, f = _stream(port)
        try:
            ramp = np.linspace(0, 255, 64).astype(np.uint8)
            left = np.stack([np.tile(ramp, (48, 1))] * 3, axis=2)                  # grey, brighter to the right
            disparity = np.zeros((48, 64, 3), np.uint8)
            disparity[..., 0] = np.linspace(0, 255, 48).astype(np.uint8)[:, None]  # red, stronger downwards
            server.publish(left, disparity)
            image = _next_jpeg(f)
            assert image.shape == (48, 128, 3)
            expected = cv2.cvtColor(side_by_side(left, disparity), cv2.COLOR_RGB2BGR).astype(int)
            assert np.abs(image.astype(int) - expected).mean() < 4  # JPEG of smooth ramps: close, not exact
            # Smooth frames, so that JPEG keeps them close: the stream shows each new one.
            for value in (60, 180):
                server.publish(np.full((48, 64, 3), value, np.uint8), np.full((48, 64, 3), 255 - value, np.uint8))
                image = _next_jpeg(f)
                assert np.abs(image[:, :64].astype(int) - value).max() <= 3
                assert np.abs(image[:, 64:].astype(int) - (255 - value)).max() <= 3
        finally:
            f.close()
            sock.close()
    with pytest.raises(ConnectionRefusedError):
        socket.create_connection(("127.0.0.1", port), timeout=2)


def test_a_stalled_or_vanished_viewer_holds_up_neither_publish_nor_other_viewers():
    """A viewer that never reads (a 4 KB receive buffer, frames of about 1 MB) and one that leaves after
    its first frame: publishing stays instant, another viewer keeps getting new frames, the server
    says nothing, and closing lets the stalled one go at once."""
    with LiveServer(port=0, quality=95) as server:
        server.start()
        stalled = socket.socket()
        stalled.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        stalled.connect(("127.0.0.1", server.port))
        stalled.sendall(b"GET /stream.mjpg HTTP/1.0\r\n\r\n")
        vanished, f_vanished = _stream(server.port)
        reader, f_reader = _stream(server.port)
        received = []

        def read() -> None:
            while len(received) < 3:
                received.append(_next_jpeg(f_reader)[0, 0, 0])

        thread = threading.Thread(target=read, daemon=True)
        thread.start()
        publish_s = []
        for i in range(40):
            left, disparity = _frame(480, 640, seed=i)
            t0 = time.perf_counter()
            server.publish(left, disparity)
            publish_s.append(time.perf_counter() - t0)
            if i == 0:
                _next_jpeg(f_vanished)
                f_vanished.close()
                vanished.close()  # gone mid-stream: its thread meets a broken pipe
            time.sleep(0.02)
            if not thread.is_alive():
                break
        thread.join(timeout=20)
        assert len(received) == 3 and not thread.is_alive()
        assert max(publish_s) < 0.05, max(publish_s)  # a reference stored, nothing sent or encoded
        assert server.frames_encoded >= 3
        t0 = time.perf_counter()
    assert time.perf_counter() - t0 < 3.0
    assert _let_go(stalled)
    f_reader.close()
    reader.close()


def test_a_port_in_use_is_refused_in_one_line():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(ValueError, match=rf"^cannot serve on 127\.0\.0\.1:{port}: address already in use$"):
            LiveServer(port=port)


GTK_BUILD = "General configuration\n  GUI:                           GTK3\n    GTK+:                        YES (ver 3.24)\n"
OLD_QT_BUILD = "  GUI: \n    QT:                          YES (ver 5.9.2)\n      QT OpenGL:     NO\n    GTK+:   NO\n  Media I/O:\n"
OLD_NONE_BUILD = "  GUI: \n    QT:                          NO\n    GTK+:                        NO\n  Media I/O:\n    PNG: YES\n"
HEADLESS_BUILD = "  GUI:                           NONE\n  Media I/O:\n"


def test_gui_backend_is_read_from_the_build_information():
    assert gui_backend(GTK_BUILD) == "GTK3"
    assert gui_backend(OLD_QT_BUILD) == "QT"
    assert gui_backend(OLD_NONE_BUILD) is None  # PNG: YES is Media I/O's, not the GUI's
    assert gui_backend(HEADLESS_BUILD) is None
    assert gui_backend("  GUI:                           WIN32UI\n") == "WIN32UI"
    assert gui_backend("no such section") is None
    assert "use --serve PORT" in window_refusal(HEADLESS_BUILD)
    assert "macOS" in window_refusal("  GUI: COCOA\n")
    if os.uname().sysname == "Linux":
        assert "needs a display" in window_refusal(GTK_BUILD, environ={})
    assert window_refusal(GTK_BUILD, environ={"DISPLAY": ":0"}) is None


class _GatedCapture:
    """A side-by-side video file of ``N`` frames whose frame ``GATE`` is held back until ``released``
    (at most 60 s), so that viewers can connect while the run is going on."""

    N, GATE = 4, 2
    frames = [np.concatenate(_frame(64, 96, seed=i), axis=1) for i in range(N)]
    released = threading.Event()

    def __init__(self, path) -> None:
        self.i = 0

    def isOpened(self) -> bool:
        return True

    def get(self, prop) -> float:
        return {cv2.CAP_PROP_FPS: 10.0, cv2.CAP_PROP_FRAME_COUNT: float(self.N)}.get(prop, 0.0)

    def set(self, prop, value) -> bool:
        return True

    def read(self):
        if self.i >= self.N:
            return False, None
        if self.i == self.GATE:
            type(self).released.wait(timeout=60)
        self.i += 1
        return True, cv2.cvtColor(self.frames[self.i - 1], cv2.COLOR_RGB2BGR)

    def release(self) -> None:
        pass


@pytest.fixture
def started_servers(monkeypatch):
    """The LiveServers that ``video --serve`` starts, as it starts them."""
    servers: list[LiveServer] = []
    started = threading.Event()

    class Recorded(LiveServer):
        def start(self):
            servers.append(self)
            started.set()
            return super().start()

    monkeypatch.setattr(serve, "LiveServer", Recorded)
    return servers, started


def test_video_serves_while_it_runs_and_stalled_viewers_do_not_slow_it(tmp_path, capsys, monkeypatch,
                                                                        started_servers):
    servers, started = started_servers
    (tmp_path / "in.avi").write_bytes(b"a file OpenCV's stand-in reads")
    _GatedCapture.released.clear()
    monkeypatch.setattr(cv2, "VideoCapture", _GatedCapture)
    seen: dict = {}

    def viewer() -> None:
        try:
            assert started.wait(timeout=60)
            port = servers[0].port
            seen["page"] = _get(port, "/")[0]
            seen["missing"] = _get(port, "/disparity.mp4")[0]
            sock, f = _stream(port, timeout=60)  # the first frame waits for the network to be built
            seen["shape"] = _next_jpeg(f).shape  # a frame written before the gate: the run is still going
            stalled = socket.create_connection(("127.0.0.1", port), timeout=10)
            stalled.sendall(b"GET /stream.mjpg HTTP/1.0\r\n\r\n")  # and never read
            f.close()
            sock.close()  # vanished
            seen["stalled"] = stalled
        finally:
            _GatedCapture.released.set()

    thread = threading.Thread(target=viewer, daemon=True)
    thread.start()
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rc = main(["video", str(tmp_path / "in.avi"), "--sbs", "-o", str(tmp_path / "out"), "--serve", "0", *FAST])
    elapsed = time.perf_counter() - t0
    thread.join(timeout=5)
    monkeypatch.undo()
    captured = capsys.readouterr()
    assert rc == 0 and elapsed < 120
    assert seen["page"] == 200 and seen["missing"] == 404 and seen["shape"] == (64, 192, 3)
    assert f"live view at http://127.0.0.1:{servers[0].port}/" in captured.err
    assert "Traceback" not in captured.err and "warning: live view" not in captured.err
    assert "4 frames (96x64)" in captured.out  # every frame written, the stalled viewer still connected
    cap = cv2.VideoCapture(str(tmp_path / "out" / "disparity.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 4
    cap.release()
    # The run's end stopped the server: nothing listens, and the stalled viewer was let go.
    with pytest.raises(ConnectionRefusedError):
        socket.create_connection(("127.0.0.1", servers[0].port), timeout=2)
    assert _let_go(seen["stalled"])


def _refused(capsys, *argv) -> str:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rc = main(list(argv))
    err = [line for line in capsys.readouterr().err.strip().splitlines()
           if not line.startswith("warning: no trained weights")]
    assert rc == 2 and len(err) == 1 and err[0].startswith("error: "), (rc, err)
    return err[0]


def test_video_refuses_bad_serve_and_show_before_writing(tmp_path, capsys, monkeypatch):
    cv2.imwrite(str(tmp_path / "sbs.png"), np.zeros((64, 192, 3), np.uint8))
    source, out = str(tmp_path / "sbs.png"), tmp_path / "out"
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert (_refused(capsys, "video", source, "--sbs", "-o", str(out), "--serve", str(port), *FAST)
                == f"error: cannot serve on 127.0.0.1:{port}: address already in use")
    assert "--serve must be [HOST:]PORT" in _refused(capsys, "video", source, "--sbs", "-o", str(out), "--serve",
                                                     "99999", *FAST)
    assert "give --serve" in _refused(capsys, "video", source, "--sbs", "-o", str(out), "--serve-linger", "2", *FAST)
    assert "--serve-linger must be" in _refused(capsys, "video", source, "--sbs", "-o", str(out), "--serve", "0",
                                                "--serve-linger", "-1", *FAST)
    monkeypatch.setattr(cv2, "getBuildInformation", lambda: HEADLESS_BUILD)
    line = _refused(capsys, "video", source, "--sbs", "-o", str(out), "--show", *FAST)
    assert line.startswith("error: --show needs OpenCV with a GUI") and "use --serve PORT" in line
    assert not out.exists()


def test_show_opens_a_window_where_opencv_has_a_gui(tmp_path, capsys, monkeypatch):
    shown, calls = [], []
    monkeypatch.setattr(cv2, "getBuildInformation", lambda: GTK_BUILD)
    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.setattr(cv2, "namedWindow", lambda name, flags=0: calls.append(("open", name)))
    monkeypatch.setattr(cv2, "imshow", lambda name, image: shown.append(image.shape))
    monkeypatch.setattr(cv2, "waitKey", lambda delay=0: -1)
    monkeypatch.setattr(cv2, "getWindowProperty", lambda name, prop: 1.0)
    monkeypatch.setattr(cv2, "destroyWindow", lambda name: calls.append(("close", name)))
    for i, frame in enumerate(_GatedCapture.frames[:2]):
        cv2.imwrite(str(tmp_path / f"{i:06d}.png"), frame)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rc = main(["video", str(tmp_path / "*.png"), "--sbs", "-o", str(tmp_path / "out"), "--show", *FAST])
    assert rc == 0 and "2 frames (96x64)" in capsys.readouterr().out
    assert shown and set(shown) == {(64, 192, 3)} and len(shown) <= 2
    assert [c[0] for c in calls] == ["open", "close"]


def test_a_window_that_fails_to_open_is_one_warning(capsys, monkeypatch):
    def refuse(name, flags=0):
        raise cv2.error("OpenCV(5.1.0) window.cpp:1: error: (-2:Unspecified error) The function is not implemented")

    monkeypatch.setattr(cv2, "namedWindow", refuse)
    with serve.LiveWindow() as window:
        window.start()
        window.publish(*_frame(8, 8, seed=0))
        window._thread.join(timeout=5)
    assert window.shown == 0 and "not implemented" in window.error
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("warning: --show: the window failed (") and "still written" in err[0]


_BROWSER = shutil.which("chromium-headless-shell") or shutil.which("chromium")


@pytest.mark.skipif(_BROWSER is None, reason="no Chromium here (apt-get install chromium-headless-shell)")
def test_the_page_renders_the_stream_in_a_headless_browser(tmp_path):
    """Chromium's screenshot of the page shows the frame: a red left view beside a blue disparity."""
    left = np.zeros((120, 160, 3), np.uint8)
    left[..., 0] = 255
    disparity = np.zeros((120, 160, 3), np.uint8)
    disparity[..., 2] = 255
    with LiveServer(port=0) as server:
        server.start()
        stop = threading.Event()

        def publish() -> None:
            while not stop.wait(0.05):
                server.publish(left, disparity)

        thread = threading.Thread(target=publish, daemon=True)
        thread.start()
        try:
            subprocess.run([_BROWSER, "--headless", "--no-sandbox", "--disable-gpu", f"--user-data-dir={tmp_path / 'p'}",
                            f"--screenshot={tmp_path / 'shot.png'}", "--window-size=640,300",
                            "--virtual-time-budget=2000", server.url], capture_output=True, timeout=60, check=True)
        finally:
            stop.set()
            thread.join()
    shot = cv2.imread(str(tmp_path / "shot.png"))  # BGR
    assert shot is not None and shot.shape[:2] == (300, 640)
    red = (shot[..., 2] > 200) & (shot[..., 1] < 60) & (shot[..., 0] < 60)
    blue = (shot[..., 0] > 200) & (shot[..., 1] < 60) & (shot[..., 2] < 60)
    assert red.sum() > 0.8 * 120 * 160 and blue.sum() > 0.8 * 120 * 160, (red.sum(), blue.sum())
    assert np.nonzero(red)[1].max() < np.nonzero(blue)[1].min()  # left view on the left
