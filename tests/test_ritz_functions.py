"""User Ritz functions of beams (``[bodies.modes] method = "ritz"``): the admissibility report, the
convergence of polynomial sets to the analytic frequencies (symflex.flex.analytic, the characteristic
equations), simulations against the eigenmode models, and one clear line for a bad set."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from symflex.cli import main
from symflex.errors import ModelError
from symflex.flex.analytic import analytic_modes
from symflex.flex.enums import DeformationKind
from symflex.flex.modes import _as_pair
from symflex.flex.reduction import ritz_modeset
from symflex.flex.section import Section
from symflex.model import load_model
from symflex.model.elements import FEModes, ModeRequest
from symflex.simulate import simulate_system

from fe_common import analytic_with_midpoint

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
X = sp.Symbol("x", real=True)
RHOA, EI = 2.7, 50.0
SEC = Section(rhoA=RHOA, EIz=EI, EA=7e7)
BENDING = DeformationKind.BENDING_Y


def _ritz_model(tmp_path: Path, example: str, body: str, functions, mid: float | None = None, name=None) -> Path:
    """The example's model text with ``body``'s modes replaced by ``method = "ritz"`` and ``functions``."""
    text = (EXAMPLES / example).read_text()
    start = text.index("[bodies.modes]", text.index(f'name = "{body}"'))
    end = text.index("\n[", start + 5)
    listed = ", ".join(f'"{f}"' for f in functions)
    text = text[:start] + f'[bodies.modes]\nmethod = "ritz"\nfunctions = [{listed}]\n' + text[end:]
    if mid is not None:
        text = text.replace(f"points = {{ A = 0.0, B = {2 * mid:g} }}",
                            f"points = {{ A = 0.0, B = {2 * mid:g}, M = {mid:g} }}")
    path = tmp_path / (name or f"ritz_{example}")
    path.write_text(text)
    return path


@pytest.mark.parametrize("bc, base, at6", [
    ("clamped-free", lambda k: X**(k + 2), (1e-9, 1e-4, 2e-3)),        # measured 8e-11, 1.4e-5, 3.1e-4
    ("pinned-free", lambda k: X**(k + 2), (1e-5, 1e-3, 6e-2)),         # 1.2e-6, 1.9e-4, 3.1e-2 (x taken out)
    ("pinned-pinned", lambda k: X * (1 - X) * X**k, (1e-6, 1e-4, 6e-2)),  # 1.4e-7, 1.8e-5, 1.7e-2
])
def test_polynomial_ritz_functions_converge_to_the_analytic_frequencies(bc, base, at6):
    """Rayleigh-Ritz on nested polynomial spaces: the first three frequencies are upper bounds of the
    analytic ones (roots of the characteristic equation), fall monotonically from 3 to 6 functions, and
    at 6 lie within the given relative errors. The pinned-free set keeps the partial Buckens frame: its
    functions are made mass-orthogonal to the rigid rotation about the pin (checked to 1e-9)."""
    exact = analytic_modes(_as_pair(bc, BENDING), 3, 1.0, EI, RHOA, BENDING).omega
    errors = []
    for n in range(3, 7):
        ms = ritz_modeset([base(k) for k in range(n)], X, 1.0, SEC, bc, orthonormalize=True, rigid=True)
        assert np.allclose(ms.Me, np.eye(n)) and np.allclose(ms.Ke, np.diag(ms.omega**2))
        assert max(ms.verify_frames().values()) < 1e-9
        errors.append(ms.omega[:3] / exact - 1)
    errors = np.array(errors)
    assert np.all(errors > -1e-10)                                   # upper bounds
    assert np.all(np.diff(errors, axis=0) <= 1e-12)                  # nested spaces: never worse
    assert np.all(errors[-1] < np.array(at6))
    if bc == "pinned-free":
        assert ms.n_rigid == 1 and ms.frame.value == "partial_buckens"


def test_admissibility_report_names_the_bad_function():
    """Independence and the kinematic conditions: one error each, naming the function and the condition."""
    with pytest.raises(Exception, match=r"'x' violates the kinematic condition w' = 0 at x = 0"):
        ritz_modeset([X, X**2], X, 1.0, SEC, "clamped-free", names=["x", "x**2"])
    with pytest.raises(Exception, match=r"'2\*x\*\*2 - x\*\*3' is a combination of those before it"):
        ritz_modeset([X**2, X**3, 2 * X**2 - X**3], X, 1.0, SEC, "clamped-free",
                     names=["x**2", "x**3", "2*x**2 - x**3"])
    with pytest.raises(Exception, match="rigid motion the conditions leave"):
        ritz_modeset([X**2, 3 * X], X, 1.0, SEC, "pinned-free", rigid=True, names=["x**2", "3*x"])
    # x + x**2 is admissible at a pin: what is left after taking out the rotation about the pin is elastic
    ms = ritz_modeset([X + X**2, X**3], X, 1.0, SEC, "pinned-free", rigid=True)
    assert ms.n == 2 and max(ms.verify_frames().values()) < 1e-9
    # the checks do not depend on the units: a 1 cm beam's x**6 is not "rigid" (its norm is 1e-8 of x**2's),
    # and its frequencies are those of the 1 m beam times 1e4 (omega ~ 1/L^2)
    funcs = [X**k for k in range(2, 7)]
    short = ritz_modeset(funcs, X, 0.01, SEC, "pinned-free", rigid=True, orthonormalize=True)
    unit = ritz_modeset(funcs, X, 1.0, SEC, "pinned-free", rigid=True, orthonormalize=True)
    np.testing.assert_allclose(short.omega, 1e4 * unit.omega, rtol=1e-9)


def test_ritz_request_in_the_api():
    """The counts are the functions' numbers; functions need method ritz; FE bodies refuse ritz."""
    req = ModeRequest(method="ritz", functions=((BENDING, ("x**2", "x**3")), (DeformationKind.AXIAL, ("x",))))
    assert req.count(BENDING) == 2 and req.count(DeformationKind.AXIAL) == 1 and req.total == 3
    with pytest.raises(ModelError, match="method is 'eigen'"):
        ModeRequest(functions=((BENDING, ("x**2",)),))
    with pytest.raises(ModelError, match="needs Ritz functions"):
        ModeRequest(method="ritz")
    with pytest.raises(ModelError, match="not allowed"):
        ModeRequest(method="ritz", functions=((BENDING, ("exec(1)",)),))
    with pytest.raises(ModelError, match="for beams"):
        FEModes(count=2, method="ritz")


