"""Training: the loss, the sampler, the loop end to end, checkpoints, resumption, signals and DDP."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

import lightstereo
from lightstereo.cli import main as cli_main
from lightstereo.losses import disparity_mask, lightstereo_loss
from lightstereo.train import (ResumableBatchSampler, TrainingError, build_config, load_training_checkpoint,
                               state_dict_hash, train, validate)

REPO = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO / "src")}


def tiny_recipe(tmp_path: Path, **train_overrides) -> Path:
    """A recipe small enough for seconds-long runs: 64 x 128 crops of 80 x 144 synthetic pairs, max_disp 32."""
    recipe = {
        "model": {"name": "lightstereo_s", "max_disp": 32},
        "data": {
            "train": {"name": "synthetic", "options": {"num_samples": 8, "height": 80, "width": 144, "seed": 0}},
            "val": {"name": "synthetic", "options": {"num_samples": 2, "height": 64, "width": 128, "seed": 77}},
            "num_workers": 0,
            "augment": {"crop": [64, 128], "color_jitter": True, "erase": {"prob": 0.5, "size_range": [8, 16]},
                        "scale": {"min_log2": -0.1, "max_log2": 0.2}, "camera": {"jpeg_prob": 0.5}},
        },
        "train": {"batch_size": 2, "steps": 6, "lr": 1e-3, "log_every": 1, "val_every": 3, "ckpt_every": 2,
                  "keep_checkpoints": 2, "device": "cpu", "threads": 1, "tensorboard": False, **train_overrides},
    }
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(recipe))
    return path


def read_jsonl(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def model_state(path: Path) -> dict[str, torch.Tensor]:
    return load_training_checkpoint(path)["model"]


# ----------------------------------------------------------------------------------------------- loss

def test_loss_matches_hand_computation():
    gt = torch.tensor([[[1.0, 5.0, 0.0, 40.0]]])  # 0 and >= max_disp are not supervised
    disp = torch.tensor([[[[1.5, 8.0, 3.0, 2.0]]]])
    quarter = torch.tensor([[[[1.0, 5.2, 9.0, 9.0]]]])
    # smooth-L1 (beta 1): 0.5 e^2 for |e| < 1 else |e| - 0.5
    full = (0.5 * 0.5**2 + (3.0 - 0.5)) / 2
    aux = (0.0 + 0.5 * 0.2**2) / 2
    loss = lightstereo_loss(disp, quarter, gt, max_disp=32)
    assert loss.item() == pytest.approx(full + 0.3 * aux, rel=1e-6)
    valid = torch.tensor([[[True, False, True, True]]])
    loss_v = lightstereo_loss(disp, quarter, gt, max_disp=32, valid=valid)
    assert loss_v.item() == pytest.approx(0.5 * 0.5**2 + 0.3 * 0.0, rel=1e-6)
    assert disparity_mask(gt, 32).tolist() == [[[True, True, False, False]]]


def test_loss_without_supervised_pixels_is_zero_and_differentiable():
    disp = torch.ones(1, 1, 2, 2, requires_grad=True)
    loss = lightstereo_loss(disp, disp * 2, torch.zeros(1, 2, 2), max_disp=32)
    loss.backward()
    assert loss.item() == 0.0 and torch.isfinite(disp.grad).all()


# -------------------------------------------------------------------------------------------- sampler

def test_sampler_shards_are_disjoint_reproducible_and_resumable():
    world = 2
    samplers = [ResumableBatchSampler(21, 3, seed=4, rank=r, world_size=world) for r in range(world)]
    assert samplers[0].batches_per_epoch == 3  # 21 // (3 x 2), drop-last
    for epoch in (0, 1):
        seen = []
        for s in samplers:
            s.set_epoch(epoch)
            batches = list(s)
            assert len(batches) == 3 and all(len(b) == 3 for b in batches)
            seen += [i for b in batches for i, _ in b]
        assert len(seen) == len(set(seen)) == 18  # every rank gets different samples
    s = samplers[1]
    s.set_epoch(1)
    full = list(s)
    s.set_epoch(1, start_batch=2)
    assert list(s) == full[2:]
    s.set_epoch(0)
    assert list(s) != full  # a new permutation and new augmentation seeds each epoch
    again = ResumableBatchSampler(21, 3, seed=4, rank=1, world_size=2)
    again.set_epoch(1)
    assert list(again) == full


def test_sampler_wraps_a_dataset_smaller_than_a_batch():
    s = ResumableBatchSampler(3, 4, seed=0)
    batches = list(s)
    assert len(batches) == 1 and sorted({i for i, _ in batches[0]}) == [0, 1, 2]
    assert len({seed for _, seed in batches[0]}) == 4  # the repeated sample is augmented differently


# ------------------------------------------------------------------------------------------ end to end

def test_few_steps_write_checkpoints_logs_and_loadable_weights(tmp_path, capsys):
    out = tmp_path / "run"
    rc = cli_main(["train", "--config", str(tiny_recipe(tmp_path)), "--out", str(out), "--no-progress",
                   "--set", "train.seed=3", "--crop", "64x128"])
    assert rc == 0
    logs = read_jsonl(out / "log.jsonl")
    assert [r["step"] for r in logs] == [1, 2, 3, 4, 5, 6]
    assert all(np.isfinite(r["loss"]) and r["lr"] > 0 and r["samples_per_s"] > 0 for r in logs)
    assert {"epoch", "nonfinite_total"} <= set(logs[0])
    vals = read_jsonl(out / "val.jsonl")
    assert [v["step"] for v in vals] == [3, 6] and all(v["epe"] > 0 for v in vals)
    ckpts = sorted(p.name for p in (out / "checkpoints").iterdir())
    assert ckpts == ["best.ckpt", "last.ckpt", "step_0000004.ckpt", "step_0000006.ckpt"]  # keep the last 2
    saved = yaml.safe_load((out / "config.yaml").read_text())
    assert saved["train"]["seed"] == 3 and saved["data"]["augment"]["crop"] == [64, 128]
    state = load_training_checkpoint(out / "checkpoints" / "last.ckpt")
    assert state["step"] == 6 and state["config"] == saved
    assert {"optimizer", "scheduler", "rng", "lightstereo_config"} <= set(state)
    # lightstereo.load_model reads a training checkpoint directly, and the final export matches it.
    model = lightstereo.load_model(out / "checkpoints" / "last.ckpt")
    assert model.config.max_disp == 32
    final = lightstereo.load_model(out / "model.safetensors")
    assert state_dict_hash(final) == state_dict_hash(model)
    best = min(vals, key=lambda v: v["epe"])
    assert load_training_checkpoint(out / "checkpoints" / "best.ckpt")["step"] == best["step"]
    # export-weights: the inference format, optionally in fp16.
    assert cli_main(["export-weights", str(out / "checkpoints" / "last.ckpt"), str(tmp_path / "w.safetensors")]) == 0
    assert state_dict_hash(lightstereo.load_model(tmp_path / "w.safetensors")) == state_dict_hash(model)
    assert cli_main(["export-weights", str(out / "checkpoints" / "last.ckpt"), str(tmp_path / "h.safetensors"),
                     "--half"]) == 0
    half = lightstereo.load_model(tmp_path / "h.safetensors").state_dict()
    for k, v in model.state_dict().items():
        if v.is_floating_point():
            torch.testing.assert_close(half[k], v.half().float())
    assert (tmp_path / "h.safetensors").stat().st_size < 0.6 * (tmp_path / "w.safetensors").stat().st_size
    # A finished run folder is not overwritten by accident.
    capsys.readouterr()
    rc = cli_main(["train", "--config", str(tiny_recipe(tmp_path)), "--out", str(out), "--no-progress"])
    assert rc == 2 and "already holds a run" in capsys.readouterr().err


def test_overfitting_four_pairs_halves_the_epe(tmp_path):
    from lightstereo.data.synthetic import SyntheticStereo
    from lightstereo.models import create_model
    from lightstereo.utils import seed_everything

    pairs = SyntheticStereo(4, 64, 128, max_disp=32, seed=5)
    seed_everything(0)  # train() builds its model after the same seeding: same initial weights
    before = validate(create_model("lightstereo_s", max_disp=32), pairs, torch.device("cpu"), 32)["epe"]
    cfg = build_config({"model": {"max_disp": 32}, "data": {"num_workers": 0, "augment": {"crop": [64, 128]}},
                        "train": {"batch_size": 4, "steps": 60, "lr": 2e-3, "val_every": 60, "log_every": 10,
                                  "ckpt_every": 1000, "device": "cpu", "threads": 1, "tensorboard": False}})
    result = train(cfg, tmp_path / "overfit", train_dataset=pairs, val_dataset=pairs, progress=False)
    after = read_jsonl(tmp_path / "overfit" / "val.jsonl")[-1]["epe"]
    assert result.finished and result.best_epe == pytest.approx(after)
    assert after < 0.5 * before, f"EPE {before:.3f} -> {after:.3f} px"


def _lr0_run(tmp_path: Path, name: str, **train_overrides) -> torch.nn.Module:
    """Three steps of batch 2 from the shipped weights at learning rate 0, validated between them (which
    puts the network back in train mode); the network it wrote, in eval mode."""
    from lightstereo.data.synthetic import SyntheticStereo

    cfg = build_config({"model": {"max_disp": 192, "weights": "synthetic"},
                        "data": {"num_workers": 0, "augment": {"crop": [64, 128], "color_jitter": True}},
                        "train": {"batch_size": 2, "steps": 3, "lr": 0.0, "val_every": 2, "ckpt_every": 1000,
                                  "device": "cpu", "threads": 1, "tensorboard": False, **train_overrides}})
    pairs = SyntheticStereo(4, 64, 128, max_disp=32, seed=11)
    result = train(cfg, tmp_path / name, train_dataset=pairs, val_dataset=SyntheticStereo(1, 64, 128, seed=12),
                   progress=False)
    assert result.finished
    return lightstereo.load_model(tmp_path / name / "model.safetensors").eval()


@pytest.mark.parametrize("steps, pct_start", [(100, 0.01), (20, 0.05), (7, 0.3)])
def test_a_one_step_warm_up_or_any_other_builds_and_runs_its_schedule(steps, pct_start):
    from lightstereo.train.model import build_optimisation

    net = torch.nn.Linear(2, 2)
    t_cfg = build_config({"train": {"steps": steps, "lr": 1e-3, "pct_start": pct_start}})["train"]
    _, scheduler, _, _ = build_optimisation(t_cfg, net, steps, 1, "fp32", torch.device("cpu"))
    lrs = [scheduler.get_last_lr()[0]]
    for _ in range(steps - 1):
        scheduler.step()
        lrs.append(scheduler.get_last_lr()[0])
    assert lrs[0] == pytest.approx(1e-3 / 25)  # OneCycle's start: max / div_factor
    assert 0.95e-3 < max(lrs) <= 1e-3 and lrs[-1] < lrs[0]
    with pytest.raises(ValueError, match="pct_start"):
        build_config({"train": {"steps": steps, "pct_start": 0.0}})


def test_frozen_norms_at_learning_rate_zero_leave_the_outputs_unchanged(tmp_path):
    from lightstereo.data.synthetic import SyntheticStereo

    sample = SyntheticStereo(1, 64, 128, max_disp=32, seed=13)[0]
    left, right = (torch.from_numpy(sample[k]).permute(2, 0, 1)[None].float() / 255.0 for k in ("left", "right"))
    nets = {"shipped": lightstereo.create_model("lightstereo_s", weights="synthetic").eval(),
            "frozen": _lr0_run(tmp_path, "frozen", freeze_bn=True),
            "moving": _lr0_run(tmp_path, "moving", freeze_bn=False)}
    with torch.no_grad():
        shipped, frozen, moving = (nets[k](left, right) for k in ("shipped", "frozen", "moving"))
    assert torch.equal(frozen, shipped)  # bit for bit: nothing of the network changed
    # Without the option, the running statistics of three small batches alone move the answer.
    assert (moving - shipped).abs().max() > 0.1


def test_frozen_affine_norms_keep_their_scale_and_shift_while_the_rest_learns(tmp_path, capsys):
    net = _lr0_run(tmp_path, "affine", freeze_bn=True, freeze_bn_affine=True, lr=1e-3)
    shipped = lightstereo.create_model("lightstereo_s", weights="synthetic").state_dict()
    state = net.state_dict()
    norms = {f"{n}.{p}" for n, m in net.named_modules() if isinstance(m, torch.nn.modules.batchnorm._NormBase)
             for p, _ in m.named_parameters(recurse=False)}
    norms |= {f"{n}.{b}" for n, m in net.named_modules() if isinstance(m, torch.nn.modules.batchnorm._NormBase)
              for b, _ in m.named_buffers(recurse=False)}
    assert len(norms) > 200
    assert all(torch.equal(state[k], shipped[k]) for k in norms)
    assert sum(not torch.equal(state[k], shipped[k]) for k in state if k not in norms) > 50
    assert "norm statistics frozen (and their affine parameters)" in capsys.readouterr().out
    with pytest.raises(ValueError, match="freeze_bn_affine needs train.freeze_bn"):
        build_config({"train": {"steps": 1, "freeze_bn_affine": True}})
    with pytest.raises(ValueError, match="train.freeze_bn must be true or false"):
        build_config({"train": {"steps": 1, "freeze_bn": "yes"}})


def test_resume_equals_an_uninterrupted_run(tmp_path):
    recipe = tiny_recipe(tmp_path, val_every=100)
    common = ["train", "--config", str(recipe), "--no-progress", "--set", "data.num_workers=1"]

    def run(*args):
        # A fresh process per run, as from the shell: DataLoader workers in a pytest process that other
        # tests had filled with OpenVINO crashed it (SIGSEGV when a worker exited; torch's SIGCHLD handler).
        res = subprocess.run([sys.executable, "-m", "lightstereo", *common, *args], env=ENV, cwd=tmp_path,
                             capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stderr[-2000:]

    run("--out", str(tmp_path / "straight"))
    # Stopped mid-epoch (4 steps per epoch), then resumed across the epoch boundary.
    run("--out", str(tmp_path / "split"), "--set", "train.stop_at_step=3")
    assert load_training_checkpoint(tmp_path / "split" / "checkpoints" / "last.ckpt")["step"] == 3
    run("--out", str(tmp_path / "split"), "--resume", "auto")
    a = model_state(tmp_path / "straight" / "checkpoints" / "last.ckpt")
    b = model_state(tmp_path / "split" / "checkpoints" / "last.ckpt")
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k
    la, lb = read_jsonl(tmp_path / "straight" / "log.jsonl"), read_jsonl(tmp_path / "split" / "log.jsonl")
    assert [r["step"] for r in lb] == [1, 2, 3, 4, 5, 6]
    assert [r["loss"] for r in la] == [r["loss"] for r in lb]


def tensorboard_scalars(run_dir: Path) -> dict[str, list[tuple[int, float]]]:
    """Every scalar TensorBoard shows for a run folder, as (step, value) in step order."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(run_dir / "tb"), size_guidance={"scalars": 0})
    acc.Reload()
    return {tag: [(e.step, e.value) for e in acc.Scalars(tag)] for tag in acc.Tags()["scalars"]}


