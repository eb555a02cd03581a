import numpy as np
import pytest

from geofmap import Mesh
from geofmap.evaluation import error_curve
from geofmap.shapes import demo_pair

pytest.importorskip("matplotlib")
from matplotlib.image import imread  # noqa: E402


def _not_blank(path, shape=None):
    img = imread(path)
    if shape is not None:
        assert img.shape[:2] == shape
    assert img[..., :3].std() > 0.02  # a blank (single-colour) picture has zero variance
    return img


@pytest.fixture(scope="module")
def pair():
    return demo_pair(2, bend=0.1)


def test_render_correspondence_offscreen(tmp_path, pair):
    pytest.importorskip("pyvista")
    from geofmap.viz import render_correspondence

    m1, m2, gt = pair
    out = render_correspondence(m1, m2, gt, tmp_path / "corr.png", window_size=(400, 200))
    img = _not_blank(out, (200, 400))
    # the two halves show the same colours when the map is the ground truth of a near-copy
    left, right = img[:, :200, :3], img[:, 200:, :3]
    assert abs(left.mean() - right.mean()) < 0.05
    assert [p.name for p in tmp_path.iterdir()] == ["corr.png"]  # no temporary file left


def test_render_point_cloud_and_bad_input(tmp_path, pair):
    pytest.importorskip("pyvista")
    from geofmap.viz import render_correspondence

    m1, m2, gt = pair
    render_correspondence(Mesh(m1.vertices), m2, gt, tmp_path / "cloud.png", window_size=(200, 100))
    _not_blank(tmp_path / "cloud.png", (100, 200))
    with pytest.raises(ValueError, match="p2p_21"):
        render_correspondence(m1, m2, gt[:-1], tmp_path / "x.png")
    with pytest.raises(ValueError, match="path.*png"):
        render_correspondence(m1, m2, gt, tmp_path / "x.jpg")
    with pytest.raises(ValueError, match="colors1"):
        render_correspondence(m1, m2, gt, tmp_path / "x.png", colors1=np.zeros((3, 3)))


def test_plot_fmap_and_curves(tmp_path, rng):
    from geofmap.viz import plot_error_curves, plot_fmap

    plot_fmap(rng.standard_normal((30, 20)), tmp_path / "fmap.png")
    _not_blank(tmp_path / "fmap.png")
    curves = {"a": error_curve(rng.uniform(0, 0.1, 500)), "b": np.stack(error_curve(rng.uniform(0, 0.2, 500)), 1)}
    plot_error_curves(curves, tmp_path / "curves.png")
    _not_blank(tmp_path / "curves.png")
    with pytest.raises(ValueError, match="curves"):
        plot_error_curves({})
    with pytest.raises(ValueError, match="fmap_12"):
        plot_fmap(np.zeros(3))


@pytest.mark.parametrize("n_curves, outside", [(2, False), (8, True)])
def test_plot_error_curves_legend_hides_no_curve(rng, n_curves, outside):
    import matplotlib.pyplot as plt

    from geofmap.viz import plot_error_curves

    curves = {f"row {i}": error_curve(rng.uniform(0, 0.1 + 0.02 * i, 400)) for i in range(n_curves)}
    fig = plot_error_curves(curves)
    fig.canvas.draw()
    ax = fig.axes[0]
    legend = ax.get_legend().get_window_extent()
    axes = ax.get_window_extent()
    assert len(ax.get_legend().get_texts()) == n_curves
    if outside:  # many rows: the legend sits right of the axes, clear of every curve
        assert legend.x0 > axes.x1 and legend.x1 <= fig.bbox.width  # and not clipped
    else:  # few rows: inside, in the lower right that cumulative curves leave empty
        assert axes.x0 < legend.x0 and legend.x1 <= axes.x1 and legend.y0 < axes.y0 + 0.5 * axes.height
    plt.close(fig)


def test_render_scalar_fields(tmp_path, pair):
    pytest.importorskip("pyvista")
    from geofmap.viz import render_scalar_fields

    m1, m2, gt = pair
    f1 = m1.vertices[:, 1]
    out = render_scalar_fields([m1, m2], [f1, f1[gt]], tmp_path / "f.png", window_size=(400, 200),
                               titles=["shape 1", "shape 2"])
    _not_blank(out, (200, 400))
    assert [p.name for p in tmp_path.iterdir()] == ["f.png"]
    with pytest.raises(ValueError, match=r"`values\[1\]`"):
        render_scalar_fields([m1, m2], [f1, f1[:-1]], tmp_path / "g.png")
    with pytest.raises(ValueError, match="same length"):
        render_scalar_fields([m1], [f1, f1], tmp_path / "g.png")
    with pytest.raises(ValueError, match="NaN"):
        render_scalar_fields([m1], [np.full(m1.n_vertices, np.nan)], tmp_path / "g.png")
    with pytest.raises(TypeError, match=r"`meshes\[0\]`"):
        render_scalar_fields([None], [f1], tmp_path / "g.png")
    assert not (tmp_path / "g.png").exists()


def test_plots_leave_no_pyplot_figure_open(rng):
    """plot_fmap and plot_error_curves in a loop kept every figure open in pyplot (a warning
    after 20, memory growing); their figures are now pyplot-free."""
    import matplotlib.pyplot as plt

    from geofmap.viz import plot_error_curves, plot_fmap

    before = len(plt.get_fignums())
    for _ in range(25):
        plot_fmap(rng.standard_normal((5, 5)))
        plot_error_curves({"a": error_curve(rng.uniform(0, 0.1, 50))})
    assert len(plt.get_fignums()) == before


def test_plot_error_curves_reads_and_checks_each_curve(rng):
    from geofmap.viz import plot_error_curves

    t, f = np.array([0.0, 0.1]), np.array([0.3, 1.0])
    for curve in ((t, f), [t, f], np.stack([t, f], 1)):  # a pair of two thresholds was read as a (t, 2) array
        x, y = plot_error_curves({"a": curve}).axes[0].lines[0].get_data()
        np.testing.assert_array_equal(x, t)
        np.testing.assert_array_equal(y, f)
    bad = [(np.linspace(0, 1, 5), "must be \\(thresholds, fractions\\) or a \\(t, 2\\) array, got shape \\(5,\\)"),
           (([0, 0.1, 0.2], [0.5, 1.0]), "must hold two 1-D arrays of one length, got shapes \\(3,\\) and \\(2,\\)"),
           (([0, 0.1], [0.5, 1.5]), "must hold finite thresholds and fractions in \\[0, 1\\]"),
           (([0, np.nan], [0.5, 1.0]), "must hold finite"),
           (((0, 1), (0, 1), (0, 1)), "must be \\(thresholds, fractions\\), got a sequence of 3")]
    for curve, match in bad:
        with pytest.raises(ValueError, match="`curves\\['a'\\]` " + match):
            plot_error_curves({"a": curve})


def test_render_scalar_fields_names_a_bad_cmap_or_titles(tmp_path, pair):
    pytest.importorskip("pyvista")
    from geofmap.viz import render_scalar_fields

    m1, _, _ = pair
    f1 = m1.vertices[:, 1]
    with pytest.raises(ValueError, match="`cmap` must be a matplotlib colour map name, got 'nope'"):
        render_scalar_fields([m1], [f1], tmp_path / "g.png", cmap="nope")
    with pytest.raises(TypeError, match="`titles` must be a sequence of strings"):
        render_scalar_fields([m1, m1], [f1, f1], tmp_path / "g.png", titles="ab")
    assert not (tmp_path / "g.png").exists()
