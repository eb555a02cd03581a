"""experiments/run.py: parking a run in git and resuming it in a fresh checkout."""

import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "experiments"))

import run as runpy_mod  # noqa: E402

from geofmap.datasets import turn_about_vertical  # noqa: E402
from geofmap_learn.config import TrainConfig  # noqa: E402
from geofmap_learn.training import build_model, load_checkpoint, save_checkpoint  # noqa: E402


@pytest.fixture
def dirs(tmp_path, monkeypatch):
    runs, parked = tmp_path / "runs", tmp_path / "checkpoints"
    monkeypatch.setattr(runpy_mod, "RUNS", runs)
    monkeypatch.setattr(runpy_mod, "PARKED", parked)
    return runs, parked


def _fake_run(runs, name, step):
    cfg = TrainConfig(width=8, n_blocks=1, out_channels=8, iterations=10)
    model = build_model(cfg)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    save_checkpoint(runs / name / "checkpoint.pt", model, opt, cfg, step, torch.Generator().manual_seed(0))
    (runs / name / "metrics.csv").write_text("step,loss\n1,2.0\n")


def test_park_then_unpark_in_a_fresh_checkout(dirs, capsys):
    runs, parked = dirs
    _fake_run(runs, "row_a", 7)
    runpy_mod.do_park("row_a")
    assert (parked / "row_a.pt").read_bytes() == (runs / "row_a" / "checkpoint.pt").read_bytes()
    assert (parked / "row_a.metrics.csv").read_text() == "step,loss\n1,2.0\n"
    assert "step 7" in capsys.readouterr().out
    # a fresh checkout: no runs folder; the parked run comes back, optimiser state included
    import shutil

    shutil.rmtree(runs)
    runpy_mod._unpark("row_a")
    state = load_checkpoint(runs / "row_a" / "checkpoint.pt")
    assert int(state["step"]) == 7 and state["optimizer"] is not None
    assert (runs / "row_a" / "metrics.csv").read_text() == "step,loss\n1,2.0\n"


def test_park_keeps_a_validated_runs_best_model_and_log(dirs):
    import shutil

    runs, parked = dirs
    _fake_run(runs, "row_v", 5)
    (runs / "row_v" / "validation.csv").write_text("step,val_fm\n5,3.0\n")
    shutil.copy(runs / "row_v" / "checkpoint.pt", runs / "row_v" / "best.pt")
    runpy_mod.do_park("row_v")
    assert (parked / "row_v.validation.csv").read_text() == "step,val_fm\n5,3.0\n"
    assert (parked / "row_v.best.pt").read_bytes() == (runs / "row_v" / "best.pt").read_bytes()
    shutil.rmtree(runs)
    runpy_mod._unpark("row_v")
    assert (runs / "row_v" / "validation.csv").read_text() == "step,val_fm\n5,3.0\n"
    assert int(load_checkpoint(runs / "row_v" / "best.pt")["step"]) == 5


def test_unpark_never_replaces_a_live_run(dirs):
    runs, parked = dirs
    _fake_run(runs, "row_b", 3)
    runpy_mod.do_park("row_b")
    _fake_run(runs, "row_b", 9)  # the run went on after parking
    runpy_mod._unpark("row_b")
    assert int(load_checkpoint(runs / "row_b" / "checkpoint.pt")["step"]) == 9


def test_park_without_a_run_says_so(dirs):
    with pytest.raises(SystemExit, match="row_c has no checkpoint"):
        runpy_mod.do_park("row_c")


def test_figures_curves_labels_writes_and_rejects_a_path(tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")
    import json

    import figures

    results, img = tmp_path / "results", tmp_path / "img"
    results.mkdir()
    img.mkdir()
    monkeypatch.setattr(figures, "RESULTS", results)
    monkeypatch.setattr(figures, "IMG", img)
    curve = {"thresholds": [0.0, 0.1, 0.2], "fm": [0.1, 0.8, 1.0], "nn": [0.0, 0.5, 0.9]}
    for name in ("faust_unsup_dfn_vanilla", "faust_sup_dfn_vanilla"):  # the same paper row name
        (results / f"{name}.json").write_text(json.dumps({"curves": curve}))
    seen = {}
    monkeypatch.setattr("geofmap.viz.plot_error_curves", lambda data, out, title: seen.update(
        labels=sorted(data), out=out, title=title))
    figures.curves(["faust_unsup_dfn_vanilla", "faust_sup_dfn_vanilla"], "sup.png", "T")
    assert seen["out"] == img / "sup.png" and seen["title"] == "T"
    assert seen["labels"] == ["DiffusionNet FM", "DiffusionNet NN", "faust_sup_dfn_vanilla FM",
                              "faust_sup_dfn_vanilla NN"]
    with pytest.raises(SystemExit, match="--out takes a file name"):
        figures.curves(["faust_sup_dfn_vanilla"], "../elsewhere.png", "T")
    with pytest.raises(SystemExit, match="no results with curves"):
        figures.curves(["faust_sup_dfn_feature"], "x.png", "T")


def test_every_row_has_a_valid_config_and_a_place_in_the_results_tables():
    import report

    tabled = {name for _, names in report.TABLES for name, _ in report.entries(names)}
    assert set(runpy_mod.ROWS) <= tabled, sorted(set(runpy_mod.ROWS) - tabled)
    assert tabled <= set(runpy_mod.ROWS), sorted(tabled - set(runpy_mod.ROWS))
    for name in runpy_mod.ROWS:
        cfg = runpy_mod.config_for(name)
        assert cfg.iterations == runpy_mod.ROWS[name][2]


def test_ship_rerecord_rewrites_the_record_and_only_a_results_file_of_the_same_step(
        tiny_dataset_root, tmp_path, monkeypatch):
    import json

    import ship

    from geofmap_learn import pretrained
    from geofmap_learn.evaluate import evaluate_model
    from geofmap_learn.training import ShapeStore, open_dataset

    root = tiny_dataset_root
    cfg = TrainConfig(dataset="folder", root=str(root / "shapes"), corres_dir=str(root / "corres"), split="all",
                      width=8, n_blocks=1, n_eig=32, k=10, out_channels=8, iterations=10)
    torch.manual_seed(0)
    model = build_model(cfg)
    ckpt = tmp_path / "ckpt.pt"
    save_checkpoint(ckpt, model, torch.optim.Adam(model.parameters()), cfg, 5, torch.Generator().manual_seed(0))
    models, results = tmp_path / "models", tmp_path / "results"
    models.mkdir()
    results.mkdir()
    monkeypatch.setattr(pretrained, "MODEL_DIR", models)
    monkeypatch.setattr(ship, "DATA", root)  # DATA / meta["dataset"] is the shapes folder
    monkeypatch.setattr(ship, "RESULTS", results)
    monkeypatch.setattr(ship, "RUNS", tmp_path / "runs")
    stale = [["a", "b", 99.0, 99.0], ["a", "c", 99.0, 99.0]]
    pretrained.export(ckpt, "tiny", {"name": "tiny", "row": "row_t", "dataset": "shapes", "extractor": "diffusionnet",
                                     "iterations": 5, "fm_error": 99.0, "nn_error": 99.0, "pairs": stale,
                                     "diagnostics": {}, "config": cfg.to_dict()})
    (results / "row_t.json").write_text(json.dumps({"meta": {"step": 5, "note": "kept"}, "pairs": [{}, {}]}))

    ship.rerecord("tiny")

    # the same weights evaluated directly on the same pairs
    net = pretrained.load("tiny")
    ds = open_dataset(net.config.replace(root=str(root / "shapes")))
    store = ShapeStore(ds, ["a", "b", "c"], net.config, cache_dir=tmp_path / "cache")
    ref = evaluate_model(net.model, store, [("a", "b"), ("a", "c")])
    rec = json.loads((models / "tiny.json").read_text())
    assert rec["fm_error"] == pytest.approx(ref.mean()["fm_error"]) and rec["fm_error"] != 99.0
    assert rec["nn_error"] == pytest.approx(ref.mean()["nn_error"])
    assert [p[:2] for p in rec["pairs"]] == [["a", "b"], ["a", "c"]]
    assert rec["evaluated_with"] == "python experiments/ship.py --rerecord tiny"
    assert set(rec["diagnostics"]) == {"properness", "basis_alignment", "completeness1"}
    row = json.loads((results / "row_t.json").read_text())
    assert row["meta"]["note"] == "kept" and "re_evaluated_with" in row["meta"] and "batchnorm" not in row["meta"]
    assert row["mean"]["fm_error"] == pytest.approx(rec["fm_error"]) and len(row["pairs"]) == 2

    # a results file of another step is left alone
    other = json.dumps({"meta": {"step": 4}, "pairs": [{}, {}]})
    (results / "row_t.json").write_text(other)
    ship.rerecord("tiny")
    assert (results / "row_t.json").read_text() == other
    # and so is one of the same step but another training time (the row retrained since it was shipped)
    retrained = json.dumps({"meta": {"step": 5, "train_seconds": 12.0}, "pairs": [{}, {}]})
    (results / "row_t.json").write_text(retrained)
    ship.rerecord("tiny")
    assert (results / "row_t.json").read_text() == retrained


def _as_row(monkeypatch, name, cfg, runs, results, parked):
    """Make ``cfg`` (trained in ``runs/name``) row ``name`` of run.py, with its folders in tmp."""
    monkeypatch.setattr(runpy_mod, "RUNS", runs)
    monkeypatch.setattr(runpy_mod, "RESULTS", results)
    monkeypatch.setattr(runpy_mod, "PARKED", parked)
    monkeypatch.setitem(runpy_mod.ROWS, name, (f"tiny {name}", {"loss": "unsupervised"}, cfg.iterations, (1.0, 1.0)))
    monkeypatch.setattr(runpy_mod, "config_for", lambda row, *a, **k: cfg)


def test_eval_of_a_validated_row_uses_best_pt_and_keeps_its_validation_log(
        four_dataset_root, tmp_path, monkeypatch):
    import json

    from geofmap_learn.training import train

    root = four_dataset_root  # a, b train; c, d validate
    runs, results = tmp_path / "runs", tmp_path / "results"
    cfg = TrainConfig(dataset="folder", root=str(root / "shapes"), corres_dir=str(root / "corres"), split="all",
                      width=8, n_blocks=1, n_eig=32, k=10, out_channels=8, iterations=4, checkpoint_every=2,
                      threads=1, val_shapes=2, val_every=2, out_dir=str(runs / "row_v"),
                      cache_dir=str(tmp_path / "cache"))
    res = train(cfg, progress=False)
    _as_row(monkeypatch, "row_v", cfg, runs, results, tmp_path / "checkpoints")
    runpy_mod.do_eval("row_v", progress=False)
    out = json.loads((results / "row_v.json").read_text())
    assert "fm_error_sym" not in out["mean"]  # no .sym.vts: plain errors only
    best = load_checkpoint(runs / "row_v" / "best.pt")
    assert out["meta"]["step"] == res["best_step"] == int(best["step"])
    sel = out["meta"]["selection"]
    assert sel["checkpoint"] == "best.pt" and sel["trained_to"] == 4
    assert sel["val_fm"] == pytest.approx(best["metrics"]["val_fm"])
    assert (results / "row_v.validation.csv").read_text() == (runs / "row_v" / "validation.csv").read_text()
    # the whole log, to step 4 (past the best step)
    assert (results / "row_v.metrics.csv").read_text() == (runs / "row_v" / "metrics.csv").read_text()
    assert (results / "row_v.metrics.csv").read_text().splitlines()[-1].startswith("4,")
    # validations at 2 and 4 only: a best.pt at step 3 is not the run's
    save_checkpoint(runs / "row_v" / "best.pt", build_model(cfg), None, cfg, 3, None)
    with pytest.raises(SystemExit, match=r"best.pt is at step 3, but the run's checkpoint records its best "
                                         rf"validation at step {int(best['step'])}"):
        runpy_mod.do_eval("row_v", progress=False)
    (runs / "row_v" / "best.pt").unlink()
    with pytest.raises(SystemExit, match="row_v validates during training but has no .*best.pt"):
        runpy_mod.do_eval("row_v", progress=False)


def test_eval_adds_symmetry_aware_errors_when_the_dataset_has_a_flipped_truth(
        tiny_dataset_root, tmp_path, monkeypatch):
    """With ``.sym.vts`` beside every shape, ``do_eval`` records fm_error_sym / nn_error_sym;
    with the identity as the "flip" they equal the plain errors pair by pair."""
    import json
    import shutil

    from geofmap_learn.training import train

    root = tmp_path / "ds"
    shutil.copytree(tiny_dataset_root, root)
    for vts in sorted((root / "corres").glob("*.vts")):  # a.vts .. c.vts (no .sym.vts yet)
        shutil.copy(vts, vts.with_suffix(".sym.vts"))
    runs, results = tmp_path / "runs", tmp_path / "results"
    cfg = TrainConfig(dataset="folder", root=str(root / "shapes"), corres_dir=str(root / "corres"), split="all",
                      width=8, n_blocks=1, n_eig=32, k=10, out_channels=8, iterations=2, checkpoint_every=2,
                      threads=1, out_dir=str(runs / "row_s"), cache_dir=str(tmp_path / "cache"))
    train(cfg, progress=False)
    _as_row(monkeypatch, "row_s", cfg, runs, results, tmp_path / "checkpoints")
    runpy_mod.do_eval("row_s", progress=False)
    out = json.loads((results / "row_s.json").read_text())
    assert out["pairs"] and all(r["fm_error_sym"] == pytest.approx(r["fm_error"]) and
                                r["nn_error_sym"] == pytest.approx(r["nn_error"]) for r in out["pairs"])
    assert out["mean"]["fm_error_sym"] == pytest.approx(out["mean"]["fm_error"])
    assert out["meta"]["eval_threads"] == torch.get_num_threads()
    # a quick look at the first pair has its own file: the full result stays as it was
    full = (results / "row_s.json").read_text()
    runpy_mod.do_eval("row_s", limit=1, progress=False)
    assert (results / "row_s.json").read_text() == full
    first = json.loads((results / "row_s_first1.json").read_text())
    assert first["meta"]["n_pairs"] == 1 and first["meta"]["n_pairs_total"] == len(out["pairs"]) == 3
    assert first["pairs"][0]["fm_error"] == pytest.approx(out["pairs"][0]["fm_error"])
    assert not (results / "row_s_first1.metrics.csv").exists()
    runpy_mod.do_eval("row_s", limit=3, progress=False)  # all the pairs: the full result, untagged
    assert not (results / "row_s_first3.json").exists()
    with pytest.raises(SystemExit, match="--limit must be >= 0, got -1"):
        runpy_mod.do_eval("row_s", limit=-1, progress=False)
    # --on another dataset goes through check_same_model, before any dataset is opened
    import geofmap_learn.training as training_mod

    monkeypatch.setattr(training_mod, "open_dataset", lambda *a, **k: pytest.fail("a dataset was opened"))
    own = json.loads(full)
    own["meta"]["step"] = 1
    (results / "row_s.json").write_text(json.dumps(own))
    with pytest.raises(SystemExit, match=r"row_s: the checkpoint is at step 2 .* the result of step 1 .*row_s.json"):
        runpy_mod.do_eval("row_s", progress=False, dataset="SCAPE", tag="_on_SCAPE")
    (results / "row_s.json").unlink()
    with pytest.raises(SystemExit, match="row_s has no result of its own"):
        runpy_mod.do_eval("row_s", progress=False, dataset="TOSCA_r", tag="_on_TOSCA_r")
    assert not list(results.glob("*_on_*"))


def test_generalisation_eval_refuses_a_model_other_than_the_rows(tmp_path):
    state = {"step": 200, "metrics": {"elapsed": 454.5}}
    with pytest.raises(SystemExit, match="faust_unsup_dfn_feature has no result of its own"):
        runpy_mod.check_same_model("faust_unsup_dfn_feature", state, results=tmp_path)
    own = {"meta": {"step": 1300, "train_seconds": 4758.7}}
    (tmp_path / "faust_unsup_dfn_feature.json").write_text(json.dumps(own))
    with pytest.raises(SystemExit, match=r"at step 200 \(454 s of training\), the result of step 1300 \(4759 s of training\)"):
        runpy_mod.check_same_model("faust_unsup_dfn_feature", state, results=tmp_path)
    with pytest.raises(SystemExit, match="another model"):  # same step, another run
        runpy_mod.check_same_model("faust_unsup_dfn_feature", {"step": 1300, "metrics": {"elapsed": 9.0}},
                                   results=tmp_path)
    assert runpy_mod.check_same_model("faust_unsup_dfn_feature", {"step": 1300, "metrics": {"elapsed": 4758.7}},
                                      results=tmp_path) is None
    # neither records a training time: the step alone decides (NaN never equals NaN)
    (tmp_path / "faust_unsup_dfn_feature.json").write_text(json.dumps({"meta": {"step": 1300, "train_seconds": None}}))
    assert runpy_mod.check_same_model("faust_unsup_dfn_feature", {"step": 1300, "metrics": {}}, results=tmp_path) is None
    with pytest.raises(SystemExit, match=r"\(9 s of training\), the result of step 1300 \(no recorded training "
                                         r"time\).*another model"):
        runpy_mod.check_same_model("faust_unsup_dfn_feature", {"step": 1300, "metrics": {"elapsed": 9.0}},
                                   results=tmp_path)
    # a snapshot's generalisation result is checked against the row's result at that step
    with pytest.raises(SystemExit, match=r"faust_unsup_dfn_feature_step1000.json\); evaluate .*--snapshot 1000"):
        runpy_mod.check_same_model("faust_unsup_dfn_feature", {"step": 1000, "metrics": {"elapsed": 9.0}},
                                   results=tmp_path, tag="_step1000")
    (tmp_path / "faust_unsup_dfn_feature_step1000.json").write_text(
        json.dumps({"meta": {"step": 1000, "train_seconds": 9.0}}))
    assert runpy_mod.check_same_model("faust_unsup_dfn_feature", {"step": 1000, "metrics": {"elapsed": 9.0}},
                                      results=tmp_path, tag="_step1000") is None
    # another run's snapshot at that step: the advice re-evaluates the snapshot, not the final checkpoint
    with pytest.raises(SystemExit, match=r"another model\. Evaluate the row again \(`run.py eval "
                                         r"faust_unsup_dfn_feature --snapshot 1000`\)"):
        runpy_mod.check_same_model("faust_unsup_dfn_feature", {"step": 1000, "metrics": {"elapsed": 5.0}},
                                   results=tmp_path, tag="_step1000")


def test_committed_generalisation_results_are_of_their_rows_models():
    import re

    found = sorted(runpy_mod.RESULTS.glob("*_on_*.json"))
    assert found  # the committed generalisation results (at least the shipped WKS model's)
    for path in found:
        meta = json.loads(path.read_text())["meta"]
        snap = re.search(r"_step\d+", path.stem)  # a snapshot's: of the row's result at that step
        own_file = runpy_mod.RESULTS / f"{meta['row']}{snap.group(0) if snap else ''}.json"
        own = json.loads(own_file.read_text())["meta"]
        assert (meta["step"], meta["train_seconds"]) == (own["step"], own["train_seconds"]), path.name


def test_store_for_holds_each_shape_of_the_pairs_once(tiny_dataset_root, tmp_path):
    from geofmap_learn.training import open_dataset

    root = tiny_dataset_root
    cfg = TrainConfig(dataset="folder", root=str(root / "shapes"), corres_dir=str(root / "corres"), split="all",
                      width=8, n_blocks=1, n_eig=32, k=10, out_channels=8)
    store = runpy_mod.store_for(open_dataset(cfg), [("c", "a"), ("a", "c")], cfg, cache_dir=tmp_path / "cache")
    assert sorted(store.ops) == ["a", "c"]
    assert any((tmp_path / "cache").iterdir())  # the operators went to the cache asked for


def test_rotation_probe_yaw_is_the_inverse_of_the_turn():
    import rotation_probe as rp

    rng = np.random.default_rng(0)
    ref = rng.normal(size=(50, 3)) + [0.3, -1.0, 2.0]
    for angle in (0.0, 25.0, 90.0, -140.0):
        turned = turn_about_vertical(ref, angle)
        assert np.allclose(turned[:, 1], ref[:, 1])  # about the vertical axis
        assert np.allclose(turned.mean(0), ref.mean(0))  # through the centroid
        yaw = rp.yaw_of(turned, ref)
        assert yaw == pytest.approx(-angle, abs=1e-9)
        assert np.allclose(turn_about_vertical(turned, yaw), ref)  # turning back by the yaw aligns


def test_rotation_probe_angle_gap_is_the_shortest_way_round():
    import rotation_probe as rp

    rng = np.random.default_rng(5)
    for a, b in rng.uniform(-720.0, 720.0, size=(200, 2)):
        brute = min(abs(a - b + 360.0 * k) for k in range(-5, 6))
        assert rp.angle_gap(a, b) == pytest.approx(brute, abs=1e-9) and 0.0 <= rp.angle_gap(a, b) <= 180.0
    assert rp.angle_gap(-170.0, 170.0) == pytest.approx(20.0) and rp.angle_gap(0.0, 180.0) == 180.0
    assert rp.facing_apart({"a": -91.0, "b": 0.0}, "a", "b") and not rp.facing_apart({"a": -179.0, "b": 179.0}, "a", "b")


def test_rotation_probe_extents_of_a_box():
    import rotation_probe as rp

    corners = np.array([[x, y, z] for x in (-1.0, 1.0) for y in (0.0, 3.0) for z in (2.0, 2.5)])
    assert rp.extents(corners).tolist() == [2.0, 3.0, 0.5]


def test_rotation_probe_shape_extents_of_real_shapes(monkeypatch, capsys, tmp_path):
    """Per shape, relative to the largest extent (FAUST_r is y-up: y is 1); an unknown shape
    or dataset is refused naming it."""
    import rotation_probe as rp
    from conftest import data_path

    data_path("FAUST_r")
    monkeypatch.setattr(rp, "DATA", data_path())
    (name, rel), = rp.print_shape_extents("FAUST_r", ["tr_reg_080"])
    from geofmap.io import load_mesh

    v = load_mesh(data_path("FAUST_r", "shapes", "tr_reg_080.off")).vertices  # the file, read directly
    ext = v.max(axis=0) - v.min(axis=0)
    assert name == "tr_reg_080" and rel[1] == 1.0 and np.allclose(rel, ext / ext.max())
    assert "tr_reg_080" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="FAUST_r has no shape nope"):
        rp.print_shape_extents("FAUST_r", ["tr_reg_080", "nope"])
    with monkeypatch.context() as m:  # a known dataset missing from the data folder
        m.setattr(rp, "DATA", tmp_path)
        with pytest.raises(SystemExit, match="--shape-extents: SCAPE is absent from"):
            rp.print_shape_extents("SCAPE", ["a"])
    with pytest.raises(SystemExit, match="--shape-extents: 'pyFM_examples' is not a dataset"):
        rp.print_shape_extents("pyFM_examples", ["a"])
    with pytest.raises(SystemExit):  # a dataset without a shape
        rp.main(["--shape-extents", "FAUST_r"])
    assert "--shape-extents takes a dataset and at least one shape" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # two modes that print and stop: neither silently wins
        rp.main(["--extents", "--shape-extents", "FAUST_r", "tr_reg_080"])
    assert "--extents prints and stops: give it alone, not with --shape-extents" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        rp.main(["faust_unsup_dgcnn_ours", "--shape-extents", "FAUST_r", "tr_reg_080"])
    assert "not with the rows ['faust_unsup_dgcnn_ours']" in capsys.readouterr().err


def test_report_symmetric_table_lists_only_results_with_symmetry_aware_errors(tmp_path, monkeypatch):
    import json

    import report

    monkeypatch.setattr(report, "RESULTS", tmp_path)
    assert "No results with symmetry-aware errors" in report.symmetric_table()
    meta = {"n_pairs": 190, "n_pairs_total": 190}
    (tmp_path / "faust_unsup_dgcnn_ours.json").write_text(json.dumps(
        {"mean": {"fm_error": 20.0, "nn_error": 10.0, "fm_error_sym": 5.0, "nn_error_sym": 10.0}, "meta": meta}))
    (tmp_path / "faust_unsup_dgcnn_vanilla.json").write_text(json.dumps(
        {"mean": {"fm_error": 20.0, "nn_error": 10.0}, "meta": meta}))
    text = report.symmetric_table()
    assert "`faust_unsup_dgcnn_ours`" in text and "vanilla" not in text
    assert "| 20.00 | 10.00 | 5.00 | 10.00 | 75% / 0% | 190 pairs |" in text


def test_threads_probe_refuses_bad_counts():
    import threads_probe

    for argv in (["row", "--pairs", "0"], ["row", "--threads", "1", "0"]):
        with pytest.raises(SystemExit, match="must be >= 1"):
            threads_probe.main(argv)


def test_adjoint_probe_hard_maps_against_brute_force():
    import adjoint_probe as ap

    from geofmap.conversion import nearest_neighbors

    rng = np.random.default_rng(3)
    e1, e2 = rng.normal(size=(40, 5)) * rng.uniform(0.2, 3.0, size=(40, 1)), rng.normal(size=(33, 5))
    dot = [int(np.argmax([e2[i] @ e1[j] for j in range(40)])) for i in range(33)]
    near = [int(np.argmin([np.sum((e2[i] - e1[j]) ** 2) for j in range(40)])) for i in range(33)]
    assert ap.hard_map(e1, e2, "dot", block=7).tolist() == dot
    assert ap.hard_map(e1, e2, "euclidean", block=7).tolist() == near
    assert np.array_equal(ap.hard_map(e1, e2, "euclidean"), nearest_neighbors(e1, e2))
    assert dot != near  # rows of unequal norms: the scalar product is not the nearest neighbour
    with pytest.raises(ValueError, match="`similarity` must be one of"):
        ap.hard_map(e1, e2, "cosine")


def test_adjoint_probe_of_the_identity_fmap_on_one_shape():
    """C = I between a shape and itself: the nearest-neighbour map is the identity (error 0,
    every vertex reached); the scalar product's is not, and its soft proper fmap is further from C."""
    import adjoint_probe as ap

    from geofmap.shapes import bumpy_shape
    from geofmap_learn.operators import compute_operators

    mesh = bumpy_shape(2, seed=0)
    ops = compute_operators(mesh, k=12, gradients=False, dtype=torch.float64)
    ident = np.arange(mesh.n_vertices)
    cols = ap.pair_probe(np.eye(8), ops, ops, mesh, ident, ident, temperature=0.07)
    assert cols["error_euclidean"] == 0.0 and cols["reach_euclidean"] == 1.0
    assert cols["reach_dot"] < 1.0 and cols["error_dot"] > 0.0
    assert cols["properness_euclidean"] < cols["properness_dot"]


