"""``symflex study MODEL.toml``: bad input, the JSON document and files, two flexible bodies, caching.

The command is run as a user runs it, on model files written here. Where the
physics is not under test the runs are stand-ins (``study_common.fake_run``,
patched in for :func:`symflex.studies.runner.execute`); the real runs are in
``test_studies_acceptance.py``.
"""

import json
import os
from pathlib import Path

import pytest

import study_common
from study_common import RIGID_PENDULUM, SIMEON_CRANK, counted_run, fake_run, slow_run, write_crank
from symflex.cli import main
from symflex.commands.study import parse_modes
from symflex.studies import runner
from symflex.studies.heckmann2010 import MODELS

ROOT = Path(__file__).resolve().parents[1]


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("symflex: ") and "Traceback" not in err and "(fix: " in lines[0]
    return lines[0]


def snapshot(folder: Path) -> dict:
    return {p.relative_to(folder): (p.read_bytes(), p.stat().st_mtime_ns) for p in folder.rglob("*") if p.is_file()}


@pytest.fixture
def filled_out(tmp_path):
    """An --out folder holding a previous study's files (which a refused command must leave alone)."""
    out = tmp_path / "out"
    (out / "cache").mkdir(parents=True)
    (out / "report.md").write_text("# an earlier report\n")
    (out / "crank.json").write_text("[1, 2, 3]\n")
    (out / "cache" / "0123abcd.npz").write_bytes(b"an earlier run")
    return out


RIGID = "a model without flexible bodies"


@pytest.mark.parametrize("argv, says", [
    (["--body", "nope"], ("--body", "no body 'nope'", "name one of: rod")),
    (["--body", "crank"], ("--body", "'crank' is a rigid body")),
    (["--body", "ground"], ("--body", "is the ground")),
    (["--bcs", "pinned-pinned,sliding-free"], ("--bcs (rod)", "sliding at x = 0", "joint rod_pin gives pinned")),
    (["--bcs", "pinned"], ("--bcs", "is not a mode set")),
    (["--bcs", "bolted-free"], ("--bcs", "unknown bending boundary condition 'bolted'")),
    (["--other", "pinned-pinned"], ("--other", "the rule's own set")),
    (["--modes", "0-3"], ("--modes", "'0-3' is not a range 1-N")),
    (["--modes", "2-5"], ("--modes", "starts at 1")),
    (["--modes", "1-x"], ("--modes", "is not a range")),
    (["--threshold", "0"], ("--threshold", "threshold 0 is not a relative error")),
    (["--threshold", "2"], ("--threshold", "threshold 2 is not a relative error")),
    (["--reference", "12,12"], ("--reference", "two different mode counts")),
    (["--modes", "1-14"], ("--reference", "must exceed the largest compared count 14")),
    (["--t-end", "0"], ("--t-end", "must be positive")),
    (["--probe", "Q"], ("--probe", "no point 'Q'")),
    (["--frame", "wobbly"], ("--frame", "unknown common frame")),
    (["--jobs", "0"], ("--jobs", "at least 1")),
    (["--scheduler", "tcp://127.0.0.1:1", "--backend", "serial"], ("--scheduler", "not to the serial backend")),
    (RIGID, ("bodies", "no flexible body to study")),
])
def test_bad_input_one_line_exit_2_nothing_lost(argv, says, capsys, tmp_path, filled_out):
    model = write_crank(tmp_path) if argv is not RIGID else write_crank(tmp_path, RIGID_PENDULUM, "pendulum.toml")
    argv = [] if argv is RIGID else argv
    before = snapshot(filled_out)
    assert main(["study", str(model), *argv, "--out", str(filled_out)]) == 2
    captured = capsys.readouterr()
    line = one_line(captured.err)
    assert captured.out == "" and str(model) in line
    for part in says:
        assert part in line, line
    assert snapshot(filled_out) == before
    fresh = tmp_path / "fresh"
    assert main(["study", str(model), *argv, "--out", str(fresh)]) == 2
    assert not fresh.exists()           # refused before the output folder is made


@pytest.mark.parametrize("argv", [["study", "four-bar"], ["study", "double-pendulum", "--backend", "cloud"],
                                  ["study", "all", "--modes", "0-3"]])
def test_bad_requests_of_the_packaged_studies(argv, capsys, tmp_path):
    assert main(argv + ["--out", str(tmp_path / "o")]) == 2
    one_line(capsys.readouterr().err)
    assert not (tmp_path / "o").exists()


