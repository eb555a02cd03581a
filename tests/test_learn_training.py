"""geofmap_learn training: config validation, seeded runs, exact resume, checkpoints,
augmentation, losses, every extractor/properness/smoothing combination, and an overfitting
run on real FAUST_r shapes (skipped without the data).

Runs are tiny (162-vertex shapes, width 16, n_eig 32, k 10) and single-threaded
(``threads=1``): the suite shares two cores with long jobs, where one torch thread is
several times faster than two.
"""

import pytest

torch = pytest.importorskip("torch")

import csv  # noqa: E402
import dataclasses  # noqa: E402
import math  # noqa: E402
import os  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from geofmap.datasets import folder, load_dataset  # noqa: E402
from geofmap.shapes import demo_pair  # noqa: E402
from geofmap_learn import functional as Fm  # noqa: E402
from geofmap_learn.config import TrainConfig, load_config  # noqa: E402
from geofmap_learn.evaluate import evaluate_model  # noqa: E402
from geofmap_learn.models import Smoothed  # noqa: E402
from geofmap_learn.training import (  # noqa: E402
    CHECKPOINT_FORMAT,
    ShapeStore,
    augment,
    build_model,
    load_checkpoint,
    load_model,
    pair_losses,
    random_rotation,
    save_checkpoint,
    train,
)
from tests.conftest import data_path  # noqa: E402

N_VERTS = 162  # demo_pair(subdivisions=2)


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(autouse=True)
def _restore_torch_threads():
    """``cfg.threads`` sets torch's global thread count; put it back after each test."""
    n = torch.get_num_threads()
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="module")
def tiny_ds(tiny_dataset_root):
    root = tiny_dataset_root
    ds = folder(root / "shapes", root / "corres")
    # the folder loader: every shape in "test" (and "all"); ground truth as written
    assert ds.split("all") == ("a", "b", "c") and set(ds.splits) == {"test"}
    v1, v2 = ds.ground_truth("a", "b")
    _, _, p2p_21 = demo_pair(subdivisions=2, bend=0.2)
    assert np.array_equal(p2p_21[v2], v1)
    return root


def tiny_cfg(root: Path, out_dir, **changes) -> TrainConfig:
    """A tiny folder-dataset config (operators cached beside the dataset)."""
    kw = dict(dataset="folder", root=str(root / "shapes"), corres_dir=str(root / "corres"), split="all",
              width=16, n_blocks=1, n_eig=32, k=10, out_channels=16, iterations=4, checkpoint_every=2,
              log_every=1, threads=1, cache_dir=str(root / "cache"), out_dir=str(out_dir))
    kw.update(changes)
    return TrainConfig(**kw)


@pytest.fixture(scope="module")
def stores(tiny_ds):
    """One ShapeStore per extractor (DiffusionNet and DeltaConv need gradients), built once."""
    ds = folder(tiny_ds / "shapes", tiny_ds / "corres")
    out = {}
    for ext in ("diffusionnet", "dgcnn", "deltaconv"):
        cfg = tiny_cfg(tiny_ds, "unused", extractor=ext)
        out[ext] = ShapeStore(ds, ds.split("all"), cfg, cache_dir=tiny_ds / "cache")
    return out


def run(cfg, **kw):
    """``train`` with the per-step losses collected."""
    losses = []
    res = train(cfg, progress=False, callback=lambda step, l: losses.append((step, l)), **kw)
    return res, losses


def weights(res) -> dict:
    return {k: v.detach().clone() for k, v in res["model"].state_dict().items()}


def same_weights(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def read_metrics(out_dir) -> list:
    with (Path(out_dir) / "metrics.csv").open(newline="") as fh:
        return list(csv.DictReader(fh))


def without_seconds(rows) -> list:
    return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]


def tmp_leftovers(directory) -> list:
    return [p.name for p in Path(directory).iterdir() if p.name.endswith(".tmp")]


# --------------------------------------------------------------------------- TrainConfig


def test_config_defaults_are_valid_and_resolve_proper_weight():
    cfg = TrainConfig()
    assert cfg.loss == "unsupervised" and cfg.proper_weight is None and cfg.effective_proper_weight == 0.0
    assert TrainConfig(loss="supervised").effective_proper_weight == 1.0
    assert TrainConfig(loss="unsupervised", proper_weight=0.3).effective_proper_weight == 0.3
    assert TrainConfig(loss="supervised", proper_weight=0.0).effective_proper_weight == 0.0


def test_config_unknown_keys_raise_naming_them():
    with pytest.raises(ValueError, match=r"unknown config key\(s\).*'bogus'.*'widht'"):
        TrainConfig.from_dict({"widht": 16, "bogus": 1, "k": 10})
    with pytest.raises(TypeError, match="mapping"):
        TrainConfig.from_dict([("k", 10)])


@pytest.mark.parametrize("key, value, exc, pattern", [
    # one of a fixed set
    ("dataset", "faust", ValueError, r"`dataset` must be one of"),
    ("extractor", "pointnet", ValueError, r"`extractor` must be one of"),
    ("input", "rgb", ValueError, r"`input` must be one of"),
    ("properness", "full", ValueError, r"`properness` must be one of"),
    ("loss", "triplet", ValueError, r"`loss` must be one of"),
    ("rotate", "x", ValueError, r"`rotate` must be one of"),
    ("laplacian", "uniform", ValueError, r"`laplacian` must be one of"),
    # wrong types
    ("smooth", "yes", TypeError, r"`smooth` must be true or false"),
    ("smooth", 1, TypeError, r"`smooth` must be true or false"),
    ("iterations", 2.5, TypeError, r"`iterations` must be an integer"),
    ("width", True, TypeError, r"`width` must be an integer"),
    ("seed", "0", TypeError, r"`seed` must be an integer"),
    ("lr", "0.01", TypeError, r"`lr` must be a number"),
    ("noise", False, TypeError, r"`noise` must be a number"),
    ("proper_weight", "1", TypeError, r"`proper_weight` must be a number"),
    ("root", 3, TypeError, r"`root` must be a string"),
    ("out_dir", Path("runs"), TypeError, r"`out_dir` must be a string"),
    # out of range
    ("iterations", 0, ValueError, r"`iterations` must be >= 1"),
    ("k", 0, ValueError, r"`k` must be >= 1"),
    ("n_eig", 0, ValueError, r"`n_eig` must be >= 1"),
    ("width", 0, ValueError, r"`width` must be >= 1"),
    ("n_blocks", 0, ValueError, r"`n_blocks` must be >= 1"),
    ("out_channels", -3, ValueError, r"`out_channels` must be >= 1"),
    ("checkpoint_every", 0, ValueError, r"`checkpoint_every` must be >= 1"),
    ("log_every", 0, ValueError, r"`log_every` must be >= 1"),
    ("max_shapes", -1, ValueError, r"`max_shapes` must be >= 0"),
    ("exclude_shapes", ["a"], TypeError, r"`exclude_shapes` must be a string"),
    ("exclude_shapes", "a,,b", ValueError, r"`exclude_shapes` must be comma-separated shape names, got an empty"),
    ("exclude_shapes", "a, ", ValueError, r"`exclude_shapes` must be comma-separated shape names, got an empty"),
    ("exclude_shapes", "a,b, a", ValueError, r"`exclude_shapes` names a shape twice"),
    ("supervised_shapes", 1, TypeError, r"`supervised_shapes` must be a string"),
    ("supervised_shapes", ",a", ValueError, r"`supervised_shapes` must be comma-separated shape names, got an empty"),
    ("supervised_shapes", "a,a", ValueError, r"`supervised_shapes` names a shape twice"),
    ("threads", -1, ValueError, r"`threads` must be >= 0"),
    ("seed", -1, ValueError, r"`seed` must be in \[0, 2\*\*63\)"),
    ("seed", 2**64, ValueError, r"`seed` must be in \[0, 2\*\*63\)"),
    ("lr", 0.0, ValueError, r"`lr` must be finite and > 0"),
    ("lr", float("nan"), ValueError, r"`lr` must be finite and > 0"),
    ("temperature", -0.07, ValueError, r"`temperature` must be finite and > 0"),
    ("lap_weight", -1.0, ValueError, r"`lap_weight` must be finite and >= 0"),
    ("resolvent_weight", -1e-3, ValueError, r"`resolvent_weight` must be finite and >= 0"),
    ("noise", float("nan"), ValueError, r"`noise` must be finite and >= 0"),
    ("proper_weight", -0.5, ValueError, r"`proper_weight` must be finite and >= 0"),
    ("scale_min", 0.0, ValueError, r"0 < scale_min <= scale_max"),
    ("scale_min", 1.5, ValueError, r"0 < scale_min <= scale_max"),  # > scale_max (1.1)
    ("scale_max", 0.5, ValueError, r"0 < scale_min <= scale_max"),  # < scale_min (0.9)
    ("k", 200, ValueError, r"`k` \(200\) must be <= `n_eig` \(128\)"),
    ("val_shapes", -2, ValueError, r"`val_shapes` must be >= 0"),
    ("val_shapes", 1, ValueError, r"`val_shapes` must be 0 or >= 2"),
    ("val_pairs", -1, ValueError, r"`val_pairs` must be >= 0"),
    ("val_every", -1, ValueError, r"`val_every` must be >= 0"),
    ("val_every", 10, ValueError, r"`val_every` \(10\) needs `val_shapes`"),
    ("patience", -1, ValueError, r"`patience` must be >= 0"),
    ("patience", 3, ValueError, r"`patience` \(3\) needs `val_every`"),
    ("val_shapes", 2.0, TypeError, r"`val_shapes` must be an integer"),
    ("lr_decay_every", -1, ValueError, r"`lr_decay_every` must be >= 0"),
    ("lr_decay_every", 1.5, TypeError, r"`lr_decay_every` must be an integer"),
    ("lr_decay", 0.0, ValueError, r"`lr_decay` must be in \(0, 1\]"),
    ("lr_decay", 1.5, ValueError, r"`lr_decay` must be in \(0, 1\]"),
    ("lr_decay", float("nan"), ValueError, r"`lr_decay` must be in \(0, 1\]"),
    ("grad_clip", -1.0, ValueError, r"`grad_clip` must be finite and >= 0"),
    ("grad_clip", float("inf"), ValueError, r"`grad_clip` must be finite and >= 0"),
    ("grad_clip", "1", TypeError, r"`grad_clip` must be a number"),
])
def test_config_invalid_values_raise_naming_the_key(key, value, exc, pattern):
    with pytest.raises(exc, match=pattern):
        TrainConfig(**{key: value})
    with pytest.raises(exc, match=pattern):  # the same through from_dict / replace
        TrainConfig().replace(**{key: value})


def test_config_refuses_fewer_features_than_k_without_a_regulariser():
    """4 features for a 10 x 10 fmap and no regulariser: a rank-deficient system that trained on
    with a loss of 4.7e10 before; with a regulariser the system is well posed and allowed."""
    with pytest.raises(ValueError, match=r"`out_channels` \(4\) < `k` \(10\) with no regulariser"):
        TrainConfig(out_channels=4, k=10, lap_weight=0.0, resolvent_weight=0.0)
    assert TrainConfig(out_channels=4, k=10).resolvent_weight > 0  # the default regularises


