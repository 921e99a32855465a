"""``symflex study`` on FE bodies (``type = "fe"``): sets per interface point, the same answer as for beams.

The independent check: the double pendulum's first link written as 24 in-plane frame elements
(``fe_common.beam_structure``) studied with the sets ``A:held,B:free`` (the rule), ``A:held,B:held`` and
``A:free,B:free`` gives the numbers of the analytic-beam study of the same link with ``pinned-free``,
``pinned-pinned`` and ``free-free``: the errors against the reference, the modes each set needs, the ranking,
the first frequencies and tables A, B, C, to the FE discretisation's accuracy (the FE study samples V at the
25 nodes with lumped weights, the beam study at 32 Gauss points).
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from fe_common import EXAMPLES, LINK1, ROD, beam_structure, with_fe_body
from symflex.boundary import choose
from symflex.cli import main
from symflex.model import load_model
from symflex.studies.comparison import run_study
from symflex.studies.metrics import CommonFrame
from symflex.studies.plan import studies_of
from symflex.studies.sets import fe_admissible_sets, fe_points, fe_set_name

#: The compared settings: short, so that each study takes a few seconds.
COMMON = ["--modes", "1-3", "--reference", "6,8", "--t-end", "0.3", "--n-out", "301", "--no-stiffening"]
FE_SETS = "A:held,B:free,A:held,B:held,A:free,B:free"
BEAM_OF = {"A:held,B:free": "pinned-free", "A:held,B:held": "pinned-pinned", "A:free,B:free": "free-free"}


def _fe_model(folder, example, body, data, count=3) -> str:
    """The example with ``body`` as an FE body and its [study] table replaced by one for the FE body."""
    text = with_fe_body(example, body, beam_structure(folder, **data), count=count)
    if "[study]" in text:
        text = text[:text.index("[study]")]
    path = folder / f"{body}_fe.toml"
    path.write_text(text + f'\n[study]\nname = "fe-{body}"\nbody = "{body}"\n')
    return str(path)


@pytest.fixture(scope="module")
def link_model(tmp_path_factory):
    return _fe_model(tmp_path_factory.mktemp("fe_link"), "double_pendulum.toml", "link1", LINK1)


@pytest.fixture(scope="module")
def fe_run(link_model, tmp_path_factory):
    """The FE link's study as a user runs it: the JSON document and the output folder."""
    out = tmp_path_factory.mktemp("fe_out")
    import contextlib
    import io
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        status = main(["study", link_model, "--bcs", FE_SETS, "--other", "A:free,B:free", "--json",
                       "--out", str(out), "--jobs", "2"] + COMMON)
    assert status == 0
    return json.loads(buf.getvalue())[0], out


@pytest.fixture(scope="module")
def beam_run(tmp_path_factory):
    """The analytic-beam study of the same link, same sets, counts, scenario (by the same code)."""
    system = load_model(EXAMPLES / "double_pendulum.toml")
    settings = dataclasses.replace(system.study, sets=tuple(BEAM_OF.values()), other="free-free", modes=(1, 2, 3),
                                   reference=(6, 8), t_end=0.3, n_out=301, stiffening=False, published=None)
    study = studies_of(system, settings)[0]
    return run_study(study, tmp_path_factory.mktemp("beam_cache"), jobs=2)["linear"]


def test_fe_link_study_gives_the_analytic_beam_study(fe_run, beam_run):
    fe, beam = fe_run[0], beam_run
    assert fe["rule"] == "A:held,B:free" and fe["sets"] == list(BEAM_OF)
    # the reference deformation and its check (the denominators of every relative error)
    assert fe["reference"]["norm"] == pytest.approx(beam["reference"]["norm"], rel=2e-3)
    assert fe["reference"]["rel_check"] == pytest.approx(beam["reference"]["rel_check"], rel=2e-2)
    for fe_set, beam_set in BEAM_OF.items():
        e_fe, e_beam = fe["errors"][fe_set], beam["errors"][beam_set]
        # errors against the reference: the sets differ by factors of 2 and more, the FE from the beam
        # by the node rule and 24 elements (measured up to 2.8e-3 relative)
        np.testing.assert_allclose(e_fe["rel"], e_beam["rel"], rtol=1e-2)
        assert e_fe["omega1"] == pytest.approx(e_beam["omega1"], rel=1e-5)
        assert fe["modes_needed"][fe_set] == beam["modes_needed"][beam_set]
    assert [BEAM_OF[r["set"]] for r in fe["ranking"]] == [r["set"] for r in beam["ranking"]]
    for tab in ("A", "B", "C"):
        np.testing.assert_allclose(fe["tables"][tab]["V"], beam["tables"][tab]["V"], rtol=1e-2)
    # the answer in the same words, with the FE set names
    words = beam["recommendation"]
    for fe_set, beam_set in BEAM_OF.items():
        words = words.replace(beam_set, fe_set)
    assert fe["recommendation"].split("(")[0] == words.split("(")[0]


