import subprocess
import sys


def test_import_geofmap_loads_numpy_and_scipy_only():
    code = (
        "import sys; import geofmap; from geofmap import spectral, conversion; "
        "heavy = [m for m in ('torch', 'trimesh', 'igl', 'robust_laplacian', 'matplotlib', 'pyvista', 'tqdm', "
        "'cholespy', 'geofmap_learn') if m in sys.modules]; print(heavy)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_geofmap_learn_imports_cleanly():
    import geofmap_learn  # noqa: F401
