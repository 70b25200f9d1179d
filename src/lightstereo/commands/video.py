"""``lightstereo video``: a disparity video from a stereo video, an image sequence or a stereo camera.

SOURCE is a video file, a folder or glob of images (quote it), or camera:N (OpenCV capture device N);
RIGHT is the right view's video, folder or glob, or leave it out and give --sbs for side-by-side frames
(left half = left view). The output folder receives:

- disparity.mp4: the colourised disparity (Turbo, far = blue), one frame per input frame, at the input's
  frame rate (image sequences: --fps); the colour scale is the first frame's range unless --color-range;
- with --save-frames, frames/{index:06d}_disp.png: uint16 round(256 * d), 0 = invalid (KITTI's encoding).

Each frame's disparity is what `lightstereo predict` gives for the same pair and options: the same
pipeline (docs/pipeline.md), with the stages that measure the camera measured once per stream, on its
first frames, as below (--network-only: the network alone, at its own frame rate). Decoding, the
pipeline and encoding overlap. A file that ends early (truncated), a camera that disconnects, or
Ctrl-C end the run with what was written kept: the MP4 is finalised. A live camera drops frames while
the pipeline is busy, so the video shows the latest view; the frame numbers in frames/ then have gaps.
frames/ keeps only this run's frames: an earlier run's {index:06d}_disp.png files that this run did not
write are removed (other files there are left alone).

--mode throughput keeps several frames in flight at once (OpenVINO's THROUGHPUT hint, one infer request
per frame in flight): more frames per second on several cores, each frame a little later. It is the
default for video files and image sequences on the openvino backend (auto picks it on the CPU); live
cameras default to latency, where each frame should be shown as soon as possible; other backends run
one frame at a time (latency only). Both modes give the same disparities in fp32 (within 1e-3 px); in
bf16, auto's choice on CPUs with bf16 units, within about 0.1 px (the streams split the arithmetic
differently).

--rows fix (the default) measures how far the right view's rows are off the left's, as predict does, on
the first frame that gives an estimate (at most the first 10), and moves every later right frame back
by it: a rig's offset is its own, and one measurement keeps the frames consistent. check only reports
it; off skips it.

--denoise auto (the default, as in predict) reads the camera's noise on its first 3 frames and takes
the lower median of the readings (one frame may read wrong), as --rows measures its offset once: when
it is noise over plain surface, every frame's views are smoothed for that level before the network
(about 50 ms per 640x480 view), as with --denoise LEVEL, in one pass; else frames are matched as
given. Those first frames wait for the decision. A line after the summary says which. --denoise off
skips it.

--scale auto (the default, as in predict) decides each frame's factor from a first pass; a compiled
backend (OpenVINO, ONNX Runtime) builds each new input shape once, so the first frames of a stream
are slow. --scale 1 keeps one shape.

--serve [HOST:]PORT shows the run live in a browser: http://localhost:PORT/ is a page with the left
view beside the colourised disparity as each frame is written (an MJPEG stream, /stream.mjpg; no GUI
needed, so it works on a headless robot through an SSH tunnel: ssh -L 8080:localhost:8080 robot). It
binds 127.0.0.1, this machine only, unless HOST is given (0.0.0.0: every interface, so anyone on the
network can watch); port 0 picks a free port. The URL is printed before the first frame; the server
stops when the run ends (--serve-linger SECONDS keeps the last frame up that long). Each viewer gets
the newest frame whenever its connection takes one: a slow or stalled viewer misses frames, never the
run or its files. --show opens a window instead where OpenCV has a GUI; the headless OpenCV (contrib)
that lightstereo installs has none, and --show then says so and stops before anything is written.
"""
from __future__ import annotations

import argparse
import itertools
import re
import sys
from pathlib import Path

