"""geofmap_learn.pretrained: export, load, match; every shipped model loads and runs;
``geofmap match --features pretrained:NAME``."""

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from geofmap.io import save_mesh  # noqa: E402
from geofmap.shapes import demo_pair  # noqa: E402
from geofmap_learn import pretrained  # noqa: E402
from geofmap_learn.config import TrainConfig  # noqa: E402
from geofmap_learn.training import build_model, save_checkpoint  # noqa: E402

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def pair():
    return demo_pair(2, bend=0.1)


def _tiny_model_dir(tmp_path, extractor="diffusionnet"):
    cfg = TrainConfig(root=str(tmp_path / "data" / "FAUST_r"), cache_dir=str(tmp_path / "cache"),
                      out_dir=str(tmp_path / "run"), warm_start=str(tmp_path / "runs" / "first.pt"),
                      extractor=extractor, width=8, n_blocks=1, n_eig=32, k=10, out_channels=16)
    torch.manual_seed(0)
    model = build_model(cfg)
    opt = torch.optim.Adam(model.parameters())
    ckpt = save_checkpoint(tmp_path / "ckpt.pt", model, opt, cfg, 7, torch.Generator().manual_seed(0))
    models = tmp_path / "models"
    models.mkdir()
    pretrained.export(ckpt, "tiny", {"fm_error": 1.0, "nn_error": 2.0, "iterations": 7, "config": cfg.to_dict()},
                      directory=models)
    return models, model


def test_export_ships_no_machine_paths(tmp_path):
    models, _ = _tiny_model_dir(tmp_path)
    state = torch.load(models / "tiny.pt", weights_only=True)
    meta = json.loads((models / "tiny.json").read_text())
    for cfg in (state["config"], meta["config"]):
        assert cfg["root"] == "FAUST_r" and cfg["cache_dir"] == "" and cfg["out_dir"] == ""
        assert cfg["warm_start"] == "first.pt"
    assert pretrained.portable_config({"warm_start": "pretrained:x"})["warm_start"] == "pretrained:x"
    assert str(tmp_path) not in (models / "tiny.json").read_text()


def test_export_load_features_match(tmp_path, monkeypatch, pair):
    models, model = _tiny_model_dir(tmp_path)
    monkeypatch.setattr(pretrained, "MODEL_DIR", models)
    assert pretrained.available() == ["tiny"]
    net = pretrained.load("tiny")
    assert net.metadata["iterations"] == 7 and net.config.k == 10
    state = torch.load(models / "tiny.pt", weights_only=True)
    assert state["optimizer"] is None  # slim: no optimiser state shipped
    for key, val in model.state_dict().items():
        assert torch.equal(net.model.state_dict()[key], val)
    m1, m2, _ = pair
    f = net.features(m1)
    assert f.shape == (m1.n_vertices, 16) and np.all(np.isfinite(f))
    for method in ("fm", "nn"):
        p2p, c12 = pretrained.match(net, m1, m2, method=method)
        assert p2p.shape == (m2.n_vertices,) and p2p.min() >= 0 and p2p.max() < m1.n_vertices
        assert c12.shape == (10, 10)
    with pytest.raises(ValueError, match="`method`"):
        pretrained.match(net, m1, m2, method="zoomout")
    with pytest.raises(ValueError, match="unknown pretrained model 'nope'"):
        pretrained.load("nope")


def test_geofmap_match_with_pretrained_features(tmp_path, monkeypatch, pair, capsys):
    from geofmap.cli import main

    models, _ = _tiny_model_dir(tmp_path)
    monkeypatch.setattr(pretrained, "MODEL_DIR", models)
    m1, m2, _ = pair
    save_mesh(m1, tmp_path / "a.off")
    save_mesh(m2, tmp_path / "b.off")
    out = tmp_path / "map.txt"
    assert main(["match", str(tmp_path / "a.off"), str(tmp_path / "b.off"), "-o", str(out),
                 "--features", "pretrained:tiny", "--method", "nn", "--quiet"]) == 0
    p2p = np.loadtxt(out, dtype=int)
    assert p2p.shape == (m2.n_vertices,)
    with pytest.raises(SystemExit, match="unknown pretrained model"):
        main(["match", str(tmp_path / "a.off"), str(tmp_path / "b.off"), "-o", str(tmp_path / "x.txt"),
              "--features", "pretrained:nope", "--quiet"])
    with pytest.raises(SystemExit, match="pretrained:NAME"):
        main(["match", str(tmp_path / "a.off"), str(tmp_path / "b.off"), "-o", str(tmp_path / "x.txt"),
              "--features", "tiny", "--quiet"])
    assert not (tmp_path / "x.txt").exists()


