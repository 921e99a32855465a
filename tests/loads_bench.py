"""One model, three backends: the helper of tests/test_loads_physics.py.

A :class:`Bench` derives a :class:`~symflex.model.System` once and runs it
through

* ``"idas"``: :func:`symflex.simulate.simulate` (IDAS on CasADi),
* ``"dopri5"``: ``simulate(..., integrator="dopri5")`` (the compiled C loop,
  in-process through ctypes),
* ``"c_export"``: the files ``symflex generate`` writes
  (:func:`symflex.commands.generate.render`), compiled with
  ``examples/c_driver/simulate.c`` into a stand-alone program and run as a
  subprocess; its states are read back from its ``%.17g`` output,

so a load that one backend drops or mis-signs shows up as a disagreement with
the test's independent answer on that backend alone.
"""

from __future__ import annotations

import shutil
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from symflex.build import Built, build
from symflex.commands.generate import render
from symflex.model import System
from symflex.numeric.codegen import compile_shared, load_external
from symflex.numeric.model import model_functions
from symflex.simulate import simulate

ROOT = Path(__file__).resolve().parents[1]
SIMULATE_C = ROOT / "examples" / "c_driver" / "simulate.c"
BACKENDS = ("idas", "dopri5", "c_export")
HAVE_GCC = shutil.which("gcc") is not None


@dataclass(frozen=True)
class Run:
    """States of one backend on the output grid: ``t`` (n,), ``y`` and ``yd`` (n, ny)."""

    backend: str
    t: np.ndarray
    y: np.ndarray
    yd: np.ndarray


@dataclass
class Bench:
    """A system derived once, with its exported C simulator built on first use.

    Attributes
    ----------
    system : System
    eom : symflex.eom.EquationsOfMotion
    model : symflex.simulate.CasadiModel
    workdir : Path
        Where the exported C files and the program go.
    """

    # repr=False: a failing test's report shows its arguments, and the repr of the sympy
    # equations of a flexible model takes minutes
    system: System = field(repr=False)
    eom: object = field(repr=False)
    model: object = field(repr=False)
    workdir: Path = field(repr=False)
    built: Built | None = field(default=None, repr=False)
    _exe: dict | None = field(default=None, repr=False)
    _functions: dict | None = field(default=None, repr=False)

    def __repr__(self) -> str:
        return f"Bench({self.system.name!r}, ny={self.model.ny})"

    @classmethod
    def of(cls, system: System, workdir: Path) -> "Bench":
        built = build(system)   # the chain every command uses
        return cls(system, built.eom, built.model, Path(workdir), built)

    @property
    def p(self) -> dict:
        """Parameter symbol -> value, to evaluate the sympy equations numerically."""
        return dict(zip(self.eom.p, (float(v) for v in self.eom.p_values)))

    def exported(self) -> Path:
        """The directory holding what ``symflex generate`` writes for the model (written once)."""
        out = self.workdir / self.model.name
        if not out.is_dir():
            out.mkdir(parents=True)
            for fname, data in render(self.built).items():
                (out / fname).write_bytes(data)
        return out

    def exported_functions(self) -> dict:
        """The exported ``<name>_M``, ``<name>_h``, ... compiled from ``<name>.c`` and loaded back (casadi.external)."""
        if self._functions is None:
            name = self.model.name
            out = self.exported()
            so = out / f"{name}.so"
            compile_shared(out / f"{name}.c", so)
            self._functions = {f.name()[len(name) + 1:]: load_external(f.name(), so)
                               for f in model_functions(self.model)}
        return self._functions

    def exported_simulator(self, stop_stiff: bool = True) -> Path:
        """Build ``examples/c_driver/simulate.c`` against the exported files (``-DSFX_STOP_STIFF=0``
        for a program that runs on after the stiffness test fires)."""
        if self._exe is None:
            self._exe = {}
        if stop_stiff not in self._exe:
            name = self.model.name
            out = self.exported()
            exe = out / f"sim_{name}{'' if stop_stiff else '_run_on'}"
            cmd = ["gcc", "-O2", "-Wall", f"-DSFX_STOP_STIFF={int(stop_stiff)}", f"-I{out}", "-include",
                   f"{name}_simulate.h", "-include",
                   f"{name}_data.h", f"-DMODEL={name}", f"-DMODEL_UP={name.upper()}", str(SIMULATE_C),
                   str(out / f"{name}_simulate.c"), str(out / f"{name}_sim.c"), str(out / "sfx_dopri5.c"),
                   "-o", str(exe), "-lm"]
            build = subprocess.run(cmd, capture_output=True, text=True)
            assert build.returncode == 0, build.stderr
            self._exe[stop_stiff] = exe
        return self._exe[stop_stiff]

    def run(self, backend: str, t_end: float, n_out: int, y0, yd0, rtol: float = 1e-11,
            stop_stiff: bool = True) -> Run:
        """Integrate from the state ``(y0, yd0)`` (taken as it is) to ``t_end`` on ``n_out`` equal samples.

        ``abstol`` is ``rtol / 100`` on every backend (what the exported
        program uses). ``stop_stiff=False`` lets dopri5 (and the exported
        program) run on after its stiffness test fires: for a load test on a
        model that is stiff for an explicit method, where the answer, not the
        integrator's efficiency, is under test.
        """
        ny = self.model.ny
        y0 = np.asarray(y0, float).reshape(ny)
        yd0 = np.asarray(yd0, float).reshape(ny)
        if backend in ("idas", "dopri5"):
            options = {"stop_stiff": False} if backend == "dopri5" and not stop_stiff else None
            traj = simulate(self.model, t_end, y0=y0, yd0=yd0, fixed=range(ny), fixed_speeds=range(ny),
                            n_out=n_out, reltol=rtol, abstol=rtol * 1e-2, integrator=backend,
                            integrator_options=options)
            return Run(backend, traj.t, traj.y, traj.yd)
        assert backend == "c_export", backend
        exe = self.exported_simulator(stop_stiff)
        res = subprocess.run([str(exe), repr(float(t_end)), str(int(n_out)), repr(float(rtol)),
                              *(repr(float(v)) for v in np.concatenate([y0, yd0]))],
                             capture_output=True, text=True)
        assert res.returncode == 0, res.stderr
        rows = np.array([line.split() for line in res.stdout.splitlines()], float)
        assert rows.shape == (n_out, 1 + 2 * ny), rows.shape
        return Run(backend, rows[:, 0], rows[:, 1:1 + ny], rows[:, 1 + ny:])
