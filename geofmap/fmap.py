"""Fitting a functional map from descriptors.

The energy, over ``C = fmap_12`` of shape ``(k2, k1)`` (``A_i = Phi_i^+ D_i``):

.. math::

   E(C) = w_d \\|C A_1 - A_2\\|^2 + w_l \\|C \\Lambda_1 - \\Lambda_2 C\\|^2
        + w_r \\|\\Gamma \\odot C\\|^2
        + w_c \\sum_j \\|C \\mathcal{D}^1_j - \\mathcal{D}^2_j C\\|^2
        + w_o \\sum_j \\|C \\mathcal{O}^1_j - \\mathcal{O}^2_j C\\|^2

- descriptor preservation (eq. 1 of Attaiki & Ovsjanikov 2023), weight ``descr_weight``;
- Laplacian commutativity, ``lap_weight``;
- the resolvent commutativity of Ren et al. 2019, ``resolvent_weight``;
- descriptor commutativity (Nogneng & Ovsjanikov 2017), ``descr_comm_weight``: the
  multiplication operators ``D_j = Phi^+ diag(d_j) Phi``;
- orientation preservation (Ren, Poulenard, Wonka & Ovsjanikov 2018), ``orient_weight``:
  the operators ``O_j = Phi^+ (n x grad d_j) . grad Phi``; needs the meshes.

The first three terms are row-separable: each row of ``C`` solves a small ``k1 x k1``
system (closed form). With any of the last two, the energy couples the rows; it is still
quadratic, so for ``k1 * k2 <= 2500`` its normal equations are assembled through Kronecker
identities and solved exactly (a dense ``k1 k2`` system), and above that it is minimised
by L-BFGS from the closed-form solution. With ``fix_constant=True`` the first column of
``C`` (the image of the constant function) is held fixed and the same solvers run on the
other entries. By default each weight is divided by the typical size of its term
(``normalize_weights``, ``weight_norm``); ``normalize_weights=False`` uses the energy as
written.

Symbols: ``n1, n2`` vertices, ``k1, k2`` basis sizes, ``p`` descriptors.
"""

from __future__ import annotations

import numbers
import warnings

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.optimize import minimize

from geofmap._validation import check_array, check_positive_int
from geofmap.laplacian import gradient_operator
from geofmap.mesh import Mesh, face_areas, face_normals
from geofmap.spectral import SpectralBasis

__all__ = ["fit", "fmap_energy", "multiplication_operators", "orientation_operators", "resolvent_mask",
           "constant_coefficient"]


def _check_weight(w, name):
    if isinstance(w, bool) or not isinstance(w, numbers.Real) or not np.isfinite(w) or w < 0:
        raise ValueError(f"`{name}` must be a finite float >= 0, got {w!r}")
    return float(w)


def _check_descr(descr, basis, name):
    d = check_array(descr, name, ndim=(1, 2))
    d = d.reshape(d.shape[0], -1)
    if d.shape[0] != basis.n_vertices:
        raise ValueError(f"`{name}` must have {basis.n_vertices} rows (one per vertex), got shape {d.shape}")
    return d


def resolvent_mask(evals1, evals2, *, gamma: float = 0.5) -> np.ndarray:
    """Penalty mask of the resolvent Laplacian commutativity (Ren et al. 2019).

    ``mask[i, j] = (re2_i - re1_j)^2 + (im2_i - im1_j)^2`` with
    ``re = l^g / (l^(2g) + 1)``, ``im = 1 / (l^(2g) + 1)`` on eigenvalues ``l`` scaled by
    the largest of both shapes.

    Parameters
    ----------
    evals1 : (k1,) float array
    evals2 : (k2,) float array
    gamma : float, default=0.5

    Returns
    -------
    mask : (k2, k1) float array

    References
    ----------
    .. [1] Ren, Melzi, Ovsjanikov & Wonka, "Structured regularization of functional map
       computations", SGP 2019. doi:10.1111/cgf.13782
    """
    e1 = np.clip(check_array(evals1, "evals1", ndim=1), 0, None)
    e2 = np.clip(check_array(evals2, "evals2", ndim=1), 0, None)
    scale = max(e1.max(), e2.max(), np.finfo(float).tiny)
    e1, e2 = (e1 / scale) ** gamma, (e2 / scale) ** gamma
    re1, im1 = e1 / (e1**2 + 1), 1 / (e1**2 + 1)
    re2, im2 = e2 / (e2**2 + 1), 1 / (e2**2 + 1)
    return (re2[:, None] - re1[None, :]) ** 2 + (im2[:, None] - im1[None, :]) ** 2


