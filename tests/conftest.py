"""Suite-wide guards."""
from __future__ import annotations

import importlib.util
import os
import signal
import sys
from pathlib import Path

import pytest

SCRIPTS = Path(__file__).resolve().parents[1] / "research" / "scripts"

# Under pytest-xdist (`make test` runs two workers on two cores) every worker's torch, OpenVINO and
# onnxruntime would otherwise start a thread per core: four or more busy threads on two cores, and
# spinning thread pools that wait on each other made single tests 3-10x slower (the suite took 8 min
# on 2 AVX2 cores, 5 min 50 s like this). One thread per worker; torch is not imported yet here.
if "PYTEST_XDIST_WORKER" in os.environ:
    os.environ.setdefault("OMP_NUM_THREADS", "1")


@pytest.fixture(autouse=True)
def _sigchld_handler_restored():
    # torch's DataLoader sets a SIGCHLD handler for its workers the first time a loader with workers
    # starts in a process, and never removes it; in a pytest worker that has also loaded OpenVINO, the
    # next child process to exit (a torchrun, an export subprocess) then crashed the whole worker with
    # SIGSEGV (the cause was OpenVINO's freed signal stack, see ov_runtime.openvino_core; this guard stays
    # as hygiene). Every test gets the handler back as it found it.
    before = signal.getsignal(signal.SIGCHLD)
    yield
    if signal.getsignal(signal.SIGCHLD) is not before:
        signal.signal(signal.SIGCHLD, before)


@pytest.fixture(scope="session")
def load_script():
    """``load_script("error_breakdown")``: a script of ``research/scripts/`` imported as a module
    (registered in ``sys.modules``, so its dataclasses and pickling work)."""
    def load(name: str):
        spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
        return module
    return load
