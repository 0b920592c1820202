"""What the benchmarks ran on (every table and JSON file names it), and what a process used."""

from __future__ import annotations

import os
import platform


def machine() -> dict:
    """CPU model, cores, memory, Python and the numeric libraries, and the sparse solver in use."""
    import numpy
    import scipy

    from shapespectra import solver

    cpu = platform.processor() or platform.machine()
    memory_gb = None
    try:
        with open("/proc/cpuinfo") as info:
            cpu = next((line.split(":", 1)[1].strip() for line in info if line.startswith("model name")), cpu)
        with open("/proc/meminfo") as info:
            memory_gb = round(
                int(next(line for line in info if line.startswith("MemTotal")).split()[1]) / 2**20, 1
            )
    except (OSError, StopIteration):
        pass
    return {
        "cpu": cpu,
        "cores": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "memory_gb": memory_gb,
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "solver": solver.default_backend(),
    }


def machine_line() -> str:
    m = machine()
    return (
        f"{m['cpu']}, {m['cores']} cores, {m['memory_gb']} GB; Python {m['python']}, numpy {m['numpy']}, "
        f"scipy {m['scipy']}, solver {m['solver']}"
    )


def memory_mb(pid: int) -> tuple[float, float]:
    """A Linux process's resident memory now and its peak so far (``VmRSS``, ``VmHWM``), MB.

    ``VmHWM`` starts afresh at ``exec``; ``getrusage``'s ``ru_maxrss`` does not, and a child
    started from a large process reports at least its parent's size.
    """
    fields = {}
    with open(f"/proc/{pid}/status") as status:
        for line in status:
            key, _, value = line.partition(":")
            fields[key] = value
    return int(fields["VmRSS"].split()[0]) / 1024, int(fields["VmHWM"].split()[0]) / 1024