@pytest.mark.parametrize("name", pretrained.available())
def test_shipped_models_load_and_run(name, pair):
    net = pretrained.load(name)
    meta = net.metadata
    for key in ("dataset", "iterations", "fm_error", "nn_error", "config", "seed", "extractor", "properness",
                "smooth", "loss", "training_data", "split", "n_pairs", "n_pairs_total", "weights_sha256"):
        assert key in meta, key  # weights_sha256: load() has checked it against the weights
    assert len(meta["pairs"]) == meta["n_pairs"] <= meta["n_pairs_total"]
    assert meta["fm_error"] == pytest.approx(np.mean([p[2] for p in meta["pairs"]]))  # the record's own mean
    assert meta["nn_error"] == pytest.approx(np.mean([p[3] for p in meta["pairs"]]))
    assert json.dumps(meta)  # plain JSON
    m1, _, _ = pair
    f = net.features(m1)
    assert f.shape == (m1.n_vertices, net.config.out_channels) and np.all(np.isfinite(f))


def test_table_lists_each_model_from_its_metadata(tmp_path, monkeypatch, capsys):
    from geofmap_learn.cli import main

    models, _ = _tiny_model_dir(tmp_path)
    monkeypatch.setattr(pretrained, "MODEL_DIR", models)
    meta = json.loads((models / "tiny.json").read_text())
    assert pretrained.table().splitlines()[2].startswith("| `tiny` | ? (xyz) | ? | ? | ? | ? | 7 | ? (? ?) | 1.00 | 2.00 |")
    meta.update(extractor="diffusionnet", properness="feature", smooth=False, loss="unsupervised",
                training_data="FAUST_r split 'train'", dataset="FAUST_r", split="test", n_pairs=3, n_pairs_total=10)
    (models / "tiny.json").write_text(json.dumps(meta))
    mb = (models / "tiny.pt").stat().st_size / 1e6
    row = (f"| `tiny` | diffusionnet (xyz) | feature | no | unsupervised | FAUST_r split 'train' | 7 "
           f"| **first 3 of 10** (FAUST_r test) | 1.00 | 2.00 | {mb:.1f} |")
    text = pretrained.table()
    assert text.splitlines()[0].startswith("| model | extractor (input) |") and text.splitlines()[2] == row
    assert main(["pretrained"]) == 0
    assert capsys.readouterr().out.strip() == text
    meta["n_pairs_total"] = 3
    (models / "tiny.json").write_text(json.dumps(meta))
    assert "| all 3 (FAUST_r test) |" in pretrained.table()
    meta.update(fm_error=float("nan"), nn_error=True)  # neither is an error to print
    (models / "tiny.json").write_text(json.dumps(meta))
    assert "| all 3 (FAUST_r test) | ? | ? |" in pretrained.table()


def test_docs_list_the_shipped_models_as_the_cli_prints_them():
    from pathlib import Path

    page = (Path(__file__).resolve().parents[1] / "docs" / "learn.md").read_text()
    begin, end = "<!-- pretrained:begin (geofmap-learn pretrained) -->", "<!-- pretrained:end -->"
    assert page.count(begin) == 1 and page.count(end) == 1
    assert page.split(begin)[1].split(end)[0].strip() == pretrained.table()


def test_core_does_not_import_torch():
    import subprocess
    import sys

    code = "import sys, geofmap, geofmap.cli, geofmap.pipeline; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_cli_spells_the_pretrained_prefix_as_the_package():
    from geofmap import cli

    assert cli.PRETRAINED_PREFIX == pretrained.PREFIX


def test_docs_note_on_the_smal_deltaconv_model_is_its_metadata():
    """learn.md's bullet on ``smal_sup_deltaconv_ours_9k_decay``: its errors, iterations and
    per-pair NN-within-10 % count from its record, the paper's numbers of its row, and "the best
    SMAL_r model" (lowest FM and NN of the SMAL_r models shipped) and "the largest model shipped"."""
    import sys
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    sys.path.insert(0, str(repo / "experiments"))
    import run

    name = "smal_sup_deltaconv_ours_9k_decay"
    meta = pretrained.load(name).metadata
    flat = " ".join((repo / "docs" / "learn.md").read_text().split())
    within = sum(p[3] <= 1.1 * p[2] for p in meta["pairs"])
    paper = run.ROWS[meta["row"]][3]
    assert (f"`{name}` is the best SMAL_r model: DeltaConv on xyz with feature-based properness and smoothing, "
            f"trained on the ground truth (eq. 7) for {meta['iterations']} iterations") in flat
    assert (f"FM {meta['fm_error']:.2f} / NN {meta['nn_error']:.2f} against the paper's {paper[0]} / {paper[1]}, NN "
            f"within 10 % of FM on {within} of the {meta['n_pairs']} test pairs") in flat
    assert (meta["extractor"], meta["properness"], meta["smooth"], meta["loss"]) == (
        "deltaconv", "feature", True, "supervised")
    assert meta["config"]["lr_decay_every"] == 3000 and meta["config"]["input"] == "xyz"
    smal = [pretrained.load(n).metadata for n in pretrained.available() if n.startswith("smal_")]
    assert min(m["fm_error"] for m in smal) == meta["fm_error"] and min(m["nn_error"] for m in smal) == meta["nn_error"]
    sizes = {n: (pretrained.MODEL_DIR / f"{n}.pt").stat().st_size for n in pretrained.available()}
    assert max(sizes, key=sizes.get) == name
    assert f"At {sizes[name] / 1e6:.1f} MB it is the largest model shipped." in flat
    results = " ".join((repo / "docs" / "results.md").read_text().split())
    assert f"This model is shipped as `pretrained:{name}`, the best SMAL_r model shipped" in results