@pytest.mark.parametrize("smooth", [False, True])
def test_threads_probe_layers_is_zero_for_the_same_count(tiny_dataset_root, tmp_path, monkeypatch, smooth):
    """Each inner layer of a DGCNN (smoothed or not) and its output, with 1 thread twice:
    nothing differs, and the k-NN rows are counted for the two layers that build graphs."""
    import threads_probe

    root = tiny_dataset_root
    runs = tmp_path / "runs"
    cfg = TrainConfig(dataset="folder", root=str(root / "shapes"), corres_dir=str(root / "corres"), split="all",
                      extractor="dgcnn", smooth=smooth, n_eig=32, k=10, out_channels=8, iterations=1,
                      out_dir=str(runs / "row_d"), cache_dir=str(tmp_path / "cache"))
    torch.manual_seed(0)
    model = build_model(cfg)
    save_checkpoint(runs / "row_d" / "checkpoint.pt", model, None, cfg, 1, None)
    _as_row(monkeypatch, "row_d", cfg, runs, tmp_path / "results", tmp_path / "checkpoints")
    rows = threads_probe.layers("row_d", [1, 1])
    assert [r[0] for r in rows] == ["k-NN of the same input"] + [f"layer {i}" for i in range(6)] + ["output"]
    assert all(d == [0.0, 0.0] for _, d, _ in rows)
    assert [g for _, _, g in rows] == [[0, 0]] * 3 + [None] * 5


def _pairs_result(names, errors):
    """Per-pair result rows ``(shape1, shape2)`` with ``(fm_error, nn_error)``."""
    return [{"shape1": a, "shape2": b, "fm_error": fm, "nn_error": nn} for (a, b), (fm, nn) in zip(names, errors)]


def _write_results(folder, dataset, pairs, *names):
    """A result file ``NAME.json`` per name with these pairs, evaluated on ``dataset``."""
    import json

    for name in names:
        (folder / f"{name}.json").write_text(json.dumps({"pairs": pairs, "meta": {"dataset": dataset}}))


def test_report_pose8_table_splits_the_pairs_by_pose_8(tmp_path, monkeypatch, capsys):

    import report

    monkeypatch.setattr(report, "RESULTS", tmp_path)
    pairs = _pairs_result([("tr_reg_080", "tr_reg_088"), ("tr_reg_098", "tr_reg_099"), ("tr_reg_080", "tr_reg_081")],
                          [(40.0, 30.0), (20.0, 10.0), (3.0, 2.0)])
    _write_results(tmp_path, "FAUST_r", pairs, "faust_unsup_dgcnn_vanilla")
    _write_results(tmp_path, "SMAL_r", pairs, "smal_sup_dfn_vanilla")  # not FAUST_r: left out
    text = report.pose8_table()
    assert "| `faust_unsup_dgcnn_vanilla` | DGCNN | 2 / 1 | 30.00 / 20.00 | 3.00 / 2.00 |  |  |" in text
    assert "smal" not in text
    # any shapes, from the command line: the pairs with tr_reg_081 against the two others
    _write_results(tmp_path, "FAUST_r", pairs, "faust_unsup_dgcnn_ours")
    report.main(["--split", "tr_reg_081", "--rows", "faust_unsup_dgcnn_ours"])
    out = capsys.readouterr().out
    assert "| `faust_unsup_dgcnn_ours` | DGCNN - Ours | 1 / 2 | 3.00 / 2.00 | 30.00 / 20.00 |  |  |" in out
    assert "pairs: tr_reg_081 / other" in out and "faust_unsup_dgcnn_vanilla" not in out
    with pytest.raises(SystemExit, match="--split prints a table of its own"):
        report.main(["--split", "tr_reg_081", "--update", str(tmp_path / "page.md")])
    # a snapshot by its ROW_stepN name
    _write_results(tmp_path, "FAUST_r", pairs[:2], "faust_unsup_dgcnn_ours_step1000")
    report.main(["--split", "tr_reg_088", "tr_reg_099", "--rows", "faust_unsup_dgcnn_ours_step1000"])
    out = capsys.readouterr().out
    assert "| `faust_unsup_dgcnn_ours_step1000` | DGCNN - Ours | 2 / 0 | 30.00 / 20.00 |  |" in out
    assert "pairs: tr_reg_088, tr_reg_099 / other" in out
    # a generalisation result, by --dataset: read from ROW_on_DATASET.json, the table results left out
    tosca = _pairs_result([("david0", "michael0"), ("david0", "victoria0")], [(50.0, 40.0), (10.0, 6.0)])
    _write_results(tmp_path, "TOSCA_r", tosca, "faust_unsup_dgcnn_ours_on_TOSCA_r")
    report.main(["--split", "victoria0", "--dataset", "TOSCA_r"])
    out = capsys.readouterr().out
    assert "| `faust_unsup_dgcnn_ours_on_TOSCA_r` | DGCNN - Ours | 1 / 1 | 10.00 / 6.00 | 50.00 / 40.00 |" in out
    assert "tr_reg" not in out and "faust_unsup_dgcnn_vanilla" not in out
    # mistakes are named, never an empty or plausible table
    with pytest.raises(SystemExit, match="--split: no pair of the chosen results on FAUST_r has the shape.s. "
                                         "tr_reg_87"):
        report.main(["--split", "tr_reg_87", "--rows", "faust_unsup_dgcnn_ours"])
    with pytest.raises(SystemExit, match="--rows: no result on FAUST_r for faust_unsup_dgcnn_our$"):
        report.main(["--split", "tr_reg_081", "--rows", "faust_unsup_dgcnn_our"])
    with pytest.raises(SystemExit, match="--dataset: no results on SCAPE"):
        report.main(["--split", "mesh000", "--dataset", "SCAPE"])
    with pytest.raises(SystemExit):
        report.main(["--rows", "faust_unsup_dgcnn_ours"])
    assert "--dataset and --rows go with --split" in capsys.readouterr().err


def test_report_targets_table_judges_each_row_against_the_paper(tmp_path, monkeypatch):
    import json

    import report

    monkeypatch.setattr(report, "RESULTS", tmp_path)

    def write(name, fm, nn, n_pairs=190, total=190):
        meta = {"dataset": "FAUST_r", "split": "test", "n_pairs": n_pairs, "n_pairs_total": total}
        (tmp_path / f"{name}.json").write_text(json.dumps({"mean": {"fm_error": fm, "nn_error": nn}, "meta": meta}))

    write("faust_unsup_dgcnn_ours", 3.0, 3.2)  # paper 3.9 / 2.8: NN above the paper, within 10 % of FM
    write("faust_sup_dgcnn_ours", 2.0, 2.2)  # paper 2.6 / 2.6, NN / FM = 1.10: met
    write("faust_sup_dfn_feature", 2.0, 1.9, n_pairs=60)  # paper 2.6 / 2.0: met, on part of the pairs
    write("faust_unsup_dgcnn_vanilla", 4.0, 9.0)  # NN / FM 2.25: the gap
    write("faust_sup_dgcnn_vanilla", 4.0, 4.42)  # NN / FM 1.105: a gap, though 1.10 to two decimals
    write("smal_sup_dgcnn_vanilla", 0.0, 0.0)  # FM 0 (no division by it): NN / FM taken as 1, no gap
    write("smal_unsup_dgcnn_ours", float("nan"), 5.0)  # a non-finite mean: judged neither way
    text = report.targets_table()
    lines = {ln.split(" | ")[0][2:]: ln for ln in text.splitlines()[2:]}
    assert lines["`faust_unsup_dgcnn_ours`"].endswith(
        "| 3.9 / 2.8 | 3.00 / 3.20 | -23.1 % | +14.3 % | 0.718 | 1.067 | missed: NN above the paper |")
    assert lines["`faust_sup_dgcnn_ours`"].endswith("| 1.100 | met |")
    assert lines["`faust_sup_dfn_feature`"].endswith("| met (**first 60 of 190 pairs only**) |")
    assert lines["`faust_unsup_dgcnn_vanilla`"].endswith("| 2.385 | 2.250 | gap shown |")
    assert lines["`faust_sup_dgcnn_vanilla`"].endswith("| 1.105 | gap shown |")
    assert lines["`smal_sup_dgcnn_vanilla`"].endswith("| 0.00 / 0.00 | -100.0 % | -100.0 % | 2.217 | 1.000 | no NN gap |")
    assert lines["`smal_unsup_dgcnn_ours`"].endswith("| nan / 5.00 |  |  |  |  | no valid result (a non-finite mean) |")
    assert lines["`smal_sup_dgcnn_ours`"].endswith("| 5.0 / 4.8 | not run |  |  |  |  | not run |")
    assert "smal_heading" not in text and "abl_" not in text  # no paper numbers / not Tables 1-3
    assert text.count("| modified |") == sum(" - Ours" in report.ROWS[n][0] for _, names in report.TABLES[:3]
                                            for n, _ in report.entries(names))
    n_rows = sum(1 for _, names in report.TABLES[:3] for n, _ in report.entries(names)
                 if None not in report.ROWS[n][3])
    assert report.targets_summary() == (
        "Of the 3 modified rows run (1 of them on part of their test pairs), 2 meet all three targets, 3 have FM "
        "at or below the paper's, 2 NN at or below the paper's, and 3 NN within 10 % of FM (or below it). Of the "
        "3 vanilla rows run, 2 show the NN gap. "
        f"Rows not run: {n_rows - 7}. Rows without a valid result (a non-finite mean): 1.")
    for name in ("faust_unsup_dgcnn_ours", "faust_sup_dgcnn_ours", "faust_unsup_dgcnn_vanilla",
                 "smal_sup_dgcnn_vanilla", "smal_unsup_dgcnn_ours"):
        (tmp_path / f"{name}.json").unlink()
    assert report.targets_summary().startswith(  # one of each, in the singular
        "Of the 1 modified row run (on part of its test pairs), 1 meets all three targets, 1 has FM "
        "at or below the paper's, 1 NN at or below the paper's, and 1 NN within 10 % of FM (or below it). Of the "
        "1 vanilla row run, 1 shows the NN gap.")


def test_report_heading_table_splits_smal_pairs_by_the_probe_flags(tmp_path, monkeypatch):
    import json

    import report

    monkeypatch.setattr(report, "RESULTS", tmp_path)
    assert report.heading_table().startswith("Not run")
    flags = [{"shape1": "cow2", "shape2": "fox", "facing_apart": True},
             {"shape1": "cow2", "shape2": "hippos", "facing_apart": False},
             {"shape1": "fox", "shape2": "hippos", "facing_apart": True}]
    (tmp_path / report.SMAL_HEADING_SPLIT).write_text(json.dumps({"pairs": flags}))
    pairs = _pairs_result([("fox", "cow2"), ("cow2", "hippos"), ("fox", "hippos")],  # fox / cow2: either direction
                          [(40.0, 30.0), (3.0, 2.0), (20.0, 10.0)])
    _write_results(tmp_path, "SMAL_r", pairs, "smal_heading_unsup_dgcnn_ours")
    _write_results(tmp_path, "FAUST_r", pairs, "faust_unsup_dgcnn_vanilla")  # not SMAL_r: left out
    text = report.heading_table()
    assert ("| `smal_heading_unsup_dgcnn_ours` | DGCNN - Ours, SMAL_r turned onto one heading (oracle) | 2 / 1 "
            "| 30.00 / 20.00 | 3.00 / 2.00 | 21.00 / 14.00 |") in text
    assert "faust" not in text
    _write_results(tmp_path, "SMAL_r", pairs + _pairs_result([("cow2", "lion3")], [(1.0, 1.0)]), "smal_unsup_dgcnn_ours")
    text = report.heading_table()  # a pair the split lacks: that row says so, the others stay
    assert "| `smal_unsup_dgcnn_ours` | DGCNN - Ours | split unavailable: pair cow2 / lion3 is not in " in text
    assert "| 30.00 / 20.00 | 3.00 / 2.00 | 21.00 / 14.00 |" in text


def test_figures_dirichlet_ratio_of_two_eigenfunctions_is_their_eigenvalue_ratio():
    import figures

    from geofmap.shapes import bumpy_shape
    from geofmap.spectral import laplacian_basis

    mesh = bumpy_shape(2, seed=1)
    basis = laplacian_basis(mesh, 12)
    phi, lam = basis.evecs, basis.evals
    # eigenfunctions have zero mean (M-orthogonal to the constant), so the centring leaves them
    assert figures.dirichlet_ratio(mesh, phi[:, 8], phi[:, 2]) == pytest.approx(lam[2] / lam[8], rel=1e-8)
    assert figures.dirichlet_ratio(mesh, phi[:, 3] + 5.0, 2.0 * phi[:, 3]) == pytest.approx(1.0, rel=1e-8)


def test_figures_smoothing_renders_a_smoothed_row_and_skips_the_others(tiny_dataset_root, tmp_path, monkeypatch,
                                                                       capsys):
    import figures

    root = tiny_dataset_root
    runs, img = tmp_path / "runs", tmp_path / "img"
    rows = {}
    for name, smooth in (("row_s", True), ("row_p", False)):
        rows[name] = TrainConfig(dataset="folder", root=str(root / "shapes"), corres_dir=str(root / "corres"),
                                 split="all", extractor="dgcnn", smooth=smooth, n_eig=32, k=10, out_channels=8,
                                 iterations=1, out_dir=str(runs / name), cache_dir=str(tmp_path / "cache"))
        torch.manual_seed(0)
        save_checkpoint(runs / name / "checkpoint.pt", build_model(rows[name]), None, rows[name], 1, None)
    rows["row_none"] = TrainConfig(out_dir=str(runs / "row_none"))  # never trained
    _as_row(monkeypatch, "row_s", rows["row_s"], runs, tmp_path / "results", tmp_path / "checkpoints")
    monkeypatch.setattr(runpy_mod, "config_for", lambda row, *a, **k: rows[row])
    monkeypatch.setattr(figures, "IMG", img)
    figures.smoothing(["row_s", "row_p", "row_none"], layer=1, shapes=("a", "b"))
    out = capsys.readouterr().out
    assert (img / "smoothing_row_s_layer1.png").stat().st_size > 0
    assert not (img / "smoothing_row_p_layer1.png").exists()
    assert "skip row_p: its extractor is not smoothed" in out and "skip row_none" in out
    ratios = [float(line.rsplit(" ", 1)[1]) for line in out.splitlines() if "Dirichlet energy" in line]
    assert len(ratios) == 2 and all(0.0 < r < 1.0 for r in ratios)  # diffusion lowers the energy
    with pytest.raises(SystemExit, match="--layer must lie in"):
        figures.smoothing(["row_s"], layer=6, shapes=("a", "b"))


def test_ship_takes_best_pt_for_a_row_selected_on_validation(tiny_dataset_root, tmp_path, monkeypatch):
    import json

    import ship

    from geofmap_learn import pretrained

    root = tiny_dataset_root
    cfg = TrainConfig(dataset="folder", root=str(root / "shapes"), corres_dir=str(root / "corres"), split="all",
                      width=8, n_blocks=1, n_eig=32, k=10, out_channels=8, iterations=4, val_shapes=2)
    runs, results, models = tmp_path / "runs", tmp_path / "results", tmp_path / "models"
    results.mkdir()
    models.mkdir()
    weights = {}
    for step, fname in ((2, "best.pt"), (4, "checkpoint.pt")):
        torch.manual_seed(step)
        model = build_model(cfg)
        weights[step] = next(iter(model.state_dict().values())).clone()
        save_checkpoint(runs / "row_v" / fname, model, None, cfg, step, None, metrics={"elapsed": step / 2})
    monkeypatch.setattr(pretrained, "MODEL_DIR", models)
    monkeypatch.setattr(ship, "RESULTS", results)
    monkeypatch.setattr(ship, "RUNS", runs)
    monkeypatch.setitem(runpy_mod.ROWS, "row_v", ("tiny validated", {}, 4, (1.0, 1.0)))
    selection = {"checkpoint": "best.pt", "val_fm": 3.0, "val_nn": 2.5, "trained_to": 4}
    meta = {"step": 2, "train_seconds": 1.0, "split": "test", "protocol": "unordered", "n_pairs": 1,
            "config": cfg.to_dict(), "selection": selection}
    res = {"meta": meta, "mean": {"fm_error": 5.0, "nn_error": 4.0, "properness": 1.0, "basis_alignment": 2.0,
                                  "completeness1": 0.9},
           "pairs": [{"shape1": "a", "shape2": "b", "fm_error": 5.0, "nn_error": 4.0}]}
    (results / "row_v.json").write_text(json.dumps(res))
    ship.main(["row_v", "tiny_v"])
    rec = json.loads((models / "tiny_v.json").read_text())
    assert rec["iterations"] == 2 and rec["selection"] == selection
    assert rec["training_data"] == "folder split 'all', its last 2 shapes held out for validation"
    net = pretrained.load("tiny_v")
    torch.testing.assert_close(next(iter(net.model.state_dict().values())), weights[2])  # best.pt's weights
    # without the selection the results (step 2) do not describe checkpoint.pt (step 4): refused
    res["meta"] = {k: v for k, v in meta.items() if k != "selection"}
    (results / "row_v.json").write_text(json.dumps(res))
    with pytest.raises(SystemExit, match=r"ship row_v: the checkpoint is at step 4 \(2 s of training\), the "
                                         r"result of step 2 \(1 s of training\)"):
        ship.main(["row_v", "tiny_w"])
    # the same step but another training time: a retraining from scratch, another model, refused
    res["meta"] = dict(meta, train_seconds=7.0)
    (results / "row_v.json").write_text(json.dumps(res))
    with pytest.raises(SystemExit, match=r"ship row_v: the checkpoint is at step 2 \(1 s of training\), the "
                                         r"result of step 2 \(7 s of training\): another model"):
        ship.main(["row_v", "tiny_w"])
    assert not (models / "tiny_w.json").exists()


def test_figures_default_rows_are_rows_and_have_results_files():
    import figures

    for name in figures.DEFAULT_CURVES + figures.DEFAULT_FEATURES:
        assert name in runpy_mod.ROWS, name
    for name in figures.DEFAULT_CURVES:  # the committed curves figure is drawn from these files
        assert (runpy_mod.RESULTS / f"{name}.json").is_file(), name


def test_rotation_probe_facing_apart_on_the_circle():
    import rotation_probe as rp

    yaws = {"a": 170.0, "b": -170.0, "c": 40.0, "d": -60.0}
    assert not rp.facing_apart(yaws, "a", "b")  # 20 degrees apart across +-180
    assert rp.facing_apart(yaws, "a", "c") and rp.facing_apart(yaws, "c", "d")
    assert rp.facing_apart(yaws, "b", "d")  # |-170 - -60| = 110
    yaws["d"] = -81.0
    assert not rp.facing_apart(yaws, "b", "d")


def test_rotation_probe_without_rows_is_refused(capsys):
    import rotation_probe as rp

    with pytest.raises(SystemExit):
        rp.main(["--align", "cow2"])  # cow2 is read as the SHAPE: no row is left
    assert "give at least one row" in capsys.readouterr().err


def _turned_copy_dataset(tiny_dataset_root, tmp_path):
    """A folder dataset of the tiny shapes a and b, and a2: a rigid copy of a turned by 120
    degrees about y (with a's correspondences)."""
    import shutil

    from geofmap.io import load_mesh, save_mesh
    from geofmap.mesh import Mesh

    root = tmp_path / "ds"
    (root / "shapes").mkdir(parents=True)
    (root / "corres").mkdir()
    for n in ("a", "b"):
        shutil.copy(tiny_dataset_root / "shapes" / f"{n}.off", root / "shapes" / f"{n}.off")
        shutil.copy(tiny_dataset_root / "corres" / f"{n}.vts", root / "corres" / f"{n}.vts")
    a = load_mesh(root / "shapes" / "a.off")
    save_mesh(Mesh(turn_about_vertical(a.vertices, 120.0), a.faces), root / "shapes" / "a2.off")
    shutil.copy(root / "corres" / "a.vts", root / "corres" / "a2.vts")
    return root


def test_rotation_probe_aligned_measures_and_undoes_a_turn(tiny_dataset_root, tmp_path, monkeypatch):
    """A dataset of a, b and a2, a rigid copy of a turned by 120 degrees about y: the probe
    measures a2's yaw as -120, splits the pairs by facing, and its oracle input for a2 is a's
    input again (up to a translation); its 'as given' rows are the plain evaluation's."""
    import rotation_probe as rp

    from geofmap_learn.evaluate import evaluate_model
    from geofmap_learn.training import open_dataset

    root = _turned_copy_dataset(tiny_dataset_root, tmp_path)
    runs = tmp_path / "runs"
    cfg = TrainConfig(dataset="folder", root=str(root / "shapes"), corres_dir=str(root / "corres"), split="all",
                      extractor="dgcnn", n_eig=32, k=10, out_channels=8, iterations=1,
                      out_dir=str(runs / "row_r"), cache_dir=str(tmp_path / "cache"))
    torch.manual_seed(0)
    save_checkpoint(runs / "row_r" / "checkpoint.pt", build_model(cfg), None, cfg, 1, None)
    _as_row(monkeypatch, "row_r", cfg, runs, tmp_path / "results", tmp_path / "checkpoints")

    out = rp.aligned("row_r", "a")
    assert out["yaws_deg"]["a2"] == pytest.approx(-120.0, abs=1e-6)
    assert out["yaws_deg"]["a"] == pytest.approx(0.0, abs=1e-6)
    apart = {(p["shape1"], p["shape2"]): p["facing_apart"] for p in out["pairs"]}
    assert apart == {("a", "a2"): True, ("a", "b"): abs(out["yaws_deg"]["b"]) > 90,
                     ("a2", "b"): abs(out["yaws_deg"]["b"] + 120.0) > 90}
    by_case = {(r["case"], r["pairs"]): r for r in out["rows"]}
    assert by_case[("as given", "all")]["n_pairs"] == 3

    state, model, saved = runpy_mod.load_row("row_r")
    ds = open_dataset(saved)
    pairs = ds.pairs("test", "unordered")
    store = runpy_mod.store_for(ds, pairs, saved)
    plain = evaluate_model(model, store, pairs).rows
    assert [p["fm_error_given"] for p in out["pairs"]] == pytest.approx([r["fm_error"] for r in plain])
    turned = rp._Turned(store, out["yaws_deg"]).network_input("a2").double().numpy()
    given = store.network_input("a").double().numpy()
    assert np.allclose(turned - turned.mean(0), given - given.mean(0), atol=1e-5)
    by_pair = {(p["shape1"], p["shape2"]): p for p in out["pairs"]}
    assert by_pair[("a", "a2")]["fm_error_turned"] != by_pair[("a", "a2")]["fm_error_given"]  # the turn was used
    assert not np.allclose(store.network_input("a2").double().numpy(), given, atol=1e-2)
    with pytest.raises(SystemExit, match="not a test shape"):
        rp.aligned("row_r", "zzz")


def test_rotation_probe_objective_reads_the_training_maps(tiny_dataset_root, tmp_path, monkeypatch):
    """On a, b and a2 (a rigid copy of a turned by 120 degrees): the ground-truth fmap of
    (a, a2) is orthogonal and commutes, so its eq. 8 and commutativity terms vanish; the
    turned-back (a, a2) pair reads what the model reads on a against itself; the 'given'
    parts are those of the proper fmaps the training loss sees."""
    import rotation_probe as rp

    from geofmap import conversion
    from geofmap_learn import functional as Fm
    from geofmap_learn.evaluate import descriptors, evaluating
    from geofmap_learn.training import open_dataset

    root = _turned_copy_dataset(tiny_dataset_root, tmp_path)
    runs = tmp_path / "runs"
    cfg = TrainConfig(dataset="folder", root=str(root / "shapes"), corres_dir=str(root / "corres"), split="all",
                      extractor="dgcnn", properness="feature", n_eig=32, k=10, out_channels=8, iterations=1,
                      out_dir=str(runs / "row_o"), cache_dir=str(tmp_path / "cache"))
    torch.manual_seed(0)
    save_checkpoint(runs / "row_o" / "checkpoint.pt", build_model(cfg), None, cfg, 1, None)
    _as_row(monkeypatch, "row_o", cfg, runs, tmp_path / "results", tmp_path / "checkpoints")

    out = rp.objective("row_o", "a")
    assert out["maps_read"] == "proper"
    by_pair = {(p["shape1"], p["shape2"]): p for p in out["pairs"]}
    assert set(by_pair) == {("a", "a2"), ("a", "b"), ("a2", "b")}
    twin = by_pair[("a", "a2")]
    assert twin["facing_apart"]
    assert twin["eq8_truth"] < 1e-6 and twin["commute_truth"] < 1e-6
    assert by_pair[("a", "b")]["eq8_truth"] > 1e-3  # two different shapes: not a trivial zero
    # turned back, a2's features are a's: the hard NN map is the identity, i.e. the truth
    assert twin["to_truth_turned_nn"] < 1e-8 and twin["eq8_turned_nn"] < 1e-6
    assert twin["to_truth_given_nn"] > 1e-2

    state, model, saved = runpy_mod.load_row("row_o")
    store = runpy_mod.store_for(open_dataset(saved), list(by_pair), saved)
    oa, oa2 = store.ops["a"], store.ops["a2"]
    g = (store.gt_fmap("a", "a2", 10), store.gt_fmap("a2", "a", 10))
    with evaluating(model):
        fa, fa2 = model.features(store.network_input("a"), oa), model.features(store.network_input("a2"), oa2)
        for case, f2 in (("given", fa2), ("turned", fa)):  # turned back, a2's input is a's
            c12, c21 = model.fmaps(fa, f2, oa, oa2)
            p12, p21 = model.proper_fmaps(fa, f2, c12, c21, oa, oa2)
            want = rp.objective_parts(p12, p21, *g, oa.evals, oa2.evals)
            for part in rp.OBJECTIVE_PARTS:
                assert twin[f"{part}_{case}"] == pytest.approx(want[part], rel=1e-3, abs=1e-5), (case, part)
    assert twin["to_truth_given"] != pytest.approx(twin["to_truth_turned"])  # the turn changes what is read
    # (a, b): two shapes with different correspondences; the hard NN fmaps and the truth
    # rebuilt from the core's NN map (p2p_21: vertices of b into a) and the dataset's truth
    ob, pair = store.ops["b"], by_pair[("a", "b")]
    va, vb = store.vts["a"], store.vts["b"]
    assert not torch.equal(va, vb)
    phi_a, phi_b = oa.evecs[:, :10], ob.evecs[:, :10]
    with evaluating(model):
        fb = model.features(store.network_input("b"), ob)
    da, db = (np.asarray(descriptors(model, f)) for f in (fa, fb))
    nn_ba = torch.as_tensor(conversion.features_to_p2p(da, db))  # for each vertex of b, one of a
    nn_ab = torch.as_tensor(conversion.features_to_p2p(db, da))
    nn_12, nn_21 = Fm.gt_fmap(nn_ba[vb], vb, phi_a, phi_b), Fm.gt_fmap(nn_ab[va], va, phi_b, phi_a)
    t_12, t_21 = Fm.gt_fmap(va, vb, phi_a, phi_b), Fm.gt_fmap(vb, va, phi_b, phi_a)
    for case, (m12, m21) in (("given_nn", (nn_12, nn_21)), ("truth", (t_12, t_21))):
        want = rp.objective_parts(m12, m21, t_12, t_21, oa.evals, ob.evals)
        for part in rp.OBJECTIVE_PARTS:
            assert pair[f"{part}_{case}"] == pytest.approx(want[part], rel=1e-4, abs=1e-6), (case, part)
    assert pair["to_truth_given_nn"] > 1e-2
    n_apart = sum(p["facing_apart"] for p in out["pairs"])
    counts = {r["pairs"]: r["n_pairs"] for r in out["summary"]}
    assert counts == {k: v for k, v in (("all", 3), ("facing apart", n_apart), ("facing alike", 3 - n_apart)) if v}
    assert counts["all"] == 3 and out["summary"][0]["eq8_truth"] == pytest.approx(
        np.mean([p["eq8_truth"] for p in out["pairs"]]))
    with pytest.raises(SystemExit, match="not a test shape"):
        rp.objective("row_o", "zzz")
    # --snapshot: the run's model of that step, the same truth
    torch.manual_seed(5)
    save_checkpoint(runs / "row_o" / "snapshots" / "step_000005.pt", build_model(cfg), None, cfg, 5, None)
    snap = rp.objective("row_o", "a", snapshot=5)
    assert snap["step"] == 5 and out["step"] == 1 and snap["command"].endswith("--snapshot 5")
    first, first_snap = out["pairs"][0], snap["pairs"][0]
    assert first_snap["eq8_truth"] == pytest.approx(first["eq8_truth"])
    assert first_snap["eq8_given"] != pytest.approx(first["eq8_given"])
    with pytest.raises(SystemExit, match="no snapshot of step 7"):
        rp.objective("row_o", "a", snapshot=7)
    results = tmp_path / "results"
    monkeypatch.setattr(rp, "RESULTS", results)
    assert rp.main(["row_o", "--objective", "a", "--snapshot", "5"]) == 0
    written = json.loads((results / "row_o_step5_objective.json").read_text())
    assert written["step"] == 5 and written["seconds"] > 0 and written["threads"] == torch.get_num_threads()
    assert [p["eq8_given"] for p in written["pairs"]] == pytest.approx([p["eq8_given"] for p in snap["pairs"]])


