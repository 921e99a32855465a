"""The model file's ``planar`` key: read, checked against the model, reported; beams with no modes are rigid."""

import json
import pathlib

import pytest

from symflex.cli import main
from symflex.errors import ModelError
from symflex.model import load_model
from symflex.planar import check_declared_planar, planar_conflicts
from symflex.topology import analyse

EXAMPLES = pathlib.Path(__file__).resolve().parent.parent / "examples"
PLANAR = ["double_pendulum", "slider_crank", "four_bar", "two_loop", "branched_tree", "hanging_pendulum"]


def _variant(tmp_path, example: str, old: str, new: str, name: str = "m.toml") -> pathlib.Path:
    text = (EXAMPLES / f"{example}.toml").read_text()
    assert old in text
    path = tmp_path / name
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize("example", PLANAR)
def test_planar_examples_are_found_planar(example):
    system = load_model(EXAMPLES / f"{example}.toml")
    assert planar_conflicts(system, analyse(system)) == []


def test_the_spatial_example_is_not_and_every_reason_is_named():
    system = load_model(EXAMPLES / "spatial_beam.toml")
    items = {item for item, _ in planar_conflicts(system, analyse(system))}
    assert items == {"joints.pivot", "bodies.beam.modes.bending_z", "gravity"}


def test_declared_planar_with_a_conflict_is_one_line_naming_the_item(tmp_path, capsys):
    path = _variant(tmp_path, "spatial_beam", 'name = "spatial_beam"', 'name = "spatial_beam"\nplanar = true')
    for command in (["bcs", str(path)], ["derive", str(path)]):
        assert main(command) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "Traceback" not in err
        assert "joints.pivot" in err and "planar = true" in err and "planar = false" in err


def test_a_tilted_revolute_axis_conflicts_with_planar(tmp_path):
    text = (EXAMPLES / "double_pendulum.toml").read_text()
    path = tmp_path / "tilted.toml"
    path.write_text("planar = true\n" + text.replace('name = "elbow"', 'name = "elbow"\naxis = [0.0, 0.1, 1.0]', 1))
    system = load_model(path)
    with pytest.raises(ModelError) as err:
        check_declared_planar(system, analyse(system))
    assert err.value.item == "joints.elbow" and "rotation axis" in err.value.message


def test_an_out_of_plane_force_conflicts_with_planar(tmp_path):
    path = _variant(tmp_path, "double_pendulum", 'name = "double_pendulum"',
                    'name = "double_pendulum"\nplanar = true\n[[forces]]\nname = "push"\nat = "link2.A"\n'
                    'components = [0, 0, "sin(t)"]\n')
    system = load_model(path)
    with pytest.raises(ModelError) as err:
        check_declared_planar(system, analyse(system))
    assert err.value.item == "forces.push.components"


def test_planar_false_is_accepted_and_derive_reports_what_it_finds(tmp_path, capsys):
    path = _variant(tmp_path, "spatial_beam", 'name = "spatial_beam"', 'name = "spatial_beam"\nplanar = false')
    assert main(["derive", str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["planar"] is False
    assert main(["derive", str(EXAMPLES / "double_pendulum.toml"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["planar"] is True


def test_a_non_boolean_planar_is_refused(tmp_path, capsys):
    path = _variant(tmp_path, "double_pendulum", 'name = "double_pendulum"', 'name = "double_pendulum"\nplanar = "yes"')
    assert main(["bcs", str(path)]) == 2
    assert "planar" in capsys.readouterr().err


def test_a_beam_with_no_modes_says_it_is_rigid_and_has_no_modal_coordinates(tmp_path, capsys):
    path = _variant(tmp_path, "double_pendulum", "bending_y = 3", "bending_y = 0")
    assert main(["derive", str(path), "--json"]) == 0
    captured = capsys.readouterr()
    assert "link1: no elastic modes requested: the beam is treated as rigid" in captured.err
    assert captured.err.count("\n") == 1
    assert json.loads(captured.out)["coordinates"] == ["shoulder.rz", "elbow.rz"]
    assert main(["bcs", str(path)]) == 0
    assert "treated as rigid" in capsys.readouterr().out
