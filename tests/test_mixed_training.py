"""Mixed training: weighted draws over several datasets, resumable, sharded, and counted in the log."""
from __future__ import annotations

import functools
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from lightstereo.data import io
from lightstereo.data.mixing import WeightedMixture, mixture_order
from lightstereo.train import ResumableBatchSampler, load_training_checkpoint

REPO = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO / "src")}


class Numbers:
    """A dataset whose sample ``i`` says which dataset and index it is."""

    def __init__(self, tag: int, n: int) -> None:
        self.tag, self.n = tag, n

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i: int) -> dict:
        if not 0 <= i < self.n:
            raise IndexError(i)
        return {"tag": self.tag, "index": i}


def test_weights_hold_over_many_draws_whatever_the_sizes():
    lengths, weights = [3, 50, 7], [0.5, 0.3, 0.2]
    n = 30_000
    _indices, sources = mixture_order(seed=11, epoch=0, lengths=lengths, weights=weights, size=n)
    counts = np.bincount(sources, minlength=3)
    for k, p in enumerate(weights):
        # Binomial(n, p): 5 standard deviations (about 1 in 3.5 million to fail by chance). Drawing by size
        # instead (3/60 for the first set) would miss by hundreds of deviations.
        sd = np.sqrt(n * p * (1 - p))
        assert abs(counts[k] - n * p) < 5 * sd, (k, counts[k], n * p)