def test_fe_study_writes_the_report_json_and_csv(fe_run):
    doc, out = fe_run
    assert doc["body"] == "link1" and doc["frame"] == "pinned-mean"
    assert doc["recommendation"].startswith("A:held,B:free with 1 mode reaches 5 %")
    assert (out / "report.md").read_text().count("A:held,B:held") >= 1
    csv = (out / "fe-link1.csv").read_text()
    assert "A:free,B:free vs reference" in csv
    assert json.loads((out / "fe-link1.json").read_text())["sets"] == list(BEAM_OF)
    # an FE body's nodes are fixed samples: V refined in time only
    q = doc["quadrature"]["reference pair"]
    assert q["rel_change_axis"] is None and q["rel_change_time"] < 1e-2


def test_default_sets_of_an_fe_body_on_a_tree_and_on_a_loop(link_model, tmp_path):
    system = load_model(link_model)
    body = system.body("link1")
    points = fe_points(system, body, choose(system))
    assert [(p.point, p.held, p.rule) for p in points] == [("A", ("ux", "uy"), ("ux", "uy")), ("B", ("ux", "uy"), ())]
    names = [fe_set_name(points, s) for s in fe_admissible_sets(points)]
    # the rule's first; A:held,B:held holds the rigid stretch twice (statically indeterminate): not a default
    assert names[0] == "A:held,B:free" and "A:held,B:held" not in names
    assert {"A:free,B:free", "A:free,B:held", "A:clamped,B:free"} <= set(names)
    study = studies_of(system, dataclasses.replace(system.study, modes=(1, 2, 3)))[0]
    assert study.bcs[:3] == ("A:held,B:free", "A:held,B:free+static", "A:held,B:free+craig-bampton")
    # the elbow passes its two in-plane forces: two static modes at B; Craig-Bampton: the constraint modes
    # of rz at A and ux, uy, rz at B, less the rotation about A the conditions leave
    static, cb = study.static_sets
    assert (static.points, static.n_static) == (("B",), 2)
    assert (cb.points, cb.n_static, cb.method) == (("A", "B"), 3, "craig-bampton")
    assert (study.frame, study.frame_x, study.probe, study.stiffening) == (CommonFrame.PINNED_MEAN, ("A", None),
                                                                          "B", (False,))
    crank = load_model(_fe_model(tmp_path, "slider_crank.toml", "rod", ROD))
    study = studies_of(crank, dataclasses.replace(crank.study, modes=(1, 2), static=False))[0]
    # on the loop the rule holds both pins; the chord through them; the probe at mid-span
    assert study.rule_bc == "A:held,B:held" and study.other_bc == "A:free,B:free"
    assert (study.frame, study.frame_x, study.probe) == (CommonFrame.CHORD, ("A", "B"), "M")


@pytest.mark.parametrize("argv, says", [
    (["--bcs", "A:pinned"], ("--bcs (link1)", "unknown condition 'pinned' at point A", "held, free")),
    (["--bcs", "M:held"], ("--bcs (link1)", "'M' is not an interface point with a joint", "A, B")),
    (["--bcs", "A:rz"], ("--bcs (link1)", "rz held at point A, where joint shoulder frees it")),
    (["--bcs", "pinned-free"], ("--bcs (link1)", "is not an FE mode set", "A:held,B:free")),
    (["--other", "A:held,B:free"], ("--other", "the rule's own set")),
    (["--body", "link2", "--bcs", "A:held"], ("--body", "'link2' is a rigid body")),
    (["--probe", "0.5"], ("--probe", "is not a point of the FE body")),
])
def test_bad_fe_study_input_is_one_line(link_model, argv, says, capsys, tmp_path):
    assert main(["study", link_model, "--out", str(tmp_path / "out")] + argv) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("symflex: ") and "(fix: " in lines[0], err
    for text in says:
        assert text in lines[0], lines[0]
    assert not (tmp_path / "out").exists()


