import numpy as np
import pytest
import scipy.sparse as sp

from geofmap import Mesh
from geofmap.laplacian import (
    cotan_laplacian,
    gradient_operator,
    laplacian_and_mass,
    mass_matrix,
    robust_laplacian,
)
from geofmap.mesh import face_areas

TRI = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])


def test_single_triangle_by_hand():
    # right angle at vertex 0, 45 degrees at 1 and 2: cot = 0, 1, 1
    L = cotan_laplacian(TRI, [[0, 1, 2]]).toarray()
    expected = np.array([[1.0, -0.5, -0.5], [-0.5, 0.5, 0.0], [-0.5, 0.0, 0.5]])
    np.testing.assert_allclose(L, expected, atol=1e-15)
    np.testing.assert_allclose(mass_matrix(TRI, [[0, 1, 2]]).toarray(), np.eye(3) / 6, atol=1e-15)
    full = mass_matrix(TRI, [[0, 1, 2]], kind="full").toarray()
    np.testing.assert_allclose(full, (np.ones((3, 3)) + np.eye(3)) / 24, atol=1e-15)


@pytest.mark.parametrize("which", ["faust_mesh", "tosca_mesh", "bumpy"])
def test_equal_to_libigl(which, request):
    igl = pytest.importorskip("igl")
    m = request.getfixturevalue(which)
    L = cotan_laplacian(m.vertices, m.faces)
    # libigl's cotmatrix is negative semi-definite: ours is its negation
    assert abs(L + igl.cotmatrix(m.vertices, m.faces)).max() < 1e-10
    M = mass_matrix(m.vertices, m.faces)
    assert abs(M - igl.massmatrix(m.vertices, m.faces, igl.MASSMATRIX_TYPE_BARYCENTRIC)).max() < 1e-10
    Mf = mass_matrix(m.vertices, m.faces, kind="full")
    assert abs(Mf - igl.massmatrix(m.vertices, m.faces, igl.MASSMATRIX_TYPE_FULL)).max() < 1e-10


def test_properties(bumpy, rng):
    L = cotan_laplacian(bumpy.vertices, bumpy.faces)
    n = bumpy.n_vertices
    assert isinstance(L, sp.csr_matrix) and L.shape == (n, n)
    assert abs(L - L.T).max() < 1e-14  # symmetric by construction, up to summation order
    np.testing.assert_allclose(L @ np.ones(n), 0, atol=1e-12)
    x = rng.standard_normal((n, 5))
    assert np.all(np.einsum("ij,ij->j", x, L @ x) > 0)  # PSD, and definite off the constants
    for kind in ("lumped", "full"):
        M = mass_matrix(bumpy.vertices, bumpy.faces, kind=kind)
        assert M.sum() == pytest.approx(bumpy.area, rel=1e-12)
        assert abs(M - M.T).max() == 0
    # the Dirichlet energy of a linear function x -> a.x is |a|^2 times the area on a plane
    grid = np.stack(np.meshgrid(np.linspace(0, 1, 6), np.linspace(0, 1, 6)), -1).reshape(-1, 2)
    from scipy.spatial import Delaunay

    tri = Delaunay(grid).simplices
    V = np.hstack([grid, np.zeros((36, 1))])
    Lp = cotan_laplacian(V, tri)
    a = np.array([0.3, -1.2, 0.0])
    f = V @ a
    assert f @ Lp @ f == pytest.approx(np.dot(a, a) * 1.0, rel=1e-12)


def test_gradient_operator_reproduces_laplacian(bumpy):
    G = gradient_operator(bumpy.vertices, bumpy.faces)
    areas = np.repeat(face_areas(bumpy.vertices, bumpy.faces), 3)
    L = cotan_laplacian(bumpy.vertices, bumpy.faces)
    assert abs(G.T @ sp.diags(areas) @ G - L).max() < 1e-12
    # exact on linear functions
    a = np.array([0.5, -2.0, 1.0])
    g = (G @ (bumpy.vertices @ a)).reshape(-1, 3)
    from geofmap.mesh import face_normals

    nrm = face_normals(bumpy.vertices, bumpy.faces)
    tangential = a - (nrm @ a)[:, None] * nrm
    np.testing.assert_allclose(g, tangential, atol=1e-12)


