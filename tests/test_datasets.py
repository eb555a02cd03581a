from dataclasses import replace

import numpy as np
import pytest

from geofmap import datasets, io
from geofmap.datasets import read_vts
from geofmap.shapes import demo_pair, icosphere
from tests.conftest import data_path


@pytest.mark.parametrize(
    "name, n_shapes, splits, n_unordered, n_file, n_template",
    [
        ("FAUST_r", 100, {"train": 80, "test": 20}, 190, 300, 5000),
        ("SMAL_r", 49, {"train": 32, "test": 17}, 136, None, 3889),
        ("TOSCA_r", 76, {"test": 76}, None, 284, 5000),
        ("SCAPE", 71, {"train": 51, "test": 20}, 190, None, None),
    ],
)
def test_real_layouts(name, n_shapes, splits, n_unordered, n_file, n_template):
    d = datasets.load_dataset(name, data_path(name))
    assert len(d.names) == n_shapes
    assert {k: len(v) for k, v in d.splits.items()} == splits
    if n_unordered is not None:
        assert len(d.pairs("test", "unordered")) == n_unordered
        assert len(d.pairs("test", "ordered")) == 2 * n_unordered
    if n_file is not None:
        pairs = d.pairs("test", "file")
        assert len(pairs) == n_file and all(a in d.shape_paths and b in d.shape_paths for a, b in pairs)
        assert all(a != b for a, b in d.pairs("test", "ordered"))  # no self pairs (docs/evaluation.md)
    a, b = d.pairs("test", "file" if n_file else "unordered")[0]
    v1, v2 = d.ground_truth(a, b)
    assert v1.shape == v2.shape
    if n_template:
        assert v1.shape == (n_template,)
    assert v1.min() >= 0 and v1.max() < d.mesh(a).n_vertices


def test_faust_split_and_vts_semantics():
    d = datasets.faust_r(data_path("FAUST_r"))
    assert d.split("test")[0] == "tr_reg_080" and d.split("train")[-1] == "tr_reg_079"
    raw = np.loadtxt(d.vts_paths["tr_reg_080"], dtype=int)
    np.testing.assert_array_equal(d.vts("tr_reg_080"), raw - 1)  # 1-based on disk, 0-based here
    assert d.has_symmetry
    sym = d.vts("tr_reg_080", symmetric=True)
    assert sym.shape == (5000,) and not np.array_equal(sym, d.vts("tr_reg_080"))


def test_tosca_pairs_stay_within_class():
    d = datasets.tosca_r(data_path("TOSCA_r"))
    for protocol in ("unordered", "file"):
        for a, b in d.pairs("test", protocol):
            assert d.classes[a] == d.classes[b]
    assert set(d.classes.values()) == {"cat", "centaur", "david", "dog", "horse", "michael", "victoria", "wolf"}


def test_scape_identity_ground_truth():
    d = datasets.scape(data_path("SCAPE"))
    v1, v2 = d.ground_truth("mesh052", "mesh053")
    np.testing.assert_array_equal(v1, np.arange(12500))
    np.testing.assert_array_equal(v1, v2)
    assert "mesh051" not in d.names


@pytest.fixture
def user_folder(tmp_path):
    shapes, corres = tmp_path / "shapes", tmp_path / "corres"
    shapes.mkdir()
    corres.mkdir()
    m1, m2, gt = demo_pair(2, bend=0.0)
    io.save_mesh(m1, shapes / "a.off")
    io.save_mesh(m2, shapes / "b.off")
    io.save_mesh(icosphere(1), shapes / "c.off")
    template = np.arange(0, m1.n_vertices, 3)  # template point i = vertex 3i of a
    inv = np.argsort(gt)  # vertex j of a is vertex inv[j] of b
    np.savetxt(corres / "a.vts", template + 1, fmt="%d")
    np.savetxt(corres / "b.vts", inv[template] + 1, fmt="%d")
    np.savetxt(corres / "c.vts", np.ones(template.size, dtype=int), fmt="%d")
    (tmp_path / "pairs.txt").write_text("a\tb\nb a\n\n")
    return tmp_path, gt


def test_folder_dataset(user_folder):
    root, gt = user_folder
    d = datasets.folder(root / "shapes", root / "corres", pair_file=root / "pairs.txt", train=["c"], test=["a", "b"])
    assert d.pairs("test", "file") == [("a", "b"), ("b", "a")]
    assert d.pairs("test", "unordered") == [("a", "b")]
    v1, v2 = d.ground_truth("a", "b")
    # the ground-truth map p2p_21 = gt sends template points of b onto those of a
    np.testing.assert_array_equal(gt[v2], v1)