def test_tensorboard_events_match_the_logs_across_a_resume(tmp_path):
    pytest.importorskip("tensorboard")
    recipe = tiny_recipe(tmp_path, tensorboard=True)
    common = ["train", "--config", str(recipe), "--out", str(tmp_path / "run"), "--no-progress"]
    assert cli_main(common + ["--set", "train.stop_at_step=3"]) == 0
    assert cli_main(common + ["--resume", "auto"]) == 0
    scalars = tensorboard_scalars(tmp_path / "run")
    logs = read_jsonl(tmp_path / "run" / "log.jsonl")
    vals = read_jsonl(tmp_path / "run" / "val.jsonl")
    # Each step once, in order, with the logged value: nothing before the resume point is purged,
    # nothing is doubled.
    assert [s for s, _ in scalars["train/loss"]] == [r["step"] for r in logs] == [1, 2, 3, 4, 5, 6]
    assert [v for _, v in scalars["train/loss"]] == pytest.approx([r["loss"] for r in logs], rel=1e-6)
    assert [s for s, _ in scalars["train/lr"]] == [1, 2, 3, 4, 5, 6]
    assert [s for s, _ in scalars["val/epe"]] == [v["step"] for v in vals] == [3, 6]
    assert [v for _, v in scalars["val/epe"]] == pytest.approx([v["epe"] for v in vals], rel=1e-6)
    assert [s for s, _ in scalars["val/bad2"]] == [3, 6]
    # As after a crash: events were written up to step 6, the run goes on from the step-4 checkpoint.
    # Steps 5 and 6 are written again and must show once.
    assert cli_main(common + ["--resume", str(tmp_path / "run" / "checkpoints" / "step_0000004.ckpt")]) == 0
    again = tensorboard_scalars(tmp_path / "run")
    assert [s for s, _ in again["train/loss"]] == [1, 2, 3, 4, 5, 6]
    assert [s for s, _ in again["val/epe"]] == [3, 6]


