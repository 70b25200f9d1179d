"""Stereo streams and the overlapped pipeline behind ``lightstereo video``.

* Sources (:func:`open_stream`): a video file, a folder or glob of images, or ``camera:N`` (an OpenCV
  capture device); the right view comes from a second source of those kinds, or from the right half of
  side-by-side frames. Frames come out RGB.
* The pipeline (:func:`run_pipeline`): decoding (and rectification) runs in one thread, inference in the
  calling thread (or in ``requests`` threads at once, for a backend that takes concurrent requests),
  colourising and encoding in a third; bounded queues between the stages keep memory flat while each
  stage works on its own frame. A live source never waits for the network: when the network is behind,
  the oldest waiting frame is dropped, so the latency stays at about one frame's inference.
* The writer (:class:`DisparityVideoWriter`): a colourised MP4 (``mp4v``) written to a temporary file and
  renamed on :meth:`~DisparityVideoWriter.close`, which also runs when the source ends early (a truncated
  file, a camera that disconnects, Ctrl-C), so what was written is a finalised, playable file.
"""
from __future__ import annotations

import contextlib
import glob as globlib
import math
import os
import queue
import re
import tempfile
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["StereoStream", "open_stream", "run_pipeline", "PipelineStats", "DisparityVideoWriter",
           "split_side_by_side", "DEFAULT_FPS"]

DEFAULT_FPS = 30.0  # frames per second given to image sequences, and to captures that report no rate
_CAMERA = re.compile(r"^camera:(\d+)$")


