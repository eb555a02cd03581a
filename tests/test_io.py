import os

import numpy as np
import pytest

from geofmap import Mesh
from geofmap.io import atomic_write, load_mesh, save_mesh
from geofmap.shapes import bumpy_shape


@pytest.mark.parametrize("suffix", [".off", ".obj", ".ply"])
def test_round_trip_preserves_order_and_precision(tmp_path, suffix):
    rng = np.random.default_rng(0)
    m = bumpy_shape(2)
    # non-round coordinates, so a lossy writer would show
    m = Mesh(m.vertices + 1e-9 * rng.standard_normal(m.vertices.shape), m.faces)
    path = save_mesh(m, tmp_path / f"shape{suffix}")
    back = load_mesh(path)
    np.testing.assert_array_equal(back.vertices, m.vertices)  # full float64 round trip
    np.testing.assert_array_equal(back.faces, m.faces)


@pytest.mark.parametrize("suffix", [".off", ".ply"])
def test_point_cloud_round_trip(tmp_path, suffix):
    pts = np.random.default_rng(1).standard_normal((50, 3))
    back = load_mesh(save_mesh(Mesh(pts), tmp_path / f"cloud{suffix}"))
    assert back.is_point_cloud
    np.testing.assert_array_equal(back.vertices, pts)


def test_real_mesh_loads_in_file_order(faust_mesh):
    from tests.conftest import data_path

    path = data_path("FAUST_r", "shapes", "tr_reg_000.off")
    lines = path.read_text().split("\n")
    n, m, _ = map(int, lines[1].split())
    first = np.array(lines[2].split(), dtype=float)
    np.testing.assert_array_equal(faust_mesh.vertices[0], first)
    assert (faust_mesh.n_vertices, faust_mesh.n_faces) == (n, m)


def test_bad_paths(tmp_path):
    with pytest.raises(FileNotFoundError, match="path"):
        load_mesh(tmp_path / "missing.off")
    with pytest.raises(ValueError, match="path.*must end in"):
        load_mesh(tmp_path / "mesh.stl")
    with pytest.raises(ValueError, match="path.*must end in"):
        save_mesh(bumpy_shape(1), tmp_path / "mesh.xyz")
    with pytest.raises(TypeError, match="mesh"):
        save_mesh(np.zeros((3, 3)), tmp_path / "mesh.off")


def test_atomic_write_leaves_existing_file_on_error(tmp_path):
    target = tmp_path / "keep.txt"
    target.write_text("original")

    def failing(fh):
        fh.write(b"partial")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        atomic_write(target, failing)
    assert target.read_text() == "original"
    assert os.listdir(tmp_path) == ["keep.txt"]  # no temporary file left behind


def test_atomic_write_file_mode(tmp_path):
    import os
    import stat

    from geofmap.io import atomic_write

    new = atomic_write(tmp_path / "new.txt", lambda fh: fh.write(b"x"))
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(new.stat().st_mode) == 0o666 & ~umask  # not mkstemp's 0600
    old = tmp_path / "old.txt"
    old.write_bytes(b"a")
    old.chmod(0o640)
    atomic_write(old, lambda fh: fh.write(b"b"))
    assert stat.S_IMODE(old.stat().st_mode) == 0o640 and old.read_bytes() == b"b"


# ---- the OFF and OBJ readers (trimesh 5.2.5 misread every case marked "was") ----------------

_SQUARE = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0]])


