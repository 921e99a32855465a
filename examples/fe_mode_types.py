"""Mode types on a body with a loaded free interface: convergence of eigenmodes (the rule's set),
eigenmodes plus static (attachment) modes and Craig-Bampton sets against a fine reference.

The double pendulum of examples/double_pendulum.toml, its first link an FE structure (24 in-plane
frame elements, written with ``save_structure``): the rule pins it at the shoulder and frees the elbow,
where the second link hangs (the loaded free interface). For every set the released pendulum is
simulated for ``T`` seconds and compared with the reference (``REFERENCE`` eigenmodes of the rule):

    error = max_t |r_B(t) - r_B,ref(t)| / max_t |u_B,ref(t)|

with r_B the elbow's world position and u_B the reference's elastic deflection there (normal to the
link's axis). Sets are compared at the same number of modal coordinates n:

* ``eigen (rule)``: the n lowest pinned-free eigenmodes (the rule's conditions);
* ``eigen (clamped)``: n clamped-free eigenmodes (an override that holds the pin's rotation);
* ``eigen+static``: n - 2 pinned-free eigenmodes and the two attachment modes of the elbow loads
  (its joint transmits u_x, u_y; inertia relief for the rotation left about the pin);
* ``craig-bampton``: n - 3 fixed-interface modes and the constraint modes of the interface
  directions the rule leaves free (r_z at the pin, u_x, u_y, r_z at the elbow), less the rigid rotation.

Run ``python examples/fe_mode_types.py [N ...]`` (default N = 3 4 5 6); prints a Markdown table.
"""

from __future__ import annotations

import dataclasses
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

from symflex.flex import fem
from symflex.flex.section import Section
from symflex.flex.structure import save_structure, structure_from_mesh
from symflex.model import FEBody, FEModes, load_model
from symflex.simulate import simulate_system

HERE = Path(__file__).resolve().parent
T, N_OUT, REFERENCE = 0.5, 101, 16
SETS = {"eigen (rule)": ("eigen", 0, ()), "eigen (clamped)": ("eigen", 0, (("A", "clamped"),)),
        "eigen+static": ("eigen+static", 2, ()), "craig-bampton": ("craig-bampton", 3, ())}


def link_structure(folder: Path, elements: int = 24) -> Path:
    """Link 1 of the double pendulum (L = 1 m, rhoA = 2.7 kg/m, EI = 50 N m^2, EA = 7e7 N) as in-plane FE."""
    sec = Section(rhoA=2.7, EA=7.0e7, EIy=50.0, EIz=50.0)
    mesh = dataclasses.replace(fem.line_mesh(1.0, elements, sec), planar=True)
    return save_structure(structure_from_mesh(mesh, {"A": [1], "B": [elements + 1]}), folder / "link1")


def pendulum(structure: Path, method: str, count: int, overrides=()):
    """examples/double_pendulum.toml with link1 as the FE body."""
    system = load_model(HERE / "double_pendulum.toml")
    link = FEBody("link1", str(structure), points={"A": "A", "B": "B"},
                  modes=FEModes(count=count, method=method, overrides=dict(overrides)))
    return dataclasses.replace(system, bodies=tuple(link if b.name == "link1" else b for b in system.bodies))


def elbow(system) -> tuple[np.ndarray, np.ndarray]:
    """World position of the elbow and its deflection normal to the link axis, over time."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # the clamped override is warned about, on purpose
        tr = simulate_system(system, t_end=T, n_out=N_OUT, points=["link1.B"], reltol=1e-10,
                             abstol=1e-12).trajectory
    r = np.asarray(tr.outputs["link1.B.position"])[:, :2]
    q = tr.column("shoulder.rz")
    return r, np.einsum("ti,ti->t", r, np.column_stack([-np.sin(q), np.cos(q)]))


def table(ns=(3, 4, 5, 6), folder: Path | None = None) -> dict:
    """Errors per set and number of modal coordinates (see the module docstring)."""
    with tempfile.TemporaryDirectory() as tmp:
        structure = link_structure(Path(folder or tmp))
        r_ref, u_ref = elbow(pendulum(structure, "eigen", REFERENCE))
        scale = np.abs(u_ref).max()
        out = {}
        for name, (method, extra, overrides) in SETS.items():
            for n in ns:
                if n - extra < 1:
                    continue
                r, _ = elbow(pendulum(structure, method, n - extra, overrides))
                out[(name, n)] = float(np.abs(np.linalg.norm(r - r_ref, axis=1)).max() / scale)
    return out


def main(argv=None) -> int:
    ns = [int(a) for a in (argv if argv is not None else sys.argv[1:])] or [3, 4, 5, 6]
    errors = table(ns)
    print("| modal coordinates | " + " | ".join(SETS) + " |")
    print("| --- " * (len(SETS) + 1) + "|")
    for n in ns:
        cells = [f"{errors[(name, n)]:.2e}" if (name, n) in errors else "-" for name in SETS]
        print(f"| {n} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
