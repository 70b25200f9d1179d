"""scripts/motorcycle_pair.py: scikit-image's Middlebury 2014 Motorcycle pair as a Middlebury scene folder."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lightstereo.data import Middlebury2014
from lightstereo.data.io import read_middlebury_calib

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "motorcycle_pair.py"


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    out = tmp_path_factory.mktemp("motorcycle")
    done = subprocess.run([sys.executable, str(SCRIPT), str(out)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return out


def test_the_folder_loads_as_middlebury_with_its_calibration(root):
    ds = Middlebury2014(root, resolution="Q")
    assert len(ds) == 1
    s = ds[0]
    assert s["left"].shape == (500, 741, 3) and s["right"].shape == (500, 741, 3)
    gt, valid = s["disp"], s["valid"].astype(bool)
    assert 0.90 < valid.mean() < 0.95                       # 7.3 % of the pixels have no ground truth
    assert 7.0 < gt[valid].min() and gt[valid].max() < 61.0
    calib = read_middlebury_calib(root / "trainingQ" / "Motorcycle" / "calib.txt")
    assert calib.width == 741 and calib.height == 500
    assert calib.doffs == pytest.approx(31.086)


def test_the_ground_truth_maps_left_pixels_onto_the_right_view(root):
    """Warping the right view by the ground truth must match the left one far better than no shift,
    and far better than the opposite sign: a flipped or shifted map would fail this."""
    s = Middlebury2014(root, resolution="Q")[0]
    left = s["left"].astype(np.float32).mean(axis=2)
    right = s["right"].astype(np.float32).mean(axis=2)
    gt, valid = s["disp"], s["valid"].astype(bool)
    h, w = gt.shape
    ys, xs = np.mgrid[0:h, 0:w]

    def photometric_error(sign: float) -> float:
        xr = xs - sign * np.where(valid, gt, 0.0)
        ok = valid & (xr >= 0) & (xr < w - 1)
        x0 = np.floor(xr).astype(int).clip(0, w - 2)
        f = xr - x0
        warped = right[ys, x0] * (1 - f) + right[ys, x0 + 1] * f
        return float(np.abs(left - warped)[ok].mean())

    matched = photometric_error(+1.0)
    assert matched < 0.3 * photometric_error(0.0)
    assert matched < 0.3 * photometric_error(-1.0)


def test_an_unwritable_root_is_one_line_and_exit_1(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    done = subprocess.run([sys.executable, str(SCRIPT), str(blocker / "sub")], capture_output=True, text=True)
    assert done.returncode == 1
    assert done.stderr.startswith("error: ") and done.stderr.count("\n") == 1
    assert "Traceback" not in done.stderr
