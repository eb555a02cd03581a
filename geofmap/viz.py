"""Pictures of correspondences, functional maps and error curves (optional dependencies).

- :func:`render_correspondence`: colours on shape 1 carried to shape 2 through
  ``p2p_21``, both shapes side by side, rendered offscreen with pyvista (no display
  needed) to a PNG;
- :func:`plot_fmap`: a functional map as a heatmap (matplotlib);
- :func:`plot_error_curves`: cumulative geodesic-error curves (matplotlib).

pyvista and matplotlib load inside these functions: ``pip install 'geofmap[viz]'``.
Every file is written atomically.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from geofmap._validation import check_fmap, check_p2p
from geofmap.mesh import Mesh

__all__ = ["vertex_colors", "render_correspondence", "render_scalar_fields", "plot_fmap", "plot_error_curves"]


def _pyvista():
    try:
        import pyvista as pv
    except ImportError as err:
        raise ImportError("rendering needs pyvista: pip install 'geofmap[viz]'") from err
    try:  # VTK complains on stderr when no X server is there; offscreen rendering works regardless
        import vtk

        vtk.vtkLogger.SetStderrVerbosity(vtk.vtkLogger.VERBOSITY_OFF)
    except (ImportError, AttributeError):  # pragma: no cover - depends on the VTK build
        pass
    return pv


def _pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
    except ImportError as err:
        raise ImportError("plotting needs matplotlib: pip install 'geofmap[viz]'") from err
    return plt


def _atomic_png(path, save):
    """Call ``save(tmp_path)`` on a temporary PNG beside ``path``, then rename it."""
    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ValueError(f"`path` must end in .png, got {path.name!r}")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".png", dir=path.parent)
    os.close(fd)
    try:
        save(tmp)
        from geofmap.io import current_umask

        os.chmod(tmp, 0o666 & ~current_umask())  # mkstemp's 0600 would make the picture private
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def vertex_colors(mesh: Mesh) -> np.ndarray:
    """RGB colours in ``[0, 1]`` from the vertex positions in the mesh's principal axes.

    Parameters
    ----------
    mesh : Mesh

    Returns
    -------
    colors : (n, 3) float array
    """
    if not isinstance(mesh, Mesh):
        raise TypeError(f"`mesh` must be a geofmap.Mesh, got {type(mesh).__name__}")
    v = mesh.vertices - mesh.vertices.mean(axis=0)
    _, _, vt = np.linalg.svd(v, full_matrices=False)
    c = v @ vt.T
    c = (c - c.min(axis=0)) / np.maximum(np.ptp(c, axis=0), 1e-300)
    return np.clip(0.15 + 0.85 * c, 0.0, 1.0)


def _pv_mesh(pv, mesh):
    faces = np.hstack([np.full((mesh.n_faces, 1), 3), mesh.faces]).ravel()
    return pv.PolyData(np.asarray(mesh.vertices), faces) if mesh.n_faces else pv.PolyData(np.asarray(mesh.vertices))


def render_correspondence(mesh1: Mesh, mesh2: Mesh, p2p_21, path, *, colors1=None,
                          window_size=(1200, 600)) -> Path:
    """Render shape 1 with colours and shape 2 with the colours pulled back by ``p2p_21``.

    Parameters
    ----------
    mesh1, mesh2 : Mesh
    p2p_21 : (n2,) int array
        For each vertex of shape 2, a vertex of shape 1.
    path : str or os.PathLike
        Output PNG.
    colors1 : (n1, 3) float array in [0, 1], optional
        Default :func:`vertex_colors` of shape 1.
    window_size : (int, int), default=(1200, 600)
        Pixels (width, height) of the whole picture.

    Returns
    -------
    path : pathlib.Path
    """
    for name, m in (("mesh1", mesh1), ("mesh2", mesh2)):
        if not isinstance(m, Mesh):
            raise TypeError(f"`{name}` must be a geofmap.Mesh, got {type(m).__name__}")
    p2p = check_p2p(p2p_21, mesh1.n_vertices, name="p2p_21", n_target=mesh2.n_vertices)
    c1 = vertex_colors(mesh1) if colors1 is None else np.asarray(colors1, dtype=float)
    if c1.shape != (mesh1.n_vertices, 3):
        raise ValueError(f"`colors1` must have shape ({mesh1.n_vertices}, 3), got {c1.shape}")
    pv = _pyvista()
    plotter = pv.Plotter(off_screen=True, shape=(1, 2), window_size=tuple(window_size), border=False)
    try:
        for col, (m, c) in enumerate(((mesh1, c1), (mesh2, c1[p2p]))):
            plotter.subplot(0, col)
            plotter.set_background("white")
            poly = _pv_mesh(pv, m)
            rgb = (np.clip(c, 0, 1) * 255).astype(np.uint8)
            if m.n_faces:
                plotter.add_mesh(poly, scalars=rgb, rgb=True, smooth_shading=True)
            else:
                plotter.add_mesh(poly, scalars=rgb, rgb=True, point_size=6, render_points_as_spheres=True)
            plotter.view_isometric()
        return _atomic_png(path, lambda tmp: plotter.screenshot(tmp))
    finally:
        plotter.close()


def render_scalar_fields(meshes, values, path, *, cmap: str = "viridis", shared_range: bool = True,
                         titles=None, window_size=None) -> Path:
    """Render several meshes side by side, each coloured by a scalar function on its vertices.

    Parameters
    ----------
    meshes : sequence of Mesh
    values : sequence of (n_i,) float arrays
        One function per mesh (e.g. one learned feature channel on several shapes).
    path : str or os.PathLike
        Output PNG.
    cmap : str, default='viridis'
        A matplotlib colour map name.
    shared_range : bool, default=True
        One colour scale for every mesh (the min and max over all of them); else per mesh.
    titles : sequence of str, optional
    window_size : (int, int), optional
        Default ``(400 * len(meshes), 500)``.

    Returns
    -------
    path : pathlib.Path
    """
    meshes, values = list(meshes), list(values)
    if not meshes or len(meshes) != len(values):
        raise ValueError(f"`meshes` and `values` must be non-empty and of the same length, "
                         f"got {len(meshes)} and {len(values)}")
    vals = []
    for i, (m, v) in enumerate(zip(meshes, values)):
        if not isinstance(m, Mesh):
            raise TypeError(f"`meshes[{i}]` must be a geofmap.Mesh, got {type(m).__name__}")
        v = np.asarray(v, dtype=float)
        if v.shape != (m.n_vertices,):
            raise ValueError(f"`values[{i}]` must have shape ({m.n_vertices},), got {v.shape}")
        if not np.all(np.isfinite(v)):
            raise ValueError(f"`values[{i}]` contains NaN or inf")
        vals.append(v)
    if isinstance(titles, str):
        raise TypeError("`titles` must be a sequence of strings, one per mesh, not a string")
    if titles is not None and len(titles) != len(meshes):
        raise ValueError(f"`titles` must have {len(meshes)} entries, got {len(titles)}")
    lo, hi = min(v.min() for v in vals), max(v.max() for v in vals)
    plt = _pyplot()
    try:
        colormap = plt.get_cmap(cmap)
    except ValueError as err:
        raise ValueError(f"`cmap` must be a matplotlib colour map name, got {cmap!r}") from err
    pv = _pyvista()
    size = window_size or (400 * len(meshes), 500)
    plotter = pv.Plotter(off_screen=True, shape=(1, len(meshes)), window_size=tuple(size), border=False)
    try:
        for col, (m, v) in enumerate(zip(meshes, vals)):
            a, b = (lo, hi) if shared_range else (v.min(), v.max())
            t = (v - a) / max(b - a, 1e-300)
            rgb = (np.clip(colormap(t)[:, :3], 0, 1) * 255).astype(np.uint8)
            plotter.subplot(0, col)
            plotter.set_background("white")
            poly = _pv_mesh(pv, m)
            if m.n_faces:
                plotter.add_mesh(poly, scalars=rgb, rgb=True, smooth_shading=True)
            else:
                plotter.add_mesh(poly, scalars=rgb, rgb=True, point_size=6, render_points_as_spheres=True)
            if titles is not None:
                plotter.add_text(str(titles[col]), font_size=10, color="black")
            plotter.view_xy()
        return _atomic_png(path, lambda tmp: plotter.screenshot(tmp))
    finally:
        plotter.close()


def _figure(figsize):
    """A matplotlib figure that pyplot does not track, so that plotting in a loop leaves no
    figure open (``plt.subplots`` kept every one until ``plt.close``)."""
    _pyplot()  # the clear ImportError when matplotlib is missing
    from matplotlib.figure import Figure

    return Figure(figsize=figsize)


def _curve_columns(curve, name):
    """``(thresholds, fractions)`` of a curve given as that pair (a tuple or a list) or as a
    ``(t, 2)`` array; checked: 1-D, equal lengths, finite, fractions in [0, 1]."""
    if isinstance(curve, (tuple, list)):
        if len(curve) != 2:
            raise ValueError(f"`{name}` must be (thresholds, fractions), got a sequence of {len(curve)}")
        t, f = (np.asarray(c, dtype=float) for c in curve)
    else:
        arr = np.asarray(curve, dtype=float)
        if arr.ndim != 2 or arr.shape[1] != 2:
            raise ValueError(f"`{name}` must be (thresholds, fractions) or a (t, 2) array, got shape {arr.shape}")
        t, f = arr[:, 0], arr[:, 1]
    if t.ndim != 1 or t.shape != f.shape or t.size == 0:
        raise ValueError(f"`{name}` must hold two 1-D arrays of one length, got shapes {t.shape} and {f.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(f))) or f.min() < 0 or f.max() > 1:
        raise ValueError(f"`{name}` must hold finite thresholds and fractions in [0, 1]")
    return t, f


def plot_fmap(fmap_12, path=None, *, title: str | None = None):
    """A functional map as a heatmap (symmetric colour range around 0).

    Parameters
    ----------
    fmap_12 : (k2, k1) float array
    path : str or os.PathLike, optional
        Save the figure as a PNG there.
    title : str, optional

    Returns
    -------
    figure : matplotlib.figure.Figure
    """
    c = check_fmap(fmap_12, None, None)
    fig = _figure((5, 5 * c.shape[0] / max(c.shape[1], 1) + 0.5))
    ax = fig.subplots()
    lim = float(np.abs(c).max()) or 1.0
    im = ax.imshow(c, cmap="RdBu_r", vmin=-lim, vmax=lim, interpolation="nearest")
    ax.set_xlabel("k1 (basis of shape 1)")
    ax.set_ylabel("k2 (basis of shape 2)")
    ax.set_title(title or f"fmap_12 ({c.shape[0]} x {c.shape[1]})")
    fig.colorbar(im, ax=ax, shrink=0.8)
    fig.tight_layout()
    if path is not None:
        _atomic_png(path, lambda tmp: fig.savefig(tmp, dpi=100))
    return fig


def plot_error_curves(curves: dict, path=None, *, title: str = "cumulative geodesic error"):
    """Cumulative error curves, one per method.

    Parameters
    ----------
    curves : dict
        Name -> ``(thresholds, fractions)`` (as from :func:`geofmap.evaluation.error_curve`)
        or name -> a ``(t, 2)`` array of the two columns.
    path : str or os.PathLike, optional
        Save the figure as a PNG there.
    title : str

    Returns
    -------
    figure : matplotlib.figure.Figure
    """
    if not isinstance(curves, dict) or not curves:
        raise ValueError("`curves` must be a non-empty dict of name -> (thresholds, fractions)")
    lines = {name: _curve_columns(curve, f"curves[{name!r}]") for name, curve in curves.items()}
    many = len(curves) > 4  # then the legend goes right of the axes, where it hides no curve
    fig = _figure((9.5, 4) if many else (6, 4))
    ax = fig.subplots()
    for name, (t, f) in lines.items():
        ax.plot(t, f, label=str(name))
    ax.set_xlabel("geodesic error / sqrt(area)")
    ax.set_ylabel("fraction of points")
    ax.set_ylim(0, 1.01)
    ax.grid(alpha=0.3)
    if many:
        ax.legend(loc="center left", bbox_to_anchor=(1.02, 0.5), fontsize="small")
    else:
        ax.legend(loc="lower right")  # cumulative curves rise to the upper left
    ax.set_title(title)
    fig.tight_layout()
    if path is not None:
        _atomic_png(path, lambda tmp: fig.savefig(tmp, dpi=100))
    return fig