def split_side_by_side(frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Left and right halves of a side-by-side frame (left half = left view; an odd last column is dropped)."""
    half = frame.shape[1] // 2
    return frame[:, :half], frame[:, half:2 * half]


# ----------------------------------------------------------------------------------------- sources

@contextlib.contextmanager
def _quiet_opencv() -> Iterator[None]:
    """Keep OpenCV's own warnings (a failed device probe, ...) off stderr: our messages say what failed."""
    import cv2

    logging = getattr(getattr(cv2, "utils", None), "logging", None)
    if logging is None:
        yield
        return
    previous = logging.getLogLevel()
    logging.setLogLevel(logging.LOG_LEVEL_ERROR)
    try:
        yield
    finally:
        logging.setLogLevel(previous)


class _Capture:
    """Frames of a ``cv2.VideoCapture`` (a file or a device), RGB; None at the end."""

    def __init__(self, spec: str, role: str, camera_size: tuple[int, int] | None = None) -> None:
        # FFmpeg prints its own complaints about a damaged file ("moov atom not found") straight to stderr;
        # read once, when OpenCV first loads FFmpeg. A user's own setting wins.
        os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
        import cv2

        m = _CAMERA.match(spec)
        self.live = m is not None
        if self.live:
            with _quiet_opencv():
                self.cap = cv2.VideoCapture(int(m.group(1)))
            if not self.cap.isOpened():
                raise ValueError(f"cannot open {spec} (no capture device {m.group(1)}, or it is busy)")
            if camera_size is not None:
                # Many cameras start in a small mode (a side-by-side one in half its width): ask for the size.
                self.cap.set(cv2.CAP_PROP_FRAME_WIDTH, camera_size[0])
                self.cap.set(cv2.CAP_PROP_FRAME_HEIGHT, camera_size[1])
        else:
            path = Path(spec)
            if not path.is_file():
                raise FileNotFoundError(f"{role} video not found: {spec}")
            with _quiet_opencv():
                self.cap = cv2.VideoCapture(str(path))
            if not self.cap.isOpened():
                self.cap.release()
                raise ValueError(f"cannot open {role} video {spec}: not a video OpenCV decodes (or an MP4 "
                                 f"truncated before its index was written)")
        fps = float(self.cap.get(cv2.CAP_PROP_FPS) or 0.0)
        self.fps = fps if math.isfinite(fps) and 0.0 < fps < 1000.0 else None
        count = int(self.cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0) if not self.live else 0
        self.count = count if count > 0 else None

    def read(self) -> np.ndarray | None:
        import cv2

        ok, frame = self.cap.read()
        if not ok or frame is None:
            return None
        return cv2.cvtColor(frame, cv2.COLOR_BGR2RGB) if frame.ndim == 3 else frame

    def close(self) -> None:
        self.cap.release()


class _Images:
    """A sorted list of image files, read one by one."""

    live = False
    fps = None

    def __init__(self, files: list[Path]) -> None:
        self.files = files
        self.count = len(files)
        self._next = 0

    def read(self) -> np.ndarray | None:
        from .data.io import read_image

        if self._next >= len(self.files):
            return None
        path = self.files[self._next]
        self._next += 1
        return read_image(path)

    def close(self) -> None:
        pass


def _is_image_spec(spec: str) -> bool:
    from .pairs import IMAGE_SUFFIXES

    path = Path(spec)
    return globlib.has_magic(spec) or path.is_dir() or path.suffix.lower() in IMAGE_SUFFIXES


def _open_one(spec: str, role: str, camera_size: tuple[int, int] | None = None):
    from .pairs import expand_images

    if _CAMERA.match(spec) or not _is_image_spec(spec):
        return _Capture(spec, role, camera_size)
    return _Images(expand_images(spec, role)[1])


@dataclass
class StereoStream:
    """Raw stereo frames, RGB (or grey/uint16 as the images are stored), one pair per iteration.

    Attributes:
        fps: the source's frame rate, None when it has none (image sequences).
        count: how many frames the source says it holds (None: unknown or live).
        live: a capture device (frames keep coming until it stops or the run is stopped).
        description: how the source is called in messages.
        frames_read: pairs produced so far.
    """

    left: object
    right: object | None
    sbs: bool
    description: str
    frames_read: int = 0

    @property
    def fps(self) -> float | None:
        return self.left.fps if self.left.fps is not None else getattr(self.right, "fps", None)

    @property
    def count(self) -> int | None:
        counts = [c for c in (self.left.count, getattr(self.right, "count", None)) if c is not None]
        return min(counts) if counts else None

    @property
    def live(self) -> bool:
        return bool(self.left.live or getattr(self.right, "live", False))

    def __iter__(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        while True:
            left = self.left.read()
            right = self.right.read() if self.right is not None else None
            if left is None or (self.right is not None and right is None):
                return
            if self.sbs:
                left, right = split_side_by_side(left)
            self.frames_read += 1
            yield left, right

    def close(self) -> None:
        self.left.close()
        if self.right is not None:
            self.right.close()


def open_stream(source: str, right: str | None = None, sbs: bool = False,
                camera_size: tuple[int, int] | None = None) -> StereoStream:
    """Open a stereo source.

    Args:
        source: a video file, a folder or glob of images, or ``camera:N``.
        right: the right view's source (same kinds); None with ``sbs``.
        sbs: ``source`` holds side-by-side frames, left view in the left half.
        camera_size: ``(width, height)`` in pixels to ask a ``camera:N`` device for (whole frames; the
            device may give another size, which the frames then have).

    Raises:
        ValueError: both or neither of ``right`` and ``sbs``, a source OpenCV cannot open, or two image
            sequences that do not pair up.
        FileNotFoundError: a file, folder or glob that finds nothing.
    """
    from .pairs import match_pairs

    if sbs and right is not None:
        raise ValueError("give RIGHT or --sbs, not both")
    if not sbs and right is None:
        raise ValueError("the right view is missing: give RIGHT (a second video, folder or glob), or --sbs "
                         "for side-by-side frames")
    if right is not None and _is_image_spec(source) and _is_image_spec(right) and not _CAMERA.match(source):
        # Two image sequences pair by name, exactly as `lightstereo predict` pairs them.
        pairs = match_pairs(source, right)
        return StereoStream(_Images([p.left for p in pairs]), _Images([p.right for p in pairs]), False,
                            f"{source} + {right}")
    left_reader = _open_one(source, "left" if right is not None else "side-by-side", camera_size)
    try:
        right_reader = _open_one(right, "right", camera_size) if right is not None else None
    except BaseException:
        left_reader.close()
        raise
    return StereoStream(left_reader, right_reader, sbs, source if right is None else f"{source} + {right}")


# ---------------------------------------------------------------------------------------- pipeline

@dataclass
class PipelineStats:
    """What :func:`run_pipeline` did.

    Attributes:
        frames: frames written.
        dropped: frames of a live source dropped because the network was behind.
        wall_s: seconds from the start to the last frame written.
        latency_s: per frame, seconds from the end of its decoding to the end of its writing.
        infer_s: per frame, seconds of inference.
        done_at: per frame, the time it was written (``time.perf_counter``).
        stopped: why the stream ended before the source did (a decoding error, Ctrl-C), or None.
    """

    frames: int = 0
    dropped: int = 0
    wall_s: float = 0.0
    latency_s: list[float] = field(default_factory=list)
    infer_s: list[float] = field(default_factory=list)
    done_at: list[float] = field(default_factory=list)
    stopped: str | None = None

    @property
    def fps(self) -> float:
        """Steady throughput: frames per second between the first and the last frame written (the first
        frame's start-up, such as a backend's compilation, left out); over the whole run for one frame."""
        if self.frames >= 2 and self.done_at[-1] > self.done_at[0]:
            return (self.frames - 1) / (self.done_at[-1] - self.done_at[0])
        return self.frames / self.wall_s if self.wall_s > 0 else 0.0


_END = object()


def _put(q: queue.Queue, item, stop: threading.Event, abort: Callable[[], bool] = lambda: False) -> bool:
    """Blocking put that gives up when ``stop`` is set or ``abort()`` says so; True when put."""
    while True:
        if stop.is_set() or abort():
            return False
        try:
            q.put(item, timeout=0.05)
            return True
        except queue.Full:
            continue


def run_pipeline(frames: Iterable, infer: Callable, write: Callable[[int, object], None], queue_size: int = 4,
                 requests: int = 1, live: bool = False, on_written: Callable[[int], None] | None = None) -> PipelineStats:
    """Run ``write(index, infer(item))`` over ``frames`` with the three stages overlapped.

    Iterating ``frames`` (decoding, rectifying) runs in a reader thread, ``infer`` in the calling thread
    (or in a pool of ``requests`` threads, results still written in order), ``write`` in a writer thread.

    Args:
        frames: the items; an exception while iterating ends the stream (raised when no item came).
        infer: one item -> one result.
        write: ``(index, result)``, called in order.
        queue_size: items waiting between two stages, at most.
        requests: inference calls in flight at once (only for an ``infer`` that is safe to call from
            several threads, e.g. a backend with asynchronous requests).
        live: drop the oldest waiting item instead of waiting when inference is behind.
        on_written: called with each index once written (progress bars).

    Returns:
        :class:`PipelineStats`. Ctrl-C ends the run after the frames already inferred are written.

    Raises:
        whatever ``infer`` or ``write`` raised, after the writer has finished what it had.
    """
    if queue_size < 1 or requests < 1:
        raise ValueError(f"queue_size and requests must be at least 1, got {queue_size} and {requests}")
    return _Pipeline(frames, infer, write, queue_size, requests, live, on_written).run()


class _Pipeline:
    """The three stages of :func:`run_pipeline` and the state they share."""

    def __init__(self, frames: Iterable, infer: Callable, write: Callable[[int, object], None], queue_size: int,
                 requests: int, live: bool, on_written: Callable[[int], None] | None) -> None:
        self.frames, self.infer, self.write = frames, infer, write
        self.requests, self.live, self.on_written = requests, live, on_written
        self.stats = PipelineStats()
        self.q_in: queue.Queue = queue.Queue(maxsize=queue_size)
        self.q_out: queue.Queue = queue.Queue(maxsize=queue_size)
        self.stop = threading.Event()
        self.errors: dict[str, BaseException] = {}
        self.lock = threading.Lock()
        self.inferred = 0

    def run(self) -> PipelineStats:
        t_start = time.perf_counter()
        read_thread = threading.Thread(target=self._reader, name="lightstereo-decode", daemon=True)
        write_thread = threading.Thread(target=self._writer, name="lightstereo-encode", daemon=True)
        read_thread.start()
        write_thread.start()
        pool = ThreadPoolExecutor(self.requests, thread_name_prefix="lightstereo-infer") if self.requests > 1 else None
        try:
            self._infer_all(pool)
        except KeyboardInterrupt:
            self.stats.stopped = "Ctrl-C"
        finally:
            self.stop.set()
            if pool is not None:
                pool.shutdown(wait=True, cancel_futures=True)
            # The writer finishes what it was handed, then ends: the caller's file stays whole.
            while write_thread.is_alive():
                try:
                    self.q_out.put(_END, timeout=0.05)
                    break
                except queue.Full:
                    continue
            write_thread.join()
            read_thread.join(timeout=2.0)
        self._raise_or_note_errors()
        self.stats.wall_s = time.perf_counter() - t_start
        return self.stats

    def _reader(self) -> None:
        try:
            for i, item in enumerate(self.frames):
                entry = (i, item, time.perf_counter())
                if self.live:
                    self._put_dropping_oldest(entry)
                elif not _put(self.q_in, entry, self.stop):
                    return
                if self.stop.is_set():
                    return
        except BaseException as exc:  # noqa: BLE001 - handed to the calling thread, which decides
            self.errors["reader"] = exc
        finally:
            _put(self.q_in, _END, self.stop)

    def _put_dropping_oldest(self, entry) -> None:
        while True:
            try:
                self.q_in.put_nowait(entry)
                return
            except queue.Full:
                try:
                    self.q_in.get_nowait()
                    with self.lock:
                        self.stats.dropped += 1
                except queue.Empty:
                    pass

    def _writer(self) -> None:
        stats = self.stats
        try:
            while True:
                item = self.q_out.get()
                if item is _END:
                    return
                i, result, t_decoded = item
                self.write(i, result)
                now = time.perf_counter()
                stats.latency_s.append(now - t_decoded)
                stats.done_at.append(now)
                stats.frames += 1
                if self.on_written is not None:
                    self.on_written(i)
        except BaseException as exc:  # noqa: BLE001 - re-raised in the calling thread
            self.errors["writer"] = exc
            self.stop.set()

    def _writer_failed(self) -> bool:
        return "writer" in self.errors

    def _timed(self, item):
        t0 = time.perf_counter()
        result = self.infer(item)
        return result, time.perf_counter() - t0

    def _hand_on(self, i, result, seconds, t_decoded) -> None:
        self.stats.infer_s.append(seconds)
        if not _put(self.q_out, (i, result, t_decoded), threading.Event(), self._writer_failed):
            raise self.errors["writer"]

    def _infer_all(self, pool: ThreadPoolExecutor | None) -> None:
        pending: deque = deque()
        while True:
            try:
                item = self.q_in.get(timeout=0.05)
            except queue.Empty:
                if self._writer_failed():
                    raise self.errors["writer"]
                continue
            if item is _END:
                break
            i, frame, t_decoded = item
            if pool is None:
                self._hand_on(i, *self._timed(frame), t_decoded)
            else:
                pending.append((i, pool.submit(self._timed, frame), t_decoded))
                while len(pending) >= self.requests:
                    j, future, t_j = pending.popleft()
                    self._hand_on(j, *future.result(), t_j)
            self.inferred += 1
        while pending:
            j, future, t_j = pending.popleft()
            self._hand_on(j, *future.result(), t_j)

    def _raise_or_note_errors(self) -> None:
        if "writer" in self.errors:
            raise self.errors["writer"]
        if "reader" in self.errors:
            exc = self.errors["reader"]
            if self.inferred == 0 and self.stats.stopped is None:
                raise exc
            message = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            self.stats.stopped = self.stats.stopped or f"frame {self.inferred}: {message}"


# ------------------------------------------------------------------------------------------ writer

class DisparityVideoWriter:
    """Colourised disparity frames into an MP4 file, and optionally each frame as a 16-bit PNG.

    Args:
        path: the ``.mp4`` file; written as a temporary file beside it and renamed by :meth:`close`.
        fps: frame rate of the video.
        color_range: ``(min, max)`` disparity in pixels mapped to the two ends of the Turbo scale; None
            fixes it from the first frame (its valid minimum and maximum), so the colours do not flicker.
        frames_dir: when given, frame ``i`` is also written as ``frames_dir/{i:06d}_disp.png`` (KITTI's
            uint16 ``round(256 * d)``, 0 = invalid).

    Frames of an odd width or height are padded with one black column or row (MPEG-4 needs even sizes).
    """

    def __init__(self, path: str | os.PathLike, fps: float, color_range: tuple[float, float] | None = None,
                 frames_dir: str | os.PathLike | None = None) -> None:
        if not (math.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be positive, got {fps}")
        self.path = Path(path)
        if self.path.suffix.lower() != ".mp4":
            raise ValueError(f"the disparity video {self.path} must be a .mp4 file")
        self.fps = float(fps)
        self.color_range = tuple(color_range) if color_range is not None else None
        self.frames_dir = Path(frames_dir) if frames_dir is not None else None
        self.frames = 0
        self.size: tuple[int, int] | None = None  # (width, height) of the disparity maps
        self._writer = None
        self._tmp: Path | None = None

    def _open(self, width: int, height: int) -> None:
        import cv2

        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=f".{self.path.stem}.", suffix=".tmp.mp4")
        os.close(fd)
        self._tmp = Path(tmp)
        size = (width + width % 2, height + height % 2)
        self._writer = cv2.VideoWriter(str(self._tmp), cv2.VideoWriter_fourcc(*"mp4v"), self.fps, size)
        if not self._writer.isOpened():
            self._writer = None
            self._tmp.unlink(missing_ok=True)
            raise ValueError("OpenCV cannot write MP4 (mp4v) video here: its FFmpeg backend is missing")
        self.size = (width, height)

    def write(self, index: int, result) -> np.ndarray:
        """Add one frame: ``result`` has ``disparity`` (float ``[H, W]``, pixels) and ``valid`` (bool).
        Returns the colourised frame written, RGB uint8 ``[H, W, 3]`` (for a live view)."""
        import cv2

        from .data.io import write_kitti_disparity
        from .viz import colorize_disparity

        disp, valid = result.disparity, result.valid
        h, w = disp.shape
        if self._writer is None:
            self._open(w, h)
        elif (w, h) != self.size:
            raise ValueError(f"frame {index} is {w}x{h}, the video is {self.size[0]}x{self.size[1]}")
        if self.color_range is None:
            from .viz import disparity_range

            self.color_range = disparity_range(disp, valid)
        rgb = colorize_disparity(disp, *self.color_range, valid=valid)
        bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
        if w % 2 or h % 2:
            bgr = cv2.copyMakeBorder(bgr, 0, h % 2, 0, w % 2, cv2.BORDER_CONSTANT, value=0)
        self._writer.write(bgr)
        if self.frames_dir is not None:
            write_kitti_disparity(self.frames_dir / f"{index:06d}_disp.png", disp, valid)
        self.frames += 1
        return rgb

    def close(self) -> int:
        """Finalise the MP4 and move it into place; returns the frames it holds (no file for none)."""
        if self._writer is not None:
            self._writer.release()
            self._writer = None
            if self.frames:
                umask = os.umask(0)  # mkstemp made it 0600: give it the permissions open() would have
                os.umask(umask)
                os.chmod(self._tmp, 0o666 & ~umask)
                os.replace(self._tmp, self.path)
            else:
                self._tmp.unlink(missing_ok=True)
        return self.frames
