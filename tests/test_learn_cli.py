"""``geofmap-learn train | evaluate | features`` through ``geofmap_learn.cli.main`` on a
tiny folder dataset (three 162-vertex shapes with ``.vts`` ground truth)."""

import pytest

torch = pytest.importorskip("torch")

import csv  # noqa: E402
import json  # noqa: E402
from itertools import combinations, permutations  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from geofmap.datasets import folder  # noqa: E402
from geofmap.io import save_mesh  # noqa: E402
from geofmap.shapes import icosphere  # noqa: E402
from geofmap_learn.cli import main  # noqa: E402
from geofmap_learn.config import load_config  # noqa: E402
from geofmap_learn.evaluate import COLUMNS, extract_features  # noqa: E402
from geofmap_learn.training import ShapeStore, load_checkpoint, load_model  # noqa: E402

N_VERTS = 162


@pytest.fixture(autouse=True)
def _isolate(monkeypatch, tmp_path):
    """Relative paths (e.g. the default out_dir) land in tmp_path; torch threads restored."""
    monkeypatch.chdir(tmp_path)
    n = torch.get_num_threads()
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="module")
def tiny_ds(tiny_dataset_root):
    return tiny_dataset_root


def tiny_flags(root: Path, out_dir, **changes) -> list:
    opts = {"dataset": "folder", "root": root / "shapes", "corres-dir": root / "corres", "split": "all",
            "width": 16, "n-blocks": 1, "n-eig": 32, "k": 10, "out-channels": 16, "iterations": 2,
            "checkpoint-every": 2, "log-every": 1, "threads": 1, "cache-dir": root / "cache", "out-dir": out_dir}
    opts.update(changes)
    flags = ["train", "--no-progress"]
    for key, val in opts.items():
        flags += [f"--{key}", str(val)]
    return flags


@pytest.fixture(scope="module")
def trained(tiny_ds, tmp_path_factory):
    """A checkpoint trained by the CLI (supervised, feature properness)."""
    out = tmp_path_factory.mktemp("cli_run")
    assert main(tiny_flags(tiny_ds, out, iterations=3, loss="supervised", properness="feature")) == 0
    return out / "checkpoint.pt"


def run_error(capsys, argv, *fragments):
    """``main(argv)`` fails with exit status 2 and a stderr message holding every fragment."""
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"geofmap-learn {argv[0]}: error: ")
    for f in fragments:
        assert f in err, err
    return err


# --------------------------------------------------------------------------- train


def test_train_writes_checkpoint_metrics_and_config(tiny_ds, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(tiny_flags(tiny_ds, out, iterations=3, **{"smooth": "true", "proper-weight": "0.5"})) == 0
    assert "trained 3 steps" in capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir() if p.is_file()) == ["checkpoint.pt", "config.toml", "metrics.csv"]
    cfg = load_config(out / "config.toml")
    assert (cfg.smooth, cfg.proper_weight, cfg.iterations, cfg.width, cfg.dataset) == (True, 0.5, 3, 16, "folder")
    state = load_checkpoint(out / "checkpoint.pt")
    assert state["step"] == 3 and state["config"] == cfg.to_dict()
    with (out / "metrics.csv").open() as fh:
        assert [r["step"] for r in csv.DictReader(fh)] == ["1", "2", "3"]


@pytest.mark.parametrize("suffix", [".toml", ".yaml"])
def test_train_flags_override_the_config_file(tiny_ds, tmp_path, suffix):
    out = tmp_path / "run"
    values = {"dataset": "folder", "root": str(tiny_ds / "shapes"), "corres_dir": str(tiny_ds / "corres"),
              "split": "all", "width": 8, "n_blocks": 1, "n_eig": 32, "k": 10, "out_channels": 16, "iterations": 50,
              "lr": 0.01, "seed": 3, "threads": 1, "cache_dir": str(tiny_ds / "cache"), "out_dir": str(out)}
    path = tmp_path / f"run{suffix}"
    if suffix == ".toml":
        path.write_text("".join(f"{k} = {json.dumps(v)}\n" for k, v in values.items()))
    else:
        yaml = pytest.importorskip("yaml")
        path.write_text(yaml.safe_dump(values))
    assert main(["train", "--no-progress", "--config", str(path), "--iterations", "2", "--width", "16"]) == 0
    cfg = load_config(out / "config.toml")
    assert (cfg.iterations, cfg.width) == (2, 16)  # from the flags
    assert (cfg.lr, cfg.seed, cfg.k, cfg.root) == (0.01, 3, 10, str(tiny_ds / "shapes"))  # from the file
    assert load_checkpoint(out / "checkpoint.pt")["step"] == 2


