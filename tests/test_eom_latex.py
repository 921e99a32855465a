"""The LaTeX document of the equations of motion (symflex.eom.latex).

What a reader needs: the block form with named invariants, the model's own
coordinate names, short explicit forms that are right, invariant values that
are right, a file of reasonable size that compiles with pdflatex.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import sympy
from scipy.optimize import brentq

from symflex.cli import main
from symflex.build import with_modes
from symflex.eom import derive
from symflex.eom import latex
from symflex.model import load_model

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
MODELS = ("double_pendulum", "slider_crank", "four_bar", "spin_up_beam")


class _Lazy(dict):
    """Derived once per model on first use, so that a test pays only for the models it reads."""

    def __init__(self, make):
        super().__init__()
        self.make = make

    def __missing__(self, name):
        self[name] = value = self.make(name)
        return value


@pytest.fixture(scope="module")
def eoms():
    return _Lazy(lambda name: derive(load_model(EXAMPLES / f"{name}.toml")))


@pytest.fixture(scope="module")
def docs(eoms):
    return _Lazy(lambda name: eoms[name].latex())


@pytest.fixture(scope="module")
def rigid_pendulum():
    """The double pendulum with no elastic modes: a textbook rigid double pendulum."""
    return derive(with_modes(load_model(EXAMPLES / "double_pendulum.toml"), 0))


def _numbers(text: str) -> list[float]:
    r"""Numbers of a rendered list such as ``(4402.24,\allowbreak\ 46231.2)`` or ``1.2 \cdot 10^{-5}``."""
    text = re.sub(r"\\cdot 10\^\{(-?\d+)\}", r"e\1", text.replace(" ", ""))
    return [float(v) for v in re.findall(r"-?\d+(?:\.\d+)?(?:e-?\d+)?", text)]


def _row(doc: str, symbol: str) -> str:
    """The value cell of an invariants-table row ``symbol & meaning & value``."""
    (line,) = [ln for ln in doc.splitlines() if ln.startswith(symbol + " & ")]
    return line.split(" & ", 2)[2].rsplit(r"\\", 1)[0]   # without the row end \\[0.3ex]


@pytest.mark.parametrize("name", MODELS)
def test_document_is_small_complete_and_balanced(docs, name):
    doc = docs[name]
    # measured: 12.1 kB (double pendulum) .. 16.3 kB (four-bar); the expanded entries were 131k per line
    assert len(doc.encode()) < 50_000
    assert max(len(line) for line in doc.splitlines()) <= 2000
    assert doc.startswith(r"\documentclass") and doc.rstrip().endswith(r"\end{document}")
    assert r"\usepackage{amsmath,amssymb}" in doc and doc.count(r"\begin{document}") == 1
    begins = sorted(re.findall(r"\\begin\{([a-z*]+)\}", doc))
    ends = sorted(re.findall(r"\\end\{([a-z*]+)\}", doc))
    assert begins == ends
    plain = doc.replace(r"\{", "").replace(r"\}", "")
    assert plain.count("{") == plain.count("}")
    assert len(re.findall(r"\\\[(?![\d.])", doc)) == doc.count(r"\]")   # not the row spacing \\[0.3ex]


@pytest.mark.parametrize("name", MODELS)
def test_block_form_and_named_parts(docs, name):
    doc = docs[name]
    for part in (r"m I_3 & m\tilde d_C\T & C_t\T", r"m\tilde d_C & J & C_r\T", r"C_t & C_r & M_e",
                 r"K_e\,\eta_b + D_e\,\dot\eta_b", r"h_{\omega,b} = -\begin{pmatrix}",
                 r"M(y) = \sum_b L_b\T M_b L_b", r"L_b = \frac{\partial(\bar v_b, \bar\omega_b, \dot\eta_b)}",
                 r"h_{g,b} = \begin{pmatrix} m\,\bar g"):
        assert part in doc, part
    eom = load_model(EXAMPLES / f"{name}.toml")
    for body in (b.name for b in eom.bodies if b.name != eom.ground.name):
        b = latex.escape(body)
        assert r"\subsection*{3." in doc and rf"Body \texttt{{{b}}}" in doc
        assert rf"L_{{\mathrm{{{b}}}}}\T M_{{\mathrm{{{b}}}}} L_{{\mathrm{{{b}}}}}" in doc  # in the assembly


def test_coordinates_keep_the_model_names(docs, eoms):
    doc = docs["double_pendulum"]
    for symbol in (r"q_{\mathrm{shoulder},\mathrm{rz}}", r"q_{\mathrm{elbow},\mathrm{rz}}",
                   r"\eta_{\mathrm{link1},1}", r"\eta_{\mathrm{link1},3}", r"\dot{q}_{\mathrm{shoulder},\mathrm{rz}}"):
        assert symbol in doc
    assert r"\texttt{shoulder.rz}" in doc and r"\texttt{link1.eta2}" in doc
    sc = docs["slider_crank"]
    assert r"q_{\mathrm{crank\_pin},\mathrm{rz}}" in sc and r"\texttt{crank\_pin.rz}" in sc
    for name in eoms["slider_crank"].constraint_names:       # named constraints: piston_pin.tx, driver.motor
        assert r"\texttt{" + latex.escape(name) + "}" in sc
    for doc in (docs[name] for name in MODELS):
        # no sanitized sympy names: neither coordinates nor invariant parameters
        assert not re.search(r"shoulder_rz|crank_pin_rz|link1_eta|_eta\d|_F_\d|_P_\d\d_|_Psi_|_Phi_|_K_\d", doc)
        assert not re.search(r"(?<!\\)_[a-z]{2,}", doc.replace(r"\_", "")), "an unescaped underscore word"


def test_invariant_table_matches_the_pinned_free_beam(docs):
    """link1 of the double pendulum is pinned at the shoulder and free at the elbow (the rule).

    Mass-normalised modes, so ``M_e = I`` and ``K_e = diag(omega_k^2)`` with
    ``omega_k = (beta_k L)^2 sqrt(EI / (rhoA L^4))``, ``tan(beta L) = tanh(beta L)``;
    ``m = rhoA L`` and ``J_0 = diag(0, 1, 1) rhoA L^3 / 3``.
    """
    doc = docs["double_pendulum"].split(r"Body \texttt{link2}")[0]
    rhoA, EI, L = 2.7, 50.0, 1.0
    beta_l = [brentq(lambda x: np.tan(x) - np.tanh(x), (k + 1.25) * np.pi - 0.3, (k + 1.25) * np.pi + 0.3)
              for k in range(3)]
    omega = np.array(beta_l) ** 2 * np.sqrt(EI / (rhoA * L**4))
    # 6 significant digits shown: relative error at most 5e-6
    assert _numbers(_row(doc, "$K_e$")) == pytest.approx(omega**2, rel=1e-5)
    assert _numbers(_row(doc, r"$\omega_k$")) == pytest.approx(omega, rel=1e-5)
    assert _numbers(_row(doc, "$M_e$")) == pytest.approx([1, 1, 1], rel=1e-5)
    assert _numbers(_row(doc, "$m$")) == pytest.approx([rhoA * L], rel=1e-6)
    assert _numbers(_row(doc, "$J_0$")) == pytest.approx([0, rhoA * L**3 / 3, rhoA * L**3 / 3], rel=1e-5)
    assert _numbers(_row(doc, r"$m\,d_{C,0}$")) == pytest.approx([rhoA * L**2 / 2, 0, 0], rel=1e-5)
    # J(eta) of a planar bending field with M_e = I: J_zz = J0_zz + eta^T eta
    assert (r"J_{zz}(\eta) &= 0.9 + \eta_{\mathrm{link1},1}^{2} + \eta_{\mathrm{link1},2}^{2} + "
            r"\eta_{\mathrm{link1},3}^{2}") in doc


def _evaluate(expr, symbols, values: dict, point) -> float:
    return float(sympy.sympify(expr).xreplace(values).xreplace(dict(zip(symbols, point))))


def test_explicit_entries_are_the_rigid_double_pendulum(rigid_pendulum):
    """Short explicit M, h: equal to the derived entries and to the textbook rigid double pendulum."""
    eom = rigid_pendulum
    ctx = latex._Context(eom)
    m1, L1, I1 = 2.7, 1.0, 2.7 / 3          # rod about its end
    m2, c2, I2 = 1.0, 0.5, 0.0833 + 0.25    # about the elbow
    g0 = 9.81

    def textbook(q1, q2, w1, w2):
        M = np.array([[I1 + I2 + m2 * L1**2 + 2 * m2 * L1 * c2 * np.cos(q2), I2 + m2 * L1 * c2 * np.cos(q2)],
                      [I2 + m2 * L1 * c2 * np.cos(q2), I2]])
        h = np.array([m2 * L1 * c2 * np.sin(q2) * (2 * w1 * w2 + w2**2)
                      - (m1 * L1 / 2 + m2 * L1) * g0 * np.cos(q1) - m2 * c2 * g0 * np.cos(q1 + q2),
                      -m2 * L1 * c2 * np.sin(q2) * w1**2 - m2 * c2 * g0 * np.cos(q1 + q2)])
        return M, h

    symbols = list(eom.y) + list(eom.yd)
    values = {s: float(v) for s, v in zip(eom.p, eom.p_values)}
    rng = np.random.default_rng(3)
    for _ in range(3):
        point = rng.uniform(-2.0, 2.0, 4)
        M_ref, h_ref = textbook(*point)
        for i in range(2):
            e = ctx.short(eom.h[i])
            assert e is not None
            assert _evaluate(e, symbols, values, point) == pytest.approx(
                _evaluate(eom.h[i], symbols, values, point), rel=1e-12, abs=1e-12)
            assert _evaluate(e, symbols, values, point) == pytest.approx(h_ref[i], rel=1e-12, abs=1e-12)
            for j in range(2):
                e = ctx.short(eom.M[i, j])
                assert e is not None
                assert _evaluate(e, symbols, values, point) == pytest.approx(M_ref[i, j], rel=1e-12)
    doc = eom.latex()
    assert r"M_{1,1} &= 2.2333 + \cos{\left(q_{\mathrm{elbow},\mathrm{rz}} \right)}" in doc
    assert r"M_{2,2} &= 0.3333" in doc
    assert r"A_{\mathrm{link2}} = R_z(q_{\mathrm{shoulder},\mathrm{rz}} + q_{\mathrm{elbow},\mathrm{rz}})" in doc


def test_explicit_constraints_equal_the_derived_rows():
    """The rigid slider crank's loop-closure rows, simplified for display, keep their values."""
    eom = derive(with_modes(load_model(EXAMPLES / "slider_crank.toml"), 0))
    ctx = latex._Context(eom)
    symbols = list(eom.y) + [eom.t]
    values = {s: float(v) for s, v in zip(eom.p, eom.p_values)}
    rng = np.random.default_rng(5)
    for i in range(eom.g.shape[0]):
        e = ctx.short(eom.g[i])
        assert e is not None
        if not eom.constraint_names[i].startswith("driver."):   # the loop closure gets shorter
            assert latex._nodes(e, 10**6) < latex._nodes(eom.g[i], 10**6) / 2
        for _ in range(3):
            point = rng.uniform(-2.0, 2.0, len(symbols))
            assert _evaluate(e, symbols, values, point) == pytest.approx(
                _evaluate(eom.g[i], symbols, values, point), rel=1e-12, abs=1e-13)


