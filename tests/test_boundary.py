"""The boundary-condition rule (symflex.boundary): joint DOF, tree and loop roles, overrides."""

import warnings
from pathlib import Path

import pytest

from symflex.boundary import (AxialBC, BendingBC, BoundaryWarning, ReferenceFrame, Rule, choose, parse_bc)
from symflex.errors import ModeError, ModelError
from symflex.model import (BeamSection, DeformationKind as K, FlexibleBeam, Ground, Joint, JointKind, ModeRequest,
                           RigidBody, System, load_model)

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
ALL = tuple((k, 1) for k in K)
F, P, C, S = BendingBC.FREE, BendingBC.PINNED, BendingBC.CLAMPED, BendingBC.SLIDING
AFREE, AFIX = AxialBC.FREE, AxialBC.FIXED


def beam(name, overrides=(), counts=ALL, **points):
    return FlexibleBeam(name, 1.0, BeamSection(rhoA=1.0, EIz=1.0, EA=1.0, GJ=1.0, rhoIp=1.0),
                        points=points or {"A": 0.0, "B": 1.0}, modes=ModeRequest(counts=counts, overrides=overrides))


def rigid(name, *points):
    return RigidBody(name, 1.0, points={p: (0.0, 0.0, 0.0) for p in points})


def joint(name, parent, child, kind=JointKind.REVOLUTE, **axes):
    (pb, pp), (cb, cp) = parent.split("."), child.split(".")
    return Joint(name, kind, pb, pp, cb, cp, **axes)


def system(bodies, joints):
    ground = Ground(points={"O": (0.0, 0.0, 0.0), "P": (1.0, 0.0, 0.0)})
    return System("t", (ground,) + tuple(bodies), tuple(joints))


def bcs(choice, body, kind):
    """Conditions of one kind along the beam, as a tuple of enums."""
    return tuple(e.bc for e in choice.body(body).of_kind(kind))


