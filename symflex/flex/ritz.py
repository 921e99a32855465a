r"""Ritz vectors of a held FE model by method: eigenmodes, Craig-Bampton, eigenmodes plus static modes.

The model's kinematic conditions (the rule's) are already eliminated from
``K`` and ``M``; the rigid modes they leave are given, and every vector is made
M-orthogonal to them, so the set lives in the frame the conditions imply.
Each set is rotated onto its Ritz eigenvectors (M-orthonormal,
:math:`V^T K V = \mathrm{diag}\,\omega^2`), which spans the same space.
Craig-Bampton, with interior DOF ``i`` and boundary DOF ``b``:

.. math:: \begin{pmatrix} u_i \\ u_b \end{pmatrix} =
          \begin{pmatrix} \Phi_i & -K_{ii}^{-1}K_{ib} \\ 0 & I \end{pmatrix}
          \begin{pmatrix} \eta \\ u_b \end{pmatrix} .
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sps
import scipy.sparse.linalg as spla

from symflex.errors import ModeError
from symflex.flex import fem


def _solve(K, B):
    if sps.issparse(K):
        return spla.splu(sps.csc_matrix(K)).solve(np.asarray(B.toarray() if sps.issparse(B) else B))
    return sla.solve(K, B, assume_a="sym")


def constraint_modes(K, boundary, interior) -> np.ndarray:
    """Static constraint modes: unit displacement of each boundary DOF, interior
    DOF free, all others held. Rows follow ``concat(interior, boundary)``.

    .. math:: \\Psi_c = \\begin{pmatrix} -K_{ii}^{-1} K_{ib} \\\\ I \\end{pmatrix}
    """
    K = sps.csr_matrix(K)
    Kii = K[interior][:, interior]
    Kib = K[interior][:, boundary]
    return np.vstack([-_solve(Kii, Kib), np.eye(len(boundary))])



def _m_orthonormal_basis(V: np.ndarray, M, rel_tol: float = 1e-10) -> np.ndarray:
    """An M-orthonormal basis of span(V), dropping directions below ``rel_tol`` of the largest (dependent ones)."""
    if V.shape[1] == 0:
        return V
    d = np.sqrt(np.maximum(np.einsum("ik,ik->k", V, M @ V), 0.0))
    V = V[:, d > 0] / d[d > 0]            # unit columns: the rank test does not depend on their scale
    G = V.T @ (M @ V)
    lam, W = np.linalg.eigh(0.5 * (G + G.T))
    keep = lam > rel_tol * max(lam.max(), 1e-300)
    return V @ (W[:, keep] / np.sqrt(lam[keep]))


def _without_rigid(V: np.ndarray, M, rigid: np.ndarray) -> np.ndarray:
    """``V`` made M-orthogonal to the (M-orthonormal) rigid modes: the elastic part in their frame."""
    if rigid.shape[1] == 0 or V.shape[1] == 0:
        return V
    return V - rigid @ (rigid.T @ (M @ V))


def _static_solve(K, M, rigid: np.ndarray, F: np.ndarray) -> np.ndarray:
    r"""Static response to loads ``F`` (columns); with rigid modes left, with inertia relief.

    .. math:: \begin{pmatrix} K & M R \\ R^T M & 0 \end{pmatrix}
              \begin{pmatrix} u \\ \mu \end{pmatrix} =
              \begin{pmatrix} (I - M R R^T) F \\ 0 \end{pmatrix}

    (the load balanced by the d'Alembert forces of the rigid motion it would
    cause; the response M-orthogonal to the rigid modes).
    """
    K = sps.csr_matrix(K)
    if rigid.shape[1] == 0:
        return _solve(sps.csc_matrix(K), F)
    MR = sps.csr_matrix(M) @ rigid
    Fb = F - MR @ (rigid.T @ F)
    A = sps.bmat([[K, sps.csr_matrix(MR)], [sps.csr_matrix(MR.T), None]], format="csc")
    rhs = np.vstack([Fb, np.zeros((rigid.shape[1], F.shape[1]))])
    return _solve(A, rhs)[:K.shape[0]]


def ritz_vectors(K, M, rigid: np.ndarray, method: str, count: int, *, boundary=(), loads=None):
    r"""Elastic Ritz vectors of a held model ``K, M`` (the rule's kinematic conditions already eliminated).

    Parameters
    ----------
    K, M : (n, n) sparse or dense
    rigid : (n, r)
        The rigid modes the conditions leave (M-orthonormal); every vector is
        made M-orthogonal to them (the elastic modes live in their frame).
    method : str
        ``"eigen"``: the ``count`` lowest eigenmodes. ``"craig-bampton"``:
        ``count`` fixed-interface modes (the ``boundary`` DOF held too) and the
        constraint modes of the ``boundary`` DOF,
        :math:`\Psi_c = (-K_{ii}^{-1}K_{ib};\ I)`. ``"eigen+static"``: the
        ``count`` eigenmodes and the static (attachment) modes of the ``loads``,
        :math:`K\psi = f` (with inertia relief when rigid modes are left).
    boundary : sequence of int
        Interface DOF (Craig-Bampton).
    loads : (n, k)
        Unit loads (eigen+static).

    Returns
    -------
    (V, omega)
        ``V`` (n, m): M-orthonormal, :math:`V^T K V = \mathrm{diag}\,\omega^2`
        (the basis rotated onto the Ritz eigenvectors of the set, ordered by
        frequency; it spans the same space). Dependent vectors (a rigid motion
        among the constraint modes, a load the eigenmodes already carry) are dropped.
    """
    K, M = sps.csr_matrix(K), sps.csr_matrix(M)
    n, r = K.shape[0], rigid.shape[1]
    if method == "eigen":
        if count + r > n:
            raise ModeError(f"{count} modes requested but the model has only {n - r} elastic DOF", item="count",
                            fix=f"ask for at most {n - r} modes")
        if count == 0:
            # no elastic mode asked for (eigen+static with static modes only): the eigensolver would take
            # the round-off eigenvalues of the rigid modes for elastic ones and shift onto them
            return np.zeros((n, 0)), np.zeros(0)
        lam, V = fem.generalized_eigen(K, M, count + r)
        V = _without_rigid(V[:, r:], M, rigid)
        return V / np.sqrt(np.einsum("ik,ik->k", V, M @ V)), np.sqrt(np.maximum(lam[r:], 0.0))
    if method == "craig-bampton":
        boundary = np.asarray(sorted(set(int(b) for b in boundary)), dtype=int)
        interior = np.setdiff1d(np.arange(n), boundary)
        if count > len(interior):
            raise ModeError(f"{count} fixed-interface modes requested but only {len(interior)} interior DOF",
                            item="count", fix="ask for fewer modes or refine the mesh")
        Kii, Mii = K[interior][:, interior], M[interior][:, interior]
        V = np.zeros((n, count + len(boundary)))
        if count:
            _, phi = fem.generalized_eigen(Kii, Mii, count)
            V[interior, :count] = phi
        if len(boundary):
            psi = constraint_modes(K, boundary, interior)
            V[np.concatenate([interior, boundary]), count:] = psi
    elif method == "eigen+static":
        V0, _ = ritz_vectors(K, M, rigid, "eigen", count)
        F = np.zeros((n, 0)) if loads is None else np.asarray(loads, dtype=float).reshape(n, -1)
        F = F[:, np.abs(F).max(axis=0) > 0] if F.size else F
        V = np.hstack([V0, _static_solve(K, M, rigid, F)]) if F.shape[1] else V0
    else:
        raise ModeError(f"unknown mode method {method!r}", item="method",
                        fix="use eigen, craig-bampton or eigen+static")
    W = _m_orthonormal_basis(_without_rigid(V, M, rigid), M)
    Kr = W.T @ (K @ W)
    lam, Q = np.linalg.eigh(0.5 * (Kr + Kr.T))
    return W @ Q, np.sqrt(np.maximum(lam, 0.0))