def test_train_proper_weight_none_flag_overrides_the_file(tiny_ds, tmp_path):
    out = tmp_path / "run"
    path = tmp_path / "run.toml"
    path.write_text("proper_weight = 0.5\n")
    assert main([*tiny_flags(tiny_ds, out, iterations=1), "--config", str(path), "--proper-weight", "none"]) == 0
    assert load_config(out / "config.toml").proper_weight is None


def test_train_resume(tiny_ds, tmp_path, capsys):
    out, ref = tmp_path / "run", tmp_path / "ref"
    assert main(tiny_flags(tiny_ds, out, iterations=2)) == 0
    assert main([*tiny_flags(tiny_ds, out, iterations=4), "--resume"]) == 0
    assert "trained 4 steps" in capsys.readouterr().out
    assert main(tiny_flags(tiny_ds, ref, iterations=4)) == 0
    resumed, straight = load_checkpoint(out / "checkpoint.pt"), load_checkpoint(ref / "checkpoint.pt")
    assert resumed["step"] == straight["step"] == 4
    assert all(torch.equal(resumed["model"][k], straight["model"][k]) for k in straight["model"])
    with (out / "metrics.csv").open() as fh:
        assert [r["step"] for r in csv.DictReader(fh)] == ["1", "2", "3", "4"]
    # resuming with another architecture is an error naming the option; the checkpoint is kept
    before = (out / "checkpoint.pt").read_bytes()
    run_error(capsys, [*tiny_flags(tiny_ds, out, iterations=6, width=32), "--resume"],
              "--resume: the config differs", "width (16 vs 32)")
    run_error(capsys, [*tiny_flags(tiny_ds, out, iterations=6, extractor="dgcnn"), "--resume"], "extractor")
    assert (out / "checkpoint.pt").read_bytes() == before


def test_train_errors(tiny_ds, tmp_path, capsys):
    out = tmp_path / "run"
    run_error(capsys, tiny_flags(tiny_ds, out, dataset="FAUST"), "`dataset` must be one of", "'FAUST'")
    run_error(capsys, ["train", "--no-progress", "--dataset", "FAUST_r", "--out-dir", str(out)],
              "`root` (the dataset folder) is required")
    run_error(capsys, ["train", "--no-progress", "--root", str(tmp_path / "nowhere"), "--out-dir", str(out)],
              "FAUST_r", "nowhere")
    run_error(capsys, [*tiny_flags(tiny_ds, out), "--resume"], "--resume: no checkpoint at")
    run_error(capsys, tiny_flags(tiny_ds, out, k=40), "`k` (40) must be <= `n_eig` (32)")
    run_error(capsys, tiny_flags(tiny_ds, out, lr=0), "`lr` must be finite and > 0")
    run_error(capsys, tiny_flags(tiny_ds, out, split="train"), "`split` must be one of")
    bad = tmp_path / "bad.toml"
    bad.write_text("n_blocs = 2\n")
    run_error(capsys, ["train", "--config", str(bad)], "unknown config key(s): ['n_blocs']", "bad.toml")
    bad.write_text("k = \n")
    run_error(capsys, ["train", "--config", str(bad)], "invalid TOML")
    run_error(capsys, ["train", "--config", str(tmp_path / "run.json")], "config file not found")
    (tmp_path / "run.json").write_text("{}")
    run_error(capsys, ["train", "--config", str(tmp_path / "run.json")], "must end in .toml, .yaml or .yml")
    assert not out.exists()  # nothing was written by any failed run


def test_train_bad_flag_values_are_usage_errors(capsys):
    for argv, fragment in ((["train", "--smooth", "maybe"], "expected true or false"),
                           (["train", "--iterations", "many"], "invalid int value"),
                           (["train", "--no-such-flag", "1"], "unrecognized arguments")):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2
        assert fragment in capsys.readouterr().err


