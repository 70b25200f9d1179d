"""scripts/score_synthetic_families.py: the mixed recipe's validation sets and their command line."""
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "score_synthetic_families.py"


def _run(*args):
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True)


def test_unknown_set_is_one_line_error():
    done = _run("--method", "sgbm", "--sets", "default,forest")
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and "unknown set 'forest'" in lines[-1], done.stderr
    assert "Traceback" not in done.stderr


def test_weights_or_method_is_required():
    done = _run("--sets", "room")
    assert done.returncode == 2 and "one of the arguments --weights --method is required" in done.stderr


def test_motorcycle_root_that_cannot_be_written_is_one_line_error_from_any_directory(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    done = subprocess.run([sys.executable, str(SCRIPT), "--method", "sgbm", "--sets", "motorcycle",
                           "--motorcycle-root", str(blocker / "motorcycle")],
                          capture_output=True, text=True, cwd=tmp_path)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 1 and len(lines) == 1, done.stderr
    assert lines[0].startswith("error: could not write the Motorcycle pair into")