def test_n_eig_above_a_shapes_vertex_count_names_n_eig(tiny_ds, tmp_path):
    with pytest.raises(ValueError, match=r"config `n_eig` \(200\) must be below the number of vertices of every "
                                         r"shape; one has 162"):
        train(tiny_cfg(tiny_ds, tmp_path, n_eig=200), progress=False)


def test_config_from_dict_accepts_ints_for_floats():
    cfg = TrainConfig.from_dict({"lr": 1, "noise": 0, "proper_weight": 2, "scale_min": 1, "scale_max": 1})
    assert isinstance(cfg.lr, float) and cfg.lr == 1.0 and isinstance(cfg.proper_weight, float)


def test_config_replace_validates_and_leaves_the_original():
    cfg = TrainConfig(n_eig=32, k=10)
    new = cfg.replace(k=20, lr=0.01)
    assert (new.k, new.lr, cfg.k, cfg.lr) == (20, 0.01, 10, 1e-3)
    with pytest.raises(ValueError, match=r"`k` \(40\) must be <= `n_eig` \(32\)"):
        cfg.replace(k=40)
    with pytest.raises(ValueError, match="unknown config key.*'kk'"):
        cfg.replace(kk=3)
    with pytest.raises(TypeError, match="`width` must be an integer"):
        cfg.replace(width="16")


NON_DEFAULT = dict(dataset="folder", root="/data/my shapes", split="all", corres_dir="C:\\data\\corres",
                   extractor="dgcnn", input="wks", smooth=True, properness="feature", loss="supervised",
                   proper_weight=0.25, lap_weight=1e-5, iterations=7, lr=3e-4, seed=11, k=20, n_eig=64,
                   width=32, n_blocks=3, out_channels=24, temperature=0.5, rotate="y", noise=0.0,
                   scale_min=0.8, scale_max=1.25, laplacian="robust", cache_dir="cache", out_dir="runs/x",
                   checkpoint_every=3, log_every=2, max_shapes=5, threads=1)


@pytest.mark.parametrize("values", [{}, NON_DEFAULT], ids=["defaults", "every-option-changed"])
def test_config_toml_round_trip(tmp_path, values):
    cfg = TrainConfig(**values)
    path = tmp_path / "run.toml"
    path.write_text(cfg.to_toml())
    back = load_config(path)
    assert back == cfg and back.to_dict() == cfg.to_dict()
    assert [type(v) for v in back.to_dict().values()] == [type(v) for v in cfg.to_dict().values()]


@pytest.mark.parametrize("suffix", [".yaml", ".yml"])
def test_config_yaml_round_trip(tmp_path, suffix):
    yaml = pytest.importorskip("yaml")
    cfg = TrainConfig(**NON_DEFAULT)
    path = tmp_path / f"run{suffix}"
    path.write_text(yaml.safe_dump(cfg.to_dict()))
    assert load_config(path) == cfg
    # and hand-written YAML, with ints where floats are expected
    path.write_text("extractor: dgcnn\nsmooth: true\nlr: 0.01\nnoise: 0\nproper_weight: null\n")
    got = load_config(path)
    assert (got.extractor, got.smooth, got.lr, got.noise, got.proper_weight) == ("dgcnn", True, 0.01, 0.0, None)


def test_config_empty_files_give_defaults(tmp_path):
    (tmp_path / "a.toml").write_text("")
    (tmp_path / "a.yaml").write_text("")
    assert load_config(tmp_path / "a.toml") == TrainConfig() == load_config(tmp_path / "a.yaml")


def test_config_file_errors_are_clear(tmp_path):
    bad_toml = tmp_path / "bad.toml"
    bad_toml.write_text("k = 10\nwidth = \n")
    with pytest.raises(ValueError, match=r"invalid TOML in .*bad\.toml"):
        load_config(bad_toml)
    bad_yaml = tmp_path / "bad.yaml"
    bad_yaml.write_text("k: [10\n")
    with pytest.raises(ValueError, match=r"invalid YAML in .*bad\.yaml"):
        load_config(bad_yaml)
    lst = tmp_path / "list.yaml"
    lst.write_text("- k\n- 10\n")
    with pytest.raises(TypeError, match=r"list\.yaml: a config must be a mapping"):
        load_config(lst)
    js = tmp_path / "run.json"
    js.write_text("{}")
    with pytest.raises(ValueError, match=r"must end in \.toml, \.yaml or \.yml, got run\.json"):
        load_config(js)
    with pytest.raises(FileNotFoundError, match="config file not found"):
        load_config(tmp_path / "missing.toml")
    # invalid values inside a valid file: the file and the key are named
    unknown = tmp_path / "unknown.toml"
    unknown.write_text('extractor = "dgcnn"\nn_blocs = 2\n')
    with pytest.raises(ValueError, match=r"unknown\.toml: unknown config key\(s\): \['n_blocs'\]"):
        load_config(unknown)
    wrong = tmp_path / "wrong.toml"
    wrong.write_text("iterations = 2.5\n")
    with pytest.raises(TypeError, match=r"wrong\.toml: config `iterations` must be an integer"):
        load_config(wrong)


def test_config_toml_round_trip_with_quote_in_a_path(tmp_path):
    cfg = TrainConfig(root='/data/the "r" shapes', out_dir="runs/a\tb")
    path = tmp_path / "run.toml"
    path.write_text(cfg.to_toml())
    assert load_config(path) == cfg


def test_config_with_numpy_scalars_round_trips(tmp_path):
    cfg = TrainConfig(k=np.int64(10), n_eig=32, lr=np.float32(0.01))
    path = tmp_path / "run.toml"
    path.write_text(cfg.to_toml())
    back = load_config(path)
    assert back.k == 10 and back.lr == pytest.approx(0.01)


def test_checkpoint_of_config_with_numpy_scalars_loads(tmp_path):
    cfg = TrainConfig(k=np.int64(10), n_eig=32, width=16, n_blocks=1, out_channels=16)
    save_checkpoint(tmp_path / "ck.pt", build_model(cfg), None, cfg, 1, None)
    assert load_checkpoint(tmp_path / "ck.pt")["config"]["k"] == 10


def test_config_rejects_infinite_values():
    for key in ("lr", "temperature", "noise", "scale_max", "resolvent_weight", "lap_weight", "proper_weight"):
        with pytest.raises(ValueError, match=f"`{key}`"):
            TrainConfig(**{key: float("inf")})


# --------------------------------------------------------------------------- seeded runs and resume


def test_seeded_training_is_reproducible(tiny_ds, tmp_path):
    # dropout (n_blocks=2), smoothing and feature properness all draw or depend on random state
    cfg = tiny_cfg(tiny_ds, tmp_path / "a", n_blocks=2, smooth=True, properness="feature", iterations=4)
    a, la = run(cfg)
    b, lb = run(cfg.replace(out_dir=str(tmp_path / "b")))
    c, lc = run(cfg.replace(out_dir=str(tmp_path / "c"), seed=1))
    assert same_weights(weights(a), weights(b))
    assert la == lb
    assert without_seconds(read_metrics(tmp_path / "a")) == without_seconds(read_metrics(tmp_path / "b"))
    assert not same_weights(weights(a), weights(c))
    assert [l for _, l in la] != [l for _, l in lc]


def test_training_with_commute_weight_adds_the_term_to_the_logged_fmap_loss(tiny_ds, tmp_path):
    """The same seeded run with and without the Laplacian-commutativity term: the first
    step's fmap loss (same weights, same pair) is larger by a positive amount with it."""
    cfg = tiny_cfg(tiny_ds, tmp_path / "a", properness="feature", iterations=2)
    _, la = run(cfg)
    _, lb = run(cfg.replace(out_dir=str(tmp_path / "b"), commute_weight=1.0))
    _, lc = run(cfg.replace(out_dir=str(tmp_path / "c"), commute_weight=3.0))
    fa, fb, fc = (la[0][1]["fmap_loss"], lb[0][1]["fmap_loss"], lc[0][1]["fmap_loss"])
    assert fb > fa
    assert fc - fa == pytest.approx(3.0 * (fb - fa), rel=1e-4)  # the term enters linearly in its weight
    assert all(math.isfinite(l["loss"]) for _, l in lb + lc)


def test_dgcnn_single_thread_training_is_reproducible(tiny_ds, tmp_path):
    cfg = tiny_cfg(tiny_ds, tmp_path / "a", extractor="dgcnn", iterations=3, threads=1)
    a, la = run(cfg)
    b, lb = run(cfg.replace(out_dir=str(tmp_path / "b")))
    assert same_weights(weights(a), weights(b)) and la == lb


def test_supervised_training_is_reproducible(tiny_ds, tmp_path):
    cfg = tiny_cfg(tiny_ds, tmp_path / "a", loss="supervised", iterations=6)
    a, la = run(cfg)
    b, lb = run(cfg.replace(out_dir=str(tmp_path / "b")))
    assert la == lb
    assert same_weights(weights(a), weights(b))


def test_dgcnn_gradients_are_reproducible_with_two_threads(stores):
    torch.set_num_threads(2)
    store = stores["dgcnn"]
    o1, o2 = store.ops["a"], store.ops["b"]
    torch.manual_seed(0)
    model = build_model(store.cfg).eval()  # eval: no dropout draws, no BatchNorm updates
    grads = []
    for _ in range(4):
        model.zero_grad(set_to_none=True)
        out = model(o1.vertices, o2.vertices, o1, o2)
        pair_losses(out, store.cfg)["loss"].backward()
        grads.append(torch.cat([p.grad.flatten() for p in model.parameters() if p.grad is not None]))
    assert all(torch.equal(grads[0], g) for g in grads[1:])


@pytest.fixture(scope="module")
def reference_run(tiny_ds, tmp_path_factory):
    """An uninterrupted 8-step run (dropout on: n_blocks=2) to compare resumed runs with."""
    cfg = tiny_cfg(tiny_ds, tmp_path_factory.mktemp("reference"), n_blocks=2, iterations=8, checkpoint_every=100)
    res, losses = run(cfg)
    return cfg, weights(res), losses, read_metrics(cfg.out_dir)


def check_resumed_metrics(out_dir, reference_metrics, n_steps):
    rows = read_metrics(out_dir)
    steps = [int(r["step"]) for r in rows]
    assert steps == list(range(1, n_steps + 1))  # one row per logged step, no duplicates, no gaps
    assert list(rows[0]) == ["step", "loss", "fmap_loss", "proper_loss", "seconds", "lr", "grad_norm"]
    assert without_seconds(rows) == without_seconds(reference_metrics)
    seconds = [float(r["seconds"]) for r in rows]
    assert seconds == sorted(seconds)  # cumulative across the resume


def test_resume_gives_the_uninterrupted_weights(reference_run, tmp_path):
    ref_cfg, ref_weights, ref_losses, ref_metrics = reference_run
    cfg = ref_cfg.replace(out_dir=str(tmp_path), iterations=4, checkpoint_every=2)
    first, _ = run(cfg)
    assert first["step"] == 4 and load_checkpoint(tmp_path / "checkpoint.pt")["step"] == 4
    # resuming may change iterations / checkpoint_every / log_every / threads
    res, losses = run(cfg.replace(iterations=8, checkpoint_every=3), resume=True)
    assert res["step"] == 8 and [s for s, _ in losses] == [5, 6, 7, 8]
    assert losses == ref_losses[4:]
    assert same_weights(weights(res), ref_weights)
    assert same_weights(load_model(tmp_path / "checkpoint.pt")[0].state_dict(), ref_weights)
    check_resumed_metrics(tmp_path, ref_metrics, 8)


