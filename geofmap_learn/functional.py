"""Differentiable functional-map operations and losses (layer 3 of geofmap_learn).

The torch counterparts of :mod:`geofmap.fmap` and :mod:`geofmap.conversion`, with the same
conventions (``fmap_12`` has shape ``(k2, k1)`` and carries coefficients on shape 1 to
shape 2; a soft map ``pi_21`` has shape ``(n2, n1)``, each row a distribution over the
vertices of shape 1) and the same names where the operation is the same. Tested equal to
the NumPy core on the same input.

Every function but :func:`soft_proper_fmaps`, :func:`p2p_to_fmap` and :func:`gt_fmap`
(one pair) accepts an optional leading batch dimension (``(B, k2, k1)`` fmaps,
``(B, n, k)`` bases, ``(B, n)`` masses); losses are squared Frobenius norms reduced over the batch by
``reduction='mean'`` (default), ``'sum'`` or ``'none'`` (one value per item).

The properness of Attaiki & Ovsjanikov (CVPR 2023, eq. 6): a soft map
``Pi21 = softmax_rows(<G2_i, G1_j> / tau)`` with ``(G1, G2) = (Phi1, Phi2 C12)`` (the
"adjoint" variant, :func:`adjoint_embeddings`) or ``(F1, F2)`` (the "feature-based"
variant), then ``C12_proper = Phi2^+ Pi21 Phi1`` (:func:`soft_proper_fmap`). The soft map
is never formed: :func:`soft_transfer` applies it chunk by chunk in the forward pass and
recomputes each chunk in the backward pass, so memory is ``O(chunk * n1)`` (a 50k-vertex
pair fits in well under 2 GB, see ``benchmarks/bench_learn.py``).
"""

from __future__ import annotations

import math

import torch

from geofmap_learn._checks import (
    check_batch,
    check_choice,
    check_mass,
    check_nonneg,
    check_positive,
    check_same_rows,
    check_tensor,
)

__all__ = [
    "spectral_project",
    "laplacian_mask",
    "resolvent_mask",
    "fmap_solve",
    "adjoint_embeddings",
    "soft_p2p",
    "soft_transfer",
    "soft_proper_fmap",
    "soft_proper_fmaps",
    "p2p_to_fmap",
    "gt_fmap",
    "supervised_loss",
    "properness_loss",
    "bijectivity_loss",
    "orthogonality_loss",
    "unsupervised_loss",
    "laplacian_commutativity_loss",
]

SIMILARITIES = ("dot", "euclidean")
#: Entries of one chunk of the soft map (4M floats: 16 MB in float32).
_CHUNK_ENTRIES = 4_000_000
#: Largest ``n1 * n2`` for which soft maps are formed densely (autograd keeps a few
#: ``n2 x n1`` matrices: about 0.7 GB in float32 at this size; measured in
#: ``benchmarks/bench_learn.py``). Above it, the chunked path with recomputation.
DENSE_MAX_ENTRIES = 36_000_000


def spectral_project(values, evecs, mass):
    """Spectral coefficients ``Phi^+ f = Phi^T M f``.

    Parameters
    ----------
    values : (..., n, c) float tensor
    evecs : (..., n, k) float tensor
    mass : (..., n) float tensor
        Diagonal of the lumped mass matrix (zero on padded vertices).

    Returns
    -------
    coeffs : (..., k, c) float tensor
    """
    check_tensor(values, "values", ndim=(2, 3))
    check_tensor(evecs, "evecs", ndim=(2, 3))
    check_tensor(mass, "mass", ndim=(1, 2))
    check_same_rows(values, evecs, "values", "evecs")
    if mass.shape[-1] != evecs.shape[-2]:
        raise ValueError(f"`mass` must have {evecs.shape[-2]} entries (one per row of `evecs`), got {tuple(mass.shape)}")
    return evecs.transpose(-1, -2) @ (mass.unsqueeze(-1) * values)


def laplacian_mask(evals1, evals2):
    """``mask[i, j] = (evals1[j] - evals2[i])^2``: the penalty of ``||C L1 - L2 C||^2``, ``(..., k2, k1)``."""
    check_tensor(evals1, "evals1", ndim=(1, 2))
    check_tensor(evals2, "evals2", ndim=(1, 2))
    return (evals1.unsqueeze(-2) - evals2.unsqueeze(-1)) ** 2


