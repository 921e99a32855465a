"""Model files and the Python API build equal Systems (symflex.model)."""

import re
from pathlib import Path

import pytest

from symflex.errors import ModelError
from symflex.model import (BeamSection, DeformationKind, Driver, FlexibleBeam, Ground, Joint, JointKind,
                           ModeRequest, PublishedTables, RigidBody, SimulationSettings, StudySettings, System,
                           load_model, system_from_dict)

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def test_double_pendulum_file_equals_python():
    system = System(
        name="double_pendulum",
        gravity=(0.0, -9.81, 0.0),
        bodies=(
            Ground("ground", points={"O": (0.0, 0.0, 0.0)}),
            FlexibleBeam("link1", 1.0, BeamSection(rhoA=2.7, EIz=50.0, EA=7.0e7), points={"A": 0.0, "B": 1.0},
                         modes=ModeRequest(counts=((DeformationKind.BENDING_Y, 3),))),
            RigidBody("link2", 1.0, com=(0.5, 0.0, 0.0), inertia=(0.0, 0.0833, 0.0833),
                      points={"A": (0.0, 0.0, 0.0)}),
        ),
        joints=(
            Joint("shoulder", JointKind.REVOLUTE, "ground", "O", "link1", "A"),
            Joint("elbow", JointKind.REVOLUTE, "link1", "B", "link2", "A"),
        ),
        simulation=SimulationSettings(t_end=1.0, n_out=501),
        study=StudySettings(name="double-pendulum", body=("link1",),
                            sets=("pinned-free", "clamped-free", "pinned-pinned", "free-free"), other="clamped-free",
                            t_end=1.0, n_out=2001, published=PublishedTables(
                                label="Heckmann 2010", threshold=2.62, tables=(
                                    ("A", (21.9, 1.85, 0.56, 0.43, 0.42, 0.42, 0.46)),
                                    ("B", (21.9, 23.8, 24.3, 24.5, 24.6, 24.6, 24.6)),
                                    ("C", (21.9, 3.11, 5.24, 5.96, 6.18, 6.28, 6.34))))),
    )
    loaded = load_model(EXAMPLES / "double_pendulum.toml")
    assert loaded == system
    assert loaded.source.endswith("double_pendulum.toml") and system.source == "api"


def test_slider_crank_file_equals_python():
    system = System(
        name="slider_crank",
        parameters={"Omega": 150.0},
        bodies=(
            Ground("ground", points={"O": (0.0, 0.0, 0.0)}),
            RigidBody("crank", 0.0366, com=(0.076, 0.0, 0.0), inertia=(0.0, 7.05e-5, 7.05e-5),
                      points={"A": (0.0, 0.0, 0.0), "B": (0.152, 0.0, 0.0)}),
            FlexibleBeam("rod", 0.304, BeamSection(rhoA=0.2, EIz=11.7, EA=5.11e6), points={"A": 0.0, "B": 0.304},
                         modes=ModeRequest(counts=((DeformationKind.BENDING_Y, 3),))),
            RigidBody("slider", 0.033, points={"P": (0.0, 0.0, 0.0)}),
        ),
        joints=(
            Joint("crank_pin", JointKind.REVOLUTE, "ground", "O", "crank", "A"),
            Joint("rod_pin", JointKind.REVOLUTE, "crank", "B", "rod", "A"),
            Joint("piston_pin", JointKind.REVOLUTE, "rod", "B", "slider", "P"),
            Joint("track", JointKind.PRISMATIC, "ground", "O", "slider", "P", axis=(1.0, 0.0, 0.0),
                  axis2=(0.0, 1.0, 0.0)),
        ),
        drivers=(Driver("motor", "crank_pin", 0, "Omega*t"),),
        simulation=SimulationSettings(t_end=0.084, n_out=401),
        study=StudySettings(name="slider-crank", body=("rod",),
                            sets=("pinned-pinned", "free-free", "clamped-pinned", "clamped-free", "pinned-free"),
                            other="free-free", t_end=0.08377580409572781, n_out=2001, angle_rate="Omega",
                            published=PublishedTables(label="Heckmann 2010", threshold=5.5, tables=(
                                ("A", (10.5, 10.6, 2.59, 2.59, 1.26, 1.26, 0.87)),
                                ("B", (10.5, 10.7, 10.7, 10.7, 10.7, 10.7, 10.7)),
                                ("C", (10.5, 10.7, 3.00, 3.07, 2.05, 2.06, 1.83))))),
    )
    assert load_model(EXAMPLES / "slider_crank.toml") == system