def test_a_moved_run_resumes(reference_run, tmp_path):
    """A run folder copied elsewhere, with the dataset reached by another path to a folder
    of the same name, resumes to the uninterrupted weights (paths are locations, not
    options); a dataset folder of another name is a conflict."""
    import shutil

    ref_cfg, ref_weights, _, ref_metrics = reference_run
    first = ref_cfg.replace(out_dir=str(tmp_path / "here"), iterations=4, checkpoint_every=2)
    run(first)
    shutil.copytree(tmp_path / "here", tmp_path / "there")
    shutil.rmtree(tmp_path / "here")
    data = Path(ref_cfg.root).parent
    (tmp_path / "mirror").mkdir()
    (tmp_path / "mirror" / data.name).symlink_to(data, target_is_directory=True)
    moved = first.replace(out_dir=str(tmp_path / "there"), iterations=8,
                          root=str(tmp_path / "mirror" / data.name / Path(ref_cfg.root).name),
                          corres_dir=str(tmp_path / "mirror" / data.name / Path(ref_cfg.corres_dir).name))
    res, _ = run(moved, resume=True)
    assert same_weights(weights(res), ref_weights)
    check_resumed_metrics(tmp_path / "there", ref_metrics, 8)
    (tmp_path / "mirror" / "other").symlink_to(Path(ref_cfg.root), target_is_directory=True)
    with pytest.raises(ValueError, match="root"):
        train(moved.replace(root=str(tmp_path / "mirror" / "other"), iterations=9), resume=True, progress=False)


def test_resume_after_a_crash_between_checkpoints(reference_run, tmp_path):
    ref_cfg, ref_weights, _, ref_metrics = reference_run
    cfg = ref_cfg.replace(out_dir=str(tmp_path), checkpoint_every=3)

    def crash(step, losses):
        if step == 5:
            raise RuntimeError("simulated crash at step 5")

    with pytest.raises(RuntimeError, match="simulated crash"):
        train(cfg, progress=False, callback=crash)
    assert load_checkpoint(tmp_path / "checkpoint.pt")["step"] == 3
    assert [int(r["step"]) for r in read_metrics(tmp_path)] == [1, 2, 3]
    res, _ = run(cfg, resume=True)
    assert same_weights(weights(res), ref_weights)
    check_resumed_metrics(tmp_path, ref_metrics, 8)


def test_resume_after_a_failed_checkpoint_save(reference_run, tmp_path, monkeypatch):
    """metrics.csv is written before the checkpoint: rows past the last good checkpoint are
    dropped on resume, not duplicated."""
    ref_cfg, ref_weights, _, ref_metrics = reference_run
    cfg = ref_cfg.replace(out_dir=str(tmp_path), checkpoint_every=3)
    real_save, calls = torch.save, []

    def failing_save(obj, f, *args, **kw):
        calls.append(1)
        if len(calls) == 2:
            raise OSError("disk full")
        return real_save(obj, f, *args, **kw)

    monkeypatch.setattr(torch, "save", failing_save)
    with pytest.raises(OSError, match="disk full"):
        train(cfg, progress=False)
    monkeypatch.undo()
    assert load_checkpoint(tmp_path / "checkpoint.pt")["step"] == 3
    assert [int(r["step"]) for r in read_metrics(tmp_path)] == list(range(1, 7))
    assert tmp_leftovers(tmp_path) == []
    res, _ = run(cfg, resume=True)
    assert same_weights(weights(res), ref_weights)
    check_resumed_metrics(tmp_path, ref_metrics, 8)


@pytest.mark.parametrize("changes, named", [
    ({"width": 32}, "width (16 vs 32)"),
    ({"n_blocks": 1}, "n_blocks (2 vs 1)"),
    ({"smooth": True}, "smooth (False vs True)"),
    ({"extractor": "dgcnn"}, "extractor ('diffusionnet' vs 'dgcnn')"),
    ({"lr": 0.01}, "lr (0.001 vs 0.01)"),
    ({"lr_decay_every": 100}, "lr_decay_every (0 vs 100)"),
    ({"grad_clip": 1.0}, "grad_clip (0.0 vs 1.0)"),
])
def test_resume_with_another_config_raises_naming_the_option(reference_run, tmp_path, changes, named):
    ref_cfg = reference_run[0]
    ckpt = Path(ref_cfg.out_dir) / "checkpoint.pt"
    before = ckpt.read_bytes()
    with pytest.raises(ValueError, match="--resume: the config differs") as err:
        train(ref_cfg.replace(**changes), resume=True, progress=False)
    assert named in str(err.value)
    assert ckpt.read_bytes() == before


def test_resume_past_iterations_raises_and_leaves_the_run(reference_run, tmp_path):
    ref_cfg = reference_run[0]
    cfg = ref_cfg.replace(out_dir=str(tmp_path), iterations=4, checkpoint_every=2)
    run(cfg)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()}
    with pytest.raises(ValueError, match=r"--resume: the checkpoint is at step 4, past `iterations` \(2"):
        run(cfg.replace(iterations=2), resume=True)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()} == before  # config.toml too
    res, losses = run(cfg, resume=True)  # resuming a finished run at its length: nothing to do
    assert res["step"] == 4 and losses == []


def test_resume_from_weights_only_raises(tiny_ds, tmp_path):
    cfg = tiny_cfg(tiny_ds, tmp_path, iterations=4, snapshot_every=2)
    run(cfg)
    snap = tmp_path / "snapshots" / "step_000002.pt"
    (tmp_path / "checkpoint.pt").write_bytes(snap.read_bytes())  # a rollback by hand
    with pytest.raises(ValueError, match=r"--resume: .*checkpoint\.pt holds weights only.*warm_start"):
        run(cfg.replace(iterations=6), resume=True)


def test_resume_without_a_checkpoint_raises(tiny_ds, tmp_path):
    with pytest.raises(FileNotFoundError, match=r"--resume: no checkpoint at .*checkpoint\.pt"):
        train(tiny_cfg(tiny_ds, tmp_path / "empty"), resume=True, progress=False)
    assert not (tmp_path / "empty").exists()


def _sampled_names(store, monkeypatch) -> list:
    """The shape names ``store.network_input`` is called with, as training samples them."""
    seen = []
    orig = store.network_input

    def spy(name, vertices=None):
        seen.append(name)
        return orig(name, vertices)

    monkeypatch.setattr(store, "network_input", spy)
    return seen


def test_exclude_shapes_leaves_them_out_of_training(tiny_ds, stores, tmp_path, monkeypatch):
    assert TrainConfig().excluded_shapes == () and TrainConfig(exclude_shapes=" b , c").excluded_shapes == ("b", "c")
    store = stores["diffusionnet"]
    assert store.names == ("a", "b", "c")
    seen = _sampled_names(store, monkeypatch)
    train(tiny_cfg(tiny_ds, tmp_path / "all", iterations=8), progress=False, store=store)
    assert set(seen) == {"a", "b", "c"}  # the control: every shape is drawn in 8 steps
    seen.clear()
    res = train(tiny_cfg(tiny_ds, tmp_path / "ex", iterations=8, exclude_shapes="b"), progress=False, store=store)
    assert set(seen) == {"a", "c"} and len(seen) == 16
    assert load_checkpoint(res["checkpoint"])["config"]["exclude_shapes"] == "b"
    # the store train() builds holds only the kept shapes (no operators for the others)
    built = []
    real = training_mod.ShapeStore

    def spy_store(dataset, names, cfg, **kw):
        built.append(tuple(names))
        return real(dataset, names, cfg, **kw)

    monkeypatch.setattr(training_mod, "ShapeStore", spy_store)
    train(tiny_cfg(tiny_ds, tmp_path / "built", iterations=2, exclude_shapes="a"), progress=False)
    assert built == [("b", "c")]
    # exclusion comes before max_shapes
    train(tiny_cfg(tiny_ds, tmp_path / "max", iterations=2, exclude_shapes="a", max_shapes=2), progress=False)
    assert built[-1] == ("b", "c")


def test_exclude_shapes_errors(tiny_ds, stores, tmp_path):
    with pytest.raises(ValueError, match=r"config `exclude_shapes` names shapes not in the 'all' split of .*: \['z'\]"):
        train(tiny_cfg(tiny_ds, tmp_path / "z", exclude_shapes="a,z"), progress=False)
    with pytest.raises(ValueError, match=r"config `exclude_shapes` names shapes not in the given store: \['z'\]"):
        train(tiny_cfg(tiny_ds, tmp_path / "zs", exclude_shapes="z"), progress=False, store=stores["diffusionnet"])
    with pytest.raises(ValueError, match=r"training needs at least 2 shapes, the split 'all' has 1 once "
                                         r"`exclude_shapes` are left out"):
        train(tiny_cfg(tiny_ds, tmp_path / "one", exclude_shapes="a,b"), progress=False, store=stores["diffusionnet"])
    for sub in ("z", "zs", "one"):
        assert not (tmp_path / sub / "checkpoint.pt").exists()


def test_supervised_shapes_supervise_the_pairs_with_them(tiny_ds, stores, tmp_path, monkeypatch):
    store = stores["diffusionnet"]
    seen = _sampled_names(store, monkeypatch)
    calls = []
    real = training_mod.pair_losses

    def spy(out, cfg, gt=None, evals=None):
        calls.append((cfg.loss, cfg.effective_proper_weight, gt))
        return real(out, cfg, gt, evals)

    monkeypatch.setattr(training_mod, "pair_losses", spy)
    cfg = tiny_cfg(tiny_ds, tmp_path / "s", iterations=12, loss="unsupervised", properness="feature",
                   proper_weight=0.5, supervised_shapes="a")
    train(cfg, progress=False, store=store)
    pairs = list(zip(seen[::2], seen[1::2]))
    assert len(pairs) == len(calls) == 12
    kinds = {("a" in pair): (loss, w, gt is not None) for pair, (loss, w, gt) in zip(pairs, calls)}
    assert kinds == {True: ("supervised", 0.5, True), False: ("unsupervised", 0.5, False)}  # both kinds drawn
    for (n1, n2), (loss, _, gt) in zip(pairs, calls):  # eq. 7 on the pair's own ground truth, both ways
        if loss == "supervised":
            assert torch.equal(gt[0], store.gt_fmap(n1, n2, cfg.k)) and torch.equal(gt[1], store.gt_fmap(n2, n1, cfg.k))
    # the control: without supervised_shapes every pair is unsupervised
    calls.clear()
    seen.clear()
    train(tiny_cfg(tiny_ds, tmp_path / "u", iterations=4, loss="unsupervised"), progress=False, store=store)
    assert {c[0] for c in calls} == {"unsupervised"}


