r"""IDAS on compiled C: the DAE right-hand side and its Jacobian as a shared library.

The semi-explicit DAE of :func:`~symflex.simulate.formulation.build_dae`,

.. math:: \dot x = f(t, x, z, u, p), \qquad 0 = a(t, x, z, u, p),

is written as one CasADi function with the integrator's standard inputs
``(t, x, z, p, u)`` (its ``p`` is the DAE's ``(u, p)``, the inputs held over a call; the
integrator's own piecewise-constant ``u`` is not used) and outputs ``(ode, alg, quad, zero)``, generated to C
together with its Jacobian ``jac_<name>`` (so IDAS gets exact derivatives
from the compiled code too), compiled once with gcc and loaded with
``casadi.external``. The library is cached under a name derived from the
SHA-256 of the C source: the same model is compiled once per machine, and a
changed model can never pick up a stale library.

Beside each library its own SHA-256 is kept (``<library>.sha256``), checked
before every load (:func:`cached_library`): a truncated or overwritten
library would otherwise fail to load at best and at worst map pages past the
end of the file and end the process with ``SIGBUS``. A library whose
checksum does not match is compiled again, with a
:class:`~symflex.errors.CacheWarning`.
"""

from __future__ import annotations

import hashlib
import os
import warnings
from pathlib import Path
from typing import Callable, TypeVar

import casadi

from symflex.atomic import write_files_atomically, write_text
from symflex.errors import CacheWarning, SymflexError
from symflex.numeric.codegen import compile_shared, fast_helpers, load_external, optimisation_flags, render_c
from symflex.simulate.formulation import Dae

__all__ = ["compiled_dae_function", "cache_directory", "cached_library"]

T = TypeVar("T")

# Loaded libraries of this process, keyed by the serialized oracle: rendering the C and its
# Jacobian to find the cache file costs ~50 ms per simulate call on the slider crank (more than the
# integration at 1e-4), serializing the SX function ~1.5 ms. Equal serializations are equal functions.
_LOADED: dict[str, casadi.Function] = {}


def cache_directory() -> Path:
    """Where compiled DAE libraries are kept: ``$SYMFLEX_CACHE`` or ``~/.cache/symflex``."""
    root = os.environ.get("SYMFLEX_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "symflex")
    return Path(root)


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def cached_library(so_path: Path, build: Callable[[], None], load: Callable[[Path], T]) -> T:
    """Load the cached library ``so_path``, compiling it first when it is missing or damaged.

    Parameters
    ----------
    so_path : Path
        The library; its checksum is kept in ``<so_path>.sha256``.
    build : callable
        Writes the sources and compiles them into ``so_path`` (atomically).
    load : callable
        Loads ``so_path``; may raise :class:`~symflex.errors.SymflexError`,
        ``OSError`` or ``AttributeError`` (a missing symbol) for a library that
        is not what was built.

    Returns
    -------
    The value of ``load(so_path)``.

    Notes
    -----
    A library without a checksum file (from an older symflex, or a build
    interrupted between the two renames) is compiled again without a
    warning; one whose checksum does not match, or that does not load, with
    a :class:`~symflex.errors.CacheWarning`. The dynamic loader keeps a
    library it loaded by path for the life of the process, but a failed
    load keeps nothing, so the rebuilt file at the same path is read anew.
    """
    digest = so_path.with_name(so_path.name + ".sha256")
    problem = None
    if so_path.is_file() and digest.is_file():
        if digest.read_text().strip() != _sha256(so_path):
            problem = "its checksum does not match (truncated or overwritten)"
        else:
            try:
                return load(so_path)
            except (SymflexError, OSError, AttributeError) as exc:
                reason = exc.message if isinstance(exc, SymflexError) else str(exc)
                problem = f"it does not load ({' '.join(reason.split())})"
    if problem:
        warnings.warn(f"{so_path}: damaged compiled-library cache entry: {problem}; compiling it again",
                      CacheWarning, stacklevel=3)
    so_path.parent.mkdir(parents=True, exist_ok=True)
    build()
    write_text(digest, _sha256(so_path) + "\n")
    return load(so_path)


def _oracle(dae: Dae, name: str) -> casadi.Function:
    """The DAE with the integrator's inputs and outputs; ``p`` is declared not differentiable.

    IDAS needs the Jacobian in ``x`` and ``z`` only; the blocks with respect to
    ``p`` were about half of the generated Jacobian's code and of gcc's time
    (double pendulum, 12 modes: 20k of 37k operations without stiffening).
    Sensitivities with respect to ``p`` are therefore not available from the
    compiled library (symflex computes none).
    """
    empty = casadi.SX(0, 1)
    return casadi.Function(name, [dae.t, dae.x, dae.z, dae.up, empty], [dae.ode, dae.alg, empty, empty],
                           casadi.dyn_in(), casadi.dyn_out(), {"is_diff_in": [True, True, True, False, True]})


def compiled_dae_function(dae: Dae, name: str = "symflex_dae", cache: Path | None = None,
                          flags: tuple[str, ...] | None = None) -> casadi.Function:
    """The DAE as a ``casadi.external`` function from compiled C (built once, cached).

    Parameters
    ----------
    dae : Dae
    name : str
        C symbol of the function (its Jacobian is ``jac_<name>``).
    cache : Path, optional
        Directory of the libraries (default :func:`cache_directory`).
    flags : tuple of str, optional
        gcc flags; default ``optimisation_flags(source) + ("-fPIC", "-shared")``:
        ``-O2``, or ``-O1 -ftree-vectorize`` for a source with a very long
        function (:func:`symflex.numeric.codegen.optimisation_flags`).

    Returns
    -------
    casadi.Function
        With inputs ``(t, x, z, p, u)`` and outputs ``(ode, alg, quad, zero)``,
        ready for ``casadi.integrator(..., "idas", fn, ...)``.
    """
    oracle = _oracle(dae, name)
    folder_root = cache or cache_directory()
    # The default flags are a function of the source, hence of the oracle: "auto" is a complete key.
    key = hashlib.sha256("\0".join((oracle.serialize(), name, "auto" if flags is None else " ".join(flags),
                                     str(folder_root))).encode()).hexdigest()
    if key in _LOADED:
        return _LOADED[key]
    files = render_c([oracle, oracle.jacobian()], name=name)
    source = files[f"{name}.c"]
    if flags is None:
        flags = (*optimisation_flags(source), "-fPIC", "-shared")
    source = fast_helpers(source)
    digest = hashlib.sha256(source + " ".join(flags).encode()).hexdigest()[:20]
    folder = folder_root / digest
    so_path = folder / f"{name}.so"

    def build() -> None:
        c_path = folder / f"{name}.c"
        write_files_atomically({c_path: source})
        compile_shared(c_path, so_path, flags)

    _LOADED[key] = cached_library(so_path, build, lambda path: load_external(name, path))
    return _LOADED[key]
