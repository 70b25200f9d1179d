"""scripts/prepare_textures.py: a tree of texture files as a folder that SyntheticStereo(photo_dir=) reads."""
import hashlib
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np

from lightstereo.data.synthetic import SyntheticStereo, folder_photos

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "prepare_textures.py"


def _run(*args):
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True)


def test_keeps_colour_photographs_only_and_shrinks_them(tmp_path):
    src = tmp_path / "src" / "terrain"
    src.mkdir(parents=True)
    rng = np.random.default_rng(0)
    photo = rng.integers(0, 255, (300, 900, 3), dtype=np.uint8)
    cv2.imwrite(str(src / "stone.png"), photo)
    cv2.imwrite(str(src / "stone_norm.png"), photo)               # a normal map, by its name
    cv2.imwrite(str(src / "tiny.png"), photo[:20, :20])           # an icon
    cv2.imwrite(str(src / "flat.jpg"), np.full((200, 200, 3), 128, np.uint8))  # a flat colour
    (src / "broken.png").write_bytes(b"not a png")
    out = tmp_path / "out"
    done = _run(tmp_path / "src", out, "--max-side", "300")
    assert done.returncode == 0, done.stderr
    assert "5 images: 1 written, 1 excluded by name, 1 unreadable, 1 too small, 1 nearly uniform" in done.stdout
    files = list(out.iterdir())
    assert len(files) == 1 and files[0].suffix == ".jpg"
    assert cv2.imread(str(files[0])).shape == (100, 300, 3)
    # The folder is what the generator reads, and the same source gives the same name again.
    assert len(folder_photos(str(out))) == 1
    assert SyntheticStereo(1, 64, 96, 32, photo_dir=str(out))[0]["left"].shape == (64, 96, 3)
    assert _run(tmp_path / "src", out).returncode == 0 and [p.name for p in out.iterdir()] == [files[0].name]
    # The names come from the path below the source folder, so the set unpacked elsewhere gives them too.
    shutil.copytree(tmp_path / "src", tmp_path / "elsewhere" / "unpacked")
    assert _run(tmp_path / "elsewhere" / "unpacked", tmp_path / "out2").returncode == 0
    assert [p.name for p in (tmp_path / "out2").iterdir()] == [files[0].name]


def test_missing_source_and_nothing_written_fail(tmp_path):
    done = _run(tmp_path / "nope", tmp_path / "out")
    assert done.returncode == 2 and "does not exist" in done.stderr and "Traceback" not in done.stderr
    (tmp_path / "empty").mkdir()
    done = _run(tmp_path / "empty", tmp_path / "out")
    assert done.returncode == 1 and "0 written" in done.stdout


def test_exact_repeats_are_written_once_unless_asked(tmp_path):
    from PIL import Image

    src = tmp_path / "tracks"
    for track in ("alpine", "city"):
        (src / track).mkdir(parents=True)
    rng = np.random.default_rng(1)
    wall = rng.integers(0, 255, (96, 128, 3), dtype=np.uint8)
    Image.fromarray(wall).save(src / "alpine" / "wall.rgb", format="SGI")   # TORCS's SGI textures
    cv2.imwrite(str(src / "city" / "wall.png"), wall[..., ::-1])               # the same pixels again
    cv2.imwrite(str(src / "city" / "road.png"), rng.integers(0, 255, (96, 128, 3), dtype=np.uint8))
    done = _run(src, tmp_path / "out")
    assert done.returncode == 0, done.stderr
    assert "3 images: 2 written" in done.stdout and "1 duplicate" in done.stdout
    kept = {p.name for p in (tmp_path / "out").iterdir()}
    # The first in path order is the one kept: alpine/wall.rgb, not city/wall.png.
    assert hashlib.sha1(b"alpine/wall.rgb").hexdigest()[:16] + ".jpg" in kept
    done = _run(src, tmp_path / "all", "--keep-duplicates")
    assert "3 written" in done.stdout and len(list((tmp_path / "all").iterdir())) == 3