def test_files_rewritten_during_a_session_are_read_again(user_folder):
    import os

    root, _ = user_folder
    d = datasets.folder(root / "shapes", root / "corres")
    before_vts, before_mesh = d.vts("a"), d.mesh("c")
    assert d.vts("a") is not before_vts  # a copy: the caller cannot change the cache
    new_vts = before_vts[::-1].copy()
    np.savetxt(root / "corres" / "a.vts", new_vts + 1, fmt="%d")
    io.save_mesh(icosphere(2), root / "shapes" / "c.off")
    later = os.stat(root / "corres" / "a.vts").st_mtime_ns + 10**9  # a later stamp, whatever the clock
    os.utime(root / "corres" / "a.vts", ns=(later, later))
    os.utime(root / "shapes" / "c.off", ns=(later, later))
    np.testing.assert_array_equal(d.vts("a"), new_vts)
    assert d.mesh("c").n_vertices == icosphere(2).n_vertices != before_mesh.n_vertices
    # an untouched file still comes from the cache
    assert d.mesh("a") is d.mesh("a")


def test_missing_and_bad_files(user_folder, tmp_path):
    root, _ = user_folder
    (root / "corres" / "b.vts").unlink()
    with pytest.raises(FileNotFoundError, match="b.vts"):
        datasets.folder(root / "shapes", root / "corres")
    with pytest.raises(FileNotFoundError, match="shapes_dir.*not found"):
        datasets.folder(tmp_path / "nowhere")
    with pytest.raises(FileNotFoundError, match="FAUST_r.*expected ROOT/shapes"):
        datasets.faust_r(tmp_path / "nowhere")
    with pytest.raises(ValueError, match="`name` must be one of"):
        datasets.load_dataset("FAUST", tmp_path)


def test_extra_or_missing_faust_shapes(tmp_path):
    (tmp_path / "shapes").mkdir()
    io.save_mesh(icosphere(1), tmp_path / "shapes" / "tr_reg_000.off")
    io.save_mesh(icosphere(1), tmp_path / "shapes" / "extra.off")
    with pytest.raises(FileNotFoundError, match=r"missing \['tr_reg_001'.*unexpected \['extra'\]"):
        datasets.faust_r(tmp_path)


def test_bad_vts_files(tmp_path):
    p = tmp_path / "x.vts"
    p.write_text("1\n2\n99\n")
    with pytest.raises(ValueError, match=r"x.vts.*\[1, 10\], got \[1, 99\]"):
        read_vts(p, n_vertices=10)
    p.write_text("0\n2\n")
    with pytest.raises(ValueError, match="x.vts.*1-based"):
        read_vts(p)
    p.write_text("1\n2\n")
    with pytest.raises(ValueError, match="x.vts: expected 3 lines"):
        read_vts(p, n_template=3)
    p.write_text("1.5\n2\n")
    with pytest.raises(ValueError, match="x.vts.*integers"):
        read_vts(p)
    p.write_text("a b\n")
    with pytest.raises(ValueError, match="x.vts"):
        read_vts(p)
    with pytest.raises(FileNotFoundError, match="missing.vts"):
        read_vts(tmp_path / "missing.vts")


def test_bad_pair_lists_and_names(user_folder):
    root, _ = user_folder
    (root / "pairs.txt").write_text("a b\na zebra\n")
    d = datasets.folder(root / "shapes", root / "corres", pair_file=root / "pairs.txt")
    with pytest.raises(ValueError, match=r"pairs.txt:2: unknown shape 'zebra'"):
        d.pairs("test", "file")
    (root / "pairs.txt").write_text("a b c\n")
    with pytest.raises(ValueError, match=r"pairs.txt:1: expected two shape names"):
        d.pairs("test", "file")
    with pytest.raises(ValueError, match="`protocol` must be one of"):
        d.pairs("test", "all-pairs")
    with pytest.raises(ValueError, match="`split` must be one of"):
        d.pairs("validation")
    with pytest.raises(ValueError, match="unknown shape 'zz'"):
        d.mesh("zz")
    with pytest.raises(ValueError, match="no symmetric ground truth"):
        d.vts("a", symmetric=True)
    with pytest.raises(ValueError, match="`test` names shapes not in"):
        datasets.folder(root / "shapes", root / "corres", test=["a", "q"])


