"""Figures of docs/results.md from the experiments' results and checkpoints.

    python experiments/figures.py curves   [--rows A B ...] [--out NAME.png] [--title T]   # FM vs NN error curves
    python experiments/figures.py features [--rows A B ...]   # one learned feature on 4 shapes (Fig. S3 idea)
    python experiments/figures.py smoothing [--rows A ...] [--layer I]   # inner layer I before / after its smoothing

Curves are read from ``experiments/results/ROW.json`` (``curves``); feature pictures
evaluate the checkpoints of ``experiments/runs/ROW/`` on four FAUST_r test shapes and
render the feature channel with the largest variance across them (same colour scale on
every shape). ``smoothing`` records the inner layer ``I`` of a smoothed row's extractor
(:func:`geofmap_learn.models.layer_outputs`) on two test shapes and renders its channel of
largest variance before and after the as-smooth-as-possible step, with the ratio of its
Dirichlet energy after to before (``f^T L f / f^T M f`` on the cotan Laplacian of the mesh).
Checkpoints are read as ``run.py`` reads them (a parked run is unparked first). Pictures go
to ``docs/img/`` (PNG, written atomically).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from run import RESULTS, ROWS, has_checkpoint, load_row, store_for  # noqa: E402

IMG = Path(__file__).resolve().parents[1] / "docs" / "img"
DEFAULT_CURVES = ["faust_unsup_dfn_wks_feature", "faust_unsup_dgcnn_vanilla", "faust_unsup_dgcnn_ours",
                  "faust_unsup_dgcnn_ours_val"]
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


def curve_table(rows, at) -> str:
    """The fractions of points under each threshold of ``at`` (linear interpolation of the
    stored curves, whose grid is 0.001), FM and NN, one line per row: the numbers a reader
    quotes from the curves figure. Rows without a result or curves are left out."""
    import numpy as np

    if not at or any(not 0 <= t <= 0.25 for t in at):
        raise SystemExit(f"--at takes thresholds in [0, 0.25] (the curves' range), got {at}")
    head = "| row | " + " | ".join(f"FM / NN under {t:g}" for t in at) + " |"
    lines = [head, "|---|" + "---|" * len(at)]
    for name in rows:
        path = RESULTS / f"{name}.json"
        c = json.loads(path.read_text()).get("curves") if path.is_file() else None
        if not c:
            continue
        cells = [f"{100 * np.interp(t, c['thresholds'], c['fm']):.1f} % / "
                 f"{100 * np.interp(t, c['thresholds'], c['nn']):.1f} %" for t in at]
        lines.append(f"| `{name}` | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def features(rows, shapes=("tr_reg_080", "tr_reg_085", "tr_reg_090", "tr_reg_095")):
    import numpy as np

    from geofmap import viz
    from geofmap_learn.evaluate import extract_features
    from geofmap_learn.training import open_dataset

    for name in rows:
        loaded = _load(name)
        if loaded is None:
            continue
        model, cfg = loaded
        ds = open_dataset(cfg)
        store = store_for(ds, [shapes], cfg)
        feats = [extract_features(model, store.network_input(s), store.ops[s]).double().numpy() for s in shapes]
        # the channel that varies most over the shapes (a flat channel says nothing)
        channel = int(np.argmax(np.mean([f.std(axis=0) for f in feats], axis=0)))
        out = IMG / f"feature_{name}.png"
        viz.render_scalar_fields([ds.mesh(s) for s in shapes], [f[:, channel] for f in feats], out,
                                 titles=[f"{s} ch {channel}" for s in shapes])
        print(f"wrote {out}")


def _load(name):
    """``(model, config)`` of a row's last checkpoint, or ``None`` (said) where it has none."""
    if not has_checkpoint(name):
        print(f"skip {name}: no checkpoint, in its run folder or parked")
        return None
    _, model, cfg = load_row(name)
    return model, cfg


def dirichlet_ratio(mesh, before, after) -> float:
    """``E(after) / E(before)`` with ``E(f) = f^T L f / f^T M f`` (cotan Laplacian, lumped
    mass, each function centred by its mean first)."""
    import numpy as np

    from geofmap.laplacian import laplacian_and_mass

    L, M = laplacian_and_mass(mesh)
    m = M.diagonal()

    def energy(f):
        f = np.asarray(f, dtype=float)
        f = f - (m @ f) / m.sum()
        return float(f @ (L @ f)) / float(f @ (m * f))

    return energy(after) / energy(before)


def smoothing(rows, layer=0, shapes=("tr_reg_080", "tr_reg_085")):
    import numpy as np

    from geofmap import viz
    from geofmap_learn.evaluate import evaluating
    from geofmap_learn.models import Smoothed, layer_outputs
    from geofmap_learn.training import open_dataset

    for name in rows:
        loaded = _load(name)
        if loaded is None:
            continue
        model, cfg = loaded
        if not isinstance(model.extractor, Smoothed):
            print(f"skip {name}: its extractor is not smoothed")
            continue
        n_layers = model.extractor.extractor.n_hooks
        if not 0 <= layer < n_layers:
            raise SystemExit(f"--layer must lie in [0, {n_layers - 1}] for {name}, got {layer}")
        ds = open_dataset(cfg)
        store = store_for(ds, [shapes], cfg)
        recorded = []
        with evaluating(model):
            for s in shapes:
                layers, _ = layer_outputs(model.extractor, store.network_input(s), store.ops[s])
                recorded.append(tuple(t.double().numpy() for t in layers[layer]))
        channel = int(np.argmax(np.mean([b.std(axis=0) for b, _ in recorded], axis=0)))
        meshes, values, titles = [], [], []
        for s, (b, a) in zip(shapes, recorded):
            mesh = ds.mesh(s)
            ratio = dirichlet_ratio(mesh, b[:, channel], a[:, channel])
            meshes += [mesh, mesh]
            values += [b[:, channel], a[:, channel]]
            titles += [f"{s} before", f"{s} after (energy x{ratio:.2f})"]
            print(f"{name} layer {layer} channel {channel} {s}: Dirichlet energy after / before {ratio:.3f}")
        out = IMG / f"smoothing_{name}_layer{layer}.png"
        viz.render_scalar_fields(meshes, values, out, titles=titles)
        print(f"wrote {out}")


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("what", choices=("curves", "features", "smoothing"))
    p.add_argument("--rows", nargs="+")
    p.add_argument("--out", default="curves_fm_nn.png", help="curves: the file name under docs/img")
    p.add_argument("--title", default="FAUST_r test: FM vs NN", help="curves: the plot title")
    p.add_argument("--at", type=float, nargs="+",
                   help="curves: also print the fractions of points under these thresholds")
    p.add_argument("--layer", type=int, default=0, help="smoothing: the inner layer (0 = the first)")
    a = p.parse_args(argv)
    if a.what == "curves":
        curves(a.rows or DEFAULT_CURVES, a.out, a.title)
        if a.at:
            print(curve_table(a.rows or DEFAULT_CURVES, a.at))
    elif a.what == "features":
        features(a.rows or DEFAULT_FEATURES)
    else:
        smoothing(a.rows or ["faust_unsup_dgcnn_ours"], a.layer)


if __name__ == "__main__":
    main()