def test_supervised_shapes_errors(tiny_ds, stores, tmp_path):
    with pytest.raises(ValueError, match=r"`supervised_shapes` is for unsupervised runs"):
        TrainConfig(loss="supervised", supervised_shapes="a")
    with pytest.raises(ValueError, match=r"`supervised_shapes` names shapes that `exclude_shapes` leaves out: \['a'\]"):
        TrainConfig(supervised_shapes="a,b", exclude_shapes="a")
    with pytest.raises(ValueError, match=r"`supervised_shapes` names shapes that are not training shapes: \['z'\]"):
        train(tiny_cfg(tiny_ds, tmp_path / "z", supervised_shapes="a,z"), progress=False, store=stores["diffusionnet"])
    assert not (tmp_path / "z" / "checkpoint.pt").exists()


def test_training_input_errors(tiny_ds, tmp_path):
    with pytest.raises(ValueError, match="`root`"):
        train(tiny_cfg(tiny_ds, tmp_path).replace(root=""), progress=False)
    with pytest.raises(ValueError, match=r"config `max_shapes` is 1: training needs at least 2 shapes"):
        train(tiny_cfg(tiny_ds, tmp_path, max_shapes=1), progress=False)
    # the folder loader has no "train" split unless asked for one
    with pytest.raises(ValueError, match=r"`split` must be one of \['all', 'test'\]"):
        train(tiny_cfg(tiny_ds, tmp_path, split="train"), progress=False)


# --------------------------------------------------------------------------- checkpoints


@pytest.fixture
def saved(tiny_ds, tmp_path):
    """A checkpoint written by ``save_checkpoint`` (no training needed)."""
    cfg = tiny_cfg(tiny_ds, tmp_path)
    torch.manual_seed(0)
    model = build_model(cfg)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    gen = torch.Generator().manual_seed(3)
    path = save_checkpoint(tmp_path / "checkpoint.pt", model, opt, cfg, 7, gen, metrics={"loss": 1.5})
    return cfg, model, path


def test_checkpoint_contents_load_with_weights_only(saved):
    cfg, model, path = saved
    raw = torch.load(path, weights_only=True)
    assert raw["format"] == CHECKPOINT_FORMAT
    state = load_checkpoint(path)
    assert state["step"] == 7 and state["config"] == cfg.to_dict() and state["metrics"] == {"loss": 1.5}
    assert {"optimizer", "generator", "torch_rng"} <= set(state)
    assert same_weights(state["model"], model.state_dict())
    loaded, loaded_cfg = load_model(path)
    assert loaded_cfg == cfg and not loaded.training
    assert same_weights(loaded.state_dict(), model.state_dict())


def test_failed_serialisation_keeps_the_previous_checkpoint(saved, monkeypatch):
    cfg, model, path = saved
    before = path.read_bytes()

    def boom(*args, **kw):
        raise RuntimeError("simulated crash in torch.save")

    monkeypatch.setattr(torch, "save", boom)
    with pytest.raises(RuntimeError, match="simulated crash"):
        save_checkpoint(path, model, None, cfg, 8, None)
    monkeypatch.undo()
    assert path.read_bytes() == before and load_checkpoint(path)["step"] == 7
    assert tmp_leftovers(path.parent) == []


def test_failed_write_keeps_the_previous_checkpoint(saved, monkeypatch):
    """A failure after the temporary file is written (here at fsync) leaves no temp file."""
    cfg, model, path = saved
    before = path.read_bytes()
    seen = []

    def failing_fsync(fd):
        seen.append(sorted(p.name for p in path.parent.iterdir()))
        raise OSError("simulated I/O error")

    monkeypatch.setattr(os, "fsync", failing_fsync)
    with pytest.raises(OSError, match="simulated I/O error"):
        save_checkpoint(path, model, None, cfg, 8, None)
    monkeypatch.undo()
    assert any(n.endswith(".tmp") for n in seen[0])  # the write did go to a temp file beside it
    assert path.read_bytes() == before and load_checkpoint(path)["step"] == 7
    assert tmp_leftovers(path.parent) == []


