r"""Memory limits: refuse a run that would not fit, before allocating it.

Every array a run keeps or passes through grows with the number of output
samples :math:`n` (states, multipliers, the parameter columns of the mapped
CasADi calls, projection matrices, energies, residuals and the sampled
outputs). :func:`run_memory_bytes` estimates the peak as

.. math::

    B = B_0 + 8\,n\,(c\,q + f), \qquad
    q = 2 n_y + n_z + n_p + n_{proj} + (2 n_g + 4) + n_{out} + 1,

with :math:`q` the doubles sampled per output time (:func:`doubles_per_sample`),
:math:`c`, :math:`f` measured per integrator (:data:`COPIES`,
:data:`FIXED`) and :math:`B_0` what any run allocates once (:data:`BASE_BYTES`).
:func:`check_memory` compares it with :func:`memory_limit`,
half of the available memory (``MemAvailable`` of ``/proc/meminfo``; the
environment variable ``SYMFLEX_MEMORY_LIMIT``, e.g. ``"4G"``, sets a fixed
cap instead), and raises a :class:`~symflex.errors.SimulationError` naming
the memory needed and the largest ``n_out`` that fits. Without the check,
``symflex simulate --n-out 100000000`` was killed by the kernel at 23.5 GB.
"""

from __future__ import annotations

import os
import re

import numpy as np

from symflex.errors import SimulationError, SymflexError
from symflex.units import format_bytes

__all__ = ["BASE_BYTES", "COPIES", "FIXED", "MEMORY_FRACTION", "ENV_LIMIT", "available_memory", "memory_limit",
           "doubles_per_sample", "sample_bytes", "run_memory_bytes", "check_memory", "format_bytes"]

#: Fraction of the available memory one run may plan to use (the rest: the derivation, the
#: interpreter, other processes).
MEMORY_FRACTION = 0.5
#: Environment variable with a fixed cap in bytes (suffixes k, M, G, T; powers of 1024).
ENV_LIMIT = "SYMFLEX_MEMORY_LIMIT"
#: Peak bytes of a run per sample are 8 (COPIES q + FIXED), fitted to the peak RSS growth
#: measured (VmHWM, after a warm-up run) with n = 1e5-4e5 samples, in doubles per sample
#: (measured | this estimate):
#: IDAS: double pendulum q=46: 319 | 361; with 10 points per beam q=106: 441 | 571;
#: slider crank q=161: 592 | 764; four-bar q=166: 624 | 781; Watt six-bar with 5 points
#: q=442: 1459 | 1747; spatial beam q=75: 313 | 463. About 7.5 copies of (x, z) while
#: CasADi's integrator hands the output grid back, and the maps of the sampling
#: functions over n keep ~50 doubles per sample.
#: dopri5: double pendulum q=43: 16 | 75; with 10 points q=103: 138 | 180; slider crank
#: with 10 points q=115: 152 | 201 (the loop writes into the arrays kept).
COPIES = {"idas": 3.5, "dopri5": 1.75}
FIXED = {"idas": 200.0, "dopri5": 0.0}
#: What a run allocates once whatever its length (the integrator and the maps built for its grid):
#: measured ~40 MB on the slider crank (peak 2.77e8 bytes at n = 5e4 against 9.40e8 at 2e5).
BASE_BYTES = 64 * 1024**2

_UNITS = {"": 1, "k": 1024, "m": 1024**2, "g": 1024**3, "t": 1024**4}


def _parse_bytes(text: str) -> int:
    m = re.fullmatch(r"\s*(\d+(?:\.\d*)?)\s*([kKmMgGtT]?)[bB]?\s*", text)
    if not m:
        raise SimulationError(f"{ENV_LIMIT}={text!r} is not a size", item=ENV_LIMIT,
                              fix="give bytes with an optional k, M, G or T suffix, e.g. 4G")
    return int(float(m.group(1)) * _UNITS[m.group(2).lower()])


def available_memory() -> int | None:
    """Memory available to a new allocation in bytes, or ``None`` when the system does not say.

    ``MemAvailable`` of ``/proc/meminfo`` (free memory plus what the kernel
    can reclaim from caches); otherwise the free pages of ``os.sysconf``.
    """
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):
        return None


