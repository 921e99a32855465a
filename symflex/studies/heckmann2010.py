r"""Heckmann's (2010) two comparison studies (slides "Slider Crank Example" and
"Double Pendulum Example"): two model files with a ``[study]`` table each,
run by the code that runs any model file (:func:`symflex.studies.plan.studies_of`).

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

Deformations for the normalisation and the plots are measured in the common
frame the body's role gives: for the rod the chord through its two joints,
for the pendulum link the mean axis through the pin (the pinned-free frame's
Buckens condition), since the chord through its end point would hide the
end-point displacement.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from symflex.errors import StudyError
from symflex.model import StudySettings, load_model
from symflex.studies.comparison import ComparisonStudy
from symflex.studies.plan import studies_of

#: Heckmann's studies' models ship with the package (``symflex/data``), so that
#: ``symflex study all`` works from any installation and directory; they are
#: copies of ``examples/slider_crank.toml`` and ``examples/double_pendulum.toml``
#: (a test keeps them identical).
MODELS = Path(__file__).resolve().parents[1] / "data"

#: The studies by name, and their model files in :data:`MODELS`.
FILES = {"slider-crank": "slider_crank.toml", "double-pendulum": "double_pendulum.toml"}
STUDIES = tuple(FILES)


def model_path(name: str) -> Path:
    """The packaged model file of Heckmann's study ``name``.

    Raises
    ------
    StudyError
        For an unknown name, or a model file missing from the installation.
    """
    if name not in FILES:
        raise StudyError(f"unknown study {name!r}", item="study",
                         fix="use one of: " + ", ".join(STUDIES) + ", all, or a model file")
    path = MODELS / FILES[name]
    if not path.exists():
        raise StudyError(f"the study model {path} is missing from the installation", item=name,
                         fix="reinstall symflex (pip install .)")
    return path


def study(name: str, modes=tuple(range(1, 8)), stiffening=(False,)) -> ComparisonStudy:
    """Heckmann's study called ``name`` (one of :data:`STUDIES`), by its model file's ``[study]`` table.

    ``modes`` and ``stiffening`` (``(False,)`` or ``(False, True)``) replace the table's.
    """
    system = load_model(model_path(name))
    settings = dataclasses.replace(system.study or StudySettings(), modes=tuple(modes),
                                   stiffening=True in tuple(stiffening))
    (st,) = studies_of(system, settings)
    if tuple(stiffening) == (True,):
        st = dataclasses.replace(st, stiffening=(True,))
    return st


def slider_crank(modes=tuple(range(1, 8)), stiffening=(False,)) -> ComparisonStudy:
    """Supported-supported (rule) vs free-free modes of the connecting rod."""
    return study("slider-crank", modes, stiffening)


def double_pendulum(modes=tuple(range(1, 8)), stiffening=(False,)) -> ComparisonStudy:
    """Pinned-free (rule) vs clamped-free modes of the first link."""
    return study("double-pendulum", modes, stiffening)
