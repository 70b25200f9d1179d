"""``lightstereo video`` and its pipeline: frames equal ``predict``, outputs stay valid when a source ends
early, the stages overlap, and bad input is refused with one line."""
from __future__ import annotations

import importlib.util
import re
import threading
import time
import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest

from lightstereo.cli import main
from lightstereo.pipeline import PipelineConfig
from lightstereo.data.io import read_kitti_disparity, write_image
from lightstereo.data.synthetic import SyntheticStereo
from lightstereo.video import DisparityVideoWriter, PipelineStats, run_pipeline, split_side_by_side

FAST = ["--device", "cpu", "--backend", "torch", "--max-disp", "48", "--scale", "1"]  # untrained, small: speed only


def _video_predictor(backend: str = "torch", mode: str = "latency", **pipeline):
    """The predictor ``video`` builds with ``FAST``'s options (rows measured by the stream, not the
    predictor), seeded as the CLI seeds it: the same untrained network."""
    import argparse

    from lightstereo.commands.predict import build_predictor

    args = argparse.Namespace(model="lightstereo_s", weights=None, device="cpu", max_disp=48, backend=backend,
                              precision="fp32" if backend == "openvino" else None)
    config = PipelineConfig(scale=1.0, rows="off").replace(**pipeline)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return build_predictor(args, config, mode=mode)


def _write_video(path: Path, frames: list[np.ndarray], fps: float, fourcc: str = "FFV1") -> None:
    h, w = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, (w, h))
    assert writer.isOpened()
    for f in frames:
        writer.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    writer.release()


def _read_video(path: Path) -> tuple[list[np.ndarray], float]:
    cap = cv2.VideoCapture(str(path))
    assert cap.isOpened()
    fps = cap.get(cv2.CAP_PROP_FPS)
    frames = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(cv2.cvtColor(f, cv2.COLOR_BGR2RGB))
    cap.release()
    return frames, fps


