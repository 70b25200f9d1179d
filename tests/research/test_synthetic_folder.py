"""research/scripts/synthetic_folder.py: a draw written as a folder reads back as the same pairs and truth."""
from __future__ import annotations

import numpy as np

from lightstereo.data.benchmarks.stereo_folder import StereoFolder
from lightstereo.data.synthetic import SyntheticStereo


def test_a_draw_written_as_a_folder_reads_back_exactly(tmp_path, load_script, capsys):
    script = load_script("synthetic_folder")
    out = tmp_path / "rooms"
    assert script.main([str(out), "--count", "2", "--height", "48", "--width", "64", "--option", "seed=6300099",
                        "--option", "layout=room", "--option", "max_disp=16"]) == 0
    folder = StereoFolder(out)
    draw = SyntheticStereo(2, 48, 64, seed=6300099, layout="room", max_disp=16)
    for i in range(2):
        got, want = folder[i], draw[i]
        assert got["name"] == f"{i:06d}"
        assert np.array_equal(got["left"], want["left"]) and np.array_equal(got["right"], want["right"])
        assert np.array_equal(got["valid"], want["valid"])
        assert np.array_equal(got["disp"][want["valid"]], want["disp"][want["valid"]])
    assert script.main([str(out), "--count", "1", "--height", "48", "--width", "64"]) == 2  # never overwritten
    assert "exists" in capsys.readouterr().err
    assert script.main([str(tmp_path / "x"), "--count", "1", "--height", "48", "--width", "64", "--option",
                        "layout=nowhere"]) == 2