def memory_limit() -> int | None:
    """The bytes a run may plan to use: ``$SYMFLEX_MEMORY_LIMIT``, else :data:`MEMORY_FRACTION` of
    :func:`available_memory` (``None``: unknown, no check)."""
    text = os.environ.get(ENV_LIMIT)
    if text:
        return _parse_bytes(text)
    avail = available_memory()
    return None if avail is None else int(MEMORY_FRACTION * avail)


def doubles_per_sample(model, *, integrator: str = "idas") -> int:
    r"""The doubles :math:`q` a run holds per output sample (see the module docstring).

    :math:`2 n_y` states; :math:`n_z` algebraic states (IDAS: accelerations,
    multipliers and the GGL multipliers, :math:`n_y + 2 n_g`; dopri5: the
    multipliers and two raw residuals, :math:`n_g + 2`); :math:`n_p` for the
    parameter column every mapped CasADi call takes per sample;
    :math:`n_{proj} = n_y^2 + 3 n_g n_y + n_g^2` for IDAS on closed loops
    (``M``, ``G``, :math:`M^{-1}G^T`, :math:`GM^{-1}G^T` per sample, in the
    sample projection and in the multipliers solved at the samples);
    :math:`2 n_g + 4` residuals, energy and kinetic energy; the entries of
    the sampled outputs; the time.
    """
    ny, ng, n_p = int(model.ny), int(model.ng), int(model.np)
    n_out = sum(int(v.numel()) for v in model.outputs.values())
    nz = ng + 2 if integrator == "dopri5" else ny + 2 * ng
    proj = ny * ny + 3 * ng * ny + ng * ng if (ng and integrator != "dopri5") else 0
    return 2 * ny + nz + n_p + proj + 2 * ng + 4 + n_out + 1


def sample_bytes(model, *, integrator: str = "idas") -> float:
    r"""Estimated bytes of a run per output (and integration) time: :math:`8\,(c\,q + f)`."""
    return 8.0 * (COPIES[integrator] * doubles_per_sample(model, integrator=integrator) + FIXED[integrator])


def run_memory_bytes(model, n_samples: int, *, integrator: str = "idas") -> int:
    r"""Estimated peak bytes of a run of ``model`` with ``n_samples`` output (and integration) times.

    .. math:: B = B_0 + 8\,n\,(c\,q + f) \quad (B_0 = \text{BASE\_BYTES},\ c = \text{COPIES},\
              f = \text{FIXED},\ q = \text{doubles\_per\_sample})
    """
    return int(BASE_BYTES + int(n_samples) * sample_bytes(model, integrator=integrator))


def check_memory(need: int, *, item: str, what: str, per_sample: float | None = None,
                 n_samples: int | None = None, error: type[SymflexError] = SimulationError,
                 setting: str = "--n-out, [simulation] n_out",
                 also: str = f"or fewer sampled points (--samples) or modes; {ENV_LIMIT} sets another limit") -> None:
    """Raise :class:`SimulationError` when ``need`` bytes exceed :func:`memory_limit`.

    Parameters
    ----------
    need : int
        Estimated bytes.
    item : str
        The setting at fault (``"n_out"``).
    what : str
        What would need the memory (``"501 outputs of 12 doubles"``).
    per_sample, n_samples : optional
        Bytes per sample and the samples asked for: the fix then names the
        largest count that fits.
    error : type
        The error raised (a study raises :class:`~symflex.errors.StudyError`).
    setting : str
        Where the number of output times is set (named in the fix).
    also : str
        Further advice of the fix.
    """
    limit = memory_limit()
    if limit is None or need <= limit:
        return
    source = (f"{ENV_LIMIT}" if os.environ.get(ENV_LIMIT)
              else f"{MEMORY_FRACTION:.0%} of the {format_bytes(available_memory() or 0)} available")
    advice = f"ask for fewer output times ({setting}), {also}"
    if per_sample and n_samples:
        # need - limit bytes too many, per_sample bytes per output time.
        fits = max(0, int(n_samples) - int(np.ceil((need - limit) / per_sample)))
        advice = f"ask for at most {fits} output times ({setting}), {also}"
    raise error(f"{what} would need about {format_bytes(need)}, more than the limit of "
                f"{format_bytes(limit)} ({source})", item=item, fix=advice)
