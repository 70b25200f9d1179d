"""The console script's error contract: one line, exit 2, also for errors raised inside loader workers."""
from __future__ import annotations

import numpy as np
import pytest
import torch
import yaml

from lightstereo.cli import error_line, main
from lightstereo.data import io


class _Broken(torch.utils.data.Dataset):
    def __len__(self) -> int:
        return 1

    def __getitem__(self, i):
        raise ValueError("/data/pairs/disp/0001.png: a disparity PNG must be 16-bit")


def test_error_line_unwraps_a_loader_worker_error():
    loader = torch.utils.data.DataLoader(_Broken(), num_workers=1)
    with pytest.raises(ValueError) as err:
        next(iter(loader))
    assert str(err.value).startswith("Caught ValueError in DataLoader worker")  # what torch re-raises
    assert error_line(err.value) == "/data/pairs/disp/0001.png: a disparity PNG must be 16-bit"
    assert error_line(ValueError("first\nsecond")) == "first"
    assert error_line(FileNotFoundError()) == "FileNotFoundError"


def test_train_names_a_bad_file_found_by_a_worker(tmp_path, capsys):
    root = tmp_path / "pairs"
    rng = np.random.default_rng(0)
    for i in range(2):
        for view in ("left", "right"):
            io.write_image(root / view / f"{i:04d}.png", rng.integers(0, 255, (64, 128, 3), dtype=np.uint8))
        disp = np.full((64, 128), 5 * 256, np.uint16)
        # Pair 1's disparity is 8-bit: its scale is unknowable, and only reading the pixels shows it.
        io.write_image(root / "disp" / f"{i:04d}.png", disp if i == 0 else (disp // 256).astype(np.uint8))
    recipe = {"model": {"name": "lightstereo_s", "max_disp": 32},
              "data": {"train": {"name": "folder", "root": str(root)}, "num_workers": 1,
                       "augment": {"crop": [64, 128], "color_jitter": False, "erase": False, "scale": False}},
              "train": {"batch_size": 2, "steps": 1, "device": "cpu", "threads": 1, "tensorboard": False}}
    path = tmp_path / "r.yaml"
    path.write_text(yaml.safe_dump(recipe))
    rc = main(["train", "--config", str(path), "--out", str(tmp_path / "run"), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1, err
    assert f"{root}/disp/0001.png" in err and "16-bit" in err and "DataLoader" not in err