def test_sine_ritz_rod_is_the_analytic_slider_crank(tmp_path):
    """The slider crank's rod (loop rule: pinned-pinned) with the functions sin(k pi x / L), k = 1..3: the
    span of the analytic pinned-pinned modes, so the model is the eigenmode model. Mid-span deflection
    from the chord within 1e-7 of its peak of the analytic model's (measured 2e-10 at a 5.9 mm peak),
    the slider within 1e-10 m (measured 2e-13), the same coordinates."""
    path = _ritz_model(tmp_path, "slider_crank.toml", "rod", [f"sin({k}*pi*x/L)" for k in (1, 2, 3)], mid=0.152)
    runs = {}
    for name, system in (("ritz", load_model(path)), ("eigen", analytic_with_midpoint("slider_crank.toml", "rod"))):
        runs[name] = simulate_system(system, t_end=0.1, n_out=101, points=["rod.A", "rod.B", "rod.M"],
                                     reltol=1e-10, abstol=1e-12).trajectory
    assert runs["ritz"].coordinate_names == runs["eigen"].coordinate_names
    d = {k: _chord_deflection(tr) for k, tr in runs.items()}
    peak = np.abs(d["eigen"]).max()
    assert peak > 1e-3
    assert np.abs(d["ritz"] - d["eigen"]).max() < 1e-7 * peak
    assert np.abs(runs["ritz"].column("track.tz") - runs["eigen"].column("track.tz")).max() < 1e-10


def _pos(tr, name):
    return np.asarray(tr.outputs[f"{name}.position"])[:, :2]


def _chord_deflection(tr):
    a, b, m = _pos(tr, "rod.A"), _pos(tr, "rod.B"), _pos(tr, "rod.M")
    e = (b - a) / np.linalg.norm(b - a, axis=1)[:, None]
    return np.einsum("ti,ti->t", m - 0.5 * (a + b), np.column_stack([-e[:, 1], e[:, 0]]))


def _tip_deflection(tr):
    """link1's tip B normal to the link's frame axis through the pin (the frame rotates with shoulder.rz)."""
    q = tr.column("shoulder.rz")
    return np.einsum("ti,ti->t", _pos(tr, "link1.B") - _pos(tr, "link1.A"), np.column_stack([-np.sin(q), np.cos(q)]))


