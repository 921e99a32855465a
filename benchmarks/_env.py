"""Benchmark process environment: single-threaded BLAS, versions, timing helpers.

Imported first by :mod:`run` so that the thread variables are set before
numpy is imported anywhere in the process.
"""

from __future__ import annotations

import os

THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS")
for _var in THREAD_VARS:
    os.environ[_var] = "1"

import platform  # noqa: E402
import resource  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import time  # noqa: E402
from importlib import metadata  # noqa: E402


def environment() -> dict:
    """Versions, threads and machine of this run (recorded in the JSON)."""
    versions = {}
    for pkg in ("symflex", "sympy", "casadi", "numpy", "scipy", "pydy", "cython", "exudyn"):
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = None
    try:
        gcc = subprocess.run(["gcc", "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    except (OSError, IndexError):
        gcc = None
    return {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "threads": {v: os.environ.get(v) for v in THREAD_VARS},
        "gcc": gcc,
        "versions": versions,
    }


def median_times(fn, repeat: int) -> tuple[float, float, object]:
    """Median wall time and median CPU time of ``repeat`` calls of ``fn()``, and the last result.

    Wall time: ``time.perf_counter``. CPU time: ``time.process_time``, the CPU
    time of this process (all its threads; the benchmarks' calls run in this
    process on one thread: BLAS, Exudyn and CasADi single-threaded): on a
    machine shared with other work the time the process spends descheduled
    does not count, so it is the figure the parts compare. The median, not
    the minimum: robust to a slow outlier without rewarding a lucky run.
    """
    walls, cpus, result = [], [], None
    for _ in range(max(1, int(repeat))):
        w0, c0 = time.perf_counter(), time.process_time()
        result = fn()
        cpus.append(time.process_time() - c0)
        walls.append(time.perf_counter() - w0)
    return statistics.median(walls), statistics.median(cpus), result


def cpu_seconds() -> float:
    """CPU seconds (user + system) used so far by this process and its waited-for children.

    The children are the compilers the pipelines run (gcc, PyDy's Cython
    build): their CPU time counts once they have finished.
    """
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def cell(value, fmt: str = "{:.3g}") -> str:
    """A table cell of the benchmark reports: ``value`` in ``fmt``, ``-`` where there is none."""
    return "-" if value is None else fmt.format(value)