# --------------------------------------------------------------------------- evaluate


def read_csv(path) -> list:
    with Path(path).open(newline="") as fh:
        return list(csv.DictReader(fh))


def test_evaluate_writes_json_and_csv(trained, tiny_ds, tmp_path, capsys):
    js, table = tmp_path / "eval.json", tmp_path / "eval.csv"
    assert main(["evaluate", "--checkpoint", str(trained), "--no-progress", "-o", str(js), "--csv", str(table),
                 "--cache-dir", str(tiny_ds / "cache")]) == 0
    assert "FM err" in capsys.readouterr().out
    res = json.loads(js.read_text())
    expected = [list(p) for p in combinations(("a", "b", "c"), 2)]
    assert res["meta"]["n_pairs"] == 3 and res["meta"]["split"] == "test" and res["meta"]["step"] == 3
    assert res["meta"]["protocol"] == "unordered" and res["meta"]["config"]["properness"] == "feature"
    assert [[r["shape1"], r["shape2"]] for r in res["pairs"]] == expected
    assert set(res["mean"]) == set(COLUMNS)
    for r in res["pairs"]:
        assert set(r) == {"shape1", "shape2", *COLUMNS}
        assert all(np.isfinite(r[c]) for c in COLUMNS) and r["fm_error"] >= 0 and r["nn_error"] >= 0
    for c in COLUMNS:
        assert res["mean"][c] == pytest.approx(np.mean([r[c] for r in res["pairs"]]))
    rows = read_csv(table)
    assert list(rows[0]) == ["shape1", "shape2", *COLUMNS]
    assert [[r["shape1"], r["shape2"]] for r in rows] == expected
    for r, j in zip(rows, res["pairs"]):
        assert float(r["fm_error"]) == pytest.approx(j["fm_error"]) and float(r["nn_error"]) == pytest.approx(j["nn_error"])


def test_evaluate_symmetric_adds_the_symmetry_aware_columns(tiny_ds, tmp_path, capsys):
    """With a .sym.vts beside every .vts (here the identity "flip"), ``--symmetric`` adds
    fm_error_sym / nn_error_sym to the JSON, the CSV and the table, equal to the plain errors."""
    import shutil

    root = tmp_path / "ds"
    shutil.copytree(tiny_ds / "shapes", root / "shapes")
    shutil.copytree(tiny_ds / "corres", root / "corres")
    for vts in sorted((root / "corres").glob("*.vts")):
        shutil.copy(vts, vts.with_suffix(".sym.vts"))
    assert main(tiny_flags(root, tmp_path / "run")) == 0
    js, table = tmp_path / "e.json", tmp_path / "e.csv"
    capsys.readouterr()
    assert main(["evaluate", "--checkpoint", str(tmp_path / "run" / "checkpoint.pt"), "--symmetric", "--no-progress",
                 "-o", str(js), "--csv", str(table)]) == 0
    assert "FM sym" in capsys.readouterr().out
    res = json.loads(js.read_text())
    for r in res["pairs"]:
        assert r["fm_error_sym"] == pytest.approx(r["fm_error"]) and r["nn_error_sym"] == pytest.approx(r["nn_error"])
    rows = read_csv(table)
    assert list(rows[0])[-2:] == ["fm_error_sym", "nn_error_sym"] and len(rows) == 3


def test_evaluate_pair_protocol_and_limit(trained, tiny_ds, tmp_path):
    table = tmp_path / "eval.csv"
    assert main(["evaluate", "--checkpoint", str(trained), "--no-progress", "--pairs", "ordered", "--limit", "4",
                 "--csv", str(table), "--cache-dir", str(tiny_ds / "cache")]) == 0
    rows = read_csv(table)
    assert [(r["shape1"], r["shape2"]) for r in rows] == list(permutations(("a", "b", "c"), 2))[:4]


