"""What the benchmarks ran on: every table and JSON file names it."""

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