def resolvent_mask(evals1, evals2, *, gamma: float = 0.5):
    """Resolvent commutativity mask (Ren et al. 2019), as :func:`geofmap.fmap.resolvent_mask`.

    Eigenvalues are scaled by the largest of both shapes (per batch item). ``(..., k2, k1)``.
    """
    check_tensor(evals1, "evals1", ndim=(1, 2))
    check_tensor(evals2, "evals2", ndim=(1, 2))
    gamma = check_positive(gamma, "gamma")
    e1, e2 = evals1.clamp(min=0), evals2.clamp(min=0)
    scale = torch.maximum(e1.amax(-1, keepdim=True), e2.amax(-1, keepdim=True)).clamp(min=torch.finfo(e1.dtype).tiny)
    e1, e2 = (e1 / scale) ** gamma, (e2 / scale) ** gamma
    re1, im1 = e1 / (e1**2 + 1), 1 / (e1**2 + 1)
    re2, im2 = e2 / (e2**2 + 1), 1 / (e2**2 + 1)
    return (re2.unsqueeze(-1) - re1.unsqueeze(-2)) ** 2 + (im2.unsqueeze(-1) - im1.unsqueeze(-2)) ** 2


def fmap_solve(coeffs1, coeffs2, evals1=None, evals2=None, *, lap_weight: float = 0.0,
               resolvent_weight: float = 0.0, gamma: float = 0.5):
    """The differentiable fmap layer: ``argmin_C ||C A1 - A2||^2 + w_l ||C L1 - L2 C||^2 + w_r ||R o C||^2``.

    The energy of :func:`geofmap.fmap.fit` with ``normalize_weights=False`` (descriptor,
    Laplacian and resolvent terms). It is row-separable: row ``i`` of ``C`` solves
    ``(A1 A1^T + diag(w_l m_i + w_r r_i)) c_i = A1 a2_i``, a batched ``k1 x k1`` solve.

    Parameters
    ----------
    coeffs1 : (..., k1, p) float tensor
        ``A1 = Phi1^+ F1``.
    coeffs2 : (..., k2, p) float tensor
        ``A2 = Phi2^+ F2``.
    evals1 : (..., k1) float tensor, optional
    evals2 : (..., k2) float tensor, optional
        Needed when a weight is positive.
    lap_weight, resolvent_weight : float, default=0.0
    gamma : float, default=0.5
        Resolvent exponent.

    Returns
    -------
    fmap_12 : (..., k2, k1) float tensor
    """
    A1 = check_tensor(coeffs1, "coeffs1", ndim=(2, 3))
    A2 = check_tensor(coeffs2, "coeffs2", ndim=(2, 3))
    if A1.shape[-1] != A2.shape[-1]:
        raise ValueError(f"`coeffs1` and `coeffs2` must have the same number of descriptors (last axis), "
                         f"got shapes {tuple(A1.shape)} and {tuple(A2.shape)}")
    check_batch(("coeffs1", A1), ("coeffs2", A2))
    w_l = check_nonneg(lap_weight, "lap_weight")
    w_r = check_nonneg(resolvent_weight, "resolvent_weight")
    gram = A1 @ A1.transpose(-1, -2)  # (..., k1, k1)
    rhs = A2 @ A1.transpose(-1, -2)  # (..., k2, k1)
    if w_l == 0 and w_r == 0:
        return torch.linalg.solve(gram, rhs.transpose(-1, -2)).transpose(-1, -2)
    if evals1 is None or evals2 is None:
        raise ValueError("`evals1` and `evals2` are required when `lap_weight` or `resolvent_weight` is > 0")
    k1, k2 = A1.shape[-2], A2.shape[-2]
    if evals1.shape[-1] != k1 or evals2.shape[-1] != k2:
        raise ValueError(f"`evals1` and `evals2` must have {k1} and {k2} entries (the rows of `coeffs1` and "
                         f"`coeffs2`), got {tuple(evals1.shape)} and {tuple(evals2.shape)}")
    mask = 0
    if w_l:
        mask = mask + w_l * laplacian_mask(evals1, evals2)
    if w_r:
        mask = mask + w_r * resolvent_mask(evals1, evals2, gamma=gamma)
    system = gram.unsqueeze(-3) + torch.diag_embed(mask)  # (..., k2, k1, k1)
    return torch.linalg.solve(system, rhs.unsqueeze(-1)).squeeze(-1)


def adjoint_embeddings(fmap_12, evecs1, evecs2):
    """Embeddings whose nearest neighbours give the adjoint map: ``(Phi1, Phi2 C12)``.

    Parameters
    ----------
    fmap_12 : (..., k2, k1) float tensor
    evecs1 : (..., n1, >=k1) float tensor
    evecs2 : (..., n2, >=k2) float tensor

    Returns
    -------
    emb1 : (..., n1, k1) float tensor
    emb2 : (..., n2, k1) float tensor
    """
    C = check_tensor(fmap_12, "fmap_12", ndim=(2, 3))
    k2, k1 = C.shape[-2:]
    for name, ev, k in (("evecs1", evecs1, k1), ("evecs2", evecs2, k2)):
        check_tensor(ev, name, ndim=(2, 3))
        if ev.shape[-1] < k:
            raise ValueError(f"`{name}` must have at least {k} columns for `fmap_12` of shape {tuple(C.shape)}, "
                             f"got {tuple(ev.shape)}")
    return evecs1[..., :k1], evecs2[..., :k2] @ C


