import importlib.util
import json
import subprocess
import sys

import numpy as np
import pytest

from geofmap import io
from geofmap.cli import main
from geofmap.shapes import demo_pair


def test_demo_runs_and_is_accurate(tmp_path, capsys):
    out = tmp_path / "demo.json"
    render = ["--render", str(tmp_path / "pics")] if importlib.util.find_spec("pyvista") is not None else []
    assert main(["demo", "--quiet", "--subdivisions", "3", "--json", str(out), *render]) == 0
    if render:
        assert sorted(p.name for p in (tmp_path / "pics").iterdir()) == ["correspondence.png", "error_curves.png",
                                                                      "fmap.png"]
    text = capsys.readouterr().out
    assert "properness" in text and "FM / NN agreement" in text and "ZoomOut" in text
    res = json.loads(out.read_text())
    zo = res["accuracy"]["+ ZoomOut to 100"]["mean"]
    init = res["accuracy"]["fitted fmap (pullback)"]["mean"]
    # ZoomOut does not worsen the fitted map (at 3 subdivisions both are exact), and the
    # result is a usable correspondence
    assert zo <= init and zo < 10.0


@pytest.fixture(scope="module")
def mesh_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("meshes")
    m1, m2, gt = demo_pair(3, bend=0.0, seed=2)
    return io.save_mesh(m1, d / "a.off"), io.save_mesh(m2, d / "b.ply"), gt


def test_match_writes_p2p_and_fmap(tmp_path, mesh_files):
    a, b, gt = mesh_files
    out, fm = tmp_path / "map.txt", tmp_path / "fmap.npy"
    render = []
    if importlib.util.find_spec("pyvista") is not None:
        render = ["--render", str(tmp_path / "map.png")]
    assert main(["match", str(a), str(b), "-o", str(out), "--fmap-out", str(fm), "--k", "20", "--k-final", "40",
                 "--quiet", *render]) == 0
    if render:
        assert (tmp_path / "map.png").stat().st_size > 1000
    p2p = np.loadtxt(out, dtype=int)
    assert p2p.shape == (len(gt),)
    assert np.mean(p2p == gt) > 0.9  # an exact copy: almost every vertex recovered
    assert np.load(fm).shape == (40, 40)


def test_diagnose_saved_fmap(tmp_path, mesh_files, capsys):
    a, b, gt = mesh_files
    from geofmap import conversion, spectral

    b1 = spectral.laplacian_basis(io.load_mesh(a), 20)
    b2 = spectral.laplacian_basis(io.load_mesh(b), 20)
    np.savetxt(tmp_path / "fmap.txt", conversion.p2p_to_fmap(gt, b1, b2))
    js = tmp_path / "report.json"
    assert main(["diagnose", str(a), str(b), str(tmp_path / "fmap.txt"), "--json", str(js)]) == 0
    report = json.loads(js.read_text())
    assert report["k1"] == 20 and report["properness"] < 1e-8 and report["coverage"] == 1.0
    assert "basis alignment" in capsys.readouterr().out


