"""Supervised child processes: :class:`Child` (one process and how to restart it) and
:class:`Supervisor` (starts children, starts again those that exit, stops them).

* Every child is started in a process group of its own and dies with the supervising process
  (``PR_SET_PDEATHSIG``, :func:`store.processes.die_with_parent`): start children from the main
  thread, whose end the kernel watches.
* A child that exits is started again (0.5 s, doubling to 10 s while it keeps failing), with a
  log line; its ``on_exit`` runs first (serve releases a dead worker's job there at once instead
  of after rq's 60 s of grace).
"""

from __future__ import annotations

import logging
import os
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from store.processes import die_with_parent

log = logging.getLogger("shapespectra.serve")

FIRST_RESTART_SECONDS = 0.5
LAST_RESTART_SECONDS = 10.0
STEADY_SECONDS = 10.0
"""A child up this long counts as healthy again: its next restart waits the first delay."""


@dataclass
class Child:
    """A supervised process."""

    name: str
    argv: list[str]
    env: dict[str, str] | None = None
    on_exit: Callable[[Child, int], None] | None = None
    """Called with the child and the pid of the process that ended (before the restart)."""
    pass_fds: tuple[int, ...] = ()
    """File descriptors the child inherits (an API process's listening socket)."""
    proc: subprocess.Popen | None = None
    started: float = 0.0
    delay: float = FIRST_RESTART_SECONDS
    restart_at: float | None = None


@dataclass
class Supervisor:
    """Starts children, restarts those that exit, stops them all; call :meth:`poll` from the main thread."""

    children: list[Child] = field(default_factory=list)

    def start(self, child: Child) -> Child:
        parent = os.getpid()
        child.proc = subprocess.Popen(
            child.argv,
            env=child.env,
            process_group=0,
            preexec_fn=lambda: die_with_parent(parent),
            pass_fds=child.pass_fds,
        )
        child.started = time.monotonic()
        child.restart_at = None
        if child not in self.children:
            self.children.append(child)
        return child

    def poll(self) -> None:
        """Notice children that exited, and start again those whose delay has passed."""
        now = time.monotonic()
        for child in self.children:
            if child.restart_at is None and child.proc.poll() is not None:
                code = child.proc.returncode
                how = f"signal {-code}" if code < 0 else f"code {code}"
                if now - child.started > STEADY_SECONDS:
                    child.delay = FIRST_RESTART_SECONDS
                log.warning(
                    "serve: %s (pid %d) exited with %s; starting it again in %.1f s",
                    child.name,
                    child.proc.pid,
                    how,
                    child.delay,
                )
                if child.on_exit is not None:
                    try:
                        child.on_exit(child, child.proc.pid)
                    except Exception as exc:  # Redis may be the one that is down
                        log.warning("serve: after %s exited: %s", child.name, exc)
                child.restart_at = now + child.delay
                child.delay = min(2 * child.delay, LAST_RESTART_SECONDS)
            elif child.restart_at is not None and now >= child.restart_at:
                self.start(child)
                log.warning("serve: %s started again (pid %d)", child.name, child.proc.pid)

    def stop(self, children: list[Child], timeout: float) -> None:
        """SIGTERM ``children``, then SIGKILL what is left after ``timeout`` seconds."""
        running = [c for c in children if c.proc is not None and c.proc.poll() is None]
        for child in running:
            child.proc.terminate()
        deadline = time.monotonic() + timeout
        for child in running:
            try:
                child.proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                child.proc.kill()
                child.proc.wait()
        for child in children:
            child.restart_at = None