def _scores(g2, g1, temperature, similarity, half_sq1, valid1):
    s = g2 @ g1.T
    if similarity == "euclidean":
        s = s - half_sq1
    s = s / temperature
    if valid1 is not None:
        s = s.masked_fill(~valid1, float("-inf"))
    return s


def _check_soft(emb1, emb2, temperature, similarity, valid1):
    check_tensor(emb1, "emb1", ndim=(2, 3))
    check_tensor(emb2, "emb2", ndim=(2, 3))
    if emb1.shape[-1] != emb2.shape[-1]:
        raise ValueError(f"`emb1` and `emb2` must have the same number of columns, got shapes "
                         f"{tuple(emb1.shape)} and {tuple(emb2.shape)}")
    if emb1.ndim != emb2.ndim:
        raise ValueError(f"`emb1` and `emb2` must both be 2-D or both 3-D (batched), got {emb1.ndim}-D and {emb2.ndim}-D")
    check_batch(("emb1", emb1), ("emb2", emb2))
    check_positive(temperature, "temperature")
    check_choice(similarity, "similarity", SIMILARITIES)
    if valid1 is not None:
        if not isinstance(valid1, torch.Tensor) or valid1.dtype != torch.bool or valid1.shape != emb1.shape[:-1]:
            raise ValueError(f"`valid1` must be a bool tensor of shape {tuple(emb1.shape[:-1])}")
        if not valid1.any(-1).all():
            raise ValueError("`valid1` must keep at least one vertex of shape 1 (per batch item)")


def soft_p2p(emb1, emb2, *, temperature: float = 0.07, similarity: str = "dot", valid1=None):
    """Dense soft point-to-point map ``Pi21`` (eq. 6), as :func:`geofmap.conversion.soft_p2p`.

    ``Pi21[i, j] = exp(s(g2_i, g1_j) / tau) / sum_l exp(s(g2_i, g1_l) / tau)`` with
    ``s = <g2, g1>`` (``'dot'``, the paper) or ``s = -|g2 - g1|^2 / 2`` (``'euclidean'``).
    Memory is ``n2 x n1``: to apply it use :func:`soft_transfer`.

    Parameters
    ----------
    emb1 : (..., n1, p) float tensor
    emb2 : (..., n2, p) float tensor
    temperature : float, default=0.07
    similarity : {'dot', 'euclidean'}, default='dot'
    valid1 : (..., n1) bool tensor, optional
        ``False`` on padded vertices of shape 1 (never matched).

    Returns
    -------
    pi_21 : (..., n2, n1) float tensor
    """
    _check_soft(emb1, emb2, temperature, similarity, valid1)
    s = (emb2 / temperature) @ emb1.transpose(-1, -2)
    if similarity == "euclidean":
        s = s - (0.5 / temperature) * (emb1 * emb1).sum(-1).unsqueeze(-2)
    if valid1 is not None:
        s = s.masked_fill(~valid1.unsqueeze(-2), float("-inf"))
    return torch.softmax(s, dim=-1)


class _SoftTransfer(torch.autograd.Function):
    """``Pi21 @ V`` chunk by chunk; the backward pass recomputes each chunk of ``Pi21``."""

    @staticmethod
    def forward(ctx, g1, g2, values, temperature, similarity, chunk, valid1):
        half_sq1 = 0.5 * (g1 * g1).sum(-1) if similarity == "euclidean" else None
        n2 = g2.shape[0]
        out = values.new_empty((n2, values.shape[1]))
        lse = g2.new_empty(n2)
        for a in range(0, n2, chunk):
            s = _scores(g2[a:a + chunk], g1, temperature, similarity, half_sq1, valid1)
            m = s.amax(-1, keepdim=True)
            p = torch.exp(s - m)
            z = p.sum(-1, keepdim=True)
            out[a:a + chunk] = (p @ values) / z
            lse[a:a + chunk] = (m + torch.log(z)).squeeze(-1)
        ctx.save_for_backward(g1, g2, values, out, lse)
        ctx.temperature, ctx.similarity, ctx.chunk, ctx.valid1 = temperature, similarity, chunk, valid1
        return out

    @staticmethod
    def backward(ctx, grad_out):
        g1, g2, values, out, lse = ctx.saved_tensors
        tau, similarity, chunk, valid1 = ctx.temperature, ctx.similarity, ctx.chunk, ctx.valid1
        need_g1, need_g2, need_v = ctx.needs_input_grad[:3]
        half_sq1 = 0.5 * (g1 * g1).sum(-1) if similarity == "euclidean" else None
        d_g1 = torch.zeros_like(g1) if need_g1 else None
        d_g2 = torch.zeros_like(g2) if need_g2 else None
        d_v = torch.zeros_like(values) if need_v else None
        for a in range(0, g2.shape[0], chunk):
            go = grad_out[a:a + chunk]
            p = torch.exp(_scores(g2[a:a + chunk], g1, tau, similarity, half_sq1, valid1) - lse[a:a + chunk, None])
            if need_v:
                d_v += p.T @ go
            if need_g1 or need_g2:
                # d softmax: dS = P o (dP - <dOut, Out>_row), dP = dOut V^T
                ds = p * (go @ values.T - (go * out[a:a + chunk]).sum(-1, keepdim=True))
                ds = ds / tau
                if need_g2:
                    d_g2[a:a + chunk] = ds @ g1
                if need_g1:
                    d_g1 += ds.T @ g2[a:a + chunk]
                    if similarity == "euclidean":
                        d_g1 -= ds.sum(0)[:, None] * g1
        return d_g1, d_g2, d_v, None, None, None, None


