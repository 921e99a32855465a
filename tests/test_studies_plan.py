"""What ``symflex study MODEL.toml`` plans: bodies, admissible mode sets, the other set, frames, settings.

The admissible sets are checked against lists written out by hand from the
definition in docs/studies.md (a joint admits the conditions among its own,
free, and clamped where it holds the displacement; statically indeterminate
sets are left out): nothing here is read back from the code's own output.
"""

import dataclasses
import tomllib
import warnings
from pathlib import Path

import pytest

from symflex.boundary import BendingBC, choose
from symflex.errors import ModelError, StudyError
from symflex.model import DeformationKind, StudySettings, load_model, system_from_dict
from symflex.studies.metrics import CommonFrame
from symflex.studies.plan import held_system, studies_of
from symflex.studies.sets import StudyWarning, admissible_sets, check_set, indeterminate, parse_set, set_name

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
P, F, C, S = BendingBC.PINNED, BendingBC.FREE, BendingBC.CLAMPED, BendingBC.SLIDING


def quiet(fn, *a, **k):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn(*a, **k)


def sets_of(path, body):
    system = load_model(path)
    beam = next(b for b in system.flexible_bodies if b.name == body)
    return [set_name(p) for p in admissible_sets(system, beam, quiet(choose, system))]


def test_beam_between_two_revolute_joints_on_a_loop():
    # each end: pinned (the joint's DOF), free, clamped (tangent frame at the joint);
    # of the 9 pairs clamped-pinned, pinned-clamped and clamped-clamped have 3 or 4 conditions
    expected = ["pinned-pinned", "pinned-free", "free-pinned", "free-free", "free-clamped", "clamped-free"]
    assert sets_of(EXAMPLES / "slider_crank.toml", "rod") == expected
    assert sets_of(EXAMPLES / "four_bar.toml", "coupler") == expected


def test_tree_beam_with_a_free_tip_and_one_with_a_joint_at_its_tip():
    # twig: no joint at x = L, so only free there; the rule's pinned-free first
    assert sets_of(EXAMPLES / "branched_tree.toml", "twig") == ["pinned-free", "free-free", "clamped-free"]
    # double pendulum link: the elbow (a leaf joint, free by the rule) still admits pinned and clamped
    assert sets_of(EXAMPLES / "double_pendulum.toml", "link1") == [
        "pinned-free", "pinned-pinned", "free-pinned", "free-free", "free-clamped", "clamped-free"]


def test_clamped_root_admits_its_subsets():
    # a fixed joint at the root holds u_y and theta_z: clamped (rule), pinned, free, sliding
    assert sets_of(EXAMPLES / "spin_up_beam.toml", "beam") == ["clamped-free", "pinned-free", "free-free",
                                                              "sliding-free"]


def test_indeterminate_sets():
    L = 2.0
    assert not indeterminate((P, P), L) and not indeterminate((C, F), L) and not indeterminate((P, S), L)
    assert indeterminate((C, P), L) and indeterminate((C, C), L) and indeterminate((P, C), L)
    assert indeterminate((S, S), L)            # w'(0) = w'(L) = 0: dependent on the rigid rotation
    assert not indeterminate((F, F), L)


def test_check_set_refuses_what_a_joint_does_not_admit_and_warns_for_indeterminate():
    system = load_model(EXAMPLES / "slider_crank.toml")
    rod = system.flexible_bodies[0]
    with pytest.raises(StudyError, match=r"sliding at x = 0 \(point A\): joint rod_pin gives pinned") as exc:
        check_set(system, rod, (S, F))
    assert "pinned, free, clamped" in exc.value.fix
    tree = load_model(EXAMPLES / "branched_tree.toml")
    twig = next(b for b in tree.flexible_bodies if b.name == "twig")
    with pytest.raises(StudyError, match="has no joint"):
        check_set(tree, twig, (P, P))
    with pytest.warns(StudyWarning, match="statically indeterminate"):
        check_set(system, rod, (C, P))


def test_parse_set_words():
    assert parse_set("supported-free") == (P, F)
    assert parse_set(" Clamped-Free ") == (C, F)
    for bad in ("pinned", "pinned-free-free", "bolted-free", ""):
        with pytest.raises(StudyError):
            parse_set(bad)


def test_defaults_of_a_two_beam_model_study_each_beam_with_the_other_held():
    system = load_model(EXAMPLES / "four_bar_flexible.toml")
    studies = quiet(studies_of, system)
    assert [s.body for s in studies] == ["coupler", "rocker"]
    assert [s.name for s in studies] == ["four_bar_flexible-coupler", "four_bar_flexible-rocker"]
    n_ref = system.study.reference[0]
    for st in studies:
        assert st.rule_bc == "pinned-pinned" and st.other_bc == "free-free" and len(st.bcs) == 6
        assert st.frame is CommonFrame.CHORD and st.frame_x == (0.0, None) and st.probe == 0.5
        other = next(b for b in st.system.flexible_bodies if b.name != st.body)
        assert other.modes.count(DeformationKind.BENDING_Y) == n_ref
        assert st.system.study is None
        assert st.stiffening == (False,) and st.modes == (1, 2, 3) and st.reference_n == (6, 8)
        assert st.scenario.t_end == 0.3 and st.scenario.n_out == 601