def test_long_entries_fall_back_to_the_block_form(eoms, docs):
    eom = eoms["double_pendulum"]
    ctx = latex._Context(eom)
    assert len(str(eom.M[1, 1])) > 50_000          # the expanded entry the old output printed
    assert ctx.short(eom.M[1, 1]) is None
    assert latex.expanded_terms(sympy.Symbol("a") * (sympy.Symbol("b") + 1) ** 3 + 2) == 5
    assert "are longer than the limit" in docs["double_pendulum"]


def test_number_format():
    assert latex.number(0.000281902) == "0.000281902"
    assert latex.number(5.404377e7) == r"5.40438 \cdot 10^{7}"
    assert latex.number(-1.2e-5) == r"-1.2 \cdot 10^{-5}"
    assert latex.number(0.0) == "0"
    assert latex.escape("crank_pin.rz") == r"crank\_pin.rz"


def test_cli_writes_the_double_pendulum_document(capsys, tmp_path):
    tex = tmp_path / "eom.tex"
    assert main(["derive", str(EXAMPLES / "double_pendulum.toml"), "--latex", str(tex)]) == 0
    capsys.readouterr()
    text = tex.read_text()
    assert 5_000 < len(text.encode()) < 50_000
    assert r"\section*{Equations of motion: double\_pendulum}" in text


@pytest.mark.parametrize("name", MODELS)
def test_compiles_with_pdflatex(docs, name, tmp_path):
    if shutil.which("pdflatex") is None:
        pytest.skip("pdflatex is not installed")
    (tmp_path / f"{name}.tex").write_text(docs[name])
    run = subprocess.run(["pdflatex", "-interaction=nonstopmode", "-halt-on-error", f"{name}.tex"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=120)
    log = (tmp_path / f"{name}.log").read_text(errors="replace")
    assert run.returncode == 0, log[-2000:]
    assert (tmp_path / f"{name}.pdf").stat().st_size > 10_000
    # readable: nothing runs into the margin, no second run needed
    assert "Overfull \\hbox" not in log
    assert "Rerun" not in log