def soft_transfer(values1, emb1, emb2, *, temperature: float = 0.07, similarity: str = "dot",
                  chunk_size: int | None = None, valid1=None, dense: bool | None = None):
    """Apply the soft map of :func:`soft_p2p` without forming it: ``Pi21 @ values1``.

    Differentiable in all three tensors. Small pairs (``n1 * n2 <= DENSE_MAX_ENTRIES``) form
    ``Pi21`` densely (fastest); larger ones go chunk by chunk with memory
    ``O(chunk_size * n1)`` in the forward and the backward pass (each chunk of ``Pi21`` is
    recomputed in the backward pass: one extra product).

    Parameters
    ----------
    values1 : (..., n1, q) float tensor
    emb1 : (..., n1, p) float tensor
    emb2 : (..., n2, p) float tensor
    temperature : float, default=0.07
    similarity : {'dot', 'euclidean'}, default='dot'
    chunk_size : int, optional
        Rows of ``Pi21`` per chunk (default: about 4M entries a chunk).
    valid1 : (..., n1) bool tensor, optional
    dense : bool, optional
        Force the dense (``True``) or chunked (``False``) path; default by size.

    Returns
    -------
    values2 : (..., n2, q) float tensor
    """
    _check_soft(emb1, emb2, temperature, similarity, valid1)
    check_tensor(values1, "values1", ndim=emb1.ndim)
    check_same_rows(values1, emb1, "values1", "emb1")
    check_batch(("values1", values1), ("emb1", emb1), ("emb2", emb2))
    if chunk_size is not None:  # checked on both paths: the dense one would ignore a bad value
        chunk_size = check_positive(chunk_size, "chunk_size", integer=True)
    if dense is None:
        dense = emb1.shape[-2] * emb2.shape[-2] <= DENSE_MAX_ENTRIES
    if dense:
        return soft_p2p(emb1, emb2, temperature=temperature, similarity=similarity, valid1=valid1) @ values1
    if chunk_size is None:
        chunk_size = max(1, _CHUNK_ENTRIES // max(1, emb1.shape[-2]))
    if emb1.ndim == 3:
        if not (emb1.shape[0] == emb2.shape[0] == values1.shape[0]):
            raise ValueError("`values1`, `emb1` and `emb2` must have the same batch size")
        return torch.stack([
            _SoftTransfer.apply(emb1[b], emb2[b], values1[b], float(temperature), similarity, chunk_size,
                                None if valid1 is None else valid1[b])
            for b in range(emb1.shape[0])
        ])
    return _SoftTransfer.apply(emb1, emb2, values1, float(temperature), similarity, chunk_size, valid1)


def soft_proper_fmap(emb1, emb2, evecs1, evecs2, mass2, *, temperature: float = 0.07, similarity: str = "dot",
                     chunk_size: int | None = None, valid1=None, dense: bool | None = None):
    """The differentiable proper fmap ``C12_proper = Phi2^+ Pi21 Phi1`` (Attaiki & Ovsjanikov, sec. 4.1).

    As :func:`geofmap.conversion.soft_proper_fmap`; the sizes ``k1, k2`` are the columns of
    ``evecs1`` and ``evecs2``.

    Parameters
    ----------
    emb1, emb2 : (..., n1, p), (..., n2, p) float tensors
        ``adjoint_embeddings(C12, Phi1, Phi2)`` or the features ``(F1, F2)``.
    evecs1 : (..., n1, k1) float tensor
    evecs2 : (..., n2, k2) float tensor
    mass2 : (..., n2) float tensor
    temperature : float, default=0.07
    similarity : {'dot', 'euclidean'}, default='dot'
    chunk_size : int, optional
    valid1 : (..., n1) bool tensor, optional
    dense : bool, optional
        See :func:`soft_transfer`.

    Returns
    -------
    fmap_12_proper : (..., k2, k1) float tensor
    """
    check_tensor(evecs1, "evecs1", ndim=(2, 3))
    check_tensor(evecs2, "evecs2", ndim=(2, 3))
    check_same_rows(evecs1, emb1, "evecs1", "emb1")
    check_same_rows(evecs2, emb2, "evecs2", "emb2")
    check_mass(mass2, "mass2", evecs2.shape[-2])
    pulled = soft_transfer(evecs1, emb1, emb2, temperature=temperature, similarity=similarity,
                           chunk_size=chunk_size, valid1=valid1, dense=dense)
    return spectral_project(pulled, evecs2, mass2)


#: Largest score range the shared-exponential path accepts per dtype: every entry of
#: ``exp(S - B)`` stays a normal number (float32: exp(-80) ~ 2e-35 > 1.2e-38).
_SHARED_EXP_RANGE = {torch.float32: 80.0, torch.float64: 700.0}

#: Entries of one block of rows of ``E`` (and ``dS``) in :class:`_SharedSoftPull` (8 MiB in float32).
_SHARED_BLOCK_ENTRIES = 2_000_000


class _SharedSoftPull(torch.autograd.Function):
    """Both soft pull-backs of a pair from one exponential: ``(Pi21 @ Phi1, Pi12 @ Phi2)``.

    ``S = F2 F1^T / tau``, ``E = exp(S - B)`` with ``B >= max S`` a bound from the row norms;
    ``Pi21 = E / rowsum(E)`` and ``Pi12 = E^T / colsum(E)``. Two softmaxes would take two
    exponentials, two normalisations and two softmax backward passes over ``n2 x n1``
    entries; here ``E`` is formed by blocks of rows, used at once for both directions and
    dropped (recomputed block by block in the backward pass), so memory is
    ``O(block * n1)`` whatever the size, and no ``n2 x n1`` matrix is ever allocated (on
    CPU a fresh large matrix costs a page fault per 4 KiB, about as much as the product that
    fills it; a block is reused from the heap and stays in cache). The backward pass of a
    block is one product of inner size ``2 k + 2`` and one elementwise multiply:
    ``dS = E o [(dA21 / r) Phi1^T + Phi2 (dA12 / c)^T - (a / r) 1^T - 1 (b / c)^T]`` with
    ``a_i = <dA21_i, A21_i>`` and ``b_j = <dA12_j, A12_j>``.
    """

    @staticmethod
    def _blocks(n2, rows):
        return [(lo, min(n2, lo + rows)) for lo in range(0, n2, rows)]

    @staticmethod
    def _exp_block(feat1, feat2, lo, hi, temperature, neg_shift):
        # E[lo:hi] = exp(F2[lo:hi] F1^T / tau - B), the shift folded into the product
        return torch.addmm(neg_shift, feat2[lo:hi], feat1.T, alpha=1.0 / temperature).exp_()

    @staticmethod
    def forward(ctx, feat1, feat2, evecs1, evecs2, temperature, shift, rows):
        n1, n2, k1, k2 = feat1.shape[0], feat2.shape[0], evecs1.shape[1], evecs2.shape[1]
        neg_shift = torch.tensor(-shift, dtype=feat1.dtype, device=feat1.device)
        # a column of ones gives each row sum (and column sum) from the product itself
        ext1 = torch.cat([evecs1, evecs1.new_ones(n1, 1)], 1)
        ext2 = torch.cat([evecs2, evecs2.new_ones(n2, 1)], 1)
        p21 = feat1.new_empty(n2, k1 + 1)
        p12 = feat1.new_zeros(n1, k2 + 1)
        for lo, hi in _SharedSoftPull._blocks(n2, rows):
            e = _SharedSoftPull._exp_block(feat1, feat2, lo, hi, temperature, neg_shift)
            torch.mm(e, ext1, out=p21[lo:hi])
            p12.addmm_(e.T, ext2[lo:hi])
        rs, cs = p21[:, k1].contiguous(), p12[:, k2].contiguous()
        a21, a12 = p21[:, :k1] / rs[:, None], p12[:, :k2] / cs[:, None]
        ctx.save_for_backward(feat1, feat2, evecs1, evecs2, rs, cs, a21, a12, neg_shift)
        ctx.temperature, ctx.rows = temperature, rows
        return a21, a12

    @staticmethod
    def backward(ctx, g21, g12):
        feat1, feat2, evecs1, evecs2, rs, cs, a21, a12, neg_shift = ctx.saved_tensors
        tau = ctx.temperature
        need_f1, need_f2, need_p1, need_p2 = ctx.needs_input_grad[:4]
        g21 = torch.zeros_like(a21) if g21 is None else g21
        g12 = torch.zeros_like(a12) if g12 is None else g12
        u21, u12 = g21 / rs[:, None], g12 / cs[:, None]
        a = (g21 * a21).sum(1, keepdim=True) / rs[:, None]
        b = (g12 * a12).sum(1, keepdim=True) / cs[:, None]
        need_f = need_f1 or need_f2
        if need_f:  # dS = E o (left right^T), rank 2 k + 2
            left = torch.cat([u21, evecs2, -a, torch.ones_like(a)], 1)
            right = torch.cat([evecs1, u12, torch.ones_like(b), -b], 1)
        d_f2 = torch.empty_like(feat2) if need_f2 else None
        d_f1 = torch.zeros_like(feat1) if need_f1 else None
        d_p1 = torch.zeros_like(evecs1) if need_p1 else None
        d_p2 = torch.empty_like(evecs2) if need_p2 else None
        for lo, hi in _SharedSoftPull._blocks(feat2.shape[0], ctx.rows):
            e = _SharedSoftPull._exp_block(feat1, feat2, lo, hi, tau, neg_shift)
            if need_p1:
                d_p1.addmm_(e.T, u21[lo:hi])  # Pi21^T dA21
            if need_p2:
                torch.mm(e, u12, out=d_p2[lo:hi])  # Pi12^T dA12
            if need_f:
                ds = torch.mm(left[lo:hi], right.T).mul_(e)
                if need_f2:
                    torch.mm(ds, feat1, out=d_f2[lo:hi])
                if need_f1:
                    d_f1.addmm_(ds.T, feat2[lo:hi])
        if need_f2:
            d_f2.div_(tau)
        if need_f1:
            d_f1.div_(tau)
        return d_f1, d_f2, d_p1, d_p2, None, None, None


def _shared_exp_shift(feat1, feat2, temperature):
    """``B = max|f1| max|f2| / tau`` (so ``S <= B``), or None when the score range ``2 B``
    could underflow ``exp(S - B)`` in this dtype."""
    limit = _SHARED_EXP_RANGE.get(feat1.dtype)
    if limit is None or feat1.dtype != feat2.dtype:
        return None
    with torch.no_grad():
        bound = float(feat1.norm(dim=1).max() * feat2.norm(dim=1).max()) / temperature
    return bound if math.isfinite(bound) and 2 * bound <= limit else None


def soft_proper_fmaps(feat1, feat2, evecs1, evecs2, mass1, mass2, *, temperature: float = 0.07,
                      similarity: str = "dot", chunk_size: int | None = None, dense: bool | None = None):
    """Both feature-based proper fmaps ``(C12_proper, C21_proper)`` of a pair at once.

    ``Pi21 = softmax_rows(S / tau)`` and ``Pi12 = softmax_rows(S^T / tau)`` share the score
    matrix ``S[i, j] = s(f2_i, f1_j)``, computed once for both directions. With the dot
    score and features whose norms bound the score range (unit features always), one
    exponential ``exp(S - B)`` serves both softmaxes, formed block by block of rows for both
    directions at once and recomputed in a fused backward pass: memory
    ``O(chunk_size * n1)`` at any size, and about half the work of two
    :func:`soft_proper_fmap` calls (``dense=False`` forces those two chunked calls).
    Otherwise (euclidean score, or a score range whose exponential could underflow) the
    dense path below ``DENSE_MAX_ENTRIES`` forms ``S`` once and takes two softmaxes, and the
    chunked path above makes the two calls. Equal to
    ``(soft_proper_fmap(F1, F2, Phi1, Phi2, M2), soft_proper_fmap(F2, F1, Phi2, Phi1, M1))``.

    Parameters
    ----------
    feat1 : (n1, p) float tensor
    feat2 : (n2, p) float tensor
    evecs1 : (n1, k1) float tensor
    evecs2 : (n2, k2) float tensor
    mass1 : (n1,) float tensor
    mass2 : (n2,) float tensor
    temperature, similarity
        As :func:`soft_proper_fmap`.
    chunk_size : int, optional
        Rows of ``S`` per block or chunk (default: about 2M entries a block in the shared
        exponential path, 4M a chunk in the chunked one).
    dense : bool, optional
        ``False`` forces the two chunked calls; ``True`` forbids them (a dense ``S`` when the
        shared exponential path does not apply); default: by size.

    Returns
    -------
    fmap_12_proper : (k2, k1) float tensor
    fmap_21_proper : (k1, k2) float tensor
    """
    _check_soft(feat1, feat2, temperature, similarity, None)
    if feat1.ndim != 2:
        raise ValueError("`feat1` and `feat2` must be 2-D (one pair); loop over a batch")
    check_tensor(evecs1, "evecs1", ndim=2)
    check_tensor(evecs2, "evecs2", ndim=2)
    check_same_rows(evecs1, feat1, "evecs1", "feat1")
    check_same_rows(evecs2, feat2, "evecs2", "feat2")
    check_mass(mass1, "mass1", evecs1.shape[0])
    check_mass(mass2, "mass2", evecs2.shape[0])
    n1, n2 = feat1.shape[0], feat2.shape[0]
    if chunk_size is not None:
        chunk_size = check_positive(chunk_size, "chunk_size", integer=True)
    shift = None
    if similarity == "dot" and dense is not False:
        shift = _shared_exp_shift(feat1, feat2, temperature)
    if shift is not None:  # one exponential for both directions, by blocks (unit features: always)
        rows = chunk_size or max(1, _SHARED_BLOCK_ENTRIES // max(1, n1))
        pull_21, pull_12 = _SharedSoftPull.apply(feat1, feat2, evecs1, evecs2, float(temperature), shift, rows)
        return spectral_project(pull_21, evecs2, mass2), spectral_project(pull_12, evecs1, mass1)
    if dense is None:
        dense = n1 * n2 <= DENSE_MAX_ENTRIES
    if not dense:
        kw = {"temperature": temperature, "similarity": similarity, "chunk_size": chunk_size, "dense": False}
        return (soft_proper_fmap(feat1, feat2, evecs1, evecs2, mass2, **kw),
                soft_proper_fmap(feat2, feat1, evecs2, evecs1, mass1, **kw))
    s = (feat2 / temperature) @ feat1.T  # 1/tau folded into the small factor
    if similarity == "euclidean":  # -|f2 - f1|^2 / 2; each softmax drops its own constant
        s = s - (0.5 / temperature) * ((feat1 * feat1).sum(-1)[None, :] + (feat2 * feat2).sum(-1)[:, None])
    pi_21 = torch.softmax(s, dim=1)
    pi_12_t = torch.softmax(s, dim=0)  # column j: the distribution of vertex j of shape 1 over shape 2
    c12 = spectral_project(pi_21 @ evecs1, evecs2, mass2)
    c21 = spectral_project(pi_12_t.T @ evecs2, evecs1, mass1)
    return c12, c21


def p2p_to_fmap(p2p_21, evecs1, evecs2, mass2):
    """``fmap_12 = Phi2^T M2 Phi1[p2p_21]`` (as :func:`geofmap.conversion.p2p_to_fmap`).

    Parameters
    ----------
    p2p_21 : (n2,) int64 tensor
    evecs1 : (n1, k1) float tensor
    evecs2 : (n2, k2) float tensor
    mass2 : (n2,) float tensor

    Returns
    -------
    fmap_12 : (k2, k1) float tensor
    """
    if not isinstance(p2p_21, torch.Tensor) or p2p_21.dtype not in (torch.int64, torch.int32):
        raise TypeError("`p2p_21` must be an integer torch.Tensor")
    if p2p_21.shape != (evecs2.shape[0],):
        raise ValueError(f"`p2p_21` must have shape ({evecs2.shape[0]},) (one entry per vertex of shape 2), "
                         f"got {tuple(p2p_21.shape)}")
    if p2p_21.numel() and (p2p_21.min() < 0 or p2p_21.max() >= evecs1.shape[0]):
        raise ValueError(f"`p2p_21` must index the {evecs1.shape[0]} vertices of shape 1")
    return spectral_project(evecs1[p2p_21], evecs2, mass2)


def gt_fmap(vts1, vts2, evecs1, evecs2):
    """Ground-truth ``fmap_12`` from template correspondences: ``argmin_C ||Phi2[vts2] C - Phi1[vts1]||``.

    ``vts1[t]`` and ``vts2[t]`` are the vertices of shape 1 and shape 2 at template point
    ``t`` (:meth:`geofmap.datasets.ShapeCollection.ground_truth`). Least squares over the
    template points, as in the deep functional map literature.

    Returns
    -------
    fmap_12 : (k2, k1) float tensor
    """
    for name, v in (("vts1", vts1), ("vts2", vts2)):
        if not isinstance(v, torch.Tensor) or v.dtype not in (torch.int64, torch.int32) or v.ndim != 1:
            raise TypeError(f"`{name}` must be a 1-D integer torch.Tensor")
    if vts1.shape != vts2.shape:
        raise ValueError(f"`vts1` and `vts2` must have the same length, got {vts1.shape[0]} and {vts2.shape[0]}")
    for name, v, ev in (("vts1", vts1, evecs1), ("vts2", vts2, evecs2)):
        if v.numel() and (v.min() < 0 or v.max() >= ev.shape[0]):
            raise ValueError(f"`{name}` must index the {ev.shape[0]} vertices of its shape, "
                             f"got values in [{int(v.min())}, {int(v.max())}]")
    # gelsd (SVD) on CPU: deterministic; the default gelsy differs from call to call in the last bits
    driver = "gelsd" if evecs2.device.type == "cpu" else None
    return torch.linalg.lstsq(evecs2[vts2], evecs1[vts1], driver=driver).solution


REDUCTIONS = ("mean", "sum", "none")


def _sq_frob(x, reduction="mean"):
    """Squared Frobenius norm of the last two axes, reduced over the batch."""
    check_choice(reduction, "reduction", REDUCTIONS)
    per_item = (x**2).sum((-2, -1))
    if reduction == "none":
        return per_item
    return per_item.mean() if reduction == "mean" else per_item.sum()


def _check_fmap_t(x, name):
    return check_tensor(x, name, ndim=(2, 3))


def _difference_loss(a, b, name_a, name_b, reduction):
    _check_fmap_t(a, name_a)
    _check_fmap_t(b, name_b)
    if a.shape != b.shape:
        raise ValueError(f"`{name_a}` and `{name_b}` must have the same shape, got {tuple(a.shape)} "
                         f"and {tuple(b.shape)}")
    return _sq_frob(a - b, reduction)


def supervised_loss(fmap_12, fmap_12_gt, *, reduction: str = "mean"):
    """``||C12 - C_gt||_F^2`` (eq. 2), reduced over the batch."""
    return _difference_loss(fmap_12, fmap_12_gt, "fmap_12", "fmap_12_gt", reduction)


def properness_loss(fmap_12, fmap_12_proper, *, reduction: str = "mean"):
    """``||C12 - C12_proper||_F^2`` (eq. 7), reduced over the batch; zero on a proper fmap."""
    return _difference_loss(fmap_12, fmap_12_proper, "fmap_12", "fmap_12_proper", reduction)


def _eye_like(c, n):
    return torch.eye(n, dtype=c.dtype, device=c.device)


def bijectivity_loss(fmap_12, fmap_21, *, reduction: str = "mean"):
    """``||C12 C21 - I||^2 + ||C21 C12 - I||^2`` (first line of eq. 8), reduced over the batch
    (``reduction``: 'mean', 'sum' or 'none', as :func:`properness_loss`)."""
    _check_fmap_t(fmap_12, "fmap_12")
    _check_fmap_t(fmap_21, "fmap_21")
    k2, k1 = fmap_12.shape[-2:]
    if fmap_21.shape[-2:] != (k1, k2):
        raise ValueError(f"`fmap_21` must have shape ({k1}, {k2}) for `fmap_12` of shape ({k2}, {k1}), "
                         f"got {tuple(fmap_21.shape)}")
    return (_sq_frob(fmap_12 @ fmap_21 - _eye_like(fmap_12, k2), reduction)
            + _sq_frob(fmap_21 @ fmap_12 - _eye_like(fmap_12, k1), reduction))


def orthogonality_loss(fmap_12, fmap_21=None, *, reduction: str = "mean"):
    """``||C12^T C12 - I||^2 (+ ||C21^T C21 - I||^2)`` (second line of eq. 8), reduced over the
    batch (``reduction`` as :func:`bijectivity_loss`)."""
    _check_fmap_t(fmap_12, "fmap_12")
    k1 = fmap_12.shape[-1]
    loss = _sq_frob(fmap_12.transpose(-1, -2) @ fmap_12 - _eye_like(fmap_12, k1), reduction)
    if fmap_21 is not None:
        _check_fmap_t(fmap_21, "fmap_21")
        loss = loss + _sq_frob(fmap_21.transpose(-1, -2) @ fmap_21 - _eye_like(fmap_21, fmap_21.shape[-1]), reduction)
    return loss


def unsupervised_loss(fmap_12, fmap_21, *, bijectivity_weight: float = 1.0, orthogonality_weight: float = 1.0,
                      reduction: str = "mean"):
    """Eq. 8: ``w_b (bijectivity) + w_o (orthogonality of both maps)``, reduced over the
    batch (``reduction`` as :func:`bijectivity_loss`)."""
    w_b = check_nonneg(bijectivity_weight, "bijectivity_weight")
    w_o = check_nonneg(orthogonality_weight, "orthogonality_weight")
    return (w_b * bijectivity_loss(fmap_12, fmap_21, reduction=reduction)
            + w_o * orthogonality_loss(fmap_12, fmap_21, reduction=reduction))


def laplacian_commutativity_loss(fmap_12, evals1, evals2, *, normalize: bool = True, reduction: str = "mean"):
    """``||C12 L1 - L2 C12||^2``, reduced over the batch (``reduction`` as :func:`bijectivity_loss`).

    ``normalize`` divides the eigenvalues by the largest of both shapes (scale-free).
    """
    _check_fmap_t(fmap_12, "fmap_12")
    k2, k1 = fmap_12.shape[-2:]
    e1, e2 = evals1[..., :k1], evals2[..., :k2]
    if e1.shape[-1] != k1 or e2.shape[-1] != k2:
        raise ValueError(f"`evals1` and `evals2` must have at least {k1} and {k2} entries")
    if normalize:
        scale = torch.maximum(e1.amax(-1, keepdim=True), e2.amax(-1, keepdim=True)).clamp(min=1e-30)
        e1, e2 = e1 / scale, e2 / scale
    return _sq_frob(fmap_12 * (e1.unsqueeze(-2) - e2.unsqueeze(-1)), reduction)
