"""``symflex study``: bad requests and the JSON document (on a small study)."""

import dataclasses
import json

import pytest

from symflex.cli import main
from symflex.commands.study import parse_modes
from symflex.studies import heckmann2010


@pytest.mark.parametrize("argv", [["study", "four-bar"], ["study", "all", "--modes", "0-3"],
                                  ["study", "all", "--modes", "1-x"], ["study", "all", "--modes", "2-5"],
                                  ["study", "double-pendulum", "--jobs", "0"],
                                  ["study", "double-pendulum", "--backend", "cloud"]])
def test_bad_requests_exit_2_with_one_line(argv, capsys, tmp_path):
    assert main(argv + ["--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("symflex:")
    assert not any(tmp_path.iterdir())


def test_parse_modes():
    assert parse_modes("1-7") == tuple(range(1, 8))
    assert parse_modes("3") == (1, 2, 3)


def _small_studies(monkeypatch):
    real = heckmann2010.study

    def small(name, modes, stiffening=(False,)):
        st = real(name, modes, stiffening)
        return dataclasses.replace(st, reference_n=(3, 4), bcs=(st.rule_bc, st.other_bc),
                                   scenario=dataclasses.replace(st.scenario, t_end=st.scenario.t_end / 10,
                                                                n_out=101))
    monkeypatch.setattr(heckmann2010, "study", small)


def test_serial_backend_gives_the_tables_of_the_process_pool(monkeypatch, capsys, tmp_path):
    _small_studies(monkeypatch)
    tables = {}
    for backend in ("serial", "processes"):
        out = tmp_path / backend
        assert main(["study", "double-pendulum", "--modes", "1-2", "--jobs", "2", "--no-stiffening", "--json",
                     "--backend", backend, "--out", str(out)]) == 0
        tables[backend] = json.loads(capsys.readouterr().out)[0]["tables"]
    assert tables["serial"] == tables["processes"]


def test_json_keys_and_files(monkeypatch, capsys, tmp_path):
    _small_studies(monkeypatch)
    assert main(["study", "double-pendulum", "--modes", "1-2", "--jobs", "1", "--no-stiffening", "--json",
                 "--out", str(tmp_path)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [d["study"] for d in doc] == ["double-pendulum"]
    d = doc[0]
    assert {"study", "tables", "reference", "modes_needed"} <= set(d)
    assert set(d["tables"]) == {"A", "B", "C"}
    assert d["tables"]["A"]["n"] == [1, 2] and len(d["tables"]["B"]["V"]) == 2
    for name in ("report.md", "double-pendulum.json", "double-pendulum.csv", "double-pendulum_V.png",
                 "double-pendulum_deflection.png"):
        assert (tmp_path / name).stat().st_size > 0
    assert "| Heckmann 2010 V |" in (tmp_path / "report.md").read_text()


def _result(A, B, C, rel_rule, rel_other):
    ns = list(range(1, len(A) + 1))
    tab = lambda v: {"n": ns, "V": v}
    err = lambda r: {"n": ns, "rel": r}
    ev = {"tables": {"A": tab(A), "B": tab(B), "C": tab(C)},
          "reference": {"bc": "pinned-free", "n": 12, "check_n": 16, "rel_check": 1e-4},
          "errors": {"pinned-free": err(rel_rule), "clamped-free": err(rel_other)},
          "modes_needed": {"pinned-free": 2, "clamped-free": None}}
    return {"linear": ev}


def test_findings_follow_the_numbers():
    from symflex.studies.report import findings
    st = heckmann2010.double_pendulum()
    good = findings(st, _result([10, 1, 0.5], [10, 11, 11.5], [10, 2, 3], [0.1, 0.01, 0.001], [0.5, 0.04, 0.01]))
    assert any("pattern is reproduced" in f for f in good)
    assert any("converge to one limit" in f for f in good)
    bad = findings(st, _result([10, 9, 9.5], [10, 20, 30], [10, 9, 9], [0.1, 0.01, 0.001], [0.7, 0.6, 0.6]))
    assert any("pattern is not reproduced" in f for f in bad)
    assert any("different limits" in f for f in bad)
    assert not any("one limit" in f for f in bad)


def test_packaged_study_models_are_the_examples():
    """Heckmann's studies load their models from the package; they must equal examples/."""
    from pathlib import Path

    from symflex.studies.heckmann2010 import MODELS

    for name in ("slider_crank.toml", "double_pendulum.toml"):
        assert (MODELS / name).read_bytes() == (Path("examples") / name).read_bytes(), name
