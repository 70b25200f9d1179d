"""The OpenVINO runtime shared by every part of the package (backends, export checks, profiling)."""
from __future__ import annotations

import threading

_OPENVINO_CORE = None
_OPENVINO_CORE_LOCK = threading.Lock()


def openvino_core():
    """The process's one ``openvino.Core``, created on first use and kept until the process ends.

    OpenVINO's CPU plugin points the calling thread's alternate signal stack at memory of its own when a
    Core first loads it, and a Core that goes away can leave the stack pointing at memory already freed.
    Every Python signal handler runs on that stack, so the next Ctrl-C, SIGTERM or SIGCHLD (a child process
    exiting, with torch's DataLoader handler) then killed the process with SIGSEGV. With one Core that is
    never freed, the plugin and its stack live as long as the process (and the plugin loads once).
    """
    global _OPENVINO_CORE
    with _OPENVINO_CORE_LOCK:
        if _OPENVINO_CORE is None:
            import openvino as ov

            _OPENVINO_CORE = ov.Core()
        return _OPENVINO_CORE