class _Payload:
    """Unpickling this runs ``os.mkdir(marker)``: weights_only must refuse it."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return os.mkdir, (self.marker,)


def test_checkpoint_with_a_pickled_object_is_refused(tmp_path):
    marker = tmp_path / "pwned"
    path = tmp_path / "evil.pt"
    torch.save({"format": CHECKPOINT_FORMAT, "config": {}, "step": 0, "model": {}, "x": _Payload(marker)}, path)
    with pytest.raises(ValueError, match=r"cannot read checkpoint .*evil\.pt: corrupted or not a torch file"):
        load_checkpoint(path)
    with pytest.raises(ValueError, match="cannot read checkpoint"):
        load_model(path)
    assert not marker.exists()


@pytest.mark.parametrize("damage", ["truncated", "garbage", "empty"])
def test_corrupted_checkpoint_raises_valueerror(saved, damage):
    _, _, path = saved
    data = path.read_bytes()
    path.write_bytes({"truncated": data[: len(data) // 2], "garbage": b"not a checkpoint\n" * 50,
                      "empty": b""}[damage])
    with pytest.raises(ValueError, match=r"cannot read checkpoint .*checkpoint\.pt: corrupted or not a torch file"):
        load_checkpoint(path)


def test_torch_files_that_are_not_checkpoints(saved, tmp_path):
    _, model, _ = saved
    plain = tmp_path / "weights.pt"
    torch.save(model.state_dict(), plain)
    with pytest.raises(ValueError, match="not a geofmap_learn checkpoint"):
        load_checkpoint(plain)
    partial = tmp_path / "partial.pt"
    torch.save({"format": CHECKPOINT_FORMAT, "config": {}, "step": 1}, partial)
    with pytest.raises(ValueError, match="lacks 'model'"):
        load_checkpoint(partial)
    with pytest.raises(FileNotFoundError, match="checkpoint not found"):
        load_checkpoint(tmp_path / "missing.pt")


def test_load_model_with_another_architecture_raises_naming_the_options(saved):
    cfg, _, path = saved
    with pytest.raises(ValueError, match="architecture differs from the config in") as err:
        load_model(path, cfg=cfg.replace(width=32, n_blocks=2, smooth=True))
    msg = str(err.value)
    assert "width (16 vs 32)" in msg and "n_blocks (1 vs 2)" in msg and "smooth (False vs True)" in msg
    assert "lr" not in msg
    with pytest.raises(ValueError, match=r"extractor \('diffusionnet' vs 'dgcnn'\)"):
        load_model(path, cfg=cfg.replace(extractor="dgcnn"))
    # options that are not architecture (optimiser, data, augmentation) may differ
    model, saved_cfg = load_model(path, cfg=cfg.replace(lr=0.5, iterations=1, rotate="none", properness="feature"))
    assert saved_cfg == cfg


def test_old_checkpoints_with_batchnorm_running_stats_load(saved):
    """Checkpoints from before per-shape BatchNorm statistics hold running averages: they
    load (the averages dropped, the weights kept); any other unexpected key still fails."""
    cfg, _, _ = saved
    dcfg = cfg.replace(extractor="dgcnn")
    model = build_model(dcfg)
    old = dict(model.state_dict())
    bns = [n for n, m in model.named_modules() if isinstance(m, torch.nn.BatchNorm1d)]
    assert bns and not any(f"{n}.running_mean" in old for n in bns)
    for n in bns:  # what the former nn.BatchNorm1d(c) wrote
        c = old[f"{n}.weight"].shape[0]
        old.update({f"{n}.running_mean": torch.randn(c), f"{n}.running_var": torch.rand(c) + 0.5,
                    f"{n}.num_batches_tracked": torch.tensor(7)})
    old[f"{bns[0]}.weight"] = torch.full_like(old[f"{bns[0]}.weight"], 0.25)
    state = {"format": CHECKPOINT_FORMAT, "config": dcfg.to_dict(), "step": 3, "model": old}
    loaded, _ = load_model(state)
    assert torch.equal(dict(loaded.named_modules())[bns[0]].weight, torch.full_like(old[f"{bns[0]}.weight"], 0.25))
    old["extractor.surplus"] = torch.zeros(1)
    with pytest.raises(ValueError, match="do not fit the dgcnn architecture"):
        load_model(state)


def test_weights_of_another_architecture_raise(saved, tmp_path):
    cfg, _, _ = saved
    dgcnn_cfg = cfg.replace(extractor="dgcnn")
    dgcnn = build_model(dgcnn_cfg)
    # a dgcnn state under a diffusionnet config
    state = {"format": CHECKPOINT_FORMAT, "config": cfg.to_dict(), "step": 1, "model": dgcnn.state_dict()}
    with pytest.raises(ValueError, match="checkpoint weights do not fit the diffusionnet architecture of its config"):
        load_model(state)
    path = save_checkpoint(tmp_path / "mixed.pt", dgcnn, None, cfg, 1, None)
    with pytest.raises(ValueError, match="do not fit the diffusionnet architecture"):
        load_model(path)
    # same extractor, other sizes: also a clear error
    wide = build_model(cfg.replace(width=24))
    with pytest.raises(ValueError, match="do not fit the diffusionnet architecture"):
        load_model({**state, "model": wide.state_dict()})


# --------------------------------------------------------------------------- augmentation


def assert_rotation(r, atol=1e-6):
    r = r.double()
    assert r.shape == (3, 3)
    assert torch.allclose(r @ r.T, torch.eye(3, dtype=torch.float64), atol=atol)
    assert float(torch.det(r)) == pytest.approx(1.0, abs=atol)


def test_random_rotation_modes():
    gen = torch.Generator().manual_seed(0)
    assert torch.equal(random_rotation(gen, "none"), torch.eye(3))
    ys = [random_rotation(gen, "y") for _ in range(50)]
    for r in ys:
        assert_rotation(r)
        assert torch.allclose(r[1], torch.tensor([0.0, 1.0, 0.0]), atol=1e-7)  # the vertical axis is kept
        assert torch.allclose(r[:, 1], torch.tensor([0.0, 1.0, 0.0]), atol=1e-7)
    angles = np.array([np.arctan2(float(r[0, 2]), float(r[0, 0])) for r in ys])
    assert np.ptp(angles) > 4.0  # angles spread over the circle
    so3 = torch.stack([random_rotation(gen, "so3", dtype=torch.float64) for _ in range(2000)])
    for r in so3[:50]:
        assert_rotation(r, atol=1e-12)
    assert torch.allclose(torch.linalg.det(so3), torch.ones(2000, dtype=torch.float64), atol=1e-12)
    # uniform on SO(3): E[R] = 0 (entry std 1/sqrt(3), so the mean of 2000 is within ~0.013)
    assert float(so3.mean(0).abs().max()) < 0.06
    assert random_rotation(gen, "so3").dtype == torch.float32
    # reproducible from the generator state
    a = random_rotation(torch.Generator().manual_seed(5), "so3")
    b = random_rotation(torch.Generator().manual_seed(5), "so3")
    assert torch.equal(a, b)


@pytest.mark.parametrize("mode", ["so3", "y"])
def test_augment_rotation_is_proper(mode):
    gen = torch.Generator().manual_seed(1)
    v = torch.randn(200, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(2))
    cfg = TrainConfig(rotate=mode, noise=0.0, scale_min=1.0, scale_max=1.0)
    for _ in range(5):
        out = augment(v, cfg, gen)
        assert out.dtype == v.dtype and out.shape == v.shape
        rot = torch.linalg.lstsq(v, out).solution.T  # out = v @ rot.T
        assert_rotation(rot, atol=1e-9)
        assert torch.allclose(out, v @ rot.T, atol=1e-12)
        assert not torch.allclose(rot, torch.eye(3, dtype=torch.float64), atol=1e-3)


def test_augment_scaling_stays_in_range():
    gen = torch.Generator().manual_seed(3)
    v = torch.randn(50, 3, generator=torch.Generator().manual_seed(4))
    cfg = TrainConfig(rotate="none", noise=0.0, scale_min=0.5, scale_max=2.0)
    scales = []
    for _ in range(300):
        out = augment(v, cfg, gen)
        s = float((out.norm() / v.norm()))
        assert torch.allclose(out, v * s, rtol=1e-5, atol=1e-6)  # a uniform scale, no rotation
        scales.append(s)
    assert 0.5 - 1e-6 <= min(scales) and max(scales) <= 2.0 + 1e-6
    assert min(scales) < 0.6 and max(scales) > 1.9  # and it covers the range
    fixed = TrainConfig(rotate="none", noise=0.0, scale_min=1.25, scale_max=1.25)
    assert torch.allclose(augment(v, fixed, gen), v * 1.25)
    assert torch.equal(augment(v, TrainConfig(rotate="none", noise=0.0, scale_min=1.0, scale_max=1.0), gen), v)


def test_augment_noise_std():
    gen = torch.Generator().manual_seed(6)
    v = torch.zeros(20000, 3)
    cfg = TrainConfig(rotate="none", noise=0.01, scale_min=1.0, scale_max=1.0)
    out = augment(v, cfg, gen)
    assert float(out.std()) == pytest.approx(0.01, rel=0.03)
    assert abs(float(out.mean())) < 1e-3
    # noise is drawn before scaling, so it scales with the shape
    scaled = augment(v, cfg.replace(scale_min=2.0, scale_max=2.0), gen)
    assert float(scaled.std()) == pytest.approx(0.02, rel=0.03)


def test_augment_is_reproducible_from_the_generator():
    v = torch.randn(30, 3, generator=torch.Generator().manual_seed(0))
    cfg = TrainConfig()
    a = augment(v, cfg, torch.Generator().manual_seed(9))
    b = augment(v, cfg, torch.Generator().manual_seed(9))
    c = augment(v, cfg, torch.Generator().manual_seed(10))
    assert torch.equal(a, b) and not torch.allclose(a, c)


# --------------------------------------------------------------------------- losses


@pytest.fixture
def fake_out():
    g = torch.Generator().manual_seed(0)

    def rnd():
        return torch.randn(10, 10, generator=g, requires_grad=True)

    c12, c21, p12, p21, g12, g21 = (rnd() for _ in range(6))
    return {"fmap_12": c12, "fmap_21": c21, "proper": (p12, p21), "gt": (g12.detach(), g21.detach())}


def losses_of(fake, *, properness: bool, **cfg_kw):
    cfg = TrainConfig(n_eig=32, k=10, width=16, n_blocks=1, out_channels=16, **cfg_kw)
    p12, p21 = fake["proper"] if properness else (None, None)
    out = {"feat1": None, "feat2": None, "fmap_12": fake["fmap_12"], "fmap_21": fake["fmap_21"],
           "fmap_12_proper": p12, "fmap_21_proper": p21}
    gt = fake["gt"] if cfg.loss == "supervised" else None
    res = pair_losses(out, cfg, gt)
    assert set(res) == {"loss", "fmap_loss", "proper_loss"}
    return res


def test_pair_losses_supervised(fake_out):
    c12, c21, (p12, p21), (g12, g21) = fake_out["fmap_12"], fake_out["fmap_21"], fake_out["proper"], fake_out["gt"]
    sup = Fm.supervised_loss(c12, g12) + Fm.supervised_loss(c21, g21)
    prop = Fm.properness_loss(c12, p12) + Fm.properness_loss(c21, p21)
    plain = losses_of(fake_out, properness=False, loss="supervised")
    assert torch.allclose(plain["fmap_loss"], sup) and float(plain["proper_loss"]) == 0.0
    assert torch.allclose(plain["loss"], sup)
    # eq. 7: properness weight 1 by default for supervised training
    proper = losses_of(fake_out, properness=True, loss="supervised")
    assert torch.allclose(proper["fmap_loss"], sup) and torch.allclose(proper["proper_loss"], prop)
    assert torch.allclose(proper["loss"], sup + prop)
    weighted = losses_of(fake_out, properness=True, loss="supervised", proper_weight=0.25)
    assert torch.allclose(weighted["loss"], sup + 0.25 * prop)
    off = losses_of(fake_out, properness=True, loss="supervised", proper_weight=0.0)
    assert float(off["proper_loss"]) == 0.0 and torch.allclose(off["loss"], sup)
    proper["loss"].backward()
    assert c12.grad is not None and p12.grad is not None


def test_pair_losses_unsupervised(fake_out):
    c12, c21, (p12, p21) = fake_out["fmap_12"], fake_out["fmap_21"], fake_out["proper"]
    plain = losses_of(fake_out, properness=False, loss="unsupervised")
    assert torch.allclose(plain["fmap_loss"], Fm.unsupervised_loss(c12, c21))
    assert float(plain["proper_loss"]) == 0.0 and torch.allclose(plain["loss"], plain["fmap_loss"])
    # with properness, eq. 8 applies to the proper maps, and the properness weight defaults to 0
    proper = losses_of(fake_out, properness=True, loss="unsupervised")
    unsup_p = Fm.unsupervised_loss(p12, p21)
    assert torch.allclose(proper["fmap_loss"], unsup_p)
    assert float(proper["proper_loss"]) == 0.0 and torch.allclose(proper["loss"], unsup_p)
    weighted = losses_of(fake_out, properness=True, loss="unsupervised", proper_weight=0.5)
    prop = Fm.properness_loss(c12, p12) + Fm.properness_loss(c21, p21)
    assert torch.allclose(weighted["proper_loss"], prop)
    assert torch.allclose(weighted["loss"], unsup_p + 0.5 * prop)


def _commute_loop(c, e1, e2):
    """sum_ij C_ij^2 (e1_j - e2_i)^2 with both spectra scaled by their largest value (a loop)."""
    k2, k1 = c.shape
    scale = max(float(e1[:k1].max()), float(e2[:k2].max()))
    return sum(float(c[i, j]) ** 2 * (float(e1[j]) / scale - float(e2[i]) / scale) ** 2
               for i in range(k2) for j in range(k1))


@pytest.mark.parametrize("loss, properness", [("unsupervised", False), ("unsupervised", True),
                                              ("supervised", True)])
def test_pair_losses_commute_weight_adds_laplacian_commutativity(fake_out, loss, properness):
    c12, c21, (p12, p21) = fake_out["fmap_12"], fake_out["fmap_21"], fake_out["proper"]
    g = torch.Generator().manual_seed(1)
    e1, e2 = torch.sort(torch.rand(32, generator=g) * 40)[0], torch.sort(torch.rand(32, generator=g) * 30)[0]
    base = losses_of(fake_out, properness=properness, loss=loss)
    cfg = TrainConfig(n_eig=32, k=10, width=16, n_blocks=1, out_channels=16, loss=loss, commute_weight=0.3)
    out = {"feat1": None, "feat2": None, "fmap_12": c12, "fmap_21": c21,
           "fmap_12_proper": p12 if properness else None, "fmap_21_proper": p21 if properness else None}
    gt = fake_out["gt"] if loss == "supervised" else None
    res = pair_losses(out, cfg, gt, (e1, e2))
    # on the maps eq. 8 reads: the proper ones for unsupervised + properness, else the network's
    f12, f21 = (p12, p21) if loss == "unsupervised" and properness else (c12, c21)
    term = _commute_loop(f12.detach(), e1, e2) + _commute_loop(f21.detach(), e2, e1)
    assert float((res["fmap_loss"] - base["fmap_loss"]).detach()) == pytest.approx(0.3 * term, rel=1e-4)  # float32
    assert float((res["loss"] - base["loss"]).detach()) == pytest.approx(0.3 * term, rel=1e-4)
    assert torch.equal(res["proper_loss"], base["proper_loss"])
    # a map diagonal in matching spectra commutes: the term vanishes
    eye = torch.eye(10)
    diag = pair_losses({**out, "fmap_12": eye, "fmap_21": eye, "fmap_12_proper": eye if properness else None,
                        "fmap_21_proper": eye if properness else None},
                       cfg, (torch.eye(10), torch.eye(10)) if gt else None, (e1, e1))
    ref = pair_losses({**out, "fmap_12": eye, "fmap_21": eye, "fmap_12_proper": eye if properness else None,
                       "fmap_21_proper": eye if properness else None},
                      dataclasses.replace(cfg, commute_weight=0.0), (torch.eye(10), torch.eye(10)) if gt else None)
    assert float(diag["loss"]) == pytest.approx(float(ref["loss"]), abs=1e-12)
    with pytest.raises(ValueError, match="`evals`.*commute_weight"):
        pair_losses(out, cfg, gt)


@pytest.mark.parametrize("bad", [-0.1, float("inf"), float("nan")])
def test_config_rejects_a_bad_commute_weight(bad):
    with pytest.raises(ValueError, match="`commute_weight`"):
        TrainConfig(commute_weight=bad)


# --------------------------------------------------------------------------- every architecture


@pytest.mark.parametrize("smooth", [False, True], ids=["plain", "smooth"])
@pytest.mark.parametrize("properness", ["none", "adjoint", "feature"])
@pytest.mark.parametrize("extractor", ["diffusionnet", "dgcnn", "deltaconv"])
def test_every_combination_trains(stores, tiny_ds, tmp_path, extractor, properness, smooth):
    loss = "supervised" if smooth else "unsupervised"  # both losses across the grid
    cfg = tiny_cfg(tiny_ds, tmp_path, extractor=extractor, properness=properness, smooth=smooth, loss=loss,
                   iterations=2, checkpoint_every=2)
    res, losses = run(cfg, store=stores[extractor])
    assert res["step"] == 2 and [s for s, _ in losses] == [1, 2]
    for _, l in losses:
        assert all(np.isfinite(v) for v in l.values())
        if properness == "none" or cfg.effective_proper_weight == 0:
            assert l["proper_loss"] == 0.0
        else:
            assert l["proper_loss"] > 0.0
    model, saved_cfg = load_model(res["checkpoint"], cfg=cfg)
    assert saved_cfg == cfg and isinstance(model.extractor, Smoothed) == smooth
    ops = stores[extractor].ops["a"]
    out = model(ops.vertices, ops.vertices, ops, ops)
    assert out["feat1"].shape == (N_VERTS, 16) and out["fmap_12"].shape == (10, 10)
    assert (out["fmap_12_proper"] is None) == (properness == "none")


@pytest.mark.parametrize("kind", ["hks", "wks"])
def test_intrinsic_inputs_train(tiny_ds, tmp_path, kind):
    cfg = tiny_cfg(tiny_ds, tmp_path, input=kind, iterations=2)
    res, losses = run(cfg)
    assert res["step"] == 2 and all(np.isfinite(l["loss"]) for _, l in losses)


# --------------------------------------------------------------------------- overfitting real shapes


def test_supervised_training_overfits_two_faust_shapes(tmp_path):
    root = data_path("FAUST_r")
    names = ["tr_reg_000", "tr_reg_001"]
    cfg = TrainConfig(dataset="FAUST_r", root=str(root), loss="supervised", width=16, n_blocks=1, n_eig=32, k=10,
                      out_channels=16, iterations=120, lr=1e-2, rotate="none", noise=0.0, scale_min=1.0,
                      scale_max=1.0, checkpoint_every=1000, log_every=20, threads=1, out_dir=str(tmp_path / "run"))
    torch.set_num_threads(1)
    dataset = load_dataset("FAUST_r", root)
    assert set(names) <= set(dataset.split("train"))
    store = ShapeStore(dataset, names, cfg, cache_dir=tmp_path / "cache")
    torch.manual_seed(cfg.seed)
    untrained = build_model(cfg)  # the initial weights of train(cfg)
    before = evaluate_model(untrained, store, [tuple(names)]).rows[0]["fm_error"]
    res, losses = run(cfg, store=store)
    after = evaluate_model(res["model"], store, [tuple(names)]).rows[0]["fm_error"]
    first = losses[0][1]["loss"]
    last = float(np.mean([l["loss"] for _, l in losses[-10:]]))
    assert last < first / 10, (first, last)
    assert after < before / 3 and after < 15.0, (before, after)


def test_yaml_exponent_without_dot_is_a_number(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("root: x\nlr: 1e-3\n")
    assert load_config(path).lr == 1e-3


def test_snapshots_keep_intermediate_weights(tiny_ds, tmp_path):
    cfg = tiny_cfg(tiny_ds, tmp_path / "s", iterations=4, snapshot_every=2, checkpoint_every=100)
    res, _ = run(cfg)
    snaps = sorted(p.name for p in (tmp_path / "s" / "snapshots").iterdir())
    assert snaps == ["step_000002.pt", "step_000004.pt"]
    model, saved = load_model(tmp_path / "s" / "snapshots" / "step_000004.pt")
    assert same_weights(model.state_dict(), weights(res))
    assert load_checkpoint(tmp_path / "s" / "snapshots" / "step_000002.pt")["optimizer"] is None


# --------------------------------------------------------------------------- warm start


@pytest.fixture(scope="module")
def warm_source(tiny_ds, tmp_path_factory):
    """A 4-step run whose checkpoint (and snapshot) a second run starts from."""
    out = tmp_path_factory.mktemp("warm_source")
    cfg = tiny_cfg(tiny_ds, out, iterations=4, snapshot_every=4)
    res, _ = run(cfg)
    return cfg, weights(res), out / "checkpoint.pt"


def test_warm_start_loads_the_weights_and_continues_the_step_count(warm_source, tmp_path):
    src_cfg, src_weights, ckpt = warm_source
    # with a vanishing learning rate one Adam step cannot move a weight by more than ~lr
    cfg = src_cfg.replace(out_dir=str(tmp_path / "w"), iterations=5, lr=1e-12, warm_start=str(ckpt))
    res, losses = run(cfg)
    assert [s for s, _ in losses] == [5] and res["step"] == 5
    got = weights(res)
    assert got.keys() == src_weights.keys()
    assert all(torch.allclose(got[k].double(), src_weights[k].double(), atol=1e-9, rtol=0) for k in got)
    fresh, _ = run(cfg.replace(out_dir=str(tmp_path / "f"), warm_start=""))
    assert not same_weights(weights(fresh), src_weights)  # a fresh network is elsewhere
    state = load_checkpoint(tmp_path / "w" / "checkpoint.pt")
    assert state["step"] == 5 and state["optimizer"] is not None
    src_elapsed = load_checkpoint(ckpt)["metrics"]["elapsed"]
    assert state["metrics"]["elapsed"] >= src_elapsed  # training time counts the first run's
    # the log continues the source run's (read beside its checkpoint), then this run's step
    log = read_metrics(tmp_path / "w")
    assert [int(r["step"]) for r in log] == [1, 2, 3, 4, 5]
    assert log[:4] == read_metrics(ckpt.parent)
    assert TrainConfig.from_dict(state["config"]).warm_start == str(ckpt)
    assert state["metrics"]["warm_start_step"] == 4


def test_warm_start_from_a_snapshot_keeps_the_earlier_log(warm_source, tmp_path):
    src_cfg, _, ckpt = warm_source
    snap = Path(src_cfg.out_dir) / "snapshots" / "step_000004.pt"
    out = tmp_path / "w"
    res, losses = run(src_cfg.replace(out_dir=str(out), iterations=6, warm_start=str(snap)))
    assert [s for s, _ in losses] == [5, 6]
    log = read_metrics(out)
    assert [int(r["step"]) for r in log] == [1, 2, 3, 4, 5, 6]
    assert log[:4] == read_metrics(src_cfg.out_dir)  # the snapshot's run folder's log
    assert not same_weights(weights(res), load_model(snap)[0].state_dict())  # it did train


def test_warm_start_into_a_used_folder_ignores_its_stale_log(warm_source, tiny_ds, tmp_path):
    """The log of a warm-started run is the source run's, never what ``out_dir`` held."""
    src_cfg, _, ckpt = warm_source
    out = tmp_path / "w"
    run(tiny_cfg(tiny_ds, out, iterations=6, seed=7))  # an unrelated run fills the folder
    stale = read_metrics(out)
    run(src_cfg.replace(out_dir=str(out), iterations=5, warm_start=str(ckpt)))
    log = read_metrics(out)
    assert [int(r["step"]) for r in log] == [1, 2, 3, 4, 5]
    assert log[:4] == read_metrics(ckpt.parent) and log[:4] != stale[:4]