def multiplication_operators(descr, basis: SpectralBasis) -> np.ndarray:
    """Operators of pointwise multiplication by each descriptor, in the basis.

    Parameters
    ----------
    descr : (n, p) float array
    basis : SpectralBasis

    Returns
    -------
    ops : (p, k, k) float array
        ``ops[j] = Phi^T M diag(descr[:, j]) Phi``.
    """
    d = _check_descr(descr, basis, "descr")
    phi = basis.evecs
    m_phi = basis.mass @ phi
    n, k = phi.shape
    p = d.shape[1]
    ops = np.empty((p, k, k))
    # ops[j][i] = sum_n (M phi)_ni d_nj phi_n: one GEMM per block of descriptors, whose
    # (n, k * block) operand stays within about 4M entries
    block = max(1, (1 << 22) // max(n * k, 1))
    for start in range(0, p, block):
        dj = d[:, start:start + block]
        weighted = (m_phi[:, :, None] * dj[:, None, :]).reshape(n, -1)  # (n, k * b)
        ops[start:start + dj.shape[1]] = (weighted.T @ phi).reshape(k, dj.shape[1], k).transpose(1, 0, 2)
    return ops


def orientation_operators(descr, basis: SpectralBasis, mesh: Mesh, *, reversing: bool = False,
                          normalize: bool = False) -> np.ndarray:
    """Orientation-aware operators of each descriptor (Ren et al. 2018), in the basis.

    ``ops[j][a, b] = sum_t area_t * phi_a(t) * <n_t x grad d_j(t), grad phi_b(t)>`` with
    values at triangle ``t`` averaged from its corners.

    Parameters
    ----------
    descr : (n, p) float array
    basis : SpectralBasis
    mesh : Mesh
        The mesh of ``basis`` (a triangle mesh).
    reversing : bool, default=False
        Negate the operators (the orientation-reversing variant, for symmetric maps).
    normalize : bool, default=False
        Use the unit vector field ``grad d_j / |grad d_j|`` on each triangle (zero where the
        gradient vanishes) instead of ``grad d_j``. The default field ``n x grad d_j`` is
        divergence-free, which makes each operator antisymmetric (tested); the unit field
        is not.

    Returns
    -------
    ops : (p, k, k) float array

    References
    ----------
    .. [1] Ren, Poulenard, Wonka & Ovsjanikov, "Continuous and orientation-preserving
       correspondences via functional maps", ACM TOG 37(6), 2018. doi:10.1145/3272127.3275040
    """
    if not isinstance(mesh, Mesh) or mesh.is_point_cloud:
        raise TypeError("`mesh` must be a geofmap.Mesh with faces (orientation needs triangles)")
    if mesh.n_vertices != basis.n_vertices:
        raise ValueError(f"`mesh` has {mesh.n_vertices} vertices but `basis` {basis.n_vertices}")
    d = _check_descr(descr, basis, "descr")
    v, f = mesh.vertices, mesh.faces
    m = f.shape[0]
    G = gradient_operator(v, f)
    normals = face_normals(v, f)
    areas = face_areas(v, f)
    phi = basis.evecs
    grad_phi = (G @ phi).reshape(m, 3, -1)  # (m, 3, k)
    grad_d = (G @ d).reshape(m, 3, -1)  # (m, 3, p)
    if normalize:
        norm = np.linalg.norm(grad_d, axis=1, keepdims=True)
        grad_d = np.divide(grad_d, norm, out=np.zeros_like(grad_d), where=norm > 0)
    rot = np.cross(normals[:, :, None], grad_d, axis=1)  # n x grad d, (m, 3, p)
    face_avg = sp.csr_matrix((np.full(3 * m, 1 / 3), (np.repeat(np.arange(m), 3), f.ravel())), shape=(m, v.shape[0]))
    weighted_phi = areas[:, None] * (face_avg @ phi)  # area_t * phi_a(t), (m, k)
    ops = np.empty((d.shape[1], basis.k, basis.k))
    for j in range(d.shape[1]):  # one descriptor at a time: memory O(m k)
        x_phi = np.einsum("tc,tck->tk", rot[:, :, j], grad_phi)  # X_j(phi_b) on each face
        ops[j] = weighted_phi.T @ x_phi
    return -ops if reversing else ops


def _closed_form(A1, A2, masks, w_d):
    """Row-separable minimiser: row i solves (w_d A1 A1^T + diag(mask_i)) c_i = w_d A1 A2_i.

    Without masks this is ``C = A2 A1^+``, computed by least squares on ``A1`` itself (better
    conditioned than the normal equations, and the minimum-norm solution when ``A1`` is
    rank-deficient). A masked row whose system is singular or ill-conditioned falls back to
    its minimum-norm least-squares solution.
    """
    if not masks.any():
        return np.linalg.lstsq(A1.T, A2.T, rcond=None)[0].T
    k2, k1 = masks.shape
    gram = w_d * (A1 @ A1.T)
    rhs = w_d * (A2 @ A1.T)  # (k2, k1)
    C = np.empty((k2, k1))
    for i in range(k2):
        system = gram + np.diag(masks[i])
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error", sla.LinAlgWarning)
                C[i] = sla.solve(system, rhs[i], assume_a="pos")
        except (np.linalg.LinAlgError, sla.LinAlgWarning):
            C[i] = np.linalg.lstsq(system, rhs[i], rcond=None)[0]
    return C


#: Largest ``k1 * k2`` for which the coupled energy is solved by a dense direct solve.
_DIRECT_MAX_UNKNOWNS = 2500


def _closed_form_fixed(A1, A2, masks, w_d, col0):
    """:func:`_closed_form` with the first column of ``C`` held at ``col0``.

    ``C A1 = col0 A1[0] + C[:, 1:] A1[1:]``: the free columns solve the same row-separable
    problem on ``A1[1:]`` with the target ``A2 - col0 A1[0]``; the mask of the fixed column
    only adds a constant to the energy.
    """
    C = np.empty(masks.shape)
    C[:, 0] = col0
    C[:, 1:] = _closed_form(A1[1:], A2 - np.outer(col0, A1[0]), masks[:, 1:], w_d)
    return C


def _direct_solve(A1, A2, masks, w_d, ops1, ops2, weights, col0=None):
    """Exact minimiser of the full quadratic energy via its normal equations.

    With ``c = vec(C)`` row-major, ``vec(X C Y) = (X kron Y^T) c``, so
    ``C O1 - O2 C`` is ``K c`` with ``K = I kron O1^T - O2 kron I`` and
    ``K^T K = I kron O1 O1^T - O2 kron O1 - O2^T kron O1^T + O2^T O2 kron I``.
    With ``col0`` the entries ``C[:, 0]`` are fixed and eliminated: ``H_ff c_f = r_f - H_fx c_x``.
    """
    k2, k1 = masks.shape
    I1, I2 = np.eye(k1), np.eye(k2)
    H = w_d * np.kron(I2, A1 @ A1.T) + np.diag(masks.ravel())
    for O1, O2, w in zip(ops1, ops2, weights):
        s1 = np.einsum("qab,qcb->ac", O1, O1)  # sum_q O1 O1^T
        s2 = np.einsum("qba,qbc->ac", O2, O2)  # sum_q O2^T O2
        cross = np.einsum("qab,qcd->acbd", O2, O1).reshape(k2 * k1, k2 * k1)  # sum_q O2 kron O1
        H += w * (np.kron(I2, s1) + np.kron(s2, I1) - cross - cross.T)
    rhs = w_d * (A2 @ A1.T).ravel()
    if col0 is None:
        free, c = slice(None), np.zeros(k2 * k1)
    else:
        fixed = np.zeros((k2, k1), dtype=bool)
        fixed[:, 0] = True
        fixed = fixed.ravel()
        free = ~fixed
        c = np.zeros(k2 * k1)
        c[fixed] = col0
        rhs = rhs[free] - H[np.ix_(free, fixed)] @ col0
        H = H[np.ix_(free, free)]
    try:
        c[free] = np.linalg.solve(H, rhs)
    except np.linalg.LinAlgError:
        c[free] = np.linalg.lstsq(H, rhs, rcond=None)[0]
    return c.reshape(k2, k1)


def constant_coefficient(basis1: SpectralBasis, basis2: SpectralBasis) -> float:
    """``C[0, 0]`` of a map that sends constant functions to constant functions.

    The first basis function of each shape is constant, ``phi_0 = +-1 / sqrt(area)``, so
    the map of the constant function ``1`` gives ``C[:, 0] = (s, 0, ..., 0)`` with
    ``s = sign * sqrt(area2 / area1)`` (the areas being the sums of the mass matrices, the
    sign that of ``phi_0^1 phi_0^2``); ``s = +-1`` on unit-area shapes.

    Raises
    ------
    ValueError
        If the first basis function of either shape is not constant (eigenvalue 0 of a
        connected shape).
    """
    signs = []
    for name, b in (("basis1", basis1), ("basis2", basis2)):
        phi0 = b.evecs[:, 0]
        scale = np.abs(phi0).max()
        if scale == 0 or np.ptp(phi0) > 1e-6 * scale:
            raise ValueError(f"`fix_constant` needs a constant first basis function, but the first column of "
                             f"`{name}.evecs` varies by {np.ptp(phi0) / max(scale, np.finfo(float).tiny):.2g} "
                             "(relative); is the shape connected?")
        signs.append(np.sign(phi0[0]))
    area1, area2 = float(basis1.mass.sum()), float(basis2.mass.sum())
    return float(signs[0] * signs[1] * np.sqrt(area2 / area1))


_WEIGHT_NORMS = ("sizes", "expected")


def _op_scale(O1, O2, weight_norm):
    """Typical size of ``sum_j ||C O1_j - O2_j C||^2`` (see :func:`fit`, ``weight_norm``)."""
    n1, n2 = float(np.sum(O1**2)), float(np.sum(O2**2))
    if weight_norm == "sizes":
        return 0.5 * (n1 + n2)
    k1, k2 = O1.shape[1], O2.shape[1]
    m = min(k1, k2)
    cross = float(np.sum(np.trace(O1, axis1=1, axis2=2) * np.trace(O2, axis1=1, axis2=2)))
    expected = m * (n1 / k1 + n2 / k2 - 2 * cross / (k1 * k2))
    if expected <= 1e-12 * (n1 + n2):  # operators that every orthogonal map commutes with
        return 0.5 * (n1 + n2)
    return expected


def fmap_energy(fmap_12, A1, A2, *, masks, ops1=(), ops2=(), op_weights=(), descr_weight=1.0):
    """Value and gradient of the energy of the module docstring.

    Parameters
    ----------
    fmap_12 : (k2, k1) float array
    A1 : (k1, p) float array
    A2 : (k2, p) float array
    masks : (k2, k1) float array
        Sum of the diagonal (row-separable) penalties: ``w_l (l1_j - l2_i)^2 + w_r Gamma``.
    ops1, ops2 : sequences of (q, k1, k1) and (q, k2, k2) arrays
    op_weights : sequence of floats, one per pair of operator stacks
    descr_weight : float

    Returns
    -------
    energy : float
    grad : (k2, k1) float array
    """
    C = fmap_12
    r = C @ A1 - A2
    energy = descr_weight * np.sum(r**2) + np.sum(masks * C**2)
    grad = 2 * descr_weight * r @ A1.T + 2 * masks * C
    for O1, O2, w in zip(ops1, ops2, op_weights):
        if w == 0:
            continue
        res = np.einsum("ij,qjk->qik", C, O1) - np.einsum("qij,jk->qik", O2, C)
        energy += w * np.sum(res**2)
        grad += 2 * w * (np.einsum("qik,qjk->ij", res, O1) - np.einsum("qji,qjk->ik", O2, res))
    return float(energy), grad


def fit(
    descr1,
    descr2,
    basis1: SpectralBasis,
    basis2: SpectralBasis,
    *,
    descr_weight: float = 1.0,
    lap_weight: float = 0.0,
    resolvent_weight: float = 0.0,
    descr_comm_weight: float = 0.0,
    orient_weight: float = 0.0,
    mesh1: Mesh | None = None,
    mesh2: Mesh | None = None,
    orientation: str = "preserving",
    normalize_weights: bool = True,
    weight_norm: str = "sizes",
    fix_constant: bool = False,
    max_iter: int = 500,
) -> np.ndarray:
    """Fit ``fmap_12`` from descriptors (see the module docstring for the energy).

    Parameters
    ----------
    descr1 : (n1, p) float array
    descr2 : (n2, p) float array
        The same descriptors computed on each shape, column for column.
    basis1 : SpectralBasis
        ``k1`` functions on shape 1.
    basis2 : SpectralBasis
        ``k2`` functions on shape 2.
    descr_weight : float, default=1.0
        Weight of ``||C A1 - A2||^2``.
    lap_weight : float, default=0.0
        Weight of the Laplacian commutativity ``||C L1 - L2 C||^2``.
    resolvent_weight : float, default=0.0
        Weight of the resolvent commutativity (Ren et al. 2019).
    descr_comm_weight : float, default=0.0
        Weight of descriptor commutativity (Nogneng & Ovsjanikov 2017).
    orient_weight : float, default=0.0
        Weight of orientation preservation (Ren et al. 2018); needs ``mesh1`` and ``mesh2``.
    mesh1, mesh2 : Mesh, optional
        The meshes of the bases, for ``orient_weight > 0``.
    orientation : {'preserving', 'reversing'}, default='preserving'
    normalize_weights : bool, default=True
        Divide each weight by the typical size of its term, so that weights are relative
        to the descriptor term and do not depend on the descriptors' or the eigenvalues'
        scale: ``||A2||^2`` for descriptors, ``sum(mask) / k1`` for the (resolvent)
        Laplacian masks (their expected value for a random map with orthonormal rows, which
        a ``(k2, k1)`` map with ``k2 <= k1`` can be; with ``k2 > k1`` that value is
        ``sum(mask) / k2``, so there the masks weigh ``k1 / k2`` of their nominal weight), and
        ``sum_j (||O1_j||^2 + ||O2_j||^2) / 2`` for each operator family. ``False`` uses the
        raw energy of the module docstring. The scales are those of ``weight_norm='sizes'``.
    weight_norm : {'sizes', 'expected'}, default='sizes'
        The scales used by ``normalize_weights``. ``'sizes'``: those above.
        ``'expected'``: the energy of the zero map on the non-constant coefficients,
        ``||A2[1:]||^2``, for descriptors (row 0 holds the mean of each descriptor, which
        the constant function carries whatever the map); ``sum(mask) / k1`` for the
        masks; and for each operator family the expected value of its term at a random
        orthogonal ``C``, ``m (||O1||^2 / k1 + ||O2||^2 / k2 - 2 sum_j tr O1_j tr O2_j / (k1 k2))``
        with ``m = min(k1, k2)`` (``'sizes'``' scale where that vanishes). The trace term
        matters for the multiplication operators of positive descriptors, close to
        multiples of the identity, which every map commutes with; the orientation
        operators are traceless, so their scale is ``||O1||^2 + ||O2||^2``, twice the
        ``'sizes'`` one.
    fix_constant : bool, default=False
        Hold the first column of ``C`` at ``(s, 0, ..., 0)`` (:func:`constant_coefficient`):
        constant functions map to constant functions. Needs a constant first basis
        function on each shape.
    max_iter : int, default=500
        L-BFGS iterations when the energy is not row-separable and ``k1 * k2 > 2500``.

    Returns
    -------
    fmap_12 : (k2, k1) float array

    Notes
    -----
    With the default weights this is the least-squares solution of ``C A1 = A2``; when the
    descriptors are exact (``A2 = C_gt A1`` and ``A1`` of full row rank) it returns
    ``C_gt`` to machine precision.

    References
    ----------
    .. [1] Ovsjanikov et al., "Functional maps", ACM TOG 31(4), 2012. doi:10.1145/2185520.2185526
    .. [2] Nogneng & Ovsjanikov, "Informative descriptor preservation via commutativity for
       shape matching", CGF 36(2), 2017. doi:10.1111/cgf.13124
    """
    for name, b in (("basis1", basis1), ("basis2", basis2)):
        if not isinstance(b, SpectralBasis):
            raise TypeError(f"`{name}` must be a geofmap.spectral.SpectralBasis, got {type(b).__name__}")
    d1 = _check_descr(descr1, basis1, "descr1")
    d2 = _check_descr(descr2, basis2, "descr2")
    if d1.shape[1] != d2.shape[1]:
        raise ValueError(f"`descr1` and `descr2` must have the same number of columns, got {d1.shape} and {d2.shape}")
    w_d = _check_weight(descr_weight, "descr_weight")
    w_l = _check_weight(lap_weight, "lap_weight")
    w_r = _check_weight(resolvent_weight, "resolvent_weight")
    w_c = _check_weight(descr_comm_weight, "descr_comm_weight")
    w_o = _check_weight(orient_weight, "orient_weight")
    if orientation not in ("preserving", "reversing"):
        raise ValueError(f"`orientation` must be 'preserving' or 'reversing', got {orientation!r}")
    max_iter = check_positive_int(max_iter, "max_iter")
    if weight_norm not in _WEIGHT_NORMS:
        raise ValueError(f"`weight_norm` must be one of {_WEIGHT_NORMS}, got {weight_norm!r}")
    for flag, value in (("fix_constant", fix_constant), ("normalize_weights", normalize_weights)):
        if not isinstance(value, (bool, np.bool_)):
            raise TypeError(f"`{flag}` must be a bool, got {type(value).__name__}")
    if w_o > 0:
        if mesh1 is None or mesh2 is None:
            raise ValueError("`orient_weight` > 0 needs `mesh1` and `mesh2`")
        for name, mesh, bname, basis in (("mesh1", mesh1, "basis1", basis1), ("mesh2", mesh2, "basis2", basis2)):
            if not isinstance(mesh, Mesh) or mesh.is_point_cloud:
                raise TypeError(f"`{name}` must be a geofmap.Mesh with faces (orientation needs triangles), "
                                f"got {type(mesh).__name__}")
            if mesh.n_vertices != basis.n_vertices:
                raise ValueError(f"`{name}` has {mesh.n_vertices} vertices but `{bname}` has {basis.n_vertices}")
    if normalize_weights and weight_norm == "expected" and basis2.k < 2:
        raise ValueError("`weight_norm='expected'` leaves out the constant function, so `basis2` must hold at "
                         f"least 2 functions, got {basis2.k}")
    A1, A2 = basis1.project(d1), basis2.project(d2)
    ev1, ev2 = basis1.evals, basis2.evals
    k1 = A1.shape[0]
    lap_mask = (ev2[:, None] - ev1[None, :]) ** 2
    res_mask = resolvent_mask(ev1, ev2) if w_r else None
    col0 = None
    if fix_constant:
        col0 = np.zeros(A2.shape[0])
        col0[0] = constant_coefficient(basis1, basis2)
    if normalize_weights:
        a2 = A2 if weight_norm == "sizes" else A2[1:]
        w_d = w_d / max(float(np.sum(a2**2)), np.finfo(float).tiny)
        w_l = w_l / max(float(lap_mask.sum()) / k1, np.finfo(float).tiny)
        if w_r:
            w_r = w_r / max(float(res_mask.sum()) / k1, np.finfo(float).tiny)
    masks = w_l * lap_mask
    if w_r:
        masks = masks + w_r * res_mask
    if w_d == 0 and not masks.any() and w_c == 0 and w_o == 0:
        raise ValueError("all weights are zero: the energy has no minimiser")
    if col0 is None:
        C = _closed_form(A1, A2, masks, w_d)
    else:
        C = _closed_form_fixed(A1, A2, masks, w_d, col0)
    if w_c == 0 and w_o == 0:
        return C
    ops1, ops2, weights = [], [], []
    if w_c:
        ops1.append(multiplication_operators(d1, basis1))
        ops2.append(multiplication_operators(d2, basis2))
        weights.append(w_c)
    if w_o:
        rev = orientation == "reversing"
        ops1.append(orientation_operators(d1, basis1, mesh1))
        ops2.append(orientation_operators(d2, basis2, mesh2, reversing=rev))
        weights.append(w_o)
    if normalize_weights:
        weights = [w / max(_op_scale(o1, o2, weight_norm), np.finfo(float).tiny)
                   for w, o1, o2 in zip(weights, ops1, ops2)]
    shape = C.shape
    if C.size <= _DIRECT_MAX_UNKNOWNS:
        return _direct_solve(A1, A2, masks, w_d, ops1, ops2, weights, col0=col0)
    first = 1 if col0 is not None else 0  # the L-BFGS unknowns: C[:, first:]

    def full(x):
        C = np.empty(shape)
        if first:
            C[:, 0] = col0
        C[:, first:] = x.reshape(shape[0], -1)
        return C

    def fun(x):
        e, g = fmap_energy(full(x), A1, A2, masks=masks, ops1=ops1, ops2=ops2, op_weights=weights,
                           descr_weight=w_d)
        return e, g[:, first:].ravel()

    res = minimize(fun, C[:, first:].ravel(), jac=True, method="L-BFGS-B",
                   options={"maxiter": max_iter, "maxcor": 20, "gtol": 1e-12, "ftol": 1e-15})
    if not res.success and res.nit >= max_iter:
        warnings.warn(f"fmap.fit: L-BFGS stopped after {res.nit} iterations ({res.message})", RuntimeWarning,
                      stacklevel=2)
    return full(res.x)
