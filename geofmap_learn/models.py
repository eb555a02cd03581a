"""Feature extractors (layer 2 of geofmap_learn).

- :class:`DiffusionNet` (Sharp, Attaiki, Crane & Ovsjanikov, ToG 2022): learned spectral
  diffusion per channel, spatial gradient features, per-vertex MLPs, residual blocks.
- :class:`DGCNN` (Wang et al., ToG 2019): EdgeConv on a dynamic k-NN graph, the
  part-segmentation configuration, for point clouds.
- :class:`DeltaConv` (Wiersma et al., SIGGRAPH 2022): scalar and tangent-vector streams
  connected by grad, div, curl and the Hodge Laplacian, for point clouds and meshes.
- :class:`Smoothed`: the as-smooth-as-possible modification of Attaiki & Ovsjanikov
  (CVPR 2023, sec. 4.2) for any layered extractor: after every layer but the last,
  ``f' = Phi_j exp(-t Lambda_j) Phi_j^+ f`` with ``j = 128`` and a learnable ``t > 0``.

Every extractor is called as ``model(features, ops)`` with ``features`` the ``(n, c_in)``
per-vertex input (:func:`input_features`) and ``ops`` the shape's
:class:`~geofmap_learn.operators.Operators`, and returns ``(n, c_out)`` features. A
*layered* extractor also accepts ``hook=``: a callable ``hook(i, h, ops) -> h`` applied to
the per-vertex output of each of its ``n_hooks`` inner layers (this is how
:class:`Smoothed` wraps it); :func:`layer_outputs` records them, before and after the
smoothing.

Positive learned times are ``|theta|`` (never an in-place edit of ``.data``, unlike the
public DiffusionNet, which breaks on torch >= 1.13).
"""

from __future__ import annotations

import math
import numbers
import weakref

import numpy as np
import torch
from torch import nn

from geofmap_learn._checks import check_choice, check_positive
from geofmap_learn.operators import Operators, core_basis, sparse_mm

__all__ = ["DiffusionNet", "DGCNN", "DeltaConv", "Smoothed", "tangent_grad", "tangent_div", "tangent_curl",
           "hodge_laplacian", "rotate_j", "gradient_operator_norm", "input_features", "INPUTS", "build_extractor", "EXTRACTORS",
           "layer_outputs"]

INPUTS = ("xyz", "hks", "wks")


def input_features(ops: Operators, kind: str = "xyz", *, n_descr: int = 128, vertices=None) -> torch.Tensor:
    """Per-vertex network input.

    Parameters
    ----------
    ops : Operators
    kind : {'xyz', 'hks', 'wks'}, default='xyz'
        ``'xyz'``: the normalised coordinates (``vertices`` overrides them, e.g. augmented);
        ``'hks'``/``'wks'``: :func:`geofmap.spectral.hks` / :func:`geofmap.spectral.wks` on
        the shape's eigenbasis (intrinsic, rotation invariant).
    n_descr : int, default=128
        Number of HKS times or WKS energies.

    Returns
    -------
    features : (n, c) float tensor
    """
    check_choice(kind, "kind", INPUTS)
    if kind == "xyz":
        return ops.vertices if vertices is None else vertices
    if vertices is not None:
        raise ValueError(f"`vertices` only applies to kind='xyz' (the {kind!r} input is intrinsic); got kind={kind!r}")
    from geofmap import spectral

    basis = core_basis(ops)
    if kind == "hks":
        d = spectral.hks(basis, n_times=n_descr)
    else:
        d = spectral.wks(basis, n_energies=n_descr)
    return torch.as_tensor(np.ascontiguousarray(d), dtype=ops.evecs.dtype)


def _positive(theta):
    return theta.abs() + 1e-8


def spectral_diffusion(x, ops: Operators, times, k: int | None = None):
    """Heat diffusion ``Phi_k exp(-t Lambda_k) Phi_k^T M x`` per channel (``times``: scalar or ``(c,)``)."""
    phi = ops.evecs if k is None else ops.evecs[:, :k]
    lam = ops.evals if k is None else ops.evals[:k]
    coeffs = phi.T @ (ops.mass[:, None] * x)  # (k, c)
    decay = torch.exp(-lam[:, None] * times.reshape(1, -1))
    return phi @ (decay * coeffs)


_BIT_SHIFTS = torch.arange(32, dtype=torch.int32)