def test_export_writes_weights_then_metadata_and_load_refuses_a_mixed_pair(tmp_path, monkeypatch):
    """A failed weights write leaves the old pair (the metadata used to be written first, new
    beside old weights); weights from another export than the record's are refused by hash."""
    from geofmap_learn import pretrained as P

    models, _ = _tiny_model_dir(tmp_path)
    monkeypatch.setattr(P, "MODEL_DIR", models)
    old_json, old_pt = (models / "tiny.json").read_text(), (models / "tiny.pt").read_bytes()
    assert len(json.loads(old_json)["weights_sha256"]) == 64
    P.load("tiny")
    real = P.atomic_write

    def failing(path, fn, **kw):
        if str(path).endswith(".pt"):
            raise OSError("disk full")
        return real(path, fn, **kw)

    monkeypatch.setattr(P, "atomic_write", failing)
    with pytest.raises(OSError, match="disk full"):
        P.export(tmp_path / "ckpt.pt", "tiny", {"fm_error": 9.0, "iterations": 7}, directory=models)
    assert (models / "tiny.json").read_text() == old_json and (models / "tiny.pt").read_bytes() == old_pt
    monkeypatch.setattr(P, "atomic_write", real)
    # weights of another training beside this record
    cfg = TrainConfig(**{k: v for k, v in json.loads(old_json)["config"].items() if k in TrainConfig().to_dict()})
    torch.manual_seed(1)
    other = save_checkpoint(tmp_path / "other.pt", build_model(cfg), None, cfg, 7, None)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    P.export(other, "tiny", {"iterations": 7}, directory=elsewhere)
    (models / "tiny.pt").write_bytes((elsewhere / "tiny.pt").read_bytes())
    with pytest.raises(ValueError, match=r"'tiny': tiny.pt is not the weights its tiny.json records"):
        P.load("tiny")


@pytest.mark.parametrize("name", ["../escaped", "sub/tiny", "", ".", "..", "a\\b"])
def test_export_refuses_a_name_that_is_not_a_file_name(tmp_path, name):
    """``../escaped`` wrote beside the models folder, ``sub/tiny`` into a subfolder that
    available() does not list, ``""`` a hidden ``.pt``."""
    models, _ = _tiny_model_dir(tmp_path)
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    with pytest.raises(ValueError, match="must be a file name"):
        pretrained.export(tmp_path / "ckpt.pt", name, {}, directory=models)
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before


def test_export_with_unserialisable_metadata_leaves_the_old_pair(tmp_path, monkeypatch):
    """The metadata used to be serialised after the new weights were written: a value JSON
    cannot hold left new weights beside the old record, which load() then refused."""
    models, _ = _tiny_model_dir(tmp_path)
    monkeypatch.setattr(pretrained, "MODEL_DIR", models)
    old = {p.name: p.read_bytes() for p in models.iterdir()}
    cfg = TrainConfig.from_dict(torch.load(models / "tiny.pt", weights_only=True)["config"])
    torch.manual_seed(1)
    other = save_checkpoint(tmp_path / "other.pt", build_model(cfg), None, cfg, 7, None)  # other weights
    with pytest.raises(TypeError):
        pretrained.export(other, "tiny", {"fm_error": object()}, directory=models)
    assert {p.name: p.read_bytes() for p in models.iterdir()} == old
    pretrained.load("tiny")


def test_every_way_of_loading_a_shipped_model_checks_its_hash(tmp_path, monkeypatch):
    """Only pretrained.load checked an export's SHA-256 (and read the file twice, hashing one
    read and loading another); `pretrained:NAME` through resolve_checkpoint + load_checkpoint (the
    CLI's evaluate and features, a warm start) loaded any bytes. Now load_checkpoint checks an
    exported NAME.pt against its NAME.json, from the bytes it loads."""
    from geofmap_learn import pretrained as P
    from geofmap_learn.training import load_checkpoint, resolve_checkpoint

    models, _ = _tiny_model_dir(tmp_path)
    monkeypatch.setattr(P, "MODEL_DIR", models)
    assert load_checkpoint(resolve_checkpoint("pretrained:tiny"))["step"] == 7  # the true pair loads
    state = torch.load(models / "tiny.pt", weights_only=True)
    state["step"] = 8  # other bytes, still a valid checkpoint
    torch.save(state, models / "tiny.pt")
    with pytest.raises(ValueError, match=r"tiny.pt is not the weights its tiny.json records"):
        load_checkpoint(resolve_checkpoint("pretrained:tiny"))
    with pytest.raises(ValueError, match=r"'tiny': tiny.pt is not the weights its tiny.json records"):
        P.load("tiny")
    # a checkpoint without a record beside it, or beside JSON that is no export record, loads as before
    other = tmp_path / "plain.pt"
    torch.save(state, other)
    (tmp_path / "plain.json").write_text("[1, 2]")
    assert load_checkpoint(other)["step"] == 8