def test_scape_fixed_template_subset():
    d = datasets.scape(data_path("SCAPE"), n_template=200)
    v1, v2 = d.ground_truth("mesh052", "mesh060")
    assert v1.shape == (200,) and np.unique(v1).size == 200
    np.testing.assert_array_equal(v1, v2)  # identity: the same vertices on every mesh
    from geofmap.mesh import farthest_point_sampling

    np.testing.assert_array_equal(v1, farthest_point_sampling(d.mesh("mesh000").vertices, 200))
    # a map that is right on the template points scores 0
    from geofmap.evaluation import pair_errors

    assert pair_errors(d, "mesh052", "mesh060", np.arange(12500)).max() == 0.0
    with pytest.raises(ValueError, match="n_template"):
        datasets.scape(data_path("SCAPE"), n_template=0)


def test_turn_about_vertical_is_scipy_rotation_about_y():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(3)
    v = rng.normal(size=(50, 3)) + [1.0, 2.0, -3.0]
    for deg in (0.0, 37.0, -120.0, 180.0):
        turned = datasets.turn_about_vertical(v, deg)
        c = v.mean(0)
        np.testing.assert_allclose(turned, Rotation.from_euler("y", deg, degrees=True).apply(v - c) + c, atol=1e-12)
        np.testing.assert_allclose(turned[:, 1], v[:, 1], atol=1e-12)  # heights kept
        np.testing.assert_allclose(turned.mean(0), c, atol=1e-12)  # about the centroid
    with pytest.raises(ValueError, match="`vertices`"):
        datasets.turn_about_vertical(v[:, :2], 10.0)
    with pytest.raises(ValueError, match="`degrees`"):
        datasets.turn_about_vertical(v, float("nan"))


def test_yaw_onto_recovers_a_turn_and_matches_a_brute_force_fit():
    rng = np.random.default_rng(4)
    ref = rng.normal(size=(200, 3)) * [2.0, 1.0, 0.7]
    for deg in (0.0, 25.0, -95.0, 170.0, -179.0, 180.0, -180.0):
        turned = datasets.turn_about_vertical(ref, deg) + [5.0, -1.0, 2.0]
        yaw = datasets.yaw_onto(turned, ref)  # the turn that undoes it
        assert ((yaw + deg + 180.0) % 360.0 - 180.0) == pytest.approx(0.0, abs=1e-9)
        assert -180.0 < yaw <= 180.0
    # with noise, the closed form is the least-squares optimum of a fine grid search
    noisy = datasets.turn_about_vertical(ref, 64.0) + rng.normal(scale=0.4, size=ref.shape)
    yaw = datasets.yaw_onto(noisy, ref)
    grid = np.arange(-180.0, 180.0, 0.01)
    cost = [np.sum((datasets.turn_about_vertical(noisy, g) - noisy.mean(0) - (ref - ref.mean(0))) ** 2) for g in grid]
    assert yaw == pytest.approx(grid[int(np.argmin(cost))], abs=0.01)
    with pytest.raises(ValueError, match="`ref`"):
        datasets.yaw_onto(ref, ref[:-1])
    with pytest.raises(ValueError, match="`points`"):
        datasets.yaw_onto(ref[:, :2], ref[:, :2])
    column = np.zeros((5, 3))
    column[:, 1] = np.arange(5)
    with pytest.raises(ValueError, match="heading"):
        datasets.yaw_onto(column, column)
    bad = ref.copy()
    bad[3, 0] = np.nan
    with pytest.raises(ValueError, match="`points` must be finite"):
        datasets.yaw_onto(bad, ref)
    with pytest.raises(ValueError, match="`ref` must be finite"):
        datasets.yaw_onto(ref, bad)


