"""Diagnostics of any functional map (Attaiki & Ovsjanikov 2023, section 3.3 and the
supplementary's "Impact of the proposed modifications").

Each function returns a float; :func:`diagnose` gathers them in a
:class:`DiagnosticReport` that prints as a table and converts to a dict for JSON.

Symbols: ``n1, n2`` vertices, ``k1, k2`` basis sizes, ``p`` feature columns.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from geofmap._validation import check_array, check_features_pair, check_fmap, check_p2p, check_positive_int
from geofmap.conversion import features_to_p2p, fmap_to_p2p, p2p_to_fmap
from geofmap.spectral import SpectralBasis

__all__ = [
    "properness",
    "basis_alignment",
    "completeness",
    "bijectivity",
    "orthogonality",
    "laplacian_commutativity",
    "coverage",
    "fm_nn_agreement",
    "diagnose",
    "DiagnosticReport",
]


def _bases(basis1, basis2, fmap_12):
    for name, b in (("basis1", basis1), ("basis2", basis2)):
        if not isinstance(b, SpectralBasis):
            raise TypeError(f"`{name}` must be a geofmap.spectral.SpectralBasis, got {type(b).__name__}")
    c = check_fmap(fmap_12, basis2.k, basis1.k)
    k2, k1 = c.shape
    return c, basis1.truncate(k1), basis2.truncate(k2)


def properness(fmap_12, basis1: SpectralBasis, basis2: SpectralBasis) -> float:
    """``||C - C_proper||_F^2`` with ``C_proper = Phi2^+ Pi21 Phi1`` from the adjoint map.

    Zero exactly when ``fmap_12`` is the functional map of its own adjoint
    point-to-point map (it is *proper*, Ren et al. 2021).

    Parameters
    ----------
    fmap_12 : (k2, k1) float array
    basis1, basis2 : SpectralBasis

    Returns
    -------
    value : float
    """
    c, b1, b2 = _bases(basis1, basis2, fmap_12)
    proper = p2p_to_fmap(fmap_to_p2p(c, b1, b2), b1, b2)
    return float(np.sum((c - proper) ** 2))


def basis_alignment(fmap_12, basis1: SpectralBasis, basis2: SpectralBasis, *, squared: bool = False) -> float:
    """One-way Chamfer distance from ``Phi2 C12`` to ``Phi1``: ``||Phi2 C12 - Pi21 Phi1||_F``.

    ``Pi21`` is the adjoint map (each row of ``Phi2 C12`` to its nearest row of ``Phi1``),
    so this is the supplementary's measure of basis alignment (0 for a basis-aligning map,
    Definition 3.2).

    Parameters
    ----------
    fmap_12 : (k2, k1) float array
    basis1, basis2 : SpectralBasis
    squared : bool, default=False
        Return the squared norm.

    Returns
    -------
    value : float
    """
    c, b1, b2 = _bases(basis1, basis2, fmap_12)
    emb2 = b2.evecs @ c
    p2p = fmap_to_p2p(c, b1, b2)
    value = float(np.sum((emb2 - b1.evecs[p2p]) ** 2))
    return value if squared else float(np.sqrt(value))


def completeness(features, basis: SpectralBasis) -> float:
    """``1 - ||F - Phi Phi^+ F||_M^2 / ||F||_M^2``: the share of the features in the basis.

    The norm is the mass-weighted Frobenius norm, for which ``Phi Phi^+`` is an orthogonal
    projector, so the value lies in ``[0, 1]`` (1: complete, Definition 3.1).

    Parameters
    ----------
    features : (n, p) float array
    basis : SpectralBasis

    Returns
    -------
    value : float
    """
    if not isinstance(basis, SpectralBasis):
        raise TypeError(f"`basis` must be a geofmap.spectral.SpectralBasis, got {type(basis).__name__}")
    return _completeness(features, basis, "features")


def _completeness(features, basis, name):
    f = check_array(features, name, ndim=(1, 2))
    if f.shape[0] != basis.n_vertices:
        raise ValueError(f"`{name}` must have {basis.n_vertices} rows (one per vertex), got shape {f.shape}")
    f = f.reshape(f.shape[0], -1)
    m_f = basis.mass @ f
    total = float(np.sum(f * m_f))
    if total == 0:
        raise ValueError(f"`{name}` is identically zero: completeness is undefined")
    coeffs = basis.evecs.T @ m_f
    inside = float(np.sum(coeffs**2))  # ||Phi Phi^+ F||_M^2
    return float(np.clip(inside / total, 0.0, 1.0))


def bijectivity(fmap_12, fmap_21) -> float:
    """``||C21 C12 - I||_F^2``: how far the round trip 1 -> 2 -> 1 is from the identity.

    Parameters
    ----------
    fmap_12 : (k2, k1) float array
    fmap_21 : (k1, k2) float array

    Returns
    -------
    value : float
    """
    c12 = check_fmap(fmap_12, None, None, name="fmap_12")
    c21 = check_fmap(fmap_21, None, None, name="fmap_21")
    if c21.shape != c12.shape[::-1]:
        raise ValueError(f"`fmap_21` must have shape {c12.shape[::-1]} (the transpose of fmap_12's), got {c21.shape}")
    return float(np.sum((c21 @ c12 - np.eye(c12.shape[1])) ** 2))


def orthogonality(fmap_12) -> float:
    """``||C^T C - I||_F^2`` (zero for the map of an area-preserving bijection in the complete
    basis; in a truncated one, near zero for a near-isometry whose eigenspaces the truncation
    keeps whole, and not in general).

    Parameters
    ----------
    fmap_12 : (k2, k1) float array

    Returns
    -------
    value : float
    """
    c = check_fmap(fmap_12, None, None)
    return float(np.sum((c.T @ c - np.eye(c.shape[1])) ** 2))


def laplacian_commutativity(fmap_12, basis1: SpectralBasis, basis2: SpectralBasis, *, relative: bool = True) -> float:
    """Commutativity residual with the Laplacians, ``||C L1 - L2 C||_F^2``.

    Parameters
    ----------
    fmap_12 : (k2, k1) float array
    basis1, basis2 : SpectralBasis
    relative : bool, default=True
        Divide by ``||C||_F^2 * max(lambda)^2`` (a scale-free number; isometries give 0).

    Returns
    -------
    value : float
    """
    c, b1, b2 = _bases(basis1, basis2, fmap_12)
    res = c * b1.evals[None, :] - b2.evals[:, None] * c
    value = float(np.sum(res**2))
    if relative:
        scale = float(np.sum(c**2)) * max(b1.evals.max(), b2.evals.max()) ** 2
        value = value / scale if scale > 0 else 0.0
    return value


def coverage(p2p_21, n1: int) -> float:
    """Fraction of the vertices of shape 1 hit by ``p2p_21`` (1 for a surjective map).

    Parameters
    ----------
    p2p_21 : (n2,) int array
    n1 : int

    Returns
    -------
    value : float
    """
    n1 = check_positive_int(n1, "n1")
    p = check_p2p(p2p_21, n1, name="p2p_21")
    return float(np.unique(p).size / n1)


def fm_nn_agreement(fmap_12, basis1: SpectralBasis, basis2: SpectralBasis, features1, features2) -> float:
    """Fraction of the vertices of shape 2 where the adjoint map of ``fmap_12`` and the
    nearest-neighbour map in feature space pick the same vertex of shape 1.

    Theorem 3.1 of Attaiki & Ovsjanikov (2023): for complete features and a
    basis-aligning map the two coincide (agreement 1).

    Parameters
    ----------
    fmap_12 : (k2, k1) float array
    basis1, basis2 : SpectralBasis
    features1 : (n1, p) float array
    features2 : (n2, p) float array

    Returns
    -------
    value : float
    """
    c, b1, b2 = _bases(basis1, basis2, fmap_12)
    f1, f2 = check_features_pair(features1, features2, b1.n_vertices, b2.n_vertices)
    return float(np.mean(fmap_to_p2p(c, b1, b2) == features_to_p2p(f1, f2)))


@dataclass(frozen=True)
class DiagnosticReport:
    """All diagnostics of one functional map. ``None`` where an input was not given."""

    k1: int
    k2: int
    properness: float
    basis_alignment: float
    orthogonality: float
    laplacian_commutativity: float
    coverage: float
    bijectivity: float | None = None
    completeness1: float | None = None
    completeness2: float | None = None
    fm_nn_agreement: float | None = None

    def to_dict(self) -> dict:
        """A JSON-ready dict."""
        return asdict(self)

    def __str__(self) -> str:
        rows = [
            ("fmap size (k2 x k1)", f"{self.k2} x {self.k1}", ""),
            ("properness ||C - C_proper||^2", self.properness, "lower is better, 0 = proper"),
            ("basis alignment ||Phi2 C - Pi Phi1||", self.basis_alignment, "lower is better"),
            ("orthogonality ||C^T C - I||^2", self.orthogonality, "near 0 for near-isometries"),
            ("Laplacian commutativity (relative)", self.laplacian_commutativity, "0 for isometries"),
            ("coverage of shape 1 by p2p_21", self.coverage, "1 = surjective"),
            ("bijectivity ||C21 C12 - I||^2", self.bijectivity, "needs fmap_21"),
            ("completeness of features1", self.completeness1, "1 = in the basis"),
            ("completeness of features2", self.completeness2, "1 = in the basis"),
            ("FM / NN agreement", self.fm_nn_agreement, "1 = Theorem 3.1 holds"),
        ]
        width = max(len(r[0]) for r in rows)
        lines = [f"{'diagnostic':<{width}}  {'value':>12}  note", "-" * (width + 40)]
        for name, value, note in rows:
            if value is None:
                text = "not run"
            elif isinstance(value, str):
                text = value
            else:
                text = f"{value:.6g}"
            lines.append(f"{name:<{width}}  {text:>12}  {note}")
        return "\n".join(lines)


def diagnose(fmap_12, basis1: SpectralBasis, basis2: SpectralBasis, *, features1=None, features2=None,
             fmap_21=None) -> DiagnosticReport:
    """Every diagnostic of ``fmap_12`` in one report.

    Parameters
    ----------
    fmap_12 : (k2, k1) float array
    basis1, basis2 : SpectralBasis
    features1 : (n1, p) float array, optional
    features2 : (n2, p) float array, optional
        Both or neither: adds completeness and FM/NN agreement. Every diagnostic, completeness
        included, is computed in the bases cut to the map's size (the first ``k1`` and ``k2``
        eigenfunctions), not in the full bases passed in.
    fmap_21 : (k1, k2) float array, optional
        Adds bijectivity.

    Returns
    -------
    report : DiagnosticReport
    """
    c, b1, b2 = _bases(basis1, basis2, fmap_12)
    if (features1 is None) != (features2 is None):
        raise ValueError("`features1` and `features2` must be given together (or neither)")
    p2p = fmap_to_p2p(c, b1, b2)
    proper = p2p_to_fmap(p2p, b1, b2)
    emb2 = b2.evecs @ c
    report = dict(
        k1=b1.k, k2=b2.k,
        properness=float(np.sum((c - proper) ** 2)),
        basis_alignment=float(np.sqrt(np.sum((emb2 - b1.evecs[p2p]) ** 2))),
        orthogonality=orthogonality(c),
        laplacian_commutativity=laplacian_commutativity(c, b1, b2),
        coverage=coverage(p2p, b1.n_vertices),
    )
    if fmap_21 is not None:
        report["bijectivity"] = bijectivity(c, fmap_21)
    if features1 is not None:
        f1, f2 = check_features_pair(features1, features2, b1.n_vertices, b2.n_vertices)
        report["completeness1"] = _completeness(f1, b1, "features1")
        report["completeness2"] = _completeness(f2, b2, "features2")
        report["fm_nn_agreement"] = float(np.mean(p2p == features_to_p2p(f1, f2)))
    return DiagnosticReport(**report)
