"""Thin ``nn.Module`` wrappers of :mod:`geofmap_learn.functional`, with the same keywords.

:class:`DeepFmapNet` puts an extractor, the fmap layer and the properness of Attaiki &
Ovsjanikov together; it is what ``geofmap-learn train`` optimises.
"""

from __future__ import annotations

import torch
from torch import nn

from geofmap_learn import functional as Fm
from geofmap_learn._checks import check_choice, check_positive
from geofmap_learn.operators import Operators

__all__ = [
    "FunctionalMapLayer",
    "SoftProperFmap",
    "SupervisedLoss",
    "ProperLoss",
    "BijectivityLoss",
    "OrthogonalityLoss",
    "UnsupervisedLoss",
    "LaplacianCommutativityLoss",
    "DeepFmapNet",
    "PROPERNESS",
]

PROPERNESS = ("none", "adjoint", "feature")


class FunctionalMapLayer(nn.Module):
    """:func:`geofmap_learn.functional.fmap_solve` as a module (no parameters)."""

    def __init__(self, *, lap_weight: float = 0.0, resolvent_weight: float = 0.0, gamma: float = 0.5):
        super().__init__()
        self.lap_weight, self.resolvent_weight, self.gamma = lap_weight, resolvent_weight, gamma

    def forward(self, coeffs1, coeffs2, evals1=None, evals2=None):
        return Fm.fmap_solve(coeffs1, coeffs2, evals1, evals2, lap_weight=self.lap_weight,
                             resolvent_weight=self.resolvent_weight, gamma=self.gamma)


class SoftProperFmap(nn.Module):
    """:func:`geofmap_learn.functional.soft_proper_fmap` as a module."""

    def __init__(self, *, temperature: float = 0.07, similarity: str = "dot", chunk_size: int | None = None):
        super().__init__()
        if chunk_size is not None:  # the dense path would ignore a bad value
            check_positive(chunk_size, "chunk_size", integer=True)
        self.temperature, self.similarity, self.chunk_size = temperature, similarity, chunk_size

    def forward(self, emb1, emb2, evecs1, evecs2, mass2, valid1=None):
        return Fm.soft_proper_fmap(emb1, emb2, evecs1, evecs2, mass2, temperature=self.temperature,
                                   similarity=self.similarity, chunk_size=self.chunk_size, valid1=valid1)


class _Reduced(nn.Module):
    def __init__(self, *, reduction: str = "mean"):
        super().__init__()
        self.reduction = reduction


class SupervisedLoss(_Reduced):
    """:func:`geofmap_learn.functional.supervised_loss`."""

    def forward(self, fmap_12, fmap_12_gt):
        return Fm.supervised_loss(fmap_12, fmap_12_gt, reduction=self.reduction)


class ProperLoss(_Reduced):
    """:func:`geofmap_learn.functional.properness_loss`."""

    def forward(self, fmap_12, fmap_12_proper):
        return Fm.properness_loss(fmap_12, fmap_12_proper, reduction=self.reduction)


class BijectivityLoss(_Reduced):
    """:func:`geofmap_learn.functional.bijectivity_loss`."""

    def forward(self, fmap_12, fmap_21):
        return Fm.bijectivity_loss(fmap_12, fmap_21, reduction=self.reduction)


class OrthogonalityLoss(_Reduced):
    """:func:`geofmap_learn.functional.orthogonality_loss`."""

    def forward(self, fmap_12, fmap_21=None):
        return Fm.orthogonality_loss(fmap_12, fmap_21, reduction=self.reduction)


class UnsupervisedLoss(nn.Module):
    """:func:`geofmap_learn.functional.unsupervised_loss`."""

    def __init__(self, *, bijectivity_weight: float = 1.0, orthogonality_weight: float = 1.0,
                 reduction: str = "mean"):
        super().__init__()
        self.bijectivity_weight, self.orthogonality_weight = bijectivity_weight, orthogonality_weight
        self.reduction = reduction

    def forward(self, fmap_12, fmap_21):
        return Fm.unsupervised_loss(fmap_12, fmap_21, bijectivity_weight=self.bijectivity_weight,
                                    orthogonality_weight=self.orthogonality_weight, reduction=self.reduction)


class LaplacianCommutativityLoss(nn.Module):
    """:func:`geofmap_learn.functional.laplacian_commutativity_loss`."""

    def __init__(self, *, normalize: bool = True, reduction: str = "mean"):
        super().__init__()
        self.normalize, self.reduction = normalize, reduction

    def forward(self, fmap_12, evals1, evals2):
        return Fm.laplacian_commutativity_loss(fmap_12, evals1, evals2, normalize=self.normalize,
                                               reduction=self.reduction)