def test_rotation_probe_snapshot_needs_align_or_objective(capsys):
    import rotation_probe as rp

    with pytest.raises(SystemExit):
        rp.main(["some_row", "--snapshot", "500"])
    assert "--snapshot goes with --align or --objective" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        rp.main(["some_row", "--align", "a", "--objective", "a"])
    assert "not allowed with argument" in capsys.readouterr().err


def test_no_row_is_named_like_another_rows_result_file():
    """Result files are ROW plus a suffix (run.py: _stepN, _firstN, _on_DATASET; the rotation
    probe: _rotation, _aligned, _objective): a row named like one would overwrite, or be read as,
    another row's result."""
    import re

    suffix = re.compile(r"_(step\d+|first\d+|on_\w+|rotation|aligned|objective)(_|$)")
    for a in runpy_mod.ROWS:
        for b in runpy_mod.ROWS:
            if b != a and b.startswith(a):
                assert not suffix.match(b[len(a):]), f"row {b!r} reads as a result file of row {a!r}"


def test_eval_of_a_heading_aligned_row_evaluates_turned_shapes_and_refuses_another_dataset(
        tiny_dataset_root, tmp_path, monkeypatch):
    """A row trained with ``align_to`` is evaluated on its dataset turned the same way (the
    results record the option), and ``--on`` another dataset is refused, naming ``align_to``."""
    import json

    from geofmap_learn.training import train

    runs, results = tmp_path / "runs", tmp_path / "results"
    root = tiny_dataset_root
    cfg = TrainConfig(dataset="folder", root=str(root / "shapes"), corres_dir=str(root / "corres"), split="all",
                      extractor="dgcnn", out_channels=8, n_eig=32, k=10, iterations=2, checkpoint_every=2,
                      threads=1, align_to="a", rotate="none", out_dir=str(runs / "row_h"),
                      cache_dir=str(tmp_path / "cache"))
    train(cfg, progress=False)
    _as_row(monkeypatch, "row_h", cfg, runs, results, tmp_path / "checkpoints")
    stores = []
    real_store_for = runpy_mod.store_for
    monkeypatch.setattr(runpy_mod, "store_for", lambda ds, *a, **k: stores.append(ds) or real_store_for(ds, *a, **k))
    runpy_mod.do_eval("row_h", progress=False)
    assert stores[0].turns and abs(stores[0].turns["b"]) > 1.0  # the evaluation read the turned shapes
    assert json.loads((results / "row_h.json").read_text())["meta"]["config"]["align_to"] == "a"
    with pytest.raises(SystemExit, match="align_to.*no counterpart on SCAPE"):
        runpy_mod.do_eval("row_h", progress=False, dataset="SCAPE", tag="_on_SCAPE")


def test_rotation_probe_yaw_fits_agree_on_a_rigid_turn_and_report_the_gap(tiny_dataset_root, tmp_path):
    """On a rigid turned copy the probe's Kabsch yaw and the library's least-squares yaw agree
    (gap 0, both -120 for a copy turned by 120 degrees); the gap is measured on the circle."""
    import rotation_probe as rp

    from geofmap.datasets import folder

    root = _turned_copy_dataset(tiny_dataset_root, tmp_path)
    gaps = rp.yaw_fit_gaps(folder(root / "shapes", root / "corres"), "a")
    a, b, gap = gaps["a2"]
    assert a == pytest.approx(-120.0, abs=1e-6) and b == pytest.approx(-120.0, abs=1e-6)
    assert gap == pytest.approx(0.0, abs=1e-6) and gaps["a"][2] == pytest.approx(0.0, abs=1e-6)
    assert all(0.0 <= g <= 180.0 for _, _, g in gaps.values())


def test_report_distribution_counts_shares_worst_shapes_and_the_rest(tmp_path, monkeypatch):
    import report

    monkeypatch.setattr(report, "RESULTS", tmp_path)
    # a: 4 pairs; shapes s1 and s2 fail (their mean FM 40 and 30), s3 / s4 pairs are good
    pairs = _pairs_result([("s1", "s2"), ("s1", "s3"), ("s3", "s4"), ("s2", "s4")],
                          [(50.0, 60.0), (30.0, 10.0), (2.0, 3.0), (10.0, 4.0)])
    _write_results(tmp_path, "FAUST_r", pairs, "faust_unsup_dgcnn_ours")
    _write_results(tmp_path, "SCAPE", pairs[2:], "faust_unsup_dgcnn_ours_on_SCAPE")
    # brute force: FM < 5 on 1 of 4 (25 %), NN < 5 on 2 (50 %), FM > 20 on 2 (50 %), NN > 20 on 1 (25 %),
    # NN <= FM on 2 ((s1, s3), (s2, s4): 50 %); the pairs with neither s1 nor s2: only (s3, s4)
    assert ("| `faust_unsup_dgcnn_ours` | 4 | 25% | 50% | 50% | 25% | 50% | s1 (40.0), s2 (30.0) | 2.00 / 3.00 (1) |"
            in report.distribution())
    assert "on_SCAPE" not in report.distribution()
    text = report.distribution(("_on_SCAPE", "_on_TOSCA_r"))
    # (s3, s4) 2 / 3 and (s2, s4) 10 / 4: worst s2 (10.0), then s4 (6.0); no pair without them
    assert "| `faust_unsup_dgcnn_ours_on_SCAPE` | 2 | 50% | 100% | 0% | 0% | 50% | s2 (10.0), s4 (6.0) | - |" in text
    assert text.count("\n") == 2  # the header, its rule and that one row
    # the same brute force for the helper the table and the paragraph tests share
    assert report.worst_shapes(pairs) == ["s1", "s2"] and report.worst_shapes(pairs, 3) == ["s1", "s2", "s3"]  # s3 16, s4 6


def test_a_rows_own_warm_start_is_its_default_and_an_explicit_one_wins():
    cfg = runpy_mod.config_for("faust_unsup_dfn_wks_vanilla_6k")
    assert cfg.warm_start == str(runpy_mod.PARKED / "faust_unsup_dfn_wks_vanilla.pt")
    assert runpy_mod.config_for("faust_unsup_dfn_wks_vanilla_6k", warm_start="elsewhere.pt").warm_start == "elsewhere.pt"
    assert runpy_mod.config_for("faust_unsup_dfn_wks_vanilla").warm_start == ""


def test_every_rows_own_warm_start_exists_and_fits_the_row():
    """A row that continues another model: its weights are committed (parked or shipped), are
    the same network, and stop before the row's planned iterations."""
    from geofmap_learn.training import load_model, resolve_checkpoint

    warm_rows = [n for n, (_, over, _, _) in runpy_mod.ROWS.items() if over.get("warm_start")]
    assert warm_rows  # the 6000-iteration WKS rows
    for name in warm_rows:
        cfg = runpy_mod.config_for(name)
        state = load_checkpoint(resolve_checkpoint(cfg.warm_start, "warm_start"))
        load_model(state, cfg=cfg)  # raises on another architecture
        assert 0 < int(state["step"]) < cfg.iterations, name
        src = state["config"]
        assert (src["dataset"], src["split"], src["properness"], src["input"]) == (
            cfg.dataset, cfg.split, cfg.properness, cfg.input), name
        # the source is still the model the row's result continued: a source re-parked (or
        # re-shipped) at another step since would silently change the row's origin
        result = runpy_mod.RESULTS / f"{name}.json"
        if result.is_file():
            assert json.loads(result.read_text())["meta"]["warm_start_step"] == int(state["step"]), name



def test_report_generalisation_table_lists_each_table1_row_evaluated_elsewhere(tmp_path, monkeypatch):
    import report

    monkeypatch.setattr(report, "RESULTS", tmp_path)
    assert report.generalisation_entries() == []
    first, second = report.TABLES[0][1][0], report.TABLES[0][1][1]
    for name in (f"{second}_on_SCAPE", f"{first}_on_TOSCA_r", f"{first}_on_SCAPE",
                 "smal_unsup_dfn_vanilla_on_SCAPE"):  # not a Table 1 row: left out
        (tmp_path / f"{name}.json").write_text("{}")
    # Table 1's order, then SCAPE before TOSCA_r; a row evaluated on one set lists that one
    assert report.generalisation_entries() == [(first, "_on_SCAPE"), (first, "_on_TOSCA_r"),
                                               (second, "_on_SCAPE")]


def test_every_committed_generalisation_result_is_in_the_results_page():
    import report

    page = (runpy_mod.REPO / "docs" / "results.md").read_text()
    listed = report.generalisation_entries()
    table1 = {n for n, t in report.entries(report.TABLES[0][1]) if not t}
    for path in runpy_mod.RESULTS.glob("*_on_*.json"):
        row, _, dataset = path.stem.partition("_on_")
        if row in table1 and dataset in report.GENERALISATION_SETS:
            assert (row, f"_on_{dataset}") in listed
            assert f"| `{row}` | {report.ROWS[row][0]} | {dataset} |" in page, path.name


def test_figures_curve_table_interpolates_the_stored_curves_and_rejects_bad_thresholds(tmp_path, monkeypatch):
    import figures

    monkeypatch.setattr(figures, "RESULTS", tmp_path)
    curve = {"thresholds": [0.0, 0.1, 0.2], "fm": [0.1, 0.8, 1.0], "nn": [0.0, 0.5, 0.9]}
    (tmp_path / "faust_unsup_dfn_vanilla.json").write_text(json.dumps({"curves": curve}))
    (tmp_path / "faust_sup_dfn_vanilla.json").write_text(json.dumps({"mean": {}}))  # no curves: left out
    text = figures.curve_table(["faust_unsup_dfn_vanilla", "faust_sup_dfn_vanilla", "faust_sup_dfn_feature"],
                               [0.05, 0.2])
    lines = text.splitlines()
    assert lines[0] == "| row | FM / NN under 0.05 | FM / NN under 0.2 |"
    # halfway between the grid points 0 and 0.1: (0.1 + 0.8) / 2 and (0 + 0.5) / 2
    assert lines[2:] == ["| `faust_unsup_dfn_vanilla` | 45.0 % / 25.0 % | 100.0 % / 90.0 % |"]
    for bad in ([], [0.3], [-0.01]):
        with pytest.raises(SystemExit, match="--at takes thresholds"):
            figures.curve_table(["faust_unsup_dfn_vanilla"], bad)


def _box_points():
    """A grid of 20 x 10 x 6 points in a box 4 long (x), 2 high (y), 1.2 across (z), centred
    (no point on a plane of symmetry), turned by 30 degrees about y; and the grid unturned."""
    axes = [(np.arange(n) - (n - 1) / 2) * 0.2 for n in (20, 10, 6)]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    return turn_about_vertical(pts, 30.0), pts


def test_shape_probe_body_frame_finds_the_long_axis_of_a_turned_box():
    import shape_probe as sp

    turned, _ = _box_points()
    frame = sp.body_frame(turned)
    assert np.allclose(frame @ frame.T, np.eye(3), atol=1e-12)
    assert np.allclose(frame[2], [0.0, 1.0, 0.0])
    # the long axis is the box's x axis turned by the same 30 degrees: its projection on that
    # direction (brute force over the circle) is the largest spread
    c = turned - turned.mean(0)
    angles = np.radians(np.arange(0.0, 180.0, 0.5))
    spread = [np.var(c @ np.array([np.cos(a), 0.0, np.sin(a)])) for a in angles]
    best = angles[int(np.argmax(spread))]
    assert abs(abs(frame[0] @ np.array([np.cos(best), 0.0, np.sin(best)])) - 1.0) < 1e-3
    assert abs(frame[1, 1]) < 1e-12 and abs(frame[0, 1]) < 1e-12
    for bad in (np.zeros((2, 3)), np.zeros((5, 2))):
        with pytest.raises(ValueError, match="`vertices`"):
            sp.body_frame(bad)
    with pytest.raises(ValueError, match="`up`"):
        sp.body_frame(turned, up=3)


def test_shape_probe_correlations_and_quadrants_of_mirrored_maps():
    """On the turned grid: the identity keeps every order; the map onto the mirror image of
    each point front to back reverses the long axis alone; mirrored both ways it is a half
    turn about the vertical; a random map keeps no order."""
    import shape_probe as sp

    from geofmap.conversion import nearest_neighbors

    turned, pts = _box_points()
    ident = np.arange(len(pts))
    r = sp.axis_correlations(turned, ident, ident)
    assert r == pytest.approx({"long": 1.0, "across": 1.0, "up": 1.0})
    assert sp.quadrant_shares(turned, ident, ident) == pytest.approx(
        {"same": 1.0, "long": 0.0, "across": 0.0, "turned": 0.0})
    frame = sp.body_frame(turned)
    c = (turned - turned.mean(0)) @ frame.T  # coordinates in the frame
    for flip, want in (((-1, 1, 1), {"long": -1, "across": 1, "up": 1}),
                       ((-1, -1, 1), {"long": -1, "across": -1, "up": 1})):
        mirrored = nearest_neighbors(c, c * np.array(flip))  # point i -> the point nearest its mirror image
        r = sp.axis_correlations(turned, mirrored, ident, frame)
        assert r == pytest.approx(want), flip  # the grid's mirror images are grid points
        q = sp.quadrant_shares(turned, mirrored, ident, frame)
        key = "long" if flip[1] == 1 else "turned"
        assert q[key] == pytest.approx(1.0) and sum(q.values()) == pytest.approx(1.0)
    rng = np.random.default_rng(0)
    noise = rng.permutation(len(pts))
    assert all(abs(v) < 0.2 for v in sp.axis_correlations(turned, noise, ident).values())
    assert all(abs(v - 0.25) < 0.08 for v in sp.quadrant_shares(turned, noise, ident).values())
    one_point = np.zeros(len(pts), dtype=int)
    assert all(np.isnan(v) for v in sp.axis_correlations(turned, one_point, ident).values())
    for fn in (sp.axis_correlations, sp.quadrant_shares):
        with pytest.raises(ValueError, match="`predicted` and `truth`"):
            fn(turned, ident[:5], ident[:6])


def test_shape_probe_reads_the_evaluations_errors(tiny_dataset_root, tmp_path, monkeypatch):
    """The probe's FM and NN errors of the pairs with ``a`` are the plain evaluation's; its
    groups count the pairs; unknown shapes are refused by name; main writes the JSON."""
    import shape_probe as sp

    from geofmap_learn.evaluate import evaluate_model
    from geofmap_learn.training import open_dataset

    runs = tmp_path / "runs"
    cfg = TrainConfig(dataset="folder", root=str(tiny_dataset_root / "shapes"),
                      corres_dir=str(tiny_dataset_root / "corres"), split="all", extractor="dgcnn", n_eig=32, k=10,
                      out_channels=8, iterations=1, out_dir=str(runs / "row_s"), cache_dir=str(tmp_path / "cache"))
    torch.manual_seed(0)
    save_checkpoint(runs / "row_s" / "checkpoint.pt", build_model(cfg), None, cfg, 1, None)
    _as_row(monkeypatch, "row_s", cfg, runs, tmp_path / "results", tmp_path / "checkpoints")
    out = sp.probe("row_s", ["a", "a"])
    assert out["shapes"] == ["a"]
    assert [(p["shape1"], p["shape2"]) for p in out["pairs"]] == [("a", "b"), ("a", "c")]
    state, model, saved = runpy_mod.load_row("row_s")
    ds = open_dataset(saved)
    pairs = [("a", "b"), ("a", "c")]
    plain = evaluate_model(model, runpy_mod.store_for(ds, pairs, saved), pairs).rows
    for mine, ref in zip(out["pairs"], plain):
        assert mine["fm_error"] == pytest.approx(ref["fm_error"]) and mine["nn_error"] == pytest.approx(ref["nn_error"])
        assert sum(mine[f"fm_q_{q}"] for q in sp.QUADRANTS) == pytest.approx(1.0)
        assert mine["fm_wrong_long"] == pytest.approx(mine["fm_q_long"] + mine["fm_q_turned"])
    # the objective columns against their formulas: this row's loss is eq. 8 of the fmap
    # layer's maps (unsupervised, no properness); eq. 8 of the brute-force NN maps and of the truth
    from geofmap_learn import functional as Fm
    from geofmap_learn.evaluate import descriptors, evaluating

    store = runpy_mod.store_for(ds, pairs, saved)
    assert model.properness == "none" and saved.loss == "unsupervised" and not saved.commute_weight
    for mine, (n1, n2) in zip(out["pairs"], pairs):
        o1, o2 = store.ops[n1], store.ops[n2]
        with evaluating(model):
            f1, f2 = model.features(store.network_input(n1), o1), model.features(store.network_input(n2), o2)
            assert mine["loss"] == pytest.approx(float(Fm.unsupervised_loss(*model.fmaps(f1, f2, o1, o2))), rel=1e-5)
        d1, d2 = descriptors(model, f1), descriptors(model, f2)
        sq = ((d2[:, None, :] - d1[None, :, :]) ** 2).sum(-1)  # (n2, n1)
        nn21, nn12 = torch.as_tensor(sq.argmin(1)), torch.as_tensor(sq.argmin(0))
        v1, v2 = store.vts[n1], store.vts[n2]
        phi1, phi2 = o1.evecs[:, :10], o2.evecs[:, :10]
        want = Fm.unsupervised_loss(Fm.gt_fmap(nn21[v2], v2, phi1, phi2), Fm.gt_fmap(nn12[v1], v1, phi2, phi1))
        assert mine["eq8_nn"] == pytest.approx(float(want), rel=1e-5)
        truth = Fm.unsupervised_loss(Fm.gt_fmap(v1, v2, phi1, phi2), Fm.gt_fmap(v2, v1, phi2, phi1))
        assert mine["eq8_truth"] == pytest.approx(float(truth), rel=1e-5) and mine["eq8_truth"] < mine["eq8_nn"]
    groups = {g["pairs"]: g for g in out["summary"]}
    assert {k: g["n_pairs"] for k, g in groups.items()} == {
        "with one": 2, "with one, it as shape 1": 2, "with one, it as shape 2": 0, "between": 0}
    assert groups["with one"]["loss"] == pytest.approx(np.mean([p["loss"] for p in out["pairs"]]))
    assert groups["with one"]["fm_error"] == pytest.approx(np.mean([r["fm_error"] for r in plain]))
    assert np.isnan(groups["between"]["fm_error"])
    both = sp.probe("row_s", ["a", "b"])
    assert {g["pairs"]: g["n_pairs"] for g in both["summary"]} == {
        "with one": 2, "with one, it as shape 1": 2, "with one, it as shape 2": 0, "between": 1}
    last = sp.probe("row_s", ["c"])  # c is shape 2 of both its pairs (a, c) and (b, c)
    as2 = {g["pairs"]: g for g in last["summary"]}["with one, it as shape 2"]
    assert as2["n_pairs"] == 2
    assert as2["nn_error"] == pytest.approx(np.mean([p["nn_error"] for p in last["pairs"]]))
    # a row with supervised_shapes: its pairs with one read the loss they trained on (eq. 7)
    import geofmap_learn.training as tr

    cfg_h = cfg.replace(supervised_shapes="a", out_dir=str(runs / "row_h"))
    save_checkpoint(runs / "row_h" / "checkpoint.pt", build_model(cfg_h), None, cfg_h, 1, None)
    _as_row(monkeypatch, "row_h", cfg_h, runs, tmp_path / "results", tmp_path / "checkpoints")
    seen, real = [], tr.pair_losses
    monkeypatch.setattr(tr, "pair_losses", lambda out, c, **kw: seen.append(c) or real(out, c, **kw))
    probed = sp.probe("row_h", ["b"])
    assert [(p["shape1"], p["shape2"]) for p in probed["pairs"]] == [("a", "b"), ("b", "c")]
    assert [c.loss for c in seen] == ["supervised", "unsupervised"]
    assert seen[0] == tr.supervised_pair_config(cfg_h) and seen[1].supervised_shapes == "a"
    monkeypatch.setattr(tr, "pair_losses", real)
    with pytest.raises(SystemExit, match=r"\['zzz'\] not among the test shapes"):
        sp.probe("row_s", ["a", "zzz"])
    with pytest.raises(SystemExit, match="--shapes"):
        sp.probe("row_s", [])
    results = tmp_path / "results"
    monkeypatch.setattr(sp, "RESULTS", results)
    assert sp.main(["row_s", "--shapes", "a", "b"]) == 0
    path = results / "shape_probe_row_s_test_a+b.json"
    written = json.loads(path.read_text())
    assert written["summary"][3]["n_pairs"] == 1 and written["command"].endswith("--threads 1")
    # --summary: the means again from the file's pairs alone (a file without them, rewritten)
    kept = written["summary"]
    path.write_text(json.dumps({**written, "summary": []}))
    assert sp.main(["--summary", str(path)]) == 0
    again = json.loads(path.read_text())["summary"]
    assert [g["n_pairs"] for g in again] == [g["n_pairs"] for g in kept]
    assert [g["fm_error"] for g in again] == pytest.approx([g["fm_error"] for g in kept], nan_ok=True)
    table = sp.markdown_table([path]).splitlines()
    assert len(table) == 2 + 2  # header, rule, "with one" and "between" (the empty groups left out)
    assert table[3].startswith("| `shape_probe_row_s_test_a+b.json` | between | 1 | ")
    assert table[2].count("|") == table[0].count("|")
    assert sp.main(["--table", str(path)]) == 0
    for argv in (["row_s", "--shapes", "a", "--threads", "-1"], ["--summary", str(path), "row_s"],
                 ["--summary", str(tmp_path / "none.json")], ["row_s"], [], ["--table", str(tmp_path / "none.json")],
                 ["--table", str(path), "--shapes", "a"]):
        with pytest.raises(SystemExit):
            sp.main(argv)


def test_results_md_tables_block_is_the_reports_output():
    """The generated block of docs/results.md (between the report's markers) is what
    ``python experiments/report.py --update docs/results.md`` writes from the committed results
    now: a result evaluated, a row defined or a table changed without rerunning it fails here."""
    import report

    page = (REPO / "docs" / "results.md").read_text()
    assert page.count(report.BEGIN) == 1 and page.count(report.END) == 1
    block = page.split(report.BEGIN, 1)[1].split(report.END, 1)[0]
    assert block == "\n\n" + report.report() + "\n", "rerun: python experiments/report.py --update docs/results.md"


def test_results_md_curve_fraction_tables_are_the_commands_output():
    """Every ``figures.py curves ... --at ...`` command quoted in docs/results.md is followed by
    the table that :func:`figures.curve_table` prints for its rows and thresholds, verbatim
    (the table is pasted by hand; this keeps it in step with the committed results)."""
    import re
    import shlex

    import figures

    text = (REPO / "docs" / "results.md").read_text()
    found = 0
    for m in re.finditer(r"`(python experiments/figures\.py curves [^`]*--at [^`]*)`", text):
        argv = shlex.split(m.group(1))[3:]

        def values(flag):  # the arguments after flag, up to the next flag
            rest = argv[argv.index(flag) + 1:]
            return rest[:next((i for i, a in enumerate(rest) if a.startswith("--")), len(rest))]

        rows, at = values("--rows"), [float(a) for a in values("--at")]
        start = text.index("| row | FM / NN under", m.end())
        quoted = text[start:text.index("\n\n", start)]
        assert quoted == figures.curve_table(rows, at), m.group(1)
        found += 1
    assert found >= 1