def _random_sbs(n: int, h: int = 64, w: int = 96, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        left = cv2.resize(rng.integers(0, 256, (h // 4, w // 4 + 4, 3), dtype=np.uint8), (w + 16, h),
                          interpolation=cv2.INTER_CUBIC)
        out.append(np.concatenate([left[:, 16:], left[:, 12:w + 12]], axis=1))
    return out


def _refused(capsys, *argv) -> str:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rc = main(list(argv))
    err = capsys.readouterr().err.strip().splitlines()
    err = [line for line in err if not line.startswith("warning: no trained weights")]
    assert rc == 2 and len(err) == 1 and err[0].startswith("error: "), (rc, err)
    return err[0]


def test_sbs_video_matches_predict_and_ground_truth(tmp_path, capsys):
    """Side-by-side synthetic scenes (lossless FFV1): each frame's disparity equals `predict` on the same
    pair with the shipped weights and the same settings (scale auto, frame by frame), and is close to the
    ground truth."""
    ds = SyntheticStereo(num_samples=3, height=96, width=160, max_disp=32, seed=5)
    samples = [ds[i] for i in range(3)]
    _write_video(tmp_path / "sbs.avi", [np.concatenate([s["left"], s["right"]], axis=1) for s in samples], 12.0)
    rc = main(["video", str(tmp_path / "sbs.avi"), "--sbs", "-o", str(tmp_path / "out"), "--save-frames",
               "--device", "cpu", "--backend", "torch", "--scale", "auto"])
    text = capsys.readouterr().out
    assert rc == 0
    assert "3 frames (160x96)" in text and "frames/s" in text and "median latency" in text
    video, fps = _read_video(tmp_path / "out" / "disparity.mp4")
    assert len(video) == 3 and fps == pytest.approx(12.0) and video[0].shape == (96, 160, 3)
    # The pairs predict sees: the decoded frames' halves (FFV1 is lossless, so these are the scenes).
    decoded, _ = _read_video(tmp_path / "sbs.avi")
    for i, (frame, s) in enumerate(zip(decoded, samples)):
        left, right = split_side_by_side(frame)
        np.testing.assert_array_equal(left, s["left"])
        write_image(tmp_path / "left" / f"{i:06d}.png", left)
        write_image(tmp_path / "right" / f"{i:06d}.png", right)
    assert main(["predict", str(tmp_path / "left"), str(tmp_path / "right"), "-o", str(tmp_path / "pred"),
                 "--device", "cpu", "--backend", "torch"]) == 0
    capsys.readouterr()
    for i, s in enumerate(samples):
        d_video, v_video = read_kitti_disparity(tmp_path / "out" / "frames" / f"{i:06d}_disp.png")
        d_pred, v_pred = read_kitti_disparity(tmp_path / "pred" / f"{i:06d}_disp.png")
        np.testing.assert_array_equal(d_video, d_pred)
        np.testing.assert_array_equal(v_video, v_pred)
        # Close to the truth: EPE 0.81 / 1.97 / 2.84 px, bad-3 7 / 16 / 20 % on the non-occluded pixels.
        # Pairs this small (upsampled 2x) lose with the mirrored pass at their own size
        # (ScaleConfig.mirror_max, chosen on pairs from 256x448 up): 0.80 / 1.65 / 1.72 px at the scale.
        mask = s["valid"] & ~s["occluded"]
        err = np.abs(d_video - s["disp"])[mask]
        assert err.mean() < 3.2 and (err > 3).mean() < 0.25, (i, err.mean(), (err > 3).mean())


def test_image_folders_max_frames_and_fps(tmp_path, capsys):
    """Folders of left and right images, paired by name; --max-frames and --fps; the frames equal
    StereoPredictor's output on the same pairs, built as predict builds it."""
    frames = _random_sbs(3)
    for i, f in enumerate(frames):
        left, right = split_side_by_side(f)
        write_image(tmp_path / "cam" / f"left_{i:03d}.png", left)
        write_image(tmp_path / "cam" / f"right_{i:03d}.png", right)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rc = main(["video", str(tmp_path / "cam" / "left_*.png"), str(tmp_path / "cam" / "right_*.png"),
                   "-o", str(tmp_path / "out"), "--max-frames", "2", "--fps", "5", "--save-frames", *FAST])
    assert rc == 0
    assert "2 frames (96x64)" in capsys.readouterr().out
    video, fps = _read_video(tmp_path / "out" / "disparity.mp4")
    assert len(video) == 2 and fps == pytest.approx(5.0)
    assert sorted(p.name for p in (tmp_path / "out" / "frames").iterdir()) == ["000000_disp.png", "000001_disp.png"]
    predictor = _video_predictor()
    capsys.readouterr()
    for i in range(2):
        left, right = split_side_by_side(frames[i])
        r = predictor(left, right)
        d, valid = read_kitti_disparity(tmp_path / "out" / "frames" / f"{i:06d}_disp.png")
        np.testing.assert_array_equal(d, np.clip(np.rint(r.disparity * 256), 1, 65535) / 256.0)
        assert valid.all()


def test_denoise_auto_measures_the_noise_once_and_smooths_every_frame_for_it(tmp_path, capsys):
    """A noisy camera looking at a plain wall: the first frame's noise is measured and printed, and
    every frame equals predict with --denoise at that level (one pass each)."""
    rng = np.random.default_rng(4)
    wall = np.linspace(70.0, 180.0, 100)[None, :].repeat(64, 0)
    for i in range(3):
        views = [np.clip(np.rint(wall + 2.0 * rng.standard_normal(wall.shape)), 0, 255).astype(np.uint8)
                 for _ in range(2)]
        write_image(tmp_path / "cam" / f"left_{i:03d}.png", views[0][:, 4:])
        write_image(tmp_path / "cam" / f"right_{i:03d}.png", views[1][:, :-4])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["video", str(tmp_path / "cam" / "left_*.png"), str(tmp_path / "cam" / "right_*.png"),
                     "-o", str(tmp_path / "out"), "--save-frames", *FAST]) == 0
    line = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("denoise:")]
    assert len(line) == 1, line
    readings = re.search(r"frames 0-2 read ([\d., ]+) grey levels", line[0]).group(1).split(", ")
    level = float(re.search(r"smoothed for (\d+\.\d+)", line[0]).group(1))
    assert len(readings) == 3 and 1.5 < level < 2.5 and "every frame smoothed" in line[0]
    predictor = _video_predictor()
    from lightstereo.data.io import read_image

    measured = [predictor.noise_level(*[read_image(tmp_path / "cam" / f"{side}_{i:03d}.png") for side in ("left", "right")])
                for i in range(3)]
    assert [f"{m:.2f}" for m in measured] == readings
    predictor.pipeline = predictor.pipeline.replace(denoise=sorted(measured)[1])
    assert f"{predictor.pipeline.denoise:.2f}" == f"{level:.2f}"
    for i in range(3):
        r = predictor(tmp_path / "cam" / f"left_{i:03d}.png", tmp_path / "cam" / f"right_{i:03d}.png")
        assert r.denoised == predictor.pipeline.denoise
        d, _ = read_kitti_disparity(tmp_path / "out" / "frames" / f"{i:06d}_disp.png")
        np.testing.assert_array_equal(d, np.clip(np.rint(r.disparity * 256), 1, 65535) / 256.0)


class _Readings:
    """A predictor whose noise readings are given, one per frame, recording what it was set to."""

    def __init__(self, readings):
        self.pipeline, self.readings, self.read = PipelineConfig(), list(readings), []

    def noise_level(self, left, right):
        self.read.append(int(left[0, 0]))
        return self.readings.pop(0)


def _numbered(n):
    return [(np.full((32, 32), i, np.uint8), np.full((32, 32), i, np.uint8)) for i in range(n)]


@pytest.mark.parametrize("readings, level, denoise", [
    ([6.1, 0.0, 0.0], 0.0, "off"),   # one frame read wrong (a failed first pass) does not decide the stream
    ([0.0, 2.1, 2.3], 2.1, 2.1),     # nor does a first frame that was still settling
    ([2.4, 2.0, 2.2], 2.2, 2.2),
])
def test_the_stream_s_noise_is_the_median_of_its_first_frames(readings, level, denoise):
    from lightstereo.commands.video import NoiseMeter, _frames

    predictor = _Readings(readings)
    meter = NoiseMeter(predictor, frames=3)
    pairs = _numbered(6)
    seen = []
    for left, _ in _frames(pairs[0], iter(pairs[1:]), None, None, (32, 32), noise=meter):
        seen.append((int(left[0, 0]), predictor.pipeline.denoise))  # what the predictor is set to when the frame is yielded
    assert predictor.read == [0, 1, 2]  # three frames read, each once
    assert seen == [(i, denoise) for i in range(6)]  # every frame in order, none before the decision
    assert meter.level == level
    assert "frames 0-2 read" in meter.summary()


def test_a_stream_shorter_than_the_noise_frames_is_decided_on_what_it_has():
    from lightstereo.commands.video import NoiseMeter, _frames

    predictor = _Readings([3.0, 0.0])
    meter = NoiseMeter(predictor, frames=3)
    pairs = _numbered(2)
    assert len(list(_frames(pairs[0], iter(pairs[1:]), None, None, (32, 32), noise=meter))) == 2
    assert meter.level == 0.0 and predictor.pipeline.denoise == "off"  # the lower of two readings
    assert meter.summary().startswith("denoise: frames 0-1 read 3.00, 0.00: not noisy")
    predictor = _Readings([3.0])
    meter = NoiseMeter(predictor, frames=3)
    assert len(list(_frames(_numbered(1)[0], iter([]), None, 5, (32, 32), noise=meter))) == 1
    assert meter.level == 3.0 and meter.summary().startswith("denoise: frame 0 read 3.00 grey levels")


def test_truncated_video_ends_cleanly(tmp_path, capsys):
    _write_video(tmp_path / "full.avi", _random_sbs(8, seed=1), 10.0)
    data = (tmp_path / "full.avi").read_bytes()
    (tmp_path / "cut.avi").write_bytes(data[:len(data) * 6 // 10])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rc = main(["video", str(tmp_path / "cut.avi"), "--sbs", "-o", str(tmp_path / "out"), *FAST])
    captured = capsys.readouterr()
    assert rc == 0
    n = int(captured.out.split(" frames (")[0].split()[-1])
    assert 1 <= n < 8
    assert f"ended after {n} of the 8 frames" in captured.err
    video, fps = _read_video(tmp_path / "out" / "disparity.mp4")
    assert len(video) == n and fps == pytest.approx(10.0)
    assert [p.name for p in (tmp_path / "out").iterdir()] == ["disparity.mp4"]  # no temporary file left


class _FakeCamera:
    """A capture device that delivers a few side-by-side frames, then disconnects."""

    frames = _random_sbs(3, seed=2)
    opened = True

    asked: dict = {}

    def __init__(self, index) -> None:
        assert isinstance(index, int)
        self.i = 0

    def set(self, prop, value) -> bool:
        type(self).asked[prop] = value
        return True

    def isOpened(self) -> bool:
        return type(self).opened

    def get(self, prop) -> float:
        return 15.0 if prop == cv2.CAP_PROP_FPS else 0.0

    def read(self):
        if self.i >= len(self.frames):
            return False, None
        self.i += 1
        return True, cv2.cvtColor(self.frames[self.i - 1], cv2.COLOR_RGB2BGR)

    def release(self) -> None:
        pass


def test_camera_that_disconnects_ends_cleanly(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(cv2, "VideoCapture", _FakeCamera)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rc = main(["video", "camera:0", "--sbs", "-o", str(tmp_path / "out"), "--camera-size", "2560x720", *FAST])
    assert rc == 0
    assert _FakeCamera.asked == {cv2.CAP_PROP_FRAME_WIDTH: 2560, cv2.CAP_PROP_FRAME_HEIGHT: 720}
    captured = capsys.readouterr()
    assert "warning: the camera gives 192x64 frames, not the 2560x720 asked for" in captured.err
    out = captured.out
    # A live source drops a waiting frame when the network is behind: what is written plus what was
    # dropped is what the camera delivered, and the video holds exactly what was written.
    n = int(out.split(" frames (96x64)")[0].split()[-1])
    dropped = int(out.split(" frames dropped")[0].split()[-1]) if "frames dropped" in out else 0
    assert n >= 1 and n + dropped == 3
    monkeypatch.undo()
    video, fps = _read_video(tmp_path / "out" / "disparity.mp4")
    assert len(video) == n and fps == pytest.approx(15.0)


def test_pipeline_overlaps_stages_and_keeps_order():
    step = 0.04

    def frames():
        for i in range(8):
            time.sleep(step)  # decoding
            yield i

    def infer(x):
        time.sleep(step)
        return 10 * x

    written = []

    def write(i, r):
        time.sleep(step)
        written.append((i, r))

    t0 = time.perf_counter()
    stats = run_pipeline(frames(), infer, write, queue_size=2)
    wall = time.perf_counter() - t0
    assert written == [(i, 10 * i) for i in range(8)]
    assert stats.frames == 8 and len(stats.latency_s) == 8 and stats.dropped == 0 and stats.stopped is None
    # One stage after another would take 24 steps; overlapped, about 8 + 2.
    assert wall < 16 * step, wall
    # Concurrent requests: still written in order.
    written.clear()
    stats = run_pipeline(range(6), infer, write, requests=3)
    assert written == [(i, 10 * i) for i in range(6)]


def test_pipeline_live_drops_and_errors():
    written = []
    stats = run_pipeline(range(40), lambda x: (time.sleep(0.02), x)[1], lambda i, r: written.append(i),
                         queue_size=1, live=True)
    assert stats.dropped > 0 and stats.frames + stats.dropped == 40
    assert written == sorted(written) and written[-1] == 39  # the latest frame always gets through

    def broken(n):
        yield from range(n)
        raise ValueError("frame unreadable")

    with pytest.raises(ValueError, match="unreadable"):
        run_pipeline(broken(0), lambda x: x, lambda i, r: None)
    stats = run_pipeline(broken(3), lambda x: x, lambda i, r: None)
    assert stats.frames == 3 and "frame unreadable" in stats.stopped

    def bad_write(i, r):
        if i == 2:
            raise OSError("disk full")

    with pytest.raises(OSError, match="disk full"):
        run_pipeline(range(10), lambda x: x, bad_write)
    with pytest.raises(ValueError, match="at least 1"):
        run_pipeline(range(3), lambda x: x, lambda i, r: None, queue_size=0)

    def interrupted(x):  # Ctrl-C arrives in the calling thread, here during frame 3's inference
        if x == 3:
            raise KeyboardInterrupt
        return x

    written.clear()
    stats = run_pipeline(range(10), interrupted, lambda i, r: written.append(i))
    assert stats.stopped == "Ctrl-C" and written == [0, 1, 2] and stats.frames == 3
    assert PipelineStats(frames=1, wall_s=0.5).fps == pytest.approx(2.0)


def test_writer_pads_odd_sizes_and_writes_nothing_for_no_frame(tmp_path):
    from types import SimpleNamespace

    w = DisparityVideoWriter(tmp_path / "a.mp4", 7.0, color_range=(0.0, 10.0), frames_dir=tmp_path / "f")
    disp = np.tile(np.linspace(1, 10, 33, dtype=np.float32), (17, 1))
    valid = np.ones_like(disp, dtype=bool)
    valid[0, 0] = False
    for i in range(2):
        w.write(i, SimpleNamespace(disparity=disp, valid=valid))
    assert not (tmp_path / "a.mp4").exists()  # only a temporary file until close()
    assert w.close() == 2
    video, fps = _read_video(tmp_path / "a.mp4")
    assert len(video) == 2 and video[0].shape == (18, 34, 3) and fps == pytest.approx(7.0)
    d, v = read_kitti_disparity(tmp_path / "f" / "000001_disp.png")
    assert not v[0, 0] and v[1:].all()
    np.testing.assert_allclose(d[v], disp[v], atol=1 / 512)
    with pytest.raises(ValueError, match="frame 2 is 32x17"):
        w2 = DisparityVideoWriter(tmp_path / "b.mp4", 7.0)
        w2.write(0, SimpleNamespace(disparity=disp, valid=valid))
        w2.write(2, SimpleNamespace(disparity=disp[:, :32], valid=valid[:, :32]))
    empty = DisparityVideoWriter(tmp_path / "c.mp4", 7.0)
    assert empty.close() == 0 and not (tmp_path / "c.mp4").exists()
    with pytest.raises(ValueError, match=".mp4"):
        DisparityVideoWriter(tmp_path / "d.avi", 7.0)
    with pytest.raises(ValueError, match="fps"):
        DisparityVideoWriter(tmp_path / "d.mp4", 0.0)


def test_video_refuses_bad_input(tmp_path, capsys, monkeypatch):
    _write_video(tmp_path / "sbs.avi", _random_sbs(2), 10.0)
    (tmp_path / "fake.mp4").write_text("not a video")
    (tmp_path / "afile").write_text("x")
    for i in range(2):
        write_image(tmp_path / "l" / f"{i}.png", np.zeros((64, 96, 3), np.uint8))
    write_image(tmp_path / "r" / "0.png", np.zeros((64, 96, 3), np.uint8))
    from lightstereo.calib import StereoCalibration

    StereoCalibration.from_rig(np.array([[100.0, 0, 60], [0, 100, 40], [0, 0, 1]]), np.zeros(5),
                               np.array([[100.0, 0, 60], [0, 100, 40], [0, 0, 1]]), np.zeros(5), np.eye(3),
                               [-0.1, 0, 0], (120, 80)).save(tmp_path / "stereo.yaml")
    out = str(tmp_path / "out")
    sbs = str(tmp_path / "sbs.avi")
    assert "not found" in _refused(capsys, "video", str(tmp_path / "none.mp4"), "--sbs", "-o", out, *FAST)
    assert "cannot open side-by-side video" in _refused(capsys, "video", str(tmp_path / "fake.mp4"), "--sbs", "-o", out, *FAST)
    assert "right view is missing" in _refused(capsys, "video", sbs, "-o", out, *FAST)
    assert "--camera-size must be" in _refused(capsys, "video", sbs, "--sbs", "--camera-size", "big", "-o", out, *FAST)
    assert "not both" in _refused(capsys, "video", sbs, sbs, "--sbs", "-o", out, *FAST)
    assert "--max-frames" in _refused(capsys, "video", sbs, "--sbs", "--max-frames", "0", "-o", out, *FAST)
    assert "--fps" in _refused(capsys, "video", sbs, "--sbs", "--fps", "-2", "-o", out, *FAST)
    assert "not a folder" in _refused(capsys, "video", sbs, "--sbs", "-o", str(tmp_path / "afile"), *FAST)
    assert "no right image" in _refused(capsys, "video", str(tmp_path / "l"), str(tmp_path / "r"), "-o", out, *FAST)
    assert "calibration is for 120x80" in _refused(capsys, "video", sbs, "--sbs", "--calib", str(tmp_path / "stereo.yaml"),
                                                   "-o", out, *FAST)
    (tmp_path / "calib.txt").write_text("cam0=[100 0 60; 0 100 40; 0 0 1]\nbaseline=100\nwidth=120\nheight=80\n")
    assert "calibration is for 120x80" in _refused(capsys, "video", sbs, "--sbs", "--calib", str(tmp_path / "calib.txt"),
                                                   "-o", out, *FAST)
    _write_video(tmp_path / "narrow.avi", [np.zeros((64, 40, 3), np.uint8)] * 2, 10.0)
    assert "frames too small: 20x64" in _refused(capsys, "video", str(tmp_path / "narrow.avi"), "--sbs", "-o", out, *FAST)
    _write_video(tmp_path / "small.avi", [np.zeros((64, 80, 3), np.uint8)] * 2, 10.0)
    assert "differ in size: 192x64 and 80x64" in _refused(capsys, "video", sbs, str(tmp_path / "small.avi"), "-o", out, *FAST)
    empty = cv2.VideoWriter(str(tmp_path / "empty.avi"), cv2.VideoWriter_fourcc(*"FFV1"), 10.0, (96, 64))
    empty.release()
    assert "no frame could be read" in _refused(capsys, "video", str(tmp_path / "empty.avi"), "--sbs", "-o", out, *FAST)
    _FakeCamera.opened = False
    monkeypatch.setattr(cv2, "VideoCapture", _FakeCamera)
    try:
        assert "cannot open camera:3" in _refused(capsys, "video", "camera:3", "--sbs", "-o", out, *FAST)
    finally:
        _FakeCamera.opened = True
    assert not Path(out).exists() or not any(Path(out).iterdir())


def test_damaged_file_gives_one_line_on_stderr(tmp_path):
    """In a fresh process (FFmpeg's own logging is set up on first use), a file that is no video gives one
    line on stderr: FFmpeg's complaint stays quiet."""
    import subprocess
    import sys

    (tmp_path / "fake.mp4").write_bytes(b"\x00\x00\x00\x18ftypmp42" + b"\x00" * 64)  # an MP4 cut before its index
    proc = subprocess.run([sys.executable, "-m", "lightstereo", "video", str(tmp_path / "fake.mp4"), "--sbs",
                           "-o", str(tmp_path / "out")], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    assert proc.stderr.splitlines() == [proc.stderr.strip()] and proc.stderr.startswith("error: cannot open"), proc.stderr
    assert not (tmp_path / "out").exists()


def test_unreadable_image_mid_sequence_ends_cleanly(tmp_path, capsys):
    frames = _random_sbs(3, seed=3)
    for i, f in enumerate(frames):
        left, right = split_side_by_side(f)
        write_image(tmp_path / "left" / f"{i}.png", left)
        write_image(tmp_path / "right" / f"{i}.png", right)
    data = (tmp_path / "left" / "2.png").read_bytes()
    (tmp_path / "left" / "2.png").write_bytes(data[:len(data) // 3])  # truncated: its header still reads
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rc = main(["video", str(tmp_path / "left"), str(tmp_path / "right"), "-o", str(tmp_path / "out"), *FAST])
    captured = capsys.readouterr()
    assert rc == 0 and "2 frames (96x64)" in captured.out
    assert "warning: stopped (frame 2:" in captured.err and "2.png" in captured.err
    assert len(_read_video(tmp_path / "out" / "disparity.mp4")[0]) == 2


def test_video_with_calib_equals_predict_with_calib(tmp_path, capsys):
    """Raw side-by-side frames and a stereo.yaml: each frame is rectified before the network, exactly as
    `predict --calib` rectifies a raw pair."""
    from lightstereo.calib import StereoCalibration

    K = np.array([[110.0, 0, 47.5], [0, 110.0, 31.5], [0, 0, 1]])
    rot = cv2.Rodrigues(np.array([0.02, -0.01, 0.01]))[0]
    StereoCalibration.from_rig(K, np.array([-0.1, 0.02, 0, 0, 0]), K, np.array([-0.08, 0.01, 0, 0, 0]), rot,
                               [-0.1, 0.002, 0.0], (96, 64)).save(tmp_path / "stereo.yaml")
    frames = _random_sbs(2, seed=4)
    _write_video(tmp_path / "raw.avi", frames, 10.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["video", str(tmp_path / "raw.avi"), "--sbs", "--calib", str(tmp_path / "stereo.yaml"),
                     "-o", str(tmp_path / "out"), "--save-frames", *FAST]) == 0
        for i, f in enumerate(frames):
            left, right = split_side_by_side(f)
            write_image(tmp_path / "raw" / f"{i:06d}_left.png", left)
            write_image(tmp_path / "raw" / f"{i:06d}_right.png", right)
        assert main(["predict", str(tmp_path / "raw" / "*_left.png"), str(tmp_path / "raw" / "*_right.png"),
                     "--calib", str(tmp_path / "stereo.yaml"), "-o", str(tmp_path / "pred"), *FAST]) == 0
    capsys.readouterr()
    for i in range(2):
        d_video, _ = read_kitti_disparity(tmp_path / "out" / "frames" / f"{i:06d}_disp.png")
        d_pred, _ = read_kitti_disparity(tmp_path / "pred" / f"{i:06d}_left_disp.png")
        np.testing.assert_array_equal(d_video, d_pred)
    # Without the calibration the network sees other pixels: the test can tell.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["video", str(tmp_path / "raw.avi"), "--sbs", "-o", str(tmp_path / "plain"), "--save-frames",
                     *FAST]) == 0
    capsys.readouterr()
    assert not np.array_equal(read_kitti_disparity(tmp_path / "plain" / "frames" / "000000_disp.png")[0],
                              read_kitti_disparity(tmp_path / "out" / "frames" / "000000_disp.png")[0])


# ------------------------------------------------------------------------ throughput mode, frames/

HAS_OV = importlib.util.find_spec("openvino") is not None and importlib.util.find_spec("onnx") is not None
OPENVINO = ["--device", "cpu", "--backend", "openvino", "--precision", "fp32", "--max-disp", "48", "--scale", "1"]


@pytest.fixture
def two_threads():
    """Two inference threads (the tests run with OMP_NUM_THREADS=1): OpenVINO's throughput hint then
    makes two streams and two requests, so that frames really are in flight at once."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(2)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="module")
def ov_cache(tmp_path_factory):
    """One backend cache for this module's OpenVINO tests: each size is exported to ONNX once."""
    return tmp_path_factory.mktemp("cache")


def _predictor(mode: str, backend: str = "openvino"):
    return _video_predictor(backend, mode)


@pytest.mark.skipif(not HAS_OV, reason="openvino is not installed")
def test_throughput_video_frames_equal_latency_frames(tmp_path, capsys, monkeypatch, two_threads, ov_cache):
    """A video file on OpenVINO runs in throughput mode by default, several frames in flight, and gives
    the frames latency mode gives (fp32: within 1e-3 px, one step of the PNGs' 1/256 px rounding)."""
    monkeypatch.setenv("LIGHTSTEREO_CACHE", str(ov_cache))
    frames = _random_sbs(5, seed=7)
    _write_video(tmp_path / "sbs.avi", frames, 10.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["video", str(tmp_path / "sbs.avi"), "--sbs", "-o", str(tmp_path / "thr"), "--save-frames",
                     *OPENVINO]) == 0
        out_thr = capsys.readouterr().out
        assert main(["video", str(tmp_path / "sbs.avi"), "--sbs", "-o", str(tmp_path / "lat"), "--save-frames",
                     "--mode", "latency", *OPENVINO]) == 0
        out_lat = capsys.readouterr().out
    latency, throughput = _predictor("latency"), _predictor("throughput")
    requests = throughput.prepare(64, 96)
    assert requests >= 2 and latency.prepare(64, 96) == 1
    assert f"openvino, throughput x{requests} requests" in out_thr and "5 frames (96x64)" in out_thr
    assert "openvino, latency" in out_lat and "5 frames (96x64)" in out_lat
    for i, f in enumerate(frames):
        d_thr, v_thr = read_kitti_disparity(tmp_path / "thr" / "frames" / f"{i:06d}_disp.png")
        d_lat, v_lat = read_kitti_disparity(tmp_path / "lat" / "frames" / f"{i:06d}_disp.png")
        assert np.abs(d_thr - d_lat).max() <= 1 / 256 and v_thr.all() and v_lat.all()
        pair = split_side_by_side(cv2.cvtColor(cv2.cvtColor(f, cv2.COLOR_RGB2BGR), cv2.COLOR_BGR2RGB))
        a, b = latency(*pair).disparity, throughput(*pair).disparity
        assert np.abs(a - b).max() < 1e-3
        # Each video frame is the predictor's answer on that frame (FFV1 is lossless), up to the PNG's rounding.
        assert np.abs(d_thr - np.clip(np.rint(b * 256), 1, 65535) / 256).max() <= 1 / 256


@pytest.mark.skipif(not HAS_OV, reason="openvino is not installed")
def test_concurrent_predictor_calls_equal_sequential_ones(monkeypatch, two_threads, ov_cache):
    """Eight calls from four threads on a fresh throughput predictor, two image sizes racing to be built:
    each size is built once and every call gives what the same call gives alone."""
    from concurrent.futures import ThreadPoolExecutor

    import lightstereo.backends as backends

    monkeypatch.setenv("LIGHTSTEREO_CACHE", str(ov_cache))
    built = []
    real_create = backends.create_backend

    def counting_create(*args, **kwargs):
        built.append((kwargs.get("batch"), args[3], args[4]))
        return real_create(*args, **kwargs)

    rng = np.random.default_rng(3)
    pairs = [split_side_by_side(_random_sbs(1, h, w, seed=s)[0]) for s, (h, w) in enumerate([(64, 96), (64, 128)] * 2)]
    predictor = _predictor("throughput")
    monkeypatch.setattr(backends, "create_backend", counting_create)
    order = rng.permutation(8) % 4
    with ThreadPoolExecutor(4) as pool:
        concurrent = [f.result().disparity for f in [pool.submit(predictor, *pairs[k]) for k in order]]
    assert sorted(built) == [(1, 64, 96), (1, 64, 128)]
    sequential = [predictor(*pair).disparity for pair in pairs]
    for k, disp in zip(order, concurrent):
        np.testing.assert_array_equal(disp, sequential[k])
    # And the torch backend, one call at a time by design, is as safe to call from threads.
    eager = _predictor("latency", backend="torch")
    with ThreadPoolExecutor(4) as pool:
        outs = [f.result().disparity for f in [pool.submit(eager, *pairs[k]) for k in order]]
    for k, disp in zip(order, outs):
        np.testing.assert_array_equal(disp, eager(*pairs[k]).disparity)


def test_mode_defaults_and_refusals(tmp_path, capsys):
    from lightstereo.backends import resolve_auto
    from lightstereo.commands.video import default_mode
    from lightstereo.predict import StereoPredictor

    assert default_mode("openvino", "cpu", live=False) == "throughput"
    assert default_mode("OpenVINO", "cpu", live=True) == "latency"
    assert default_mode("torch", "cpu", live=False) == "latency"
    want = "throughput" if resolve_auto("cpu")[0] == "openvino" else "latency"
    assert default_mode("auto", "cpu", live=False) == want
    _write_video(tmp_path / "sbs.avi", _random_sbs(2), 10.0)
    out = str(tmp_path / "out")
    sbs = str(tmp_path / "sbs.avi")
    assert "--mode must be latency or throughput, got 'fast'" in _refused(capsys, "video", sbs, "--sbs", "--mode",
                                                                          "fast", "-o", out, *FAST)
    assert "backend torch runs one call at a time" in _refused(capsys, "video", sbs, "--sbs", "--mode",
                                                               "throughput", "-o", out, *FAST)
    assert not Path(out).exists() or not any(Path(out).iterdir())
    with pytest.raises(ValueError, match="unknown mode 'fast'"):
        StereoPredictor("lightstereo_s", device="cpu", backend="torch", max_disp=48, mode="fast")


def test_save_frames_removes_an_earlier_runs_extra_frames(tmp_path, capsys):
    """A shorter second run into the same folder: frames/ holds its frames only, and files that are not
    ours stay."""
    _write_video(tmp_path / "sbs.avi", _random_sbs(3), 10.0)
    out = tmp_path / "out"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["video", str(tmp_path / "sbs.avi"), "--sbs", "-o", str(out), "--save-frames", *FAST]) == 0
        names = sorted(p.name for p in (out / "frames").iterdir())
        assert names == ["000000_disp.png", "000001_disp.png", "000002_disp.png"]
        for other in ("notes.txt", "000009_disp.png.bak", "12_disp.png"):
            (out / "frames" / other).write_text("keep")
        (out / "frames" / "000007_disp.png").write_bytes((out / "frames" / "000000_disp.png").read_bytes())
        assert main(["video", str(tmp_path / "sbs.avi"), "--sbs", "-o", str(out), "--save-frames", "--max-frames",
                     "2", *FAST]) == 0
    capsys.readouterr()
    assert sorted(p.name for p in (out / "frames").iterdir()) == sorted(
        ["000000_disp.png", "000001_disp.png", "000009_disp.png.bak", "12_disp.png", "notes.txt"])


def test_rows_fix_measures_the_rig_once_and_moves_every_frame(tmp_path, capsys):
    """Right views 1.5 px lower in every frame: --rows fix (the default) measures it on the first frame,
    moves every right frame back, and the disparities come closer to the truth than with --rows off."""
    ds = SyntheticStereo(num_samples=2, height=240, width=320, max_disp=48, seed=7, layout="room", right_dy=1.5)
    samples = [ds[i] for i in range(2)]
    for i, s in enumerate(samples):
        write_image(tmp_path / "cam" / f"left_{i:03d}.png", s["left"])
        write_image(tmp_path / "cam" / f"right_{i:03d}.png", s["right"])
    src = [str(tmp_path / "cam" / "left_*.png"), str(tmp_path / "cam" / "right_*.png")]
    err = {}
    for rows in ("fix", "off", "check"):
        out = tmp_path / rows
        assert main(["video", *src, "-o", str(out), "--save-frames", "--device", "cpu", "--backend", "torch",
                     "--rows", rows]) == 0
        text = capsys.readouterr().out
        line = [ln for ln in text.splitlines() if ln.startswith("rows:")]
        if rows == "off":
            assert not line
        else:
            m = re.search(r"right view is ([-+.\d]+) px off \(frame 0", line[0])
            assert m and abs(float(m.group(1)) - 1.5) < 0.1, line
            moved = re.search(r"every frame's right view moved ([-+.\d]+) px", line[0])
            assert (moved is not None) == (rows == "fix"), line
            assert moved is None or abs(float(moved.group(1)) + float(m.group(1))) < 1e-9, line
        if rows != "check":
            err[rows] = np.mean([np.abs(read_kitti_disparity(out / "frames" / f"{i:06d}_disp.png")[0] - s["disp"])
                                 [s["valid"] & ~s["occluded"]].mean() for i, s in enumerate(samples)])
    assert err["fix"] < 0.8 * err["off"], err
