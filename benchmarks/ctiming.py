r"""The one C timing harness of the benchmarks: seconds per call of compiled model functions.

Every part that reports the cost of one evaluation of a generated function
(derivation: ``M``, ``h``, ``energy``; overhead: the IDAS residual and
iteration matrix, the dopri5 library's functions) measures it here, the
same way:

* the functions are exported with :func:`symflex.numeric.codegen.generate_c`
  and compiled with :func:`~symflex.numeric.codegen.compile_shared` at its
  default flags (what ``simulate`` and ``symflex generate`` compile), or the
  caller's library is used as it is;
* ``ctiming.c`` loads the library with ``dlopen``, fills the inputs with
  the given values (the same at every call; outputs are not fed back), calls
  the function once, then runs warm-up batches of :math:`n = 1, 2, 4, \dots`
  calls until one batch lasts at least ``batch_s`` (default 0.02 s);
* it then times ``batches`` (default 7) batches of those :math:`n` calls
  on the calling thread's CPU clock, ``clock_gettime(CLOCK_THREAD_CPUTIME_ID)``:

.. math:: t_\text{call} = \operatorname{median}_b \frac{T_b}{n}
          \quad(\text{also reported: } \min_b T_b / n).

CPU time, not wall time: on a machine shared with other work the time the
process spends descheduled would otherwise inflate every batch (a 20 ms
batch is preempted often at a load of 10 on 2 cores, a 1 ms simulation
rarely), and what the parts want is the cost of the evaluation itself. The
median, not the minimum: robust to a slow batch (caches flushed by other
processes) without rewarding a lucky one.
"""

from __future__ import annotations

import atexit
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "ctiming.c"
BATCH_S = 0.02
BATCHES = 7

_built: dict[str, Path] = {}


@dataclass(frozen=True)
class CallTime:
    """Seconds per call of one function (see the module docstring).

    Attributes
    ----------
    median_s, min_s : float
        Median and smallest batch time over the batch size.
    calls : int
        Calls per batch.
    batches : int
    value : float
        The first nonzero of the first output: what the calls computed.
    """

    median_s: float
    min_s: float
    calls: int
    batches: int
    value: float


def harness() -> Path:
    """The compiled ``ctiming`` executable (built once per process, removed at exit)."""
    if "exe" not in _built:
        folder = Path(tempfile.mkdtemp(prefix="symflex-ctiming-"))
        atexit.register(shutil.rmtree, folder, True)
        exe = folder / "ctiming"
        subprocess.run(["gcc", "-O2", "-o", str(exe), str(SOURCE), "-ldl"], check=True, capture_output=True,
                       text=True)
        _built["exe"] = exe
    return _built["exe"]


def time_call(library: Path, function: str, inputs: Sequence, *, batch_s: float = BATCH_S,
              batches: int = BATCHES) -> CallTime:
    """Seconds per call of ``function`` in the shared ``library``.

    Parameters
    ----------
    library : Path
        A shared library with CasADi's C API for ``function``.
    function : str
        The exported name.
    inputs : sequence of array_like
        The nonzeros of every input in order (scalars for scalar inputs).
    batch_s, batches
        Least duration of a batch and the number of batches timed.
    """
    values = np.concatenate([np.atleast_1d(np.asarray(v, float)).ravel() for v in inputs]) if len(inputs) \
        else np.zeros(0)
    with tempfile.NamedTemporaryFile(prefix="symflex-ctiming-", suffix=".bin") as fh:
        fh.write(values.astype(np.float64).tobytes())
        fh.flush()
        done = subprocess.run([str(harness()), str(library), function, fh.name, repr(float(batch_s)), str(batches)],
                              capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"ctiming {function}: {done.stderr.strip()}")
    median, smallest, calls, value = done.stdout.split()
    return CallTime(float(median), float(smallest), int(calls), int(batches), float(value))


def compile_functions(functions: Sequence, folder: Path, name: str) -> Path:
    """Export ``functions`` as ``<folder>/<name>.c`` and compile it at the default flags; the library."""
    from symflex.numeric.codegen import compile_shared, generate_c

    code = generate_c(functions, folder, name=name)
    library = folder / f"{name}.so"
    compile_shared(code.c_path, library)
    return library


def time_functions(functions: Sequence, inputs: Mapping[str, Sequence], *, name: str = "sfx_timed",
                   **options) -> dict[str, CallTime]:
    """Compile ``functions`` into one library and time each with its ``inputs[function name]``.

    ``options`` go to :func:`time_call`.
    """
    missing = [f.name() for f in functions if f.name() not in inputs]
    if missing:
        raise ValueError(f"no inputs for {', '.join(missing)}")
    with tempfile.TemporaryDirectory(prefix="symflex-ctiming-") as tmp:
        library = compile_functions(functions, Path(tmp), name)
        return {f.name(): time_call(library, f.name(), inputs[f.name()], **options) for f in functions}