def test_nonfinite_losses_are_skipped_then_abort(tmp_path, monkeypatch, capsys):
    import lightstereo.losses as losses

    real = losses.lightstereo_loss
    calls = {"n": 0}

    def flaky(*args, **kwargs):
        calls["n"] += 1
        loss = real(*args, **kwargs)
        return loss * float("nan") if calls["n"] in (2, 3) else loss

    monkeypatch.setattr(losses, "lightstereo_loss", flaky)
    out = tmp_path / "flaky"
    assert cli_main(["train", "--config", str(tiny_recipe(tmp_path)), "--out", str(out), "--no-progress",
                     "--set", "train.max_nonfinite=3", "--set", "train.ckpt_every=1", "--set", "train.keep_checkpoints=9"]) == 0
    logs = read_jsonl(out / "log.jsonl")
    assert [r["step"] for r in logs if r.get("nonfinite_loss")] == [2, 3]
    assert logs[-1]["nonfinite_total"] == 2
    # A skipped step leaves the model alone, batch-norm statistics included; a taken one does not.
    s1, s3, s4 = (model_state(out / "checkpoints" / f"step_000000{i}.ckpt") for i in (1, 3, 4))
    assert all(torch.equal(s1[k], s3[k]) for k in s1)
    assert not all(torch.equal(s3[k], s4[k]) for k in s3)

    monkeypatch.setattr(losses, "lightstereo_loss", lambda *a, **k: real(*a, **k) * float("inf"))
    capsys.readouterr()
    rc = cli_main(["train", "--config", str(tiny_recipe(tmp_path)), "--out", str(tmp_path / "diverged"),
                   "--no-progress", "--set", "train.max_nonfinite=3"])
    err = capsys.readouterr().err
    assert rc == 2 and "non-finite for 3 steps in a row" in err
    with pytest.raises(TrainingError):
        cfg = build_config(yaml.safe_load(tiny_recipe(tmp_path).read_text()), {"train": {"max_nonfinite": 1}})
        train(cfg, tmp_path / "diverged2", progress=False)