def test_a_difference_is_seen():
    """Equality is not vacuous: one changed number makes the Systems differ."""
    loaded = load_model(EXAMPLES / "double_pendulum.toml")
    text = (EXAMPLES / "double_pendulum.toml").read_text().replace("EI = 50.0", "EI = 50.5")
    import tomllib
    assert system_from_dict(tomllib.loads(text), default_name="double_pendulum") != loaded


def _code_block(text: str, language: str) -> str:
    section = text.split("## Complete example", 1)[1]
    return re.search(rf"```{language}\n(.*?)```", section, re.S).group(1)


def test_documented_example_file_equals_its_python(tmp_path):
    doc = (ROOT / "docs" / "model_file.md").read_text()
    model = tmp_path / "doc_example.toml"
    model.write_text(_code_block(doc, "toml"))
    namespace: dict = {}
    exec(_code_block(doc, "python"), namespace)
    assert load_model(model) == namespace["system"]


def test_material_and_section_data_give_the_same_section():
    common = {"name": "b", "type": "beam", "length": 1.0, "points": {"A": 0.0}}
    base = {"bodies": [{"name": "ground", "type": "ground", "points": {"O": [0, 0, 0]}}],
            "joints": [{"name": "j", "kind": "revolute", "parent": "ground.O", "child": "b.A"}]}
    a = system_from_dict({**base, "bodies": base["bodies"] + [{**common, "E": 2.0, "rho": 3.0, "A": 5.0,
                                                                "Iz": 7.0}]})
    b = system_from_dict({**base, "bodies": base["bodies"] + [{**common, "rhoA": 15.0, "EI": 14.0, "EA": 10.0}]})
    assert a == b


@pytest.mark.parametrize("name", ["slider_crank", "double_pendulum", "four_bar", "two_loop", "branched_tree"])
def test_examples_load(name):
    s = load_model(EXAMPLES / f"{name}.toml")
    assert s.flexible_bodies and s.name == name


def test_examples_initial_values_are_joint_coordinates():
    for name in ("four_bar", "two_loop", "branched_tree"):
        s = load_model(EXAMPLES / f"{name}.toml")
        names = {c for j in s.joints for c in j.coordinate_names}
        assert {k for k, _ in s.initial} <= names


def test_wrong_types_are_model_errors():
    base = {"bodies": [{"name": "ground", "type": "ground", "points": {"O": [0, 0, 0]}}],
            "joints": [], "simulation": {"t_end": "soon"}}
    with pytest.raises(ModelError, match="simulation.t_end"):
        system_from_dict(base)


@pytest.mark.parametrize("name", ["four_bar", "two_loop"])
def test_loop_examples_are_assembled_by_their_initial_angles(name):
    """Planar revolute chain: every cut joint's two points coincide at the initial angles."""
    import numpy as np

    from symflex.topology import analyse

    s = load_model(EXAMPLES / f"{name}.toml")
    q = dict(s.initial)
    pose = {s.ground.name: (0.0, np.zeros(2))}  # angle, origin of each body frame in the world

    def world(body, point):
        angle, origin = pose[body]
        c = np.array(s.body(body).point(point)[:2])
        return origin + np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]]) @ c

    for t in analyse(s).tree:
        j = s.joint(t.joint)
        assert not t.reversed and j.kind is JointKind.REVOLUTE
        angle = pose[j.parent][0] + q[f"{j.name}.rz"]
        c = np.array(s.body(j.child).point(j.child_point)[:2])
        rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
        pose[j.child] = (angle, world(j.parent, j.parent_point) - rot @ c)
    for cut in analyse(s).cut_joints:
        j = s.joint(cut)
        assert np.allclose(world(j.parent, j.parent_point), world(j.child, j.child_point), atol=1e-9)
        rel = pose[j.child][0] - pose[j.parent][0]
        assert np.isclose(np.angle(np.exp(1j * (rel - q[f"{j.name}.rz"]))), 0.0, atol=1e-9)
