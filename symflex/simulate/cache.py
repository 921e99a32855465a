"""Per-model reuse of the numeric setup of :func:`~symflex.simulate.run.simulate`.

Building CasADi Functions (consistency solver, sample projection, output
sampling, residuals), mapping them over the output grid and constructing the
IDAS integrator cost more than the integration of a short run (measured on
the slider crank, 29 ms per call: 12 ms of it setup). None of it depends on
the initial values or the call, only on the model and the settings, so it is
built once per model and reused on later calls:

- :class:`ModelSetup` (one per model object): the validated model, its
  :class:`~symflex.simulate.initial.ConsistencySolver`, the output-grid maps
  of the sampling functions (per grid size) and the DAEs per formulation;
- :class:`DaeSetup` (one per formulation and Baumgarte rates): the DAE, its
  ``ode`` function, the compiled oracle, and the IDAS integrators keyed by
  everything :func:`~symflex.simulate.integrate.integrate_dae` builds them
  from (times, tolerances, options, initial state derivative).

The setup is keyed by ``id(model)`` and holds the model only through a
:mod:`weakref`: an entry dies with its model, and a new model that happens
to get the same id can never pick up the old setup (the weak reference must
resolve to the very object asked about). :class:`~symflex.numeric.model.CasadiModel`
cannot be a :class:`weakref.WeakKeyDictionary` key: the frozen dataclass
hashes its fields, and the ``outputs`` dict is unhashable.
"""

from __future__ import annotations

import weakref
from collections import OrderedDict
from typing import Any, Callable, Hashable

import casadi

from symflex.simulate.compiled import compiled_dae_function
from symflex.simulate.explicit import ExplicitLibrary, explicit_library
from symflex.simulate.formulation import Dae, Formulation, build_dae
from symflex.simulate.initial import ConsistencySolver
from symflex.simulate.inputs import held_model
from symflex.numeric.model import CasadiModel, validate_model

__all__ = ["Bounded", "DaeSetup", "ModelSetup", "model_setup", "clear"]

# Distinct grid sizes / integrators kept per model; older ones are rebuilt when asked for again.
_KEEP = 8


class Bounded(OrderedDict):
    """A mapping that forgets its least recently used entries beyond ``size``."""

    def __init__(self, size: int = _KEEP):
        super().__init__()
        self.size = int(size)

    def __setitem__(self, key: Hashable, value: Any) -> None:
        super().__setitem__(key, value)
        self.move_to_end(key)
        while len(self) > self.size:
            self.popitem(last=False)

    def get_or_build(self, key: Hashable, build: Callable[[], Any]) -> Any:
        """The value under ``key``, built by ``build()`` on the first request."""
        if key in self:
            self.move_to_end(key)
            return self[key]
        value = build()
        self[key] = value
        return value


class DaeSetup:
    """The DAE of one (model, formulation, Baumgarte rates) and its reusable functions."""

    def __init__(self, model: CasadiModel, formulation: Formulation, baumgarte: tuple[float, float]):
        self.dae: Dae = build_dae(model, formulation, baumgarte)
        self.name = model.name
        # Integrators and the ode function, filled by integrate_dae (see its ``reuse``).
        self.reuse = {False: Bounded(), True: Bounded()}
        self._oracle: casadi.Function | None = None

    def oracle(self) -> casadi.Function:
        """The compiled DAE (see :func:`~symflex.simulate.compiled.compiled_dae_function`), loaded once."""
        if self._oracle is None:
            self._oracle = compiled_dae_function(self.dae, f"{self.name}_dae")
        return self._oracle


class ModelSetup:
    """Everything :func:`~symflex.simulate.run.simulate` builds from one model.

    Parameters
    ----------
    model : CasadiModel
        Validated model.

    Attributes
    ----------
    source : CasadiModel
        ``model``.
    model : CasadiModel
        Its held form (:func:`~symflex.simulate.inputs.held_model`), which
        every integrator, solver and sampling function is built from: its
        input vector is the held values ``(u_k, t_k)`` (``model`` itself
        without inputs).
    """

    def __init__(self, model: CasadiModel):
        self.source = model
        model = held_model(model)
        self.model = model
        self.solver = ConsistencySolver(model)
        self._base: dict[str, casadi.Function] = {}
        self._maps = Bounded(4 * _KEEP)
        self._daes = Bounded()
        self._explicit = None
        self._explicit_solver = None

    def explicit(self) -> ExplicitLibrary:
        """The compiled Dormand-Prince library of the model (see :mod:`symflex.simulate.explicit`), loaded once."""
        if self._explicit is None:
            self._explicit = explicit_library(self.model)
        return self._explicit

    def explicit_solver(self) -> ConsistencySolver:
        """:attr:`solver` evaluating ``g, G`` and ``gdot, G`` from the compiled dopri5 library (closed loops)."""
        if self._explicit_solver is None:
            evaluators = self.explicit().constraint_evaluators()
            self._explicit_solver = self.solver.with_evaluators(*evaluators) if evaluators else self.solver
        return self._explicit_solver

    def mapped(self, what: str, n: int, build: Callable[[], casadi.Function]) -> casadi.Function:
        """``build()`` (built once per ``what``) mapped over ``n`` samples (built once per ``n``)."""
        if what not in self._base:
            self._base[what] = build()
        return self._maps.get_or_build((what, int(n)), lambda: self._base[what].map(int(n)))

    def dae(self, formulation: Formulation, baumgarte: tuple[float, float]) -> DaeSetup:
        """The :class:`DaeSetup` of ``formulation`` (Baumgarte rates only matter for ``BAUMGARTE``)."""
        rates = tuple(float(c) for c in baumgarte) if formulation is Formulation.BAUMGARTE else ()
        return self._daes.get_or_build((formulation, rates),
                                       lambda: DaeSetup(self.model, formulation, baumgarte))


_SETUPS: dict[int, tuple[weakref.ref, ModelSetup]] = {}


def _forget(key: int, ref: weakref.ref) -> None:
    hit = _SETUPS.get(key)
    if hit is not None and hit[0] is ref:
        del _SETUPS[key]


def model_setup(model: CasadiModel) -> ModelSetup:
    """The :class:`ModelSetup` of ``model`` (validated and built on the first call for this object).

    Raises
    ------
    ModelError
        From :func:`~symflex.numeric.model.validate_model` for a malformed model.
    """
    key = id(model)
    hit = _SETUPS.get(key)
    if hit is not None and hit[0]() is model:
        return hit[1]
    setup = ModelSetup(validate_model(model))
    # The setup holds the validated copy, never ``model`` itself, so the entry
    # does not keep its own key alive.
    ref = weakref.ref(model, lambda r, key=key: _forget(key, r))
    _SETUPS[key] = (ref, setup)
    return setup


def clear() -> None:
    """Forget every cached setup (e.g. to measure the first-call cost)."""
    _SETUPS.clear()
