"""The rule's set plus static (attachment) modes at the loaded points, ``<rule>+static``, in a study.

What is checked: where the study ranks it (a body with a loaded point its rule's set leaves free: the
double pendulum's elbow; not the slider crank's rod, pinned at both joints), that its coordinates are
counted honestly (``n - s`` eigenmodes, whose frequencies are the analytic pinned-free ones, plus ``s``
static modes), that it reaches the table, JSON, CSV, report and recommendation, and, on real runs, that
its V at equal coordinate count is the V of the same model built by hand through the ordinary model path
(``method = "eigen+static"``, ``bending_y = n - 1``) against the reference built by hand too.
"""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import simpson

from study_common import fake_run, write_crank
from symflex.boundary import choose
from symflex.cli import main
from symflex.flex.modes import modes_for_bc
from symflex.flex.section import Section
from symflex.model import DeformationKind, ModeMethod, StudySettings, load_model
from symflex.simulate.from_system import simulate_system
from symflex.studies import runner
from symflex.studies.comparison import run_study
from symflex.studies.plan import studies_of
from symflex.studies.runner import variant_modeset
from symflex.studies.sets import loaded_points

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def without_study_table(path: Path, folder: Path) -> Path:
    """A copy of a model file without its ``[study]`` tables (so the study's defaults apply)."""
    text = path.read_text().split("\n[study]")[0]
    out = folder / path.name
    out.write_text(text)
    return out


def test_ranked_by_default_where_a_loaded_point_is_free_in_the_rule():
    # double pendulum: link1 hangs at the pin A; the elbow B carries link2 (a joint other than the root's)
    pend = load_model(EXAMPLES / "double_pendulum.toml")
    (study,) = studies_of(pend, StudySettings())
    assert study.bcs[:2] == ("pinned-free", "pinned-free+static")
    (st,) = study.static_sets
    assert (st.bc, st.points, st.n_static) == ("pinned-free", ("B",), 1)   # the transverse force at B
    # tree: the trunk carries the twig at M and a free tip with a joint at B: two static modes
    tree = load_model(EXAMPLES / "branched_tree.toml")
    trunk = next(s for s in studies_of(tree, StudySettings()) if s.body == "trunk")
    assert [(s.points, s.n_static) for s in trunk.static_sets] == [(("M", "B"), 2)]
    # slider crank: the rod's loaded point B (the slider) is pinned in the rule: w(B) = 0 takes no load
    crank = load_model(EXAMPLES / "slider_crank.toml")
    assert loaded_points(crank, crank.body("rod"), choose(crank)) == ("B",)
    (rod,) = studies_of(crank, StudySettings())
    assert rod.static_sets == () and not any("static" in s for s in rod.bcs)
    # switched off, or sets named without it
    assert studies_of(pend, StudySettings(static=False))[0].static_sets == ()
    assert studies_of(pend, StudySettings(sets=("pinned-free", "pinned-pinned")))[0].static_sets == ()
    assert studies_of(pend, StudySettings(sets=("pinned-pinned", "pinned-free+static")))[0].static_sets == (st,)


def test_coordinates_are_counted_honestly():
    """At n coordinates: n - 1 eigenmodes of the pinned-free link (their frequencies the analytic ones,
    24 FE elements: 1e-4) and one static mode, whose Ritz frequency lies above the next eigenfrequency
    (a Rayleigh-Ritz bound); n = 1 is the static mode alone."""
    pend = load_model(EXAMPLES / "double_pendulum.toml")
    (study,) = studies_of(pend, StudySettings(modes=(1, 2, 3, 4)))
    exact = modes_for_bc(1.0, Section(rhoA=2.7, EIz=50.0), "pinned-free", 5)   # the model file's link1
    for n in (1, 2, 3, 4):
        v = study.variant("pinned-free+static", n, False)
        assert v.n == n and v.static_points == ("B",) and v.bc == "pinned-free"
        ms = variant_modeset(study.system, v)
        assert ms.n == n
        np.testing.assert_allclose(ms.omega[:n - 1], exact.omega[:n - 1], rtol=1e-4)
        assert ms.omega[n - 1] > exact.omega[n - 1]
    assert len([v for v in study.variants(False) if v.static_points]) == 4


