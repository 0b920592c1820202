"""Process plumbing shared by ``shapespectra serve`` (the supervisor), the workers and the API's
upload readers: children that die with their parent, and whether a process is alive."""

from __future__ import annotations

import ctypes
import os
import signal
import sys

_PR_SET_PDEATHSIG = 1
_libc = ctypes.CDLL(None, use_errno=True) if sys.platform == "linux" else None


def die_with_parent(parent_pid: int | None = None, sig: int = signal.SIGKILL) -> None:
    """Have the kernel send ``sig`` to this process when its parent ends (Linux; nothing elsewhere).

    Call it in the child (a ``preexec_fn``, or first thing after ``fork``). ``parent_pid`` is
    the parent it should outlive no further: if that parent is already gone by now, the signal
    comes at once. The kernel watches the *thread* that started the child, so start children from
    a thread that lives as long as the parent (the main thread).
    """
    if _libc is None:
        return
    _libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0)
    if parent_pid is not None and os.getppid() != parent_pid:
        os.kill(os.getpid(), sig)


def alive(pid: int) -> bool:
    """Whether a process with ``pid`` exists (a zombie counts as gone)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            return True
        return True


def exit_with_parent(parent_pid: int, interval: float = 1.0) -> None:
    """Exit this process (within ``interval`` seconds) once its parent ``parent_pid`` is gone.

    For children that a short-lived thread of the parent may start (a process pool's workers),
    where :func:`die_with_parent`, which watches the starting thread, would end them too early.
    """
    import threading
    import time

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(interval)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()
