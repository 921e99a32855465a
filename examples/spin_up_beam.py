r"""Spin-up beam with and without geometric stiffening.

The hub of ``spin_up_beam.toml`` is driven by

.. math::

    \theta(t) = \frac{W}{T}\Big(\frac{t^2}{2} + \Big(\frac{T}{2\pi}\Big)^2
    \big(\cos\frac{2\pi t}{T} - 1\big)\Big) \quad (t \le T), \qquad
    \theta(t) = W t - \frac{WT}{2} \quad (t > T),

and the tip deflection in the hub frame, :math:`u_y(L) = \Phi_y(L)\,\eta`, is
simulated with the foreshortening terms on and off.

Usage::

    python examples/spin_up_beam.py [--json] [--modes 3] [--t-end 20] [--png spin_up_beam.png]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from symflex.build import build
from symflex.model import DeformationKind, load_model
from symflex.errors import SimulationError
from symflex.simulate import simulate

HERE = Path(__file__).resolve().parent


def with_stiffening(system, on: bool, modes: int):
    """The model with the beam's stiffening switch and bending mode count set."""
    bodies = []
    for b in system.bodies:
        if b.name == "beam":
            b = dataclasses.replace(b, modes=dataclasses.replace(
                b.modes, stiffening=on, counts=((DeformationKind.BENDING_Y, modes),)))
        bodies.append(b)
    return dataclasses.replace(system, bodies=tuple(bodies))


def tip_history(system, t_end: float, n_out: int = 401, segment: float = 1.0, bound: float | None = None):
    """Time, tip deflection u_y(L) in the hub frame and the first bending frequency.

    The run goes in segments of ``segment`` seconds, each restarted from the
    last state, and ends early once ``|u_y(L)|`` exceeds ``bound`` (default
    ten beam lengths) or the integrator fails: the unstiffened beam diverges,
    and there is nothing to learn from it past that point.
    """
    beam = system.body("beam")
    bound = 10.0 * beam.length if bound is None else bound
    # the one chain, sampling the beam at its two ends (the tip is the last sample)
    built = build(system, samples=2)
    cm = built.model
    names = cm.coordinate_names
    ts, tips = [np.zeros(1)], [np.zeros(1)]
    y0, yd0, t0 = None, None, 0.0
    per_segment = max(2, int(round((n_out - 1) * segment / t_end)) + 1)
    etas = [n for n in names if ".eta" in n]
    fixed, fixed_speeds = ["spin.rz"], []    # at rest at t = 0: the driver sets the hub
    while t0 < t_end - 1e-12:
        t1 = min(t_end, t0 + segment)
        try:
            tr = simulate(cm, t1, t0=t0, y0=y0, yd0=yd0, fixed=fixed, fixed_speeds=fixed_speeds,
                          n_out=per_segment, reltol=1e-8, abstol=1e-10)
        except SimulationError:
            break
        tip = tr.outputs["beam.u"][:, 4]   # (u_x, u_y, u_z) at x = 0, then at x = L
        ts.append(tr.t[1:])
        tips.append(tip[1:])
        y0 = dict(zip(names, tr.y[-1]))
        yd0 = dict(zip(names, tr.yd[-1]))
        t0 = t1
        # restarts keep the beam's state and let the driver put the hub back onto theta(t0)
        fixed, fixed_speeds = etas, etas
        if np.abs(tip).max() > bound:
            break
    return np.concatenate(ts), np.concatenate(tips), float(built.bodies["beam"].omega[0])


def _atomic_png(fig, path: Path) -> None:
    fd, tmp = tempfile.mkstemp(suffix=".png", dir=path.parent)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=120)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print the result as JSON")
    ap.add_argument("--modes", type=int, default=3, help="bending modes of the beam (default 3)")
    ap.add_argument("--t-end", type=float, default=20.0)
    ap.add_argument("--png", type=Path, default=Path("spin_up_beam.png"), help="plot file")
    args = ap.parse_args(argv)
    base = load_model(HERE / "spin_up_beam.toml")
    t, tip_on, omega_1 = tip_history(with_stiffening(base, True, args.modes), args.t_end)
    t_off, tip_off, _ = tip_history(with_stiffening(base, False, args.modes), args.t_end)
    result = {"tip_min_stiffened": float(tip_on.min()), "tip_max_stiffened": float(tip_on.max()),
              "tip_max_abs_unstiffened": float(np.abs(tip_off).max()), "omega_1": omega_1,
              "t_end_unstiffened": float(t_off[-1]), "modes": args.modes, "t_end": args.t_end}

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    ax1.plot(t, tip_on, label="with stiffening")
    ax1.set_ylabel("tip deflection [m]")
    ax1.legend()
    ax2.plot(t_off, tip_off, color="tab:red", label="without stiffening (diverges)")
    ax2.set_yscale("symlog", linthresh=1.0)
    ax2.set_ylabel("tip deflection [m] (symlog)")
    ax2.set_xlabel("t [s]")
    ax2.legend()
    fig.suptitle(f"spin-up beam, {args.modes} clamped bending modes, hub frame")
    fig.tight_layout()
    _atomic_png(fig, args.png.resolve())
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:26s} {v}")
        print(f"plot: {args.png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