def test_evaluate_errors(trained, tmp_path, capsys):
    run_error(capsys, ["evaluate", "--checkpoint", str(tmp_path / "missing.pt")], "checkpoint not found", "missing.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(trained.read_bytes()[:1000])
    run_error(capsys, ["evaluate", "--checkpoint", str(bad)], "cannot read checkpoint", "corrupted")
    plain = tmp_path / "plain.pt"
    torch.save({"weights": torch.zeros(3)}, plain)
    run_error(capsys, ["evaluate", "--checkpoint", str(plain)], "not a geofmap_learn checkpoint")
    run_error(capsys, ["evaluate", "--checkpoint", str(trained), "--dataset", "nope"], "`dataset` must be one of", "'nope'")
    run_error(capsys, ["evaluate", "--checkpoint", str(trained), "--root", str(tmp_path / "nowhere")], "nowhere")
    run_error(capsys, ["evaluate", "--checkpoint", str(trained), "--split", "train"], "`split` must be one of")
    run_error(capsys, ["evaluate", "--checkpoint", str(trained), "--pairs", "file"], "no pair-list file")
    out = ["-o", str(tmp_path / "e.json")]
    run_error(capsys, ["evaluate", "--checkpoint", str(trained), "--limit", "-1", *out],
              "`--limit` must be >= 0", "-1")
    run_error(capsys, ["evaluate", "--checkpoint", "pretrained:nope", *out], "`--checkpoint`: no shipped model 'nope'")
    run_error(capsys, ["evaluate", "--checkpoint", str(trained), "--symmetric", *out],
              "`--symmetric` needs the flipped ground truth", "has 0 of 3")
    assert list(tmp_path.glob("*.json")) == []


def test_evaluate_refuses_an_empty_pair_list(trained, tmp_path, capsys, monkeypatch):
    from geofmap.datasets import ShapeCollection

    monkeypatch.setattr(ShapeCollection, "pairs", lambda self, split="test", protocol="unordered": [])
    run_error(capsys, ["evaluate", "--checkpoint", str(trained), "-o", str(tmp_path / "e.json")],
              "no pairs to evaluate in split 'test'")
    assert list(tmp_path.glob("*.json")) == []


def test_evaluate_of_a_heading_aligned_checkpoint_keeps_or_asks_for_align_to(tiny_ds, tmp_path, capsys):
    """A checkpoint trained with ``align_to`` is evaluated on the shapes turned the same way;
    on another ``--root`` it asks for ``--align-to`` (a shape there, or ``none``) instead of
    failing on a missing shape, and an unknown shape is refused naming ``align_to``."""
    import shutil

    run = tmp_path / "run"
    assert main(tiny_flags(tiny_ds, run, extractor="dgcnn", **{"align-to": "a", "rotate": "none"})) == 0
    ckpt = str(run / "checkpoint.pt")
    other = tmp_path / "other"
    shutil.copytree(tiny_ds / "shapes", other)

    def evaluated(*extra, checkpoint=ckpt):
        out = tmp_path / "e.json"
        assert main(["evaluate", "--checkpoint", checkpoint, "--no-progress", "-o", str(out), *extra]) == 0
        res = json.loads(out.read_text())
        out.unlink()
        assert res["meta"]["trained_align_to"] == ("a" if checkpoint == ckpt else "")
        return res["meta"]["config"]["align_to"], res["mean"]["fm_error"]

    kept, fm_kept = evaluated()
    assert kept == "a"
    assert evaluated("--root", str(tiny_ds / "shapes"), "--dataset", "folder") == (kept, fm_kept)  # the same data
    root = ["--root", str(other)]
    run_error(capsys, ["evaluate", "--checkpoint", ckpt, *root, "-o", str(tmp_path / "e.json")],
              "turned onto 'a'", "`--align-to SHAPE`", "`--align-to none`")
    assert evaluated(*root, "--align-to", "b")[0] == "b"
    assert evaluated("--align-to", "none")[0] == ""
    assert evaluated("--align-to", "a") == (kept, fm_kept)
    run_error(capsys, ["evaluate", "--checkpoint", ckpt, "--align-to", "zebra", "-o", str(tmp_path / "e.json")],
              "`--align-to` must name a shape", "'zebra'")
    run_error(capsys, ["evaluate", "--checkpoint", ckpt, "--align-to", "None", "-o", str(tmp_path / "e.json")],
              "`--align-to` must name a shape", "'None'")
    # a model trained on the shapes as stored, evaluated on turned ones: the meta says both
    plain = tmp_path / "plain"
    assert main(tiny_flags(tiny_ds, plain, extractor="dgcnn")) == 0
    assert evaluated("--align-to", "a", checkpoint=str(plain / "checkpoint.pt"))[0] == "a"
    assert list(tmp_path.glob("*.json")) == []


# --------------------------------------------------------------------------- features


def test_features_writes_npy_of_the_learned_features(trained, tiny_ds, tmp_path, capsys):
    out = tmp_path / "sub" / "feats.npy"
    assert main(["features", "--checkpoint", str(trained), str(tiny_ds / "shapes" / "b.off"), "-o", str(out)]) == 0
    assert f"wrote {N_VERTS} x 16 features" in capsys.readouterr().out
    feats = np.load(out)
    assert feats.shape == (N_VERTS, 16) and np.isfinite(feats).all()
    # the same features the evaluation uses for that shape
    model, cfg = load_model(trained)
    ds = folder(tiny_ds / "shapes", tiny_ds / "corres")
    store = ShapeStore(ds, ["b"], cfg, cache_dir=tiny_ds / "cache")
    ref = extract_features(model, store.network_input("b"), store.ops["b"]).double().numpy()
    np.testing.assert_allclose(feats, ref, rtol=1e-4, atol=1e-5)


def test_features_of_a_shipped_model(tiny_ds, tmp_path, capsys):
    from geofmap_learn import pretrained

    name = "faust_unsup_diffusionnet_wks_feature"
    if name not in pretrained.available():
        pytest.skip(f"{name} is not shipped")
    out = tmp_path / "feats.npy"
    mesh = str(tiny_ds / "shapes" / "b.off")
    assert main(["features", "--checkpoint", f"pretrained:{name}", mesh, "-o", str(out),
                 "--cache-dir", str(tmp_path / "cache")]) == 0
    model, cfg = load_model(pretrained.weights_path(name))
    assert np.load(out).shape == (N_VERTS, cfg.out_channels)
    run_error(capsys, ["features", "--checkpoint", "pretrained:nope", mesh, "-o", str(out)],
              "`--checkpoint`: no shipped model 'nope'")


def test_features_rejects_a_non_npy_output_and_loses_nothing(trained, tiny_ds, tmp_path, capsys):
    mesh = str(tiny_ds / "shapes" / "a.off")
    txt = tmp_path / "feats.txt"
    txt.write_text("keep me\n")
    cache = ["--cache-dir", str(tiny_ds / "cache")]
    run_error(capsys, ["features", "--checkpoint", str(trained), mesh, "-o", str(txt), *cache],
              "must end in .npy", "feats.txt")
    assert txt.read_text() == "keep me\n"
    run_error(capsys, ["features", "--checkpoint", str(trained), mesh, "-o", str(tmp_path / "feats"), *cache], ".npy")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["feats.txt"]


def test_features_errors_leave_an_existing_output_untouched(trained, tmp_path, capsys):
    out = tmp_path / "feats.npy"
    np.save(out, np.arange(5.0))
    before = out.read_bytes()
    tiny = save_mesh(icosphere(0), tmp_path / "tiny.off")  # 12 vertices < n_eig = 32
    broken = tmp_path / "broken.off"
    broken.write_text("OFF\n3 1 0\n0 0 0\n1 0\n")
    corrupted = tmp_path / "bad.pt"
    corrupted.write_bytes(b"\x00" * 100)
    good = str(trained)
    for argv, fragments in (
        (["features", "--checkpoint", good, str(tmp_path / "missing.off"), "-o", str(out)], ["missing.off"]),
        (["features", "--checkpoint", good, str(tiny), "-o", str(out)],
         ["config `n_eig` (32) must be below the number of vertices of every shape; one has 12"]),
        # a malformed mesh: exit status 2, the file and the line named (geofmap.io.load_mesh)
        (["features", "--checkpoint", good, str(broken), "-o", str(out)],
         ["broken.off, line 4", "the file ends after 2 of the 3 vertex and 1 face lines"]),
        (["features", "--checkpoint", str(tmp_path / "none.pt"), str(tiny), "-o", str(out)], ["checkpoint not found"]),
        (["features", "--checkpoint", str(corrupted), str(tiny), "-o", str(out)], ["corrupted"]),
    ):
        run_error(capsys, argv, *fragments)
        assert out.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


def test_train_with_validation_reports_the_best_model_and_evaluate_reads_it(four_dataset_root, tmp_path, capsys):
    out = tmp_path / "val"
    root = four_dataset_root
    assert main(tiny_flags(root, out, iterations=4, **{"val-shapes": 2, "val-every": 2})) == 0
    text = capsys.readouterr().out
    best = load_checkpoint(out / "best.pt")
    assert f"best validation at step {best['step']}: {out / 'best.pt'}" in text and "stopped early" not in text
    assert f"validation log {out / 'validation.csv'}" in text
    js = tmp_path / "eval.json"
    assert main(["evaluate", "--checkpoint", str(out / "best.pt"), "--no-progress", "-o", str(js),
                 "--cache-dir", str(root / "cache")]) == 0
    res = json.loads(js.read_text())
    assert res["meta"]["step"] == best["step"] and res["meta"]["n_pairs"] == 6  # a-d, every test pair
    assert main([*tiny_flags(root, out, iterations=8, **{"val-shapes": 2, "val-every": 2, "patience": 1}),
                 "--resume"]) == 0
    text = capsys.readouterr().out
    assert ("stopped early (patience)" in text) == (load_checkpoint(out / "checkpoint.pt")["step"] < 8)


def test_evaluate_a_shipped_model_caches_outside_the_package(trained, tiny_ds, tmp_path, monkeypatch, capsys):
    """Without --cache-dir the operators went beside the checkpoint: for a shipped model,
    inside the installed package. They go to the user cache of geofmap instead."""
    from geofmap_learn import pretrained

    models = tmp_path / "models"
    models.mkdir()
    pretrained.export(trained, "tiny", {"iterations": 3}, directory=models)
    monkeypatch.setattr(pretrained, "MODEL_DIR", models)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    js = tmp_path / "eval.json"
    assert main(["evaluate", "--checkpoint", "pretrained:tiny", "--root", str(tiny_ds / "shapes"), "--limit", "1",
                 "--no-progress", "-o", str(js)]) == 0
    assert json.loads(js.read_text())["meta"]["n_pairs"] == 1
    assert sorted(p.name for p in models.iterdir()) == ["tiny.json", "tiny.pt"]  # nothing written beside them
    assert any((tmp_path / "xdg" / "geofmap" / "learn").iterdir())


def test_evaluate_without_root_names_a_missing_checkpoint_root(trained, tmp_path, capsys):
    """Shipped models record the relative root they were trained from (``FAUST_r``): evaluated
    elsewhere without ``--root``, the error was the dataset loader's "folder not found:
    FAUST_r/shapes"; it now says to give ``--root``."""
    state = torch.load(trained, weights_only=True)
    state["config"]["root"] = "not_here/shapes"
    moved = tmp_path / "moved.pt"
    torch.save(state, moved)
    run_error(capsys, ["evaluate", "--checkpoint", str(moved), "--no-progress"],
              "the checkpoint's dataset root 'not_here/shapes' (folder) is not a folder here", "`--root`")


def test_learn_md_says_shipped_models_need_root():
    """docs/learn.md: a shipped model records its training root as given (FAUST_r, SMAL_r), so
    `geofmap-learn evaluate --checkpoint pretrained:NAME` needs `--root` elsewhere."""
    from geofmap_learn import pretrained

    roots = {pretrained.metadata(n)["config"]["root"] for n in pretrained.available()}
    assert roots == {"FAUST_r", "SMAL_r"}
    flat = " ".join((Path(__file__).resolve().parents[1] / "docs" / "learn.md").read_text().split())
    assert "a shipped model records its training root as it was given (`FAUST_r`, `SMAL_r`), so `--root` is needed" in flat


def test_evaluate_checks_its_outputs_before_evaluating(trained, tmp_path, capsys):
    (tmp_path / "adir").mkdir()
    run_error(capsys, ["evaluate", "--checkpoint", str(trained), "-o", str(tmp_path / "adir")],
              "`--output`", "is a folder, not a file")
    run_error(capsys, ["evaluate", "--checkpoint", str(trained), "--csv", str(tmp_path / "adir")],
              "`--csv`", "is a folder, not a file")
    same = str(tmp_path / "e.out")
    run_error(capsys, ["evaluate", "--checkpoint", str(trained), "-o", same, "--csv", same],
              "`--output` and `--csv` name the same file")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adir"]