def test_errors_are_reported_not_raised(tmp_path, mesh_files, capsys):
    a, b, _ = mesh_files
    assert main(["match", str(a), str(tmp_path / "nope.off"), "-o", str(tmp_path / "m.txt"), "--quiet"]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert not (tmp_path / "m.txt").exists()
    with pytest.raises(SystemExit, match="fmap file not found"):
        main(["diagnose", str(a), str(b), str(tmp_path / "missing.npy")])


def test_console_script_help():
    r = subprocess.run([sys.executable, "-m", "geofmap.cli", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "demo" in r.stdout and "diagnose" in r.stdout


def test_evaluate_on_faust(tmp_path, capsys):
    from tests.conftest import data_path

    root = data_path("FAUST_r")
    out = tmp_path / "eval"
    args = ["evaluate", "--dataset", "FAUST_r", "--root", str(root), "--pipeline", "wks-fmap", "--limit", "1",
            "--cache-dir", str(tmp_path / "cache"), "-o", str(out), "--quiet"]
    assert main(args) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["n_pairs"] == 1 and summary["dataset"] == "FAUST_r" and summary["mean_x100"] > 0
    assert (out / "pairs.csv").read_text().startswith("name1,name2,mean_x100")
    assert np.loadtxt(out / "curve.txt").shape[1] == 2
    first = summary["mean_x100"]
    assert main(args) == 0  # a rerun reuses the cache and gives the same number
    assert json.loads((out / "summary.json").read_text())["mean_x100"] == first
    assert "mean geodesic error x100" in capsys.readouterr().out


def test_match_checks_every_output_before_writing_any(tmp_path, mesh_files):
    """A bad --render or --fmap-out used to fail after -o was overwritten; -o onto an input
    replaced the mesh. Now nothing is computed or written."""
    a, b, _ = mesh_files
    out = tmp_path / "map.txt"
    out.write_text("OLD")
    (tmp_path / "adir").mkdir()
    cases = [(["--render", str(tmp_path / "pic.jpg")], "--render must end in .png, got 'pic.jpg'"),
             (["--fmap-out", str(tmp_path / "adir")], "--fmap-out .*adir is a folder"),
             (["--fmap-out", str(out)], "--fmap-out .*map.txt is the path of -o too")]
    for extra, match in cases:
        with pytest.raises(SystemExit, match=match):
            main(["match", str(a), str(b), "-o", str(out), "--quiet", *extra])
        assert out.read_text() == "OLD"
    before = a.read_bytes()
    with pytest.raises(SystemExit, match="-o .*a.off is the input"):
        main(["match", str(a), str(b), "-o", str(a), "--quiet"])
    assert a.read_bytes() == before


def test_match_refuses_options_that_do_not_apply(tmp_path, mesh_files):
    a, b, _ = mesh_files
    out = tmp_path / "m.txt"
    with pytest.raises(SystemExit, match="--method applies only with --features"):
        main(["match", str(a), str(b), "-o", str(out), "--method", "nn", "--quiet"])
    with pytest.raises(SystemExit, match="--k, --laplacian do not apply with --features"):
        main(["match", str(a), str(b), "-o", str(out), "--features", "pretrained:x", "--k", "20",
              "--laplacian", "robust", "--quiet"])
    # --k-final below --k is an error, as in demo (it was clamped to --k, ZoomOut silently skipped)
    assert main(["match", str(a), str(b), "-o", str(out), "--k", "20", "--k-final", "10", "--quiet"]) == 2
    assert not out.exists()


def test_diagnose_names_a_malformed_fmap(tmp_path, mesh_files, capsys):
    a, b, _ = mesh_files
    np.save(tmp_path / "f1.npy", np.zeros(5))
    np.save(tmp_path / "f3.npy", np.zeros((2, 2, 2)))
    for f in ("f1.npy", "f3.npy"):
        assert main(["diagnose", str(a), str(b), str(tmp_path / f)]) == 2
        assert "`fmap` must be 2-D" in capsys.readouterr().err
    with pytest.raises(SystemExit, match="--features1 and --features2 go together"):
        main(["diagnose", str(a), str(b), str(tmp_path / "f1.npy"), "--features1", "x.npy"])


def test_evaluate_refuses_inconsistent_options_before_any_work(tmp_path):
    args = ["evaluate", "--dataset", "FAUST_r", "--root", str(tmp_path / "nowhere"), "--quiet"]
    with pytest.raises(SystemExit, match="--limit must be >= 0"):
        main([*args, "--limit", "-1"])
    with pytest.raises(SystemExit, match="--no-cache and --cache-dir contradict"):
        main([*args, "--no-cache", "--cache-dir", str(tmp_path / "c")])
    (tmp_path / "afile").write_text("x")
    with pytest.raises(SystemExit, match="-o/--out .*afile is a file, not a folder"):
        main([*args, "-o", str(tmp_path / "afile")])


def test_os_errors_are_reported_not_raised(tmp_path, monkeypatch, capsys):
    from geofmap import cli

    def denied(args):
        raise PermissionError(13, "Permission denied", "x.txt")

    monkeypatch.setattr(cli, "_cmd_demo", denied)
    assert main(["demo", "--quiet"]) == 2
    assert "Permission denied" in capsys.readouterr().err


def test_demo_checks_its_outputs_first(tmp_path):
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("x")
    with pytest.raises(SystemExit, match="--json .*adir is a folder"):
        main(["demo", "--json", str(tmp_path / "adir"), "--quiet"])
    with pytest.raises(SystemExit, match="--render .*afile is a file; it names a folder"):
        main(["demo", "--render", str(tmp_path / "afile"), "--quiet"])
    assert (tmp_path / "afile").read_text() == "x"


def test_default_demo_pair_is_near_isometric_and_zoomout_recovers_its_truth(capsys):
    """The default demo pair (bend 0.05) stretches edges by at most 6 % and `geofmap demo`'s
    ZoomOut recovers the exact map; at the former default 0.2 edges stretch by 25 % and ZoomOut,
    even from the exact map at k = 30, ends about 2.8 away from the truth (demo_pair's docstring)."""
    from geofmap import conversion, evaluation, spectral
    from geofmap.pipeline import unit_area

    def stretch(bend):
        m1, m2, gt = demo_pair(bend=bend)
        inv = np.empty_like(gt)
        inv[gt] = np.arange(gt.size)
        e = np.vstack([m1.faces[:, [0, 1]], m1.faces[:, [1, 2]], m1.faces[:, [2, 0]]])
        v2 = m2.vertices[inv]
        r = np.linalg.norm(v2[e[:, 0]] - v2[e[:, 1]], axis=1) / np.linalg.norm(
            m1.vertices[e[:, 0]] - m1.vertices[e[:, 1]], axis=1)
        return np.abs(r - 1).max(), (m1, m2, gt)

    s_default, _ = stretch(0.05)
    s_old, (m1, m2, gt) = stretch(0.2)
    assert 0.055 < s_default < 0.065 and 0.24 < s_old < 0.25  # "6 %", "25 %"
    u1, u2 = (unit_area(spectral.laplacian_basis(m, 100)) for m in (m1, m2))
    exact30 = conversion.p2p_to_fmap(gt, u1.truncate(30), u2.truncate(30))
    refined = conversion.zoomout(exact30, u1, u2, k_final=100)
    drift = 100 * evaluation.geodesic_errors(m1, conversion.fmap_to_p2p(refined, u1, u2), gt).mean()
    assert round(drift, 1) == 2.8
    assert main(["demo", "--quiet"]) == 0
    lines = [ln.split() for ln in capsys.readouterr().out.splitlines() if ln.strip().startswith(("fitted", "+ ZoomOut"))]
    fitted, zoomed = float(lines[0][3]), float(lines[1][4])
    assert 0 < fitted < 1 and zoomed == 0.0 and lines[1][-1] == "100.0%"