def test_each_dataset_is_walked_through_before_it_repeats():
    lengths = [3, 50, 7]
    indices, sources = mixture_order(seed=2, epoch=5, lengths=lengths, weights=[2, 1, 1], size=400)
    offsets = [0, 3, 53]
    for k, n in enumerate(lengths):
        local = indices[sources == k] - offsets[k]
        assert local.min() >= 0 and local.max() < n
        per_sample = np.bincount(local, minlength=n)
        # c draws from n samples through successive permutations: each sample floor(c/n) or ceil(c/n) times.
        c = local.size
        assert set(per_sample.tolist()) <= {c // n, -(-c // n)}
        if c >= n:  # the first n draws are the whole set, in some order
            assert sorted(local[:n].tolist()) == list(range(n))
        else:  # fewer draws than samples: no sample twice
            assert len(set(local.tolist())) == c


def test_order_is_a_pure_function_of_seed_epoch_and_position():
    a = mixture_order(3, 1, [4, 9], [1, 1], 64)
    b = mixture_order(3, 1, [4, 9], [1, 1], 64)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(a[0], mixture_order(3, 2, [4, 9], [1, 1], 64)[0])
    assert not np.array_equal(a[0], mixture_order(4, 1, [4, 9], [1, 1], 64)[0])
    zero = mixture_order(3, 1, [4, 9], [0, 1], 64)
    assert set(zero[1].tolist()) == {1} and zero[0].min() >= 4  # weight 0: never drawn


def test_mixture_dataset_indexing_and_errors():
    mix = WeightedMixture([Numbers(0, 3), Numbers(1, 5)], [1, 3], names=["folder", "folder"])
    assert len(mix) == 8 and mix.names == ["folder", "folder#2"] and mix.epoch_size == 8
    assert mix[2] == {"tag": 0, "index": 2} and mix[3] == {"tag": 1, "index": 0} and mix[7] == {"tag": 1, "index": 4}
    assert mix.locate(4) == (1, 1)
    assert "folder#2 (5 samples, 75.0 % of draws)" in mix.describe()
    with pytest.raises(IndexError):
        mix[8]
    with pytest.raises(ValueError, match="2 datasets but 1 weights"):
        WeightedMixture([Numbers(0, 3), Numbers(1, 5)], [1])
    with pytest.raises(ValueError, match="not all 0"):
        WeightedMixture([Numbers(0, 3)], [0])
    with pytest.raises(ValueError, match="is empty"):
        WeightedMixture([Numbers(0, 3), Numbers(1, 0)], [1, 1])


def mixed_sampler(mix, batch, seed, rank=0, world_size=1):
    return ResumableBatchSampler(mix.epoch_size, batch, seed, rank, world_size,
                                 order=functools.partial(mix.epoch_order, seed))


def test_sampler_resumes_shards_and_counts_like_the_plain_one():
    mix = WeightedMixture([Numbers(0, 3), Numbers(1, 20)], [0.7, 0.3], epoch_size=24)
    world = 2
    samplers = [mixed_sampler(mix, 3, seed=5, rank=r, world_size=world) for r in range(world)]
    assert samplers[0].batches_per_epoch == 4
    for epoch in (0, 1):
        order = mixture_order(5, epoch, [3, 20], [0.7, 0.3], 24)[0]
        got = []
        for s in samplers:
            s.set_epoch(epoch)
            got.append([i for batch in s for i, _ in batch])
        # the ranks take the mixture's global order interleaved, as the plain sampler deals its permutation
        assert got[0] == order[0::2].tolist() and got[1] == order[1::2].tolist()
    s = samplers[1]
    s.set_epoch(1)
    full = list(s)
    s.set_epoch(1, start_batch=3)
    assert list(s) == full[3:]
    fresh = mixed_sampler(mix, 3, seed=5, rank=1, world_size=2)
    fresh.set_epoch(1)
    assert list(fresh) == full
    # counts over 6 global batches of 6 = the sources of epoch 0 (4 batches) and 2 batches of epoch 1
    src0 = mixture_order(5, 0, [3, 20], [0.7, 0.3], 24)[1]
    src1 = mixture_order(5, 1, [3, 20], [0.7, 0.3], 24)[1][:12]
    expected = np.bincount(np.concatenate([src0, src1]), minlength=2)
    counts = mix.source_counts(5, 6, batches_per_epoch=4, global_batch=6)
    assert counts == {"dataset0": int(expected[0]), "dataset1": int(expected[1])}
    assert sum(counts.values()) == 36


# ------------------------------------------------------------------------------------- end to end


def write_folder(root: Path, n: int, h: int = 80, w: int = 144, seed: int = 0) -> None:
    """A StereoFolder of random-dot pairs shifted by a constant disparity."""
    rng = np.random.default_rng(seed)
    for i in range(n):
        d = int(rng.integers(2, 12))
        left = rng.integers(0, 256, (h, w + d, 3), dtype=np.uint8)
        io.write_image(root / "left" / f"{i:03d}.png", left[:, d:])
        io.write_image(root / "right" / f"{i:03d}.png", left[:, :w])
        io.write_kitti_disparity(root / "disp" / f"{i:03d}.png", np.full((h, w), float(d), np.float32))


def mixed_recipe(tmp_path: Path) -> Path:
    folder = tmp_path / "pairs"
    write_folder(folder, 3)
    recipe = {
        "model": {"name": "lightstereo_s", "max_disp": 32},
        "data": {
            "train": [
                {"name": "synthetic", "options": {"num_samples": 6, "height": 80, "width": 144, "seed": 0},
                 "weight": 0.6},
                {"name": "folder", "root": str(folder), "weight": 0.4},
            ],
            "val": None,
            "epoch_size": 4,  # 2 steps of batch 2 per epoch: the run crosses epoch boundaries
            "num_workers": 1,
            "augment": {"crop": [64, 128], "color_jitter": True, "scale": {"min_log2": -0.1, "max_log2": 0.2}},
        },
        "train": {"batch_size": 2, "steps": 5, "lr": 1e-3, "log_every": 1, "val_every": 100, "ckpt_every": 2,
                  "device": "cpu", "threads": 1, "tensorboard": False},
    }
    path = tmp_path / "mixed.yaml"
    path.write_text(yaml.safe_dump(recipe))
    return path


def read_jsonl(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_resume_inside_a_mixed_run_is_exact_and_the_log_counts_each_dataset(tmp_path):
    recipe = mixed_recipe(tmp_path)

    def run(*args):
        # Fresh processes, as the plain resume test does (DataLoader workers in a busy pytest process).
        res = subprocess.run([sys.executable, "-m", "lightstereo", "train", "--config", str(recipe), "--no-progress",
                              *args], env=ENV, cwd=tmp_path, capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stderr[-2000:]
        return res.stdout

    out = run("--out", str(tmp_path / "straight"))
    assert "mixing synthetic (6 samples, 60.0 % of draws), folder (3 samples, 40.0 % of draws)" in out
    run("--out", str(tmp_path / "split"), "--set", "train.stop_at_step=3")
    assert load_training_checkpoint(tmp_path / "split" / "checkpoints" / "last.ckpt")["step"] == 3
    run("--out", str(tmp_path / "split"), "--resume", "auto")
    a = load_training_checkpoint(tmp_path / "straight" / "checkpoints" / "last.ckpt")["model"]
    b = load_training_checkpoint(tmp_path / "split" / "checkpoints" / "last.ckpt")["model"]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    la, lb = read_jsonl(tmp_path / "straight" / "log.jsonl"), read_jsonl(tmp_path / "split" / "log.jsonl")
    assert [r["step"] for r in lb] == [1, 2, 3, 4, 5]
    assert [r["loss"] for r in la] == [r["loss"] for r in lb]
    # cumulative samples per dataset: the sampler's own draw, identical across the resume
    assert [r["samples_per_dataset"] for r in la] == [r["samples_per_dataset"] for r in lb]
    # epochs of 4 draws (data.epoch_size): 0, 1 and the first half of 2
    sources = np.concatenate([mixture_order(0, e, [6, 3], [0.6, 0.4], 4)[1] for e in (0, 1, 2)])
    for r in la:
        seen = np.bincount(sources[:2 * r["step"]], minlength=2)
        assert r["samples_per_dataset"] == {"synthetic": int(seen[0]), "folder": int(seen[1])}


def test_dataset_option_replaces_a_mixture_and_its_epoch_size(tmp_path, capsys):
    from lightstereo.cli import main

    recipe, pairs = mixed_recipe(tmp_path), tmp_path / "pairs"
    alone = ["train", "--config", str(recipe), "--dataset", "folder", "--root", str(pairs), "--no-progress",
             "--steps", "2", "--set", "data.num_workers=0"]
    assert main([*alone, "--out", str(tmp_path / "alone")]) == 0
    out = capsys.readouterr().out
    # 3 pairs in batches of 2: one step per epoch (the mixture's epoch_size of 4 made it 2), and no mixing.
    assert "on 3 samples" in out and "(1 per epoch)" in out and "mixing" not in out
    saved = yaml.safe_load((tmp_path / "alone" / "config.yaml").read_text())
    assert saved["data"]["train"]["name"] == "folder" and saved["data"]["train"]["root"] == str(pairs)
    assert saved["data"]["epoch_size"] is None
    logs = read_jsonl(tmp_path / "alone" / "log.jsonl")
    assert [r["epoch"] for r in logs] == [0, 1] and not any("samples_per_dataset" in r for r in logs)
    # --set applies after --dataset: an epoch_size asked for on the command line is still refused, in one line.
    assert main([*alone, "--out", str(tmp_path / "sized"), "--set", "data.epoch_size=4"]) == 2
    err = capsys.readouterr().err
    assert "data.epoch_size applies to a weighted data.train" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "sized").exists()


def test_a_weight_on_some_datasets_only_or_a_stray_epoch_size_is_refused():
    from lightstereo.train.data import build_datasets

    spec = [{"name": "synthetic", "options": {"num_samples": 2, "height": 16, "width": 24}, "weight": 1.0},
            {"name": "synthetic", "options": {"num_samples": 3, "height": 16, "width": 24}}]
    with pytest.raises(ValueError, match="give every dataset a weight .* 1 of 2 have one"):
        build_datasets(spec, 8)
    with pytest.raises(ValueError, match="data.epoch_size applies to a weighted data.train"):
        build_datasets(spec[1:], 8, epoch_size=10)
    spec[1]["weight"], spec[1]["label"] = 3.0, "more"
    mix = build_datasets(spec, 8, epoch_size=10)
    assert isinstance(mix, WeightedMixture) and mix.names == ["synthetic", "more"] and mix.epoch_size == 10
    assert mix.weights.tolist() == [0.25, 0.75] and len(mix) == 5


def test_a_dataset_spec_can_add_its_own_augmentation_stages():
    from lightstereo.train.config import build_config
    from lightstereo.train.data import AugmentedDataset, build_datasets, build_transform, part_transforms

    opts = {"num_samples": 4, "height": 64, "width": 96, "max_disp": 16, "seed": 7}
    recipe = {"data": {"train": [{"name": "synthetic", "options": opts, "weight": 1.0},
                                 {"name": "synthetic", "options": opts, "weight": 1.0, "label": "up",
                                  "augment": {"upsample": {"factor": [2.0, 2.0]}}}],
                       "augment": {"crop": [32, 64]}}}
    cfg = build_config({**recipe, "train": {"steps": 1}})
    ds = build_datasets(cfg["data"]["train"], 16)
    parts = part_transforms(cfg, ds)
    assert [type(s).__name__ for s in parts[0].transforms] == ["RandomCrop", "ToTensor", "PadToMultiple"]
    assert [type(s).__name__ for s in parts[1].transforms] == ["RandomCrop", "Upsample", "ToTensor", "PadToMultiple"]
    wrapped = AugmentedDataset(ds, build_transform(cfg), parts)
    plain, upsampled = wrapped[(2, 123)], wrapped[(4 + 2, 123)]  # the same scene (same options), each source
    assert plain["left"].shape == upsampled["left"].shape == (3, 32, 64)
    # The same crop seed, then 2x: the second source's disparities are twice the first's, in distribution.
    d0, d1 = plain["disp"][plain["valid"]], upsampled["disp"][upsampled["valid"]]
    assert 1.6 < float(d1.median()) / float(d0.median()) < 2.4
    # Without any spec's own stages nothing changes; a crop of its own, or a concatenated train set, is refused.
    def config(train):
        return build_config({"data": {"train": train}, "train": {"steps": 1}})

    assert part_transforms(config(recipe["data"]["train"][:1]), ds) is None
    with pytest.raises(ValueError, match="cannot change the crop"):
        config([recipe["data"]["train"][0], {**recipe["data"]["train"][1], "augment": {"crop": [64, 64]}}])
    with pytest.raises(ValueError, match=r"data.train\[0\].augment"):
        config([{**recipe["data"]["train"][1], "augment": {"zoom": True}}])
    concat = [{k: v for k, v in s.items() if k != "weight"} for s in recipe["data"]["train"]]
    with pytest.raises(ValueError, match="needs a weighted data.train"):
        config(concat)  # refused with the config, before any data is built
    with pytest.raises(ValueError, match="needs a weighted data.train"):
        part_transforms({"data": {"train": recipe["data"]["train"]}}, build_datasets(concat, 16))