import numpy as np


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from .predict import add_model_arguments, add_pipeline_arguments

    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = __doc__.split("\n\n", 1)[1]
    parser.add_argument("source", metavar="SOURCE", help="video file, image folder or glob, or camera:N")
    parser.add_argument("right", metavar="RIGHT", nargs="?", default=None,
                        help="the right view's video, folder or glob (leave out with --sbs)")
    parser.add_argument("-o", "--output", default="video_out", metavar="OUT_DIR", help="output folder (default: %(default)s)")
    parser.add_argument("--sbs", action="store_true", help="side-by-side frames: left half = left view")
    parser.add_argument("--calib", default=None, metavar="FILE",
                        help="stereo.yaml from lightstereo calibrate: undistort and rectify each frame first "
                             "(a Middlebury/KITTI file only checks the frame size)")
    parser.add_argument("--camera-size", default=None, metavar="WxH",
                        help="frame size to ask camera:N for, whole frames (a side-by-side camera often starts "
                             "in a small mode: e.g. 2560x720)")
    parser.add_argument("--max-frames", type=int, default=None, metavar="N", help="stop after N frames")
    parser.add_argument("--save-frames", action="store_true", help="also write each frame's disparity as a 16-bit PNG")
    parser.add_argument("--fps", type=float, default=None,
                        help="frame rate of the output (default: the source's; 30 for image sequences)")
    parser.add_argument("--color-range", type=float, nargs=2, default=None, metavar=("MIN", "MAX"),
                        help="disparity range of the colour scale, pixels (default: the first frame's)")
    # Checked in run(), not by argparse choices, so that a wrong value is one line on stderr.
    parser.add_argument("--mode", default=None, metavar="latency|throughput",
                        help="throughput: several frames in flight (OpenVINO only), latency: one at a time "
                             "(default: throughput for files and image sequences on the openvino backend, "
                             "auto included where it picks OpenVINO; latency for camera:N and other backends)")
    parser.add_argument("--serve", default=None, metavar="[HOST:]PORT",
                        help="watch it live: a page with the left view and the disparity at http://HOST:PORT/ "
                             "(HOST: 127.0.0.1, this machine only, unless given; 0.0.0.0 for every interface; "
                             "port 0 picks a free one)")
    parser.add_argument("--serve-linger", type=float, default=0.0, metavar="SECONDS",
                        help="with --serve, keep the page up with the last frame this long after the run (default: 0)")
    parser.add_argument("--show", action="store_true",
                        help="show the left view and the disparity in a window (OpenCV with a GUI only: the "
                             "headless build installed with lightstereo has none, use --serve there)")
    add_model_arguments(parser)
    add_pipeline_arguments(parser)


def _check_size(left: np.ndarray, right: np.ndarray, expected_size) -> None:
    from ..pipeline.scale import MIN_SIDE

    h, w = left.shape[:2]
    if right.shape[:2] != (h, w):
        raise ValueError(f"left and right frames differ in size: {w}x{h} and {right.shape[1]}x{right.shape[0]}")
    if expected_size is not None and (w, h) != expected_size:
        raise ValueError(f"the calibration is for {expected_size[0]}x{expected_size[1]} frames but the frames "
                         f"are {w}x{h}")
    if min(h, w) < MIN_SIDE:
        raise ValueError(f"frames too small: {w}x{h}, each side must be at least {MIN_SIDE} px")


ROW_FRAMES = 10  # --rows: frames tried for an estimate of the vertical offset before giving up
NOISE_FRAMES = 3  # --denoise auto: frames whose noise is read; the lower median of the readings is taken


