"""Helpers of the FE-body tests: beams written as FE structures with symflex's own frame elements,
and the example models with such a structure in place of the analytic beam."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from symflex.flex import fem
from symflex.flex.section import Section
from symflex.flex.structure import save_structure, structure_from_mesh
from symflex.model import load_model

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

#: The double pendulum's first link and the slider crank's rod (examples/*.toml).
LINK1 = dict(length=1.0, section=Section(rhoA=2.7, EA=7.0e7, EIy=50.0, EIz=50.0))
ROD = dict(length=0.304, section=Section(rhoA=0.2, EA=5.11e6, EIy=11.7, EIz=11.7))


def beam_structure(directory: Path, length: float, section: Section, elements: int = 24, planar: bool = True,
                   suffix: str = "json") -> Path:
    """A straight beam on the x axis, ``elements`` frame elements, written with ``save_structure``.

    Node sets ``A`` (x = 0), ``B`` (x = length), ``M`` (mid-span; ``elements`` even).
    """
    mesh = dataclasses.replace(fem.line_mesh(length, elements, section), planar=planar)
    st = structure_from_mesh(mesh, {"A": [1], "B": [elements + 1], "M": [elements // 2 + 1]})
    target = directory / ("beam.npz" if suffix == "npz" else "beam")
    return save_structure(st, target)


def with_fe_body(example: str, body: str, structure: Path, count: int = 3, extra: str = "") -> str:
    """The example's model text with ``body`` (an analytic beam with points A, B) as an FE body."""
    text = (EXAMPLES / example).read_text()
    start = text.index(f'name = "{body}"')
    end = text.index("[[bodies]]", start)
    fe = (f'name = "{body}"\ntype = "fe"\nstructure = "{structure.as_posix()}"\n'
          f'points = {{ A = "A", B = "B", M = "M" }}\n[bodies.modes]\ncount = {count}\n{extra}\n')
    return text[:start] + fe + text[end:]


def analytic_with_midpoint(example: str, body: str):
    """The example model with a point ``M`` at mid-span of its analytic beam ``body``."""
    system = load_model(EXAMPLES / example)
    beam = system.body(body)
    points = dict(beam.points) | {"M": beam.length / 2}
    bodies = tuple(dataclasses.replace(b, points=points) if b.name == body else b for b in system.bodies)
    return dataclasses.replace(system, bodies=bodies)
