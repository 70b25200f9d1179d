"""research/scripts/readme_room_picture.py: the noisy-room picture (docs/img/refine_room.jpg), written and
scored from the shipped weights."""
import re
import subprocess
import sys
from pathlib import Path

import cv2

SCRIPT = Path(__file__).resolve().parents[2] / "research" / "scripts" / "readme_room_picture.py"


def test_it_writes_six_panels_and_the_default_beats_the_network(tmp_path):
    out = tmp_path / "room.jpg"
    done = subprocess.run([sys.executable, str(SCRIPT), str(out)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    picture = cv2.imread(str(out))
    assert picture.shape == (240, 6 * 320 + 5 * 4, 3)  # six 320x240 panels, 4 px apart
    bad2 = [float(x) for x in re.findall(r"bad-2 (\d+\.\d) %", done.stdout)]
    assert len(bad2) == 4, done.stdout  # the network, refined, denoised and refined, predict's default
    assert bad2[2] < bad2[1] < bad2[0] and bad2[3] < bad2[0]


def test_an_unwritable_path_is_one_line(tmp_path):
    done = subprocess.run([sys.executable, str(SCRIPT), str(tmp_path / "no" / "such" / "dir.jpg")],
                          capture_output=True, text=True)
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert done.stderr.startswith("error: could not write")


def test_the_panels_run_predict_s_default_stages_with_rows_off(load_script):
    from lightstereo.pipeline import PipelineConfig

    runs = load_script("readme_room_picture").pipelines()
    assert list(runs) == ["network", "refined", "denoised, refine lr", "and fused (default)"]
    assert runs["network"] == PipelineConfig.preset("network").replace(scale="auto")  # the network alone, at auto
    assert runs["refined"] is None  # the network's answer, refined by the script without the left-right mask
    assert runs["denoised, refine lr"] == PipelineConfig().replace(rows="off", fuse="off")
    assert runs["and fused (default)"] == PipelineConfig().replace(rows="off")