def _fair_bits(shape, device):
    """Independent fair coin flips, a bool tensor of ``shape``: the 32 bits of uniformly
    random 32-bit words (torch's global generator), one word per 32 entries."""
    n = math.prod(shape)
    words = torch.randint(-2 ** 31, 2 ** 31, ((n + 31) // 32,), dtype=torch.int64, device=device)
    bits = (words.to(torch.int32)[:, None] >> _BIT_SHIFTS.to(device)) & 1
    return bits.view(-1)[:n].view(shape).bool()


class _Dropout(nn.Module):
    """Dropout, the same distribution as ``nn.Dropout`` and faster on CPU, where torch's
    ``bernoulli_`` and even ``rand`` are slow: with ``p = 0.5`` (DiffusionNet's) the mask
    takes the bits of random 32-bit words (32 entries a draw, about 6x faster than
    ``rand_like``); any other ``p`` compares a uniform draw with ``p``."""

    def __init__(self, p: float = 0.5):
        super().__init__()
        if isinstance(p, bool) or not isinstance(p, numbers.Real) or not 0 <= p < 1:
            raise ValueError(f"`dropout` must be a probability in [0, 1), got {p!r}")
        self.p = float(p)

    def forward(self, x):
        if not self.training or self.p == 0:
            return x
        if self.p == 0.5:
            keep = _fair_bits(x.shape, x.device)
        else:
            keep = torch.rand_like(x) >= self.p
        return x * keep.to(x.dtype).mul_(1.0 / (1.0 - self.p))


class _MLP(nn.Sequential):
    def __init__(self, sizes, dropout: bool):
        layers = []
        for i in range(len(sizes) - 1):
            if dropout and i > 0:
                layers.append(_Dropout(0.5))
            layers.append(nn.Linear(sizes[i], sizes[i + 1]))
            if i + 2 < len(sizes):
                layers.append(nn.ReLU())
        super().__init__(*layers)


class _GradientFeatures(nn.Module):
    """Rotation-invariant features from tangent gradients: ``tanh(Re(conj(g) * (A g)))``, ``A`` complex."""

    def __init__(self, width: int, rotations: bool):
        super().__init__()
        self.rotations = rotations
        self.a_re = nn.Linear(width, width, bias=False)
        self.a_im = nn.Linear(width, width, bias=False) if rotations else None

    def forward(self, gx, gy):
        if self.rotations:
            bx = self.a_re(gx) - self.a_im(gy)
            by = self.a_re(gy) + self.a_im(gx)
        else:
            bx, by = self.a_re(gx), self.a_re(gy)
        return torch.tanh(gx * bx + gy * by)


class _DiffusionBlock(nn.Module):
    def __init__(self, width, mlp_hidden, dropout, gradient_features, gradient_rotations, k_diffusion):
        super().__init__()
        self.k_diffusion = k_diffusion
        self.time = nn.Parameter(torch.zeros(width) + 1e-4)  # DiffusionNet starts at t ~ 0
        self.gradient = _GradientFeatures(width, gradient_rotations) if gradient_features else None
        n_in = width * (3 if gradient_features else 2)
        self.mlp = _MLP([n_in, *mlp_hidden, width], dropout)

    def forward(self, x, ops):
        if self.k_diffusion is not None and self.k_diffusion > ops.k:
            raise ValueError(f"`ops` holds {ops.k} eigenpairs; the diffusion needs k_diffusion={self.k_diffusion}")
        x_diff = spectral_diffusion(x, ops, _positive(self.time), self.k_diffusion)
        parts = [x, x_diff]
        if self.gradient is not None:
            if not ops.has_gradients:
                raise ValueError("DiffusionNet with gradient features needs `ops` with gradient operators "
                                 "(compute_operators(..., gradients=True))")
            parts.append(self.gradient(sparse_mm(ops.grad_x, x_diff), sparse_mm(ops.grad_y, x_diff)))
        return x + self.mlp(torch.cat(parts, dim=-1))


class DiffusionNet(nn.Module):
    """DiffusionNet feature extractor (Sharp et al. 2022), written for modern torch.

    Parameters
    ----------
    in_channels : int, default=3
    out_channels : int, default=128
    width : int, default=128
    n_blocks : int, default=4
    mlp_hidden : tuple of int, default=(width, width)
        Hidden sizes of each block's per-vertex MLP (its input is ``3 * width``, ``2 * width``
        without gradient features).
    dropout : bool, default=True
    gradient_features : bool, default=True
    gradient_rotations : bool, default=True
    k_diffusion : int, optional
        Eigenpairs used by the spectral diffusion (default: all of ``ops``, 128).

    Notes
    -----
    Layered: ``n_hooks = n_blocks`` (the output of every block feeds the hook, the final
    linear layer does not).
    """

    def __init__(self, in_channels: int = 3, out_channels: int = 128, *, width: int = 128, n_blocks: int = 4,
                 mlp_hidden=None, dropout: bool = True, gradient_features: bool = True,
                 gradient_rotations: bool = True, k_diffusion: int | None = None):
        super().__init__()
        for name, val in (("in_channels", in_channels), ("out_channels", out_channels), ("width", width),
                          ("n_blocks", n_blocks)):
            check_positive(val, name, integer=True)
        for name, val in (("dropout", dropout), ("gradient_features", gradient_features),
                          ("gradient_rotations", gradient_rotations)):
            if not isinstance(val, bool):
                raise TypeError(f"`{name}` must be a bool, got {val!r}")
        if k_diffusion is not None:
            check_positive(k_diffusion, "k_diffusion", integer=True)
        mlp_hidden = (width, width) if mlp_hidden is None else tuple(mlp_hidden)
        for h in mlp_hidden:
            check_positive(h, "mlp_hidden", integer=True)
        self.in_channels, self.out_channels = in_channels, out_channels
        self.first = nn.Linear(in_channels, width)
        self.blocks = nn.ModuleList(
            _DiffusionBlock(width, mlp_hidden, dropout, gradient_features, gradient_rotations, k_diffusion)
            for _ in range(n_blocks)
        )
        self.last = nn.Linear(width, out_channels)

    @property
    def n_hooks(self) -> int:
        """Number of inner layers a hook sees."""
        return len(self.blocks)

    def forward(self, x, ops: Operators, *, hook=None):
        _check_input(x, ops, self.in_channels)
        h = self.first(x)
        for i, block in enumerate(self.blocks):
            h = block(h, ops)
            if hook is not None:
                h = hook(i, h, ops)
        return self.last(h)


def _check_input(x, ops, in_channels):
    if not isinstance(ops, Operators):
        raise TypeError(f"`ops` must be geofmap_learn.operators.Operators, got {type(ops).__name__}")
    if not isinstance(x, torch.Tensor) or x.ndim != 2:
        raise ValueError(f"`x` must be a 2-D tensor (n, {in_channels})")
    if x.shape != (ops.n_vertices, in_channels):
        raise ValueError(f"`x` must have shape ({ops.n_vertices}, {in_channels}) to match `ops` and the "
                         f"model's in_channels, got {tuple(x.shape)}")


def knn_graph(x, k: int, chunk: int = 1024):
    """Indices ``(n, k)`` of the ``k`` nearest rows of ``x`` (itself included), by chunks.

    Row ``i`` ranks ``|x_j|^2 - 2 x_i . x_j``: the squared distance less ``|x_i|^2``, which
    does not change the order within the row (one fused ``addmm`` per chunk). Points in at
    most 3 dimensions on the CPU go through a k-d tree instead (``scipy.spatial.cKDTree``,
    float64: the same neighbours, several times faster than the dense ``topk``).
    """
    n = x.shape[0]
    k = min(k, n)
    if x.shape[1] <= 3 and x.device.type == "cpu":
        from scipy.spatial import cKDTree

        pts = x.detach().double().numpy()
        idx = cKDTree(pts).query(pts, k=k)[1].reshape(n, k)
        return torch.from_numpy(idx.astype(np.int64))
    with torch.no_grad():
        sq = (x * x).sum(-1)[None, :]
        out = []
        for a in range(0, n, chunk):
            d = torch.addmm(sq, x[a:a + chunk], x.T, alpha=-2.0)
            out.append(d.topk(k, dim=-1, largest=False).indices)
    return torch.cat(out)


_FIXED_GRAPHS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _fixed_knn(ops: Operators, k: int):
    """:func:`knn_graph` of ``ops.vertices``, computed once per ``ops`` object and ``k``."""
    graphs = _FIXED_GRAPHS.setdefault(ops, {})
    if k not in graphs:
        graphs[k] = knn_graph(ops.vertices, k)
    return graphs[k]


class _NeighborMax(torch.autograd.Function):
    """``max_j y[idx[i, j]]`` per channel, ``(n, c)``, by chunks of rows; the backward sends
    each output's gradient to the one row its maximum came from (deterministic ``index_add_``),
    without the ``(n, k, c)`` masks of ``amax``'s backward."""

    @staticmethod
    def forward(ctx, y, idx, chunk=1024):
        n, c = y.shape
        vals, src = [], []
        for a in range(0, idx.shape[0], chunk):
            nb = idx[a:a + chunk]
            v, arg = y.index_select(0, nb.reshape(-1)).reshape(*nb.shape, c).max(dim=1)
            vals.append(v)
            src.append(nb.gather(1, arg))
        src = torch.cat(src)
        ctx.save_for_backward(src)
        ctx.n = n
        return torch.cat(vals)

    @staticmethod
    def backward(ctx, grad):
        (src,) = ctx.saved_tensors
        c = grad.shape[1]
        flat = (src * c + torch.arange(c, device=src.device)).reshape(-1)
        out = grad.new_zeros(ctx.n * c)
        out.index_add_(0, flat, grad.reshape(-1))
        return out.reshape(ctx.n, c), None, None


class _GatherRows(torch.autograd.Function):
    """``x[idx]`` with a deterministic backward (``index_add_``; the backward of advanced
    indexing accumulates through a thread race on CPU, so runs with several threads differ)."""

    @staticmethod
    def forward(ctx, x, idx):
        ctx.save_for_backward(idx)
        ctx.n = x.shape[0]
        return x.index_select(0, idx.reshape(-1)).reshape(*idx.shape, x.shape[-1])

    @staticmethod
    def backward(ctx, grad):
        (idx,) = ctx.saved_tensors
        out = grad.new_zeros(ctx.n, grad.shape[-1])
        out.index_add_(0, idx.reshape(-1), grad.reshape(-1, grad.shape[-1]))
        return out, None


def _edge_conv(layers, x, idx):
    """EdgeConv ``max_j mlp([x_j - x_i, x_i])`` over the neighbours ``idx[i]``, ``(n, c_out)``,
    with ``mlp`` the sequence of :class:`_PointMLP` ``layers``.

    The first layer's linear map is applied per point, not per edge: with its weight split
    as ``[Wa, Wb]`` along the input, ``Wa (x_j - x_i) + Wb x_i = (Wa x)_j + ((Wb - Wa) x)_i``,
    so the ``(n, k, 2c)`` edge input is never formed and that product costs ``n`` rows
    instead of ``n k``. BatchNorm, the activation and the further layers act on the
    ``(n k, c_out)`` edge features as before: the same function and parameters.
    """
    first = layers[0]
    c = x.shape[1]
    w = first.lin.weight
    wa = w[:, :c]
    nbr = _GatherRows.apply(x @ wa.T, idx)  # (n, k, c_out)
    y = nbr + (x @ (w[:, c:] - wa).T).unsqueeze(1)
    n, k, c_out = y.shape
    y = first.act(first.bn(y.reshape(n * k, c_out))).reshape(n, k, c_out)
    for layer in layers[1:]:
        y = layer(y)
    return y.max(dim=1).values


def _shape_norm(c: int) -> nn.BatchNorm1d:
    """BatchNorm over the points (or edges) of the one shape a forward pass sees, with that
    shape's own statistics in training *and* in evaluation (no running averages).

    Every forward pass of these extractors holds a single shape, so the statistics of
    training are per shape; running averages over the training shapes would normalise a
    test shape differently from how any shape was normalised in training. The gap is not
    small: in the head of DGCNN and DeltaConv the global feature is the same at every point,
    so per-shape normalisation removes it exactly in training (it never receives a useful
    gradient), while running statistics add it back at test time as an untrained per-shape
    offset. On the shipped DGCNN, trained before this change, the errors of its first 10
    FAUST_r test pairs read FM 11.4 / NN 13.8 with the running averages of its checkpoint and
    8.4 / 8.1 with per-shape statistics (``benchmarks/bench_norm_stats.py``). Training is the
    same either way (training mode always used the batch, i.e. the shape).
    """
    return nn.BatchNorm1d(c, track_running_stats=False)


class _PointMLP(nn.Module):
    """Linear + BatchNorm (per-shape statistics, :func:`_shape_norm`) + LeakyReLU(0.2) on
    the last axis of ``(..., c)``."""

    def __init__(self, c_in, c_out):
        super().__init__()
        self.lin = nn.Linear(c_in, c_out, bias=False)
        self.bn = _shape_norm(c_out)
        self.act = nn.LeakyReLU(0.2)

    def forward(self, x):
        shape = x.shape
        y = self.lin(x).reshape(-1, self.lin.out_features)
        return self.act(self.bn(y)).reshape(*shape[:-1], self.lin.out_features)


def _segmentation_head(net, local, ops, hook, first_hook: int):
    """The per-point head of DGCNN and DeltaConv (their segmentation configuration).

    A global feature ``g = max_i net.glob(local)_i``, then ``net.head`` on ``[g, local_i]``
    at every point (dropout after its first two layers, ``hook(first_hook + i, ...)`` after
    each) and ``net.last``. The first head layer's product with ``g`` is the same for every
    point: it is computed once, ``W [g, l_i] = W_g g + W_l l_i``, instead of on ``n`` copies
    of the 1024-wide global feature (the same function and parameters).
    """
    g = net.glob(local).amax(dim=0, keepdim=True)  # (1, emb_dims)
    first = net.head[0]
    w = first.lin.weight
    e = g.shape[1]
    h = first.act(first.bn(local @ w[:, e:].T + g @ w[:, :e].T))
    for i, layer in enumerate(net.head):
        if i:
            h = layer(h)
        if i < 2:
            h = net.drop(h)
        h = hook(first_hook + i, h, ops)
    return net.last(h)


class DGCNN(nn.Module):
    """DGCNN in its part-segmentation configuration (Wang et al. 2019), ``out_channels`` features.

    Three EdgeConv layers on a dynamic k-NN graph (64, 64, 64 channels; the first two with
    two MLP layers), a 1024-channel global feature (max-pool), and a per-point head
    256 -> 256 -> 128 -> ``out_channels`` with dropout 0.5. The category-label input and
    the spatial transformer of the original are left out (no labels here; rotations are
    handled by augmentation).

    Parameters
    ----------
    in_channels : int, default=3
    out_channels : int, default=128
    k : int, default=20
        Neighbours of the graph, recomputed in feature space at every EdgeConv.
    emb_dims : int, default=1024
    dropout : float, default=0.5

    Notes
    -----
    Layered: ``n_hooks = 6``: the three EdgeConv outputs and the three hidden head layers.

    BatchNorm normalises each shape with its own statistics, in training and in evaluation
    (no running averages; see ``_shape_norm``). The global feature is then the same row
    at every point before a per-shape normalisation, which removes it: it has no effect on
    the output (kept, with its parameters, as in the published configuration).
    """

    def __init__(self, in_channels: int = 3, out_channels: int = 128, *, k: int = 20, emb_dims: int = 1024,
                 dropout: float = 0.5):
        super().__init__()
        for name, val in (("in_channels", in_channels), ("out_channels", out_channels), ("k", k),
                          ("emb_dims", emb_dims)):
            check_positive(val, name, integer=True)
        self.in_channels, self.out_channels, self.k = in_channels, out_channels, k
        self.edge1 = nn.Sequential(_PointMLP(2 * in_channels, 64), _PointMLP(64, 64))
        self.edge2 = nn.Sequential(_PointMLP(128, 64), _PointMLP(64, 64))
        self.edge3 = _PointMLP(128, 64)
        self.glob = _PointMLP(192, emb_dims)
        self.head = nn.ModuleList([_PointMLP(emb_dims + 192, 256), _PointMLP(256, 256), _PointMLP(256, 128)])
        self.drop = _Dropout(dropout)
        self.last = nn.Linear(128, out_channels)

    @property
    def n_hooks(self) -> int:
        """Number of inner layers a hook sees."""
        return 6

    def forward(self, x, ops: Operators, *, hook=None):
        _check_input(x, ops, self.in_channels)
        hook = hook or (lambda i, h, o: h)
        feats = []
        h = x
        for i, layers in enumerate((tuple(self.edge1), tuple(self.edge2), (self.edge3,))):
            idx = knn_graph(h, self.k)
            h = _edge_conv(layers, h, idx)
            h = hook(i, h, ops)
            feats.append(h)
        local = torch.cat(feats, dim=-1)  # (n, 192)
        return _segmentation_head(self, local, ops, hook, 3)


# --- vector calculus on tangent vector fields (DeltaConv) -------------------------------
#
# A tangent vector field with c channels is a pair ``(vx, vy)`` of ``(n, c)`` tensors: its
# coordinates in the per-vertex tangent frames of ``ops.grad_x`` / ``ops.grad_y``.


def _require_gradients(ops: Operators, who: str):
    if not ops.has_gradients:
        raise ValueError(f"{who} needs `ops` with gradient operators (compute_operators(..., gradients=True))")


def tangent_grad(x, ops: Operators, *, operator_scale: float = 1.0):
    """Gradient of scalar fields ``x`` ``(n, c)``: the tangent field ``(G_x x, G_y x)``
    (times ``operator_scale``: the operator ``operator_scale * G``)."""
    _require_gradients(ops, "tangent_grad")
    gx, gy = sparse_mm(ops.grad_x, x), sparse_mm(ops.grad_y, x)
    c = operator_scale
    return (gx, gy) if c == 1.0 else (c * gx, c * gy)


def tangent_div(v, ops: Operators, *, operator_scale: float = 1.0):
    """Divergence ``-M^-1 G^T M v`` of a tangent field ``v = (vx, vy)``: ``(n, c)``.

    The negative adjoint of :func:`tangent_grad` for the mass inner products, so that
    ``-div grad = M^-1 G^T M G`` is positive semi-definite and ``<grad f, v>_M = -<f, div v>_M``
    holds exactly. Independent of the choice of tangent frames. ``operator_scale`` multiplies
    ``G`` here as in :func:`tangent_grad` (the adjoint of ``operator_scale * G``).
    """
    _require_gradients(ops, "tangent_div")
    vx, vy = v
    m = ops.mass[:, None]
    div = -(sparse_mm(ops.grad_x, m * vx, transpose=True) + sparse_mm(ops.grad_y, m * vy, transpose=True)) / m
    return div if operator_scale == 1.0 else operator_scale * div


def rotate_j(v):
    """``J v``: every tangent vector turned by +90 degrees in its tangent plane."""
    vx, vy = v
    return -vy, vx


def tangent_curl(v, ops: Operators, *, operator_scale: float = 1.0):
    """Curl ``-div(J v)`` of a tangent field: ``(n, c)`` (zero on gradients in the smooth setting)."""
    return -tangent_div(rotate_j(v), ops, operator_scale=operator_scale)


def hodge_laplacian(v, ops: Operators, *, div=None, curl=None, operator_scale: float = 1.0):
    """Hodge Laplacian ``-(grad div v + J grad curl v)`` of a tangent field.

    On gradients it commutes with the scalar Laplacian ``Delta = -div grad`` in the smooth
    setting: ``hodge_laplacian(grad f) = grad(Delta f)``. ``div`` and ``curl``, when given,
    are ``v``'s (already computed by the caller, with the same ``operator_scale``). With
    ``operator_scale`` (the operators of ``operator_scale * G``) the result is
    ``operator_scale**2`` times the unscaled one.
    """
    div = tangent_div(v, ops, operator_scale=operator_scale) if div is None else div
    curl = tangent_curl(v, ops, operator_scale=operator_scale) if curl is None else curl
    gx, gy = tangent_grad(div, ops, operator_scale=operator_scale)
    cx, cy = rotate_j(tangent_grad(curl, ops, operator_scale=operator_scale))
    return -(gx + cx), -(gy + cy)


_GRADIENT_OPERATOR_NORMS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def gradient_operator_norm(ops: Operators) -> float:
    """Infinity norm of the tangent gradient: ``max_i sum_j |(G_x[i, j], G_y[i, j])|``.

    The per-shape normalisation of DeltaConv (its reference operators are ``G / |G|_inf``).
    The gradient of a smooth function does not depend on the sampling, but the operator
    norm grows like the inverse point spacing (it measures how much ``G`` amplifies
    vertex-to-vertex variation), and div, curl and the Hodge Laplacian of learned fields
    with it. ``G / |G|_inf`` does not depend on the shape's scale or on the operator's
    magnitude; the gradient of a smooth function then scales with the point spacing. The
    maximum is over vertices, so one badly shaped neighbourhood sets it. Equivalently the
    infinity norm of the complex matrix ``G_x + i G_y``: each entry's two frame coordinates
    enter through their Euclidean norm, so the value does not depend on the tangent frames;
    the reference code's ``max_i |(sum_j |G_x[i, j]|, sum_j |G_y[i, j]|)|`` does, and lies
    between ``1 / sqrt(2)`` times this value and this value. Computed once per ``ops``.

    Parameters
    ----------
    ops : Operators
        With gradient operators.

    Returns
    -------
    float
        ``|G|_inf`` (0 for a zero gradient).
    """
    _require_gradients(ops, "gradient_operator_norm")
    if ops not in _GRADIENT_OPERATOR_NORMS:
        gx, gy = (g.to_sparse_coo().coalesce() for g in (ops.grad_x, ops.grad_y))
        if not torch.equal(gx.indices(), gy.indices()):  # align both sparsity patterns
            gx, gy = (gx + 0 * gy).coalesce(), (gy + 0 * gx).coalesce()
        entry = torch.sqrt(gx.values() ** 2 + gy.values() ** 2)
        rows = torch.zeros(gx.shape[0], dtype=entry.dtype, device=entry.device).index_add_(0, gx.indices()[0], entry)
        _GRADIENT_OPERATOR_NORMS[ops] = float(rows.max())
    return _GRADIENT_OPERATOR_NORMS[ops]


def _vector_norm(v, eps: float = 1e-12):
    vx, vy = v
    return torch.sqrt(vx * vx + vy * vy + eps)


class _VectorLinear(nn.Module):
    """Channel mixing of tangent fields with one real weight per channel pair, shared by
    both coordinates (so it commutes with any rotation of the frames); no bias."""

    def __init__(self, c_in, c_out):
        super().__init__()
        self.lin = nn.Linear(c_in, c_out, bias=False)

    def forward(self, v):
        return self.lin(v[0]), self.lin(v[1])


class _VectorMLP(nn.Module):
    """Vector linear layers, each followed by a norm nonlinearity: the norm of every vector
    goes through BatchNorm (per-shape statistics) and ReLU and the vector is rescaled to it
    (direction kept)."""

    def __init__(self, sizes):
        super().__init__()
        self.lins = nn.ModuleList(_VectorLinear(a, b) for a, b in zip(sizes[:-1], sizes[1:]))
        self.bns = nn.ModuleList(_shape_norm(b) for b in sizes[1:])

    def forward(self, v):
        for lin, bn in zip(self.lins, self.bns):
            v = lin(v)
            norm = _vector_norm(v)
            scale = torch.relu(bn(norm)) / norm
            v = (v[0] * scale, v[1] * scale)
        return v


class _DeltaConvLayer(nn.Module):
    """One DeltaConv layer: a scalar and a vector stream connected by grad, div, curl and
    the Hodge Laplacian."""

    def __init__(self, c_in, c_out, vector_in, vector_out: bool):
        super().__init__()
        self.scalar = _PointMLP(c_in + 3 * vector_in, c_out)
        self.scalar_max = _PointMLP(c_out, c_out)
        # the last layer's vector output would feed nothing: it has no vector stream
        self.vector = _VectorMLP([2 * vector_in + 2 * c_in, c_out, c_out]) if vector_out else None

    def forward(self, x, v, ops, idx, operator_scale: float = 1.0):
        div = tangent_div(v, ops, operator_scale=operator_scale)
        curl, norm = tangent_curl(v, ops, operator_scale=operator_scale), _vector_norm(v)
        s = self.scalar(torch.cat([x, div, curl, norm], dim=-1))
        y = self.scalar_max(s)
        s = s + _NeighborMax.apply(y, idx) - y  # max_j y_j - y_i over the k-NN
        if self.vector is None:
            return s, None
        gx, gy = tangent_grad(x, ops, operator_scale=operator_scale)
        hx, hy = hodge_laplacian(v, ops, div=div, curl=curl, operator_scale=operator_scale)
        jx, jy = rotate_j((gx, gy))
        vx = torch.cat([v[0], hx, gx, jx], dim=-1)
        vy = torch.cat([v[1], hy, gy, jy], dim=-1)
        return s, self.vector((vx, vy))


class DeltaConv(nn.Module):
    """DeltaConv (Wiersma, Nasikun, Eisemann & Hildebrandt, SIGGRAPH 2022), its segmentation
    configuration, ``out_channels`` features.

    Every layer carries scalar features ``x`` and tangent vector features ``v`` (coordinates
    in the per-vertex frames of ``ops.grad_x`` / ``ops.grad_y``; the first ``v`` is the
    gradient of the input). The scalar stream is a point-wise MLP of
    ``[x, div v, curl v, |v|]`` followed by a maximum aggregation over the k nearest
    neighbours in 3-D (``s_i + max_j y_j - y_i`` with ``y`` a point-wise MLP of ``s``, the
    MLP applied before the gather); the vector stream is a vector MLP of
    ``[v, Hodge-Laplacian v, grad x, J grad x]`` (channel mixing shared by both
    coordinates, a nonlinearity on the norms; the last layer has none, its vectors would
    feed nothing). The scalar outputs of the layers are
    concatenated, a global feature is max-pooled from them, and a per-point head
    256 -> 256 -> 128 -> ``out_channels`` with dropout reads both, as in the authors'
    segmentation network. Written from the paper's description; not a port of their code.

    Its scalar outputs do not depend on the choice of tangent frames (tested), and the
    operators come from the shape's gradients (the mesh 1-ring, or the k-NN least squares
    of a point cloud, :func:`~geofmap_learn.operators.tangent_gradients`) and mass.

    Parameters
    ----------
    in_channels : int, default=3
    out_channels : int, default=128
    channels : tuple of int, default=(64, 128, 256)
        Widths of the DeltaConv layers.
    k : int, default=20
        Neighbours of the scalar stream's maximum aggregation (a fixed graph on ``ops.vertices``).
    emb_dims : int, default=1024
    dropout : float, default=0.5
    normalize_operators : bool, default=True
        Use ``G / |G|_inf`` (:func:`gradient_operator_norm`, per shape) for every operator, as the
        reference DeltaConv code does by default. On FAUST_r's ``tr_reg_000`` (unit area, 5k
        vertices), in the second layer of an untrained network, the RMS of the vector input's
        blocks ``[v, Hodge v, grad x]`` reads 0.98, 4.6e5, 357 without it and 0.68, 0.07,
        0.003 with it; the scalar input ``[x, div v, curl v, |v|]`` 2.2, 559, 246, 0.98
        against 0.76, 0.13, 0.08, 0.68 (``benchmarks/bench_deltaconv_scale.py``). In the
        first layer the normalised operator terms are small next to the xyz input.

    Notes
    -----
    Layered: ``n_hooks = len(channels) + 3``: the scalar output of every DeltaConv layer and
    the three hidden head layers (the vector stream is not smoothed by :class:`Smoothed`).
    BatchNorm normalises each shape with its own statistics, as in :class:`DGCNN` (whose
    note on the global feature applies here too).
    """

    def __init__(self, in_channels: int = 3, out_channels: int = 128, *, channels=(64, 128, 256), k: int = 20,
                 emb_dims: int = 1024, dropout: float = 0.5, normalize_operators: bool = True):
        super().__init__()
        for name, val in (("in_channels", in_channels), ("out_channels", out_channels), ("k", k),
                          ("emb_dims", emb_dims)):
            check_positive(val, name, integer=True)
        if not isinstance(normalize_operators, bool):
            raise TypeError(f"`normalize_operators` must be a bool, got {normalize_operators!r}")
        self.normalize_operators = normalize_operators
        channels = tuple(channels)
        if not channels:
            raise ValueError("`channels` must list at least one layer width")
        for c in channels:
            check_positive(c, "channels", integer=True)
        self.in_channels, self.out_channels, self.k = in_channels, out_channels, k
        layers, c_in, v_in = [], in_channels, in_channels
        for i, c in enumerate(channels):
            layers.append(_DeltaConvLayer(c_in, c, v_in, vector_out=i + 1 < len(channels)))
            c_in = v_in = c
        self.layers = nn.ModuleList(layers)
        local = sum(channels)
        self.glob = _PointMLP(local, emb_dims)
        self.head = nn.ModuleList([_PointMLP(emb_dims + local, 256), _PointMLP(256, 256), _PointMLP(256, 128)])
        self.drop = _Dropout(dropout)
        self.last = nn.Linear(128, out_channels)

    @property
    def n_hooks(self) -> int:
        """Number of inner layers a hook sees."""
        return len(self.layers) + 3

    def operator_scale(self, ops: Operators) -> float:
        """The factor of ``G`` in every operator: ``1 / |G|_inf`` with ``normalize_operators``
        (1 for a zero gradient, a degenerate shape), else 1."""
        norm = gradient_operator_norm(ops) if self.normalize_operators else 0.0
        return 1.0 / norm if norm > 0 else 1.0

    def forward(self, x, ops: Operators, *, hook=None):
        _check_input(x, ops, self.in_channels)
        _require_gradients(ops, "DeltaConv")
        hook = hook or (lambda i, h, o: h)
        idx = _fixed_knn(ops, self.k)
        scale = self.operator_scale(ops)
        v = tangent_grad(x, ops, operator_scale=scale)
        feats = []
        h = x
        for i, layer in enumerate(self.layers):
            h, v = layer(h, v, ops, idx, scale)
            h = hook(i, h, ops)
            feats.append(h)
        local = torch.cat(feats, dim=-1)
        return _segmentation_head(self, local, ops, hook, len(self.layers))


class Smoothed(nn.Module):
    """As-smooth-as-possible wrapper (Attaiki & Ovsjanikov 2023, sec. 4.2) of a layered extractor.

    After each inner layer ``i`` of ``extractor`` the per-vertex output ``f`` is replaced by
    ``Phi_j exp(-t_i Lambda_j) Phi_j^+ f``: projected on the first ``j`` eigenfunctions,
    diffused for a learnable time ``t_i > 0``, and projected back. The final layer is left
    alone (its output is projected on the fmap basis anyway).

    Parameters
    ----------
    extractor : nn.Module
        A layered extractor (has ``n_hooks`` and accepts ``hook=``).
    n_eig : int, default=128
        ``j``; ``ops`` must hold at least this many eigenpairs.
    init_time : float, default=1e-3
        Initial ``t`` (shapes are unit-area, so ``exp(-t lambda_128)`` is about 0.2 at 1e-3).
    """

    def __init__(self, extractor: nn.Module, *, n_eig: int = 128, init_time: float = 1e-3):
        super().__init__()
        if not hasattr(extractor, "n_hooks"):
            raise TypeError(f"`extractor` must be a layered extractor with `n_hooks` and a `hook=` argument, "
                            f"got {type(extractor).__name__}")
        self.extractor = extractor
        self.n_eig = check_positive(n_eig, "n_eig", integer=True)
        init_time = check_positive(init_time, "init_time")
        self.times = nn.ParameterList()
        self.init_time = init_time
        self.in_channels = getattr(extractor, "in_channels", None)
        self.out_channels = getattr(extractor, "out_channels", None)
        for _ in range(extractor.n_hooks):
            self.times.append(nn.Parameter(torch.full((1,), init_time)))

    def smooth(self, i, h, ops: Operators):
        """The smoothing of inner layer ``i``."""
        if ops.k < self.n_eig:
            raise ValueError(f"`ops` holds {ops.k} eigenpairs; the smoothing needs n_eig={self.n_eig}")
        return spectral_diffusion(h, ops, _positive(self.times[i]), self.n_eig)

    def forward(self, x, ops: Operators):
        return self.extractor(x, ops, hook=self.smooth)

    def diffusion_times(self) -> list:
        """The current positive times, one per inner layer."""
        return [float(_positive(t).detach().mean()) for t in self.times]


def layer_outputs(extractor: nn.Module, x, ops: Operators):
    """Record the inner layers of a layered extractor on one shape.

    Parameters
    ----------
    extractor : nn.Module
        A layered extractor (``n_hooks`` and ``hook=``) or a :class:`Smoothed` one.
    x : (n, c_in) float tensor
        The network input.
    ops : Operators
        The shape's operators.

    Returns
    -------
    layers : list of (before, after) pairs of (n, c_i) float tensors
        One pair per inner layer, in order: the layer's output before and after the
        smoothing (``after`` is what the next layer reads; without :class:`Smoothed` it is
        ``before`` itself). Detached copies.
    out : (n, c_out) float tensor
        The extractor's output, the same as ``extractor(x, ops)``.
    """
    smooth = lambda i, h, o: h  # noqa: E731
    inner = extractor
    if isinstance(extractor, Smoothed):
        inner, smooth = extractor.extractor, extractor.smooth
    if not hasattr(inner, "n_hooks"):
        raise TypeError(f"`extractor` must be a layered extractor with `n_hooks` and a `hook=` argument, "
                        f"got {type(inner).__name__}")
    layers = []

    def record(i, h, o):
        after = smooth(i, h, o)
        before = h.detach().clone()
        layers.append((before, before if after is h else after.detach().clone()))
        return after

    out = inner(x, ops, hook=record)
    return layers, out


EXTRACTORS = ("diffusionnet", "dgcnn", "deltaconv")


def build_extractor(name: str, *, in_channels: int = 3, out_channels: int = 128, smooth: bool = False,
                    n_eig: int = 128, **kwargs) -> nn.Module:
    """An extractor by name (``'diffusionnet'``, ``'dgcnn'`` or ``'deltaconv'``), optionally :class:`Smoothed`."""
    check_choice(name, "extractor", EXTRACTORS)
    cls = {"diffusionnet": DiffusionNet, "dgcnn": DGCNN, "deltaconv": DeltaConv}[name]
    model = cls(in_channels, out_channels, **kwargs)
    return Smoothed(model, n_eig=n_eig) if smooth else model