def test_best_fit_frame_of_a_body_that_does_not_move_in_a_plane():
    """An FE space frame's points (not in one plane): the pinned mean frame is the best-fit rotation about
    the origin (Kabsch). A rigid rotation and translation of the cloud gives d = 0; a small deformation u
    mass-orthogonal to the infinitesimal rotations (sum w xi x u = 0) is recovered to second order in u."""
    from symflex.studies.metrics import common_frame_deformation
    rng = np.random.default_rng(3)
    xi = rng.normal(size=(40, 3))
    w = rng.uniform(0.5, 1.5, 40)
    t = np.linspace(0.0, 1.0, 7)
    # a rotation about a tilted axis, by an angle growing in time, and a translation
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    Q = np.stack([np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K for a in 1.3 * t])
    o = np.outer(t, [0.3, -0.2, 0.5])
    u = 1e-3 * rng.normal(size=(40, 3))
    # make u mass-orthogonal to the infinitesimal rotations about the origin: remove its part alpha x xi
    A = sum(wk * (np.dot(x, x) * np.eye(3) - np.outer(x, x)) for wk, x in zip(w, xi))
    alpha = np.linalg.solve(A, sum(wk * np.cross(x, uk) for wk, x, uk in zip(w, xi, u)))
    u = u - np.cross(alpha, xi)
    for field, expect, tol in ((np.zeros_like(u), 0.0, 1e-12), (u, u, 2e-6)):
        pts = o[:, None, :] + np.einsum("tij,kj->tki", Q, xi + field)
        d = common_frame_deformation(pts, xi, o, pts[:, 0], CommonFrame.PINNED_MEAN, weights=w,
                                     origin_x=np.zeros(3))
        np.testing.assert_allclose(d, np.broadcast_to(expect, d.shape), atol=tol)


def test_static_modes_alone_on_a_structure_with_a_rigid_mode_left():
    """Regression: ``eigen+static`` with no eigenmode on the hinged tower (one rigid mode left) failed in the
    eigensolver ("stiffness matrix is not positive semi-definite"), so a study of the tower with as many
    modal coordinates as static modes could not be planned. The three static modes of the ball joint's
    forces at the top alone are the first three coordinates of the 4-coordinate set's span: their Ritz
    frequencies lie above that set's (Rayleigh-Ritz: a subspace gives upper bounds)."""
    import warnings
    from symflex.studies.runner import Variant, variant_modeset
    system = load_model(EXAMPLES / "fe_tower.toml")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        alone = variant_modeset(system, Variant("tower", "base:held,top:free", 3, static_points=("top",)))
        more = variant_modeset(system, Variant("tower", "base:held,top:free", 4, static_points=("top",)))
    assert alone.n == 3 and np.all(np.isfinite(alone.omega))
    assert np.all(alone.omega >= more.omega[:3] * (1 - 1e-9))


def test_craig_bampton_set_of_the_fe_link_bounds_and_approaches_the_first_eigenfrequency(link_model):
    """Rayleigh-Ritz: the Craig-Bampton set's subspace gives upper bounds of the structure's eigenfrequencies,
    which fall towards them as fixed-interface modes are added (3 constraint modes + 0, 1, 2, 4)."""
    import warnings
    from symflex.studies.runner import CRAIG_BAMPTON, Variant, variant_modeset
    system = load_model(link_model)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        exact = variant_modeset(system, Variant("link1", "A:held,B:free", 3)).omega[0]
        cb = [variant_modeset(system, Variant("link1", "A:held,B:free", n, method=CRAIG_BAMPTON)) for n in (3, 4, 5, 7)]
    assert [m.n for m in cb] == [3, 4, 5, 7]
    first = np.array([m.omega[0] for m in cb])
    assert np.all(first >= exact * (1 - 1e-10)) and np.all(np.diff(first) <= 1e-9 * exact)
    assert first[0] / exact - 1 > 0.1 and first[-1] / exact - 1 < 1e-3
