"""lightstereo.pipeline.rows: a pair's vertical offset measured from tracked corners, the predictor's rows modes and
``lightstereo predict --rows``."""
from __future__ import annotations

import json
import math
import re
import warnings

import numpy as np
import pytest

from lightstereo.cli import main
from lightstereo.data.io import write_image
from lightstereo.data.synthetic import SyntheticStereo
from lightstereo.pipeline import rows
from lightstereo.predict import StereoPredictor
from lightstereo.pipeline.rows import (FIX_DY, RowOffset, checked_correction, match_ratio, row_correction, row_offset,
                              shift_rows, tilt_correction)


def _pair(dy: float, seed: int = 7, tilt: float = 0.0):
    return SyntheticStereo(num_samples=1, height=240, width=320, max_disp=48, seed=seed, layout="room",
                           right_dy=dy, right_tilt=tilt)[0]


@pytest.mark.parametrize("dy", [0.0, 1.0, -0.6, 2.5])
def test_row_offset_recovers_a_known_shift(dy):
    s = _pair(dy)
    off = row_offset(s["left"], s["right"])
    assert off is not None and off.tracks >= 30
    assert abs(off.dy - dy) < 0.1, off
    # floats in [0, 1] and grey images give the same answer
    grey = row_offset(s["left"].mean(2).astype(np.uint8), s["right"].mean(2).astype(np.uint8))
    assert grey is not None and abs(grey.dy - dy) < 0.1
    assert abs(row_offset(s["left"] / 255.0, s["right"] / 255.0).dy - off.dy) < 1e-3
    # 16-bit frames (machine-vision cameras) are read on their own scale, not clipped to white
    wide = row_offset(s["left"].astype(np.uint16) * 257, s["right"].astype(np.uint16) * 257)
    assert wide is not None and abs(wide.dy - off.dy) < 1e-3


@pytest.mark.parametrize("dy, tilt", [(0.0, 2.0), (0.5, -1.5), (-1.0, 3.0)])
def test_row_offset_recovers_a_known_tilt_and_the_fix_undoes_it(dy, tilt):
    s = _pair(dy, tilt=tilt)
    off = row_offset(s["left"], s["right"])
    assert off is not None and abs(off.tilt - tilt) < 0.3 and abs(off.dy - dy) < 0.15, off
    assert abs(tilt_correction(off) + off.tilt) < 1e-9
    fixed = shift_rows(s["right"], row_correction(off), tilt=tilt_correction(off))
    after = row_offset(s["left"], fixed)
    assert abs(after.tilt) < 0.3 and abs(after.dy) < 0.15, after
    assert tilt_correction(after) == 0.0
    # An untilted pair reads no tilt to fix.
    assert tilt_correction(row_offset(*(_pair(dy)[k] for k in ("left", "right")))) == 0.0


def test_tilt_correction_leaves_small_or_uncertain_tilts_alone():
    assert tilt_correction(None) == 0.0
    assert tilt_correction(RowOffset(0.0, 500, 0.1, 0.01, 2 * FIX_DY * 0.9, 0.01)) == 0.0   # edges within FIX_DY
    assert tilt_correction(RowOffset(0.0, 500, 0.1, 0.01, 1.2, 0.25)) == 0.0                # within 6 stderr
    assert tilt_correction(RowOffset(0.0, 500, 0.1, 0.01, -1.2, 0.05)) == 1.2
    assert tilt_correction(RowOffset(0.0, 40, 0.1, 0.01, 2.0, float("inf"))) == 0.0         # no line fitted


def test_shift_rows_tilts_column_by_column():
    img = np.tile(np.arange(64, dtype=np.float32)[:, None], (1, 33))  # each row holds its own index
    moved = shift_rows(img, 1.0, tilt=2.0)
    # Column x comes from row y - (1 + 2 * (x / 32 - 1/2)): left edge unmoved, centre 1 px, right edge 2 px.
    np.testing.assert_allclose(moved[10, [0, 16, 32]], [10.0, 9.0, 8.0], atol=1e-4)
    np.testing.assert_array_equal(shift_rows(img, 1.0), shift_rows(img, 1.0, tilt=0.0))


