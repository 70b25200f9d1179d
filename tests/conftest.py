"""Suite-wide guards."""
from __future__ import annotations

import signal

import pytest


@pytest.fixture(autouse=True)
def _sigchld_handler_restored():
    # torch's DataLoader sets a SIGCHLD handler for its workers the first time a loader with workers
    # starts in a process, and never removes it; in a pytest worker that has also loaded OpenVINO, the
    # next child process to exit (a torchrun, an export subprocess) then crashed the whole worker with
    # SIGSEGV. Every test gets the handler back as it found it.
    before = signal.getsignal(signal.SIGCHLD)
    yield
    if signal.getsignal(signal.SIGCHLD) is not before:
        signal.signal(signal.SIGCHLD, before)
