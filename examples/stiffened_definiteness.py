"""Stiffened clamped-free study runs: do they finish, and the smallest eigenvalue of M along them.

    python examples/stiffened_definiteness.py slider-crank exact 4 5 6 7
    python examples/stiffened_definiteness.py double-pendulum first-order 7

One JSON line per mode count: the studies' scenario (initial values, t_end,
outputs, formulation and tolerances of :mod:`symflex.studies.heckmann2010`), the body's
bending modes clamped-free, stiffening on in the given form
(:class:`symflex.flex.stiffening.StiffeningForm`); ``lam_min_start``,
``lam_min_run`` the smallest eigenvalue of M at t = 0 and over the outputs.
"""
import sys, time, json, warnings
import numpy as np, casadi
from symflex.studies import heckmann2010
from symflex.studies.runner import Variant, variant_system, variant_modeset, _beam
from symflex.build import build
from symflex.flex.stiffening import StiffeningForm, with_form
from symflex.pipeline import beam_body_data
from symflex.errors import SimulationError
from symflex.simulate import simulate
from symflex.simulate.from_system import initial_conditions



def run(study_name: str, n: int, form: StiffeningForm = StiffeningForm.EXACT, bc: str = "clamped-free") -> dict:
    r"""Simulate one stiffened variant; :math:`\lambda_{min}(M(y(t)))` at the outputs if it finishes."""
    st = heckmann2010.study(study_name)
    var = Variant(st.body, bc, n, True)
    sysv = variant_system(st.system, var)
    ms = variant_modeset(sysv, var)
    inv = {var.body: beam_body_data(_beam(sysv, var.body), (ms,))}
    inv = with_form(inv, form)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cm = build(sysv, bodies=inv).model
    t1 = time.perf_counter()
    sc = st.scenario
    kw = initial_conditions(sysv, cm)
    out = {"study": study_name, "n": n, "form": form.value, "derive_s": round(t1 - t0, 2)}
    fM = casadi.Function("M", [cm.y, cm.yd, cm.t, cm.p], [cm.M])
    try:
        tr = simulate(cm, sc.t_end, n_out=sc.n_out, formulation=sc.formulation, reltol=sc.reltol, abstol=sc.abstol, **kw)
        out["ok"] = True; out["t_end"] = float(tr.t[-1]); out["sim_s"] = round(time.perf_counter() - t1, 2)
        lam = np.array([np.linalg.eigvalsh(np.asarray(fM(y, yd, t, cm.p_values)))[0] for y, yd, t in zip(tr.y, tr.yd, tr.t)])
        out["lam_min_start"] = float(lam[0]); out["lam_min_run"] = float(lam.min()); out["t_at_min"] = float(tr.t[lam.argmin()])
        if not sysv.drivers:   # a driver does work: the energy is not conserved
            out["energy_drift_rel"] = float(tr.energy_drift_rel)
    except SimulationError as exc:
        out["ok"] = False; out["error"] = " ".join(str(exc).split())[:200]
    return out

def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    try:
        study_name, form, ns = argv[0], StiffeningForm(argv[1]), [int(a) for a in argv[2:]]
        if study_name not in heckmann2010.STUDIES or not ns:
            raise ValueError
    except (IndexError, ValueError):
        print("usage: stiffened_definiteness.py slider-crank|double-pendulum exact|first-order N [N ...]",
              file=sys.stderr)
        return 2
    for n in ns:
        print(json.dumps(run(study_name, n, form)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