def test_heading_aligned_turns_every_shape_onto_the_reference(user_folder):
    import shutil

    root, _ = user_folder
    # b2: b (a rigid, shuffled copy of a, moved by demo_pair) turned by a further 70 degrees, in a new file
    b = io.load_mesh(root / "shapes" / "b.off")
    io.save_mesh(type(b)(datasets.turn_about_vertical(b.vertices, 70.0) + [0.3, 0.0, 0.0], b.faces),
                 root / "shapes" / "b2.off")
    shutil.copy(root / "corres" / "b.vts", root / "corres" / "b2.vts")
    d = datasets.folder(root / "shapes", root / "corres", train=["c"], test=["a", "b", "b2"])
    a_pts, b_pts, b2_pts = (d.mesh(n).vertices[d.vts(n)] for n in ("a", "b", "b2"))
    assert datasets.yaw_onto(b2_pts, a_pts) == pytest.approx(datasets.yaw_onto(b_pts, a_pts) - 70.0, abs=1e-6)
    al = datasets.heading_aligned(d, "a")
    assert al.turns["a"] == pytest.approx(0.0, abs=1e-9)
    assert al.turns["b2"] == pytest.approx(al.turns["b"] - 70.0, abs=1e-6) and abs(al.turns["b2"]) > 60.0
    assert d.turns == {} and al.names == d.names and al.splits == d.splits
    np.testing.assert_array_equal(al.vts("b2"), d.vts("b2"))  # the ground truth is unchanged
    turned = al.mesh("b2")
    np.testing.assert_allclose(turned.vertices, datasets.turn_about_vertical(d.mesh("b2").vertices, al.turns["b2"]))
    assert al.mesh("b2") is turned and not turned.vertices.flags.writeable  # turned once, shared read-only
    other = replace(al, turns={**al.turns, "b2": al.turns["b2"] + 10.0})
    np.testing.assert_allclose(other.mesh("b2").vertices, datasets.turn_about_vertical(turned.vertices, 10.0),
                               atol=1e-12)
    np.testing.assert_array_equal(turned.faces, d.mesh("b2").faces)
    np.testing.assert_array_equal(al.template_points("b2"), turned.vertices[al.vts("b2")])
    np.testing.assert_array_equal(d.template_points("b2"), b2_pts)
    # b and b2 come out facing the same way: b2's extra turn is undone
    np.testing.assert_allclose(turned.vertices[al.vts("b2")] - turned.vertices.mean(0),
                               al.mesh("b").vertices[al.vts("b")] - al.mesh("b").vertices.mean(0), atol=1e-9)
    assert datasets.yaw_onto(turned.vertices[al.vts("b2")], a_pts) == pytest.approx(0.0, abs=1e-9)

    # no other turn about y brings it closer to the reference (b is also tilted: not to zero)
    def rms(p):
        return np.sqrt(np.mean(np.sum((p - p.mean(0) - (a_pts - a_pts.mean(0))) ** 2, axis=1)))

    best = rms(turned.vertices[al.vts("b2")])
    assert best < rms(b2_pts)
    assert all(best <= rms(datasets.turn_about_vertical(b2_pts, g)) for g in np.arange(-180.0, 180.0, 5.0))
    with pytest.raises(ValueError, match="`reference`"):
        datasets.heading_aligned(d, "zebra")
    with pytest.raises(ValueError, match="`collection`.*already turned"):
        datasets.heading_aligned(al, "a")
    # identity ground truth on shapes of different sizes: no correspondence to fit
    with pytest.raises(ValueError, match="'c' has 42 template points and the `reference` 'a' 162"):
        datasets.heading_aligned(datasets.folder(root / "shapes"), "a")


def test_smal_r_turned_onto_one_heading_faces_one_way():
    """SMAL_r's animals face every way about the vertical (their yaws onto cow2 cover about 270
    degrees of the circle); turned by heading_aligned, every two of the 49 face within 20
    degrees of each other: one consistent heading, not a fit to cow2 alone."""
    d = datasets.load_dataset("SMAL_r", data_path("SMAL_r"))
    al = datasets.heading_aligned(d, "cow2")
    turns = np.sort([al.turns[n] % 360.0 for n in al.names])
    gaps = np.diff(np.r_[turns, turns[0] + 360.0])
    assert 360.0 - gaps.max() == pytest.approx(270.0, abs=5.0)  # the arc the headings cover
    pts = {n: al.mesh(n).vertices[al.vts(n)] for n in al.names}
    worst = max(abs(datasets.yaw_onto(pts[a], pts[b])) for a in al.names for b in al.names)
    assert worst < 20.0


def test_evaluation_md_ordered_note_is_faust_r():
    """docs/evaluation.md: FAUST_r's test split counted with self pairs is 400 ordered pairs,
    ours 380."""
    from pathlib import Path

    d = datasets.load_dataset("FAUST_r", data_path("FAUST_r"))
    n = len(d.splits["test"])
    flat = " ".join((Path(__file__).resolve().parents[1] / "docs" / "evaluation.md").read_text().split())
    assert (f'"{n * n} ordered pairs" on FAUST_r\'s {n} test shapes against our '
            f'{len(d.pairs("test", "ordered"))}') in flat