def _load_text(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return load_mesh(path)


@pytest.mark.parametrize("name, text", [
    # was: a point cloud (a full-line comment before the faces)
    ("m.off", "OFF\n5 3 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n2 0 0\n# faces\n3 0 1 2\n3 0 2 3\n3 1 4 2\n"),
    # was: wrong coordinates and a point cloud (comments after values)
    ("m.off", "OFF # header\n5 3 0\n0 0 0 # v0\n1 0 0\n1 1 0\n0 1 0\n2 0 0\n3 0 1 2 # f0\n3 0 2 3\n3 1 4 2\n"),
    # was: a misleading error (a comment before the vertices)
    ("m.off", "# made by hand\nOFF\n5 3 0\n# vertices\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n2 0 0\n3 0 1 2\n3 0 2 3\n3 1 4 2\n"),
    ("m.off", "OFF 5 3 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n2 0 0\n3 0 1 2\n3 0 2 3\n3 1 4 2\n"),  # counts on the header line
    ("m.off", "5 3 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n2 0 0\n3 0 1 2\n3 0 2 3\n3 1 4 2\n"),  # no header keyword
    ("m.off", "off\r\n5 3 0\r\n\r\n0 0 0\r\n1 0 0\r\n1 1 0\r\n0 1 0\r\n2 0 0\r\n3 0 1 2\r\n3 0 2 3\r\n3 1 4 2\r\n"),
    # colours, normals, face colours: ignored
    ("m.off", "COFF\n5 3 0\n0 0 0 255 0 0 255\n1 0 0 1 1 1 1\n1 1 0 0 0 0 1\n0 1 0 0 0 0 1\n2 0 0 0 0 0 1\n"
        "3 0 1 2 1 0 0\n3 0 2 3\n3 1 4 2 0.5 0.5 0.5\n"),
    ("m.off", "NOFF\n5 3 0\n0 0 0 0 0 1\n1 0 0 0 0 1\n1 1 0 0 0 1\n0 1 0 0 0 1\n2 0 0 0 0 1\n3 0 1 2\n3 0 2 3\n3 1 4 2\n"),
    # was: area x4 (the homogeneous coordinate ignored)
    ("m.off", "4OFF\n5 3 0\n0 0 0 2\n2 0 0 2\n2 2 0 2\n0 2 0 2\n4 0 0 2\n3 0 1 2\n3 0 2 3\n3 1 4 2\n"),
    ("m.off", "nOFF\n3\n5 3 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n2 0 0\n3 0 1 2\n3 0 2 3\n3 1 4 2\n"),
    # was: faces reordered (triangles first, then split quads); a quad fans from its first vertex
    ("m.off", "OFF\n5 2 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n2 0 0\n4 0 1 2 3\n3 1 4 2\n"),
    ("m.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0 0\nf 1 2 3\nf 1 3 4\nf 2 5 3\n"),
    ("m.obj", "# obj\nv 0 0 0 1\nv 1 0 0\nv 1 1 0 # corner\nv 0 1 0\nv 2 0 0\nvt 0 0\nvn 0 0 1\n"
        "usemtl a\nf 1/1/1 2/1/1 3/1/1\nusemtl b\ng part\nf 1//1 3//1 4//1\ns off\nf 2/1 5/1 3/1\n"),  # was: "a scene of 2"
    # was: wrong faces (negative indices counted from the end of the file, not from the last vertex read)
    ("m.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nf -3 -2 -1\nv 0 1 0\nf -4 -2 -1\nv 2 0 0\nf 2 -1 3\n"),
    ("m.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0 0\nf 1 2 3 4\nf 2 5 3\n"),  # a quad, fanned in place
])
def test_off_and_obj_variants_read_as_the_same_mesh(tmp_path, name, text):
    m = _load_text(tmp_path, name, text)
    np.testing.assert_array_equal(m.vertices, _SQUARE)
    np.testing.assert_array_equal(m.faces, [[0, 1, 2], [0, 2, 3], [1, 4, 2]])


@pytest.mark.parametrize("name, text, match", [
    ("a.off", "OFF\n5 3 0\n0 0 0\n1 0 0\n", r"line 4\): the file ends after 2 of the 5 vertex and 3 face lines"),
    ("b.off", "OFF\n3 1 0\n0 0 0\n1 x 0\n0 1 0\n3 0 1 2\n", r"line 4\): vertex 1 is not numeric"),
    ("c.off", "OFF\n3 1 0\n0 0 0\n1 0\n0 1 0\n3 0 1 2\n", r"line 4\): vertex 1 has 2 values, expected at least 3"),
    ("d.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1\n", r"line 6\): face 0 must list at least 3 vertex indices"),
    ("e.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 1.5\n", r"line 6\): face 0 is not a list of integer"),
    ("f.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n", r"face indices in \[0, 3\] for 3 vertices"),
    ("g.off", "OFF BINARY\n", "binary OFF is not supported"),
    ("h.off", "XOFF\n3 1 0\n", "unknown OFF header 'XOFF'"),
    ("i.off", "OFF\n", "the header ends before the vertex and face counts"),
    ("j.off", "OFF\nthree 1 0\n", r"line 2\): expected the vertex and face counts"),
    ("k.off", "nOFF\n2\n3 1 0\n0 0\n1 0\n0 1\n3 0 1 2\n", "3-D vertices, got dimension 2"),
    ("l.off", "# only a comment\n", "holds no vertices"),
    ("m.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", r"line 4\): OBJ indices start at 1"),
    ("n.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n", r"line 4\): face index 'x' is not an integer"),
    ("o.obj", "v 0 0\n", r"line 1\): a vertex needs 3 coordinates"),
    ("p.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n", r"line 4\): a face needs at least 3 vertices"),
    ("q.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -4\n", r"face indices in \[-1, 1\] for 3 vertices"),
    ("r.obj", "vt 0 0\n", "holds no vertices"),
])
def test_bad_off_and_obj_files_name_the_path_and_line(tmp_path, name, text, match):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(ValueError, match=f"`path`.*{match}"):
        load_mesh(path)


def test_off_reader_matches_trimesh_on_the_benchmark_shapes():
    """On the benchmark files (plain triangle OFF, no comments) the reader gives trimesh's
    arrays, bit for bit: a few shapes of each dataset."""
    import trimesh

    from tests.conftest import data_path

    for name in ("FAUST_r", "SMAL_r", "TOSCA_r", "SCAPE"):
        files = sorted(data_path(name).rglob("*.off"))[:3]
        assert files, name
        for f in files:
            m, t = load_mesh(f), trimesh.load(f, process=False, maintain_order=True)
            np.testing.assert_array_equal(m.vertices, np.asarray(t.vertices))
            np.testing.assert_array_equal(m.faces, np.asarray(t.faces))


def test_atomic_write_through_a_symlink_replaces_the_target_and_keeps_the_link(tmp_path):
    target = tmp_path / "data" / "real.txt"
    target.parent.mkdir()
    target.write_text("old")
    link = tmp_path / "link.txt"
    link.symlink_to(target)
    atomic_write(link, lambda fh: fh.write(b"new"))
    assert link.is_symlink() and target.read_text() == "new" and link.read_text() == "new"
    assert sorted(p.name for p in target.parent.iterdir()) == ["real.txt"]  # no temporary left


def test_current_umask_reads_without_changing_it():
    import os

    from geofmap.io import current_umask

    old = os.umask(0o027)
    try:
        assert current_umask() == 0o027
        assert os.umask(0o027) == 0o027  # unchanged by the read
    finally:
        os.umask(old)


def test_default_cache_dir_follows_an_absolute_xdg_cache_home_only(tmp_path, monkeypatch):
    """XDG base directory rule: an absolute XDG_CACHE_HOME is used; unset, empty or relative
    falls back to ~/.cache. Nothing is created."""
    from geofmap.io import default_cache_dir

    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert default_cache_dir() == tmp_path / "xdg" / "geofmap"
    for value in ("", "relative/cache"):
        monkeypatch.setenv("XDG_CACHE_HOME", value)
        assert default_cache_dir() == tmp_path / "home" / ".cache" / "geofmap"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert default_cache_dir() == tmp_path / "home" / ".cache" / "geofmap"
    assert not (tmp_path / "home").exists() and not (tmp_path / "xdg").exists()
