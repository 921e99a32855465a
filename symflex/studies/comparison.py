r"""A boundary-condition comparison study of one flexible body, for any model.

Heckmann's (2010) tables, for a *rule* mode set (the boundary conditions the rule
chooses) and an *other* one, for :math:`n = 1..n_{max}` modes:

* A: :math:`V(\text{other}_n, \text{rule}_n)`,
* B: :math:`V(\text{other}_1, \text{rule}_n)`,
* C: :math:`V(\text{other}_n, \text{rule}_1)`,

with :math:`V = \int\int\lVert r_a - r_b\rVert\,dx\,dt` of the absolute
material-point positions (and the same with the deformations in one common
frame). Beyond Heckmann's tables, every mode set of ``bcs`` against a converged
reference (the rule's set with many modes, at two resolutions), as relative
errors :math:`V/\int\int\lVert u_{ref}\rVert\,dx\,dt`, and the number of modes
each set needs for the threshold (5 %).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from symflex.errors import StudyError
from symflex.model import System
from symflex.simulate.limits import check_memory
from symflex.studies.metrics import (CommonFrame, axis_rule, common_frame_deformation, distance_V, field_integral,
                                     quadrature_check, time_weights)
from symflex.studies.runner import (Backend, RunCache, RunResult, RunSpec, Scenario, Variant, run_all)


@dataclass(frozen=True)
class ComparisonStudy:
    """What to compare (see the module docstring).

    Parameters
    ----------
    name : str
    system : System
    body : str
        The flexible body.
    rule_bc, other_bc : str
        The two mode sets of tables A, B, C (``"left-right"`` words).
    bcs : tuple of str
        Every mode set compared with the reference (includes the two above).
    scenario : Scenario
    modes : tuple of int
    reference_n : (int, int)
        Two mode counts of the rule's set: the reference and its check.
    frame : CommonFrame
        The common frame for deformations.
    stiffening : tuple of bool
        Stiffening settings to run (each gives its own tables).
    threshold : float
        Relative error that counts as converged (Heckmann's (2010) 5 %).
    probe : float
        Axis position (fraction of the length) whose deflection is plotted.
    abscissa_speed : float or None
        Plot over ``speed * t`` (crank angle) instead of time.
    published_tables : dict
        Heckmann's (2010) published tables (for the report), ``{"A": [...], ...}`` in 1e-4 m^2 s.
    """

    name: str
    system: System
    body: str
    rule_bc: str
    other_bc: str
    bcs: tuple[str, ...]
    scenario: Scenario
    modes: tuple[int, ...] = tuple(range(1, 8))
    reference_n: tuple[int, int] = (12, 16)
    frame: CommonFrame = CommonFrame.CHORD
    stiffening: tuple[bool, ...] = (False,)
    threshold: float = 0.05
    probe: float = 0.5
    abscissa_speed: float | None = None
    published_tables: dict = field(default_factory=dict)
    published_threshold: float | None = None

    def __post_init__(self):
        if not self.modes or min(self.modes) < 1:
            raise StudyError(f"mode counts {self.modes!r} must be whole numbers >= 1", item="modes",
                             fix="give e.g. --modes 1-7")
        if 1 not in self.modes:
            raise StudyError("tables B and C need the 1-mode runs", item="modes", fix="start the range at 1")
        if self.rule_bc not in self.bcs or self.other_bc not in self.bcs:
            raise StudyError("bcs must contain rule_bc and other_bc", item="bcs")

    def variants(self, stiffening: bool) -> list[Variant]:
        vs = [Variant(self.body, bc, n, stiffening) for bc in self.bcs for n in self.modes]
        vs += [Variant(self.body, self.rule_bc, n, stiffening) for n in self.reference_n]
        return vs


@dataclass
class _Fields:
    abs: np.ndarray    # (n_t, N, 3) absolute positions at the axis nodes
    rel: np.ndarray    # (n_t, N, 3) deformation in the common frame


def _fields(study: ComparisonStudy, res: RunResult, x: np.ndarray, wx: np.ndarray) -> _Fields:
    pts = res.points(study.system, np.concatenate([x, [0.0, res.length]]))
    body, first, last = pts[:, :-2], pts[:, -2], pts[:, -1]
    d = common_frame_deformation(body, x, first, last, study.frame, weights=wx)
    return _Fields(body, d)


def _series(study: ComparisonStudy, res: RunResult) -> np.ndarray:
    """Transverse deflection of the probe point in the common frame over time."""
    x, wx = axis_rule(res.length)
    xp = study.probe * res.length
    pts = res.points(study.system, np.concatenate([x, [xp, 0.0, res.length]]))
    d = common_frame_deformation(pts[:, :-2], np.concatenate([x, [xp]]), pts[:, -2], pts[:, -1], study.frame,
                                 weights=np.concatenate([wx, [0.0]]))
    return d[:, -1, 1]


def evaluate(study: ComparisonStudy, results: dict[Variant, RunResult], stiffening: bool) -> dict:
    """Tables A, B, C, errors against the reference, modes for the threshold, checks."""
    def get(bc, n):
        v = Variant(study.body, bc, n, stiffening)
        if v not in results:
            raise StudyError(f"run {v.label} missing", item="study")
        return results[v]

    length = get(study.rule_bc, 1).length
    t = get(study.rule_bc, 1).t
    x, wx = axis_rule(length)
    wt = time_weights(t)
    cache: dict = {}

    def F(bc, n) -> _Fields:
        if (bc, n) not in cache:
            cache[(bc, n)] = _fields(study, get(bc, n), x, wx)
        return cache[(bc, n)]

    def V(a, b):
        if get(*a).error or get(*b).error:  # a failed integration has no V
            return float("nan"), float("nan")
        fa, fb = F(*a), F(*b)
        return distance_V(fa.abs, fb.abs, wt, wx), distance_V(fa.rel, fb.rel, wt, wx)

    ns = list(study.modes)
    R, O = study.rule_bc, study.other_bc
    tables = {}
    for label, pairs in (("A", [((O, n), (R, n)) for n in ns]), ("B", [((O, 1), (R, n)) for n in ns]),
                         ("C", [((O, n), (R, 1)) for n in ns])):
        vals = [V(a, b) for a, b in pairs]
        tables[label] = {"n": ns, "V": [v[0] for v in vals], "V_frame": [v[1] for v in vals]}
    n_ref, n_chk = study.reference_n
    if get(R, n_ref).error:
        raise StudyError(f"the reference run failed: {get(R, n_ref).error}", item="reference")
    ref = F(R, n_ref)
    norm = field_integral(ref.rel, wt, wx)
    v_chk = V((R, n_chk), (R, n_ref))
    for tab in tables.values():
        tab["rel"] = [v / norm for v in tab["V"]]
    errors = {}
    for bc in study.bcs:
        vals = [V((bc, n), (R, n_ref)) for n in ns]
        errors[bc] = {"n": ns, "V": [v[0] for v in vals], "V_frame": [v[1] for v in vals],
                      "rel": [v[0] / norm for v in vals], "rel_frame": [v[1] / norm for v in vals],
                      "omega1": get(bc, 1).omega1,
                      "omega1_by_n": [get(bc, n).omega1 for n in ns],
                      "failed": {n: get(bc, n).error for n in ns if get(bc, n).error}}
    need = {}
    for bc, e in errors.items():
        below = [n for n, r in zip(ns, e["rel"]) if r <= study.threshold]
        need[bc] = below[0] if below else None

    def pair_fn(a, b, kind):
        def fn(xx):
            _, wxx = axis_rule(length, int(round(xx.size / 8)), 8)
            fa = _fields(study, get(*a), xx, wxx)
            fb = _fields(study, get(*b), xx, wxx)
            return (fa.abs, fb.abs) if kind == "abs" else (fa.rel, fb.rel)
        return fn

    checks = {}
    for label, a, b in (("reference pair", (R, n_chk), (R, n_ref)), ("A n=1", (O, 1), (R, 1)),
                        (f"A n={ns[-1]}", (O, ns[-1]), (R, ns[-1]))):
        if get(*a).error or get(*b).error:
            continue
        q = quadrature_check(pair_fn(a, b, "abs"), t, length)
        checks[label] = dataclasses.asdict(q)
    series = {"t": t.tolist(), "reference": _series(study, get(R, n_ref)).tolist()}
    for bc in study.bcs:
        for n in sorted({1, 3, ns[-1]} & set(ns)):
            if get(bc, n).error:
                continue
            series[f"{bc} n={n}"] = _series(study, get(bc, n)).tolist()
    return {
        "tables": tables,
        "reference": {"bc": R, "n": n_ref, "check_n": n_chk, "norm": norm, "V_check": v_chk[0],
                      "rel_check": v_chk[0] / norm, "rel_check_frame": v_chk[1] / norm,
                      "threshold_V": study.threshold * norm},
        "errors": errors,
        "modes_for_5pct": need,
        "quadrature": checks,
        "series": series,
    }


#: Doubles per output time a study keeps for one variant besides its modal coordinates: the
#: frame (R: 3, A: 9) and, per evaluated mode set, the absolute points at the 32 axis nodes and
#: both ends (34 x 3) and their deformation in the common frame (32 x 3).
STUDY_DOUBLES_PER_VARIANT = 12 + 34 * 3 + 32 * 3
#: Temporaries of the evaluation (point fields of a pair, the quadrature check at twice the
#: nodes) on top of what is kept: counted as one more copy.
STUDY_COPIES = 2


def study_memory_bytes(study: ComparisonStudy) -> int:
    r"""Estimated bytes the evaluation of ``study`` holds (before any run).

    .. math:: B = 8\,c\,n_{out} \sum_{\text{variants } v} (d + n_v)

    with :math:`d` = :data:`STUDY_DOUBLES_PER_VARIANT`, :math:`n_v` the
    variant's modes and :math:`c` = :data:`STUDY_COPIES`; every run's own
    integration is checked by :func:`symflex.simulate.simulate`.
    """
    per_time = sum(STUDY_DOUBLES_PER_VARIANT + v.n for s in study.stiffening for v in study.variants(s))
    return int(8 * STUDY_COPIES * int(study.scenario.n_out) * per_time)


def run_study(study: ComparisonStudy, cache_dir: str | Path, *, jobs: int = 1,
              backend: Backend | str = Backend.PROCESSES, progress=None) -> dict:
    """Run (or resume) every variant of ``study`` and evaluate it.

    Returns a dict with ``"study"``, per stiffening setting the evaluation of
    :func:`evaluate` (``"linear"`` and, when run, ``"stiffened"``), and
    ``"runs"`` (computed now / from the cache, seconds).
    """
    # Before any derivation: a study whose samples cannot be held fails at once, not after every run.
    need = study_memory_bytes(study)
    check_memory(need, item="scenario.n_out", error=StudyError,
                 what=f"the study's {study.scenario.n_out} output times over "
                      f"{sum(len(study.variants(s)) for s in study.stiffening)} runs",
                 per_sample=need / max(int(study.scenario.n_out), 1), n_samples=int(study.scenario.n_out),
                 setting="Scenario.n_out", also="or fewer mode counts")
    specs = []
    for s in study.stiffening:
        specs += [RunSpec(study.system, v, study.scenario) for v in study.variants(s)]
    rep = run_all(specs, RunCache(cache_dir), jobs=jobs, backend=backend, progress=progress)
    by_variant = {spec.variant: rep.results[spec.key()] for spec in specs}
    out = {"study": study.name, "runs": {"total": len(by_variant), "computed": rep.computed, "cached": rep.cached,
                                          "seconds": rep.seconds,
                                          "derive_s": sum(r.seconds.get("derive", 0) for r in by_variant.values()),
                                          "simulate_s": sum(r.seconds.get("simulate", 0) for r in by_variant.values())}}
    for s in study.stiffening:
        out["stiffened" if s else "linear"] = evaluate(study, by_variant, s)
    return out
