r"""Heckmann's (2010) two comparison studies (slides "Slider Crank Example" and
"Double Pendulum Example"), with every admissible mode set of the flexible body.

Slider crank (``examples/slider_crank.toml``): rigid crank driven at constant
speed :math:`\Omega = 150` rad/s, flexible aluminium connecting rod on revolute
joints at both ends (a closed loop: the rule gives pinned-pinned, i.e.
supported-supported, modes), compared with free-free modes (Shabana 1996), two
revolutions from an undeformed start. The first supported bending frequency of
the rod, :math:`\pi^2\sqrt{EI/\rho A}/L^2 = 817` rad/s, is 5.4 times the crank
speed: the excitation is subcritical.

Double pendulum (``examples/double_pendulum.toml``): a flexible first link on
a revolute joint to the ground, a rigid second link at its end, released from
the horizontal under gravity, one second. The rule (tree, joint towards the
root revolute, other joint free) gives pinned-free modes; compared with
clamped-free modes (tangent frame).

Deformations for the normalisation and the plots are measured in one common
frame built from the absolute positions: for the rod the chord through its two
joints, for the pendulum link the mean axis through the pin (the
pinned-free frame's Buckens condition), since the chord through its end point
would hide the end-point displacement.
"""

from __future__ import annotations

from pathlib import Path

from symflex.errors import StudyError
from symflex.model import load_model
from symflex.studies.comparison import ComparisonStudy
from symflex.studies.metrics import CommonFrame
from symflex.studies.runner import Scenario

#: Heckmann's studies' models ship with the package (``symflex/data``), so that
#: ``symflex study all`` works from any installation and directory; they are
#: copies of ``examples/slider_crank.toml`` and ``examples/double_pendulum.toml``
#: (a test keeps them identical).
MODELS = Path(__file__).resolve().parents[1] / "data"

#: Heckmann's (2010) tables (V in 1e-4 m^2 s) and its 5 % thresholds.
PUBLISHED = {
    "slider-crank": {"threshold": 5.5, "tables": {
        "A": [10.5, 10.6, 2.59, 2.59, 1.26, 1.26, 0.87],
        "B": [10.5, 10.7, 10.7, 10.7, 10.7, 10.7, 10.7],
        "C": [10.5, 10.7, 3.00, 3.07, 2.05, 2.06, 1.83]}},
    "double-pendulum": {"threshold": 2.62, "tables": {
        "A": [21.9, 1.85, 0.56, 0.43, 0.42, 0.42, 0.46],
        "B": [21.9, 23.8, 24.3, 24.5, 24.6, 24.6, 24.6],
        "C": [21.9, 3.11, 5.24, 5.96, 6.18, 6.28, 6.34]}},
}

STUDIES = ("slider-crank", "double-pendulum")


def _model(name: str):
    path = MODELS / name
    if not path.exists():
        raise StudyError(f"the study model {path} is missing from the installation", item=name,
                         fix="reinstall symflex (pip install .)")
    return load_model(path)


def slider_crank(modes=tuple(range(1, 8)), stiffening=(False,)) -> ComparisonStudy:
    """Supported-supported (rule) vs free-free modes of the connecting rod."""
    system = _model("slider_crank.toml")
    omega = dict(system.parameters)["Omega"]
    return ComparisonStudy(
        name="slider-crank", system=system, body="rod", rule_bc="pinned-pinned", other_bc="free-free",
        bcs=("pinned-pinned", "free-free", "clamped-pinned", "clamped-free", "pinned-free"),
        scenario=Scenario(t_end=4 * 3.141592653589793 / omega, n_out=2001),
        modes=tuple(modes), frame=CommonFrame.CHORD, stiffening=tuple(stiffening), probe=0.5,
        abscissa_speed=omega, published_tables=PUBLISHED["slider-crank"]["tables"],
        published_threshold=PUBLISHED["slider-crank"]["threshold"])


def double_pendulum(modes=tuple(range(1, 8)), stiffening=(False,)) -> ComparisonStudy:
    """Pinned-free (rule) vs clamped-free modes of the first link."""
    system = _model("double_pendulum.toml")
    return ComparisonStudy(
        name="double-pendulum", system=system, body="link1", rule_bc="pinned-free", other_bc="clamped-free",
        bcs=("pinned-free", "clamped-free", "pinned-pinned", "free-free"),
        scenario=Scenario(t_end=1.0, n_out=2001),
        modes=tuple(modes), frame=CommonFrame.PINNED_MEAN, stiffening=tuple(stiffening), probe=1.0,
        published_tables=PUBLISHED["double-pendulum"]["tables"], published_threshold=PUBLISHED["double-pendulum"]["threshold"])


def study(name: str, modes=tuple(range(1, 8)), stiffening=(False,)) -> ComparisonStudy:
    """Heckmann's study called ``name`` (one of :data:`STUDIES`)."""
    makers = {"slider-crank": slider_crank, "double-pendulum": double_pendulum}
    if name not in makers:
        raise StudyError(f"unknown study {name!r}", item="study", fix="use one of: " + ", ".join(STUDIES) + ", all")
    return makers[name](modes, stiffening)