class RowFixer:
    """The rig's vertical offset, measured once (:func:`lightstereo.pipeline.rows.row_offset` on the first frame
    that gives one, of at most ``ROW_FRAMES``), and with ``fix`` every later right frame moved back by
    it when that frame's views match better moved (:func:`lightstereo.pipeline.rows.checked_correction`). When
    none of those frames gives an estimate, ``fix`` searches the last one's pixels for the shift
    (:func:`lightstereo.pipeline.rows.searched_shift`)."""

    def __init__(self, mode: str) -> None:
        self.mode = mode
        self.offset = None       # RowOffset once measured
        self.frame = None        # index of the frame it was measured on
        self.shift = 0.0         # what shift_rows applies to each right frame ...
        self.tilt = 0.0          # ... with this tilt
        self.tried = 0

    def __call__(self, index: int, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        from ..pipeline.rows import checked_correction, row_offset, searched_shift, shift_rows

        if self.mode != "off" and self.offset is None and self.tried < ROW_FRAMES:
            self.tried += 1
            self.offset = row_offset(left, right)
            if self.offset is not None:
                self.frame = index
                if self.mode == "fix":
                    self.shift, self.tilt = checked_correction(left, right, self.offset)
            elif self.mode == "fix" and self.tried == ROW_FRAMES:
                self.shift = searched_shift(left, right)
                self.frame = index
        return shift_rows(right, self.shift, tilt=self.tilt) if self.shift or self.tilt else right

    def summary(self) -> str | None:
        """One line on what was measured and done, or None with ``off``."""
        if self.mode == "off":
            return None
        if self.offset is None:
            line = f"rows: no estimate of the vertical offset in the first {self.tried} frame(s) (too few corners)"
            if self.shift:
                line += (f"; the pixels of frame {self.frame} put it at {-self.shift:+.2f} px: every frame's right "
                         f"view moved {self.shift:+.2f} px vertically")
            return line
        line = f"rows: the right view is {self.offset.dy:+.2f} px off (frame {self.frame}, {self.offset.tracks} corners)"
        if self.tilt:
            line += f", tilted {self.offset.tilt:+.2f} px across"
        if self.shift or self.tilt:
            return line + (f"; every frame's right view moved {self.shift:+.2f} px vertically"
                           + (f", tilted {self.tilt:+.2f} px across" if self.tilt else ""))
        if self.mode != "fix":
            return line
        from ..pipeline.rows import row_correction, tilt_correction

        refused = row_correction(self.offset) or tilt_correction(self.offset)
        return line + ("; left alone: the views match worse moved" if refused else "; left alone")


class NoiseMeter:
    """``--denoise auto`` for a stream: the camera's noise measured on each of its first ``frames``
    frames (:meth:`~lightstereo.predict.StereoPredictor.noise_level`) and the lower median of those
    readings given to the predictor, so that every frame is smoothed for it (or none is), in one pass,
    without a gate to read per frame. A median, because one frame can read wrong: a live camera's
    first frames may still be settling their exposure, and a pair whose first pass fails reads high
    between its views."""

    def __init__(self, predictor, frames: int = NOISE_FRAMES) -> None:
        self.predictor = predictor
        self.mode = predictor.pipeline.denoise  # "off", "auto" or a level given
        self.frames = frames
        self.readings: list[float] = []
        self.level = None              # what was decided (auto)

    @property
    def deciding(self) -> bool:
        return self.mode == "auto" and self.level is None

    def __call__(self, left: np.ndarray, right: np.ndarray) -> bool:
        """Read one more frame while deciding; True once the level is set (or none is to be read)."""
        if self.deciding:
            self.readings.append(self.predictor.noise_level(left, right))
            if len(self.readings) >= self.frames:
                self.decide()
        return not self.deciding

    def decide(self) -> None:
        """Set the level from the readings so far (the stream may end before ``frames`` of them)."""
        if self.deciding and self.readings:
            self.level = float(sorted(self.readings)[(len(self.readings) - 1) // 2])  # a reading actually taken
            self.predictor.pipeline = self.predictor.pipeline.replace(denoise=self.level if self.level else "off")

    def summary(self) -> str | None:
        """One line on what was measured and done, or None when nothing was."""
        if self.mode == "off" or (self.mode == "auto" and self.level is None):
            return None
        if self.mode != "auto":
            return f"denoise: every frame smoothed for {self.mode:g} grey levels of noise (given)"
        n = len(self.readings)
        frames = "frame 0" if n == 1 else f"frames 0-{n - 1}"
        readings = ", ".join(f"{r:.2f}" for r in self.readings)
        if self.level:
            return (f"denoise: {frames} read {readings} grey levels of noise over plain surface; every frame "
                    f"smoothed for {self.level:.2f} (as --denoise {self.level:.2f})")
        return f"denoise: {frames} read {readings}: not noisy plain surface; frames matched as given"


def _frames(first, rest, rectifier, max_frames, expected_size, rows: RowFixer | None = None,
            noise: NoiseMeter | None = None):
    """The pairs the network sees: raw frames checked, then rectified, then (``rows``) moved back into
    line, and (``noise``) the first ones measured for their noise; runs in the pipeline's reader thread.
    While the noise is being measured the frames are held back, so that no frame is inferred before its
    level is set, and then yielded in order."""
    pairs = itertools.chain([first], rest)
    held = []
    try:
        for i, (left, right) in enumerate(pairs):
            if max_frames is not None and i >= max_frames:
                break
            _check_size(left, right, expected_size)
            if rectifier is not None:
                left, right = rectifier(left, right)
            if rows is not None:
                right = rows(i, left, right)
            if noise is not None and noise.deciding:
                held.append((left, right))
                if noise(left, right):
                    yield from held
                    held = []
                continue
            yield left, right
    except Exception:
        if held:  # a frame failed while the level was being measured: the frames before it still count
            noise.decide()
            yield from held
        raise
    if held:
        noise.decide()  # the stream ended while the level was still being measured
        yield from held


MODES = ("latency", "throughput")
_FRAME_NAME = re.compile(r"^(\d{6})_disp\.png$")


def default_mode(backend: str, device: str, live: bool) -> str:
    """``throughput`` for a file or image sequence on OpenVINO (``auto`` where it picks OpenVINO), else
    ``latency`` (a live camera, where a frame's latency matters, or a backend that runs one call at a time)."""
    if live:
        return "latency"
    name = str(backend).lower()
    if name == "auto":
        from ..backends import resolve_auto
        from ..utils import resolve_device

        name = resolve_auto(resolve_device(str(device)))[0]
    return "throughput" if name == "openvino" else "latency"


def remove_stale_frames(frames_dir: Path, written: set[int]) -> list[Path]:
    """Delete the ``{index:06d}_disp.png`` files in ``frames_dir`` whose index is not in ``written``
    (an earlier, longer run's); any other file stays. Returns what was deleted."""
    removed = []
    if not frames_dir.is_dir():
        return removed
    for path in sorted(frames_dir.iterdir()):
        m = _FRAME_NAME.match(path.name)
        if m and int(m.group(1)) not in written and path.is_file():
            path.unlink()
            removed.append(path)
    return removed


def _checked_arguments(args: argparse.Namespace) -> tuple[Path, tuple[int, int] | None, tuple[str, int] | None]:
    """Refuse bad options before anything is opened; returns the output folder, ``--camera-size`` and
    ``--serve``'s ``(host, port)``."""
    from ..cli import CLIError
    from ..serve import parse_serve_address, window_refusal

    if args.max_frames is not None and args.max_frames < 1:
        raise CLIError(f"--max-frames must be at least 1, got {args.max_frames}")
    if args.fps is not None and not (np.isfinite(args.fps) and args.fps > 0):
        raise CLIError(f"--fps must be positive, got {args.fps}")
    if args.color_range is not None and not args.color_range[1] > args.color_range[0]:
        raise CLIError(f"--color-range MIN MAX needs MAX > MIN, got {args.color_range[0]} {args.color_range[1]}")
    if args.mode is not None and args.mode not in MODES:
        raise CLIError(f"--mode must be latency or throughput, got {args.mode!r}")
    out_dir = Path(args.output)
    if out_dir.exists() and not out_dir.is_dir():
        raise CLIError(f"output {out_dir} exists and is not a folder")
    camera_size = None
    if args.camera_size is not None:
        m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", args.camera_size)
        if not m or min(int(m.group(1)), int(m.group(2))) < 1:
            raise CLIError(f"--camera-size must be WIDTHxHEIGHT in pixels, e.g. 2560x720, got {args.camera_size!r}")
        camera_size = (int(m.group(1)), int(m.group(2)))
    serve = parse_serve_address(args.serve) if args.serve is not None else None
    if not (np.isfinite(args.serve_linger) and args.serve_linger >= 0):
        raise CLIError(f"--serve-linger must be 0 or more seconds, got {args.serve_linger}")
    if args.serve_linger and serve is None:
        raise CLIError("--serve-linger keeps the page of --serve up: give --serve [HOST:]PORT too")
    if args.show and (why := window_refusal()) is not None:
        raise CLIError(why)
    return out_dir, camera_size, serve


def _calibration(path: str | None):
    """``(rectifier or None, expected (width, height) or None)`` from ``--calib``: a stereo.yaml from
    calibrate rectifies raw frames; a Middlebury / KITTI file only states the size it was made for."""
    if path is None:
        return None, None
    from ..calib import is_stereo_yaml
    from ..data.io import read_calib
    from .rectify import load_rectifying_calibration

    if not Path(path).is_file():
        raise FileNotFoundError(f"calibration file not found: {path}")
    if is_stereo_yaml(path):
        calib = load_rectifying_calibration(path)
        return calib.rectifier(), (calib.width, calib.height)
    c = read_calib(path)
    return None, ((c.width, c.height) if c.width is not None and c.height is not None else None)


def _start_live_views(args: argparse.Namespace, serve: tuple[str, int] | None) -> list:
    """``--serve``'s server (bound here: a port in use is refused before anything is opened) and ``--show``'s
    window, started, so that they are up before the first frame."""
    from ..serve import LiveServer, LiveWindow

    views = []
    if serve is not None:
        server = LiveServer(*serve, title=f"lightstereo video {Path(args.source).name}")
        views.append(server.start())
        where = " (every interface)" if server.host in ("0.0.0.0", "::") else ""
        print(f"live view at {server.url}{where}", file=sys.stderr)
    if args.show:
        views.append(LiveWindow().start())
    return views


def run(args: argparse.Namespace) -> int:
    import time

    out_dir, camera_size, serve = _checked_arguments(args)
    views = _start_live_views(args, serve)
    try:
        stats = _run(args, out_dir, camera_size, views)
        if serve is not None and args.serve_linger > 0 and stats.stopped != "Ctrl-C":
            print(f"live view: the last frame stays up at {views[0].url} for {args.serve_linger:g} s (Ctrl-C "
                  f"ends it)", file=sys.stderr)
            try:
                time.sleep(args.serve_linger)
            except KeyboardInterrupt:
                pass  # the outputs are complete: ending the page early is no failure
        return 0
    finally:
        for view in views:
            view.close()


def _run(args: argparse.Namespace, out_dir: Path, camera_size: tuple[int, int] | None, views: list):
    """The run itself, each frame also handed to ``views``; returns the pipeline's stats."""
    from tqdm import tqdm

    from ..cli import CLIError
    from ..video import DEFAULT_FPS, DisparityVideoWriter, open_stream, run_pipeline
    from .predict import build_predictor, pipeline_from_args

    rectifier, expected_size = _calibration(args.calib)
    stream = open_stream(args.source, args.right, args.sbs, camera_size)
    try:
        # The first frame is read here, so that a source with no frame or of the wrong size is refused
        # before anything is built or written.
        rest = iter(stream)
        first = next(rest, None)
        if first is None:
            raise CLIError(f"no frame could be read from {stream.description}")
        if camera_size is not None and stream.live:
            w_got = first[0].shape[1] * (2 if args.sbs else 1)
            if (w_got, first[0].shape[0]) != camera_size:
                print(f"warning: the camera gives {w_got}x{first[0].shape[0]} frames, not the {camera_size[0]}x"
                      f"{camera_size[1]} asked for", file=sys.stderr)
        _check_size(*first, expected_size)
        fps = args.fps or stream.fps or DEFAULT_FPS
        mode = args.mode or default_mode(args.backend, args.device, stream.live)
        # Rows are the RowFixer's, measured once for the stream: the predictor does not measure each pair again.
        pipeline = pipeline_from_args(args)
        predictor = build_predictor(args, pipeline.replace(rows="off"), mode=mode)
        # Built now (OpenVINO compiles here), so that the number of requests in flight is known.
        requests = predictor.prepare(*(rectifier(*first)[0] if rectifier is not None else first[0]).shape[:2])
        writer = DisparityVideoWriter(out_dir / "disparity.mp4", fps,
                                      tuple(args.color_range) if args.color_range else None,
                                      out_dir / "frames" if args.save_frames else None)
        total = stream.count
        if args.max_frames is not None:
            total = min(total, args.max_frames) if total is not None else args.max_frames
        bar = tqdm(total=None if stream.live else total, desc="video", unit="frame", file=sys.stderr,
                   disable=total is not None and total < 2)
        written_indices: set[int] = set()
        rows = RowFixer(pipeline.rows)
        noise = NoiseMeter(predictor)

        def on_written(index: int) -> None:
            written_indices.add(index)
            bar.update(1)

        def write(index: int, inferred) -> None:
            left, result = inferred
            colours = writer.write(index, result)
            for view in views:  # only hands the frame on: the views encode and send in their own threads
                view.publish(left, colours)

        try:
            stats = run_pipeline(_frames(first, rest, rectifier, args.max_frames, expected_size, rows, noise),
                                 lambda pair: (pair[0], predictor(*pair)), write, queue_size=max(2, requests),
                                 requests=requests, live=stream.live, on_written=on_written)
        finally:
            bar.close()
            written = writer.close()
            if args.save_frames:
                remove_stale_frames(out_dir / "frames", written_indices)
    finally:
        stream.close()
    if written == 0:
        raise CLIError(f"no frame could be read from {stream.description}")
    if stats.stopped:
        print(f"warning: stopped ({stats.stopped}); the outputs hold the {written} frame(s) before", file=sys.stderr)
    elif stream.count is not None and not stream.live and args.max_frames is None and written < stream.count:
        print(f"warning: the source ended after {written} of the {stream.count} frames it announced (a truncated "
              f"file?); the outputs hold those {written}", file=sys.stderr)
    w, h = writer.size
    weights = predictor.weights if predictor.weights is not None else "none (UNTRAINED)"
    backend = predictor.backend
    resolved = getattr(getattr(predictor, "_backend", None), "name", None)  # what "auto" picked
    if resolved and resolved != backend:
        backend = f"{backend}: {resolved}"
    backend += f", {mode}" + (f" x{requests} requests" if mode == "throughput" else "")
    line = (f"{written} frames ({w}x{h}) with {predictor.config.name} (weights: {weights}, backend "
            f"{backend}, device {predictor.device}; {predictor.pipeline.replace(rows=pipeline.rows).describe()}) in {stats.wall_s:.2f} s: {stats.fps:.2f} frames/s, "
            f"median latency {1000 * np.median(stats.latency_s):.0f} ms (inference {1000 * np.median(stats.infer_s):.0f} ms)")
    if stats.dropped:
        line += f", {stats.dropped} frames dropped while the network was busy"
    print(line)
    for fixer in (rows, noise):
        if fixer.summary() is not None:
            print(fixer.summary())
    print(f"outputs in {out_dir}: disparity.mp4 ({written} frames, {fps:g} fps, colour scale "
          f"{writer.color_range[0]:.2f}..{writer.color_range[1]:.2f} px)" + (", frames/" if args.save_frames else ""))
    return stats