def test_row_offset_on_a_plain_room_with_camera_noise():
    # A room with plain walls and independent sensor noise in each view. Corners above 1 % of the
    # strongest one's response (the first version's threshold) give under 30 tracks here: no estimate.
    # The weak ones still give the offset.
    s = SyntheticStereo(num_samples=1, height=240, width=320, max_disp=48, seed=16, layout="room",
                        right_dy=1.0)[0]
    rng = np.random.default_rng(0)
    noisy = [np.clip(s[k] + rng.normal(0, 2.0, s[k].shape), 0, 255).astype(np.uint8) for k in ("left", "right")]
    off = row_offset(*noisy)
    assert off is not None and abs(off.dy - 1.0) < 0.1 and off.stderr < 0.1, off
    assert abs(row_correction(off) + off.dy) < 1e-9


def test_row_offset_when_the_views_differ_in_exposure():
    # The right camera darker (gain 0.7, as two auto-exposures can differ): tracked as it is, few corners
    # of this room get through the back check; brought to the left's brightness first, they do.
    s = _pair(1.0)
    dark = np.clip(s["right"] * 0.7, 0, 255).astype(np.uint8)
    off = row_offset(s["left"], dark)
    assert off is not None and abs(off.dy - 1.0) < 0.1, off
    grey = rows._grey8(s["left"])
    assert off.tracks > 2 * len(rows._tracked_dy(grey, rows._grey8(dark), rows._corners(grey))[1]), off


def test_row_correction_leaves_small_or_uncertain_offsets_alone():
    assert row_correction(None) == 0.0
    assert row_correction(RowOffset(FIX_DY / 2, 500, 0.05, 0.003)) == 0.0      # small
    assert row_correction(RowOffset(0.6, 40, 0.9, 0.25)) == 0.0               # within 3 standard errors of 0
    assert row_correction(RowOffset(-0.6, 400, 0.1, 0.01)) == 0.6


def test_checked_correction_refuses_a_slide_the_pixels_do_not_show():
    # An aligned room whose tracked corners lie mostly on the long, shallow edges of a plain ceiling
    # and floor: they slide along them together, and the tracks read a tilted offset that is not there.
    s = SyntheticStereo(num_samples=1, height=240, width=320, max_disp=48, seed=266, layout="room")[0]
    off = row_offset(s["left"], s["right"])
    shift, tilt = row_correction(off), tilt_correction(off)
    assert shift and tilt, off  # what the tracks alone would do
    assert match_ratio(s["left"], s["right"], shift, tilt, off.disparity) > 1.05
    assert checked_correction(s["left"], s["right"], off) == (0.0, 0.0)
    # Offsets that are there are kept: the moved views match better.
    for dy, tilt in ((1.0, 0.0), (-0.6, 0.0), (0.0, 2.0)):
        t = _pair(dy, tilt=tilt)
        off = row_offset(t["left"], t["right"])
        kept = checked_correction(t["left"], t["right"], off)
        assert kept == (row_correction(off), tilt_correction(off)) and kept != (0.0, 0.0), (dy, tilt, off)
        assert match_ratio(t["left"], t["right"], *kept, off.disparity) < 0.95
    assert checked_correction(s["left"], s["right"], None) == (0.0, 0.0)
    # Tracks that scatter can fit a tilt that is not there: the shift alone is tried too and kept.
    t = _pair(1.0)
    bogus = RowOffset(1.0, 80, 0.8, 0.05, 1.5, 0.1, 20.0)
    assert (row_correction(bogus), tilt_correction(bogus)) == (-1.0, -1.5)
    assert checked_correction(t["left"], t["right"], bogus) == (-1.0, 0.0)
    tilted = _pair(1.0, tilt=1.5)
    assert checked_correction(tilted["left"], tilted["right"], bogus) == (-1.0, -1.5)
    # Tracks whose slide rides on a real offset: a pixel off their shift matches clearly better, and
    # the shift is refined there.
    slid = RowOffset(2.0, 80, 0.1, 0.01, 0.0, math.inf, 20.0)
    shift, tilt = checked_correction(t["left"], t["right"], slid)
    assert abs(shift + 1.0) < 0.15 and tilt == 0.0, shift
    assert checked_correction(s["left"], s["right"], RowOffset(1.0, 80, 0.1, 0.01, 0.0, math.inf, 10.0)) == (0.0, 0.0)
    # A pair wider than CHECK_WIDTH is checked shrunk: a 1.5 px offset of a 2600-wide pair still reads.
    wide = SyntheticStereo(num_samples=1, height=160, width=2600, max_disp=96, seed=3, right_dy=1.5)[0]
    assert match_ratio(wide["left"], wide["right"], -1.5, 0.0, 60.0) < 0.95
    assert match_ratio(wide["left"], wide["right"], 1.5, 0.0, 60.0) > 1.05  # the wrong way: worse