def test_bad_resume_checkpoints_are_refused(tmp_path, capsys):
    recipe = tiny_recipe(tmp_path, steps=2, val_every=100)
    first = tmp_path / "first"
    assert cli_main(["train", "--config", str(recipe), "--out", str(first), "--no-progress"]) == 0
    last = first / "checkpoints" / "last.ckpt"
    corrupt = tmp_path / "corrupt.ckpt"
    corrupt.write_bytes(last.read_bytes()[:5000])
    garbage = tmp_path / "garbage.ckpt"
    garbage.write_bytes(b"\x80\x02not a pickle at all")
    weights = first / "model.safetensors"
    cases = [
        ([str(corrupt)], "not a readable training checkpoint"),
        ([str(garbage)], "not a readable training checkpoint"),
        ([str(weights)], "not a lightstereo training checkpoint"),
        ([str(tmp_path / "missing.ckpt")], "checkpoint not found"),
        ([str(last), "--set", "model.max_disp=48"], "model.max_disp=32"),
        ([str(last), "--set", "model.name=lightstereo_m"], "model.name='lightstereo_s'"),
        ([str(last), "--steps", "5"], "schedule of 2 steps"),
    ]
    for i, (extra, message) in enumerate(cases):
        out = tmp_path / f"refused{i}"
        capsys.readouterr()
        rc = cli_main(["train", "--config", str(recipe), "--out", str(out), "--no-progress", "--resume"] + extra)
        err = capsys.readouterr().err
        assert rc == 2, extra
        assert err.startswith("error: ") and message in err and len(err.strip().splitlines()) == 1, err
        assert not out.exists() or not any(out.rglob("*")), f"refused run wrote {list(out.rglob('*'))}"
    # A saved inference file is an initialisation, not a resume point: model.weights takes it.
    torch.save({"model": {}}, tmp_path / "plain.ckpt")
    capsys.readouterr()
    assert cli_main(["train", "--config", str(recipe), "--out", str(tmp_path / "r9"), "--resume",
                     str(tmp_path / "plain.ckpt")]) == 2
    assert "use model.weights" in capsys.readouterr().err


