"""Ctrl-C and SIGTERM during training: the first stops cleanly, a second exits at once.

The first SIGINT / SIGTERM sets a flag: the loop finishes its step, writes a checkpoint and returns.
A second one ends the process at once, with exit status 128 + the signal number and no checkpoint, so a
very slow step or a native call that never returns cannot make the run unkillable by its user.

Python runs its signal handlers in the main thread between bytecodes, so a main thread stuck inside a
native call (seen: oneDNN generating a kernel forever) would never see the second signal. The signals
are therefore also counted by a watcher thread, woken through :func:`signal.set_wakeup_fd`, which the
interpreter's C-level handler writes the signal number to as soon as the signal arrives.
"""
from __future__ import annotations

import os
import signal
import socket
import threading
from typing import Any

_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_active_flags: list["StopFlag"] = []
_fork_hook_registered = False


def _exit_now(signum: int) -> None:
    name = signal.Signals(signum).name
    os.write(2, f"\nsecond {name}: exiting at once, without a checkpoint (the last one written stays; "
                f"continue with --resume auto)\n".encode())
    os._exit(128 + signum)


def _forget_wakeup_fd_in_child() -> None:
    # A forked data-loader worker inherits the wakeup fd; were it to take a Ctrl-C meant for the whole
    # process group before it ignores SIGINT, its byte would count as a second signal of the main process.
    if _active_flags:
        _active_flags.clear()
        try:
            signal.set_wakeup_fd(-1)
        except ValueError:  # not the main thread of the child
            pass


class StopFlag:
    """SIGINT / SIGTERM handling for the training loop (see the module docstring).

    Args:
        announce: write a line to stderr on the first signal saying what happens now (rank 0 only).
    """

    def __init__(self, announce: bool = True) -> None:
        self.requested = False
        self.signal_name = ""
        self.announce = announce
        self._previous: dict[int, Any] = {}
        self._previous_wakeup_fd = -1
        self._sockets: tuple[socket.socket, socket.socket] | None = None
        self._watcher: threading.Thread | None = None

    def _handler(self, signum, _frame) -> None:
        if self.requested:
            _exit_now(signum)
        self.requested = True
        self.signal_name = signal.Signals(signum).name

    def _watch(self, reader: socket.socket) -> None:
        seen = 0
        while True:
            try:
                data = reader.recv(256)
            except OSError:
                return
            if not data:  # restore() closed the other end
                return
            for signum in data:  # one byte per signal, any signal with a Python handler (SIGCHLD too)
                if signum not in _STOP_SIGNALS:
                    continue
                seen += 1
                if seen >= 2:
                    _exit_now(signum)
                if self.announce:
                    os.write(2, f"\n{signal.Signals(signum).name}: finishing this step and writing a checkpoint; "
                                f"send it again to exit at once\n".encode())

    def install(self) -> None:
        """Take over SIGINT and SIGTERM (only from the main thread; elsewhere nothing is installed)."""
        global _fork_hook_registered

        if threading.current_thread() is not threading.main_thread():
            return
        for sig in _STOP_SIGNALS:
            self._previous[sig] = signal.signal(sig, self._handler)
        reader, writer = socket.socketpair()
        writer.setblocking(False)
        self._sockets = (reader, writer)
        self._previous_wakeup_fd = signal.set_wakeup_fd(writer.fileno(), warn_on_full_buffer=False)
        if not _fork_hook_registered:
            os.register_at_fork(after_in_child=_forget_wakeup_fd_in_child)
            _fork_hook_registered = True
        _active_flags.append(self)
        self._watcher = threading.Thread(target=self._watch, args=(reader,), name="lightstereo-stop-signals",
                                         daemon=True)
        self._watcher.start()

    def restore(self) -> None:
        """Give SIGINT, SIGTERM and the wakeup fd back to what they were before :meth:`install`."""
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()
        if self._sockets is None:
            return
        signal.set_wakeup_fd(self._previous_wakeup_fd)
        if self in _active_flags:
            _active_flags.remove(self)
        reader, writer = self._sockets
        writer.close()  # the watcher's recv returns b"" and it ends
        if self._watcher is not None:
            self._watcher.join(timeout=5)
        reader.close()
        self._sockets, self._watcher = None, None


def current_sigchld_handler():
    """SIGCHLD's handler now (None off the main thread, where it cannot be put back)."""
    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.getsignal(signal.SIGCHLD)


def restore_sigchld_handler(previous) -> None:
    """Put back the SIGCHLD handler that was there before training.

    torch's DataLoader installs a SIGCHLD handler for its workers and never removes it; with OpenVINO
    loaded in the same process, the next child process to exit (any subprocess) then crashed the process
    with SIGSEGV: through OpenVINO's freed alternate signal stack, which
    :func:`lightstereo.ov_runtime.openvino_core` now prevents. A handler left behind is still wrong.
    """
    if previous is not None and signal.getsignal(signal.SIGCHLD) is not previous:
        signal.signal(signal.SIGCHLD, previous)