class DeepFmapNet(nn.Module):
    """A deep functional map network: extractor -> spectral coefficients -> fmap layer (+ properness).

    Parameters
    ----------
    extractor : nn.Module
        Called as ``extractor(x, ops)`` (:mod:`geofmap_learn.models`).
    k : int, default=30
        Size of the functional maps.
    lap_weight, resolvent_weight : float
        Regularisation of the fmap layer (default: resolvent 1e-3, as GeomFmaps/DiffusionNet).
    properness : {'none', 'adjoint', 'feature'}, default='none'
        How ``C_proper`` is computed (Attaiki & Ovsjanikov, sec. 4.1).
    temperature : float, default=0.07
    similarity : {'dot', 'euclidean'}, default='dot'
    normalize_features : bool, default=True
        For feature-based properness, the network's features are the extractor's outputs
        L2-normalised per vertex (:meth:`features`), so that ``<F2_i, F1_j>`` in the soft map
        is a cosine and ``tau = 0.07`` has a fixed meaning (the paper uses raw features).
        The fmap layer, the soft map and NN matching then all see the same unit features;
        without it, the fmap layer would weigh vertices by feature norms that no loss of
        the unsupervised feature-based setting constrains. Other models use raw features.
    chunk_size : int, optional
        Rows per chunk of the soft maps.
    """

    def __init__(self, extractor: nn.Module, *, k: int = 30, lap_weight: float = 0.0, resolvent_weight: float = 1e-3,
                 properness: str = "none", temperature: float = 0.07, similarity: str = "dot",
                 normalize_features: bool = True, chunk_size: int | None = None):
        super().__init__()
        self.extractor = extractor
        self.k = check_positive(k, "k", integer=True)
        self.properness = check_choice(properness, "properness", PROPERNESS)
        self.fmap_layer = FunctionalMapLayer(lap_weight=lap_weight, resolvent_weight=resolvent_weight)
        self.proper_layer = SoftProperFmap(temperature=temperature, similarity=similarity, chunk_size=chunk_size)
        if not isinstance(normalize_features, bool):
            raise TypeError(f"`normalize_features` must be a bool, got {normalize_features!r}")
        self.normalize_features = normalize_features

    @property
    def unit_features(self) -> bool:
        """Whether :meth:`features` returns L2-normalised rows (see ``normalize_features``)."""
        return self.properness == "feature" and self.normalize_features

    def features(self, x, ops: Operators):
        """Per-vertex learned features ``(n, c)`` (unit rows when :attr:`unit_features`)."""
        f = self.extractor(x, ops)
        return torch.nn.functional.normalize(f, dim=-1) if self.unit_features else f

    def _coefficients(self, feat, ops: Operators, name: str):
        if ops.k < self.k:
            raise ValueError(f"`{name}` holds {ops.k} eigenpairs, the fmap needs k={self.k}")
        return ops.project(feat, self.k), ops.evals[:self.k]

    def fmap_12(self, feat1, feat2, ops1: Operators, ops2: Operators):
        """``C12`` ``(k, k)`` from features (one direction of :meth:`fmaps`)."""
        (a1, e1), (a2, e2) = self._coefficients(feat1, ops1, "ops1"), self._coefficients(feat2, ops2, "ops2")
        return self.fmap_layer(a1, a2, e1, e2)

    def fmaps(self, feat1, feat2, ops1: Operators, ops2: Operators):
        """``(C12, C21)`` from features; each ``(k, k)``."""
        (a1, e1), (a2, e2) = self._coefficients(feat1, ops1, "ops1"), self._coefficients(feat2, ops2, "ops2")
        return self.fmap_layer(a1, a2, e1, e2), self.fmap_layer(a2, a1, e2, e1)

    def proper_fmaps(self, feat1, feat2, c12, c21, ops1: Operators, ops2: Operators):
        """``(C12_proper, C21_proper)`` for the configured properness (``None`` for ``'none'``)."""
        if self.properness == "none":
            return None, None
        phi1, phi2 = ops1.evecs[:, :self.k], ops2.evecs[:, :self.k]
        if self.properness == "adjoint":
            g1, g2 = Fm.adjoint_embeddings(c12, phi1, phi2)
            h2, h1 = Fm.adjoint_embeddings(c21, phi2, phi1)
            return (self.proper_layer(g1, g2, phi1, phi2, ops2.mass),
                    self.proper_layer(h2, h1, phi2, phi1, ops1.mass))
        layer = self.proper_layer  # feature-based: feat1, feat2 as :meth:`features` returns them
        return Fm.soft_proper_fmaps(feat1, feat2, phi1, phi2, ops1.mass, ops2.mass, temperature=layer.temperature,
                                    similarity=layer.similarity, chunk_size=layer.chunk_size)

    def forward(self, x1, x2, ops1: Operators, ops2: Operators) -> dict:
        """Features, fmaps and proper fmaps of a pair.

        Returns
        -------
        out : dict
            ``feat1 (n1, c)``, ``feat2 (n2, c)``, ``fmap_12``, ``fmap_21`` ``(k, k)``, and
            ``fmap_12_proper``, ``fmap_21_proper`` (``None`` without properness).
        """
        f1, f2 = self.features(x1, ops1), self.features(x2, ops2)
        c12, c21 = self.fmaps(f1, f2, ops1, ops2)
        p12, p21 = self.proper_fmaps(f1, f2, c12, c21, ops1, ops2)
        return {"feat1": f1, "feat2": f2, "fmap_12": c12, "fmap_21": c21,
                "fmap_12_proper": p12, "fmap_21_proper": p21}