def test_warm_start_from_weights_without_a_run_log_starts_the_log_at_its_step(warm_source, tmp_path):
    src_cfg, _, ckpt = warm_source
    lone = tmp_path / "lone" / "model.pt"
    lone.parent.mkdir()
    lone.write_bytes(ckpt.read_bytes())  # no metrics.csv beside it (as a shipped model)
    out = tmp_path / "w"
    out.mkdir()
    (out / "metrics.csv").write_text((ckpt.parent / "metrics.csv").read_text())  # stale, ignored
    run(src_cfg.replace(out_dir=str(out), iterations=5, warm_start=str(lone)))
    assert [int(r["step"]) for r in read_metrics(out)] == [5]


def test_resumed_warm_start_equals_an_uninterrupted_one(warm_source, tmp_path):
    src_cfg, _, ckpt = warm_source
    cfg = src_cfg.replace(iterations=8, warm_start=str(ckpt), checkpoint_every=2)
    whole, whole_losses = run(cfg.replace(out_dir=str(tmp_path / "a")))
    run(cfg.replace(out_dir=str(tmp_path / "b"), iterations=6))
    rest, rest_losses = run(cfg.replace(out_dir=str(tmp_path / "b")), resume=True)
    assert [s for s, _ in whole_losses] == [5, 6, 7, 8] and [s for s, _ in rest_losses] == [7, 8]
    assert rest_losses == whole_losses[2:]
    assert same_weights(weights(rest), weights(whole))
    assert load_checkpoint(tmp_path / "b" / "checkpoint.pt")["metrics"]["warm_start_step"] == 4  # kept on resume


def test_warm_start_errors_name_the_argument(warm_source, tmp_path):
    src_cfg, _, ckpt = warm_source
    with pytest.raises(FileNotFoundError, match="warm_start.*not found"):
        train(src_cfg.replace(out_dir=str(tmp_path / "a"), iterations=6, warm_start=str(tmp_path / "nope.pt")),
              progress=False)
    with pytest.raises(FileNotFoundError, match="warm_start.*no shipped model 'nope'"):
        train(src_cfg.replace(out_dir=str(tmp_path / "a"), iterations=6, warm_start="pretrained:nope"),
              progress=False)
    with pytest.raises(ValueError, match="warm_start.*step 4.*iterations"):
        train(src_cfg.replace(out_dir=str(tmp_path / "a"), iterations=4, warm_start=str(ckpt)), progress=False)
    with pytest.raises(ValueError, match="architecture differs.*out_channels"):
        train(src_cfg.replace(out_dir=str(tmp_path / "a"), iterations=6, out_channels=8, warm_start=str(ckpt)),
              progress=False)
    assert not (tmp_path / "a" / "checkpoint.pt").exists()  # nothing written by a refused start


def test_resolve_checkpoint_of_a_shipped_model():
    from geofmap_learn import pretrained
    from geofmap_learn.training import resolve_checkpoint

    for name in pretrained.available():
        path = resolve_checkpoint(f"pretrained:{name}", "warm_start")
        assert path == pretrained.MODEL_DIR / f"{name}.pt" and path.is_file()
        assert load_checkpoint(path)["step"] > 0


# --------------------------------------------------------------------------- validation, early stopping

from geofmap_learn import training as training_mod  # noqa: E402
from geofmap_learn.training import split_validation, validate, validation_pairs  # noqa: E402


@pytest.fixture(scope="module")
def four_ds(four_dataset_root):
    """Four shapes a-d: two train, two validate."""
    assert folder(four_dataset_root / "shapes", four_dataset_root / "corres").split("all") == ("a", "b", "c", "d")
    return four_dataset_root


def read_csv(path) -> list:
    with Path(path).open(newline="") as fh:
        return list(csv.DictReader(fh))


def test_split_validation_holds_out_the_last_shapes():
    names = tuple("abcdef")
    assert split_validation(names, TrainConfig()) == (names, ())
    assert split_validation(names, TrainConfig(val_shapes=2)) == (tuple("abcd"), ("e", "f"))
    assert split_validation(names, TrainConfig(val_shapes=4)) == (("a", "b"), tuple("cdef"))
    with pytest.raises(ValueError, match=r"`val_shapes` \(5\) leaves 1 of the 6 shapes for training"):
        split_validation(names, TrainConfig(val_shapes=5))


def test_validation_pairs_against_a_loop():
    names = tuple("abcde")
    loop = []
    for i in range(len(names)):
        for j in range(len(names)):
            if i < j:
                loop.append((names[i], names[j]))
    assert validation_pairs(names) == loop and len(loop) == 10
    assert validation_pairs(names, 10) == loop and validation_pairs(names, 50) == loop
    some = validation_pairs(names, 4, seed=3)
    assert len(some) == len(set(some)) == 4 and set(some) <= set(loop)
    assert some == sorted(some, key=loop.index)  # in the order of the full list
    assert validation_pairs(names, 4, seed=3) == some  # seeded
    assert {tuple(validation_pairs(names, 4, seed=s)) for s in range(20)} != {tuple(some)}
    assert validation_pairs(("a",)) == [] and validation_pairs(()) == []