def test_results_md_shape_probe_table_is_the_probe_files_means():
    """The shape-probe table in docs/results.md is the output of the ``shape_probe.py --table``
    command quoted above it (the means of the committed probe files, recomputed from their
    pairs), and every file is a probe of the row and shapes its command in the text names."""
    import re
    import shlex

    import shape_probe as sp

    text = (REPO / "docs" / "results.md").read_text()
    m = re.search(r"`(python experiments/shape_probe\.py --table [^`]+)`", text)
    assert m, "no --table command in docs/results.md"
    paths = [REPO / a for a in shlex.split(m.group(1))[3:]]
    assert len(paths) >= 4
    start = text.index("| probe file (`experiments/results/`)", m.end())
    assert text[start:text.index("\n\n", start)] == sp.markdown_table(paths)
    for path in paths:
        res = json.loads(path.read_text())
        command = (f"python experiments/shape_probe.py {res['row']}"
                   + (" --split train" if res["split"] == "train" else "") + f" --shapes {' '.join(res['shapes'])}")
        assert command in text, path.name
        assert path.name == f"shape_probe_{res['row']}_{res['split']}_{'+'.join(res['shapes'])}.json"
        assert all(c in r for r in res["pairs"] for c in sp.OBJECTIVE), path.name  # written by this version
    # the ranges quoted for the fox's pairs without a hippo come from its file's pairs
    fox = json.loads((runpy_mod.RESULTS / "shape_probe_smal_unsup_dfn_wks_feature_pw1_test_fox.json").read_text())
    right = [p for p in fox["pairs"] if "hippo" not in p["shape1"] + p["shape2"]]
    assert len(right) == 14

    def span(c, d=2):
        v = [p[c] for p in right]
        return f"{min(v):.{d}f} to {max(v):.{d}f}"

    assert f"read FM {span('fm_error', 1)}, `same q` {span('fm_q_same')}" in " ".join(text.split())
    for c in ("loss", "eq8_nn", "eq8_truth"):
        mean = np.mean([p[c] for p in right])
        assert f"{span(c)} (mean {mean:.2f})" in " ".join(text.split()), c

def test_report_seeds_table_spreads_each_rows_seeds_and_checks_the_recorded_seed(tmp_path, monkeypatch):
    import statistics

    import report

    monkeypatch.setattr(report, "RESULTS", tmp_path)
    groups = report.seed_groups()
    base = "faust_unsup_dfn_wks_feature_pw1"
    assert groups[base] == {0: base, 1: f"{base}_seed1", 2: f"{base}_seed2"}
    for name, (_, over, _, _) in runpy_mod.ROWS.items():  # each seed row trains with its name's seed
        if "_seed" in name:
            assert over["seed"] == int(name.rpartition("_seed")[2]), name
            assert runpy_mod.config_for(name).seed == over["seed"]

    def write(name, seed, fm, nn, n_pairs=190):
        (tmp_path / f"{name}.json").write_text(json.dumps({
            "mean": {"fm_error": fm, "nn_error": nn},
            "meta": {"seed": seed, "n_pairs": n_pairs, "dataset": "FAUST_r", "split": "test"}}))

    def cells_of(text):
        row = next(line for line in text.splitlines() if line.startswith(f"| `{base}` "))
        return [c.strip() for c in row.strip("|").split("|")]

    write(base, 0, 3.0, 2.0)
    # one seed run: no statistics
    assert cells_of(report.seeds_table())[2:] == ["3.00 / 2.00", "not run", "not run", "1", "", "", "", ""]
    write(f"{base}_seed1", 1, 3.4, 2.9)
    cells = cells_of(report.seeds_table())
    sd_fm, sd_nn = statistics.stdev([3.0, 3.4]), statistics.stdev([2.0, 2.9])
    # paper 3.3 / 2.6: the mean 3.2 / 2.45 is -3.0 % / -5.8 %
    assert cells[1:] == ["3.3 / 2.6", "3.00 / 2.00", "3.40 / 2.90", "not run", "2", "3.20 / 2.45",
                         f"{sd_fm:.2f} / {sd_nn:.2f}", "3.00-3.40 / 2.00-2.90", "-3.0 % / -5.8 %"]
    write(f"{base}_seed2", 5, 3.1, 2.1)  # a result of another seed than its name says
    with pytest.raises(SystemExit, match="seed 5, not 2"):
        report.seeds_table()


def test_descriptor_probe_shared_energies_and_truth_ranks_against_their_definitions():
    import descriptor_probe as dp

    from geofmap import spectral
    from geofmap.shapes import demo_pair

    # pooled spectra: log-eigenvalues 0..2 and 1..3 span 0..3; sigma = 7 * 3 / 100
    energies, sigma = dp.shared_energies([np.array([0.0, 1.0, np.e ** 2]), np.array([0.0, np.e, np.e ** 3])], 100)
    assert sigma == pytest.approx(0.21)
    assert energies == pytest.approx(np.linspace(0.42, 2.58, 100))
    # one spectrum alone: the grid is wks's own default, so the descriptors are the same
    mesh = demo_pair(subdivisions=2)[0]
    basis = spectral.laplacian_basis(mesh, k=20)
    e1, s1 = dp.shared_energies([basis.evals], 64)
    assert spectral.wks(basis, e1, sigma=s1) == pytest.approx(spectral.wks(basis, n_energies=64), rel=1e-12)
    with pytest.raises(ValueError, match="evals_list"):
        dp.shared_energies([np.zeros(3)])
    # truth ranks against a loop: the share of shape 1's rows nearer than the true row
    rng = np.random.default_rng(0)
    d1, d2 = rng.normal(size=(50, 4)), rng.normal(size=(40, 4))
    vts1, vts2 = rng.integers(0, 50, 30), rng.integers(0, 40, 30)
    ref = [100 * np.sum(np.linalg.norm(d1 - d2[j], axis=1) < np.linalg.norm(d1[i] - d2[j])) / 50
           for i, j in zip(vts1, vts2)]
    assert dp.truth_ranks(d1, d2, vts1, vts2, chunk=7) == pytest.approx(ref)
    assert np.all(dp.truth_ranks(d1, d1 + 1e-9, np.arange(50), np.arange(50)) == 0)  # the nearest is the truth
    with pytest.raises(ValueError, match="vts1"):
        dp.truth_ranks(d1, d2, vts1, vts2[:3])


def test_descriptor_probe_errors_are_those_of_the_rows_wks_input(tiny_dataset_root, tmp_path, monkeypatch):
    """The ``shape`` grid is the network input of a WKS row (``input_features``); its NN map's
    error is the evaluation's; the groups split the pairs; unknown shapes are refused."""
    import descriptor_probe as dp

    from geofmap import conversion, spectral
    from geofmap.evaluation import geodesic_errors
    from geofmap_learn.models import input_features
    from geofmap_learn.operators import core_basis
    from geofmap_learn.training import open_dataset

    cfg = TrainConfig(dataset="folder", root=str(tiny_dataset_root / "shapes"), input="wks",
                      corres_dir=str(tiny_dataset_root / "corres"), split="all", n_eig=32, k=10, out_channels=8,
                      iterations=1, out_dir=str(tmp_path / "runs" / "row_d"), cache_dir=str(tmp_path / "cache"))
    monkeypatch.setattr(dp, "config_for", lambda row: cfg)
    monkeypatch.setattr(dp, "RESULTS", tmp_path / "results")
    (tmp_path / "results").mkdir()
    runpy_mod.write_json(tmp_path / "results" / "row_d.json", {"meta": {"split": "test"}, "pairs": [
        {"shape1": "a", "shape2": "b", "fm_error": 1.5, "nn_error": 2.5}]})  # the row's evaluation, one pair
    out = dp.probe("row_d", ["a"], split="test")
    assert [(p["shape1"], p["shape2"], p["group"]) for p in out["pairs"]] == [
        ("a", "b", "with one"), ("a", "c", "with one"), ("b", "c", "others")]
    assert (out["pairs"][0]["model_fm_error"], out["pairs"][0]["model_nn_error"]) == (1.5, 2.5)
    assert "model_fm_error" not in out["pairs"][1]
    poor = out["pairs"][2]["shape_rank"] >= min(p["shape_rank"] for p in out["pairs"][:2])
    assert [(g["pairs"], g["n_pairs"]) for g in out["summary"]] == [
        ("with one", 2), ("between", 0), ("others", 1), ("others, input as poor", int(poor))]
    assert out["summary"][0]["shape_rank"] == pytest.approx(np.mean([p["shape_rank"] for p in out["pairs"][:2]]))
    ds = open_dataset(cfg)
    store = runpy_mod.store_for(ds, [("a", "b")], cfg)
    d = {n: spectral.normalize_descriptors(input_features(store.ops[n], "wks").double().numpy(),
                                           core_basis(store.ops[n])) for n in "ab"}
    vts1, vts2 = ds.ground_truth("a", "b")
    err = geodesic_errors(ds.mesh("a"), conversion.features_to_p2p(d["a"], d["b"])[vts2], vts1)
    assert out["pairs"][0]["shape_error"] == pytest.approx(100 * np.mean(err))
    assert 0 <= out["pairs"][0]["shared_rank"] <= 100
    with pytest.raises(SystemExit, match="zebra"):
        dp.probe("row_d", ["zebra"], split="test")
    assert dp.main(["row_d", "--shapes", "a", "--threads", "1"]) == 0
    written = tmp_path / "results" / "descriptor_probe_row_d_test_a.json"
    table = dp.markdown_table(written)
    assert "| with one | 2 | " in table and "| between |" not in table  # empty groups are left out
    # the spectrum: unit-area shapes, lambda_1 the first positive eigenvalue, the ranges per group
    spec = dp.spectrum("row_d", ["a"])
    lam = store.ops["a"].evals.double().numpy()
    row_a = next(r for r in spec["spectra"] if r["shape"] == "a")
    assert row_a["area"] == pytest.approx(1.0) and row_a["lambda_1"] == pytest.approx(lam[1])
    assert row_a["log_span"] == pytest.approx(np.log(lam[-1] / lam[1]))
    others = [r for r in spec["spectra"] if r["shape"] != "a"]
    assert spec["summary"][1]["lambda_2"] == pytest.approx([min(r["lambda_2"] for r in others),
                                                            max(r["lambda_2"] for r in others)])
    assert dp.main(["--table", str(written)]) == 0
    for bad in (["row_d", "--spectrum", "--shapes", "zebra"], ["--table", str(written), "--shapes", "a"],
                ["--threads", "1"], ["--table", str(tmp_path / "none.json")]):
        with pytest.raises(SystemExit):
            dp.main(bad)


def test_results_md_descriptor_probe_tables_are_the_probe_files():
    """The descriptor-probe tables in docs/results.md are the output of the
    ``descriptor_probe.py --table`` command quoted above them, and each file is the probe its
    command in the text names, written by this version (the pair file has the row's FM / NN)."""
    import re
    import shlex

    import descriptor_probe as dp

    text = (REPO / "docs" / "results.md").read_text()
    m = re.search(r"`(python experiments/descriptor_probe\.py --table [^`]+)`", text)
    assert m, "no --table command in docs/results.md"
    paths = [REPO / a for a in shlex.split(m.group(1))[3:]]
    assert len(paths) == 2
    start = text.index("| shapes | n |", m.end())
    end = text.index("\n\n", text.index("| pairs | n |", start))
    assert text[start:end] == "\n\n".join(dp.markdown_table(p) for p in paths)
    flat = " ".join(text.split())
    for path in paths:
        res = json.loads(path.read_text())
        assert res["command"].replace(" --split test", "").replace(" --threads 1", "") in flat, path.name
        if "spectra" in res:
            assert path.name == f"descriptor_probe_{res['row']}_spectrum_{'+'.join(res['shapes'])}.json"
        else:
            assert path.name == f"descriptor_probe_{res['row']}_{res['split']}_{'+'.join(res['shapes'])}.json"
            assert all("model_fm_error" in p for p in res["pairs"]), path.name
    # the numbers quoted from the pair file's pairs
    pairs = json.loads(paths[1].read_text())["pairs"]
    hippo = [p for p in pairs if p["group"] == "with one"]
    others = [p for p in pairs if p["group"] == "others"]
    floor, worst = min(p["shape_rank"] for p in hippo), max(p["shape_rank"] for p in others)
    assert f"at least the lowest of the hippo pairs' ({floor:.2f} %)" in flat
    assert f"(rank {floor:.2f} % or more, up to {worst:.2f} %" in flat
    assert (f"read at most {max(p['model_fm_error'] for p in others):.2f} FM and the hippo pairs at least "
            f"{min(p['model_fm_error'] for p in hippo):.2f}") in flat
    assert f"{sum(p['shape_rank'] < worst for p in hippo)} of the {len(hippo)} hippo pairs" in flat


