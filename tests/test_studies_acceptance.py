"""``symflex study`` on real runs, as a new user runs it: Simeon's slider crank, a four-bar with two
flexible bodies, Heckmann's studies against the numbers stored before the model-file studies, and a
study submitted to a separately started Dask scheduler.

Independent answers: the first elastic frequencies of the sets are the Euler-Bernoulli ones,
:math:`\\omega_1 = \\beta_1^2 \\sqrt{EI/\\rho A}/L^2` with :math:`\\beta_1 = \\pi` (pinned-pinned) and
:math:`\\beta_1 = 4.730041` (free-free, the root of :math:`\\cos\\beta\\cosh\\beta = 1`); tables A, B,
C share their first pair; Heckmann's (2010) finding that supported modes need fewer modes than free
ones; and the stored numbers of the code before this change.
"""

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from study_common import ROD_EI, ROD_L, ROD_RHOA, write_crank
from symflex.cli import main

ROOT = Path(__file__).resolve().parents[1]
BETA_FREE = 4.730040744862704


def omega1(beta, EI, rhoA, L):
    return beta ** 2 * np.sqrt(EI / rhoA) / L ** 2


def study_json(capsys, *argv) -> list:
    assert main(["study", *map(str, argv), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def check_crank_document(doc, n_max):
    assert doc["study"] == "crank" and doc["body"] == "rod" and doc["rule"] == "pinned-pinned"
    for tab in ("A", "B", "C"):
        assert doc["tables"][tab]["n"] == list(range(1, n_max + 1))
        assert all(v > 0 for v in doc["tables"][tab]["V"])
    A, B, C = (doc["tables"][k]["V"] for k in ("A", "B", "C"))
    assert A[0] == B[0] == C[0]                    # 1 free-free vs 1 pinned-pinned in all three
    err = doc["errors"]
    assert err["pinned-pinned"]["omega1"] == pytest.approx(omega1(np.pi, ROD_EI, ROD_RHOA, ROD_L), rel=1e-6)
    assert err["free-free"]["omega1"] == pytest.approx(omega1(BETA_FREE, ROD_EI, ROD_RHOA, ROD_L), rel=1e-6)
    ref = doc["reference"]
    assert ref["rel_check"] < ref["tolerance"] == pytest.approx(0.005)
    assert set(doc["modes_needed"]) == {"pinned-pinned", "free-free"}
    return A, B, C


def test_simeon_crank_short(capsys, tmp_path):
    """The crank study in a few seconds: two counts, a short time, a small reference."""
    model = write_crank(tmp_path)
    (doc,) = study_json(capsys, model, "--body", "rod", "--bcs", "pinned-pinned,free-free", "--modes", "1-2",
                        "--t-end", "0.01", "--no-stiffening", "--reference", "3,4", "--jobs", "2",
                        "--out", tmp_path / "out")
    check_crank_document(doc, 2)
    assert doc["t_end"] == 0.01 and doc["runs"]["total"] == 6
    # each set's error against the reference falls with the mode count
    for bc in ("pinned-pinned", "free-free"):
        rel = doc["errors"][bc]["rel"]
        assert rel[1] < rel[0], bc


def test_simeon_crank_as_the_issue_asks(capsys, tmp_path):
    """16 runs (the reference with 12 and 16 modes), 0.1 s each: 25 s at load 8, so in the default suite."""
    model = write_crank(tmp_path)
    (doc,) = study_json(capsys, model, "--body", "rod", "--bcs", "pinned-pinned,free-free", "--modes", "1-7",
                        "--t-end", "0.1", "--no-stiffening", "--out", tmp_path / "out")
    A, B, C = check_crank_document(doc, 7)
    need = doc["modes_needed"]
    # Heckmann (2010): the supported set needs fewer modes than the free one; A falls, B stays, C falls
    assert need["pinned-pinned"] is not None and (need["free-free"] is None or need["pinned-pinned"] <= need["free-free"])
    assert doc["ranking"][0]["set"] == "pinned-pinned"
    assert A[-1] < A[0] / 4 and max(B) / min(B) < 1.25 and min(C) < C[0] / 2


@pytest.mark.slow   # 2 bodies x (6 sets x 3 counts + 2 references), four-bars with 7 to 11 modes: 66 s
def test_four_bar_with_two_flexible_bodies_by_default(capsys, tmp_path):
    docs = study_json(capsys, ROOT / "examples" / "four_bar_flexible.toml", "--out", tmp_path / "out")
    admissible = {"pinned-pinned", "pinned-free", "free-pinned", "free-free", "free-clamped", "clamped-free"}
    sections = {"coupler": (7.1e10 * 6.667e-12, 2770.0 * 2.0e-5, 0.35),
                "rocker": (7.1e10 * 2.25e-11, 2770.0 * 3.0e-5, 0.25)}
    assert [d["body"] for d in docs] == ["coupler", "rocker"]
    for d in docs:
        assert {r["set"] for r in d["ranking"]} == admissible
        assert d["errors"]["pinned-pinned"]["omega1"] == pytest.approx(omega1(np.pi, *sections[d["body"]]), rel=1e-6)
        assert d["reference"]["rel_check"] < d["reference"]["tolerance"]
        # the rule's own set converges to its reference
        rel = d["errors"]["pinned-pinned"]["rel"]
        assert rel[-1] < rel[0]


#: The stiffened tables' tolerance, as a fraction of the reference deformation ``norm``: the stiffened DAE
#: has been rewritten twice since its numbers were stored with the same physics (called contractions, then
#: the low-rank residual M a - h of issue 14), which moves V by the integrator's error only: measured 2.1e-6
#: and 5.1e-6 of the norm (1.7e-3 relative where V is below the reference's own check). A wrong stiffened
#: term moves them by far more: V4 alone moved them by up to 1.5e-2 of the norm (112 % of an entry).
STIFFENED_ATOL = 1e-5


def _compare(stored: dict, new: dict, atol_of_norm: float = 0.0) -> float:
    """Assert ``new`` has ``stored``'s numbers: each entry to 1e-6 relative, plus ``atol_of_norm`` of the
    reference deformation for V (0 for the linear tables: those must be the same to the last digits)."""
    worst = 0.0
    atol = atol_of_norm * stored["reference"]["norm"]
    for tab, d in stored["tables"].items():
        for field in ("V", "V_frame", "rel"):
            tol = atol if field != "rel" else atol_of_norm
            np.testing.assert_allclose(new["tables"][tab][field], d[field], rtol=1e-6, atol=tol)
    for bc, d in stored["errors"].items():
        for field in ("V", "V_frame", "rel", "omega1"):
            tol = {"V": atol, "V_frame": atol, "rel": atol_of_norm, "omega1": 0.0}[field]
            np.testing.assert_allclose(new["errors"][bc][field], d[field], rtol=1e-6, atol=tol)
            worst = max(worst, float(np.max(np.abs(np.subtract(new["errors"][bc][field], d[field])
                                                    / np.abs(d[field])))))
    for field in ("norm", "V_check", "rel_check"):
        assert new["reference"][field] == pytest.approx(stored["reference"][field], rel=1e-6,
                                                        abs=atol if field != "rel_check" else atol_of_norm)
    assert new["modes_needed"] == stored["modes_for_5pct"]
    return worst


@pytest.mark.slow   # 134 runs with references of 16 modes: 4 min at load 2-5, 16 at load 10-17
def test_study_all_gives_the_numbers_of_before(capsys, tmp_path):
    """The linear tables are those of the code before the model-file studies (d9a8c6b); the stiffened ones
    those of 569eda3, after the quartic curvature energy V4 changed the stiffened equations (the data file's
    "about" says by how much, and that without V4 569eda3 gives d9a8c6b's numbers to the integrator's
    tolerance); the stiffened ones within :data:`STIFFENED_ATOL` of the reference deformation since the
    low-rank residual of issue 14."""
    stored = json.loads((ROOT / "tests" / "data" / "study_all_before_model_files.json").read_text())["studies"]
    docs = {d["study"]: d for d in study_json(capsys, "all", "--jobs", "2", "--out", tmp_path / "out")}
    assert set(docs) == set(stored) == {"slider-crank", "double-pendulum"}
    for name, d in docs.items():
        _compare(stored[name]["linear"], d)
        _compare(stored[name]["stiffened"], d["stiffened"], STIFFENED_ATOL)


@pytest.mark.slow   # a scheduler, two workers and 12 real runs: about a minute
def test_dask_scheduler_and_two_workers_give_the_tables_of_the_processes_backend(capsys, tmp_path):
    pytest.importorskip("dask.distributed")
    dask = shutil.which("dask", path=str(Path(sys.executable).parent)) or shutil.which("dask")
    if dask is None:
        pytest.skip("the dask command is not installed")
    model = tmp_path / "pendulum.toml"
    # the model's own [simulation] integrator: dopri5, compiled C that each worker builds in its own cache
    model.write_text((ROOT / "examples" / "double_pendulum.toml").read_text().split("[study]")[0]
                     + 'integrator = "dopri5"\n')
    argv = [model, "--bcs", "pinned-free,clamped-free", "--other", "clamped-free", "--modes", "1-2",
            "--reference", "3,4", "--t-end", "0.3", "--n-out", "121", "--no-stiffening"]
    worker_cache = tmp_path / "worker-cache"
    env = dict(os.environ, SYMFLEX_CACHE=str(worker_cache), PYTHONPATH=str(ROOT))
    sched_file = tmp_path / "scheduler.json"
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                               "--scheduler-file", str(sched_file)], env=env, cwd=tmp_path,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        for _ in range(600):
            if sched_file.exists() and sched_file.stat().st_size:
                break
            time.sleep(0.1)
        address = json.loads(sched_file.read_text())["address"]
        for _ in range(2):
            procs.append(subprocess.Popen([dask, "worker", address, "--nthreads", "1", "--nworkers", "1",
                                           "--no-dashboard"], env=env, cwd=tmp_path,
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        from dask.distributed import Client
        with Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=120)
        remote = study_json(capsys, *argv, "--backend", "dask", "--scheduler", address, "--out", tmp_path / "dask")
        local = study_json(capsys, *argv, "--jobs", "2", "--out", tmp_path / "local")
        # the convention: DASK_SCHEDULER_ADDRESS instead of --scheduler, resumed from the processes' cache
        os.environ["DASK_SCHEDULER_ADDRESS"] = address
        try:
            resumed = study_json(capsys, *argv, "--backend", "dask", "--out", tmp_path / "local")
        finally:
            del os.environ["DASK_SCHEDULER_ADDRESS"]
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            p.wait(timeout=60)
    assert remote[0]["runs"]["computed"] == 6 and resumed[0]["runs"]["cached"] == 6
    for doc in (remote[0], resumed[0]):
        for tab, d in local[0]["tables"].items():
            np.testing.assert_allclose(doc["tables"][tab]["V"], d["V"], rtol=1e-12, atol=0.0)
        assert [(r["set"], r["modes_needed"]) for r in doc["ranking"]] == [
            (r["set"], r["modes_needed"]) for r in local[0]["ranking"]]
        for a, b in zip(doc["ranking"], local[0]["ranking"]):
            np.testing.assert_allclose(a["rel"], b["rel"], rtol=1e-12, atol=0.0)
    # the workers compiled their own libraries, in their own cache
    assert list(worker_cache.rglob("*.so"))