def test_rule_static_set_in_every_output_and_bad_requests(monkeypatch, capsys, tmp_path):
    monkeypatch.setattr(runner, "execute", fake_run)
    model = without_study_table(EXAMPLES / "double_pendulum.toml", tmp_path)
    out = tmp_path / "out"
    assert main(["study", str(model), "--modes", "1-3", "--no-stiffening", "--backend", "serial", "--out",
                 str(out), "--json"]) == 0
    (doc,) = json.loads(capsys.readouterr().out)
    name = "pinned-free+static"
    assert name in doc["sets"] and name in {r["set"] for r in doc["ranking"]} and name in doc["modes_needed"]
    assert doc["errors"][name]["static"] == {"points": ["B"], "static_modes": 1, "eigenmodes": [0, 1, 2],
                                             "not_run": []}
    assert name in doc["recommendation"]
    csv = (out / "double_pendulum.csv").read_text()
    assert csv.count(f"{name} vs reference") == 3
    report = (out / "report.md").read_text()
    assert f"| {name} |" in report and "n counts every modal coordinate" in report
    # off by the flag: not planned, not run
    assert main(["study", str(model), "--modes", "1-3", "--no-stiffening", "--no-static", "--backend", "serial",
                 "--out", str(out), "--json"]) == 0
    assert name not in json.loads(capsys.readouterr().out)[0]["sets"]
    # asked for where it cannot be (the crank's rod is pinned at its loaded point), on another set, or
    # switched off at the same time: one line, exit 2
    crank = write_crank(tmp_path)
    for target, argv, says in ((crank, ["--bcs", "pinned-pinned,pinned-pinned+static"], "already holds every loaded"),
                               (model, ["--bcs", "pinned-free,free-free+static"], "the rule's set only"),
                               (model, ["--bcs", "pinned-free+static", "--no-static"], "switched off")):
        assert main(["study", str(target), *argv, "--out", str(tmp_path / "bad")]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and says in err and err.startswith(f"symflex: {target}"), err
    assert not (tmp_path / "bad").exists()


def _hand_built(system, method: ModeMethod, n_eigen: int, x: np.ndarray, t_end: float, n_out: int):
    """link1 with ``n_eigen`` eigenmodes by ``method`` through the ordinary model path, its material
    points at ``x`` as named points: (t, positions (n_t, N, 3), modal coordinates of link1)."""
    beam = system.body("link1")
    modes = dataclasses.replace(beam.modes, counts=((DeformationKind.BENDING_Y, n_eigen),), method=method,
                                stiffening=False)
    link = dataclasses.replace(beam, modes=modes, points=tuple(beam.points) + tuple(
        (f"q{i}", float(xi)) for i, xi in enumerate(x)))
    hand = dataclasses.replace(system, bodies=tuple(link if b.name == "link1" else b for b in system.bodies),
                               study=None)
    run = simulate_system(hand, t_end=t_end, n_out=n_out, points=[f"link1.q{i}" for i in range(len(x))])
    tr = run.trajectory
    r = np.stack([np.asarray(tr.outputs[f"link1.q{i}.position"]) for i in range(len(x))], axis=1)
    sl = run.eom.eta_slices["link1"]
    return np.asarray(tr.t), r, sl.stop - sl.start


def test_error_at_equal_coordinates_against_the_same_reference_and_a_hand_built_model(tmp_path):
    """Double pendulum, 0.3 s without stiffening, 1 and 2 coordinates, reference pinned-free 4 modes
    (checked with 5). The static set's V at n = 2 equals the V of the model built by hand with
    ``method = "eigen+static"`` and one eigenmode (two modal coordinates) against the pinned-free 4-mode
    model built by hand, both sampled at Gauss nodes (4 panels x 8) as named points and integrated with
    Simpson in time; the same holds for the rule's set (the control). Every set's relative error is its V
    over one norm, the reference's."""
    system = load_model(EXAMPLES / "double_pendulum.toml")
    t_end, n_out = 0.3, 301
    (study,) = studies_of(system, StudySettings(sets=("pinned-free", "pinned-free+static"), other="clamped-free",
                                                modes=(1, 2), reference=(4, 5), t_end=t_end, n_out=n_out,
                                                stiffening=False))
    ev = run_study(study, tmp_path / "cache", jobs=2)["linear"]
    err = ev["errors"]
    g, w = np.polynomial.legendre.leggauss(8)
    L = system.body("link1").length
    x = np.concatenate([L * (k + 0.5 * (g + 1)) / 4 for k in range(4)])
    wx = np.tile(L * w / 8, 4)
    t, ref, n_ref = _hand_built(system, ModeMethod.EIGEN, 4, x, t_end, n_out)
    _, static, n_static = _hand_built(system, ModeMethod.EIGEN_STATIC, 1, x, t_end, n_out)
    _, rule, _ = _hand_built(system, ModeMethod.EIGEN, 2, x, t_end, n_out)
    assert (n_ref, n_static) == (4, 2)               # one eigenmode + the elbow's static mode

    def V(a, b):
        return simpson(np.linalg.norm(a - b, axis=2) @ wx, x=t)

    assert err["pinned-free+static"]["V"][1] == pytest.approx(V(static, ref), rel=1e-6)
    assert err["pinned-free"]["V"][1] == pytest.approx(V(rule, ref), rel=1e-6)
    norm = ev["reference"]["norm"]
    for name in ("pinned-free", "pinned-free+static", "clamped-free"):
        np.testing.assert_allclose(err[name]["rel"], np.asarray(err[name]["V"]) / norm, rtol=1e-12)
    # the two sets differ (the comparison can tell them apart): 1.5 % and 3.8 % at n = 2
    assert err["pinned-free+static"]["rel"][1] > 2 * err["pinned-free"]["rel"][1]


def test_report_says_why_a_set_holding_the_loaded_free_end_beats_the_rule():
    """The double pendulum's numbers (docs/studies.md, stiffened: pinned-pinned 1.15 % and pinned-free
    3.98 % at n = 2): the report names the held end, its point, and the static set's error at that
    count; the slider crank's rod (no end the rule leaves free) and a light second link (rule best) get
    no such line."""
    from symflex.studies.comparison import rank
    from symflex.studies.report import loaded_end_findings

    pend = load_model(EXAMPLES / "double_pendulum.toml")
    (study,) = studies_of(pend, StudySettings(modes=(1, 2, 3)))
    assert study.loaded_points == (("B", 1.0),)
    ns = [1, 2, 3]
    errors = {"pinned-free": {"n": ns, "rel": [0.125, 0.0398, 0.0153], "omega1": 66.3, "seconds_per_run": 1.0},
              "pinned-pinned": {"n": ns, "rel": [0.0728, 0.0115, 0.00268], "omega1": 42.5, "seconds_per_run": 1.0},
              "pinned-free+static": {"n": ns, "rel": [0.2, 0.03, 0.004], "omega1": 66.3, "seconds_per_run": 1.0},
              "clamped-free": {"n": ns, "rel": [0.874, 0.0732, 0.0285], "omega1": 15.1, "seconds_per_run": 1.0}}
    need = {"pinned-free": 2, "pinned-pinned": 2, "pinned-free+static": 2, "clamped-free": 3}
    ev = {"ranking": rank(errors, need, "pinned-free", 0.05), "errors": errors}
    (line,) = loaded_end_findings(study, ev)
    assert line.startswith("pinned-pinned ranks above the rule's pinned-free (1.15 % against 3.98 % with 2 modes)")
    assert "x = 1 (point B)" in line and "pinned-free+static, the rule's set with the static mode of that load, " \
                                       "is at 3 % with 2 coordinates." in line
    errors["pinned-pinned"]["rel"] = [0.296, 0.0478, 0.0121]      # link2 of 0.1 kg: the rule is best
    assert loaded_end_findings(study, {"ranking": rank(errors, need, "pinned-free", 0.05), "errors": errors}) == []
    crank = load_model(EXAMPLES / "slider_crank.toml")
    (rod,) = studies_of(crank, StudySettings(modes=(1, 2, 3)))
    errs = {"pinned-pinned": {"n": ns, "rel": [0.2, 0.1, 0.04], "omega1": 817.0, "seconds_per_run": 1.0},
            "pinned-free": {"n": ns, "rel": [0.1, 0.02, 0.01], "omega1": 1276.0, "seconds_per_run": 1.0}}
    ranked = rank(errs, {"pinned-pinned": 3, "pinned-free": 2}, "pinned-pinned", 0.05)
    assert loaded_end_findings(rod, {"ranking": ranked, "errors": errs}) == []


def test_published_tables_only_beside_their_own_other_set():
    """Heckmann's double-pendulum tables compare clamped-free with the rule: with --other pinned-pinned
    they are not shown beside the other comparison (they were, in the report and the V plot)."""
    pend = load_model(ROOT / "symflex" / "data" / "double_pendulum.toml")
    base = pend.study
    (own,) = studies_of(pend, base)
    assert own.other_bc == "clamped-free" and set(own.published_tables) == {"A", "B", "C"}
    (other,) = studies_of(pend, dataclasses.replace(base, other="pinned-pinned"))
    assert other.other_bc == "pinned-pinned" and other.published_tables == {} and other.published_threshold is None
    (same,) = studies_of(pend, dataclasses.replace(base, other="clamped-free", modes=(1, 2)))
    assert set(same.published_tables) == {"A", "B", "C"}