def test_config_errors_are_one_line(tmp_path, capsys):
    recipe = tiny_recipe(tmp_path)
    bad = [
        (["--set", "train.bach_size=3"], "unknown config key 'train.bach_size'"),
        (["--crop", "64x100"], "multiples of 32"),
        (["--crop", "big"], "--crop expects HxW"),
        (["--set", "novalue"], "--set expects key=value"),
        (["--precision", "fp16"], "fp16 needs a CUDA device"),
        (["--set", "train.channels_last=maybe"], "train.channels_last must be true, false or null"),
        (["--set", "data.augment.camera={blurr: 1}"], "data.augment: CameraEffects.__init__() got an unexpected"),
        (["--set", "data.augment.colour=true"], "data.augment: build_transforms() got an unexpected keyword"),
        (["--set", "data.augment.camera={noise_prob: 2}"], "noise_prob must be a probability"),
        (["--set", "data.augment.denoise={prob: 2}"], "denoise prob must be in [0, 1]"),
    ]
    for extra, message in bad:
        capsys.readouterr()
        rc = cli_main(["train", "--config", str(recipe), "--out", str(tmp_path / "x"), "--no-progress"] + extra)
        err = capsys.readouterr().err
        assert rc == 2 and message in err and len(err.strip().splitlines()) == 1, (extra, err)
        assert not (tmp_path / "x").exists(), extra
    capsys.readouterr()
    assert cli_main(["train", "--config", str(tmp_path / "nope.yaml")]) == 2
    assert "recipe not found" in capsys.readouterr().err


def test_auto_precision_follows_native_bf16(tmp_path, monkeypatch, capsys):
    from lightstereo import hardware
    from lightstereo.train.precision import emulated_bf16_note, resolve_precision

    # Stubbed CPU flags only reach the decisions, never a computation: what runs below runs on the real CPU
    # with its real flags, so every assertion holds on AVX2-only, AVX512_BF16 and AMX machines alike.
    cpu = torch.device("cpu")
    for flags, expected in [({"avx2", "fma"}, "fp32"), ({"avx512f", "avx512_bf16"}, "bf16"),
                            ({"amx_tile", "amx_bf16"}, "bf16")]:
        monkeypatch.setattr(hardware, "cpu_flags", lambda flags=flags: flags)
        assert resolve_precision("auto", cpu) == expected, flags
        assert resolve_precision("fp32", cpu) == "fp32" and resolve_precision("bf16", cpu) == "bf16"
        note = emulated_bf16_note("bf16", cpu)
        assert (note is not None and "no native bf16" in note) == (expected == "fp32"), flags
        assert emulated_bf16_note("auto", cpu) is None and emulated_bf16_note("fp32", cpu) is None
    monkeypatch.undo()
    native = hardware.has_native_bf16()
    recipe = tiny_recipe(tmp_path)
    for precision, expected, noted in [("auto", f"precision {'bf16' if native else 'fp32'}", False),
                                       ("bf16", "precision bf16", not native)]:
        capsys.readouterr()
        rc = cli_main(["train", "--config", str(recipe), "--out", str(tmp_path / precision), "--no-progress",
                       "--steps", "1", "--precision", precision])
        out = capsys.readouterr().out
        assert rc == 0 and expected in out, out
        assert ("no native bf16" in out) == noted, out