def test_gradient_matches_libigl(bumpy):
    igl = pytest.importorskip("igl")
    G = gradient_operator(bumpy.vertices, bumpy.faces)
    Gi = igl.grad(bumpy.vertices, bumpy.faces)  # rows ordered [x of all faces; y ...; z ...]
    m = bumpy.n_faces
    order = np.arange(3 * m).reshape(3, m).T.ravel()
    assert abs(G - Gi[order]).max() < 1e-10


def test_robust_laplacian_mesh_and_cloud(bumpy, sphere642):
    pytest.importorskip("robust_laplacian")
    L, M = robust_laplacian(bumpy.vertices, bumpy.faces)
    n = bumpy.n_vertices
    np.testing.assert_allclose(L @ np.ones(n), 0, atol=1e-10)
    assert abs(L - L.T).max() < 1e-12
    assert M.sum() == pytest.approx(bumpy.area, rel=1e-3)  # mollification changes the area slightly
    # on a Delaunay mesh (the icosphere) no edge flips: equal to cotan up to the mollification
    Ls, _ = robust_laplacian(sphere642.vertices, sphere642.faces)
    Lc = cotan_laplacian(sphere642.vertices, sphere642.faces)
    assert abs(Ls - Lc).max() / abs(Lc).max() < 1e-3
    Lp, Mp = robust_laplacian(bumpy.vertices)
    np.testing.assert_allclose(Lp @ np.ones(n), 0, atol=1e-10)
    assert Mp.sum() == pytest.approx(bumpy.area, rel=0.1)  # point-cloud area estimate


def test_laplacian_and_mass_dispatch(bumpy):
    L, M = laplacian_and_mass(bumpy)
    assert abs(L - cotan_laplacian(bumpy.vertices, bumpy.faces)).max() == 0
    with pytest.raises(ValueError, match="point cloud.*robust"):
        laplacian_and_mass(Mesh(bumpy.vertices))
    with pytest.raises(ValueError, match="mass.*lumped"):
        laplacian_and_mass(bumpy, laplacian="robust", mass="full")
    with pytest.raises(ValueError, match="laplacian.*'cotan', 'robust'"):
        laplacian_and_mass(bumpy, laplacian="uniform")
    with pytest.raises(TypeError, match="mesh"):
        laplacian_and_mass(bumpy.vertices)


def test_bad_input():
    with pytest.raises(ValueError, match="kind.*'lumped', 'full'"):
        mass_matrix(TRI, [[0, 1, 2]], kind="voronoi")
    with pytest.raises(ValueError, match="faces.*empty"):
        cotan_laplacian(TRI, np.zeros((0, 3), int))
    with pytest.raises(ValueError, match=r"faces.*\[0, 3\)"):
        cotan_laplacian(TRI, [[0, 1, 5]])
    with pytest.raises(ValueError, match="vertices.*NaN"):
        mass_matrix(np.array([[np.nan, 0, 0], [1, 0, 0], [0, 1, 0]]), [[0, 1, 2]])
    with pytest.raises(ValueError, match="mollify_factor"):
        robust_laplacian(TRI, [[0, 1, 2]], mollify_factor=-1.0)


def test_robust_laplacian_of_a_small_cloud_uses_every_other_point():
    """A cloud of 30 points or fewer failed by default (30 neighbours asked of n - 1 < 30):
    the default neighbourhood is now n - 1 there; an explicit one is still checked."""
    pytest.importorskip("robust_laplacian")
    pts = np.random.default_rng(0).standard_normal((20, 3))
    L, M = robust_laplacian(pts)
    assert L.shape == (20, 20) and np.all(M.diagonal() > 0)
    np.testing.assert_allclose(L.sum(axis=1), 0.0, atol=1e-10)
    L19, _ = robust_laplacian(pts, n_neighbors=19)
    np.testing.assert_allclose(L.toarray(), L19.toarray())
    with pytest.raises(ValueError, match="`n_neighbors` must be <= 19"):
        robust_laplacian(pts, n_neighbors=30)
    from geofmap.spectral import laplacian_basis

    basis = laplacian_basis(Mesh(pts), 5, laplacian="robust")
    assert basis.k == 5


