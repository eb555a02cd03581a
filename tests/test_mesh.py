import numpy as np
import pytest

from geofmap import Mesh
from geofmap.mesh import face_areas, face_normals, farthest_point_sampling

TRI = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])


def test_single_triangle_area_and_normal():
    m = Mesh(TRI, [[0, 1, 2]])
    assert m.area == pytest.approx(0.5, abs=1e-15)
    np.testing.assert_allclose(face_normals(m.vertices, m.faces), [[0, 0, 1]])
    np.testing.assert_allclose(face_areas(m.vertices, m.faces), [0.5])
    assert (m.n_vertices, m.n_faces, m.is_point_cloud) == (3, 1, False)


def test_sphere_area_approaches_4pi(sphere642):
    # inscribed polyhedron: area below 4 pi, within 1% at 642 vertices
    assert 0.99 * 4 * np.pi < sphere642.area < 4 * np.pi


def test_arrays_are_read_only_copies():
    v = TRI.copy()
    m = Mesh(v, [[0, 1, 2]])
    v[0, 0] = 99.0
    assert m.vertices[0, 0] == 0.0
    with pytest.raises(ValueError):
        m.vertices[0, 0] = 1.0
    with pytest.raises(ValueError):
        m.faces[0, 0] = 1
    with pytest.raises(AttributeError):
        m.vertices = v
    assert m.vertices.dtype == np.float64 and m.faces.dtype == np.intp


def test_point_cloud():
    m = Mesh(np.random.default_rng(0).standard_normal((10, 3)))
    assert m.is_point_cloud and m.n_faces == 0 and m.area == 0.0
    assert Mesh(TRI, np.zeros((0, 3), int)).is_point_cloud


@pytest.mark.parametrize(
    "vertices, faces, match",
    [
        (np.zeros((0, 3)), None, "vertices.*empty"),
        (np.zeros((3, 2)), None, r"vertices.*\(n, 3\)"),
        (np.zeros(3), None, "vertices.*2-D"),
        (np.array([[0.0, 0, np.nan], [1, 0, 0], [0, 1, 0]]), [[0, 1, 2]], "vertices.*NaN"),
        (np.array([[0.0, 0, np.inf], [1, 0, 0], [0, 1, 0]]), [[0, 1, 2]], "vertices.*inf"),
        (TRI, [[0, 1, 3]], r"faces.*\[0, 3\)"),
        (TRI, [[-1, 1, 2]], r"faces.*\[0, 3\)"),
        (TRI, [[0, 1]], r"faces.*\(m, 3\)"),
        (TRI, [[0, 1, 1]], "faces.*zero area"),
        (np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]]), [[0, 1, 2]], "faces.*zero area"),
        (np.vstack([TRI, [[5.0, 5, 5]]]), [[0, 1, 2]], "vertices.*referenced by no face"),
    ],
)
def test_bad_input_names_the_argument(vertices, faces, match):
    with pytest.raises(ValueError, match=match):
        Mesh(vertices, faces)


def test_bad_types():
    with pytest.raises(TypeError, match="vertices"):
        Mesh("not an array", None)
    with pytest.raises(TypeError, match="faces.*integer"):
        Mesh(TRI, [[0.5, 1, 2]])
    with pytest.raises(TypeError, match="vertices.*real"):
        Mesh(TRI.astype(complex), [[0, 1, 2]])


def test_float_faces_with_integer_values_are_accepted():
    m = Mesh(TRI, np.array([[0.0, 1.0, 2.0]]))
    assert m.faces.dtype == np.intp


def test_farthest_point_sampling_against_brute_force(rng):
    pts = rng.standard_normal((200, 3))
    got = farthest_point_sampling(pts, 20, start=5)
    # brute force: at each step the point maximising the distance to the chosen set
    chosen = [5]
    for _ in range(19):
        d = np.min(np.linalg.norm(pts[:, None] - pts[chosen][None], axis=2), axis=1)
        chosen.append(int(d.argmax()))
    assert got.tolist() == chosen
    assert len(set(got.tolist())) == 20
    with pytest.raises(ValueError, match="n_samples"):
        farthest_point_sampling(pts, 201)
    with pytest.raises(ValueError, match="start"):
        farthest_point_sampling(pts, 3, start=200)


def test_farthest_point_sampling_is_distinct_with_duplicate_points():
    """Duplicated vertices (a Mesh allows them) leave only zero distances at the end: the
    samples stay distinct (they repeated the first before), the lowest unpicked index first."""
    assert farthest_point_sampling(np.array([[0.0, 0, 0], [0, 0, 0], [1, 0, 0]]), 3).tolist() == [0, 2, 1]
    assert farthest_point_sampling(np.array([[0.0, 0, 0], [1, 0, 0], [1, 0, 0], [2, 0, 0]]), 4).tolist() == [0, 3, 1, 2]
    same = np.zeros((6, 3))
    assert sorted(farthest_point_sampling(same, 6, start=4).tolist()) == list(range(6))
