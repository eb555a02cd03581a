"""Figures of docs/results.md from the experiments' results and checkpoints.

    python experiments/figures.py curves   [--rows A B ...] [--out NAME.png] [--title T]   # FM vs NN error curves
    python experiments/figures.py features [--rows A B ...]   # one learned feature on 4 shapes (Fig. S3 idea)

Curves are read from ``experiments/results/ROW.json`` (``curves``); feature pictures
evaluate the checkpoints of ``experiments/runs/ROW/`` on four FAUST_r test shapes and
render the feature channel with the largest variance across them (same colour scale on
every shape). Pictures go to ``docs/img/`` (PNG, written atomically).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from run import RESULTS, ROWS, RUNS  # noqa: E402

IMG = Path(__file__).resolve().parents[1] / "docs" / "img"
DEFAULT_CURVES = ["faust_unsup_dfn_vanilla", "faust_unsup_dfn_feature", "faust_unsup_dgcnn_vanilla",
                  "faust_unsup_dgcnn_ours"]
DEFAULT_FEATURES = ["faust_unsup_dgcnn_vanilla", "faust_unsup_dgcnn_ours"]


def curves(rows, out_name="curves_fm_nn.png", title="FAUST_r test: FM vs NN"):
    from geofmap import viz

    data = {}
    for name in rows:
        path = RESULTS / f"{name}.json"
        if not path.is_file():
            print(f"skip {name}: no {path}")
            continue
        res = json.loads(path.read_text())
        c = res.get("curves")
        if not c:
            print(f"skip {name}: no curves in {path}")
            continue
        label = ROWS[name][0]
        if f"{label} FM" in data:  # two rows of one paper row (e.g. unsupervised and supervised)
            label = name
        data[f"{label} FM"] = (c["thresholds"], c["fm"])
        data[f"{label} NN"] = (c["thresholds"], c["nn"])
    if not data:
        raise SystemExit("no results with curves yet")
    if Path(out_name).name != out_name or not out_name.endswith(".png"):
        raise SystemExit(f"--out takes a file name ending in .png (written to {IMG}), got {out_name!r}")
    out = IMG / out_name
    viz.plot_error_curves(data, out, title=title)
    print(f"wrote {out}")


def features(rows, shapes=("tr_reg_080", "tr_reg_085", "tr_reg_090", "tr_reg_095")):
    import numpy as np

    from geofmap import viz
    from geofmap_learn.evaluate import extract_features
    from geofmap_learn.training import ShapeStore, load_model, open_dataset

    for name in rows:
        ckpt = RUNS / name / "checkpoint.pt"
        if not ckpt.is_file():
            print(f"skip {name}: no {ckpt}")
            continue
        model, cfg = load_model(ckpt)
        ds = open_dataset(cfg)
        store = ShapeStore(ds, shapes, cfg, cache_dir=RUNS / "cache")
        feats = [extract_features(model, store.network_input(s), store.ops[s]).double().numpy() for s in shapes]
        # the channel that varies most over the shapes (a flat channel says nothing)
        channel = int(np.argmax(np.mean([f.std(axis=0) for f in feats], axis=0)))
        out = IMG / f"feature_{name}.png"
        viz.render_scalar_fields([ds.mesh(s) for s in shapes], [f[:, channel] for f in feats], out,
                                 titles=[f"{s} ch {channel}" for s in shapes])
        print(f"wrote {out}")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("what", choices=("curves", "features"))
    p.add_argument("--rows", nargs="+")
    p.add_argument("--out", default="curves_fm_nn.png", help="curves: the file name under docs/img")
    p.add_argument("--title", default="FAUST_r test: FM vs NN", help="curves: the plot title")
    a = p.parse_args(argv)
    if a.what == "curves":
        curves(a.rows or DEFAULT_CURVES, a.out, a.title)
    else:
        features(a.rows or DEFAULT_FEATURES)


if __name__ == "__main__":
    main()
