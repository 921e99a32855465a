"""Sampled simulation results and their files."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np
from scipy.interpolate import CubicSpline

from symflex.atomic import atomic_open

__all__ = ["Trajectory"]

_FORMAT = "symflex-trajectory-1"


def _cumulative_integral(t: np.ndarray, f: np.ndarray) -> np.ndarray:
    """:math:`\\int_{t_0}^{t_k} f\\,dt` at every sample of the cubic spline through ``(t, f)`` (not-a-knot)."""
    if t.size < 2:
        return np.zeros(t.size)
    w = CubicSpline(t, f).antiderivative()(t)
    return w - w[0]


def _json_safe(value: Any) -> Any:
    """Stats values as plain JSON types (numpy scalars to Python, NaN to None)."""
    if isinstance(value, Mapping):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if np.isfinite(value) else None
    return value if isinstance(value, (str, type(None))) else str(value)


@dataclass(frozen=True)
class Trajectory:
    """A simulation sampled on its output grid.

    Attributes
    ----------
    name : str
        Model name.
    coordinate_names : tuple of str
        Names of the entries of ``y``.
    t : numpy.ndarray
        Output times, shape ``(n,)``.
    y, yd : numpy.ndarray
        Coordinates and speeds, shape ``(n, ny)``.
    lam : numpy.ndarray
        Multipliers of ``M ydd = h + G^T lam``, shape ``(n, ng)``.
    position_residual, velocity_residual : numpy.ndarray
        :math:`\\max_i |g_i|` and :math:`\\max_i |(G \\dot y + g_t)_i|` per time, shape ``(n,)``,
        of the samples in ``y``, ``yd`` (projected when ``projected``).
    energy, kinetic : numpy.ndarray
        Total mechanical energy :math:`E` and kinetic energy
        :math:`T = \\tfrac12 \\dot y^T M \\dot y` per time.
    outputs : Mapping[str, numpy.ndarray]
        The model's extra outputs, each of shape ``(n, k)``.
    stats : Mapping[str, Any]
        Integrator statistics (see :class:`~symflex.simulate.integrate.IntegrationResult`).
    wall_s : float
        Wall time of the simulation in seconds.
    formulation : str
        Formulation used (``"ggl"``, ``"baumgarte"``; ``"index1"`` for dopri5).
    projected : bool
        The samples were projected onto the constraints
        (:func:`~symflex.simulate.projection.project_samples`, or in C by dopri5).
    position_residual_raw, velocity_residual_raw : numpy.ndarray
        The residuals of the integrator's interpolated samples before the
        projection (empty when not projected: then they are the residuals
        above); dopri5's velocity residual is taken after the position step.
    constraint_power : numpy.ndarray
        Power of the constraint reactions :math:`P = -\\lambda^T g_t` per time
        (:func:`~symflex.simulate.sampling.constraint_power_function`: the
        drivers' power); empty when no constraint depends on time (then it is zero).
    nonconservative : tuple of str
        The model's items whose work is neither in ``energy`` nor in
        ``constraint_power`` (dampers, applied forces); the energy balance
        does not apply when there are any.
    """

    name: str
    coordinate_names: tuple[str, ...]
    t: np.ndarray
    y: np.ndarray
    yd: np.ndarray
    lam: np.ndarray
    position_residual: np.ndarray
    velocity_residual: np.ndarray
    energy: np.ndarray
    kinetic: np.ndarray
    outputs: Mapping[str, np.ndarray] = field(default_factory=dict)
    stats: Mapping[str, Any] = field(default_factory=dict)
    wall_s: float = 0.0
    formulation: str = ""
    projected: bool = False
    position_residual_raw: np.ndarray = field(default_factory=lambda: np.empty(0))
    velocity_residual_raw: np.ndarray = field(default_factory=lambda: np.empty(0))
    constraint_power: np.ndarray = field(default_factory=lambda: np.empty(0))
    nonconservative: tuple[str, ...] = ()

    @property
    def max_constraint_residual(self) -> float:
        """Largest position constraint residual :math:`\\max_{t,i} |g_i|` (the drift)."""
        return float(np.max(self.position_residual)) if self.position_residual.size else 0.0

    @property
    def raw_position_residual(self) -> np.ndarray:
        """Position residual of the unprojected samples, per time."""
        return self.position_residual_raw if self.projected else self.position_residual

    @property
    def raw_velocity_residual(self) -> np.ndarray:
        """Velocity residual of the unprojected samples, per time."""
        return self.velocity_residual_raw if self.projected else self.velocity_residual

    @property
    def max_constraint_residual_raw(self) -> float:
        """Largest position residual of the integrator's interpolated samples, before their projection."""
        r = self.raw_position_residual
        return float(np.max(r)) if r.size else 0.0

    @property
    def max_velocity_residual_raw(self) -> float:
        """Largest velocity residual before any projection."""
        r = self.raw_velocity_residual
        return float(np.max(r)) if r.size else 0.0

    @property
    def max_velocity_residual(self) -> float:
        """Largest velocity constraint residual :math:`\\max_{t,i} |\\dot g_i|`."""
        return float(np.max(self.velocity_residual)) if self.velocity_residual.size else 0.0

    @property
    def constraint_work(self) -> np.ndarray:
        r"""Work of the constraint reactions since :math:`t_0` per time (the drivers' work).

        .. math:: W(t_k) = \int_{t_0}^{t_k} P\,dt

        of the cubic spline through the sampled power :attr:`constraint_power`
        (fourth order in the output step); zeros when no constraint depends on time.
        """
        if self.constraint_power.size == 0:
            return np.zeros(self.t.size)
        return _cumulative_integral(self.t, self.constraint_power)

    @property
    def constraint_work_quadrature(self) -> float | None:
        """How far :attr:`constraint_work` may be off by its quadrature: the largest difference to
        the same rule on every second sample (that rule's error; the full grid's is ~16x smaller),
        relative to :meth:`energy_scale`. ``None`` without constraint power or with fewer than 5 samples."""
        if self.constraint_power.size == 0 or self.t.size < 5:
            return None
        half = _cumulative_integral(self.t[::2], self.constraint_power[::2])
        return float(np.max(np.abs(self.constraint_work[::2] - half)) / self.energy_scale())

    @property
    def energy_balance(self) -> np.ndarray:
        r"""The energy balance per time, zero on the exact solution of a model without dampers and applied forces.

        .. math:: E(t) - E(t_0) - W(t)

        with :math:`W` the work of the driver reactions (:attr:`constraint_work`).
        """
        e = self.energy
        return e - e[0] - self.constraint_work

    def energy_scale(self) -> float:
        """:math:`\\max(|E(t_0)|, \\max_t T, \\max_t |W|)`, the scale of the relative energy measures."""
        e, w = self.energy, self.constraint_work
        return max(abs(float(e[0])), float(np.max(np.abs(self.kinetic))), float(np.max(np.abs(w))),
                   np.finfo(float).tiny)

    @property
    def energy_drift_rel(self) -> float | None:
        r"""Relative drift of the energy balance, or ``None`` where it does not apply.

        .. math::

            \frac{\max_t |E(t) - E(t_0) - W(t)|}{\max(|E(t_0)|,\ \max_t T(t),\ \max_t |W(t)|)}

        :math:`W` is the work of the driver reactions (:attr:`constraint_work`,
        zero without drivers: then this is the drift of :math:`E`). The kinetic
        energy in the scale keeps the measure meaningful when the potential
        datum makes :math:`E(t_0)` zero. ``None`` when dampers or applied
        forces do work the balance does not contain (:attr:`energy_drift_note`
        says which).
        """
        if self.nonconservative:
            return None
        return float(np.max(np.abs(self.energy_balance)) / self.energy_scale())

    @property
    def energy_drift_note(self) -> str | None:
        """Why :attr:`energy_drift_rel` does not apply (``None`` when it does)."""
        if not self.nonconservative:
            return None
        return ("does not apply: " + ", ".join(self.nonconservative)
                + " do work that is not in the energy (only the drivers' work is balanced)")

    def column(self, name: str) -> np.ndarray:
        """The coordinate called ``name`` over time."""
        return self.y[:, self.coordinate_names.index(name)]

    # -- files ---------------------------------------------------------------

    def save_npz(self, path: str | os.PathLike) -> None:
        """Write all arrays and metadata to ``path`` (NumPy ``.npz``, atomic)."""
        meta = {
            "format": _FORMAT, "name": self.name, "coordinate_names": list(self.coordinate_names),
            "outputs": list(self.outputs), "stats": _json_safe(self.stats), "wall_s": float(self.wall_s),
            "formulation": self.formulation, "projected": bool(self.projected),
            "nonconservative": list(self.nonconservative),
        }
        arrays = {
            "t": self.t, "y": self.y, "yd": self.yd, "lam": self.lam,
            "position_residual": self.position_residual, "velocity_residual": self.velocity_residual,
            "energy": self.energy, "kinetic": self.kinetic,
            "position_residual_raw": self.position_residual_raw, "velocity_residual_raw": self.velocity_residual_raw,
            "constraint_power": self.constraint_power,
            **{f"output_{i}": np.asarray(self.outputs[k]) for i, k in enumerate(self.outputs)},
        }
        # A file object, not a name: np.savez would append ".npz" to a name.
        with atomic_open(path, "wb") as fh:
            np.savez(fh, meta=np.array(json.dumps(meta)), **arrays)

    @classmethod
    def load_npz(cls, path: str | os.PathLike) -> "Trajectory":
        """Read a trajectory written by :meth:`save_npz`."""
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            if meta.get("format") != _FORMAT:
                raise ValueError(f"{path}: not a symflex trajectory file")
            outputs = {k: data[f"output_{i}"] for i, k in enumerate(meta["outputs"])}
            return cls(
                name=meta["name"], coordinate_names=tuple(meta["coordinate_names"]),
                t=data["t"], y=data["y"], yd=data["yd"], lam=data["lam"],
                position_residual=data["position_residual"], velocity_residual=data["velocity_residual"],
                energy=data["energy"], kinetic=data["kinetic"], outputs=outputs,
                stats=meta["stats"], wall_s=meta["wall_s"], formulation=meta["formulation"],
                projected=bool(meta.get("projected", False)),
                nonconservative=tuple(meta.get("nonconservative", ())),
                **{k: data[k] for k in ("position_residual_raw", "velocity_residual_raw", "constraint_power")
                   if k in data.files},
            )

    def csv_header(self) -> list[str]:
        """Column names of :meth:`save_csv`."""
        cols = ["t", *self.coordinate_names, *(f"{n}_dot" for n in self.coordinate_names)]
        cols += [f"lam_{i}" for i in range(self.lam.shape[1])]
        cols += ["position_residual", "velocity_residual", "position_residual_raw", "velocity_residual_raw",
                 "energy"]
        for k, v in self.outputs.items():
            cols += [f"{k}_{i}" for i in range(np.asarray(v).reshape(len(self.t), -1).shape[1])]
        return cols

    def save_csv(self, path: str | os.PathLike) -> None:
        """Write one row per output time with a header of column names (atomic).

        Columns: ``t``, the coordinates by name, the speeds as ``<name>_dot``,
        ``lam_<i>``, the residuals (projected, then raw), ``energy`` and the
        outputs as ``<key>_<i>``.
        """
        n = len(self.t)
        table = np.column_stack([
            self.t, self.y, self.yd, self.lam.reshape(n, -1), self.position_residual,
            self.velocity_residual, self.raw_position_residual, self.raw_velocity_residual, self.energy,
            *(np.asarray(v).reshape(n, -1) for v in self.outputs.values()),
        ])
        with atomic_open(path, "w") as fh:
            np.savetxt(fh, table, delimiter=",", header=",".join(self.csv_header()), comments="", fmt="%.17g")