def test_validate_reads_evaluate_and_keeps_mode_and_random_state(four_ds, monkeypatch):
    import geofmap_learn.evaluate as evaluate_mod

    cfg = tiny_cfg(four_ds, "unused", n_blocks=2)
    ds = folder(four_ds / "shapes", four_ds / "corres")
    store = ShapeStore(ds, ds.split("all"), cfg, cache_dir=four_ds / "cache")
    model = build_model(cfg)
    model.train()
    pairs = [("c", "d"), ("a", "d")]
    mean = evaluate_model(model, store, pairs).mean()
    real = evaluate_mod.evaluate_model

    def drawing(*a, **k):  # an evaluation that uses torch's generator: validate must undo it
        torch.rand(3)
        return real(*a, **k)

    monkeypatch.setattr(evaluate_mod, "evaluate_model", drawing)
    rng = torch.get_rng_state()
    got = validate(model, store, pairs)
    assert model.training and torch.equal(torch.get_rng_state(), rng)
    assert got == {"val_fm": mean["fm_error"], "val_nn": mean["nn_error"], "val_properness": mean["properness"]}
    assert got["val_fm"] > 0
    model.eval()
    validate(model, store, pairs)
    assert not model.training

@pytest.fixture(scope="module")
def validated_run(four_ds, tmp_path_factory):
    """6 steps on a, b; validation on c-d every 2 steps, a snapshot at each validation;
    the shapes whose augmented input the training loop asked for are recorded."""
    out = tmp_path_factory.mktemp("validated")
    cfg = tiny_cfg(four_ds, out, iterations=6, checkpoint_every=3, val_shapes=2, val_every=2, snapshot_every=2)
    seen = []
    original = ShapeStore.network_input

    def recording(self, name, vertices=None):
        if vertices is not None:
            seen.append(name)
        return original(self, name, vertices)

    ShapeStore.network_input = recording
    try:
        res, losses = run(cfg)
    finally:
        ShapeStore.network_input = original
    return cfg, res, losses, seen


def test_validation_shapes_are_never_trained_on(validated_run):
    _, _, _, seen = validated_run
    assert len(seen) == 12 and set(seen) == {"a", "b"}


def test_validation_log_and_best_checkpoint(validated_run, four_ds):
    cfg, res, _, _ = validated_run
    out = Path(cfg.out_dir)
    rows = read_csv(out / "validation.csv")
    assert list(rows[0]) == ["step", "val_fm", "val_nn", "val_properness", "best_step", "val_seconds"]
    assert [int(r["step"]) for r in rows] == [2, 4, 6]
    ds = folder(four_ds / "shapes", four_ds / "corres")
    store = ShapeStore(ds, ("c", "d"), cfg, cache_dir=four_ds / "cache")
    fms = []
    for r in rows:  # each row is the evaluation of the weights at its step
        model, _ = load_model(out / "snapshots" / f"step_{int(r['step']):06d}.pt")
        mean = evaluate_model(model, store, [("c", "d")]).mean()
        assert float(r["val_fm"]) == pytest.approx(mean["fm_error"], rel=1e-5)
        assert float(r["val_nn"]) == pytest.approx(mean["nn_error"], rel=1e-5)
        fms.append(mean["fm_error"])
    best = [int(r["step"]) for r in rows][int(np.argmin(fms))]
    # best_step: the step of the lowest FM error so far, row by row
    running = [[2, 4, 6][int(np.argmin(fms[:i + 1]))] for i in range(3)]
    assert [int(r["best_step"]) for r in rows] == running
    assert res["best_step"] == best and res["best"] == out / "best.pt" and not res["stopped_early"]
    state = load_checkpoint(out / "best.pt")
    assert state["step"] == best and state["optimizer"] is None
    assert state["metrics"]["val_fm"] == pytest.approx(min(fms), rel=1e-5)
    snap = load_checkpoint(out / "snapshots" / f"step_{best:06d}.pt")
    assert same_weights(state["model"], snap["model"])
    ck = load_checkpoint(out / "checkpoint.pt")["metrics"]
    assert ck["best_val_step"] == best and ck["best_val_fm"] == pytest.approx(min(fms), rel=1e-5)
    assert not tmp_leftovers(out)


def test_validation_does_not_change_training(validated_run, tmp_path):
    cfg, res, losses, _ = validated_run
    plain = cfg.replace(out_dir=str(tmp_path), val_every=0, snapshot_every=0)  # same held-out shapes
    res2, losses2 = run(plain)
    assert losses2 == losses and same_weights(weights(res2), weights(res))
    assert not (tmp_path / "validation.csv").exists() and not (tmp_path / "best.pt").exists()
    assert "best" not in res2


def test_a_resumed_validated_run_equals_the_uninterrupted_one(validated_run, tmp_path):
    cfg, res, losses, _ = validated_run
    # the first part stops at 3, off the validation cadence (2): no validation there
    part = cfg.replace(out_dir=str(tmp_path), iterations=3, snapshot_every=0)
    run(part)
    assert [r["step"] for r in read_csv(tmp_path / "validation.csv")] == ["2"]
    res2, losses2 = run(part.replace(iterations=6), resume=True)
    assert losses2 == losses[3:] and same_weights(weights(res2), weights(res))
    strip = [{k: v for k, v in r.items() if k != "val_seconds"}
             for r in read_csv(Path(cfg.out_dir) / "validation.csv")]
    assert [{k: v for k, v in r.items() if k != "val_seconds"} for r in read_csv(tmp_path / "validation.csv")] == strip
    assert res2["best_step"] == res["best_step"]
    assert same_weights(load_checkpoint(tmp_path / "best.pt")["model"],
                        load_checkpoint(Path(cfg.out_dir) / "best.pt")["model"])


def scripted_validation(monkeypatch, values):
    """``training.validate`` returning the FM errors of ``values`` in turn."""
    calls = iter(values)

    def fake(model, store, pairs):
        assert pairs  # the held-out pairs
        return {"val_fm": next(calls), "val_nn": 0.0, "val_properness": 0.0}

    monkeypatch.setattr(training_mod, "validate", fake)


def test_patience_stops_the_run_and_a_resume_does_not_go_on(four_ds, tmp_path, monkeypatch):
    cfg = tiny_cfg(four_ds, tmp_path, iterations=20, checkpoint_every=5, log_every=3, val_shapes=2, val_every=1,
                   patience=2)
    scripted_validation(monkeypatch, [5.0, 4.0, 4.5, 4.2])
    res, losses = run(cfg)
    # best at step 2; steps 3 and 4 do not improve: stop at 4 (a checkpoint off the usual steps)
    assert res["step"] == 4 and res["stopped_early"] and res["best_step"] == 2
    assert [s for s, _ in losses] == [1, 2, 3, 4]
    ck = load_checkpoint(tmp_path / "checkpoint.pt")
    assert ck["step"] == 4 and ck["metrics"]["bad_validations"] == 2 and ck["metrics"]["best_val_step"] == 2
    assert [int(r["step"]) for r in read_metrics(tmp_path)] == [3, 4]  # the stop is logged
    best2 = load_checkpoint(tmp_path / "best.pt")
    assert best2["step"] == 2
    assert [int(r["best_step"]) for r in read_csv(tmp_path / "validation.csv")] == [1, 2, 2, 2]
    again, more = run(cfg, resume=True)  # the run has stopped: nothing to do
    assert again["step"] == 4 and more == [] and again["stopped_early"]
    # one more validation allowed; 4.1 is not below the restored best (4.0): stop at 5, best.pt kept
    scripted_validation(monkeypatch, [4.1])
    res3, more = run(cfg.replace(patience=3), resume=True)
    assert [s for s, _ in more] == [5] and res3["best_step"] == 2 and res3["stopped_early"]
    assert same_weights(load_checkpoint(tmp_path / "best.pt")["model"], best2["model"])
    # more patience again: 3.0 at step 6 is a new best (the count starts again), 7-10 are not
    scripted_validation(monkeypatch, [3.0, 9.0, 9.0, 9.0, 9.0])
    res4, more = run(cfg.replace(patience=4), resume=True)
    assert [s for s, _ in more] == [6, 7, 8, 9, 10] and res4["best_step"] == 6 and res4["stopped_early"]
    assert load_checkpoint(tmp_path / "best.pt")["step"] == 6
    assert [int(r["step"]) for r in read_csv(tmp_path / "validation.csv")] == list(range(1, 11))


def test_a_resume_without_validation_keeps_the_validation_state(four_ds, tmp_path, monkeypatch):
    cfg = tiny_cfg(four_ds, tmp_path, iterations=2, checkpoint_every=1, val_shapes=2, val_every=1)
    scripted_validation(monkeypatch, [5.0, 4.0])
    run(cfg)
    run(cfg.replace(iterations=3, val_every=0), resume=True)  # a stretch without validation
    assert load_checkpoint(tmp_path / "checkpoint.pt")["metrics"]["best_val_fm"] == 4.0
    scripted_validation(monkeypatch, [4.5])  # worse than the kept best: best.pt stays at step 2
    res, _ = run(cfg.replace(iterations=4), resume=True)
    assert res["best_step"] == 2 and load_checkpoint(tmp_path / "best.pt")["step"] == 2


def test_resume_refuses_a_best_pt_that_is_not_the_runs(four_ds, tmp_path, monkeypatch):
    cfg = tiny_cfg(four_ds, tmp_path, iterations=3, checkpoint_every=1, val_shapes=2, val_every=1)
    scripted_validation(monkeypatch, [5.0, 4.0, 4.5])
    run(cfg)
    best = tmp_path / "best.pt"
    kept = best.read_bytes()
    save_checkpoint(best, build_model(cfg), None, cfg, 3, None)  # e.g. another run's
    with pytest.raises(ValueError, match=r"best.pt is at step 3, but the checkpoint records its best "
                                         r"validation at step 2; move that best.pt away"):
        run(cfg.replace(iterations=4), resume=True)
    best.unlink()
    with pytest.raises(FileNotFoundError, match=r"a best model at step 2, but .*best.pt is missing"):
        run(cfg.replace(iterations=4), resume=True)
    assert load_checkpoint(tmp_path / "checkpoint.pt")["step"] == 3  # nothing trained meanwhile
    best.write_bytes(kept)
    scripted_validation(monkeypatch, [1.0])
    assert run(cfg.replace(iterations=4), resume=True)[0]["best_step"] == 4


@pytest.mark.parametrize("fail_at", ["checkpoint", "rename"])
def test_a_crash_between_a_new_best_and_its_checkpoint_resumes(four_ds, tmp_path, monkeypatch, fail_at):
    """A new best model is written as best.pending.pt and becomes best.pt only once the checkpoint
    that records it is written. A crash writing that checkpoint (the resume drops the pending
    file and replays the step) or just after it (the resume completes the rename) used to leave
    best.pt ahead of the checkpoint, a run no resume would take either way."""
    import os

    import geofmap_learn.training as T

    cfg = tiny_cfg(four_ds, tmp_path, iterations=3, checkpoint_every=1, val_shapes=2, val_every=1)
    scripted_validation(monkeypatch, [5.0, 4.0, 3.0])
    real_save, real_replace = T.save_checkpoint, os.replace
    calls = []

    def save(path, *args, **kw):
        calls.append(Path(path).name)
        if fail_at == "checkpoint" and calls.count("checkpoint.pt") == 2:  # the checkpoint of step 2
            raise OSError("disk full")
        return real_save(path, *args, **kw)

    def replace(src, dst):
        if fail_at == "rename" and Path(src).name == T._BEST_PENDING and Path(src).exists() and \
                int(load_checkpoint(src)["step"]) == 2:
            raise OSError("killed")
        return real_replace(src, dst)

    monkeypatch.setattr(T, "save_checkpoint", save)
    monkeypatch.setattr(T.os, "replace", replace)
    with pytest.raises(OSError):
        run(cfg)
    monkeypatch.setattr(T, "save_checkpoint", real_save)
    monkeypatch.setattr(T.os, "replace", real_replace)
    ckpt = load_checkpoint(tmp_path / "checkpoint.pt")
    assert (tmp_path / T._BEST_PENDING).is_file() and load_checkpoint(tmp_path / "best.pt")["step"] == 1
    assert (int(ckpt["step"]), ckpt["metrics"]["best_val_step"]) == ((1, 1) if fail_at == "checkpoint" else (2, 2))
    scripted_validation(monkeypatch, [4.0, 3.0] if fail_at == "checkpoint" else [3.0])
    res, _ = run(cfg, resume=True)
    assert res["best_step"] == 3 and load_checkpoint(tmp_path / "best.pt")["step"] == 3
    assert not (tmp_path / T._BEST_PENDING).exists()


