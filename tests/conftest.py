"""Shared fixtures. Real benchmark shapes are read from ``../shared/data`` (or
``$GEOFMAP_DATA``); tests that need them skip cleanly when the folder is absent."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from geofmap.shapes import bumpy_shape, demo_pair, icosphere

DATA = Path(os.environ.get("GEOFMAP_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))


def data_path(*parts) -> Path:
    """Path under the benchmark data folder, or skip the test when it is missing."""
    p = DATA.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"benchmark data not found: {p}")
    return p


@pytest.fixture(scope="session")
def faust_mesh():
    from geofmap.io import load_mesh

    return load_mesh(data_path("FAUST_r", "shapes", "tr_reg_000.off"))


@pytest.fixture(scope="session")
def tosca_mesh():
    from geofmap.io import load_mesh

    folder = data_path("TOSCA_r", "shapes")
    return load_mesh(sorted(folder.glob("cat*.off"))[0])


@pytest.fixture(scope="session")
def sphere642():
    return icosphere(3)


@pytest.fixture(scope="session")
def bumpy():
    return bumpy_shape(3)


@pytest.fixture(scope="session")
def exact_pair():
    """A shape and a permuted, rigidly moved copy, with the ground-truth ``p2p_21``."""
    return demo_pair(3, bend=0.0, seed=3)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture(scope="module")
def one_torch_thread():
    """One torch and one BLAS thread for a module (the test machine's cores are shared, and
    one thread is much faster there). Use with ``pytestmark = pytest.mark.usefixtures(...)``."""
    import torch
    from threadpoolctl import threadpool_limits

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    with threadpool_limits(1):
        yield
    torch.set_num_threads(before)


@pytest.fixture(scope="module")
def tiny_dataset_root(tmp_path_factory):
    """A folder dataset of three 162-vertex shapes ``a``, ``b`` (bent, moved, shuffled) and
    ``c`` (bent more), with ``.vts`` ground truth (1-based, line t = the vertex at template
    point t): ``root/shapes/*.off`` and ``root/corres/*.vts``."""
    from geofmap.io import save_mesh
    from geofmap.shapes import demo_pair

    root = tmp_path_factory.mktemp("tiny_ds")
    shapes, corres = root / "shapes", root / "corres"
    shapes.mkdir(parents=True)
    corres.mkdir()
    m1, m2, p2p_21 = demo_pair(subdivisions=2, bend=0.2)
    _, m3, p2p_31 = demo_pair(subdivisions=2, bend=0.4)
    assert np.array_equal(p2p_21, p2p_31)  # same seed: same shuffle
    inv = np.empty_like(p2p_21)
    inv[p2p_21] = np.arange(p2p_21.size)  # template point t (vertex t of a) is vertex inv[t] of b and c
    for name, mesh, vts in (("a", m1, np.arange(m1.n_vertices)), ("b", m2, inv), ("c", m3, inv)):
        save_mesh(mesh, shapes / f"{name}.off")
        np.savetxt(corres / f"{name}.vts", vts + 1, fmt="%d")
    return root


@pytest.fixture(scope="module")
def four_dataset_root(tiny_dataset_root, tmp_path_factory):
    """``tiny_dataset_root`` plus a fourth shape ``d`` (bent 0.3, the same shuffle): enough
    for two training and two validation shapes."""
    import shutil

    from geofmap.io import save_mesh
    from geofmap.shapes import demo_pair

    root = tmp_path_factory.mktemp("four_ds")
    shutil.copytree(tiny_dataset_root / "shapes", root / "shapes")
    shutil.copytree(tiny_dataset_root / "corres", root / "corres")
    _, m4, p2p = demo_pair(subdivisions=2, bend=0.3)
    inv = np.empty_like(p2p)
    inv[p2p] = np.arange(p2p.size)
    save_mesh(m4, root / "shapes" / "d.off")
    np.savetxt(root / "corres" / "d.vts", inv + 1, fmt="%d")
    return root