def test_shift_rows_undoes_the_offset():
    s = _pair(1.5)
    fixed = shift_rows(s["right"], -1.5)
    assert fixed.dtype == np.uint8 and fixed.shape == s["right"].shape
    assert abs(row_offset(s["left"], fixed).dy) < 0.1


def test_no_estimate_without_corners_or_with_unrelated_views():
    flat = np.full((64, 96, 3), 128, np.uint8)
    assert row_offset(flat, flat) is None
    rng = np.random.default_rng(0)
    a, b = (rng.integers(0, 256, (64, 96, 3), dtype=np.uint8) for _ in range(2))
    assert row_offset(a, b) is None  # nothing tracks both ways between two noise images
    with pytest.raises(ValueError, match="differ in size"):
        row_offset(a, b[:32])


def _predictor(rows):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return StereoPredictor("lightstereo_s", device="cpu", backend="torch", pipeline="network", scale=1, rows=rows)


def test_predictor_fix_moves_the_right_view_and_off_does_nothing():
    s = _pair(1.2)
    fixed = _predictor("fix")(s["left"], s["right"])
    assert abs(fixed.row_shift + 1.2) < 0.1 and abs(fixed.row_offset.dy - 1.2) < 0.1
    checked = _predictor("check")(s["left"], s["right"])
    assert checked.row_shift == 0.0 and abs(checked.row_offset.dy - 1.2) < 0.1
    plain = _predictor("off")(s["left"], s["right"])
    assert plain.row_offset is None and plain.row_shift == 0.0
    assert np.array_equal(plain.disparity, checked.disparity)  # check measures, never changes the input
    # The fix helps the network: the corrected pair is closer to the truth than the misaligned one.
    gt = s["disp"]
    err = {name: float(np.abs(r.disparity - gt)[gt > 0].mean()) for name, r in (("fix", fixed), ("off", plain))}
    assert err["fix"] < err["off"], err
    aligned = _predictor("fix")(*(_pair(0.0)[k] for k in ("left", "right")))
    assert aligned.row_shift == 0.0 and abs(aligned.row_offset.dy) <= FIX_DY  # nothing to fix: left alone
    assert aligned.row_tilt == 0.0
    # A residual rotation: the rows tilt by 2 px across the image; fix takes the tilt out too.
    t = _pair(0.0, tilt=2.0)
    tilted = {mode: _predictor(mode)(t["left"], t["right"]) for mode in ("fix", "off")}
    assert abs(tilted["fix"].row_tilt + 2.0) < 0.3 and tilted["off"].row_tilt == 0.0
    err = {m: float(np.abs(r.disparity - t["disp"])[t["disp"] > 0].mean()) for m, r in tilted.items()}
    assert err["fix"] < err["off"], err
    with pytest.raises(ValueError, match="rows mode"):
        _predictor("auto")