def test_channels_last_training_matches_the_default_layout(tmp_path, capsys):
    recipe = tiny_recipe(tmp_path, val_every=100)
    runs = {}
    for flag in ("true", "false"):
        capsys.readouterr()
        out_dir = tmp_path / flag
        rc = cli_main(["train", "--config", str(recipe), "--out", str(out_dir), "--no-progress", "--steps", "2",
                       "--set", f"train.channels_last={flag}"])
        out = capsys.readouterr().out
        assert rc == 0 and ("channels-last" in out) == (flag == "true"), out
        runs[flag] = out_dir
    la, lb = read_jsonl(runs["true"] / "log.jsonl"), read_jsonl(runs["false"] / "log.jsonl")
    # The same weights and batches: only the convolution kernels' summation order differs, so the first
    # loss agrees to rounding; Adam's first update divides by |gradient| and magnifies those last bits a
    # little in the second.
    assert [r["step"] for r in la] == [1, 2]
    assert la[0]["loss"] == pytest.approx(lb[0]["loss"], rel=1e-5)
    assert la[1]["loss"] == pytest.approx(lb[1]["loss"], rel=1e-2)
    # The run really trained NHWC: its checkpoint keeps the 4-D weights' strides.
    ckpt = model_state(runs["true"] / "checkpoints" / "last.ckpt")
    plain = model_state(runs["false"] / "checkpoints" / "last.ckpt")
    convs = [k for k, v in ckpt.items() if v.dim() == 4 and v.shape[1] > 1 and v.shape[2] > 1]
    assert convs and all(ckpt[k].is_contiguous(memory_format=torch.channels_last) and not ckpt[k].is_contiguous()
                         for k in convs)
    assert all(plain[k].is_contiguous() for k in convs)
    # The NHWC weights are saved as ordinary contiguous tensors and load into a fresh model.
    model = lightstereo.create_model("lightstereo_s", max_disp=32, weights=runs["true"] / "model.safetensors")
    for k, v in model.state_dict().items():
        assert torch.equal(v, ckpt[k]), k