def _eigen_double_pendulum(n: int):
    system = analytic_with_midpoint("double_pendulum.toml", "link1")
    bodies = tuple(dataclasses.replace(b, modes=ModeRequest(counts=((BENDING, n),))) if b.name == "link1" else b
                   for b in system.bodies)
    return dataclasses.replace(system, bodies=bodies)


@pytest.mark.slow
def test_polynomial_ritz_link_simulates_like_the_eigenmode_double_pendulum(tmp_path):
    """Double pendulum (about 8 s at load 5), link1 (tree rule: pinned at the shoulder, free at the
    elbow) with x^2 .. x^(n+1), against a reference of 8 analytic eigenmodes over 0.5 s: the elbow's
    deflection and both joint angles converge as functions are added (3, 4, 6; measured tip 5.7e-2,
    2.3e-2, 1.5e-2 of its 2.2 cm peak; angles 1.5e-3, 8.4e-4, 4.1e-4 rad), 3 functions are within 3x
    the error of 3 eigenmodes (measured 2.6x tip, 1.5x angles: the eigenmodes are the better basis at
    equal size), and every undamped Ritz run conserves energy (drift < 1e-8, measured <= 3e-10)."""
    kw = dict(t_end=0.5, n_out=51, points=["link1.A", "link1.B"], reltol=1e-10, abstol=1e-12)
    ref = simulate_system(_eigen_double_pendulum(8), **kw).trajectory
    tip = _tip_deflection(ref)
    peak = np.abs(tip).max()

    def errors(tr):
        return (np.abs(_tip_deflection(tr) - tip).max() / peak,
                max(np.abs(tr.column(j) - ref.column(j)).max() for j in ("shoulder.rz", "elbow.rz")))

    ritz = []
    for n in (3, 4, 6):
        path = _ritz_model(tmp_path, "double_pendulum.toml", "link1", [f"x**{k}" for k in range(2, n + 2)],
                           name=f"dp_ritz{n}.toml")
        tr = simulate_system(load_model(path), **kw).trajectory
        assert tr.energy_drift_rel < 1e-8
        ritz.append(errors(tr))
    ritz = np.array(ritz)
    assert np.all(np.diff(ritz, axis=0) < 0)
    assert ritz[-1, 0] < 3e-2 and ritz[-1, 1] < 1e-3
    eig3 = np.array(errors(simulate_system(_eigen_double_pendulum(3), **kw).trajectory))
    assert np.all(ritz[0] < 3 * eig3)


@pytest.mark.parametrize("functions, extra, what", [
    ('["x**2 + 1", "x**3"]', "", "'x**2 + 1' violates the kinematic condition w = 0 at A (x = 0, joint 'shoulder')"),
    ('["x**2", "x**3", "x**2 - 2*x**3"]', "", "'x**2 - 2*x**3' is a combination of those before it"),
    ('["x", "x**3"]', "", "'x' is a rigid motion the conditions leave"),
    ('["x**2", "y"]', "", "unknown name 'y'"),
    ('["x**2"]', "bending_y = 2\n", "bending_y = 2 but 1 Ritz functions are given"),
])
def test_a_bad_ritz_set_is_one_line_exit_2(tmp_path, capsys, functions, extra, what):
    text = (EXAMPLES / "double_pendulum.toml").read_text()
    text = text.replace("[bodies.modes]\nbending_y = 3\n",
                        f'[bodies.modes]\nmethod = "ritz"\nfunctions = {functions}\n{extra}', 1)
    path = tmp_path / "bad.toml"
    path.write_text(text)
    assert main(["modes", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"symflex: {path}: bodies.link1.modes.functions")
    assert what in err and "(fix: " in err


def test_modes_override_keeps_the_first_functions_and_studies_refuse_a_ritz_body(tmp_path, capsys):
    """--modes N on a ritz beam keeps its first N functions (nested spaces; more than it has: one line,
    exit 2); a [study] of a ritz body is refused in one line (it compares eigenmode sets)."""
    from symflex.model.system import with_modes

    path = _ritz_model(tmp_path, "double_pendulum.toml", "link1", ["x**2", "x**3", "x**4"])
    system = load_model(path)
    link1 = with_modes(system, 2).body("link1")
    assert link1.modes.functions_of(BENDING) == ("x**2", "x**3") and link1.modes.total == 2
    assert with_modes(system, 0).body("link1").modes.total == 0
    assert main(["simulate", str(path), "--modes", "4", "--t-end", "0.01"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--modes 4, but beam 'link1' has only 3 bending_y Ritz functions" in err
    assert main(["study", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "'link1' has user Ritz functions" in err