def test_validation_errors_name_the_option(tiny_ds, four_ds, tmp_path, monkeypatch):
    with pytest.raises(ValueError, match=r"`val_shapes` \(2\) leaves 1 of the 3 shapes for training"):
        train(tiny_cfg(tiny_ds, tmp_path, val_shapes=2), progress=False)
    cfg = tiny_cfg(four_ds, tmp_path, val_shapes=2, val_every=1)
    ds = folder(four_ds / "shapes", four_ds / "corres")
    store = ShapeStore(ds, ds.split("all"), cfg, cache_dir=four_ds / "cache")

    def no_truth(self, a, b):
        raise KeyError(f"no .vts for {a}")

    monkeypatch.setattr(type(ds), "ground_truth", no_truth)
    with pytest.raises(ValueError, match=r"`val_every`: validation needs ground truth.*'c'-'d'.*no .vts for c"):
        train(cfg, progress=False, store=store)
    assert not (tmp_path / "checkpoint.pt").exists()


def test_validation_against_a_warm_start_or_a_changed_split_is_refused(four_ds, tmp_path):
    src = tiny_cfg(four_ds, tmp_path / "src", iterations=2)  # trained on all four shapes
    run(src)
    cfg = tiny_cfg(four_ds, tmp_path / "b", iterations=4, val_shapes=2, val_every=2,
                   warm_start=str(tmp_path / "src" / "checkpoint.pt"))
    assert load_checkpoint(tmp_path / "src" / "checkpoint.pt")["train_shapes"] == ["a", "b", "c", "d"]
    with pytest.raises(ValueError, match=r"`warm_start`: its weights were trained on 2 of this run's held-out "
                                         r"shapes .*\['c', 'd'\]; validation would be biased"):
        run(cfg)
    assert not (tmp_path / "b" / "checkpoint.pt").exists()
    # a checkpoint without its shape names (an older one, a shipped model): judged by its split
    legacy = load_checkpoint(tmp_path / "src" / "checkpoint.pt")
    del legacy["train_shapes"]
    torch.save(legacy, tmp_path / "legacy.pt")
    with pytest.raises(ValueError, match=r"`warm_start`: .*`val_shapes` 0, so some of the 2 held-out shapes "
                                         r"\(`val_shapes`\) were trained on"):
        run(cfg.replace(warm_start=str(tmp_path / "legacy.pt")))
    held = tiny_cfg(four_ds, tmp_path / "held", iterations=2, val_shapes=2)  # the same shapes held out
    run(held)
    assert load_checkpoint(tmp_path / "held" / "checkpoint.pt")["train_shapes"] == ["a", "b"]
    res, _ = run(cfg.replace(warm_start=str(tmp_path / "held" / "checkpoint.pt")))
    assert res["step"] == 4 and res["best_step"] == 4  # the warm run's only validation
    assert load_checkpoint(tmp_path / "b" / "checkpoint.pt")["train_shapes"] == ["a", "b"]
    # the same val_shapes over fewer shapes (max_shapes) holds out a shape the source trained on,
    # which the split-only guard let through: five shapes a-e (e a copy of d), the source trained
    # on a, b, c (d, e held out), this run on a, b (c, d held out)
    import shutil

    five = tmp_path / "five"
    shutil.copytree(four_ds / "shapes", five / "shapes")
    shutil.copytree(four_ds / "corres", five / "corres")
    shutil.copy(five / "shapes" / "d.off", five / "shapes" / "e.off")
    shutil.copy(five / "corres" / "d.vts", five / "corres" / "e.vts")
    run(tiny_cfg(five, tmp_path / "src5", iterations=2, val_shapes=2))
    assert load_checkpoint(tmp_path / "src5" / "checkpoint.pt")["train_shapes"] == ["a", "b", "c"]
    with pytest.raises(ValueError, match=r"trained on 1 of this run's held-out shapes .*\['c'\]"):
        run(tiny_cfg(five, tmp_path / "c", iterations=4, val_shapes=2, val_every=2, max_shapes=4,
                     warm_start=str(tmp_path / "src5" / "checkpoint.pt")))
    with pytest.raises(ValueError, match=r"config differs from the checkpoint's in: val_shapes \(2 vs 0\)"):
        run(held.replace(iterations=3, val_shapes=0), resume=True)


def test_align_to_turns_every_shape_onto_the_reference_heading(tiny_ds, tmp_path):
    from geofmap.datasets import turn_about_vertical, yaw_onto
    from geofmap_learn.training import open_dataset

    cfg = tiny_cfg(tiny_ds, tmp_path / "run", extractor="dgcnn", align_to="a", rotate="none")
    plain, ds = open_dataset(cfg.replace(align_to="")), open_dataset(cfg)
    assert plain.turns == {}
    ref = plain.mesh("a").vertices[plain.vts("a")]
    for name in ("a", "b", "c"):
        yaw = yaw_onto(plain.mesh(name).vertices[plain.vts(name)], ref)
        assert ds.turns[name] == pytest.approx(yaw, abs=1e-12)
        np.testing.assert_allclose(ds.mesh(name).vertices, turn_about_vertical(plain.mesh(name).vertices, yaw))
    assert abs(ds.turns["b"]) > 1.0  # demo_pair's copies are moved: the option changes something
    # the network reads the turned shapes (xyz input), and a run records the option
    store = ShapeStore(ds, ["b"], cfg)
    assert not np.allclose(store.network_input("b").numpy(), ShapeStore(plain, ["b"], cfg).network_input("b").numpy(),
                           atol=1e-3)
    res = train(cfg)
    assert TrainConfig.from_dict(dict(load_checkpoint(res["checkpoint"])["config"])).align_to == "a"
    with pytest.raises(ValueError, match="`align_to`.*'zebra'"):
        open_dataset(cfg.replace(align_to="zebra"))


def test_lr_at_is_the_step_schedule_counted_over_the_whole_run():
    assert [TrainConfig(lr=1e-3).lr_at(s) for s in (0, 10**6)] == [1e-3, 1e-3]  # default: constant
    cfg = TrainConfig(lr=1e-3, lr_decay_every=3, lr_decay=0.5)
    assert [cfg.lr_at(s) for s in range(7)] == [1e-3] * 3 + [5e-4] * 3 + [2.5e-4]
    assert TrainConfig.from_dict({"lr_decay": 1, "grad_clip": 2}).lr_decay == 1.0  # ints for floats


def _toy_grads(seed=0):
    g = torch.Generator().manual_seed(seed)
    params = [torch.nn.Parameter(torch.zeros(s)) for s in ((3, 4), (5,), (2, 2, 2))]
    for p in params:
        p.grad = torch.randn(p.shape, generator=g) * 10
    params.append(torch.nn.Parameter(torch.zeros(2)))  # no gradient: skipped
    return params


def test_clip_gradients_matches_torch_clip_grad_norm_():
    from geofmap_learn.training import clip_gradients

    mine, ref = _toy_grads(), _toy_grads()
    norm_ref = torch.nn.utils.clip_grad_norm_(ref, max_norm=1.5)
    norm = clip_gradients(mine, 1.5)
    assert norm == pytest.approx(float(norm_ref), rel=1e-6) and norm > 1.5
    brute = math.sqrt(sum(float((p.grad ** 2).sum()) for p in _toy_grads() if p.grad is not None))
    assert norm == pytest.approx(brute, rel=1e-6)  # the pre-clip norm, by a loop
    for a, b in zip(mine, ref):
        assert (a.grad is None) == (b.grad is None)
        if a.grad is not None:  # torch divides by norm + 1e-6
            torch.testing.assert_close(a.grad, b.grad, rtol=1e-5, atol=0)
    clipped = math.sqrt(sum(float((p.grad ** 2).sum()) for p in mine if p.grad is not None))
    assert clipped == pytest.approx(1.5, rel=1e-6)


def test_clip_gradients_off_or_below_the_bound_leaves_them_bitwise():
    from geofmap_learn.training import clip_gradients

    for bound in (0.0, 1e9):
        params, orig = _toy_grads(), _toy_grads()
        clip_gradients(params, bound)
        assert all(torch.equal(a.grad, b.grad) for a, b in zip(params[:3], orig[:3]))
    assert clip_gradients([torch.nn.Parameter(torch.zeros(2))], 1.0) == 0.0


def test_training_logs_the_scheduled_lr_and_the_gradient_norm_and_clips(tiny_ds, tmp_path):
    cfg = tiny_cfg(tiny_ds, tmp_path / "sched", iterations=5, lr_decay_every=2, lr_decay=0.5)
    res, _ = run(cfg)
    rows = read_metrics(cfg.out_dir)
    assert [float(r["lr"]) for r in rows] == pytest.approx([1e-3, 1e-3, 5e-4, 5e-4, 2.5e-4])
    norms = [float(r["grad_norm"]) for r in rows]
    assert all(math.isfinite(n) and n > 0 for n in norms)
    # clipping far below the norms: the same first gradient (same seed), other weights after
    clip = tiny_cfg(tiny_ds, tmp_path / "clip", iterations=5, lr_decay_every=2, lr_decay=0.5,
                    grad_clip=norms[0] * 1e-3)
    res_clip, _ = run(clip)
    assert float(read_metrics(clip.out_dir)[0]["grad_norm"]) == pytest.approx(norms[0], rel=1e-5)
    assert not same_weights(weights(res), weights(res_clip))
    # and a resumed scheduled run is the uninterrupted one
    part = tiny_cfg(tiny_ds, tmp_path / "resume", iterations=2, lr_decay_every=2, lr_decay=0.5)
    run(part)
    res_resumed, _ = run(part.replace(iterations=5), resume=True)
    assert same_weights(weights(res), weights(res_resumed))
    assert without_seconds(read_metrics(part.out_dir)) == without_seconds(rows)


def test_supervised_pair_config_is_eq7_with_the_runs_own_properness_weight():
    from geofmap_learn.training import supervised_pair_config

    plain = TrainConfig(loss="unsupervised", properness="feature")
    assert supervised_pair_config(plain) is plain
    cfg = plain.replace(supervised_shapes="a, b")
    sup = supervised_pair_config(cfg)
    assert sup.loss == "supervised" and sup.supervised_shapes == "" and not sup.supervised_shapes_set
    assert sup.effective_proper_weight == cfg.effective_proper_weight
    assert sup.replace(loss="unsupervised", supervised_shapes="a, b", proper_weight=None) == cfg  # nothing else
