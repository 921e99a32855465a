r"""A space truss mast written as an "FE structure from elsewhere" (Matrix Market
K, M + nodes + DOF map with translations only) to ``examples/fe_truss/``.

The structure both ``examples/fe_truss.toml`` (symflex) and
``benchmarks/fe_frame.py`` (Exudyn's ``ObjectFFRFreducedOrder``) read: its
nodes carry the three translations only, which is what Exudyn's
``FEMinterface`` takes, so both tools get the same ``K`` and ``M`` and the
same interface conditions without any RBE2 or rotational DOF in between.

The mast hangs from a hinge along the world x axis: a square section set on
its diagonal (corners :math:`(\pm a, 0)`, :math:`(0, \pm a)`), ``LEVELS`` + 1
rings :math:`h` apart down to :math:`z = -H`, an apex node below the last
ring. Bars: the four chords, the square rings with one diagonal each
(alternately along y and x, the top ring's along y: the x one would join the
two hinge nodes), one face diagonal per face and bay (all of one hand, so the
mast is chiral and its bending and torsion couple), four bars to the apex.
Node set ``hinge`` = the two top corners on the x axis (their centroid, the
RBE2 master, is the origin); ``tip`` = the apex.

Elements: the pin-jointed bar of axial stiffness :math:`EA/\ell` along its
unit vector :math:`e`,

.. math:: K_e = \frac{EA}{\ell}\begin{bmatrix} e e^T & -e e^T \\ -e e^T & e e^T\end{bmatrix},

and lumped masses :math:`\rho A \ell / 2` at both ends (a diagonal ``M``:
every invariant either tool forms from it is then exact, and both form the
same ones).

Run ``python examples/make_fe_truss.py [OUTDIR]``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import scipy.sparse as sps

from symflex.flex.structure import FEStructure, save_structure

HERE = Path(__file__).resolve().parent
#: Half diagonal of the square section, ring spacing, number of bays, apex drop (m).
HALF_WIDTH, BAY, LEVELS, APEX = 0.06, 0.25, 4, 0.15
#: Nylon rods of 4 mm diameter (a soft mast: modes 18 to 84 Hz on the hinge, an apex deflection of 0.13 mm in examples/fe_truss.toml).
YOUNG, DENSITY, AREA = 3.0e9, 1150.0, np.pi * 0.002**2


def truss_geometry():
    """Node coordinates (N x 3), bars (pairs of node indices) and node sets (indices) of the mast."""
    a = HALF_WIDTH
    corners = [(a, 0.0), (0.0, a), (-a, 0.0), (0.0, -a)]
    coords = [(x, y, -k * BAY) for k in range(LEVELS + 1) for x, y in corners]
    node = {(k, c): 4 * k + c for k in range(LEVELS + 1) for c in range(4)}
    bars = []
    for k in range(LEVELS + 1):
        bars += [(node[k, c], node[k, (c + 1) % 4]) for c in range(4)]           # ring
        first = 1 if k % 2 == 0 else 0                                           # y diagonal on even rings
        bars.append((node[k, first], node[k, first + 2]))
        if k < LEVELS:
            bars += [(node[k, c], node[k + 1, c]) for c in range(4)]             # chords
            bars += [(node[k, c], node[k + 1, (c + 1) % 4]) for c in range(4)]   # face diagonals
    coords.append((0.0, 0.0, -LEVELS * BAY - APEX))
    apex = len(coords) - 1
    bars += [(node[LEVELS, c], apex) for c in range(4)]
    sets = {"hinge": [node[0, 0], node[0, 2]], "tip": [apex]}
    return np.array(coords, dtype=float), bars, sets


def truss_matrices(coords, bars, E=YOUNG, rho=DENSITY, A=AREA):
    """Bar stiffness and lumped mass matrices, DOF order node-major (ux, uy, uz of node 0, then node 1, ...)."""
    n = 3 * len(coords)
    K = np.zeros((n, n))
    m = np.zeros(len(coords))
    for i, j in bars:
        d = coords[j] - coords[i]
        ell = float(np.linalg.norm(d))
        e = d / ell
        k = E * A / ell * np.outer(e, e)
        si, sj = slice(3 * i, 3 * i + 3), slice(3 * j, 3 * j + 3)
        K[si, si] += k
        K[sj, sj] += k
        K[si, sj] -= k
        K[sj, si] -= k
        m[[i, j]] += 0.5 * rho * A * ell
    return sps.csr_matrix(K), sps.diags(np.repeat(m, 3)).tocsr()


def truss_structure() -> FEStructure:
    """The mast as an :class:`FEStructure` (node ids 1..N, translations only)."""
    coords, bars, sets = truss_geometry()
    K, M = truss_matrices(coords, bars)
    ids = np.arange(1, len(coords) + 1)
    return FEStructure(K, M, ids, coords, np.repeat(ids, 3), np.tile(np.arange(3), len(coords)),
                       {k: tuple(int(i) + 1 for i in v) for k, v in sets.items()})


def write(outdir: Path = HERE / "fe_truss") -> Path:
    """Write the structure files; return the manifest path."""
    return save_structure(truss_structure(), outdir)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out = write(Path(argv[0]) if argv else HERE / "fe_truss")
    st = truss_structure()
    lam = np.linalg.eigvalsh(st.K.toarray() / np.sqrt(np.outer(st.M.diagonal(), st.M.diagonal())))
    print(f"wrote {out}: {len(st.node_ids)} nodes, {st.n_dof} DOF, mass {st.M.diagonal().sum() / 3:.4f} kg, "
          f"{int(np.sum(lam < 1e-8 * lam.max()))} rigid modes")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