def test_folder_refuses_overlapping_or_repeated_split_members(user_folder):
    """A shape in both ``train`` and ``test`` (a leak), or listed twice in a split (a self
    pair in ``pairs``), is refused, naming the argument."""
    root, _ = user_folder
    with pytest.raises(ValueError, match=r"`train` and `test` share shapes: \['b'\]"):
        datasets.folder(root / "shapes", root / "corres", train=["a", "b"], test=["b", "c"])
    with pytest.raises(ValueError, match=r"`test` names shapes more than once: \['a'\]"):
        datasets.folder(root / "shapes", root / "corres", test=["a", "a", "b"])
    with pytest.raises(TypeError, match="`test` must be a sequence of shape names"):
        datasets.folder(root / "shapes", root / "corres", test="ab")


def test_ground_truth_of_unequal_lengths_is_refused(user_folder):
    """Identity ground truth between meshes of different sizes, or ``.vts`` files of different
    lengths, pair no template points: refused with both shapes named, not returned as two
    arrays of different lengths."""
    root, _ = user_folder
    d = datasets.folder(root / "shapes")  # identity ground truth; c has 42 vertices, a 162
    with pytest.raises(ValueError, match=r"'a' has 162 template points and 'c' 42"):
        d.ground_truth("a", "c")
    assert d.ground_truth("a", "b")[0].shape == (162,)
    np.savetxt(root / "corres" / "c.vts", np.ones(5, dtype=int), fmt="%d")
    d = datasets.folder(root / "shapes", root / "corres")
    with pytest.raises(ValueError, match=r"'a' has \d+ template points and 'c' 5"):
        d.ground_truth("a", "c")


def test_two_mesh_files_of_one_shape_name_are_refused(user_folder):
    root, _ = user_folder
    io.save_mesh(icosphere(1), root / "shapes" / "a.obj")
    with pytest.raises(ValueError, match=r"two mesh files for shape 'a'.*a\.obj.*a\.off"):
        datasets.folder(root / "shapes", root / "corres")


def test_scape_with_missing_meshes_is_refused(tmp_path):
    """A partial SCAPE copy would silently shrink the splits: refused, naming what is missing."""
    (tmp_path / "shapes").mkdir()
    mesh = icosphere(1)
    for i in range(72):
        if i not in (51, 60):
            io.save_mesh(mesh, tmp_path / "shapes" / f"mesh{i:03d}.off")
    with pytest.raises(FileNotFoundError, match=r"SCAPE at .*missing \['mesh060'\]"):
        datasets.scape(tmp_path)
    io.save_mesh(mesh, tmp_path / "shapes" / "mesh060.off")
    d = datasets.scape(tmp_path)
    assert len(d.split("train")) == 51 and len(d.split("test")) == 20
    io.save_mesh(mesh, tmp_path / "shapes" / "mesh072.off")
    with pytest.raises(FileNotFoundError, match=r"unexpected \['mesh072'\]"):
        datasets.scape(tmp_path)


def test_real_ground_truth_is_one_based_and_agrees_between_shapes():
    """On the stored files: line i of two shapes' .vts is the same template point. Read 0-based
    (``raw - 1``) the template points of two FAUST_r shapes (same template, both near-rigid
    bodies) and two SMAL_r animals lie far closer after a rigid fit than read one off."""
    for name, (a, b) in (("FAUST_r", ("tr_reg_080", "tr_reg_081")), ("SMAL_r", ("cow2", "Davis_cow_00000"))):
        d = datasets.load_dataset(name, data_path(name))
        v1, v2 = d.ground_truth(a, b)
        p, q = d.mesh(a).vertices, d.mesh(b).vertices

        def fit(i1, i2, p=p, q=q):
            x, y = p[i1] - p[i1].mean(0), q[i2] - q[i2].mean(0)
            u, _, vt = np.linalg.svd(x.T @ y)
            return np.linalg.norm(x @ (u @ vt) - y, axis=1).mean()

        right = fit(v1, v2)
        shifted = fit(np.clip(v1 + 1, 0, len(p) - 1), np.clip(v2 + 1, 0, len(q) - 1))
        assert right < 0.75 * shifted
        raw = np.loadtxt(d.vts_paths[a], dtype=int)
        np.testing.assert_array_equal(v1, raw - 1)
