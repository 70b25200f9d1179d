"""Suite-wide guards."""
from __future__ import annotations

import importlib.util
import signal
import sys
from pathlib import Path

import pytest

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"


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
    """``load_script("error_breakdown")``: a script of ``scripts/`` imported as a module (registered in
    ``sys.modules``, so its dataclasses and pickling work)."""
    def load(name: str):
        spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
        return module
    return load