def quiet_choose(s, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("error", BoundaryWarning)  # the rule alone never warns
        return choose(s, **kw)


# ------------------------------------------------------------------ examples of Heckmann 2010
def test_slider_crank_rod_is_supported_supported_in_the_chord_frame():
    choice = quiet_choose(load_model(EXAMPLES / "slider_crank.toml"))
    rod = choice.body("rod")
    assert bcs(choice, "rod", K.BENDING_Y) == (P, P)
    assert rod.frame(K.BENDING_Y) is ReferenceFrame.CHORD
    assert [e.joint for e in rod.ends] == ["rod_pin", "piston_pin"]
    assert all(e.rule is Rule.LOOP_JOINT and "Proposal II" in e.reason for e in rod.ends)
    assert rod.end_pair(K.BENDING_Y) == (P, P)


def test_double_pendulum_link_is_pinned_free_partial_buckens():
    choice = quiet_choose(load_model(EXAMPLES / "double_pendulum.toml"))
    link = choice.body("link1")
    assert bcs(choice, "link1", K.BENDING_Y) == (P, F)
    assert link.frame(K.BENDING_Y) is ReferenceFrame.PARTIAL_BUCKENS
    a, b = link.of_kind(K.BENDING_Y)
    assert a.reason == "Proposal I: root-side joint 'shoulder' (revolute) constrains u_y, frees theta_z -> pinned"
    assert a.rule is Rule.ROOT_JOINT and b.rule is Rule.LEAF_JOINT
    assert "'elbow'" in b.reason and "leaves" in b.reason and b.reason.endswith("-> free")


# ---------------------------------------------------------------- joint kinds
# (kind, axes, expected at the joint end: axial, bending_y, bending_z, torsion)
X_AXIS = dict(axis=(1.0, 0.0, 0.0), axis2=(0.0, 1.0, 0.0))
JOINT_CASES = [
    (JointKind.FIXED, {}, (AFIX, C, C, AFIX)),
    (JointKind.REVOLUTE, {}, (AFIX, P, C, AFIX)),
    (JointKind.REVOLUTE, X_AXIS, (AFIX, C, C, AFREE)),
    (JointKind.PRISMATIC, X_AXIS, (AFREE, C, C, AFIX)),
    (JointKind.PRISMATIC, {}, (AFIX, C, S, AFIX)),
    (JointKind.CYLINDRICAL, X_AXIS, (AFREE, C, C, AFREE)),
    (JointKind.CYLINDRICAL, {}, (AFIX, P, S, AFIX)),
    (JointKind.UNIVERSAL, {}, (AFIX, P, C, AFREE)),
    (JointKind.SPHERICAL, {}, (AFIX, P, P, AFREE)),
    (JointKind.PLANAR, {}, (AFREE, F, C, AFIX)),
    (JointKind.FREE, {}, (AFREE, F, F, AFREE)),
]


@pytest.mark.parametrize("kind, axes, expected", JOINT_CASES,
                         ids=[f"{c[0].value}{'-x' if c[1] else ''}" for c in JOINT_CASES])
def test_joint_kind_at_the_root_end(kind, axes, expected):
    choice = quiet_choose(system([beam("b")], [joint("j", "ground.O", "b.A", kind, **axes)]))
    got = tuple(choice.body("b").at("A", k).bc for k in K)
    assert got == expected
    for k in K:  # the tip has no joint
        tip = choice.body("b").at("B", k)
        assert tip.bc.value == "free" and tip.joint is None and tip.rule is Rule.NO_JOINT


def test_free_joint_gives_buckens_frames():
    b = quiet_choose(system([beam("b")], [joint("j", "ground.O", "b.A", JointKind.FREE)])).body("b")
    assert all(b.frame(k) is ReferenceFrame.BUCKENS for k in K)


def test_fixed_joint_gives_tangent_frames():
    b = quiet_choose(system([beam("b")], [joint("j", "ground.O", "b.A", JointKind.FIXED)])).body("b")
    assert all(b.frame(k) is ReferenceFrame.TANGENT for k in K)


def test_joint_frame_is_mapped_into_the_body_frame():
    """A hinge about the beam's own y axis (child_axis) bends it in the x-z plane."""
    j = joint("j", "ground.O", "b.A", child_axis=(0.0, 1.0, 0.0), child_axis2=(1.0, 0.0, 0.0))
    choice = quiet_choose(system([beam("b")], [j]))
    assert choice.body("b").at("A", K.BENDING_Z).bc is P
    assert choice.body("b").at("A", K.BENDING_Y).bc is C
    assert "frees theta_y" in choice.body("b").at("A", K.BENDING_Z).reason


def test_beam_as_declared_parent_uses_its_side_of_the_joint():
    j = Joint("j", JointKind.REVOLUTE, "b", "A", "ground", "O", axis=(0.0, 1.0, 0.0), axis2=(1.0, 0.0, 0.0),
              child_axis=(0.0, 0.0, 1.0), child_axis2=(1.0, 0.0, 0.0))
    choice = quiet_choose(system([beam("b")], [j]))
    assert choice.body("b").at("A", K.BENDING_Z).bc is P  # axis is given in the parent (beam) frame
    assert choice.topology.tree[0].reversed


def test_oblique_axis_asks_for_an_override():
    j = joint("j", "ground.O", "b.A", child_axis=(0.0, 1.0, 1.0), child_axis2=(1.0, 0.0, 0.0))
    with pytest.raises(ModelError, match="oblique") as info:
        choose(system([beam("b")], [j]))
    assert info.value.item == "bodies.b.modes.override.A" and "override" in info.value.fix
    overrides = (("A", K.BENDING_Y, "pinned"), ("A", K.BENDING_Z, "pinned"))
    b = quiet_choose(system([beam("b", overrides)], [j])).body("b")
    assert b.at("A", K.BENDING_Y).overridden and "cannot decide" in b.at("A", K.BENDING_Y).reason
    assert b.at("A", K.TORSION).bc is AFIX  # theta_x is orthogonal to the axis: constrained
    # Only the kinds the body asks modes of are decided, so bending_y alone needs only its override.
    only_y = beam("b", (("A", K.BENDING_Y, "pinned"),), counts=((K.BENDING_Y, 2),))
    assert quiet_choose(system([only_y], [j])).body("b").kinds == (K.BENDING_Y,)


def test_two_counted_joints_at_one_point_add_their_constraints():
    # A slide along x and a hinge at the same point form a loop: both count.
    s = system([beam("b")], [joint("slide", "ground.O", "b.A", JointKind.PRISMATIC, **X_AXIS),
                             joint("hinge", "ground.O", "b.A")])
    e = quiet_choose(s).body("b").at("A", K.AXIAL)
    assert e.bc is AFIX and e.joint == "slide+hinge" and e.rule is Rule.LOOP_JOINT


# ---------------------------------------------------------------- topologies
def test_chain_middle_beam_root_side_counts_leaf_side_free():
    s = system([rigid("a", "A", "B"), beam("b"), rigid("c", "A")],
               [joint("j1", "ground.O", "a.A"), joint("j2", "a.B", "b.A"), joint("j3", "b.B", "c.A", JointKind.FIXED)])
    choice = quiet_choose(s)
    assert bcs(choice, "b", K.BENDING_Y) == (P, F)  # the weld toward the leaves gives no condition
    assert bcs(choice, "b", K.AXIAL) == (AFIX, AFREE)


def test_branched_tree_example():
    choice = quiet_choose(load_model(EXAMPLES / "branched_tree.toml"))
    assert bcs(choice, "trunk", K.BENDING_Y) == (P, F, F)
    assert choice.body("trunk").frame(K.BENDING_Y) is ReferenceFrame.PARTIAL_BUCKENS
    assert bcs(choice, "twig", K.BENDING_Y) == (P, F)
    assert choice.body("trunk").end_pair(K.BENDING_Y) == (P, F)


def test_one_loop_four_bar_example():
    choice = quiet_choose(load_model(EXAMPLES / "four_bar.toml"))
    assert bcs(choice, "coupler", K.BENDING_Y) == (P, P)
    assert choice.body("coupler").frame(K.BENDING_Y) is ReferenceFrame.CHORD


def test_several_loops_two_loop_example():
    choice = quiet_choose(load_model(EXAMPLES / "two_loop.toml"))
    for body in ("coupler", "link5"):
        assert bcs(choice, body, K.BENDING_Y) == (P, P)
        assert choice.body(body).frame(K.BENDING_Y) is ReferenceFrame.CHORD


def test_loop_with_a_branch():
    bodies = [rigid("crank", "A", "B"), beam("coupler", A=0.0, M=0.5, B=1.0), rigid("rocker", "A", "B"),
              beam("pend")]
    joints = [joint("j1", "ground.O", "crank.A"), joint("j2", "crank.B", "coupler.A"),
              joint("j3", "ground.P", "rocker.A"), joint("j4", "coupler.B", "rocker.B"),
              joint("j5", "coupler.M", "pend.A")]
    choice = quiet_choose(system(bodies, joints))
    assert bcs(choice, "coupler", K.BENDING_Y) == (P, F, P)
    mid = choice.body("coupler").at("M", K.BENDING_Y)
    assert mid.rule is Rule.BRANCH_JOINT and "branch off the loop" in mid.reason
    assert bcs(choice, "pend", K.BENDING_Y) == (P, F)  # the branch itself follows Proposal I
    assert choice.body("pend").at("A", K.BENDING_Y).rule is Rule.ROOT_JOINT


def test_joints_of_a_stem_count_only_where_they_lie_on_the_loop():
    # Loop ground - stem - a - ground: both stem joints close it.
    s = system([beam("stem"), rigid("a", "A", "B")],
               [joint("j1", "ground.O", "stem.A"), joint("j2", "stem.B", "a.A"), joint("j3", "a.B", "ground.P")])
    assert bcs(quiet_choose(s), "stem", K.BENDING_Y) == (P, P)
    # Loop a - b (two joints) hangs on the stem by a bridge: the stem is a plain tree body.
    s = system([beam("stem"), rigid("a", "A", "B"), rigid("b", "A", "B")],
               [joint("j1", "ground.O", "stem.A"), joint("j2", "stem.B", "a.A"), joint("j3", "a.B", "b.A"),
                joint("j4", "a.A", "b.B", JointKind.SPHERICAL)])
    choice = quiet_choose(s)
    assert choice.topology.cut_joints == ("j4",)
    assert bcs(choice, "stem", K.BENDING_Y) == (P, F)
    assert choice.body("stem").at("B", K.BENDING_Y).rule is Rule.LEAF_JOINT


# ------------------------------------------------------------------- overrides
def double_pendulum(*overrides):
    s = load_model(EXAMPLES / "double_pendulum.toml")
    link = s.body("link1")
    new = FlexibleBeam(link.name, link.length, link.section, dict(link.points),
                       ModeRequest(counts=link.modes.counts, overrides=overrides))
    return System(s.name, tuple(new if b.name == "link1" else b for b in s.bodies), s.joints, gravity=s.gravity)


def test_override_agreeing_with_the_rule_is_silent():
    b = quiet_choose(double_pendulum(("B", K.BENDING_Y, "free"))).body("link1")
    e = b.at("B", K.BENDING_Y)
    assert e.overridden and e.rule is Rule.OVERRIDE and e.reason.startswith("override: free")
    assert b.warnings == ()


def test_override_contradicting_the_rule_warns_and_is_accepted():
    with pytest.warns(BoundaryWarning, match="contradicts the rule") as record:
        b = choose(double_pendulum(("A", K.BENDING_Y, "clamped"))).body("link1")
    assert b.at("A", K.BENDING_Y).bc is C and "override" in b.at("A", K.BENDING_Y).reason
    assert b.frame(K.BENDING_Y) is ReferenceFrame.TANGENT
    assert len(b.warnings) == 1 == len(record) and "theta_z" in b.warnings[0]


def test_override_dropping_a_kinematic_condition_says_so():
    with pytest.warns(BoundaryWarning, match="frees u_y"):
        b = choose(double_pendulum(("A", K.BENDING_Y, "free"))).body("link1")
    assert b.frame(K.BENDING_Y) is ReferenceFrame.BUCKENS


def test_clamped_clamped_override_warns_indeterminate():
    with pytest.warns(BoundaryWarning) as record:
        b = choose(double_pendulum(("A", K.BENDING_Y, "clamped"), ("B", K.BENDING_Y, "clamped"))).body("link1")
    assert any("statically indeterminate" in w for w in b.warnings)
    assert any("4 kinematic conditions" in str(r.message) for r in record)


def test_rule_alone_in_a_loop_does_not_warn_indeterminate():
    choice = quiet_choose(load_model(EXAMPLES / "slider_crank.toml"), kinds=tuple(K))
    assert bcs(choice, "rod", K.AXIAL) == (AFIX, AFIX) and choice.warnings == ()


def test_supported_is_an_alias_of_pinned_and_axial_words():
    assert parse_bc("supported", K.BENDING_Z) is P
    assert parse_bc("fixed", K.TORSION) is AFIX


def test_unknown_override_word_names_it_and_the_accepted_ones():
    with pytest.raises(ModelError) as info:
        choose(double_pendulum(("A", K.BENDING_Y, "glued")))
    text = str(info.value)
    assert "'glued'" in text and "pinned" in text and "sliding" in text
    assert info.value.item == "bodies.link1.modes.override.A.bending_y"


def test_override_at_unknown_point():
    with pytest.raises(ModelError, match="unknown point 'Z'"):
        choose(double_pendulum(("Z", K.BENDING_Y, "free")))


# ---------------------------------------------------------------- frames, pairs
@pytest.mark.parametrize("a, b, frame", [
    ("free", "free", ReferenceFrame.BUCKENS), ("pinned", "free", ReferenceFrame.PARTIAL_BUCKENS),
    ("sliding", "free", ReferenceFrame.PARTIAL_BUCKENS), ("clamped", "free", ReferenceFrame.TANGENT),
    ("pinned", "pinned", ReferenceFrame.CHORD), ("clamped", "pinned", ReferenceFrame.TANGENT),
    ("pinned", "sliding", ReferenceFrame.NONE)])
def test_frame_of_a_condition_set(a, b, frame):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BoundaryWarning)
        link = choose(double_pendulum(("A", K.BENDING_Y, a), ("B", K.BENDING_Y, b))).body("link1")
    assert link.frame(K.BENDING_Y) is frame


def test_end_pair_refuses_an_interior_support():
    s = system([beam("b", A=0.0, M=0.5, B=1.0)], [joint("j", "ground.O", "b.M")])
    b = quiet_choose(s).body("b")
    assert b.at("M", K.BENDING_Y).bc is P
    with pytest.raises(ModeError, match="interior point 'M'"):
        b.end_pair(K.BENDING_Y)


def test_choice_does_not_change_the_system():
    s = load_model(EXAMPLES / "slider_crank.toml")
    before = repr(s)
    choice = quiet_choose(s)
    assert repr(s) == before and choice.topology.system is s