def test_common_frame_and_probe_follow_the_body_role():
    pend = quiet(studies_of, load_model(EXAMPLES / "double_pendulum.toml"))[0]
    assert pend.frame is CommonFrame.PINNED_MEAN and pend.probe == 1.0 and pend.frame_x == (0.0, None)
    spin = quiet(studies_of, load_model(EXAMPLES / "spin_up_beam.toml"), StudySettings(sets=("clamped-free",)))[0]
    assert spin.frame is CommonFrame.TANGENT and spin.probe == 1.0
    crank = quiet(studies_of, load_model(EXAMPLES / "slider_crank.toml"))[0]
    assert crank.frame is CommonFrame.CHORD and crank.probe == 0.5
    named = quiet(studies_of, load_model(EXAMPLES / "slider_crank.toml"),
                  StudySettings(frame="mean", probe="B", sets=("pinned-pinned",)))[0]
    assert named.frame is CommonFrame.MEAN and named.probe == 1.0


def test_other_set_defaults():
    # the rule gives pinned-pinned: the other is free-free, and the rule's set is always compared
    crank = quiet(studies_of, load_model(EXAMPLES / "slider_crank.toml"), StudySettings(sets=("free-free",)))[0]
    assert crank.bcs == ("pinned-pinned", "free-free") and crank.other_bc == "free-free"
    given = quiet(studies_of, load_model(EXAMPLES / "slider_crank.toml"),
                  StudySettings(sets=("pinned-pinned",), other="clamped-free"))[0]
    assert given.bcs == ("pinned-pinned", "clamped-free") and given.other_bc == "clamped-free"


FREE_BEAM = """
name = "floating"
[[bodies]]
name = "ground"
type = "ground"
points = { O = [0.0, 0.0, 0.0] }
[[bodies]]
name = "beam"
type = "beam"
length = 1.0
rhoA = 1.0
EI = 10.0
points = { A = 0.0, B = 1.0 }
[[joints]]
name = "float"
kind = "planar"
parent = "ground.O"
child = "beam.A"
"""


def test_a_beam_that_no_joint_holds_has_only_free_free_and_no_tables():
    system = system_from_dict(tomllib.loads(FREE_BEAM))
    (st,) = quiet(studies_of, system)
    # a planar joint frees u_y and theta_z: the rule gives free-free, nothing else is admitted
    assert st.rule_bc == "free-free" and st.bcs == ("free-free",) and st.other_bc is None
    assert st.frame is CommonFrame.MEAN


def test_held_system_keeps_the_other_kinds_and_drops_the_study():
    system = load_model(EXAMPLES / "four_bar_flexible.toml")
    held = held_system(system, "coupler", 9)
    assert held.body("coupler").modes == system.body("coupler").modes
    assert held.body("rocker").modes.counts == ((DeformationKind.BENDING_Y, 9),)
    assert held.study is None and system.study is not None


def test_study_table_round_trip_and_errors(tmp_path):
    text = (EXAMPLES / "slider_crank.toml").read_text()
    system = load_model(EXAMPLES / "slider_crank.toml")
    st = system.study
    assert st.name == "slider-crank" and st.body == ("rod",) and st.other == "free-free"
    assert st.modes == tuple(range(1, 8)) and st.reference == (12, 16) and st.threshold == 0.05
    assert st.t_end == pytest.approx(4 * 3.141592653589793 / 150.0, rel=1e-15)
    assert st.published.label == "Heckmann 2010" and dict(st.published.tables)["A"][2] == 2.59
    for line, item in (('threshold = 0', "study.threshold"), ('threshold = 2', "study.threshold"),
                       ('modes = "0-3"', "study.modes"), ('modes = "1-x"', "study.modes"),
                       ('reference = [12, 12]', "study.reference"), ('n_out = 3', "study.n_out"),
                       ('frame = "wobbly"', "study.frame"), ('stiffening = "yes"', "study.stiffening"),
                       ('probe = 1.5', "study.probe"), ('lenght = 1', "study")):
        bad = text.split("[study]")[0] + f"[study]\n{line}\n"
        path = tmp_path / "bad.toml"
        path.write_text(bad)
        with pytest.raises(ModelError) as exc:
            load_model(path)
        assert exc.value.item == item and str(path) in str(exc.value), line


def test_errors_name_the_setting_and_the_flag():
    system = load_model(EXAMPLES / "slider_crank.toml")
    base = dataclasses.replace(system.study, sets=())
    with pytest.raises(StudyError) as exc:
        quiet(studies_of, system, dataclasses.replace(base, body=("crank",)), items={"body": "--body"})
    assert exc.value.item == "--body" and "rigid body" in exc.value.message and exc.value.fix == "name one of: rod"
    with pytest.raises(StudyError, match="no body 'nope'"):
        quiet(studies_of, system, dataclasses.replace(base, body=("nope",)))
    with pytest.raises(StudyError, match="must exceed the largest compared count 12"):
        quiet(studies_of, system, dataclasses.replace(base, modes=tuple(range(1, 13))))
    with pytest.raises(StudyError, match="rule's own set"):
        quiet(studies_of, system, dataclasses.replace(base, other="pinned-pinned"))
    with pytest.raises(StudyError, match="unknown parameter 'omega'"):
        quiet(studies_of, system, dataclasses.replace(base, angle_rate="omega"))