def test_cli_fixes_misaligned_rows_by_default_and_check_warns(tmp_path, capsys):
    s = _pair(1.5)
    write_image(tmp_path / "l.png", s["left"])
    write_image(tmp_path / "r.png", s["right"])
    base = [str(tmp_path / "l.png"), str(tmp_path / "r.png"), "--device", "cpu", "--backend", "torch", "--scale", "1"]
    assert main(["predict", *base, "-o", str(tmp_path / "a"), "--rows", "check"]) == 0
    captured = capsys.readouterr()
    warning = [line for line in captured.err.splitlines() if "rows are" in line]
    assert len(warning) == 1 and "--rows fix" in warning[0]
    assert abs(float(re.search(r"rows are ([-+.\d]+) px off", warning[0]).group(1)) - 1.5) < 0.1, warning
    # A denoised pair is warned about too.
    assert main(["predict", *base, "-o", str(tmp_path / "n"), "--rows", "check", "--denoise", "2"]) == 0
    captured = capsys.readouterr()
    assert "denoised (2.0 grey levels" in captured.out and sum("rows are" in x for x in captured.err.splitlines()) == 1
    for extra in ([], ["--rows", "fix"]):  # fix is the default
        assert main(["predict", *base, "-o", str(tmp_path / "b"), *extra]) == 0
        captured = capsys.readouterr()
        moved = re.search(r"right view moved ([-+.\d]+)", captured.out)
        assert "rows are" not in captured.err and moved and abs(float(moved.group(1)) + 1.5) < 0.1, captured.out
    assert main(["predict", *base, "-o", str(tmp_path / "d"), "--rows", "off"]) == 0
    captured = capsys.readouterr()
    assert "rows are" not in captured.err and "moved" not in captured.out
    aligned = _pair(0.0)
    write_image(tmp_path / "l0.png", aligned["left"])
    write_image(tmp_path / "r0.png", aligned["right"])
    assert main(["predict", str(tmp_path / "l0.png"), str(tmp_path / "r0.png"), "--device", "cpu", "--backend",
                 "torch", "--scale", "1", "-o", str(tmp_path / "c")]) == 0
    captured = capsys.readouterr()
    assert "rows are" not in captured.err and "moved" not in captured.out


def test_checked_correction_on_a_dark_room_whose_tracks_slide():
    # Exploration room seed 2900044, index 1 (640x480): dark and plain, its tracks slide along the
    # ceiling's edge and read about +1 px more than there is. Aligned, the pixels refuse the offset;
    # one pixel off, they bring the tracks' -1.96 px back to the -1 px that is there.
    for dy, want in ((0.0, 0.0), (1.0, -1.0)):
        s = SyntheticStereo(num_samples=2, height=480, width=640, max_disp=128, seed=2900044, layout="room",
                            right_dy=dy)[1]
        off = row_offset(s["left"], s["right"])
        assert abs(row_correction(off) - (want - 0.97)) < 0.1, off
        shift, tilt = checked_correction(s["left"], s["right"], off)
        assert abs(shift - want) < 0.1 and tilt == 0.0, (dy, shift)