def test_bad_study_table_in_the_model_file(capsys, tmp_path, filled_out):
    before = snapshot(filled_out)
    for line, item in (("threshold = 2", "study.threshold"), ('sets = ["sliding-free"]', "study.sets (rod)"),
                       ('body = "slider"', "study.body"), ("thresh = 0.1", "study: unknown key 'thresh'")):
        model = write_crank(tmp_path, SIMEON_CRANK + f"\n[study]\n{line}\n")
        assert main(["study", str(model), "--out", str(filled_out)]) == 2
        err = one_line(capsys.readouterr().err)
        assert f"{model}: {item}" in err, err
    assert snapshot(filled_out) == before


def test_parse_modes():
    assert parse_modes("1-7") == tuple(range(1, 8))
    assert parse_modes("3") == (1, 2, 3)


@pytest.fixture
def fake_runs(monkeypatch):
    monkeypatch.setattr(runner, "execute", fake_run)


def study_json(capsys, *argv) -> list:
    assert main(["study", *map(str, argv), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_json_document_and_files(fake_runs, capsys, tmp_path):
    model = write_crank(tmp_path)
    out = tmp_path / "out"
    (doc,) = study_json(capsys, model, "--body", "rod", "--bcs", "pinned-pinned,free-free", "--modes", "1-3",
                        "--no-stiffening", "--backend", "serial", "--out", out)
    assert doc["study"] == "crank" and doc["body"] == "rod" and doc["rule"] == "pinned-pinned"
    assert doc["other"] == "free-free" and doc["sets"] == ["pinned-pinned", "free-free"]
    assert set(doc["tables"]) == {"A", "B", "C"} and doc["tables"]["A"]["n"] == [1, 2, 3]
    assert set(doc["modes_needed"]) == {"pinned-pinned", "free-free"} and "stiffened" not in doc
    assert [r["set"] for r in doc["ranking"]] == ["pinned-pinned", "free-free"] and doc["ranking"][0]["rule"]
    assert doc["recommendation"].startswith("pinned-pinned with 2 modes reaches 5 %")
    assert doc["recommendation"].endswith("The rule's set is the best.")
    # A, B and C start with the same pair (1 other vs 1 rule); the runs' t_end is the model's [simulation] one
    assert doc["tables"]["A"]["V"][0] == doc["tables"]["B"]["V"][0] == doc["tables"]["C"]["V"][0]
    assert doc["t_end"] == 0.1 and doc["n_out"] == 1001
    for name in ("report.md", "crank.json", "crank.csv", "crank_V.png", "crank_deflection.png"):
        assert (out / name).stat().st_size > 0
    report = (out / "report.md").read_text()
    assert "**pinned-pinned with 2 modes reaches 5 %" in report and "| 1 | pinned-pinned (rule) | 2 |" in report
    assert json.loads((out / "crank.json").read_text())["tables"] == doc["tables"]


def test_summary_text_without_json(fake_runs, capsys, tmp_path):
    model = write_crank(tmp_path)
    assert main(["study", str(model), "--bcs", "pinned-pinned,free-free", "--modes", "1-2", "--no-stiffening",
                 "--backend", "serial", "--out", str(tmp_path / "out")]) == 0
    text = capsys.readouterr().out
    assert "crank (rod, without stiffening): pinned-pinned with 2 modes reaches 5 %" in text
    assert "A (free-free vs pinned-pinned), V [1e-4 m^2 s]:" in text and "report: " in text


def test_serial_backend_gives_the_tables_of_the_process_pool(fake_runs, capsys, tmp_path):
    model = write_crank(tmp_path)
    docs = {b: study_json(capsys, model, "--bcs", "pinned-pinned,clamped-free", "--modes", "1-2", "--jobs", "2",
                          "--no-stiffening", "--backend", b, "--out", tmp_path / b)
            for b in ("serial", "processes")}
    strip = [[{k: v for k, v in d.items() if k != "runs"} for d in docs[b]] for b in ("serial", "processes")]
    assert strip[0] == strip[1] and strip[0][0]["tables"]["A"]["V"][0] > 0


def test_two_flexible_bodies_are_studied_in_turn_with_every_admissible_set(fake_runs, capsys, tmp_path):
    docs = study_json(capsys, ROOT / "examples" / "four_bar_flexible.toml", "--backend", "serial",
                      "--out", tmp_path)
    assert [(d["study"], d["body"]) for d in docs] == [("four_bar_flexible-coupler", "coupler"),
                                                      ("four_bar_flexible-rocker", "rocker")]
    admissible = {"pinned-pinned", "pinned-free", "free-pinned", "free-free", "free-clamped", "clamped-free"}
    for d in docs:
        assert {r["set"] for r in d["ranking"]} == admissible and d["sets"][0] == "pinned-pinned"
        assert set(d["modes_needed"]) == admissible
        assert (tmp_path / f"{d['study']}.json").exists()


def test_default_sets_of_a_model_without_study_table(fake_runs, capsys, tmp_path):
    (doc,) = study_json(capsys, write_crank(tmp_path), "--modes", "1-2", "--no-stiffening", "--backend", "serial",
                        "--out", tmp_path / "out")
    assert doc["sets"] == ["pinned-pinned", "pinned-free", "free-pinned", "free-free", "free-clamped",
                           "clamped-free"]
    assert doc["other"] == "free-free" and doc["runs"]["total"] == 6 * 2 + 2


def test_an_unconverged_reference_is_refused_with_the_count_that_would_do(monkeypatch, capsys, tmp_path):
    monkeypatch.setattr(runner, "execute", slow_run)
    model = write_crank(tmp_path)
    out = tmp_path / "out"
    assert main(["study", str(model), "--bcs", "pinned-pinned,free-free", "--modes", "1-3", "--no-stiffening",
                 "--backend", "serial", "--out", str(out)]) == 2
    line = one_line(capsys.readouterr().err)
    assert "the reference is not converged: pinned-pinned with 12 and 16 modes differ by" in line
    # the stand-in's error falls like n^-0.5: the 12-mode reference is about 12^-0.5 = 29 % off its limit;
    # to bring that below the 0.5 % tolerance would take about a million modes: the fix says so
    assert "more than 36 modes would be (the rule's errors fall only like n^-0.3" in line
    assert not (out / "report.md").exists()
    assert len(list((out / "cache").glob("*.npz"))) == 2 * 3 + 2   # the runs are kept for the next try


def test_a_changed_model_file_invalidates_exactly_its_own_runs(monkeypatch, capsys, tmp_path):
    monkeypatch.setattr(runner, "execute", counted_run)
    crank = write_crank(tmp_path)
    pendulum = tmp_path / "pendulum.toml"
    pendulum.write_text((ROOT / "examples" / "double_pendulum.toml").read_text().split("[study]")[0])
    out = tmp_path / "out"
    common = ["--bcs", None, "--modes", "1-2", "--no-stiffening", "--backend", "serial", "--out", str(out)]

    def run(model, sets, *extra):
        study_common.CALLS.clear()
        argv = [str(model)] + [sets if a is None else a for a in common] + list(extra)
        doc = study_json(capsys, *argv)
        return len(study_common.CALLS), doc

    assert run(crank, "pinned-pinned,free-free")[0] == 2 * 2 + 2
    assert run(pendulum, "pinned-free,free-free")[0] == 2 * 2 + 2
    assert run(crank, "pinned-pinned,free-free")[0] == 0                 # both from the cache
    crank.write_text(SIMEON_CRANK.replace("E = 2.0e11", "E = 2.1e11"))    # the rod is stiffer
    assert run(crank, "pinned-pinned,free-free")[0] == 2 * 2 + 2           # all of the crank's runs again
    assert run(pendulum, "pinned-free,free-free")[0] == 0                # the pendulum's are untouched
    # a [study] table, a new threshold or a moved file change no run
    moved = tmp_path / "elsewhere"
    moved.mkdir()
    (moved / "crank.toml").write_text(crank.read_text() + '\n[study]\nthreshold = 0.03\nname = "renamed"\n')
    assert run(moved / "crank.toml", "pinned-pinned,free-free")[0] == 0
    # one more mode: only the n = 3 runs of the two sets are new
    assert run(crank, "pinned-pinned,free-free", "--modes", "1-3")[0] == 2


INTERRUPTED = """
import os, signal, sys
sys.path.insert(0, {tests!r})
import study_common
from symflex.studies import runner
from symflex.cli import main

# Ctrl-C as in a terminal, also when the tests run in the background of a non-interactive shell
# (which starts them with SIGINT ignored, and Python then keeps it ignored)
signal.signal(signal.SIGINT, signal.default_int_handler)

def interrupting(spec):
    if spec.variant.bc == "free-free" and spec.variant.n == 1:
        os.kill(os.getppid(), signal.SIGINT)   # Ctrl-C reaches the command while runs are under way
    return study_common.fake_run(spec)

runner.execute = interrupting
sys.exit(main(sys.argv[1:]))
"""


def test_interrupt_leaves_a_consistent_cache_and_the_rerun_computes_only_the_rest(fake_runs, capsys, tmp_path):
    import subprocess
    import sys

    model = write_crank(tmp_path)
    out = tmp_path / "out"
    argv = ["study", str(model), "--bcs", "pinned-pinned,free-free", "--modes", "1-3", "--no-stiffening",
            "--jobs", "2", "--out", str(out), "--json"]
    script = tmp_path / "interrupted.py"
    script.write_text(INTERRUPTED.format(tests=str(Path(__file__).parent)))
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, str(script), *argv], capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 130, proc.stderr
    line = one_line(proc.stderr)
    assert "study interrupted" in line and "run the same command again" in line and proc.stdout == ""
    entries = list((out / "cache").glob("*.npz"))
    total = 2 * 3 + 2
    assert 0 < len(entries) < total                                  # stopped part-way
    assert not [p for p in (out / "cache").iterdir() if p.suffix != ".npz"]   # no half-written entry
    (doc,) = study_json(capsys, *argv[1:])
    assert doc["runs"]["computed"] == total - len(entries) and doc["runs"]["cached"] == len(entries)
    (fresh,) = study_json(capsys, *argv[1:-3], "--out", tmp_path / "fresh")
    assert doc["tables"] == fresh["tables"] and doc["ranking"] == fresh["ranking"]


def test_packaged_study_models_are_the_examples():
    """Heckmann's studies load their models from the package; they must equal examples/."""
    for name in ("slider_crank.toml", "double_pendulum.toml"):
        assert (MODELS / name).read_bytes() == (ROOT / "examples" / name).read_bytes(), name


def test_findings_and_recommendation_follow_the_numbers():
    from symflex.studies.comparison import rank, recommendation

    ns = [1, 2, 3]
    errors = {"pinned-free": {"n": ns, "rel": [0.12, 0.04, 0.015], "omega1": 66.0, "seconds_per_run": 1.0},
              "pinned-pinned": {"n": ns, "rel": [0.07, 0.011, 0.003], "omega1": 42.0, "seconds_per_run": 1.0},
              "clamped-free": {"n": ns, "rel": [0.9, 0.07, 0.03], "omega1": 15.0, "seconds_per_run": 1.0},
              "free-free": {"n": ns, "rel": [0.5, 0.3, float("nan")], "omega1": 96.0, "seconds_per_run": 1.0}}
    need = {"pinned-free": 2, "pinned-pinned": 2, "clamped-free": 3, "free-free": None}
    ranked = rank(errors, need, "pinned-free")
    assert [r["set"] for r in ranked] == ["pinned-pinned", "pinned-free", "clamped-free", "free-free"]
    text = recommendation(ranked, 0.05, ns)
    assert text.startswith("pinned-pinned with 2 modes reaches 5 % (1.1 %); pinned-free needs 2, "
                           "clamped-free 3, free-free more than 3.")
    assert "The rule's set (pinned-free) is not the best: with 2 modes its error is 4 % against 1.1 %, 3.6 " \
           "times the error." in text
    need["pinned-free"] = 3
    errors["pinned-free"]["rel"] = [0.12, 0.06, 0.015]
    text = recommendation(rank(errors, need, "pinned-free"), 0.05, ns)
    assert text.endswith("The rule's set (pinned-free) is not the best: it needs 3 modes, 1 more than pinned-pinned.")
    # a set that reaches the threshold and leaves it again ranks after one that stays below it
    errors["clamped-free"]["rel"] = [0.9, 0.03, 0.07]
    need.update({"clamped-free": 2, "pinned-free": 2})
    errors["pinned-free"]["rel"] = [0.12, 0.04, 0.015]
    ranked = rank(errors, need, "pinned-free", 0.05)
    assert [r["set"] for r in ranked][:3] == ["pinned-pinned", "pinned-free", "clamped-free"]
    assert ranked[2]["above_again"] == 3 and ranked[1]["above_again"] is None
    assert "clamped-free 2 (above 5 % again at n=3)" in recommendation(ranked, 0.05, ns)
    text = recommendation(rank(errors, {k: None for k in need}, "pinned-free"), 0.05, ns)
    assert text.startswith("no set reaches 5 % within 3 modes; the closest is pinned-pinned (0.3 % at n=3)")
