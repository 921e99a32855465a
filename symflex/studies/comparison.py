r"""A boundary-condition comparison study of one flexible body, for any model.

Heckmann's (2010) tables, for a *rule* mode set (the boundary conditions the rule
chooses) and an *other* one, for :math:`n = 1..n_{max}` modes:

* A: :math:`V(\text{other}_n, \text{rule}_n)`,
* B: :math:`V(\text{other}_1, \text{rule}_n)`,
* C: :math:`V(\text{other}_n, \text{rule}_1)`,

with :math:`V = \int\int\lVert r_a - r_b\rVert\,dx\,dt` of the absolute
material-point positions (and the same with the deformations in one common
frame). Beyond Heckmann's tables, every mode set of ``bcs`` against a converged
reference (the rule's set with many modes, at two resolutions; a study whose
two resolutions differ by more than a tenth of the threshold is refused), as
relative errors :math:`V/\int\int\lVert u_{ref}\rVert\,dx\,dt`, the number of
modes each set needs for the threshold (5 %), the sets ranked by it
(:func:`rank`) and the answer in one sentence (:func:`recommendation`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from symflex.errors import StudyError
from symflex.model import System
from symflex.model.system import MAX_REFERENCE_MODES
from symflex.simulate.limits import check_memory
from symflex.studies.metrics import (CommonFrame, axis_rule, common_frame_deformation, distance_V, field_integral,
                                     quadrature_check, time_weights)
from symflex.studies.runner import (CRAIG_BAMPTON, Backend, FEShapes, RunCache, RunResult, RunSpec, Scenario, Variant, run_all,
                                    variant_modeset, with_shares)


@dataclass(frozen=True)
class StaticSet:
    """A mode set of eigenmodes plus static (attachment) modes: ``bc``'s ``eigen+static`` set.

    Parameters
    ----------
    name : str
        Its name among the study's sets, ``"<bc>+static"``.
    bc : str
        The end conditions (the rule's).
    points : tuple of str
        The loaded points of the unit loads.
    n_static : int
        The static modes the loads give (:func:`symflex.studies.runner.static_loads`): at ``n`` modal
        coordinates the set has ``n - n_static`` eigenmodes, so it is compared at equal coordinate count;
        counts below ``n_static`` are not run.
    method : str
        ``"eigen+static"``, or ``"craig-bampton"`` (an FE body): then ``points`` are the interface points
        with a joint and ``n_static`` the constraint modes, the rest fixed-interface modes.
    """

    name: str
    bc: str
    points: tuple[str, ...]
    n_static: int
    method: str = "eigen+static"


@dataclass(frozen=True)
class ComparisonStudy:
    """What to compare (see the module docstring).

    Parameters
    ----------
    name : str
    system : System
        The model the runs simulate (the other flexible bodies as the study holds them).
    body : str
        The flexible body.
    rule_bc : str
        The rule's mode set (``"left-right"`` words): the reference, and the rule side of tables A, B, C.
    other_bc : str or None
        The other mode set of tables A, B, C (None: no tables, when no other set is admissible).
    bcs : tuple of str
        Every mode set compared with the reference (includes the two above).
    scenario : Scenario
    modes : tuple of int
    reference_n : (int, int)
        Two mode counts of the rule's set: the reference and its check.
    frame : CommonFrame
        The common frame for deformations.
    frame_x : (float, float or None)
        Axis positions the common frame is built from: its origin :math:`x_0` and, for the chord,
        the second point :math:`x_1` (None: the far end, ``x = L``).
    stiffening : tuple of bool
        Stiffening settings to run (each gives its own tables).
    threshold : float
        Relative error that counts as converged (Heckmann's (2010) 5 %).
    probe : float
        Axis position (fraction of the length) whose deflection is plotted.
    abscissa_speed : float or None
        Plot over ``speed * t`` (crank angle) instead of time.
    published_tables : dict
        Published tables (for the report), ``{"A": [...], ...}`` in 1e-4 m^2 s.
    published_threshold : float or None
        The publication's V of the threshold, in 1e-4 m^2 s.
    published_label : str
        Who published them.
    reference_tol : float or None
        Largest relative difference of the reference and its check that counts as converged
        (None: a tenth of ``threshold``); beyond it the study refuses to report.
    static_sets : tuple of StaticSet
        The sets of ``bcs`` with static modes (by name); the others are eigenmodes of their conditions.
    loaded_points : tuple of (str, float)
        The body's loaded points and their axis positions (:func:`symflex.studies.sets.loaded_points`),
        for the report's findings.
    """

    name: str
    system: System
    body: str
    rule_bc: str
    other_bc: str | None
    bcs: tuple[str, ...]
    scenario: Scenario
    modes: tuple[int, ...] = tuple(range(1, 8))
    reference_n: tuple[int, int] = (12, 16)
    frame: CommonFrame = CommonFrame.CHORD
    frame_x: tuple[float, float | None] = (0.0, None)
    stiffening: tuple[bool, ...] = (False,)
    threshold: float = 0.05
    probe: float = 0.5
    abscissa_speed: float | None = None
    published_tables: dict = field(default_factory=dict)
    published_threshold: float | None = None
    published_label: str = "published"
    reference_tol: float | None = None
    static_sets: tuple[StaticSet, ...] = ()
    loaded_points: tuple[tuple[str, float], ...] = ()

    def __post_init__(self):
        if not self.modes or min(self.modes) < 1:
            raise StudyError(f"mode counts {self.modes!r} must be whole numbers >= 1", item="modes",
                             fix="give e.g. --modes 1-7")
        if 1 not in self.modes:
            raise StudyError("tables B and C need the 1-mode runs", item="modes", fix="start the range at 1")
        if self.rule_bc not in self.bcs or (self.other_bc is not None and self.other_bc not in self.bcs):
            raise StudyError("bcs must contain rule_bc and other_bc", item="bcs")
        if any(s.name not in self.bcs for s in self.static_sets):
            raise StudyError("bcs must contain the static sets", item="bcs")

    def _static(self, name: str) -> StaticSet | None:
        return next((s for s in self.static_sets if s.name == name), None)

    def counts(self, name: str) -> list[int]:
        """The compared counts at which set ``name`` is run (a static set: from its static modes on)."""
        st = self._static(name)
        return [n for n in self.modes if st is None or n >= st.n_static]

    def variant(self, name: str, n: int, stiffening: bool) -> Variant | None:
        """The run of set ``name`` with ``n`` modal coordinates (None: a count the set does not reach)."""
        st = self._static(name)
        if st is None:
            return Variant(self.body, name, n, stiffening)
        if n < st.n_static:
            return None
        if st.method == CRAIG_BAMPTON:
            return Variant(self.body, st.bc, n, stiffening, method=CRAIG_BAMPTON)
        return Variant(self.body, st.bc, n, stiffening, static_points=st.points)

    def variants(self, stiffening: bool) -> list[Variant]:
        vs = [self.variant(bc, n, stiffening) for bc in self.bcs for n in self.counts(bc)]
        vs += [Variant(self.body, self.rule_bc, n, stiffening) for n in self.reference_n]
        return vs

    def frame_points(self, length: float) -> tuple[float, float]:
        """:math:`(x_0, x_1)` of the common frame."""
        x0, x1 = self.frame_x
        return float(x0), float(length if x1 is None else x1)

    @property
    def tolerance(self) -> float:
        """The reference's convergence tolerance (``reference_tol``, default a tenth of the threshold)."""
        return self.threshold / 10.0 if self.reference_tol is None else self.reference_tol


@dataclass
class _Fields:
    abs: np.ndarray    # (n_t, N, 3) absolute positions at the samples
    rel: np.ndarray    # (n_t, N, 3) deformation in the common frame


@dataclass(frozen=True)
class _Sampling:
    """Where a study evaluates a body: the samples and their weights, the common frame's two points and
    the probe, as beam axis positions (floats) or as an FE body's undeformed positions (3,)."""

    x: np.ndarray
    w: np.ndarray
    x0: object
    x1: object
    probe: object
    fixed: bool        # an FE body's nodes: no finer rule in x


def _sampling(study: ComparisonStudy, res: RunResult) -> _Sampling:
    """The beam's Gauss rule on its axis, or the FE body's nodes with their lumped masses
    (:class:`symflex.studies.runner.FEShapes`); the frame's points and the probe by
    :attr:`ComparisonStudy.frame_x` and :attr:`ComparisonStudy.probe` (point names for an FE body)."""
    ms = res.modeset or variant_modeset(study.system, res.variant)
    if isinstance(ms, FEShapes):
        x, w = ms.samples
        p0, p1 = study.frame_x
        c0 = ms.point(p0)
        return _Sampling(x, w, c0, ms.point(p1) if p1 is not None else c0, ms.point(study.probe), True)
    x, w = axis_rule(res.length)
    x0, x1 = study.frame_points(res.length)
    return _Sampling(x, w, x0, x1, study.probe * res.length, False)


def _stack(x: np.ndarray, extra) -> np.ndarray:
    """Samples and further points (axis positions or body-frame positions) as one array."""
    if x.ndim == 2:
        return np.vstack([x, np.asarray(extra, float).reshape(-1, 3)])
    return np.concatenate([x, np.asarray(extra, float).reshape(-1)])


def _fields(study: ComparisonStudy, res: RunResult, s: _Sampling, x=None, wx=None) -> _Fields:
    x = s.x if x is None else x
    wx = s.w if wx is None else wx
    pts = res.points(study.system, _stack(x, [s.x0, s.x1]))
    body, first, last = pts[:, :-2], pts[:, -2], pts[:, -1]
    tangent = res.tangent(study.system, s.x0) if study.frame is CommonFrame.TANGENT else None
    d = common_frame_deformation(body, x, first, last, study.frame, weights=wx, origin_x=s.x0, tangent=tangent,
                                 second_x=s.x1 if s.fixed else None)
    return _Fields(body, d)


def _series(study: ComparisonStudy, res: RunResult) -> np.ndarray:
    """Transverse deflection of the probe point in the common frame over time."""
    s = _sampling(study, res)
    pts = res.points(study.system, _stack(s.x, [s.probe, s.x0, s.x1]))
    tangent = res.tangent(study.system, s.x0) if study.frame is CommonFrame.TANGENT else None
    d = common_frame_deformation(pts[:, :-2], _stack(s.x, [s.probe]), pts[:, -2], pts[:, -1], study.frame,
                                 weights=np.concatenate([s.w, [0.0]]), origin_x=s.x0, tangent=tangent,
                                 second_x=s.x1 if s.fixed else None)
    return d[:, -1, 1]


def evaluate(study: ComparisonStudy, results: dict[Variant, RunResult], stiffening: bool) -> dict:
    """Tables A, B, C, errors against the reference, modes for the threshold, ranking, checks.

    Raises
    ------
    StudyError
        When the reference run failed, or the reference and its check differ by more than
        :attr:`ComparisonStudy.tolerance` (the message says which count would do).
    """
    def get(bc, n):
        v = study.variant(bc, n, stiffening)
        if v is None:       # a static set below its static-mode count: not a run
            return None
        if v not in results:
            raise StudyError(f"run {v.label} missing", item="study")
        return results[v]

    length = get(study.rule_bc, 1).length
    t = get(study.rule_bc, 1).t
    sampling = _sampling(study, get(study.rule_bc, study.reference_n[0]))
    wx = sampling.w
    wt = time_weights(t)
    cache: dict = {}

    def F(bc, n) -> _Fields:
        if (bc, n) not in cache:
            cache[(bc, n)] = _fields(study, get(bc, n), sampling)
        return cache[(bc, n)]

    def V(a, b):
        ra, rb = get(*a), get(*b)
        if ra is None or rb is None or ra.error or rb.error:  # not run, or a failed integration: no V
            return float("nan"), float("nan")
        fa, fb = F(*a), F(*b)
        return distance_V(fa.abs, fb.abs, wt, wx), distance_V(fa.rel, fb.rel, wt, wx)

    ns = list(study.modes)
    R, O = study.rule_bc, study.other_bc
    n_ref, n_chk = study.reference_n
    if get(R, n_ref).error:
        raise StudyError(f"the reference run ({R} n={n_ref}) failed: {get(R, n_ref).error}", item="reference",
                         source=study.system.source, fix="see the integrator's message; try other --reference counts")
    ref = F(R, n_ref)
    norm = field_integral(ref.rel, wt, wx)
    tables = {}
    if O is not None:
        for label, pairs in (("A", [((O, n), (R, n)) for n in ns]), ("B", [((O, 1), (R, n)) for n in ns]),
                             ("C", [((O, n), (R, 1)) for n in ns])):
            vals = [V(a, b) for a, b in pairs]
            tables[label] = {"n": ns, "V": [v[0] for v in vals], "V_frame": [v[1] for v in vals]}
    v_chk = V((R, n_chk), (R, n_ref))
    for tab in tables.values():
        tab["rel"] = [v / norm for v in tab["V"]]
    errors = {}
    for bc in study.bcs:
        vals = [V((bc, n), (R, n_ref)) for n in ns]
        run_ns = study.counts(bc)
        errors[bc] = {"n": ns, "V": [v[0] for v in vals], "V_frame": [v[1] for v in vals],
                      "rel": [v[0] / norm for v in vals], "rel_frame": [v[1] / norm for v in vals],
                      "omega1": _first_frequency(study, bc, get),
                      "omega1_by_n": [get(bc, n).omega1 if n in run_ns else float("nan") for n in ns],
                      "seconds_per_run": float(np.mean([sum(get(bc, n).seconds.values()) for n in run_ns])),
                      "failed": {n: get(bc, n).error for n in run_ns if get(bc, n).error}}
        st = study._static(bc)
        if st is not None:
            errors[bc]["static"] = {"points": list(st.points), "static_modes": st.n_static,
                                    "eigenmodes": [n - st.n_static if n in run_ns else None for n in ns],
                                    "not_run": [n for n in ns if n not in run_ns]}
    _check_converged(study, stiffening, v_chk[0] / norm, ns, errors[R]["rel"])
    need = {}
    for bc, e in errors.items():
        below = [n for n, r in zip(ns, e["rel"]) if r <= study.threshold]
        need[bc] = below[0] if below else None
    ranking = rank(errors, need, R, study.threshold)

    def pair_fn(a, b, kind):
        def fn(xx):
            wxx = sampling.w if sampling.fixed else axis_rule(length, int(round(xx.size / 8)), 8)[1]
            fa = _fields(study, get(*a), sampling, xx, wxx)
            fb = _fields(study, get(*b), sampling, xx, wxx)
            return (fa.abs, fb.abs) if kind == "abs" else (fa.rel, fb.rel)
        return fn

    checks = {}
    pairs = [("reference pair", (R, n_chk), (R, n_ref))]
    if O is not None:
        pairs += [("A n=1", (O, 1), (R, 1)), (f"A n={ns[-1]}", (O, ns[-1]), (R, ns[-1]))]
    for label, a, b in pairs:
        if get(*a).error or get(*b).error:
            continue
        q = quadrature_check(pair_fn(a, b, "abs"), t, length,
                             samples=(sampling.x, sampling.w) if sampling.fixed else None)
        checks[label] = dataclasses.asdict(q)
    series = {"t": t.tolist(), "reference": _series(study, get(R, n_ref)).tolist()}
    for bc in study.bcs:
        for n in sorted({1, 3, ns[-1]} & set(study.counts(bc))):
            if get(bc, n).error:
                continue
            series[f"{bc} n={n}"] = _series(study, get(bc, n)).tolist()
    return {
        "tables": tables,
        "reference": {"bc": R, "n": n_ref, "check_n": n_chk, "norm": norm, "V_check": v_chk[0],
                      "rel_check": v_chk[0] / norm, "rel_check_frame": v_chk[1] / norm,
                      "threshold_V": study.threshold * norm, "tolerance": study.tolerance},
        "errors": errors,
        "modes_needed": need,
        "ranking": ranking,
        "recommendation": recommendation(ranking, study.threshold, ns),
        "quadrature": checks,
        "series": series,
    }


def _first_frequency(study: ComparisonStudy, bc: str, get) -> float:
    """The set's first elastic frequency: of its 1-mode run, or for a static set of its first run with an
    eigenmode (whose first Ritz frequency is then the FE eigenfrequency), else of its largest run."""
    st = study._static(bc)
    if st is None:
        return get(bc, 1).omega1
    counts = study.counts(bc)
    n = next((m for m in counts if m > st.n_static), counts[-1] if counts else None)
    return get(bc, n).omega1 if n is not None else float("nan")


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


def _check_converged(study: ComparisonStudy, stiffening: bool, rel_check: float, ns: list[int],
                     rel_rule: list[float]) -> None:
    r"""Refuse a reference whose check differs by more than the tolerance, saying which count would do.

    The count is estimated from the rule's errors, assumed to fall as a power of the mode count,
    :math:`e(n) = C\,n^{-p}`: least squares of :math:`\log e` on :math:`\log n` over the compared
    counts and the reference (whose error is about the check's difference, ``rel_check``), then
    :math:`n^* = (C / \text{tol})^{1/p}`.
    """
    tol = study.tolerance
    if rel_check <= tol:
        return
    n_ref, n_chk = study.reference_n
    which = f"{study.body}, {'with' if stiffening else 'without'} stiffening"
    if rel_check != rel_check:  # the check run failed
        raise StudyError(f"the reference's check run ({study.rule_bc} n={n_chk}) failed, so the reference is not "
                         "known to be converged", source=study.system.source, item=f"reference ({which})",
                         fix="give other counts with --reference or [study] reference")
    pts = [(n, e) for n, e in zip(ns, rel_rule) if e == e and e > 0] + [(min(n_ref, n_chk), rel_check)]
    estimate = ""
    if len(pts) >= 2:
        ln_n = np.log([p[0] for p in pts])
        ln_e = np.log([p[1] for p in pts])
        slope, icpt = np.polyfit(ln_n, ln_e, 1)
        n_star = np.exp((icpt - np.log(tol)) / -slope) if slope < -0.25 else np.inf
        if n_star <= MAX_REFERENCE_MODES - 4:
            n_star = max(int(np.ceil(n_star)), max(n_ref, n_chk) + 1)
            check = min(n_star + max(4, n_star // 3), MAX_REFERENCE_MODES)
            estimate = (f"about {n_star} modes would be (the rule's errors fall like n^{slope:.2g}): "
                        f"give --reference {n_star},{check}")
        elif slope < -0.25:
            estimate = (f"more than {MAX_REFERENCE_MODES - 4} modes would be (the rule's errors fall only like "
                        f"n^{slope:.2g}): shorten t_end, raise the threshold, or check the model")
        else:
            estimate = ("the rule's errors do not fall with more modes here: check the time span, the "
                        "tolerances and the model before giving more modes")
    raise StudyError(f"the reference is not converged: {study.rule_bc} with {n_ref} and {n_chk} modes differ by "
                     f"{100 * rel_check:.3g} % of the reference deformation, more than the tolerance "
                     f"{100 * tol:.3g} % (a tenth of the threshold)", source=study.system.source,
                     item=f"reference ({which})",
                     fix=estimate or "give more modes with --reference or [study] reference")


def rank(errors: dict, need: dict, rule: str, threshold: float | None = None) -> list[dict]:
    """The mode sets, best first: fewest modes for the threshold, those that stay below it at every larger
    count before those that rise above it again, then the error at the count needed, then at the largest n.

    A failed run's error (NaN) never counts as below the threshold. ``above_again`` is the first larger
    count whose error exceeds the threshold again (a set that does not converge to the reference).
    """
    rows = []
    for bc, e in errors.items():
        n = need[bc]
        at = e["rel"][e["n"].index(n)] if n else None
        again = None
        if n and threshold is not None:
            again = next((m for m, r in zip(e["n"], e["rel"]) if m > n and not r <= threshold), None)
        rows.append({"set": bc, "rule": bc == rule, "modes_needed": n, "rel_at_needed": at, "above_again": again,
                     "rel": e["rel"], "n": e["n"], "omega1": e["omega1"], "seconds_per_run": e["seconds_per_run"]})
    inf = float("inf")
    rows.sort(key=lambda r: (r["modes_needed"] or inf, r["above_again"] is not None,
                             r["rel_at_needed"] if r["rel_at_needed"] is not None else inf,
                             _last_finite(r["rel"])[1] if _last_finite(r["rel"])[0] is not None else inf))
    return rows


def _last_finite(values):
    finite = [(i, v) for i, v in enumerate(values) if v is not None and v == v]
    return finite[-1] if finite else (None, float("nan"))


def _pct(x: float) -> str:
    return f"{100 * x:.2g} %"


def recommendation(ranking: list[dict], threshold: float, ns: list[int]) -> str:
    """The answer in words: the best set and its count, what the others need, and how the rule's set stands.

    E.g. "pinned-pinned with 1 mode reaches 5 % (3.2 %); free-free needs 3, clamped-pinned more than 7.
    The rule's set is the best."
    """
    thr = f"{100 * threshold:g} %"
    best = ranking[0]

    def needs(r):
        if not r["modes_needed"]:
            return f"more than {ns[-1]}"
        again = r.get("above_again")
        return str(r["modes_needed"]) + (f" (above {thr} again at n={again})" if again else "")

    others = ", ".join(f"{r['set']} {needs(r)}" for r in ranking[1:])
    if best["modes_needed"]:
        n = best["modes_needed"]
        text = f"{best['set']} with {n} mode{'' if n == 1 else 's'} reaches {thr} ({_pct(best['rel_at_needed'])})"
        if best.get("above_again"):
            text += f" but is above it again at n={best['above_again']}"
        if others:
            text += f"; {ranking[1]['set']} needs {needs(ranking[1])}" + (
                "".join(f", {r['set']} {needs(r)}" for r in ranking[2:]))
    else:
        k, last = _last_finite(best["rel"])
        text = (f"no set reaches {thr} within {ns[-1]} modes; the closest is {best['set']}"
                + (f" ({_pct(last)} at n={best['n'][k]})" if k is not None else ""))
    rule = next(r for r in ranking if r["rule"])
    if rule is best:
        return text + ". The rule's set is the best."
    return text + ". " + _rule_standing(best, rule, thr, ns)


def _rule_standing(best: dict, rule: dict, thr: str, ns: list[int]) -> str:
    """How far the rule's set is behind the best one: in modes, else in error at the same count."""
    head = f"The rule's set ({rule['set']}) is not the best"
    if best["modes_needed"] and not rule["modes_needed"]:
        return f"{head}: it does not reach {thr} within {ns[-1]} modes."
    if best["modes_needed"] and rule["modes_needed"] != best["modes_needed"]:
        k = rule["modes_needed"] - best["modes_needed"]
        return f"{head}: it needs {rule['modes_needed']} modes, {k} more than {best['set']}."
    # same count (or neither reaches): compare the errors at one count
    n = best["modes_needed"] or _common_last(best, rule)
    if n is None:
        return f"{head}."
    i = best["n"].index(n)
    rb, rr = best["rel"][i], rule["rel"][i]
    ratio = f", {rr / rb:.2g} times the error" if rb > 0 else ""
    return f"{head}: with {n} mode{'' if n == 1 else 's'} its error is {_pct(rr)} against {_pct(rb)}{ratio}."


def _common_last(a: dict, b: dict) -> int | None:
    both = [n for n, x, y in zip(a["n"], a["rel"], b["rel"]) if x == x and y == y]
    return both[-1] if both else None


def study_specs(study: ComparisonStudy) -> list[RunSpec]:
    """The runs of ``study``: every variant, for every stiffening setting; those of one structure (mode count
    and stiffening) share one derivation (:func:`symflex.studies.runner.with_shares`)."""
    return with_shares([RunSpec(study.system, v, study.scenario) for s in study.stiffening for v in study.variants(s)])


def run_studies(studies, cache_dir: str | Path, *, jobs: int = 1, backend: Backend | str = Backend.PROCESSES,
                progress=None, dask_client=None, scheduler: str | None = None) -> list[dict]:
    """Run (or resume) every variant of every study in one pool, then evaluate each.

    Returns one dict per study, as :func:`run_study`.
    """
    for study in studies:   # before any derivation: a study whose samples cannot be held fails at once
        need = study_memory_bytes(study)
        check_memory(need, item="scenario.n_out", error=StudyError,
                     what=f"the study's {study.scenario.n_out} output times over "
                          f"{sum(len(study.variants(s)) for s in study.stiffening)} runs",
                     per_sample=need / max(int(study.scenario.n_out), 1), n_samples=int(study.scenario.n_out),
                     setting="Scenario.n_out", also="or fewer mode counts")
    specs_by_study = [study_specs(study) for study in studies]
    everything = [s for specs in specs_by_study for s in specs]
    rep = run_all(everything, RunCache(cache_dir), jobs=jobs, backend=backend, progress=progress,
                  dask_client=dask_client, scheduler=scheduler)
    by_variants = [{spec.variant: rep.results[spec.key()] for spec in specs} for specs in specs_by_study]
    parallel = Backend(backend) is Backend.PROCESSES and jobs > 1
    evaluations = _evaluate_studies(list(zip(studies, by_variants)), jobs if parallel else 1)
    out = []
    for study, specs, by_variant, evaluation in zip(studies, specs_by_study, by_variants, evaluations):
        keys = {spec.key() for spec in specs}
        computed = len(keys & rep.computed_keys)
        res = {"study": study.name, "body": study.body,
               "runs": {"total": len(keys), "computed": computed, "cached": len(keys) - computed,
                        "seconds": rep.seconds,
                        "derive_s": sum(r.seconds.get("derive", 0) for r in by_variant.values()),
                        "simulate_s": sum(r.seconds.get("simulate", 0) for r in by_variant.values()),
                        "derivations": sum(r.derivations for r in by_variant.values())}}
        res.update(evaluation)
        out.append(res)
    return out


# The studies and their results that forked evaluation workers read (set before the pool forks them).
_TO_EVALUATE: list = []


def _evaluate_one(i: int) -> dict:
    """The evaluations of study ``i`` of :data:`_TO_EVALUATE`, with and without stiffening."""
    study, by_variant = _TO_EVALUATE[i]
    return {"stiffened" if s else "linear": evaluate(study, by_variant, s) for s in study.stiffening}


def _evaluate_studies(items: list, jobs: int) -> list[dict]:
    """:func:`evaluate` of every ``(study, results)`` of ``items``, the studies in up to ``jobs`` processes.

    The evaluation (material points at the quadrature nodes of every run, the
    common frames, V, the quadrature checks) is numpy work in one process
    per study: after the runs, ``study all``'s two studies are evaluated side
    by side. Forked workers read the results from memory (:data:`_TO_EVALUATE`),
    nothing is pickled but the tables.
    """
    _TO_EVALUATE[:] = items
    try:
        return forked_map(_evaluate_one, [(i,) for i in range(len(items))], jobs)
    finally:
        _TO_EVALUATE.clear()


def forked_map(fn, args: list, jobs: int) -> list:
    """``[fn(*a) for a in args]``, in up to ``jobs`` forked processes (here without ``fork``, or for one
    item or job). Ctrl-C or an error ends the workers at once."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from symflex.studies.runner import _ignore_interrupts, stop_workers
    if jobs < 2 or len(args) < 2 or "fork" not in multiprocessing.get_all_start_methods():
        return [fn(*a) for a in args]
    pool = ProcessPoolExecutor(max_workers=min(jobs, len(args)), mp_context=multiprocessing.get_context("fork"),
                               initializer=_ignore_interrupts)
    try:
        return list(pool.map(fn, *zip(*args)))
    except BaseException:
        stop_workers(pool)
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def run_study(study: ComparisonStudy, cache_dir: str | Path, *, jobs: int = 1,
              backend: Backend | str = Backend.PROCESSES, progress=None) -> dict:
    """Run (or resume) every variant of ``study`` and evaluate it.

    Returns a dict with ``"study"``, ``"body"``, per stiffening setting the
    evaluation of :func:`evaluate` (``"linear"`` and, when run,
    ``"stiffened"``), and ``"runs"`` (computed now / from the cache, seconds).
    """
    return run_studies([study], cache_dir, jobs=jobs, backend=backend, progress=progress)[0]