def test_cli_and_video_say_when_the_views_refuse_the_tracks_offset(tmp_path, capsys):
    # The aligned room whose tracks slide along its edges (test_checked_correction_...): predict's
    # default fix leaves it alone and says why; the video command's rig fixer does the same.
    from lightstereo.commands.video import RowFixer

    s = SyntheticStereo(num_samples=1, height=240, width=320, max_disp=48, seed=266, layout="room")[0]
    write_image(tmp_path / "l.png", s["left"])
    write_image(tmp_path / "r.png", s["right"])
    assert main(["predict", str(tmp_path / "l.png"), str(tmp_path / "r.png"), "--device", "cpu", "--backend",
                 "torch", "--scale", "1", "-o", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    assert "left alone: the views match worse moved" in out and "right view moved" not in out, out
    fixer = RowFixer("fix")
    assert fixer(0, s["left"], s["right"]) is s["right"] and (fixer.shift, fixer.tilt) == (0.0, 0.0)
    assert fixer.summary().endswith("; left alone: the views match worse moved"), fixer.summary()
    moved = _pair(1.0)
    fixer = RowFixer("fix")
    assert abs(fixer(0, moved["left"], moved["right"]).astype(float) - moved["right"]).max() > 10
    assert abs(fixer.shift + 1.0) < 0.1 and "moved" in fixer.summary()


def test_eval_rows_fix_scores_the_corrected_pair(tmp_path, capsys):
    base = ["eval", "--dataset", "synthetic", "--data-option", "num_samples=2", "--data-option", "height=240",
            "--data-option", "width=320", "--data-option", "max_disp=48", "--data-option", "layout=room",
            "--data-option", "seed=7", "--data-option", "right_dy=1.5", "--device", "cpu", "--no-progress"]
    epe = {}
    for rows in ("off", "fix"):
        out = tmp_path / f"{rows}.json"
        assert main([*base, "--rows", rows, "--json", str(out)]) == 0
        doc = json.loads(out.read_text())
        epe[rows] = doc["regions"]["all"]["per_image_mean"]["epe"]
        assert ("rows fix," in doc["method"]) == (rows == "fix")
    assert epe["fix"] < 0.8 * epe["off"], epe
    capsys.readouterr()
    assert main([*base, "--method", "sgbm", "--rows", "fix"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--rows applies to the network" in err[0]


def test_searched_shift_finds_from_the_pixels_an_offset_the_corners_cannot_give():
    # Exploration room seed 2900060, index 5 (640x480): too few corners track for an estimate. The
    # pixels alone give the pixel it is off (to 0.1 px), and nothing when it is aligned.
    for dy in (0.0, 1.0):
        s = SyntheticStereo(num_samples=6, height=480, width=640, max_disp=128, seed=2900060, layout="room",
                            right_dy=dy)[5]
        assert row_offset(s["left"], s["right"]) is None
        shift, tilt = checked_correction(s["left"], s["right"], None)
        assert abs(shift + dy) < 0.1 and tilt == 0.0, (dy, shift)
    # Views with nothing to match, or nothing in common, are left alone.
    flat = np.full((96, 128, 3), 128, np.uint8)
    assert rows.searched_shift(flat, flat) == 0.0
    rng = np.random.default_rng(0)
    a, b = (rng.integers(0, 256, (96, 128, 3), dtype=np.uint8) for _ in range(2))
    assert rows.searched_shift(a, b) == 0.0


def test_searched_shift_refuses_what_noise_on_a_plain_room_suggests():
    # Exploration room seed 2900044, index 1, aligned, with 4 grey levels of sensor noise: no estimate
    # from the corners, and every shift matches within a few percent of the pair as it came.
    s = SyntheticStereo(num_samples=2, height=480, width=640, max_disp=128, seed=2900044, layout="room",
                        sensor_noise=4.0)[1]
    assert row_offset(s["left"], s["right"]) is None
    ratios = rows.match_ratios(s["left"], s["right"], [(x, 0.0) for x in rows.SEARCH_SHIFTS], 64.0)
    assert 0.9 < min(ratios) < 1.0  # the best is a little better, not clearly
    assert rows.searched_shift(s["left"], s["right"]) == 0.0


def test_cli_and_video_move_the_right_view_by_the_searched_shift(tmp_path, capsys):
    from lightstereo.commands import video

    s = SyntheticStereo(num_samples=6, height=480, width=640, max_disp=128, seed=2900060, layout="room",
                        right_dy=1.0)[5]
    write_image(tmp_path / "l.png", s["left"])
    write_image(tmp_path / "r.png", s["right"])
    assert main(["predict", str(tmp_path / "l.png"), str(tmp_path / "r.png"), "--device", "cpu", "--backend",
                 "torch", "--scale", "1", "-o", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    moved = re.search(r"right view moved ([-+0-9.]+) px vertically \(found from the pixels", out)
    assert moved and abs(float(moved.group(1)) + 1.0) < 0.1, out
    fixer = video.RowFixer("fix")
    for index in range(video.ROW_FRAMES):
        assert fixer.shift == 0.0
        fixer(index, s["left"], s["right"])
    assert fixer.offset is None and abs(fixer.shift + 1.0) < 0.1
    assert f"the pixels of frame {video.ROW_FRAMES - 1} put it at" in fixer.summary()
    assert video.RowFixer("check")(0, s["left"], s["right"]) is s["right"]
