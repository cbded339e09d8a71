"""The Cramér–Rao bound of the station parameters: the inverse Fisher information of the same whitened
problem at the solution, with the trajectory's control poses eliminated (Schur complement).

The gauge is fixed by the parametrisation (the reference station is the room frame), so the Fisher
matrix of the remaining parameters is regular when the recording determines them; a parameter the data
does not determine shows as an infinite (or huge) variance, which ``undetermined`` names.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla


def station_covariance(jacobian, station_size: int) -> np.ndarray:
    """Covariance (station_size, station_size) of the first ``station_size`` parameters from the
    whitened residuals' Jacobian (M, P), the others (the trajectory) eliminated."""
    J = sp.csc_matrix(jacobian)
    F = (J.T @ J).tocsc()
    A = F[:station_size, :station_size].toarray()
    B = F[:station_size, station_size:].toarray()
    C = F[station_size:, station_size:]
    try:
        lu = spla.splu(C.tocsc())
        schur = A - B @ lu.solve(B.T)
    except RuntimeError:  # the trajectory itself is not determined somewhere (a gap in the data)
        return np.full((station_size, station_size), np.inf)
    schur = 0.5 * (schur + schur.T)
    w, v = np.linalg.eigh(schur)
    if w[-1] <= 0 or w[0] <= 1e-14 * w[-1]:
        cov = np.full((station_size, station_size), np.inf)
        return cov
    return (v / w) @ v.T


def undetermined(cov: np.ndarray, names: list[str], limits: np.ndarray) -> list[str]:
    """Names of the parameters whose 1-sigma exceeds ``limits`` (or is not finite)."""
    sd = np.sqrt(np.abs(np.diag(cov)))
    return [n for n, s, lim in zip(names, sd, limits) if not (np.isfinite(s) and s <= lim)]