# A good triangle plus one degenerate one: exactly collinear, a repeated index, coincident
# vertices, and collinear up to rounding (|e1 x e2| ~ 3e-17: cotangents ~1e16 before the check).
_DEGENERATE = [
    (np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0]]), [[0, 1, 2], [0, 1, 3]]),
    (TRI, [[0, 1, 2], [0, 1, 1]]),
    (np.vstack([TRI, TRI[1]]), [[0, 1, 2], [0, 1, 3]]),
    (np.array([[0.0, 0, 0], [0.1, 0.2, 0.3], [0.3, 0.6, 0.9], [1, 0, 0]]), [[0, 1, 3], [0, 1, 2]]),
]


@pytest.mark.parametrize("vertices,faces", _DEGENERATE)
def test_degenerate_triangles_are_refused(vertices, faces):
    """Zero-area triangles gave inf/NaN (or ~1e16 rounding-noise) cotangents and gradients
    silently; they now raise, naming `faces` and the face, as Mesh does."""
    with pytest.raises(ValueError, match=r"`faces` has 1 degenerate triangle\(s\) of zero area \(first: face 1 = "):
        cotan_laplacian(vertices, faces)
    with pytest.raises(ValueError, match=r"`faces` has 1 degenerate triangle\(s\) of zero area \(first: face 1 = "):
        gradient_operator(vertices, faces)
    with pytest.raises(ValueError, match="zero area"):
        Mesh(vertices, faces)  # the same triangles Mesh refuses
    M = mass_matrix(vertices, faces)  # a zero-area triangle adds nothing to the mass: still well defined
    good = face_areas(vertices, np.asarray(faces[:1])).sum()
    assert np.all(np.isfinite(M.data)) and M.sum() == pytest.approx(good, rel=1e-12)


def test_thin_triangle_that_mesh_accepts_is_kept():
    """An isosceles needle (base 1, height h) that Mesh accepts keeps its analytic cotangents:
    cot = 1 / (2h) at the base, -(1 / (4h) - h) at the apex."""
    h = 1e-13
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0.5, h, 0]])
    Mesh(V, [[0, 1, 2]])  # accepted
    cb, ca = 1 / (2 * h), -(1 / (4 * h) - h)
    w01, w02, w12 = -ca / 2, -cb / 2, -cb / 2  # edge weights -cot(opposite angle) / 2
    expected = np.array([[-w01 - w02, w01, w02], [w01, -w01 - w12, w12], [w02, w12, -w02 - w12]])
    np.testing.assert_allclose(cotan_laplacian(V, [[0, 1, 2]]).toarray(), expected, rtol=1e-9)
    G = gradient_operator(V, [[0, 1, 2]]).toarray()
    # gradient of the hat function of the apex: (0, 1/h, 0)
    np.testing.assert_allclose(G[:, 2], [0.0, 1 / h, 0.0], rtol=1e-9, atol=1e-3)


def test_point_cloud_robust_laplacian_needs_three_neighbours():
    """robust-laplacian with 2 neighbours fails inside geometry-central (an opaque
    RuntimeError) or, seen once, returns rows that do not sum to 0: refused, as are clouds
    of fewer than 4 points, for which the default used to be 2."""
    pytest.importorskip("robust_laplacian")
    pts = np.random.default_rng(0).standard_normal((8, 3))
    with pytest.raises(ValueError, match="`n_neighbors` must be >= 3, got 2"):
        robust_laplacian(pts, n_neighbors=2)
    for n in (1, 2, 3):
        with pytest.raises(ValueError, match=r"`vertices` must hold at least 4 points"):
            robust_laplacian(pts[:n])
    L, M = robust_laplacian(pts[:4])  # 4 points: 3 neighbours each
    np.testing.assert_allclose(L.sum(axis=1), 0.0, atol=1e-12)
    assert np.all(M.diagonal() > 0)


@pytest.mark.parametrize("value", [None, "1e-5", True])
def test_mollify_factor_type(value):
    with pytest.raises(TypeError, match="`mollify_factor` must be a float"):
        robust_laplacian(TRI, [[0, 1, 2]], mollify_factor=value)