def test_report_loss_windows_against_a_loop_and_the_means_quoted_in_results_md(tmp_path, monkeypatch):
    """``report.py --losses``: windows ``(end - w, end]`` of a row's training log, against a
    plain loop; and every 250-step loss mean that docs/results.md quotes is its row's window."""
    import report

    # the quotes: (row, window end, quoted text, the number as quoted); each row's log is committed
    quoted = [
        ("faust_unsup_dfn_wks_vanilla_6k", 4250, "250-step means 6.1 at 4250", "6.1"),
        ("faust_unsup_dfn_wks_vanilla_6k", 4750, "4.3 at 4750; lowest logged", "4.3"),
        ("faust_unsup_dfn_wks_vanilla_6k", 3250, "against 29.27 at the constant rate", "29.27"),
        ("faust_unsup_dfn_wks_vanilla_6k", 5000, "250-step mean was 23.89 over steps 4750-5000", "23.89"),
        ("faust_unsup_dfn_wks_vanilla_6k_decay", 3250, "250-step means 9.51 over steps 3000-3250", "9.51"),
        ("faust_unsup_dfn_wks_vanilla_6k_decay", 4000, "3.23 at 4000", "3.23"),
        ("faust_unsup_dfn_wks_vanilla_6k_decay", 4750, "2.25 at 4750", "2.25"),
        ("faust_unsup_dfn_wks_vanilla_6k_decay", 6000, "1.90 at 6000", "1.90"),
        ("faust_unsup_dfn_wks_feature_6k_decay", 3250, "250-step means 7.02 over 3000-3250", "7.02"),
        ("faust_unsup_dfn_wks_feature_6k_decay", 3500, "5.73 over 3250-3500", "5.73"),
        ("faust_unsup_dfn_wks_feature_6k_decay", 6000, "10.66 over the last 250 steps", "10.66"),
        ("faust_unsup_dfn_wks_feature_pw1_6k_decay", 3250, "250-step means 11.00 over steps 3000-3250", "11.00"),
        ("faust_unsup_dfn_wks_feature_pw1_6k_decay", 4250, "10.55 at 4250", "10.55"),
        ("faust_unsup_dfn_wks_feature_pw1_6k_decay", 5000, "9.38 at 5000", "9.38"),
        ("faust_unsup_dfn_wks_feature_pw1_6k_decay", 6000, "9.70 at 6000", "9.70"),
        ("faust_unsup_dfn_wks_feature_pw1", 500, "250-step means 74.1 at 500", "74.1"),
        ("faust_unsup_dfn_wks_feature_pw1", 750, "71.6 at 750", "71.6"),
        ("faust_unsup_dfn_wks_feature", 500, "was at 15.8 over steps 250-500", "15.8"),
        ("faust_unsup_dfn_wks_feature_pw1", 1000, "(51.4 at 1000", "51.4"),
        ("faust_unsup_dfn_wks_feature_pw1", 1250, "18.7 at 1250", "18.7"),
        ("faust_unsup_dfn_wks_feature_pw1", 3000, "12.0 at 3000, of which", "12.0"),
        ("faust_unsup_dfn_feature_pw1", 1000, "250-step means 59.5 at 1000", "59.5"),
        ("faust_unsup_dfn_feature_pw1", 2000, "42.5 at 2000", "42.5"),
        ("faust_unsup_dfn_feature_pw1", 3000, "36.5 at 3000", "36.5"),
        ("faust_unsup_dfn_wks_feature_pw1_seed1", 500, "250-step means 74.04 and", "74.04"),
        ("faust_unsup_dfn_wks_feature_pw1_seed2", 500, "74.04 and 74.20 at 500", "74.20"),
        ("faust_unsup_dfn_wks_feature_pw1_seed1", 750, "70.58 and", "70.58"),
        ("faust_unsup_dfn_wks_feature_pw1_seed2", 750, "70.58 and 69.97 at 750", "69.97"),
        ("faust_unsup_dfn_wks_feature_pw1_seed1", 3000, "ended at 12.14 and", "12.14"),
        ("faust_unsup_dfn_wks_feature_pw1_seed2", 3000, "12.14 and 12.64 over the last 250", "12.64"),
        ("faust_unsup_dfn_wks_feature_pw1", 3000, "(seed 0: 12.0)", "12.0"),
        ("faust_unsup_dfn_wks_feature_pw1_6k_decay_seed1", 3250, "means 10.82 and", "10.82"),
        ("faust_unsup_dfn_wks_feature_pw1_6k_decay_seed2", 3250, "10.82 and 11.70 over steps 3000-3250", "11.70"),
        ("faust_unsup_dfn_wks_feature_pw1_6k_decay_seed1", 6000, "10.68 and", "10.68"),
        ("faust_unsup_dfn_wks_feature_pw1_6k_decay_seed2", 6000, "10.68 and 8.86 over the last 250", "8.86"),
    ]
    flat = " ".join((REPO / "docs" / "results.md").read_text().split())
    assert "python experiments/report.py --losses ROW" in flat
    for row, end, text, value in quoted:
        assert text in flat, text
        window = {w["end"]: w for w in report.loss_windows(row)}[end]
        assert value in text and f"{window['mean_loss']:.{len(value.partition('.')[2])}f}" == value, (row, end, text)
    # against a loop, on a log with a gap, a partial last window and no grad-norm column
    monkeypatch.setattr(report, "RESULTS", tmp_path)
    steps = [10, 20, 30, 60, 70, 100, 110]
    losses = [5.0, 4.0, 3.0, 9.0, 1.0, 2.0, 8.0]
    (tmp_path / "row_l.metrics.csv").write_text(
        "step,loss,proper_loss\n" + "".join(f"{s},{v},{v / 10}\n" for s, v in zip(steps, losses)))
    got = report.loss_windows("row_l", window=30)
    ref = {}
    for s, v in zip(steps, losses):
        end = 30 * ((s + 29) // 30)
        ref.setdefault(end, []).append(v)
    assert [w["end"] for w in got] == sorted(ref)
    for w in got:
        assert w["n_logged"] == len(ref[w["end"]])
        assert w["mean_loss"] == pytest.approx(np.mean(ref[w["end"]]))
        assert w["max_loss"] == max(ref[w["end"]])
        assert w["mean_proper"] == pytest.approx(np.mean(ref[w["end"]]) / 10)
        assert np.isnan(w["median_grad"])
    assert "| 0-30 | 3 | 4.00 | 5.00 | 0.40 | - |" in report.loss_table(["row_l"], 30)
    with pytest.raises(ValueError, match="window"):
        report.loss_windows("row_l", window=0)
    with pytest.raises(SystemExit, match="no training log"):
        report.loss_windows("row_none")
    for argv in (["--losses", "row_l", "--window", "0"], ["--losses", "row_l", "--update", "x.md"],
                 ["--losses", "row_l", "--split", "a"]):
        with pytest.raises(SystemExit):
            report.main(argv)
    report.main(["--losses", "row_l", "--window", "30"])


def test_results_md_seed_paragraph_is_the_seed_rows_results():
    """The seeds paragraph of docs/results.md quotes each seed's FM / NN and their mean and
    sample standard deviation as the committed results give them (the seeds table's numbers)."""
    import statistics

    base = "faust_unsup_dfn_wks_feature_pw1"
    runs = [json.loads((runpy_mod.RESULTS / f"{n}.json").read_text())["mean"]
            for n in (base, f"{base}_seed1", f"{base}_seed2")]
    fm, nn = [r["fm_error"] for r in runs], [r["nn_error"] for r in runs]
    flat = " ".join((REPO / "docs" / "results.md").read_text().split())
    assert (f"They read FM {fm[1]:.2f} / NN {nn[1]:.2f} and {fm[2]:.2f} / {nn[2]:.2f}, against seed 0's "
            f"{fm[0]:.2f} / {nn[0]:.2f}") in flat
    assert (f"FM {statistics.mean(fm):.2f} / NN {statistics.mean(nn):.2f} on average, sample standard deviation "
            f"{statistics.stdev(fm):.2f} / {statistics.stdev(nn):.2f}") in flat
    assert all(f < 3.3 for f in fm) and all(n > 2.6 for n in nn) and nn[0] == min(nn)  # as the text says
    assert f"({100 * (1 - statistics.mean(fm) / 3.3):.1f} % on average)" in flat
    assert f"({100 * (statistics.mean(nn) / 2.6 - 1):.1f} % on average)" in flat
    decay0 = json.loads((runpy_mod.RESULTS / f"{base}_6k_decay.json").read_text())["mean"]["nn_error"]
    ratio = statistics.stdev(nn) / (decay0 - 2.6)
    assert f"{ratio:.1f}" == "5.5" and f"An NN sd of {statistics.stdev(nn):.2f} is about 5.5 times the " \
        f"{decay0 - 2.6:.3f} by which the decay row" in flat
    # the decay row's seeds: each seed's 6000-iteration result, and against its 3000-iteration model
    dec = [json.loads((runpy_mod.RESULTS / f"{base}_6k_decay{s}.json").read_text())
           for s in ("", "_seed1", "_seed2")]
    dfm, dnn = [r["mean"]["fm_error"] for r in dec], [r["mean"]["nn_error"] for r in dec]
    assert (f"They read **FM {dfm[1]:.2f} / NN {dnn[1]:.2f}** and **{dfm[2]:.2f} / {dnn[2]:.2f}**, against "
            f"seed 0's {dfm[0]:.2f} / {dnn[0]:.2f}: over the three seeds FM {statistics.mean(dfm):.2f} / NN "
            f"{statistics.mean(dnn):.2f} on average, sample standard deviation {statistics.stdev(dfm):.2f} / "
            f"{statistics.stdev(dnn):.2f}") in flat
    assert all(f < 3.3 for f in dfm) and all(n > 2.6 for n in dnn) and dnn[0] == min(dnn)
    assert ("(5.0 % on average)" in flat and f"{100 * (1 - statistics.mean(dfm) / 3.3):.1f}" == "5.0"
            and f"({100 * (statistics.mean(dnn) / 2.6 - 1):.1f} % on average; by {dnn[1] - 2.6:.2f} and "
                f"{dnn[2] - 2.6:.2f} on seeds 1 and 2)" in flat)
    assert (f"NN stays {100 * (min(dnn) / 2.6 - 1):.1f} % to {100 * (max(dnn) / 2.6 - 1):.1f} % above it" in flat
            and "by 0.07 on average" in flat and f"{statistics.mean(dnn) - 2.6:.2f}" == "0.07")
    assert (f"lowers NN by {nn[1] - dnn[1]:.2f}, {nn[2] - dnn[2]:.2f} and {nn[0] - dnn[0]:.2f} (seeds 1, 2, 0) "
            f"and FM by at most 0.03") in flat
    assert all(0 <= f - d <= 0.03 for f, d in zip(fm, dfm))
    largest = [max(p["nn_error"] for p in r["pairs"]) for r in dec]
    assert f"(largest NN {largest[1]:.2f} and {largest[2]:.2f})" in flat and max(largest) < 5
    assert all(max(p["fm_error"] for p in r["pairs"]) < 5 for r in dec)
    share = [round(100 * sum(p["nn_error"] <= p["fm_error"] for p in r["pairs"]) / len(r["pairs"])) for r in dec]
    assert f"NN is at or below FM on {share[1]} % and {share[2]} % of the pairs" in flat
    import report

    top = [max(w["max_loss"] for w in report.loss_windows(f"{base}_6k_decay{s}") if w["end"] > 3000)
           for s in ("", "_seed1", "_seed2")]
    assert f"the largest logged values {top[1]:.2f} and {top[2]:.2f}, seed 0's {top[0]:.2f}" in flat

    def seconds_at(row, step=None):  # the training seconds of a committed log, at a step or its last row
        with open(runpy_mod.RESULTS / f"{row}.metrics.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
        return float(next(r for r in rows if int(r["step"]) == step)["seconds"] if step else rows[-1]["seconds"])

    hours = {round((seconds_at(f"{base}_6k_decay{s}") - seconds_at(f"{base}{s}", 3000)) / 3600, 1) for s in
             ("_seed1", "_seed2")}
    assert hours == {1.4} and "the 3000 new steps took 1.4 h each" in flat


def test_smal_train_hippos_are_the_hippos_of_the_training_split():
    from conftest import data_path

    from geofmap.datasets import load_dataset

    ds = load_dataset("SMAL_r", data_path("SMAL_r"))
    train_names = ds.split("train")
    assert runpy_mod.SMAL_TRAIN_HIPPOS == tuple(n for n in train_names if "hippo" in n.lower())
    left = len(train_names) - len(runpy_mod.SMAL_TRAIN_HIPPOS)
    assert f"(`exclude_shapes`; {left} training shapes)" in " ".join((REPO / "docs" / "results.md").read_text().split())
    cfg = runpy_mod.config_for("smal_unsup_dfn_wks_feature_pw1_nohippo")
    assert cfg.excluded_shapes == runpy_mod.SMAL_TRAIN_HIPPOS
    base = runpy_mod.config_for("smal_unsup_dfn_wks_feature_pw1")
    assert cfg.replace(exclude_shapes="", out_dir=base.out_dir) == base  # the row differs in nothing else
    sup = runpy_mod.config_for("smal_unsup_dfn_wks_feature_pw1_suphippo")
    assert sup.supervised_shapes_set == set(runpy_mod.SMAL_TRAIN_HIPPOS)
    assert sup.replace(supervised_shapes="", out_dir=base.out_dir) == base
    assert {n for n in ds.split("test") if "hippo" in n.lower()} == {"hippo_alpha", "hippos"}  # run.py's comment


def test_report_lists_a_row_once_per_table_though_two_tables_hold_it():
    """A row may sit in two tables (the baseline of a table of its own); every table listing
    results of all tables (symmetric errors, the splits) names it once, and no table of the
    committed page has the same line twice."""
    import re

    import report

    listed = [e for _, names in report.TABLES for e in report.entries(names)]
    assert len(listed) > len(set(listed))  # the case: smal_unsup_dfn_wks_feature_pw1 is in two tables
    assert report.all_entries() == list(dict.fromkeys(listed))
    for dataset in ("FAUST_r", "SMAL_r"):
        got = [(n, t) for n, t, _ in report.results_on(dataset)]
        assert len(got) == len(set(got)), dataset
    text = (REPO / "docs" / "results.md").read_text()
    block = text.split(report.BEGIN, 1)[1].split(report.END, 1)[0]
    for table in re.split(r"\n\s*\n", block):  # a row twice in one table reads as the same line twice
        lines = [line for line in table.splitlines() if line.startswith("| ")]
        assert len(lines) == len(set(lines)), table.splitlines()[0]


def _hippo_groups(row):
    """A SMAL_r row's committed result and its pairs with one test hippo, the pair of the two,
    and the pairs without one."""
    res = json.loads((runpy_mod.RESULTS / f"{row}.json").read_text())
    n_hip = [sum(p[s] in ("hippo_alpha", "hippos") for s in ("shape1", "shape2")) for p in res["pairs"]]
    one = [p for p, n in zip(res["pairs"], n_hip) if n == 1]
    (both,) = [p for p, n in zip(res["pairs"], n_hip) if n == 2]
    rest = [p for p, n in zip(res["pairs"], n_hip) if n == 0]
    return res, one, both, rest


def _pose8_split(pairs):
    """The FAUST_r pairs with a pose-8 test shape (``run.FAUST_POSE8_TEST``, the report's pose-8
    table) and the others."""
    pose8 = [p for p in pairs if {p["shape1"], p["shape2"]} & set(runpy_mod.FAUST_POSE8_TEST)]
    return pose8, [p for p in pairs if p not in pose8]


def _mean(pairs, key):
    import statistics

    return statistics.mean(p[key] for p in pairs)


def test_results_md_nohippo_paragraph_is_the_rows_results():
    """The paragraph on the row trained without the training hippos quotes, for it and for
    the row trained with them, the means of the pair groups as the committed results give them."""
    mean = _mean
    flat = " ".join((REPO / "docs" / "results.md").read_text().split())
    res, one, both, rest = _hippo_groups("smal_unsup_dfn_wks_feature_pw1_nohippo")
    ref, one0, both0, rest0 = _hippo_groups("smal_unsup_dfn_wks_feature_pw1")
    assert len(one) == 30 and len(rest) == 105 and res["meta"]["config"]["exclude_shapes"]
    assert (f"it reads **FM {mean(one, 'fm_error'):.2f} / NN {mean(one, 'nn_error'):.2f}** (the row trained with "
            f"the hippos: {mean(one0, 'fm_error'):.2f} / {mean(one0, 'nn_error'):.2f}), none of them under 20 "
            f"(the best FM {min(p['fm_error'] for p in one):.2f})") in flat
    assert min(p["fm_error"] for p in one) >= 20 and min(p["nn_error"] for p in one) >= 20
    assert (f"two test hippos still maps well ({both['fm_error']:.2f} / {both['nn_error']:.2f}, against "
            f"{both0['fm_error']:.2f} / {both0['nn_error']:.2f})") in flat
    assert (f"({mean(rest, 'fm_error'):.2f} / {mean(rest, 'nn_error'):.2f}, against {mean(rest0, 'fm_error'):.2f} / "
            f"{mean(rest0, 'nn_error'):.2f}; the largest FM {max(p['fm_error'] for p in rest):.2f})") in flat
    assert (f"All 136 pairs: {res['mean']['fm_error']:.2f} / {res['mean']['nn_error']:.2f}, against "
            f"{ref['mean']['fm_error']:.2f} / {ref['mean']['nn_error']:.2f}") in flat
    hip, hip0 = one + [both], one0 + [both0]
    assert (f"(properness {mean(hip, 'properness'):.2f} against {mean(hip0, 'properness'):.2f} over those 31 "
            f"pairs; {mean(rest, 'properness'):.2f} against {mean(rest0, 'properness'):.2f} over the others)") in flat
    assert "with the four training hippos left out of training" in flat and len(runpy_mod.SMAL_TRAIN_HIPPOS) == 4
    assert runpy_mod.config_for("smal_unsup_dfn_wks_feature_pw1_nohippo").iterations == res["meta"]["step"] == 3000


def test_results_md_nohippo_shape_probe_bullet_is_its_probe_file():
    """The shape-probe bullet on the row trained without the training hippos quotes its probe
    file's means (the table's row), and compares its eq. 8 scores with the other row's as said."""
    def summary(row):
        res = json.loads((runpy_mod.RESULTS / f"shape_probe_{row}_test_hippo_alpha+hippos.json").read_text())
        return {s["pairs"]: s for s in res["summary"]}

    new, old = summary("smal_unsup_dfn_wks_feature_pw1_nohippo"), summary("smal_unsup_dfn_wks_feature_pw1")
    one, two = new["with one"], new["between"]
    flat = " ".join((REPO / "docs" / "results.md").read_text().split())
    assert (f"the two rows above those: {one['fm_error']:.2f} / {one['nn_error']:.2f}, `same q` {one['fm_q_same']:.2f}, "
            f"`r up` {one['fm_r_up']:.2f}; the hippo pair {two['fm_error']:.2f} / {two['nn_error']:.2f})") in flat
    assert (f"is far above the range of right pairs ({one['loss']:.2f}), and eq. 8 still scores its wrong maps below "
            f"the ground truth ({one['eq8_nn']:.2f} against {one['eq8_truth']:.2f})") in flat
    assert one["eq8_nn"] < one["eq8_truth"]
    assert one["eq8_truth"] - one["eq8_nn"] < old["with one"]["eq8_truth"] - old["with one"]["eq8_nn"]  # "by less"


def test_results_md_hippo_split_over_the_rows_is_the_results():
    """The hippo split quoted for the xyz rows, and the claim about every unsupervised WKS row,
    come from the committed SMAL_r results."""
    def split(row):
        _, one, both, rest = _hippo_groups(row)
        hit = one + [both]
        return [_mean(g, k) for g in (hit, rest) for k in ("fm_error", "nn_error")], len(hit)

    flat = " ".join((REPO / "docs" / "results.md").read_text().split())
    quotes = {"smal_heading_unsup_dgcnn_ours": "reads {:.2f} / {:.2f} on the 31 pairs with a hippo against {:.2f} / {:.2f}",
              "smal_unsup_dfn_feature": "unsupervised {:.2f} / {:.2f} against {:.2f} / {:.2f}",
              "smal_sup_dfn_vanilla": "xyz DiffusionNet {:.2f} / {:.2f} against {:.2f} / {:.2f}"}
    for row, text in quotes.items():
        means, n = split(row)
        assert n == 31 and text.format(*means) in flat, row
    wks = [r for r in runpy_mod.ROWS if r.startswith("smal_unsup_dfn_wks_")]
    mapped = [r for r in wks if (runpy_mod.RESULTS / f"{r}.json").is_file() and split(r)[0][2] < 8]
    mixed = [r for r in mapped if runpy_mod.config_for(r).supervised_shapes_set]
    assert mixed == ["smal_unsup_dfn_wks_feature_pw1_suphippo"] and split(mixed[0])[0][0] < 20  # "does map them"
    unsup = [r for r in mapped if r not in mixed]
    assert len(unsup) >= 3 and all(split(r)[0][0] > 58 for r in unsup)
    assert ("Every unsupervised WKS row that maps the other animals (under 8 with FM), none of its pairs supervised, "
            "fails the hippo pairs (above 58)") in flat
    assert "(One more WKS row, with the training hippo pairs supervised, does map them: the next paragraph.)" in flat


def test_results_md_suphippo_paragraph_is_the_rows_results():
    """The paragraph on the row whose training hippo pairs are supervised quotes its pair groups,
    per test hippo, its NN shares and properness, against the row trained on eq. 8 alone."""
    import statistics

    mean = _mean
    flat = " ".join((REPO / "docs" / "results.md").read_text().split())
    row = "smal_unsup_dfn_wks_feature_pw1_suphippo"
    res, one, both, rest = _hippo_groups(row)
    ref, one0, both0, rest0 = _hippo_groups("smal_unsup_dfn_wks_feature_pw1")
    cfg = runpy_mod.config_for(row)
    assert res["meta"]["config"]["supervised_shapes"] == ",".join(runpy_mod.SMAL_TRAIN_HIPPOS)
    assert cfg.iterations == res["meta"]["step"] == 3000 and round(res["meta"]["train_seconds"] / 3600, 1) == 1.4
    from conftest import data_path

    from geofmap.datasets import load_dataset

    n_train = len(load_dataset("SMAL_r", data_path("SMAL_r")).split("train"))
    assert f"four of the {n_train} training shapes" in flat and len(runpy_mod.SMAL_TRAIN_HIPPOS) == 4
    assert (f"it reads **FM {mean(one, 'fm_error'):.2f} / NN {mean(one, 'nn_error'):.2f}** (trained on eq. 8 alone: "
            f"{mean(one0, 'fm_error'):.2f} / {mean(one0, 'nn_error'):.2f}), the largest FM "
            f"{max(p['fm_error'] for p in one):.2f}") in flat
    for shape in ("hippo_alpha", "hippos"):
        own = [p for p in one if shape in (p["shape1"], p["shape2"])]
        assert (f"`{shape}` {mean(own, 'fm_error'):.2f} / {mean(own, 'nn_error'):.2f} over its {len(own)}") in flat
    assert (f"The pair of the two test hippos reads {both['fm_error']:.2f} / {both['nn_error']:.2f} "
            f"({both0['fm_error']:.2f} / {both0['nn_error']:.2f}), the 105 pairs without a hippo "
            f"{mean(rest, 'fm_error'):.2f} / {mean(rest, 'nn_error'):.2f} ({mean(rest0, 'fm_error'):.2f} / "
            f"{mean(rest0, 'nn_error'):.2f}), and all 136 pairs **{res['mean']['fm_error']:.2f} / "
            f"{res['mean']['nn_error']:.2f}** ({ref['mean']['fm_error']:.2f} / {ref['mean']['nn_error']:.2f})") in flat

    def within(pairs):
        return sum(p["nn_error"] <= 1.1 * p["fm_error"] for p in pairs)

    assert within(one0) == len(one0) == 30
    med = [statistics.median(p[k] for p in one) for k in ("fm_error", "nn_error")]
    assert (f"NN within 10 % of FM on {within(one)} of the 30, against all 30 trained on eq. 8 alone; the medians "
            f"{med[0]:.2f} and {med[1]:.2f})") in flat
    assert (f"its largest error is {max(p['nn_error'] for p in rest):.2f} ({max(p['nn_error'] for p in rest0):.2f}), with "
            f"NN more than 10 % above FM on {len(rest) - within(rest)} of them (against {len(rest0) - within(rest0)})") in flat
    hip, hip0 = one + [both], one0 + [both0]
    assert (f"(properness {mean(hip, 'properness'):.2f} against {mean(hip0, 'properness'):.2f} over the 31 pairs with a "
            f"hippo, {mean(rest, 'properness'):.2f} against {mean(rest0, 'properness'):.2f} over the others)") in flat


def test_results_md_suphippo_shape_probe_bullet_is_its_probe_file():
    """The shape-probe bullet on the row with supervised hippo pairs quotes its probe file's means,
    and the eq. 8 score of the row trained on eq. 8 alone, from their files."""
    def summary(row):
        res = json.loads((runpy_mod.RESULTS / f"shape_probe_{row}_test_hippo_alpha+hippos.json").read_text())
        return {s["pairs"]: s for s in res["summary"]}

    one = summary("smal_unsup_dfn_wks_feature_pw1_suphippo")["with one"]
    old = summary("smal_unsup_dfn_wks_feature_pw1")["with one"]
    flat = " ".join((REPO / "docs" / "results.md").read_text().split())
    assert (f"the two rows above the last two) maps the test hippos onto the other animals the right way round (`r long` "
            f"{one['fm_r_long']:.2f}, `same q` {one['fm_q_same']:.2f}; {one['fm_error']:.2f} / {one['nn_error']:.2f})") in flat
    assert (f"Its loss on them is the highest of the table ({one['loss']:.2f}), and eq. 8 scores its right maps no lower "
            f"than the ground truth ({one['eq8_nn']:.2f} against {one['eq8_truth']:.2f}), where the row trained on eq. 8 "
            f"alone found maps it scores at {old['eq8_nn']:.2f}") in flat
    assert one["eq8_nn"] >= one["eq8_truth"] > old["eq8_nn"]
    files = sorted(runpy_mod.RESULTS.glob("shape_probe_*.json"))
    losses = [s["loss"] for f in files for s in json.loads(f.read_text())["summary"] if s["pairs"] in ("with one", "between")]
    assert max(losses) == one["loss"]  # "the highest of the table" (the table holds every probe file's rows)


def test_results_md_suphippo_training_pairs_probe_is_its_probe_file():
    """The bullet and the sentences on the supervised training pairs of the row with supervised
    hippo pairs quote its training-split probe file: the means, the NN share within 10 % of FM,
    and the means over the other pairs of the error and of the wrong-half shares of both maps."""
    import statistics

    name = f"shape_probe_smal_unsup_dfn_wks_feature_pw1_suphippo_train_{'+'.join(runpy_mod.SMAL_TRAIN_HIPPOS)}.json"
    res = json.loads((runpy_mod.RESULTS / name).read_text())
    assert res["split"] == "train" and set(res["shapes"]) == set(runpy_mod.SMAL_TRAIN_HIPPOS)
    one = {s["pairs"]: s for s in res["summary"]}["with one"]
    pairs = [p for p in res["pairs"] if p["probed"] == 1]
    assert len(pairs) == one["n_pairs"] == 112
    flat = " ".join((REPO / "docs" / "results.md").read_text().split())
    assert (f"(the last two rows): {one['fm_error']:.2f} / {one['nn_error']:.2f} over the {len(pairs)} pairs of a "
            f"training hippo with another animal") in flat
    assert f"Its `loss` there is eq. 7's ({one['loss']:.2f})." in flat
    cfg = runpy_mod.config_for(res["row"])
    for p in pairs:  # every probed pair was trained on eq. 7: one of its shapes is supervised
        assert {p["shape1"], p["shape2"]} & cfg.supervised_shapes_set
    med = [statistics.median(p[k] for p in pairs) for k in ("fm_error", "nn_error")]
    good = [p for p in pairs if p["nn_error"] <= 1.1 * p["fm_error"]]
    bad = [p for p in pairs if p not in good]
    assert (f"the row reads FM {one['fm_error']:.2f} / NN {one['nn_error']:.2f} (median {med[0]:.2f} / "
            f"{med[1]:.2f}), NN within 10 % of FM on {len(good)} of them") in flat
    m = {k: _mean(bad, k) for k in ("fm_error", "nn_error", "fm_wrong_long", "nn_wrong_long", "fm_wrong_across",
                                    "nn_wrong_across")}
    assert (f"On the {len(bad)} other pairs NN's excess is coarse ({m['nn_error']:.2f} against FM's "
            f"{m['fm_error']:.2f}): it sends twice FM's share of the points to the wrong half along the body (`off long` "
            f"{m['nn_wrong_long']:.3f} against {m['fm_wrong_long']:.3f}) and more to the wrong side (`off acr` "
            f"{m['nn_wrong_across']:.3f} against {m['fm_wrong_across']:.3f})") in flat
    assert 1.9 < m["nn_wrong_long"] / m["fm_wrong_long"] < 2.2 and m["nn_wrong_across"] > m["fm_wrong_across"]


def test_report_says_a_row_with_supervised_shapes_is_mixed():
    import report

    cells = report.row_cells("smal_unsup_dfn_wks_feature_pw1_suphippo")
    assert cells[2] == "unsupervised, the pairs with `supervised_shapes` supervised"
    assert report.row_cells("smal_unsup_dfn_wks_feature_pw1_nohippo")[2] == "unsupervised"


def test_results_md_deltaconv_vanilla_paragraph_is_the_rows_results():
    """The paragraph on the vanilla DeltaConv row quotes its result, its pose-8 split, its
    completeness against the vanilla DGCNN's and its loss windows, as the committed files give
    them; learn.md quotes the same result."""
    import statistics

    import report

    mean = _mean
    flat = " ".join((REPO / "docs" / "results.md").read_text().split())
    res = json.loads((runpy_mod.RESULTS / "faust_unsup_deltaconv_vanilla.json").read_text())
    dg = json.loads((runpy_mod.RESULTS / "faust_unsup_dgcnn_vanilla.json").read_text())
    m, pairs = res["mean"], res["pairs"]
    assert res["meta"]["step"] == 3000 and len(pairs) == 190 and res["meta"]["config"]["extractor"] == "deltaconv"
    assert round(res["meta"]["train_seconds"] / 3600, 1) == 1.4 and "1.4 h on one thread" in flat
    paper_fm, paper_nn = res["meta"]["paper_fm_nn"]
    med = [statistics.median(p[k] for p in pairs) for k in ("fm_error", "nn_error")]
    assert (f"**FM {m['fm_error']:.2f} / NN {m['nn_error']:.2f}** (median {med[0]:.2f} / {med[1]:.2f}) against "
            f"the paper's {paper_fm} / {paper_nn}") in flat
    assert (f"(NN {m['nn_error'] / m['fm_error']:.2f}x FM, the paper's {paper_nn / paper_fm:.2f}x; no pair under 5 "
            f"with NN)") in flat and min(p["nn_error"] for p in pairs) >= 5
    pose8, rest = _pose8_split(pairs)
    assert (f"(the {len(pose8)} pairs with one read {mean(pose8, 'fm_error'):.2f} / {mean(pose8, 'nn_error'):.2f}); "
            f"the {len(rest)} others read {mean(rest, 'fm_error'):.2f} / {mean(rest, 'nn_error'):.2f}") in flat
    assert f"the same protocol ({dg['mean']['fm_error']:.2f} / {dg['mean']['nn_error']:.2f})" in flat
    assert (f"completeness {m['completeness1']:.3f}, the share of the features' energy in the basis (Definition 3.1), "
            f"against {dg['mean']['completeness1']:.3f} for the vanilla DGCNN") in flat
    last = [w["mean_loss"] for w in report.loss_windows("faust_unsup_deltaconv_vanilla") if w["end"] > 2000]
    assert len(last) == 4 and last == sorted(last, reverse=True)  # "still falling"
    assert "the 250-step windows' means " + ", ".join(f"{v:.2f}" for v in last[:3]) + f", {last[3]:.2f}" in flat
    dgw = {w["end"]: w["mean_loss"] for w in report.loss_windows("faust_unsup_dgcnn_vanilla")}
    assert f"vanilla DGCNN's moved from {dgw[2250]:.2f} to {dgw[3000]:.2f}" in flat
    learn = " ".join((REPO / "docs" / "learn.md").read_text().split())
    assert f"(`faust_unsup_deltaconv_vanilla`, FM {m['fm_error']:.2f} / NN {m['nn_error']:.2f}, and" in learn


def test_results_md_deltaconv_ours_paragraph_is_the_rows_results():
    """The paragraph on the modified DeltaConv row quotes its result against the paper's and the
    vanilla row's, its NN share and its pose-8 split, from the committed results."""
    import statistics

    mean = _mean
    flat = " ".join((REPO / "docs" / "results.md").read_text().split())
    res = json.loads((runpy_mod.RESULTS / "faust_unsup_deltaconv_ours.json").read_text())
    van = json.loads((runpy_mod.RESULTS / "faust_unsup_deltaconv_vanilla.json").read_text())
    m, pairs, cfg = res["mean"], res["pairs"], res["meta"]["config"]
    assert res["meta"]["step"] == 3000 and len(pairs) == 190 and cfg["smooth"] and cfg["properness"] == "feature"
    assert round(res["meta"]["train_seconds"] / 3600, 1) == 1.3 and cfg["threads"] == 2
    med = [statistics.median(p[k] for p in pairs) for k in ("fm_error", "nn_error")]
    paper = res["meta"]["paper_fm_nn"]
    assert (f"**FM {m['fm_error']:.2f} / NN {m['nn_error']:.2f}** (median {med[0]:.2f} / {med[1]:.2f}) against the "
            f"paper's {paper[0]} / {paper[1]}") in flat
    below = sum(p["nn_error"] <= p["fm_error"] for p in pairs)
    assert (f"NN drops from {van['mean']['nn_error']:.2f} to {m['nn_error']:.2f} and is now below FM "
            f"({m['nn_error'] / m['fm_error']:.2f}x FM; NN <= FM on {below} of the 190 pairs)") in flat
    assert f"(completeness {m['completeness1']:.3f} against {van['mean']['completeness1']:.3f})" in flat
    assert f"The means are {round(m['fm_error'] / paper[0])}x the paper's" in flat
    assert round(m["nn_error"] / paper[1]) == round(m["fm_error"] / paper[0])  # both columns
    learn = " ".join((REPO / "docs" / "learn.md").read_text().split())
    assert f"`faust_unsup_deltaconv_ours`, FM {m['fm_error']:.2f} / NN {m['nn_error']:.2f};" in learn
    pose8, rest = _pose8_split(pairs)
    assert (f"the {len(pose8)} pairs with a pose-8 shape read {mean(pose8, 'fm_error'):.2f} / "
            f"{mean(pose8, 'nn_error'):.2f}, the {len(rest)} others {mean(rest, 'fm_error'):.2f} / "
            f"{mean(rest, 'nn_error'):.2f}") in flat


def _heading_split_quote(row):
    """How a paragraph quotes a SMAL_r row's line of the heading split table: its pairs facing
    more than 90 degrees apart, then those facing alike."""
    text = (REPO / "docs" / "results.md").read_text()
    (line,) = [ln for ln in text.splitlines() if ln.startswith(f"| `{row}` |") and " | 63 / 73 | " in ln]
    apart, alike = line.split(" | ")[3:5]
    return f"({apart} facing apart, {alike} alike)"


def _heading_groups(row):
    """A SMAL_r row's test pairs facing more than 90 degrees apart and those facing alike, split
    by ``report.heading_apart`` (the flags ``report.heading_table`` splits by)."""
    import report

    apart = report.heading_apart()
    pairs = json.loads((runpy_mod.RESULTS / f"{row}.json").read_text())["pairs"]
    far = [p for p in pairs if apart[frozenset((p["shape1"], p["shape2"]))]]
    return far, [p for p in pairs if not apart[frozenset((p["shape1"], p["shape2"]))]]


def _hippo_split_quote(row):
    """How a paragraph quotes a SMAL_r row's pair groups, the worst first: the pairs with one
    test hippo, then (after ``; the N without one``) those without; the FM / NN means of each."""
    _, one, _, rest = _hippo_groups(row)
    assert all(_mean(one, k) > _mean(rest, k) for k in ("fm_error", "nn_error"))  # "the worst"
    return (f"({_mean(one, 'fm_error'):.2f} / {_mean(one, 'nn_error'):.2f}; the {len(rest)} without one "
            f"{_mean(rest, 'fm_error'):.2f} / {_mean(rest, 'nn_error'):.2f})"), len(one)


def _hippo_not_worst_quote(row):
    """How a paragraph quotes a SMAL_r row's pair groups where the pairs with one test hippo are
    below the others on both columns: those pairs, then the pairs without one (FM / NN means)."""
    _, one, _, rest = _hippo_groups(row)
    assert all(_mean(one, k) < _mean(rest, k) for k in ("fm_error", "nn_error"))  # "not the worst"
    return (f"the {len(one)} pairs with one test hippo read {_mean(one, 'fm_error'):.2f} / "
            f"{_mean(one, 'nn_error'):.2f}, the {len(rest)} without one {_mean(rest, 'fm_error'):.2f} / "
            f"{_mean(rest, 'nn_error'):.2f}")


def _falling_loss_quote(row):
    """How a paragraph quotes a row's loss still falling at its end: the means of its last three
    250-step windows, which fall, the last the lowest of the run."""
    import report

    windows = [w["mean_loss"] for w in report.loss_windows(row)]
    assert windows[-3:] == sorted(windows[-3:], reverse=True) and windows[-1] == min(windows)
    return f"the 250-step windows' means {windows[-3]:.2f}, {windows[-2]:.2f}, {windows[-1]:.2f} over the last 750"


def _trained_row(row, *, steps, n_pairs, extractor, loss, properness, hours, threads):
    """A row's committed result, checked against the training its paragraph states (``steps``
    iterations on ``n_pairs`` test pairs, the extractor, the loss, the properness and the smoothing
    that goes with it, the hours and threads); returns it and its bold line as the paragraphs print
    it (``**FM a / NN b** (median c / d)``)."""
    import statistics

    res = json.loads((runpy_mod.RESULTS / f"{row}.json").read_text())
    m, pairs, cfg = res["mean"], res["pairs"], res["meta"]["config"]
    assert res["meta"]["step"] == steps and len(pairs) == n_pairs and cfg["extractor"] == extractor
    assert cfg["loss"] == loss and cfg["properness"] == properness and cfg["smooth"] == (properness != "none")
    assert round(res["meta"]["train_seconds"] / 3600, 1) == hours and cfg["threads"] == threads
    med = [statistics.median(p[k] for p in pairs) for k in ("fm_error", "nn_error")]
    return res, f"**FM {m['fm_error']:.2f} / NN {m['nn_error']:.2f}** (median {med[0]:.2f} / {med[1]:.2f})"


def _deltaconv_row(row, flat, *, n_pairs, loss, properness, hours, threads, steps=3000):
    """A DeltaConv row's committed result, checked against the training its paragraph states
    (``steps`` iterations, the loss, properness and smoothing of its kind, the hours and threads)
    and against its paragraph's bold line (the means, the medians, the paper's numbers)."""
    res, bold = _trained_row(row, steps=steps, n_pairs=n_pairs, extractor="deltaconv", loss=loss,
                             properness=properness, hours=hours, threads=threads)
    paper = res["meta"]["paper_fm_nn"]
    assert f"{bold} against the paper's {paper[0]} / {paper[1]}" in flat
    return res


def test_results_md_sup_deltaconv_vanilla_paragraph_is_the_rows_results():
    """The paragraph on the supervised vanilla DeltaConv row quotes its result against the paper's
    and the supervised vanilla DGCNN's, its NN shares, its pose-8 split, its completeness and its
    last loss windows, as the committed files give them."""

    import report

    mean = _mean
    flat = " ".join((REPO / "docs" / "results.md").read_text().split())
    row = "faust_sup_deltaconv_vanilla"
    res = _deltaconv_row(row, flat, n_pairs=190, loss="supervised", properness="none", hours=1.4, threads=1)
    dg = json.loads((runpy_mod.RESULTS / "faust_sup_dgcnn_vanilla.json").read_text())
    un = json.loads((runpy_mod.RESULTS / "faust_unsup_deltaconv_vanilla.json").read_text())
    m, pairs = res["mean"], res["pairs"]
    paper_fm, paper_nn = res["meta"]["paper_fm_nn"]
    below = sum(p["nn_error"] <= p["fm_error"] for p in pairs)
    assert (f"(NN {m['nn_error'] / m['fm_error']:.2f}x FM, the paper's {paper_nn / paper_fm:.2f}x; no pair under 5 "
            f"with NN, NN at or below FM on {below} of the 190)") in flat and min(p["nn_error"] for p in pairs) >= 5
    assert f"the same protocol ({dg['mean']['fm_error']:.2f} / {dg['mean']['nn_error']:.2f})" in flat
    assert f"{sum(p['fm_error'] > 20 for p in pairs)} pairs are above 20 with FM" in flat
    learn = " ".join((REPO / "docs" / "learn.md").read_text().split())
    ours = json.loads((runpy_mod.RESULTS / "faust_sup_deltaconv_ours.json").read_text())["mean"]
    assert (f"(`faust_sup_deltaconv_vanilla`, FM {m['fm_error']:.2f} / NN {m['nn_error']:.2f}, and "
            f"`faust_sup_deltaconv_ours`, FM {ours['fm_error']:.2f} / NN {ours['nn_error']:.2f})") in learn
    pose8, rest = _pose8_split(pairs)
    assert (f"the {len(rest)} pairs without a pose-8 shape read {mean(rest, 'fm_error'):.2f} / "
            f"{mean(rest, 'nn_error'):.2f} (the {len(pose8)} with one {mean(pose8, 'fm_error'):.2f} / "
            f"{mean(pose8, 'nn_error'):.2f})") in flat
    assert (f"(completeness {m['completeness1']:.3f}, against {dg['mean']['completeness1']:.3f} for the vanilla "
            f"DGCNN), as those of the unsupervised vanilla DeltaConv ({un['mean']['completeness1']:.3f})") in flat
    windows = [w["mean_loss"] for w in report.loss_windows(row)]
    last = windows[-3:]
    assert last == sorted(last, reverse=True) and last[1] - last[2] == max(a - b for a, b in zip(windows[1:], windows[2:]))
    assert f"the 250-step windows' means {last[0]:.2f}, {last[1]:.2f}, {last[2]:.2f} over the last 750" in flat


def test_results_md_smal_sup_deltaconv_vanilla_paragraph_is_the_rows_results():
    """The paragraph on the supervised vanilla DeltaConv row of SMAL_r quotes its result against
    the paper's and the supervised vanilla DGCNN's, its NN shares, its hippo groups, its heading
    split, its completeness and its last loss windows, as the committed files give them."""
    flat = " ".join((REPO / "docs" / "results.md").read_text().split())
    row = "smal_sup_deltaconv_vanilla"
    res = _deltaconv_row(row, flat, n_pairs=136, loss="supervised", properness="none", hours=1.4, threads=1)
    dg = json.loads((runpy_mod.RESULTS / "smal_sup_dgcnn_vanilla.json").read_text())["mean"]
    m, pairs = res["mean"], res["pairs"]
    paper_fm, paper_nn = res["meta"]["paper_fm_nn"]
    assert not any(p["nn_error"] <= p["fm_error"] for p in pairs)
    assert (f"(NN {m['nn_error'] / m['fm_error']:.2f}x FM, the paper's {paper_nn / paper_fm:.2f}x; NN at or below "
            f"FM on no pair, the best NN pair {min(p['nn_error'] for p in pairs):.2f})") in flat
    assert m["fm_error"] > 2 * paper_fm and f"{m['fm_error'] / dg['fm_error']:.1f}x that of the" in flat
    assert f"of the same protocol ({dg['fm_error']:.2f} / {dg['nn_error']:.2f})" in flat
    assert f"{sum(p['fm_error'] > 20 for p in pairs)} pairs are above 20 with FM" in flat
    groups, n_one = _hippo_split_quote(row)
    assert f"The {n_one} pairs with one test hippo are the worst {groups}" in flat
    assert _heading_split_quote(row) in flat
    assert f"(completeness {m['completeness1']:.3f} against {dg['completeness1']:.3f})" in flat
    assert _falling_loss_quote(row) in flat
    learn = " ".join((REPO / "docs" / "learn.md").read_text().split())
    ours = json.loads((runpy_mod.RESULTS / "smal_sup_deltaconv_ours.json").read_text())["mean"]
    assert (f"(supervised: `{row}`, FM {m['fm_error']:.2f} / NN {m['nn_error']:.2f}, and `smal_sup_deltaconv_ours`, "
            f"FM {ours['fm_error']:.2f} / NN {ours['nn_error']:.2f};") in learn


def test_results_md_smal_sup_deltaconv_ours_paragraph_is_the_rows_results():
    """The paragraph on the supervised modified DeltaConv row of SMAL_r quotes its result against
    the paper's, the vanilla row's and the modified DGCNN's, its NN share, its hippo groups, its
    heading split and its last loss windows, from the committed files."""
    flat = " ".join((REPO / "docs" / "results.md").read_text().split())
    row = "smal_sup_deltaconv_ours"
    res = _deltaconv_row(row, flat, n_pairs=136, loss="supervised", properness="feature", hours=1.8, threads=2)
    van = json.loads((runpy_mod.RESULTS / "smal_sup_deltaconv_vanilla.json").read_text())["mean"]
    dg_res = json.loads((runpy_mod.RESULTS / "smal_sup_dgcnn_ours.json").read_text())
    dg, dg_paper = dg_res["mean"], dg_res["meta"]["paper_fm_nn"]
    m, pairs = res["mean"], res["pairs"]
    paper = res["meta"]["paper_fm_nn"]
    assert (f"FM from {van['fm_error']:.2f} to {m['fm_error']:.2f} and NN from {van['nn_error']:.2f} to "
            f"{m['nn_error']:.2f} ({van['nn_error'] / m['nn_error']:.1f}x lower), with completeness rising from "
            f"{van['completeness1']:.3f} to {m['completeness1']:.3f}") in flat
    assert not any(p["fm_error"] > 20 for p in pairs)
    assert f"no pair above 20 with FM ({sum(p['nn_error'] > 20 for p in pairs)} with NN)" in flat
    within = sum(p["nn_error"] <= 1.1 * p["fm_error"] for p in pairs)
    assert (f"NN is {round(100 * (m['nn_error'] / m['fm_error'] - 1))} % above FM and within 10 % of it on only "
            f"{within} of the 136 pairs") in flat
    assert (f"FM by {round(100 * (m['fm_error'] / paper[0] - 1))} % and NN by "
            f"{round(100 * (m['nn_error'] / paper[1] - 1))} %") in flat
    groups, n_one = _hippo_split_quote(row)
    assert f"The {n_one} pairs with one test hippo are again the worst {groups}" in flat
    assert _heading_split_quote(row) in flat
    assert (f"(`smal_sup_dgcnn_ours`, {dg['fm_error']:.2f} / {dg['nn_error']:.2f}), as in the paper "
            f"({dg_paper[0]} / {dg_paper[1]} there)") in flat
    assert _falling_loss_quote(row) in flat


def _continued_row(row, base, flat, *, on=None, **kw):
    """A DeltaConv row continued from ``base``'s parked 3000-iteration model to 6000 (weights
    only): its result (:func:`_deltaconv_row`), the base's, and the paragraph's time for the 3000
    new iterations (``... took X h on ON``, ON by default the final ``threads``: "one thread" or
    "two threads")."""
    res = _deltaconv_row(row, flat, steps=6000, **kw)
    first = json.loads((runpy_mod.RESULTS / f"{base}.json").read_text())
    assert res["meta"]["warm_start_step"] == 3000 and res["meta"]["config"]["warm_start"] == f"{base}.pt"
    assert first["meta"]["step"] == 3000
    new_hours = (res["meta"]["train_seconds"] - first["meta"]["train_seconds"]) / 3600
    on = on or {1: "one thread", 2: "two threads"}[kw["threads"]]
    assert f"the 3000 new iterations took {new_hours:.1f} h on {on}" in flat
    return res, first


def test_results_md_smal_sup_deltaconv_ours_6k_paragraph_is_the_rows_results():
    """The paragraph on the supervised modified SMAL_r DeltaConv continued to 6000 iterations
    quotes its result against its own 3000-iteration model's, the paper's and the modified
    DGCNN's, its NN share (within 10 % of FM), its hippo groups, its heading split and its last
    loss windows, from the committed files; the row is the 3000 model's weights trained on."""
    import report

    flat = " ".join((REPO / "docs" / "results.md").read_text().split())
    row, base = "smal_sup_deltaconv_ours_6k", "smal_sup_deltaconv_ours"
    res, first = _continued_row(row, base, flat, n_pairs=136, loss="supervised", properness="feature", hours=2.9,
                                threads=2)
    dg = json.loads((runpy_mod.RESULTS / "smal_sup_dgcnn_ours.json").read_text())
    assert dg["meta"]["step"] == 3000
    m, pairs, paper = res["mean"], res["pairs"], res["meta"]["paper_fm_nn"]
    f0, d = first["mean"], dg["mean"]
    assert f"Against its 3000-iteration model ({f0['fm_error']:.2f} / {f0['nn_error']:.2f}) both columns fall" in flat
    assert m["fm_error"] < f0["fm_error"] and f0["nn_error"] - m["nn_error"] > f0["fm_error"] - m["fm_error"]
    within = sum(p["nn_error"] <= 1.1 * p["fm_error"] for p in pairs)
    below = sum(p["nn_error"] <= p["fm_error"] for p in pairs)
    assert m["nn_error"] <= 1.1 * m["fm_error"]  # "that target is met"
    assert (f"NN is now {round(100 * (m['nn_error'] / m['fm_error'] - 1))} % above FM and within 10 % of it on "
            f"{within} of the 136 pairs (at or below it on {below})") in flat
    big = [max(p[k] for p in pairs) for k in ("fm_error", "nn_error")]
    assert max(big) <= 20 and f"(the largest FM {big[0]:.2f}, the largest NN {big[1]:.2f})" in flat
    assert (f"FM by {round(100 * (m['fm_error'] / paper[0] - 1))} % and NN by "
            f"{round(100 * (m['nn_error'] / paper[1] - 1))} %") in flat
    assert m["fm_error"] < d["fm_error"] and m["nn_error"] < d["nn_error"]
    assert f"(`smal_sup_dgcnn_ours`, {d['fm_error']:.2f} / {d['nn_error']:.2f} at 3000)" in flat
    groups, n_one = _hippo_split_quote(row)
    assert f"The {n_one} pairs with one test hippo are again the worst {groups}" in flat
    assert _heading_split_quote(row) in flat
    assert f"(completeness {m['completeness1']:.3f})" in flat
    assert _falling_loss_quote(row) in flat
    assert f"from {report.loss_windows(row)[0]['mean_loss']:.2f} over steps 3000-3250" in flat
    assert report.loss_windows(row)[0]["end"] == 3250
    learn = " ".join((REPO / "docs" / "learn.md").read_text().split())
    assert (f"the supervised modified SMAL_r row reads FM {m['fm_error']:.2f} / NN {m['nn_error']:.2f} (`{row}`), "
            "with NN within 10 % of FM") in learn


def test_results_md_smal_sup_deltaconv_ours_9k_decay_paragraph_is_the_rows_results():
    """The paragraph on the supervised modified SMAL_r DeltaConv continued from 6000 to 9000
    iterations at lr 2.5e-4: its training (the 6000 model's weights, the decay, the new hours), its
    result against the 6000 model's, the paper's and every SMAL_r row of the page, its NN share,
    its hippo groups, its heading split, its completeness and its loss windows, from the files."""
    import glob

    import report

    flat = " ".join((REPO / "docs" / "results.md").read_text().split())
    row, base = "smal_sup_deltaconv_ours_9k_decay", "smal_sup_deltaconv_ours_6k"
    res = _deltaconv_row(row, flat, steps=9000, n_pairs=136, loss="supervised", properness="feature", hours=5.3,
                         threads=1)
    first = json.loads((runpy_mod.RESULTS / f"{base}.json").read_text())
    cfg = res["meta"]["config"]
    assert res["meta"]["warm_start_step"] == 6000 == first["meta"]["step"] and cfg["warm_start"] == f"{base}.pt"
    assert cfg["lr"] * cfg["lr_decay"] ** (6000 // cfg["lr_decay_every"]) == 2.5e-4 and cfg["lr_decay_every"] == 3000
    new_hours = (res["meta"]["train_seconds"] - first["meta"]["train_seconds"]) / 3600
    assert f"the 3000 new iterations took {new_hours:.1f} h on one thread over two sessions, parked at " in flat
    m, pairs, paper = res["mean"], res["pairs"], res["meta"]["paper_fm_nn"]
    f0 = first["mean"]
    lower = [sum(p[k] < q[k] for p, q in zip(pairs, first["pairs"])) for k in ("fm_error", "nn_error")]
    assert [p["shape1"] for p in pairs] == [q["shape1"] for q in first["pairs"]]
    assert (f"Against its 6000-iteration model ({f0['fm_error']:.2f} / {f0['nn_error']:.2f}) both columns fall again "
            f"(FM lower on {lower[0]} pairs, NN on {lower[1]}), NN the more") in flat
    assert f0["nn_error"] - m["nn_error"] > f0["fm_error"] - m["fm_error"] > 0
    within = sum(p["nn_error"] <= 1.1 * p["fm_error"] for p in pairs)
    below = sum(p["nn_error"] <= p["fm_error"] for p in pairs)
    assert (f"NN is now {100 * (m['nn_error'] / m['fm_error'] - 1):.1f} % above FM and within 10 % of it on {within} "
            f"of the 136 pairs (at or below it on {below}); the largest FM is {max(p['fm_error'] for p in pairs):.2f}, "
            f"the largest NN {max(p['nn_error'] for p in pairs):.2f}") in flat
    smal = {}
    for f in glob.glob(str(runpy_mod.RESULTS / "*.json")):
        r = json.loads(Path(f).read_text())
        if r.get("meta", {}).get("config", {}).get("dataset") == "SMAL_r" and "mean" in r:
            smal[Path(f).stem] = r["mean"]
    assert min(smal, key=lambda r: smal[r]["nn_error"]) == row
    under = sorted((r for r in smal if smal[r]["fm_error"] < m["fm_error"]), key=lambda r: smal[r]["fm_error"])
    assert under == ["smal_sup_dfn_vanilla", "smal_unsup_dfn_wks_feature_pw1_suphippo"]
    assert (f"(`{under[0]}`, {smal[under[0]]['fm_error']:.2f}, whose NN is {smal[under[0]]['nn_error']:.2f}, and "
            f"`{under[1]}`, {smal[under[1]]['fm_error']:.2f})") in flat
    assert (f"FM by {round(100 * (m['fm_error'] / paper[0] - 1))} % and NN by "
            f"{round(100 * (m['nn_error'] / paper[1] - 1))} %: the paper has NN below FM here") in flat
    assert paper[1] < paper[0]
    groups, n_one = _hippo_split_quote(row)
    assert f"The {n_one} pairs with one test hippo are again the worst {groups}" in flat
    assert _heading_split_quote(row) in flat
    assert f"completeness stays at {m['completeness1']:.3f}" in flat
    assert round(m["completeness1"], 2) == round(f0["completeness1"], 2)
    windows = report.loss_windows(row)
    assert windows[0]["end"] == 6250 and windows[3]["end"] == 7000 and windows[-1]["end"] == 9000
    mid = [w["mean_loss"] for w in windows if 7000 < w["end"] <= 8500]
    assert (f"(the 250-step windows' means {windows[0]['mean_loss']:.2f} over steps 6000-6250, "
            f"{windows[3]['mean_loss']:.2f} at 7000), stayed between {min(mid):.2f} and {max(mid):.2f} up to 8500, and "
            f"read {windows[-2]['mean_loss']:.2f} and {windows[-1]['mean_loss']:.2f} in the last two windows") in flat
    assert windows[-1]["mean_loss"] < windows[-2]["mean_loss"] < min(mid)
    assert "`smal_sup_deltaconv_vanilla_9k_decay`), is not run yet" not in flat or not (
        runpy_mod.RESULTS / "smal_sup_deltaconv_vanilla_9k_decay.json").exists()
    learn = " ".join((REPO / "docs" / "learn.md").read_text().split())
    assert cfg["lr_decay"] ** 2 == 0.25  # "at a quarter of the learning rate"
    assert (f"and on to 9000 at a quarter of the learning rate FM {m['fm_error']:.2f} / NN {m['nn_error']:.2f} "
            f"(`{row}`)") in learn
    from results_page import last_park  # last: it skips in a clone without the parking history

    assert f"over two sessions, parked at {last_park(row)}, beside other jobs" in flat


def _fall_from_base(res, base, flat, base_steps):
    """A row continued from ``base``: the same pairs in the same order, the hours of its new
    iterations, and its "Against its N-iteration model (FM / NN) both columns fall (FM lower
    on a pairs, NN on b)" quote checked; returns the base's result, the new hours and (a, b)."""
    first = json.loads((runpy_mod.RESULTS / f"{base}.json").read_text())
    pairs, f0 = res["pairs"], first["mean"]
    assert [(p["shape1"], p["shape2"]) for p in pairs] == [(p["shape1"], p["shape2"]) for p in first["pairs"]]
    lower = [sum(p[k] < q[k] for p, q in zip(pairs, first["pairs"])) for k in ("fm_error", "nn_error")]
    assert (f"Against its {base_steps}-iteration model ({f0['fm_error']:.2f} / {f0['nn_error']:.2f}) both columns "
            f"fall (FM lower on {lower[0]} pairs, NN on {lower[1]})") in flat
    return first, (res["meta"]["train_seconds"] - first["meta"]["train_seconds"]) / 3600, lower


def test_results_md_smal_sup_deltaconv_vanilla_9k_decay_paragraph_is_the_rows_results():
    """The paragraph on the supervised vanilla SMAL_r DeltaConv continued from 6000 to 9000
    iterations at lr 2.5e-4, the control of the modified 9000-iteration row: its training, its
    result against its 6000 model's pair by pair, its NN gap, the modified row at the same budget,
    the paper, its hippo groups and heading split, and its loss windows, from the files."""
    import report

    flat = " ".join((REPO / "docs" / "results.md").read_text().split())
    row, base = "smal_sup_deltaconv_vanilla_9k_decay", "smal_sup_deltaconv_vanilla_6k"
    res = _deltaconv_row(row, flat, steps=9000, n_pairs=136, loss="supervised", properness="none", hours=4.4,
                         threads=1)
    first, new_hours, lower = _fall_from_base(res, base, flat, 6000)
    ours = json.loads((runpy_mod.RESULTS / "smal_sup_deltaconv_ours_9k_decay.json").read_text())
    cfg = res["meta"]["config"]
    assert res["meta"]["warm_start_step"] == 6000 == first["meta"]["step"] and cfg["warm_start"] == f"{base}.pt"
    assert cfg["lr"] * cfg["lr_decay"] ** (6000 // cfg["lr_decay_every"]) == 2.5e-4
    assert {k: v for k, v in cfg.items() if k not in ("properness", "smooth", "warm_start", "out_dir", "threads")} == {
        k: v for k, v in ours["meta"]["config"].items() if k not in ("properness", "smooth", "warm_start", "out_dir",
                                                                      "threads")}  # "as the modified one was"
    assert f"the 3000 new iterations took {new_hours:.1f} h on one thread over two sessions, parked at " in flat
    m, pairs, (pfm, pnn) = res["mean"], res["pairs"], res["meta"]["paper_fm_nn"]
    om = ours["mean"]
    below = sum(p["nn_error"] <= p["fm_error"] for p in pairs)
    over = [sum(p[k] > 20 for p in pairs) for k in ("nn_error", "fm_error")]
    assert below == 0 and over[1] == 0
    assert (f"NN is {m['nn_error'] / m['fm_error']:.2f}x FM (the paper's {pnn / pfm:.2f}x), at or below FM on no pair "
            f"and above 20 on {over[0]} of the 136, while no pair is above 20 with FM") in flat
    ours_lower = [sum(a[k] < b[k] for a, b in zip(ours["pairs"], pairs)) for k in ("fm_error", "nn_error")]
    assert (f"at the same 9000 iterations ({om['fm_error']:.2f} / {om['nn_error']:.2f}) the modifications lower FM "
            f"by {round(100 * (1 - om['fm_error'] / m['fm_error']))} % (on {ours_lower[0]} of the 136 pairs) and NN "
            f"{m['nn_error'] / om['nn_error']:.1f}x (on all 136), with completeness rising from "
            f"{m['completeness1']:.3f} to {om['completeness1']:.3f}") in flat
    assert ours_lower[1] == 136
    assert (f"FM by {round(100 * (m['fm_error'] / pfm - 1))} % and NN by {round(100 * (m['nn_error'] / pnn - 1))} "
            "%") in flat
    groups, n_one = _hippo_split_quote(row)
    assert f"The {n_one} pairs with one test hippo are the worst {groups}" in flat
    assert _heading_split_quote(row) in flat
    w = report.loss_windows(row)
    assert w[0]["end"] == 6250 and w[-1]["end"] == 9000
    assert _falling_loss_quote(row) + f" iterations, from {w[0]['mean_loss']:.2f} over steps 6000-6250" in flat
    learn = " ".join((REPO / "docs" / "learn.md").read_text().split())
    assert f"on to 9000 FM {m['fm_error']:.2f} / NN {m['nn_error']:.2f} (`{row}`)" in learn
    from results_page import last_park  # last: it skips in a clone without the parking history

    assert f"over two sessions, parked at {last_park(row)}, beside other jobs" in flat


def test_results_md_vanilla_deltaconv_6k_paragraphs_are_the_rows_results():
    """The paragraphs on the two supervised vanilla DeltaConv rows continued to 6000 iterations
    (SMAL_r, the control of the modified 6000-iteration row, and FAUST_r) quote their results
    against their 3000-iteration models', the paper's and the rows they are compared with, their
    NN gaps, their splits and their losses, from the committed files."""
    import report

    flat = " ".join((REPO / "docs" / "results.md").read_text().split())

    def load(name):
        return json.loads((runpy_mod.RESULTS / f"{name}.json").read_text())

    def pct(ours, paper):
        return round(100 * (ours / paper - 1))

    # SMAL_r
    row = "smal_sup_deltaconv_vanilla_6k"
    res, first = _continued_row(row, "smal_sup_deltaconv_vanilla", flat, n_pairs=136, loss="supervised",
                                properness="none", hours=2.7, threads=1)
    m, pairs, (pfm, pnn) = res["mean"], res["pairs"], res["meta"]["paper_fm_nn"]
    f0, ours = first["mean"], load("smal_sup_deltaconv_ours_6k")["mean"]
    assert m["fm_error"] < f0["fm_error"] and m["nn_error"] < f0["nn_error"]
    assert f"The longer run lowers both columns (from {f0['fm_error']:.2f} / {f0['nn_error']:.2f})" in flat
    below, over = sum(p["nn_error"] <= p["fm_error"] for p in pairs), sum(p["nn_error"] > 20 for p in pairs)
    assert below == 0 and over == 136
    assert (f"(NN {m['nn_error'] / m['fm_error']:.2f}x FM, the paper's {pnn / pfm:.2f}x; NN at or below FM on no "
            f"pair, above 20 on all 136); {sum(p['fm_error'] > 20 for p in pairs)} pair is above 20 with FM") in flat
    assert (f"at the same 6000 iterations ({ours['fm_error']:.2f} / {ours['nn_error']:.2f}) the modifications lower "
            f"FM by {round(100 * (1 - ours['fm_error'] / m['fm_error']))} % and NN "
            f"{m['nn_error'] / ours['nn_error']:.1f}x, with completeness rising from {m['completeness1']:.3f} to "
            f"{ours['completeness1']:.3f}") in flat
    assert f"FM by {pct(m['fm_error'], pfm)} % and NN by {pct(m['nn_error'], pnn)} %" in flat
    groups, n_one = _hippo_split_quote(row)
    assert f"The {n_one} pairs with one test hippo are the worst {groups}" in flat
    assert _heading_split_quote(row) in flat
    assert _falling_loss_quote(row) + " iterations, from " + f"{report.loss_windows(row)[0]['mean_loss']:.2f}" in flat

    # FAUST_r
    row = "faust_sup_deltaconv_vanilla_6k"
    res, first = _continued_row(row, "faust_sup_deltaconv_vanilla", flat, n_pairs=190, loss="supervised",
                                properness="none", hours=2.6, threads=1)
    m, pairs, (pfm, pnn) = res["mean"], res["pairs"], res["meta"]["paper_fm_nn"]
    f0, dg = first["mean"], load("faust_sup_dgcnn_vanilla")["mean"]
    ours = load("faust_sup_deltaconv_ours")
    assert not any(p["fm_error"] > 20 for p in pairs)
    assert (f"(FM from {f0['fm_error']:.2f} to {m['fm_error']:.2f}; no pair above 20 with FM, from "
            f"{sum(p['fm_error'] > 20 for p in first['pairs'])})") in flat
    assert (f"(from {f0['nn_error']:.2f} to {m['nn_error']:.2f}; {sum(p['nn_error'] > 20 for p in pairs)} of the "
            f"190 pairs above 20)") in flat
    assert m["nn_error"] / m["fm_error"] > f0["nn_error"] / f0["fm_error"] and pnn / pfm < m["nn_error"] / m["fm_error"]
    assert not any(p["nn_error"] <= p["fm_error"] for p in pairs)
    assert (f"(NN {m['nn_error'] / m['fm_error']:.2f}x FM, the paper's {pnn / pfm:.2f}x; NN at or below FM on no "
            "pair)") in flat
    assert f"the same protocol ({dg['fm_error']:.2f} / {dg['nn_error']:.2f}); forgiving left-right swaps" in flat
    assert (f"lowers its FM a little, to {m['fm_error_sym']:.2f}, and its NN by a third, to "
            f"{m['nn_error_sym']:.2f}") in flat and 0.6 < m["nn_error_sym"] / m["nn_error"] < 0.72
    assert f"FM by {pct(m['fm_error'], pfm)} % and NN by {pct(m['nn_error'], pnn)} %" in flat
    assert f"(completeness {m['completeness1']:.3f})" in flat
    assert ours["meta"]["step"] == 3000 and ours["mean"]["fm_error"] > 4 * m["fm_error"]
    assert f"(`faust_sup_deltaconv_ours`, {ours['mean']['fm_error']:.2f} / {ours['mean']['nn_error']:.2f}, at 3000" in flat
    pose8 = [p for p in pairs if {p["shape1"], p["shape2"]} & set(report.FAUST_POSE8_TEST)]
    rest = [p for p in pairs if p not in pose8]
    assert (f"({_mean(pose8, 'fm_error'):.2f} / {_mean(pose8, 'nn_error'):.2f} against {_mean(rest, 'fm_error'):.2f} / "
            f"{_mean(rest, 'nn_error'):.2f} for the other {len(rest)})") in flat
    w = {x["end"]: x["mean_loss"] for x in report.loss_windows(row)}
    assert (f"the 250-step windows' means {w[5000]:.2f} over steps 4750-5000, {w[5500]:.2f} at 5500 and "
            f"{w[6000]:.2f} at 6000, with a bump to {w[5750]:.2f} between") in flat
    assert max(w[e] for e in (5000, 5500, 6000)) < 7 and w[5750] == max(w[e] for e in w if e > 4750)

    learn = " ".join((REPO / "docs" / "learn.md").read_text().split())
    for r in ("smal_sup_deltaconv_vanilla_6k", "faust_sup_deltaconv_vanilla_6k"):
        mm = load(r)["mean"]
        assert f"FM {mm['fm_error']:.2f} / NN {mm['nn_error']:.2f} (`{r}`)" in learn


def test_results_md_faust_sup_deltaconv_ours_6k_paragraph_is_the_rows_results():
    """The paragraph on the supervised modified FAUST_r DeltaConv continued to 6000 iterations
    quotes its result against its own 3000-iteration model's, the vanilla 6000-iteration row's and
    the paper's, its NN share, its pose-8 split with and without swaps, and its loss windows (the
    whole loss and its fmap part), from the committed files; learn.md quotes it too."""
    import statistics

    import report

    flat = " ".join((REPO / "docs" / "results.md").read_text().split())
    row = "faust_sup_deltaconv_ours_6k"
    res, first = _continued_row(row, "faust_sup_deltaconv_ours", flat, on="two threads, then one", n_pairs=190,
                                loss="supervised", properness="feature", hours=3.9, threads=1)
    van = json.loads((runpy_mod.RESULTS / "faust_sup_deltaconv_vanilla_6k.json").read_text())
    m, pairs, (pfm, pnn), f0 = res["mean"], res["pairs"], res["meta"]["paper_fm_nn"], first["mean"]
    assert (f"(`faust_sup_deltaconv_ours_6k`, below), its fmap mends by half and stays "
            f"{m['fm_error'] / van['mean']['fm_error']:.1f}x this row's") in flat
    assert 0.45 < m["fm_error"] / f0["fm_error"] < 0.55
    assert (f"from the 3000 model's ({f0['fm_error']:.2f} / {f0['nn_error']:.2f}; "
            f"{sum(p['fm_error'] > 20 for p in pairs)} pairs above 20 with FM, from "
            f"{sum(p['fm_error'] > 20 for p in first['pairs'])}), FM faster than NN") in flat
    within = [sum(p["nn_error"] <= 1.1 * p["fm_error"] for p in q) for q in (pairs, first["pairs"])]
    assert (f"so NN is now {m['nn_error'] / m['fm_error']:.2f}x FM and within 10 % of it on only {within[0]} of "
            f"the 190 pairs ({within[1]} at 3000)") in flat
    key = [(p["shape1"], p["shape2"]) for p in pairs]
    assert key == [(p["shape1"], p["shape2"]) for p in van["pairs"]]
    nn_lower = sum(a["nn_error"] < b["nn_error"] for a, b in zip(pairs, van["pairs"]))
    fm_lower = sum(a["fm_error"] < b["fm_error"] for a, b in zip(pairs, van["pairs"]))
    vm = van["mean"]
    assert (f"at the same 6000 iterations ({vm['fm_error']:.2f} / {vm['nn_error']:.2f}) the modifications lower NN "
            f"by {round(100 * (1 - m['nn_error'] / vm['nn_error']))} % (on {nn_lower} of the 190 pairs) and raise "
            f"completeness from {vm['completeness1']:.3f} to {m['completeness1']:.3f}") in flat
    assert f"but leave FM {m['fm_error'] / vm['fm_error']:.1f}x the vanilla's (lower on only {fm_lower} pairs)" in flat
    pose8 = [p for p in pairs if {p["shape1"], p["shape2"]} & set(report.FAUST_POSE8_TEST)]
    rest = [p for p in pairs if p not in pose8]
    assert (f"the {len(pose8)} pairs with a pose-8 shape read {_mean(pose8, 'fm_error'):.2f} / "
            f"{_mean(pose8, 'nn_error'):.2f}, the other {len(rest)} {_mean(rest, 'fm_error'):.2f} / "
            f"{_mean(rest, 'nn_error'):.2f}") in flat
    assert (f"takes the pose-8 pairs to {_mean(pose8, 'fm_error_sym'):.2f} / {_mean(pose8, 'nn_error_sym'):.2f}. "
            f"Over all pairs the swap-forgiven means are {m['fm_error_sym']:.2f} / {m['nn_error_sym']:.2f} (the "
            f"vanilla row's {vm['fm_error_sym']:.2f} / {vm['nn_error_sym']:.2f})") in flat
    assert (f"FM by {round(100 * (m['fm_error'] / pfm - 1))} % and NN by "
            f"{round(100 * (m['nn_error'] / pnn - 1))} %") in flat
    w = {x["end"]: x["mean_loss"] for x in report.loss_windows(row)}
    with open(runpy_mod.RESULTS / f"{row}.metrics.csv", newline="") as fh:
        log = [(int(r["step"]), float(r["fmap_loss"])) for r in csv.DictReader(fh)]
    fmap = {e: statistics.mean(v for s, v in log if e - 250 < s <= e) for e in (3250, 4000, 5000, 6000)}
    assert (f"the 250-step windows' means {w[3250]:.2f} over steps 3000-3250, {w[4000]:.2f} at 4000, "
            f"{w[5000]:.2f} at 5000 and {w[6000]:.2f} at 6000; its fmap part {fmap[3250]:.2f}, {fmap[4000]:.2f}, "
            f"{fmap[5000]:.2f} and {fmap[6000]:.2f}") in flat
    assert w[6000] < w[4000] < w[3250] and min(w.values()) > 25
    learn = " ".join((REPO / "docs" / "learn.md").read_text().split())
    assert f"FM {m['fm_error']:.2f} / NN {m['nn_error']:.2f} (`{row}`)" in learn


def test_results_md_targets_paragraph_quotes_the_next_closest_smal_rows():
    """The targets paragraph's next closest SMAL_r rows: each one's FM and NN above the paper's
    (in %) and its NN / FM ratio, from the committed results."""
    flat = " ".join((REPO / "docs" / "results.md").read_text().split())
    for row, extra, step in (("smal_sup_deltaconv_ours_9k_decay", ", after 9000 iterations", 9000),
                             ("smal_sup_dgcnn_ours", "", 3000)):
        res = json.loads((runpy_mod.RESULTS / f"{row}.json").read_text())
        m, (pfm, pnn) = res["mean"], res["meta"]["paper_fm_nn"]
        assert res["meta"]["step"] == step
        assert (f"`{row}` (FM +{round(100 * (m['fm_error'] / pfm - 1))} %, NN +{round(100 * (m['nn_error'] / pnn - 1))} "
                f"%, NN {m['nn_error'] / m['fm_error']:.2f}x FM{extra})") in flat


def test_results_md_smal_unsup_deltaconv_vanilla_paragraph_is_the_rows_results():
    """The paragraph on the unsupervised vanilla DeltaConv row of SMAL_r quotes its result against
    the paper's and the unsupervised vanilla DGCNN's, its NN gap, its heading split, its hippo
    groups (not the worst here), its worst shapes, its completeness and its last loss windows."""
    import report

    flat = " ".join((REPO / "docs" / "results.md").read_text().split())
    row = "smal_unsup_deltaconv_vanilla"
    res = _deltaconv_row(row, flat, n_pairs=136, loss="unsupervised", properness="none", hours=0.9, threads=2)
    dg = json.loads((runpy_mod.RESULTS / "smal_unsup_dgcnn_vanilla.json").read_text())["mean"]
    m, pairs = res["mean"], res["pairs"]
    paper_fm, paper_nn = res["meta"]["paper_fm_nn"]
    below = sum(p["nn_error"] <= p["fm_error"] for p in pairs)
    assert (f"(NN {m['nn_error'] / m['fm_error']:.2f}x FM, the paper's {paper_nn / paper_fm:.2f}x; NN at or below "
            f"FM on {below} of the 136 pairs), but both columns are about {round(m['fm_error'] / paper_fm)}x and "
            f"{round(m['nn_error'] / paper_nn)}x the paper's, and {sum(p['fm_error'] > 20 for p in pairs)} pairs "
            f"are above 20 with FM") in flat
    assert dg["nn_error"] <= 1.1 * dg["fm_error"]  # "which shows no gap"
    assert f"of the same protocol ({dg['fm_error']:.2f} / {dg['nn_error']:.2f}), which shows no gap" in flat
    heading = _heading_split_quote(row)
    assert heading in flat
    alike = _heading_groups(row)[1]
    assert f"the pairs facing alike read {_mean(alike, 'fm_error') / paper_fm:.1f}x the paper's FM" in flat
    assert "Here the hippos are not the worst: " + _hippo_not_worst_quote(row) in flat
    assert sorted(report.worst_shapes(pairs)) == ["muybridge_104_04", "wolf_alph3"]
    assert f"(completeness {m['completeness1']:.3f} against {dg['completeness1']:.3f})" in flat
    windows = {w["end"]: w["mean_loss"] for w in report.loss_windows(row)}
    assert _falling_loss_quote(row) + f" iterations, from {windows[1000]:.2f} at 750-1000" in flat


def test_results_md_smal_unsup_deltaconv_ours_paragraph_is_the_rows_results():
    """The paragraph on the unsupervised modified DeltaConv row of SMAL_r quotes its result against
    the paper's and the vanilla row's, its NN share, its completeness, its heading split beside the
    modified DGCNN's, its hippo groups, its worst shapes and its last loss windows."""
    import report

    flat = " ".join((REPO / "docs" / "results.md").read_text().split())
    row = "smal_unsup_deltaconv_ours"
    res = _deltaconv_row(row, flat, n_pairs=136, loss="unsupervised", properness="feature", hours=1.1, threads=2)
    van = json.loads((runpy_mod.RESULTS / "smal_unsup_deltaconv_vanilla.json").read_text())["mean"]
    m, pairs = res["mean"], res["pairs"]
    paper_fm, paper_nn = res["meta"]["paper_fm_nn"]
    within = sum(p["nn_error"] <= 1.1 * p["fm_error"] for p in pairs)
    below = sum(p["nn_error"] <= p["fm_error"] for p in pairs)
    assert (f"({m['nn_error'] / m['fm_error']:.2f}x FM; within 10 % of it on {within} of the 136 pairs, at or "
            f"below it on {below})") in flat
    assert f"(completeness {m['completeness1']:.3f} against the vanilla row's {van['completeness1']:.3f})" in flat
    assert m["fm_error"] > van["fm_error"]  # "FM does not fall"
    assert f"({m['fm_error']:.2f} against the vanilla row's {van['fm_error']:.2f})" in flat
    assert (f"are {m['fm_error'] / paper_fm:.1f}x and {m['nn_error'] / paper_nn:.1f}x the paper's, and "
            f"{sum(p['fm_error'] > 20 for p in pairs)} pairs are above 20 with FM") in flat
    assert _heading_split_quote(row) in flat
    assert "facing alike (10.95 / 10.58), this model" in flat and "10.95 / 10.58" in _heading_split_quote(
        "smal_unsup_dgcnn_ours")
    assert f"The hippos are not the worst here either ({_hippo_not_worst_quote(row)})" in flat
    assert sorted(report.worst_shapes(pairs)) == ["stalking_wolf_cub_by_nieme", "wolf_alph3"]
    windows = {w["end"]: w["mean_loss"] for w in report.loss_windows(row)}
    last = [windows[e] for e in (2500, 2750, 3000)]
    assert max(last) - min(last) < 0.15 * windows[1000]  # "moved little"
    assert (f"the 250-step windows' means {last[0]:.2f}, {last[1]:.2f}, {last[2]:.2f}, from "
            f"{windows[1000]:.2f} at 750-1000") in flat
    learn = " ".join((REPO / "docs" / "learn.md").read_text().split())
    assert (f"unsupervised: `smal_unsup_deltaconv_vanilla`, FM {van['fm_error']:.2f} / NN {van['nn_error']:.2f}, "
            f"and `{row}`, FM {m['fm_error']:.2f} / NN {m['nn_error']:.2f})") in learn


def test_results_md_every_bold_result_is_a_named_rows_file():
    """Every bold ``**FM a / NN b**`` of the page (with the ``(median c / d`` after it, where
    quoted) is the result file of a row its paragraph names before it, unless it is the mean of a
    group of pairs ("On the N pairs ..."): no paragraph's headline number is typed by hand."""
    import re
    import statistics

    def quoted(row):
        res = json.loads((runpy_mod.RESULTS / f"{row}.json").read_text())
        med = [f"{statistics.median(p[k] for p in res['pairs']):.2f}" for k in ("fm_error", "nn_error")]
        return f"{res['mean']['fm_error']:.2f}", f"{res['mean']['nn_error']:.2f}", *med

    text = (REPO / "docs" / "results.md").read_text()
    seen = 0
    for para in re.split(r"\n\s*\n", text):
        flat = " ".join(para.split())
        for mt in re.finditer(r"\*\*FM (\d+\.\d\d) / NN (\d+\.\d\d)\*\*( \(median (\d+\.\d\d) / (\d+\.\d\d))?",
                              flat):
            if re.search(r"\b[Oo]n the \d+ pairs\b[^.]*$", flat[:mt.start()]):
                continue  # a group of a row's pairs, which the paragraph's own test reads
            names = {n for n in re.findall(r"`([a-z0-9_]+)`", flat[:mt.start()]) if n in runpy_mod.ROWS}
            width = 4 if mt.group(3) else 2
            want = tuple(x for x in mt.group(1, 2, 4, 5) if x)
            assert any(quoted(n)[:width] == want for n in names), (mt.group(0), sorted(names))
            seen += 1
    assert seen >= 25  # the regex still reads the page


def test_results_md_smal_heading_deltaconv_vanilla_paragraph_is_the_rows_results():
    """The paragraph on the heading-aligned vanilla DeltaConv row quotes its result against the
    same network trained on the shapes as stored (as given, and turned back by the oracle probe),
    the heading DGCNN rows, its NN gap, its heading split and its last loss windows, from the
    committed files."""
    import report

    res, flat = _heading_row("smal_heading_unsup_deltaconv_vanilla", extractor="deltaconv", properness="none",
                             hours=1.5, threads=1)
    assert "3000 iterations, 1.5 h on one thread beside another job" in flat
    m, pairs = res["mean"], res["pairs"]
    stored, turned = _stored_and_turned("smal_unsup_deltaconv_vanilla")
    assert (f"the same network read {stored['fm_error']:.2f} / {stored['nn_error']:.2f}, and {turned[0]:.2f} / "
            f"{turned[1]:.2f} with its test shapes turned back by the oracle") in flat
    assert m["fm_error"] < turned[0] / 1.5 and m["nn_error"] < turned[1] / 1.4  # "buys much more"
    dg = {k: json.loads((runpy_mod.RESULTS / f"smal_heading_unsup_dgcnn_{k}.json").read_text())["mean"]["fm_error"]
          for k in ("vanilla", "ours")}
    assert m["fm_error"] < min(dg.values())
    assert f"Its FM is below both heading DGCNN rows' ({dg['vanilla']:.2f} vanilla, {dg['ours']:.2f} modified)" in flat
    below = sum(p["nn_error"] <= p["fm_error"] for p in pairs)
    assert (f"NN is {round(100 * (m['nn_error'] / m['fm_error'] - 1))} % above FM and at or below it on {below} of the "
            f"136 pairs, {sum(p['nn_error'] > 20 for p in pairs)} pairs are above 20 with NN against "
            f"{sum(p['fm_error'] > 20 for p in pairs)} with FM, and completeness is {m['completeness1']:.3f}") in flat
    far, alike = _heading_groups("smal_heading_unsup_deltaconv_vanilla")
    q = [f"{_mean(g, 'fm_error'):.2f} / {_mean(g, 'nn_error'):.2f}" for g in (far, alike)]
    assert f"now read alike ({q[0]} and {q[1]}, the split table)" in flat
    assert abs(_mean(far, "fm_error") - _mean(alike, "fm_error")) < 0.05 * m["fm_error"]
    w = {x["end"]: x["mean_loss"] for x in report.loss_windows("smal_heading_unsup_deltaconv_vanilla")}
    last = [w[e] for e in (2250, 2500, 2750, 3000)]
    assert last == sorted(last, reverse=True) and last[-1] < 0.6 * last[0]  # "still falling steeply"
    assert (f"means {last[0]:.2f} over steps 2000-2250, then {last[1]:.2f}, {last[2]:.2f} and {last[3]:.2f}; `python "
            f"experiments/report.py --losses smal_heading_unsup_deltaconv_vanilla`)") in flat


def test_results_md_smal_heading_deltaconv_ours_paragraph_is_the_rows_results():
    """The paragraph on the heading-aligned modified DeltaConv row quotes its result against the
    same network trained on the shapes as stored (as given and turned back by the oracle probe),
    the protocol's vanilla DeltaConv row pair by pair, the modified DGCNN's NN, its diagnostics and
    its last loss windows, from the committed files."""
    import report

    row = "smal_heading_unsup_deltaconv_ours"
    res, flat = _heading_row(row, extractor="deltaconv", properness="feature", hours=2.3, threads=1)
    assert "3000 iterations, 2.3 h on one thread beside another job" in flat
    m, pairs = res["mean"], res["pairs"]
    stored, turned = _stored_and_turned("smal_unsup_deltaconv_ours")
    assert (f"On the shapes as stored it read {stored['fm_error']:.2f} / {stored['nn_error']:.2f}, and {turned[0]:.2f} / "
            f"{turned[1]:.2f} turned back by the oracle at test time") in flat
    van = json.loads((runpy_mod.RESULTS / "smal_heading_unsup_deltaconv_vanilla.json").read_text())
    vm = van["mean"]
    assert [(p["shape1"], p["shape2"]) for p in pairs] == [(p["shape1"], p["shape2"]) for p in van["pairs"]]
    nn_lower = sum(a["nn_error"] < b["nn_error"] for a, b in zip(pairs, van["pairs"]))
    fm_lower = sum(a["fm_error"] < b["fm_error"] for a, b in zip(pairs, van["pairs"]))
    assert (f"Against the vanilla row of the protocol ({vm['fm_error']:.2f} / {vm['nn_error']:.2f}) the modifications "
            f"lower NN by {round(100 * (1 - m['nn_error'] / vm['nn_error']))} % (on {nn_lower} of the 136 pairs) and "
            f"raise FM by {round(100 * (m['fm_error'] / vm['fm_error'] - 1))} % (lower on {fm_lower} pairs)") in flat
    heading = [json.loads((runpy_mod.RESULTS / f"smal_heading_unsup_{k}.json").read_text())["mean"]["nn_error"]
               for k in ("dgcnn_vanilla", "dgcnn_ours", "deltaconv_vanilla")]
    assert m["nn_error"] < min(heading)  # "the lowest NN of the protocol's rows"
    below = sum(p["nn_error"] <= p["fm_error"] for p in pairs)
    assert (f"NN is now {m['nn_error'] / m['fm_error']:.2f}x FM, at or below it on {below} pairs, the lowest NN of the "
            f"protocol's rows (the modified DGCNN: {heading[1]:.2f}), with {sum(p['nn_error'] > 20 for p in pairs)} "
            f"pairs above 20 with NN and {sum(p['fm_error'] > 20 for p in pairs)} with FM") in flat
    learn = " ".join((REPO / "docs" / "learn.md").read_text().split())
    assert (f"the unsupervised rows read FM {vm['fm_error']:.2f} / NN {vm['nn_error']:.2f} "
            f"(`smal_heading_unsup_deltaconv_vanilla`) and FM {m['fm_error']:.2f} / NN {m['nn_error']:.2f} (`{row}`)") in learn
    assert (f"(properness {m['properness']:.2f} against the vanilla row's {vm['properness']:.2f}) and completeness rises "
            f"only from {vm['completeness1']:.3f} to {m['completeness1']:.3f}") in flat
    w = {x["end"]: x["mean_loss"] for x in report.loss_windows(row)}
    last = [w[e] for e in (2250, 2500, 2750, 3000)]
    assert min(last[1:]) >= last[0] - 0.05  # "stopped falling after 2250"
    assert (f"means {last[0]:.2f}, {last[1]:.2f}, {last[2]:.2f} and {last[3]:.2f} over steps 2000-3000; `python "
            f"experiments/report.py --losses {row}`)") in flat



def test_results_md_smal_heading_deltaconv_vanilla_6k_paragraph_is_the_rows_results():
    """The paragraph on the heading-aligned vanilla DeltaConv continued to 6000 iterations: its
    training (the 3000 model's weights, a fresh Adam, the new hours), its result against its 3000
    model's pair by pair, its NN gap and completeness, its heading split, the heading rows' FM and
    the modified 3000 row's NN, and its loss windows, from the committed files."""
    import glob

    import report

    row, base = "smal_heading_unsup_deltaconv_vanilla_6k", "smal_heading_unsup_deltaconv_vanilla"
    res, flat = _heading_row(row, extractor="deltaconv", properness="none", hours=3.2, threads=1, steps=6000)
    first, new_hours, _ = _fall_from_base(res, base, flat, 3000)
    cfg = res["meta"]["config"]
    assert res["meta"]["warm_start_step"] == 3000 == first["meta"]["step"] and cfg["warm_start"] == f"{base}.pt"
    assert cfg["lr"] == 1e-3 and cfg["lr_decay_every"] == 0
    assert f"the 3000 new iterations took {new_hours:.1f} h on one thread beside other jobs, and the table's 3.2 h" in flat
    m, pairs, f0 = res["mean"], res["pairs"], first["mean"]
    below = sum(p["nn_error"] <= p["fm_error"] for p in pairs)
    above = [sum(p[k] > 20 for p in pairs) for k in ("nn_error", "fm_error")]
    assert above[1] == 0 and below == 1
    assert (f"NN is {round(100 * (m['nn_error'] / m['fm_error'] - 1))} % above FM and at or below it on 1 pair, "
            f"{above[0]} pairs are above 20 with NN and none with FM, and completeness falls from "
            f"{f0['completeness1']:.3f} to {m['completeness1']:.3f}") in flat
    far, alike = _heading_groups(row)
    assert (f"those facing alike still read alike ({_mean(far, 'fm_error'):.2f} / {_mean(far, 'nn_error'):.2f} and "
            f"{_mean(alike, 'fm_error'):.2f} / {_mean(alike, 'nn_error'):.2f})") in flat
    assert abs(_mean(far, "fm_error") - _mean(alike, "fm_error")) < 0.1 * m["fm_error"]
    heading = {Path(f).stem: json.loads(Path(f).read_text())["mean"]
               for f in glob.glob(str(runpy_mod.RESULTS / "smal_heading_unsup_*.json"))}
    assert min(heading, key=lambda r: heading[r]["fm_error"]) == row  # "the lowest of the heading rows"
    ours = json.loads((runpy_mod.RESULTS / "smal_heading_unsup_deltaconv_ours.json").read_text())
    assert ours["meta"]["step"] == 3000 and ours["mean"]["nn_error"] < m["nn_error"]
    ours_lower = sum(a["nn_error"] < b["nn_error"] for a, b in zip(ours["pairs"], pairs))
    assert (f"its NN stays above the modified 3000-iteration row's {ours['mean']['nn_error']:.2f} (which is lower on "
            f"{ours_lower} of the 136 pairs)") in flat
    if (runpy_mod.RESULTS / "smal_heading_unsup_deltaconv_ours_6k.json").exists():
        assert "`smal_heading_unsup_deltaconv_ours_6k`, not run yet" not in flat
        assert "budget is the next paragraph's (`smal_heading_unsup_deltaconv_ours_6k`)" in flat
    w = report.loss_windows(row)
    assert w[0]["end"] == 3250 and w[-1]["end"] == 6000 and [x["mean_loss"] for x in w[-3:]] == sorted(
        (x["mean_loss"] for x in w[-3:]), reverse=True)  # "still falling at 6000"
    assert (f"(the 250-step windows' means {w[0]['mean_loss']:.2f} over steps 3000-3250, where the fresh Adam "
            f"restarted it, then down to {w[-2]['mean_loss']:.2f} and {w[-1]['mean_loss']:.2f} in the last two "
            "windows") in flat
    assert max(x["mean_loss"] for x in w) == w[0]["mean_loss"]
    learn = " ".join((REPO / "docs" / "learn.md").read_text().split())
    assert (f"and continued to 6000 iterations FM {m['fm_error']:.2f} / NN {m['nn_error']:.2f} "
            f"(`{row}`)") in learn


def _result_in_history(commit, row):
    """``experiments/results/ROW.json`` as committed at ``commit`` (the page quotes some results
    that a later run overwrote); skips where the clone lacks that history."""
    from git_history import git_show

    return json.loads(git_show(f"{commit}:experiments/results/{row}.json"))


def test_results_md_overwritten_results_are_the_git_history():
    """The earlier results the page quotes from the git history (a run's result at a parked step,
    overwritten when it went on) are the files at the commits it names."""
    flat = " ".join((REPO / "docs" / "results.md").read_text().split())

    def mean(commit, row, step, n_pairs):
        res = _result_in_history(commit, row)
        assert res["meta"]["step"] == step and len(res["pairs"]) == n_pairs
        return res["mean"]

    m = mean("e9ff2a1", "faust_unsup_dfn_wks_feature", 700, 60)
    now = json.loads((runpy_mod.RESULTS / "faust_unsup_dfn_wks_feature.json").read_text())
    assert now["meta"]["step"] == 3000 and len(now["pairs"]) == 190
    assert (f"completeness fell from {m['completeness1']:.2f} at 700 iterations, on the first 60 pairs, to "
            f"{now['mean']['completeness1']:.2f} at 3000 on all 190; the 700-iteration result file is "
            f"`experiments/results/faust_unsup_dfn_wks_feature.json` at commit e9ff2a1)") in flat
    m = mean("d9c00a0", "smal_unsup_dfn_wks_feature", 2500, 136)
    assert (f"At 2500 the WKS row read {m['fm_error']:.2f} / {m['nn_error']:.2f} "
            f"(`experiments/results/smal_unsup_dfn_wks_feature.json` at commit d9c00a0)") in flat
    f, v = mean("aa3092e", "faust_sup_dfn_feature", 2000, 190), mean("aa3092e", "faust_sup_dfn_vanilla", 2500, 190)
    assert (f"the properness row went from {f['fm_error']:.2f} / {f['nn_error']:.2f} (2000 iterations) to 4.08 / "
            f"8.86 and the vanilla row from {v['fm_error']:.2f} / {v['nn_error']:.2f} (2500) to 14.52 / 20.93 (the "
            f"result files at the stop") in flat
    assert f"({f['nn_error']:.2f} -> 8.86 against {f['fm_error']:.2f} -> 4.08)" in flat
    for row, (fm, nn) in (("faust_sup_dfn_feature", (4.08, 8.86)), ("faust_sup_dfn_vanilla", (14.52, 20.93))):
        final = json.loads((runpy_mod.RESULTS / f"{row}.json").read_text())
        assert final["meta"]["step"] == 3000 and (round(final["mean"]["fm_error"], 2), round(
            final["mean"]["nn_error"], 2)) == (fm, nn)
    # the 1700-iteration vanilla WKS model, "in the git history before commit 125d7a8"
    old = _result_in_history("125d7a8^", "faust_unsup_dfn_wks_vanilla")
    assert old["meta"]["step"] == 1700 and len(old["pairs"]) == 60
    assert (f"read {old['mean']['fm_error']:.2f} / {old['mean']['nn_error']:.2f} on the first 60 pairs (its result "
            f"file is in the git history before commit 125d7a8") in flat


def _heading_row(row, *, extractor, properness, hours, threads, steps=3000):
    """A row of the heading-aligned SMAL_r protocol: its committed result, checked against the
    training its paragraph states (``steps`` iterations, unsupervised, turned onto ``cow2`` with no
    yaw augmentation, the properness and smoothing of its kind, the hours and threads), and its
    paragraph's bold line (the means and medians; the protocol has no paper numbers)."""
    flat = " ".join((REPO / "docs" / "results.md").read_text().split())
    res, bold = _trained_row(row, steps=steps, n_pairs=136, extractor=extractor, loss="unsupervised",
                             properness=properness, hours=hours, threads=threads)
    cfg = res["meta"]["config"]
    assert res["meta"]["paper_fm_nn"] == [None, None] and cfg["align_to"] == "cow2" and cfg["rotate"] == "none"
    assert bold in flat
    return res, flat


def _stored_and_turned(row):
    """A SMAL_r row trained on the shapes as stored: its means, and the FM / NN of all its test
    pairs turned back by the oracle heading probe (``ROW_aligned.json``)."""
    stored = json.loads((runpy_mod.RESULTS / f"{row}.json").read_text())["mean"]
    rows = json.loads((runpy_mod.RESULTS / f"{row}_aligned.json").read_text())["rows"]
    (turned,) = [(r["fm_error"], r["nn_error"]) for r in rows if r["case"].startswith("turned") and r["pairs"] == "all"]
    return stored, turned


def _share(pairs, test):
    """A share of pairs as the distribution table prints it."""
    return f"{100 * sum(map(test, pairs)) / len(pairs):.0f} %"


def test_results_md_smal_heading_dgcnn_paragraphs_are_the_rows_results():
    """The paragraphs on the heading-aligned DGCNN rows quote their results against the rows
    trained on the shapes as stored (split by heading), the oracle probe's turned-back means, the
    paper's numbers and each other, from the committed files."""
    import statistics

    ours, flat = _heading_row("smal_heading_unsup_dgcnn_ours", extractor="dgcnn", properness="feature", hours=1.2,
                              threads=2)
    van, _ = _heading_row("smal_heading_unsup_dgcnn_vanilla", extractor="dgcnn", properness="none", hours=0.8,
                          threads=2)
    assert "1.2 h alone with two threads over two sessions" in flat and "0.8 h alone with two threads" in flat
    m, v = ours["mean"], van["mean"]
    assert f"NN within {round(100 * (m['nn_error'] / m['fm_error'] - 1))} % of FM" in flat
    stored = json.loads((runpy_mod.RESULTS / "smal_unsup_dgcnn_ours.json").read_text())["mean"]
    assert f"the row trained on the shapes as stored ({stored['fm_error']:.2f} / {stored['nn_error']:.2f})" in flat
    (far0, alike0), (far, alike) = _heading_groups("smal_unsup_dgcnn_ours"), _heading_groups(
        "smal_heading_unsup_dgcnn_ours")
    q = {k: f"{_mean(g, 'fm_error'):.2f} / {_mean(g, 'nn_error'):.2f}" for k, g in
         (("far0", far0), ("alike0", alike0), ("far", far), ("alike", alike))}
    assert (f"the pairs facing apart in the stored data fall from {q['far0']} to {q['far']}, and the pairs facing "
            f"alike stay where they were ({q['alike0']} before, {q['alike']} now)") in flat
    pairs = ours["pairs"]
    assert (f"{_share(pairs, lambda p: p['fm_error'] > 20)} of the pairs are above 20 with FM, and "
            f"{_share(pairs, lambda p: p['nn_error'] > 20)} with NN") in flat
    per_shape = {}
    for p in pairs:
        for n in (p["shape1"], p["shape2"]):
            per_shape.setdefault(n, []).append(p["fm_error"])
    worst = max(per_shape, key=lambda n: statistics.mean(per_shape[n]))
    assert (f"the worst test shape, `{worst}`, has a mean FM of {statistics.mean(per_shape[worst]):.1f} over its "
            f"pairs") in flat
    turned = {row: _stored_and_turned(row)[1] for row in ("smal_unsup_dgcnn_ours", "smal_unsup_dgcnn_vanilla")}
    t = turned["smal_unsup_dgcnn_ours"]
    assert (f"({m['fm_error']:.2f} / {m['nn_error']:.2f} against {t[0]:.2f} / {t[1]:.2f}, above;") in flat
    assert m["fm_error"] > t[0] and m["nn_error"] > t[1]  # "slightly above", "bought no accuracy"
    paper = json.loads((runpy_mod.RESULTS / "smal_unsup_dgcnn_ours.json").read_text())["meta"]["paper_fm_nn"]
    assert round(m["fm_error"] / paper[0], 1) == round(m["nn_error"] / paper[1], 1)
    assert f"It stays {m['fm_error'] / paper[0]:.1f}x the paper's {paper[0]} / {paper[1]}" in flat
    below = {r: _share(res["pairs"], lambda p: p["nn_error"] <= p["fm_error"]) for r, res in (("v", van), ("o", ours))}
    assert (f"Its NN is {round(100 * (v['nn_error'] / v['fm_error'] - 1))} % above its FM and at or below it on "
            f"{below['v']} of the pairs, against {below['o']} for the modified row") in flat
    paper_van = json.loads((runpy_mod.RESULTS / "smal_unsup_dgcnn_vanilla.json").read_text())["meta"]["paper_fm_nn"]
    assert (f"the modifications lower FM by {round(100 * (1 - m['fm_error'] / v['fm_error']))} % and NN by "
            f"{round(100 * (1 - m['nn_error'] / v['nn_error']))} % and close the NN gap (NN "
            f"{round(100 * (m['nn_error'] / m['fm_error'] - 1))} % above FM): the direction of the paper's claim "
            f"({paper_van[0]} / {paper_van[1]} -> {paper[0]} / {paper[1]}), with a vanilla gap far smaller than its "
            f"{round(100 * (paper_van[1] / paper_van[0] - 1))} %") in flat
    tv = turned["smal_unsup_dgcnn_vanilla"]
    assert f"turned back by the oracle at test time, read {tv[0]:.2f} / {tv[1]:.2f} (above)" in flat
    # "Training on one heading helps the vanilla model more than the modified one"
    assert tv[0] - v["fm_error"] > t[0] - m["fm_error"] and tv[1] - v["nn_error"] > t[1] - m["nn_error"]


def test_results_md_smal_unsup_heading_probe_table_is_the_probe_files():
    """The heading probe table of the unsupervised SMAL_r DGCNN and DeltaConv rows is the probe's
    files (each of the row's final model), and its paragraph quotes them."""
    flat = " ".join((REPO / "docs" / "results.md").read_text().split())
    probe = {}
    for row in ("smal_unsup_dgcnn_vanilla", "smal_unsup_dgcnn_ours", "smal_unsup_deltaconv_vanilla",
                "smal_unsup_deltaconv_ours"):
        d = json.loads((runpy_mod.RESULTS / f"{row}_aligned.json").read_text())
        res = json.loads((runpy_mod.RESULTS / f"{row}.json").read_text())
        assert d["step"] == res["meta"]["step"] == 3000 and d["reference"] == "cow2"
        cells = {(r["case"].split(" ")[0], r["pairs"]): (r["fm_error"], r["nn_error"]) for r in d["rows"]}
        assert cells["as", "all"] == pytest.approx((res["mean"]["fm_error"], res["mean"]["nn_error"]), abs=0.01)
        c = {k: f"{v[0]:.2f} / {v[1]:.2f}" for k, v in cells.items()}
        assert (f"| `{row}` | {c['as', 'facing apart']} and {c['as', 'facing alike']} | {c['turned', 'facing apart']} "
                f"and {c['turned', 'facing alike']} | {c['turned', 'all']} |") in flat
        probe[row] = cells
    van, ours = probe["smal_unsup_deltaconv_vanilla"]["turned", "all"], probe["smal_unsup_deltaconv_ours"]["turned", "all"]
    paper = json.loads((runpy_mod.RESULTS / "smal_unsup_deltaconv_ours.json").read_text())["meta"]["paper_fm_nn"]
    paper_van = json.loads((runpy_mod.RESULTS / "smal_unsup_deltaconv_vanilla.json").read_text())["meta"]["paper_fm_nn"]
    assert round(van[0]) == round(ours[0]) == 16
    assert f"({van[0]:.2f} vanilla, {ours[0]:.2f} modified)" in flat
    assert (f"it falls from {van[1]:.2f} ({van[1] / van[0]:.2f}x FM; the paper's vanilla row has "
            f"{paper_van[1] / paper_van[0]:.2f}x) to {ours[1]:.2f}, below FM ({ours[1] / ours[0]:.2f}x)") in flat
    assert f"lowers from {paper_van[0]} to {paper[0]} and ours leaves" in flat
    alike = probe["smal_unsup_deltaconv_ours"]["as", "facing alike"][0], probe["smal_unsup_deltaconv_ours"][
        "turned", "facing alike"][0]
    dg = probe["smal_unsup_dgcnn_ours"]
    assert (f"({alike[0]:.2f} -> {alike[1]:.2f} with FM), which the modified DGCNN matched as given "
            f"({dg['as', 'facing alike'][0]:.2f}, {dg['turned', 'facing alike'][0]:.2f} turned back)") in flat
    assert (f"still {ours[0] / dg['turned', 'all'][0]:.1f}x the modified DGCNN ({ours[0]:.2f} against "
            f"{dg['turned', 'all'][0]:.2f} with FM) and {ours[0] / paper[0]:.1f}x the paper's {paper[0]}") in flat

def test_results_md_sup_deltaconv_ours_paragraph_is_the_rows_results():
    """The paragraph on the supervised modified DeltaConv row quotes its result against the
    paper's and the vanilla row's, its NN share, its symmetry-aware errors and its last loss
    windows, from the committed files."""

    import report

    flat = " ".join((REPO / "docs" / "results.md").read_text().split())
    row = "faust_sup_deltaconv_ours"
    res = _deltaconv_row(row, flat, n_pairs=190, loss="supervised", properness="feature", hours=2.0, threads=2)
    van = json.loads((runpy_mod.RESULTS / "faust_sup_deltaconv_vanilla.json").read_text())
    m, v, pairs = res["mean"], van["mean"], res["pairs"]
    within = sum(p["nn_error"] <= 1.1 * p["fm_error"] for p in pairs)
    assert (f"NN drops from {v['nn_error']:.2f} to {m['nn_error']:.2f} and completeness rises from "
            f"{v['completeness1']:.3f} to {m['completeness1']:.3f}, the paper's direction, but FM rises from "
            f"{v['fm_error']:.2f} to {m['fm_error']:.2f}, and NN is within 10 % of FM on only {within} of the 190") in flat
    assert (f"takes it to {m['fm_error_sym']:.2f} / {m['nn_error_sym']:.2f}, where the vanilla row reads "
            f"{v['fm_error_sym']:.2f} / {v['nn_error_sym']:.2f}") in flat
    assert m["fm_error_sym"] < m["fm_error"] / 2 and round(v["nn_error_sym"] / m["nn_error_sym"]) == 3  # "to a third"
    last = [w["mean_loss"] for w in report.loss_windows(row) if w["end"] > 2000]
    assert len(last) == 4 and max(last) - min(last) < 0.06 * min(last)  # "barely moved"
    assert "the 250-step windows' means " + ", ".join(f"{x:.2f}" for x in last) + ";" in flat


def test_smal_sup_deltaconv_ours_12k_decay_continues_the_9k_row_at_the_lr_its_comment_says():
    """The 12000-iteration row: from the parked 9000-iteration model (step 9000), lr 1.25e-4 over
    steps 9000-11999, and the 9000 row's last two 250-step loss means as its comment quotes them."""
    import inspect

    import report

    cfg = runpy_mod.config_for("smal_sup_deltaconv_ours_12k_decay")
    base = runpy_mod.config_for("smal_sup_deltaconv_ours_9k_decay")
    assert cfg.iterations == 12000 and cfg.warm_start == str(runpy_mod.PARKED / "smal_sup_deltaconv_ours_9k_decay.pt")
    assert {cfg.lr_at(s) for s in range(9000, 12000)} == {1.25e-4}
    for key in ("dataset", "split", "loss", "properness", "smooth", "input", "extractor", "seed"):
        assert getattr(cfg, key) == getattr(base, key), key
    src = inspect.getsource(runpy_mod)
    assert "at 9000 it read 5.51 / 5.53" in src and "(250-step means 4.70 and 4.58 over the last 500 steps)" in src
    res = json.loads((runpy_mod.RESULTS / "smal_sup_deltaconv_ours_9k_decay.json").read_text())
    assert f"{res['mean']['fm_error']:.2f} / {res['mean']['nn_error']:.2f}" == "5.51 / 5.53"
    if (runpy_mod.RESULTS / "smal_sup_deltaconv_ours_9k_decay.metrics.csv").is_file():
        last = report.loss_windows("smal_sup_deltaconv_ours_9k_decay")[-2:]
        assert [w["end"] for w in last] == [8750, 9000]
        assert [f"{w['mean_loss']:.2f}" for w in last] == ["4.70", "4.58"]


def test_faust_pw1_9k_decay_continues_the_6k_decay_row_on_its_schedule():
    """The 9000-iteration FAUST_r row: from the parked 6000-iteration decay model, the same
    config otherwise, lr 1.25e-4 over 6000-7999 and 6.25e-5 over 8000-8999, and the 6000 row's
    numbers as its comment quotes them."""
    import inspect

    cfg = runpy_mod.config_for("faust_unsup_dfn_wks_feature_pw1_9k_decay")
    base = runpy_mod.config_for("faust_unsup_dfn_wks_feature_pw1_6k_decay")
    assert cfg.iterations == 9000
    assert cfg.warm_start == str(runpy_mod.PARKED / "faust_unsup_dfn_wks_feature_pw1_6k_decay.pt")
    assert {cfg.lr_at(s) for s in range(6000, 8000)} == {1.25e-4} and {cfg.lr_at(s) for s in range(8000, 9000)} == {6.25e-5}
    for key in ("dataset", "split", "loss", "properness", "smooth", "input", "extractor", "seed", "proper_weight",
                "lr", "lr_decay", "lr_decay_every", "normalize_features"):
        assert getattr(cfg, key) == getattr(base, key), key
    assert runpy_mod.ROWS["faust_unsup_dfn_wks_feature_pw1_9k_decay"][3] == runpy_mod.ROWS["faust_unsup_dfn_wks_feature_pw1"][3]
    src = inspect.getsource(runpy_mod)
    assert "6000 it read 3.13 / 2.61, NN 0.014 above the paper's 2.6" in src and "by 0.10." in src
    res = json.loads((runpy_mod.RESULTS / "faust_unsup_dfn_wks_feature_pw1_6k_decay.json").read_text())
    old = json.loads((runpy_mod.RESULTS / "faust_unsup_dfn_wks_feature_pw1.json").read_text())
    assert f"{res['mean']['fm_error']:.2f} / {res['mean']['nn_error']:.2f}" == "3.13 / 2.61"
    assert round(res["mean"]["nn_error"] - 2.6, 3) == 0.014
    assert f"{old['mean']['nn_error'] - res['mean']['nn_error']:.2f}" == "0.10"


def test_results_md_completeness_column_note_is_the_files():
    """The columns note: completeness is shape 1's, the last test shape of FAUST_r and SMAL_r is
    never shape 1 of an unordered pair, and the mean over both shapes differs by at most 0.019."""
    import glob

    flat = " ".join((REPO / "docs" / "results.md").read_text().split())
    assert "the last one (`tr_reg_099`, `wolf_alph3`) not at all" in flat
    for row, last in (("faust_unsup_dgcnn_ours", "tr_reg_099"), ("smal_unsup_dgcnn_ours", "wolf_alph3")):
        pairs = json.loads((runpy_mod.RESULTS / f"{row}.json").read_text())["pairs"]
        names = {p[k] for p in pairs for k in ("shape1", "shape2")}
        assert last in names and last not in {p["shape1"] for p in pairs} and max(names) == last
    worst = 0.0
    for f in glob.glob(str(runpy_mod.RESULTS / "*.json")):
        pairs = json.loads(Path(f).read_text()).get("pairs") or []
        if pairs and "completeness2" in pairs[0]:
            one = sum(p["completeness1"] for p in pairs) / len(pairs)
            both = sum(p["completeness1"] + p["completeness2"] for p in pairs) / (2 * len(pairs))
            worst = max(worst, abs(one - both))
    assert 0.01 < worst < 0.0195  # "at most 0.019"
    assert "differs from it by at most 0.019 over the committed result files" in flat


def test_results_md_smal_heading_deltaconv_ours_6k_paragraph_is_the_rows_results():
    """The paragraph on the heading-aligned modified DeltaConv continued to 6000 iterations: its
    training, its result against its 3000 model's pair by pair (FM falls, NN does not), against the
    vanilla row at the same budget, its NN share, properness and completeness, its heading split
    and its loss windows, from the committed files."""
    import report

    row, base = "smal_heading_unsup_deltaconv_ours_6k", "smal_heading_unsup_deltaconv_ours"
    res, flat = _heading_row(row, extractor="deltaconv", properness="feature", hours=4.7, threads=1, steps=6000)
    first = json.loads((runpy_mod.RESULTS / f"{base}.json").read_text())
    van = json.loads((runpy_mod.RESULTS / "smal_heading_unsup_deltaconv_vanilla_6k.json").read_text())
    cfg = res["meta"]["config"]
    assert res["meta"]["warm_start_step"] == 3000 == first["meta"]["step"] and cfg["warm_start"] == f"{base}.pt"
    assert cfg["lr"] == 1e-3 and cfg["lr_decay_every"] == 0 and van["meta"]["step"] == 6000
    new_hours = (res["meta"]["train_seconds"] - first["meta"]["train_seconds"]) / 3600
    assert f"the 3000 new iterations took {new_hours:.1f} h on one thread over two sessions, parked at " in flat
    m, pairs, f0, vm = res["mean"], res["pairs"], first["mean"], van["mean"]
    for other in (first, van):
        assert [(p["shape1"], p["shape2"]) for p in pairs] == [(p["shape1"], p["shape2"]) for p in other["pairs"]]
    lower = [sum(a[k] < b[k] for a, b in zip(pairs, first["pairs"])) for k in ("fm_error", "nn_error")]
    assert m["fm_error"] < f0["fm_error"] and m["nn_error"] > f0["nn_error"] and lower[1] < 68
    assert (f"Against its 3000-iteration model ({f0['fm_error']:.2f} / {f0['nn_error']:.2f}) FM falls (lower on "
            f"{lower[0]} pairs) and NN does not (lower on {lower[1]})") in flat
    vlow = [sum(a[k] < b[k] for a, b in zip(pairs, van["pairs"])) for k in ("fm_error", "nn_error")]
    assert (f"at the same 6000 iterations ({vm['fm_error']:.2f} / {vm['nn_error']:.2f}) the modifications lower NN "
            f"by {round(100 * (1 - m['nn_error'] / vm['nn_error']))} % (on {vlow[1]} of the 136 pairs) and raise FM "
            f"by {round(100 * (m['fm_error'] / vm['fm_error'] - 1))} % (lower on {vlow[0]})") in flat
    below = sum(p["nn_error"] <= p["fm_error"] for p in pairs)
    over = [sum(p[k] > 20 for p in pairs) for k in ("fm_error", "nn_error")]
    assert over[0] == over[1]
    assert (f"NN is {m['nn_error'] / m['fm_error']:.2f}x FM and at or below it on {below} pairs, and {over[0]} pairs "
            "are above 20 with each map") in flat
    assert (f"(properness {m['properness']:.2f} against the vanilla row's {vm['properness']:.2f}), and completeness "
            f"falls from {f0['completeness1']:.3f} to {m['completeness1']:.3f}, just above the vanilla row's "
            f"{vm['completeness1']:.3f}") in flat
    assert vm["completeness1"] < m["completeness1"] < f0["completeness1"]
    far, alike = _heading_groups(row)
    assert (f"read alike ({_mean(far, 'fm_error'):.2f} / {_mean(far, 'nn_error'):.2f} and "
            f"{_mean(alike, 'fm_error'):.2f} / {_mean(alike, 'nn_error'):.2f})") in flat
    w = report.loss_windows(row)
    assert w[0]["end"] == 3250 and w[-1]["end"] == 6000
    rest = [x["mean_loss"] for x in w if x["end"] > 3750]
    assert (f"(the 250-step windows' means {w[0]['mean_loss']:.2f} over steps 3000-3250, where the fresh Adam "
            f"restarted it, then between {min(rest):.2f} and {max(rest):.2f}, and {w[-1]['mean_loss']:.2f} in the last "
            "window") in flat
    assert min(rest) < w[-1]["mean_loss"]  # "did not fall after 3750"
    learn = " ".join((REPO / "docs" / "learn.md").read_text().split())
    assert f"FM {m['fm_error']:.2f} / NN {m['nn_error']:.2f} (`{row}`)" in learn
    from results_page import last_park  # last: it skips in a clone without the parking history

    assert f"over two sessions, parked at {last_park(row)}, beside other jobs" in flat


def test_results_md_smal_sup_deltaconv_ours_12k_decay_paragraph_is_the_rows_results():
    """The paragraph on the 9000-iteration modified SMAL_r DeltaConv continued to 12000 at lr
    1.25e-4: its training, its result against the 9000 model's (means up, median FM down), the
    five `hippos` pairs that carry the FM rise, its NN share, groups, heading split and loss
    windows, and that the 9000 model stays the one shipped, from the files."""
    import statistics

    import report

    flat = " ".join((REPO / "docs" / "results.md").read_text().split())
    row, base = "smal_sup_deltaconv_ours_12k_decay", "smal_sup_deltaconv_ours_9k_decay"
    res = _deltaconv_row(row, flat, steps=12000, n_pairs=136, loss="supervised", properness="feature", hours=7.7,
                         threads=1)
    first = json.loads((runpy_mod.RESULTS / f"{base}.json").read_text())
    cfg, m, f0 = res["meta"]["config"], res["mean"], first["mean"]
    assert res["meta"]["warm_start_step"] == 9000 == first["meta"]["step"] and cfg["warm_start"] == f"{base}.pt"
    assert cfg["lr"] * cfg["lr_decay"] ** (9000 // cfg["lr_decay_every"]) == 1.25e-4
    new_hours = (res["meta"]["train_seconds"] - first["meta"]["train_seconds"]) / 3600
    assert f"the 3000 new iterations took {new_hours:.1f} h on one thread over three sessions" in flat
    pairs, old = res["pairs"], first["pairs"]
    assert [(p["shape1"], p["shape2"]) for p in pairs] == [(p["shape1"], p["shape2"]) for p in old]
    lower = [sum(p[k] < q[k] for p, q in zip(pairs, old)) for k in ("fm_error", "nn_error")]
    assert (f"Against its 9000-iteration model ({f0['fm_error']:.2f} / {f0['nn_error']:.2f}) both means rise "
            f"(FM lower on only {lower[0]} pairs, NN on {lower[1]})") in flat
    assert m["fm_error"] > f0["fm_error"] and m["nn_error"] > f0["nn_error"] and max(lower) < 68
    med = [statistics.median(p["fm_error"] for p in ps) for ps in (old, pairs)]
    assert f"the median FM falls ({med[0]:.2f} -> {med[1]:.2f})" in flat and med[1] < med[0]
    by_rise = sorted(zip(pairs, old), key=lambda pq: pq[0]["fm_error"] - pq[1]["fm_error"])
    top, rest = by_rise[-5:], by_rise[:-5]
    assert all("hippos" in (p["shape1"], p["shape2"]) for p, _ in top)

    def span(xs):
        return f"{min(xs):.2f}-{max(xs):.2f}"

    assert f"whose FM doubles ({span([q['fm_error'] for _, q in top])} -> {span([p['fm_error'] for p, _ in top])})" in flat
    assert all(p["fm_error"] > 1.7 * q["fm_error"] for p, q in top)
    moved = _mean([p for p, _ in rest], "fm_error") - _mean([q for _, q in rest], "fm_error")
    assert f"without them the mean FM moves by +{moved:.2f}" in flat and moved > 0
    kept = [(p, q) for p, q in top if abs(p["nn_error"] - q["nn_error"]) < 0.5]
    assert len(kept) == 4 and f"On four of the five NN stays where it was ({span([p['nn_error'] for p, _ in kept])})" in flat
    rise = _mean([p for p, _ in rest], "nn_error") - _mean([q for _, q in rest], "nn_error")
    assert f"NN rises more evenly (+{rise:.2f} on the other 131 pairs)" in flat
    within = [sum(p["nn_error"] <= 1.1 * p["fm_error"] for p in ps) for ps in (pairs, old)]
    assert (f"NN is {m['nn_error'] / m['fm_error']:.2f}x FM, within 10 % of it on {within[0]} of the 136 pairs "
            f"(the 9000 model: {within[1]})") in flat
    groups, n_one = _hippo_split_quote(row)
    assert f"the {n_one} pairs with one test hippo are the worst {groups}" in flat
    assert _heading_split_quote(row) in flat
    w = report.loss_windows(row)
    mid = [x["mean_loss"] for x in w if 10000 < x["end"] <= 11500]
    assert (f"(the 250-step windows' means {w[0]['mean_loss']:.2f} over steps 9000-9250, between {min(mid):.2f} and "
            f"{max(mid):.2f} over steps 10000-11500, {w[-2]['mean_loss']:.2f} at {w[-2]['end']} and "
            f"{w[-1]['mean_loss']:.2f} in the last window, against 4.70 and 4.58 at the end of the 9000 row)") in flat
    assert w[0]["end"] == 9250 and w[-1]["end"] == 12000 and max(mid) < 4.58
    assert "made it worse (`smal_sup_deltaconv_ours_12k_decay`, two paragraphs below)" in flat
    from geofmap_learn import pretrained

    assert pretrained.metadata("smal_sup_deltaconv_ours_9k_decay")["iterations"] == 9000
    assert not any("12k" in n for n in pretrained.available())
    assert "The 9000-iteration model stays the one shipped." in flat
    learn = " ".join((REPO / "docs" / "learn.md").read_text().split())
    assert cfg["lr_decay"] ** 3 == 0.125
    assert (f"but on to 12000 at an eighth FM {m['fm_error']:.2f} / NN {m['nn_error']:.2f} (`{row}`, worse)") in learn
    from results_page import parked_steps  # last: it skips in a clone without the parking history

    assert parked_steps(row)[-3:] == [10400, 10700, 12000]
    assert "over three sessions, parked at 10400 and 10700, beside other jobs" in flat
