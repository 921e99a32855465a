"""The command line: ``symflex bcs`` output and one-line errors for malformed models."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from symflex import cli

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
DATA = Path(__file__).resolve().parent / "data"


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "symflex", *args], capture_output=True, text=True, cwd=ROOT,
                          timeout=120)


def bcs_json(capsys, path, *extra):
    assert cli.main(["bcs", str(path), "--json", *extra]) == 0
    return json.loads(capsys.readouterr().out)


def ends(doc, body, kind):
    b = next(b for b in doc["bodies"] if b["name"] == body)
    return [(e["point"], e["bc"]) for e in b["ends"] if e["kind"] == kind], b


# ------------------------------------------------------------------ examples of Heckmann 2010
def test_slider_crank_json(capsys):
    doc = bcs_json(capsys, EXAMPLES / "slider_crank.toml")
    assert {"bodies", "cut_joints", "loops", "tree"} <= set(doc)
    got, rod = ends(doc, "rod", "bending_y")
    assert got == [("A", "pinned"), ("B", "pinned")]
    assert rod["frame"]["bending_y"] == "chord"
    assert doc["cut_joints"] == ["piston_pin"]
    assert doc["loops"][0]["joints"] == ["piston_pin", "track", "crank_pin", "rod_pin"]
    assert [t["joint"] for t in doc["tree"]] == ["crank_pin", "track", "rod_pin"]
    assert all({"point", "joint", "kind", "bc", "reason"} <= set(e) for e in rod["ends"])


def test_double_pendulum_json(capsys):
    doc = bcs_json(capsys, EXAMPLES / "double_pendulum.toml")
    got, link = ends(doc, "link1", "bending_y")
    assert got == [("A", "pinned"), ("B", "free")]
    assert link["frame"]["bending_y"] == "partial_buckens"
    assert link["ends"][0]["joint"] == "shoulder" and link["ends"][1]["joint"] == "elbow"
    assert doc["cut_joints"] == [] and doc["loops"] == [] and link["warnings"] == []


def test_slider_crank_text(capsys):
    assert cli.main(["bcs", str(EXAMPLES / "slider_crank.toml")]) == 0
    out = capsys.readouterr().out
    assert "cut joints: piston_pin" in out
    assert "rod -piston_pin- slider -track- ground -crank_pin- crank -rod_pin- rod" in out
    rows = [line.split() for line in out.splitlines() if "Proposal II" in line]
    assert rows[0][:7] == ["rod", "bending_y", "chord", "A", "0", "rod_pin", "pinned"]
    assert rows[1][:4] == ["B", "0.304", "piston_pin", "pinned"]


def test_all_kinds(capsys):
    doc = bcs_json(capsys, EXAMPLES / "double_pendulum.toml", "--all-kinds")
    _, link = ends(doc, "link1", "bending_y")
    assert link["frame"] == {"axial": "tangent", "bending_y": "partial_buckens", "bending_z": "tangent",
                             "torsion": "tangent"}
    assert ends(doc, "link1", "bending_z")[0] == [("A", "clamped"), ("B", "free")]


@pytest.mark.parametrize("name", ["branched_tree", "four_bar", "two_loop"])
def test_new_examples_run(capsys, name):
    doc = bcs_json(capsys, EXAMPLES / f"{name}.toml")
    assert doc["bodies"] and len(doc["loops"]) == {"branched_tree": 0, "four_bar": 1, "two_loop": 2}[name]


def test_override_warning_is_printed(capsys, tmp_path):
    text = (EXAMPLES / "double_pendulum.toml").read_text().replace(
        "bending_y = 3", 'bending_y = 3\noverride = { A = "clamped", B = "clamped" }')
    model = tmp_path / "clamped.toml"
    model.write_text(text)
    assert cli.main(["bcs", str(model)]) == 0
    out = capsys.readouterr()
    assert "warnings:" in out.out and "statically indeterminate" in out.out and "clamped*" in out.out
    assert "BoundaryWarning" not in out.err  # printed once, from the result
    doc = bcs_json(capsys, model)
    assert len(doc["bodies"][0]["warnings"]) == 3
    assert all(e["overridden"] and e["reason"].startswith("override") for e in doc["bodies"][0]["ends"])


# ------------------------------------------------------------------- errors
BAD = {
    "unknown_body": "joints.elbow.parent: unknown body 'link9'",
    "unknown_point": "joints.elbow.child: body 'link2' has no point 'Z'",
    "duplicate_name": "duplicate body name 'link1'",
    "no_ground": "bodies: the model has no ground body",
    "unconnected": "bodies.lonely: body 'lonely' is connected to nothing",
    "negative_length": "bodies.link1.length: must be positive",
    "zero_length": "bodies.link1.length: must be positive",
    "zero_stiffness": "bodies.link1.EI: must be positive",
    "negative_stiffness": "bodies.link1.EA: must be positive",
    "unknown_joint_kind": "joints.elbow.kind: unknown joint kind 'hingee'",
    "toml_syntax": "not valid TOML",
    "unknown_key": "bodies.link1: unknown key 'lenght'",
    "override_word": "bodies.link1.modes.override.B.bending_y: unknown bending_y boundary condition 'glued'",
    "oblique_axis": "bodies.link1.modes.override.A: joint 'shoulder' (revolute) is oblique",
}


@pytest.fixture(scope="module")
def bad_runs():
    """Run the CLI on every malformed model at once (each is a fresh interpreter)."""
    procs = {case: subprocess.Popen([sys.executable, "-m", "symflex", "bcs", str(DATA / f"bad_{case}.toml")],
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
             for case in BAD}
    out = {}
    for case, proc in procs.items():
        stdout, stderr = proc.communicate(timeout=120)
        out[case] = subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)
    return out


@pytest.mark.parametrize("case", sorted(BAD))
def test_malformed_model_gives_one_line(case, bad_runs):
    path = DATA / f"bad_{case}.toml"
    result = bad_runs[case]
    assert result.returncode == 2
    assert result.stdout == ""
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(f"symflex: {path}: ")
    assert BAD[case] in lines[0]
    assert "Traceback" not in result.stderr


def test_toml_syntax_error_names_the_line(bad_runs):
    assert "line 20" in bad_runs["toml_syntax"].stderr


def test_usage_error_in_a_fresh_interpreter():
    result = run_cli("bcs", "--no-such-option")
    assert result.returncode == 2 and "Traceback" not in result.stderr
    # a usage error is one line too, naming the command and pointing to --help
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("symflex: bcs:") and "--help" in lines[0]


def test_missing_file_and_usage_errors_exit_2(capsys):
    assert cli.main(["bcs", "no/such/model.toml"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no/such/model.toml" in err
    assert cli.main(["bcs"]) == 2
    assert cli.main(["nonsense"]) == 2
    assert cli.main(["--help"]) == 0


def test_bcs_imports_only_its_own_command():
    code = ("import sys; from symflex.cli import main; main(['bcs', 'examples/double_pendulum.toml', '--json']); "
            "print(sorted(m for m in sys.modules if m.startswith('symflex.commands.')), file=sys.stderr)")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert result.stderr.strip() == "['symflex.commands.bcs']"
