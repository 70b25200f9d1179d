"""Stop signals during training: a second SIGINT / SIGTERM ends the process at once.

(The first signal finishing its step and writing a checkpoint is tested in test_train.py.)
"""
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from lightstereo.train.signals import StopFlag

REPO = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(REPO / "src")}

# Runs `lightstereo train` with a loss that sleeps for two minutes: a step that never seems to end. In
# "native" mode the main thread first blocks the stop signals, as a thread stuck in a native call would
# behave: the signals still arrive, but Python's handlers never get to run.
SLOW_TRAIN = """
import signal, sys, time
import lightstereo.losses as losses
from lightstereo.cli import main

real, mode = losses.lightstereo_loss, sys.argv[1]

def slow_loss(*args, **kwargs):
    if mode == "native":
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    print("slow step", flush=True)
    time.sleep(120)
    return real(*args, **kwargs)

losses.lightstereo_loss = slow_loss
sys.exit(main(sys.argv[2:]))
"""


def _recipe(tmp_path: Path) -> Path:
    recipe = {
        "model": {"name": "lightstereo_s", "max_disp": 32},
        "data": {"train": {"name": "synthetic", "options": {"num_samples": 4, "height": 64, "width": 128}},
                 "num_workers": 0, "augment": {"crop": [64, 128]}},
        "train": {"batch_size": 1, "steps": 3, "device": "cpu", "threads": 1, "tensorboard": False},
    }
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(recipe))
    return path


def _wait_for_line(proc: subprocess.Popen, text: str, timeout: float) -> None:
    deadline, seen = time.monotonic() + timeout, ""
    while time.monotonic() < deadline and proc.poll() is None:
        ready, _, _ = select.select([proc.stdout], [], [], 0.5)
        if ready:
            seen += os.read(proc.stdout.fileno(), 4096).decode(errors="replace")
            if text in seen:
                return
    pytest.fail(f"never printed {text!r} (exit {proc.poll()}): {seen[-2000:]}")


@pytest.mark.parametrize("mode, sig", [("python", signal.SIGTERM), ("native", signal.SIGINT)])
def test_second_signal_during_a_slow_step_exits_at_once(tmp_path, mode, sig):
    out = tmp_path / "run"
    cmd = [sys.executable, "-c", SLOW_TRAIN, mode, "train", "--config", str(_recipe(tmp_path)), "--out", str(out),
           "--no-progress"]
    proc = subprocess.Popen(cmd, env=ENV, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        _wait_for_line(proc, "slow step", timeout=120)
        proc.send_signal(sig)
        time.sleep(1.0)
        assert proc.poll() is None, "the first signal must let the step finish, not end the process"
        sent = time.monotonic()
        proc.send_signal(sig)
        proc.wait(timeout=20)
        waited = time.monotonic() - sent
        stderr = proc.stderr.read().decode(errors="replace")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 128 + sig, stderr[-2000:]
    assert waited < 10  # the step itself would have slept for two minutes
    assert f"{sig.name}: finishing this step" in stderr and f"second {sig.name}: exiting at once" in stderr
    assert not (out / "checkpoints" / "last.ckpt").exists()  # the interrupted step was never saved


def test_stop_flag_takes_the_first_signal_and_gives_the_handlers_back():
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    flag = StopFlag(announce=False)
    flag.install()
    try:
        assert signal.getsignal(signal.SIGTERM) == flag._handler
        os.kill(os.getpid(), signal.SIGTERM)
        deadline = time.monotonic() + 5
        while not flag.requested and time.monotonic() < deadline:
            time.sleep(0.01)
        assert flag.requested and flag.signal_name == "SIGTERM"
    finally:
        flag.restore()
    assert {s: signal.getsignal(s) for s in before} == before
    assert signal.set_wakeup_fd(-1) == -1  # the wakeup fd went back to none
    assert flag._watcher is None