def test_precise_bn_averages_batch_statistics_and_keeps_weights():
    from lightstereo.train import recompute_bn_statistics

    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Conv2d(3, 4, 3), torch.nn.BatchNorm2d(4))
    net.forward = lambda left, right: net[1](net[0](left - right))  # the (left, right) interface
    net.eval()
    weights = {k: v.clone() for k, v in net.state_dict().items() if "running" not in k and "num_batches" not in k}
    batches = [(torch.randn(2, 3, 8, 8) * (i + 1) + i, torch.randn(2, 3, 8, 8)) for i in range(3)]
    assert recompute_bn_statistics(net, batches) == 3
    feats = [net[0](l - r) for l, r in batches]
    with torch.no_grad():
        mean = torch.stack([f.mean((0, 2, 3)) for f in feats]).mean(0)
        var = torch.stack([f.transpose(0, 1).reshape(4, -1).var(1, unbiased=True) for f in feats]).mean(0)
    torch.testing.assert_close(net[1].running_mean, mean, rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(net[1].running_var, var, rtol=1e-4, atol=1e-5)
    assert not net.training and net[1].momentum == 0.1
    assert all(torch.equal(v, net.state_dict()[k]) for k, v in weights.items())
    with pytest.raises(ValueError, match="no batches"):
        recompute_bn_statistics(net, [])


def test_export_weights_precise_bn(tmp_path, capsys, monkeypatch):
    out = tmp_path / "run"
    assert cli_main(["train", "--config", str(tiny_recipe(tmp_path)), "--out", str(out), "--no-progress",
                     "--steps", "2"]) == 0
    ckpt = out / "checkpoints" / "last.ckpt"
    assert cli_main(["export-weights", str(ckpt), str(tmp_path / "plain.safetensors")]) == 0
    reads = []
    real_load = torch.load
    monkeypatch.setattr(torch, "load", lambda path, *a, **k: reads.append(path) or real_load(path, *a, **k))
    assert cli_main(["export-weights", str(ckpt), str(tmp_path / "pbn.safetensors"), "--precise-bn", "3"]) == 0
    monkeypatch.undo()
    assert "over 3 training batches of 2" in capsys.readouterr().out
    assert [Path(p) for p in reads] == [ckpt]  # the checkpoint (model + optimiser) is read once, not twice
    plain = lightstereo.load_model(tmp_path / "plain.safetensors").state_dict()
    pbn = lightstereo.load_model(tmp_path / "pbn.safetensors").state_dict()
    changed = [k for k in plain if "running_" in k and not torch.equal(plain[k], pbn[k])]
    assert len(changed) > 20  # every BatchNorm's statistics were recomputed ...
    assert all(torch.equal(plain[k], pbn[k]) for k in plain if "running_" not in k and "num_batches" not in k)
    # ... and an inference file has no training data to draw batches from.
    capsys.readouterr()
    assert cli_main(["export-weights", str(tmp_path / "plain.safetensors"), str(tmp_path / "x.safetensors"),
                     "--precise-bn", "2"]) == 2
    err = capsys.readouterr().err
    assert "needs a training checkpoint" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x.safetensors").exists()


def test_average_models_means_weights_and_refuses_other_variants():
    from lightstereo.models.weights import average_models

    torch.manual_seed(0)
    a, b, c = (lightstereo.create_model("lightstereo_s", max_disp=32) for _ in range(3))
    with torch.no_grad():  # distinct BatchNorm statistics and counters too
        for i, m in enumerate((a, b, c)):
            for name, buf in m.named_buffers():
                buf.fill_(i + 1) if "num_batches" in name else buf.add_(torch.randn_like(buf))
    mean = average_models(m for m in (a, b, c)).state_dict()  # a generator: one model at a time
    sa, sb, sc = a.state_dict(), b.state_dict(), c.state_dict()
    for k, v in mean.items():
        if v.is_floating_point():
            torch.testing.assert_close(v, (sa[k].double() + sb[k].double() + sc[k].double()).div(3).float())
        else:
            assert torch.equal(v, sc[k])  # counters: the last model's
    assert sum(not torch.equal(sa[k], sb[k]) for k in sa) > 100  # the three really differ
    assert all(torch.equal(v, sa[k]) for k, v in average_models([a]).state_dict().items())
    with pytest.raises(lightstereo.CheckpointError, match="cannot average"):
        average_models([a, lightstereo.create_model("lightstereo_s", max_disp=64)])
    with pytest.raises(ValueError, match="at least one"):
        average_models([])


def test_export_weights_averages_checkpoints(tmp_path, capsys):
    out = tmp_path / "run"
    assert cli_main(["train", "--config", str(tiny_recipe(tmp_path, steps=4, keep_checkpoints=5)), "--out", str(out),
                     "--no-progress"]) == 0
    ckpts = [out / "checkpoints" / f"step_{s:07d}.ckpt" for s in (2, 4)]
    assert all(p.is_file() for p in ckpts)
    singles = []
    for i, p in enumerate(ckpts):
        assert cli_main(["export-weights", str(p), str(tmp_path / f"s{i}.safetensors")]) == 0
        singles.append(lightstereo.load_model(tmp_path / f"s{i}.safetensors").state_dict())
    capsys.readouterr()
    assert cli_main(["export-weights", *map(str, ckpts), str(tmp_path / "mean.safetensors")]) == 0
    assert "averaged the weights of 2 checkpoints" in capsys.readouterr().out
    mean = lightstereo.load_model(tmp_path / "mean.safetensors").state_dict()
    differ = [k for k in mean if mean[k].is_floating_point() and not torch.equal(singles[0][k], singles[1][k])]
    assert len(differ) > 100  # two steps apart, so the mean is not either checkpoint
    for k in differ:
        torch.testing.assert_close(mean[k], (singles[0][k] + singles[1][k]) / 2, rtol=1e-5, atol=1e-6)
    # With --precise-bn the averaged weights stay and only the statistics are re-estimated.
    # Options may also stand between the checkpoints and the output.
    assert cli_main(["export-weights", *map(str, ckpts), "--precise-bn", "2", str(tmp_path / "pbn.safetensors")]) == 0
    pbn = lightstereo.load_model(tmp_path / "pbn.safetensors").state_dict()
    assert all(torch.equal(pbn[k], mean[k]) for k in mean if "running_" not in k and "num_batches" not in k)
    assert any(not torch.equal(pbn[k], mean[k]) for k in mean if "running_" in k)
    # An inference file may be averaged with a training checkpoint, whose config gives the batches.
    assert cli_main(["export-weights", str(tmp_path / "s0.safetensors"), str(ckpts[1]), "--precise-bn", "2",
                     str(tmp_path / "mixed.safetensors")]) == 0
    mixed = lightstereo.load_model(tmp_path / "mixed.safetensors").state_dict()
    assert all(torch.equal(mixed[k], pbn[k]) for k in mean)  # same weights, same batches, same statistics
    capsys.readouterr()
    assert cli_main(["export-weights", str(ckpts[0]), str(ckpts[0]), str(tmp_path / "dup.safetensors")]) == 2
    err = capsys.readouterr().err
    assert "given twice" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "dup.safetensors").exists()


def test_shipped_recipes_merge():
    from lightstereo.train import load_recipe

    names = sorted(p.name for p in (REPO / "recipes").glob("*.yaml"))
    assert {"lightstereo_s_sceneflow.yaml", "lightstereo_m_sceneflow.yaml", "lightstereo_l_sceneflow.yaml",
            "lightstereo_h_sceneflow.yaml", "kitti_finetune.yaml", "generalization.yaml",
            "lightstereo_s_synthetic_cpu.yaml"} <= set(names)
    batches = {}
    # The paper's recipes and their CPU-sized copy keep its 1 % warm-up; a warm-started stage may warm up longer.
    paper = {n for n in names if n.endswith("_sceneflow.yaml")} | {"kitti_finetune.yaml", "generalization.yaml",
                                                                   "lightstereo_s_synthetic_cpu.yaml"}
    for name in names:
        cfg = build_config(load_recipe(REPO / "recipes" / name))
        batches[name] = cfg["train"]["batch_size"]
        t = cfg["train"]
        assert t["weight_decay"] == 1e-5 and t["grad_clip"] == 0.1, name
        assert t["pct_start"] == 0.01 if name in paper else 0 < t["pct_start"] <= 0.1, name
        # Every fine-tune keeps the norm layers' statistics; training from scratch and the shipped
        # weights' stages (large batches of the data the statistics came from) estimate them.
        assert t["freeze_bn"] is name.startswith(("finetune_", "kitti_finetune", "adapt")), name
    assert [batches[f"lightstereo_{v}_sceneflow.yaml"] for v in "smlh"] == [24, 12, 8, 8]
    kitti = build_config(load_recipe(REPO / "recipes" / "kitti_finetune.yaml"))
    assert kitti["train"]["epochs"] == 500 and kitti["train"]["lr"] == 2e-4 and len(kitti["data"]["train"]) == 2


# --------------------------------------------------------------------------------- processes and signals

def test_sigterm_checkpoints_exits_zero_and_resumes(tmp_path):
    recipe = tiny_recipe(tmp_path, steps=500, val_every=1000, ckpt_every=1000)
    out = tmp_path / "sig"
    cmd = [sys.executable, "-m", "lightstereo", "train", "--config", str(recipe), "--out", str(out), "--no-progress"]
    proc = subprocess.Popen(cmd, env=ENV, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            log = out / "log.jsonl"
            if log.exists() and len(log.read_text().splitlines()) >= 2:
                break
            time.sleep(0.2)
        else:
            pytest.fail("training did not start")
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr
    assert "stopped at step" in stdout and "SIGTERM" in stdout
    ckpt = out / "checkpoints" / "last.ckpt"
    state = load_training_checkpoint(ckpt)
    assert 2 <= state["step"] < 500
    assert lightstereo.load_model(ckpt).config.max_disp == 32
    # The run continues from there.
    assert cli_main(["train", "--config", str(recipe), "--out", str(out), "--no-progress", "--resume", "auto",
                     "--set", f"train.stop_at_step={state['step'] + 2}"]) == 0
    steps = [r["step"] for r in read_jsonl(out / "log.jsonl")]
    assert steps == list(range(1, state["step"] + 3))


def test_torchrun_two_cpu_processes_hold_identical_weights(tmp_path):
    recipe = tiny_recipe(tmp_path, steps=3, val_every=3, save_rank_hashes=True)
    out = tmp_path / "ddp"
    torchrun = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2"]
    cmd = torchrun + ["-m", "lightstereo", "train", "--config", str(recipe), "--out", str(out), "--no-progress"]
    res = subprocess.run(cmd, env=ENV, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    h0, h1 = (out / "rank0.sha256").read_text(), (out / "rank1.sha256").read_text()
    assert h0 == h1
    state = load_training_checkpoint(out / "checkpoints" / "last.ckpt")
    assert state["world_size"] == 2 and state["step"] == 3
    saved = lightstereo.load_model(out / "checkpoints" / "last.ckpt")
    assert state_dict_hash(saved) + "\n" == h0
    assert res.stdout.count("done:") == 1  # rank 0 alone reports and logs
    assert [r["step"] for r in read_jsonl(out / "log.jsonl")] == [1, 2, 3]
    # Each step consumed a global batch of 2 x 2 samples.
    logs = read_jsonl(out / "log.jsonl")
    assert logs[-1]["epoch"] == 1  # 8 samples / 4 per step = 2 steps per epoch
