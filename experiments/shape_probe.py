"""Where a row's maps send the points of chosen shapes: a probe of failures that gather on a few shapes.

For every pair of a split that has one of the given shapes (``--shapes``), the FM and NN maps of
the row's model are read as :func:`geofmap_learn.evaluate.evaluate_model` reads them (``p2p_21``,
for each vertex of shape 2 one of shape 1, at the ground-truth points), and for both maps this
prints:

* the error (x100), the evaluation's;
* along each axis of shape 1's own frame, the Pearson correlation between the coordinate of each
  predicted point and that of its true point on shape 1. The frame (:func:`body_frame`): ``up``,
  the vertical (y in these datasets); in the horizontal plane, ``long``, the axis of largest
  spread (head to tail for a quadruped), and ``across``, the axis at right angles to it (left to
  right). +1 is a map that keeps the order along the axis, -1 one that reverses it (a front-back
  flip on ``long``, a left-right swap on ``across``), 0 one that keeps no order;
* the shares of the points sent to the true point's quadrant of the horizontal plane, to the
  quadrant mirrored front to back, left to right, or to the opposite one (a half turn about the
  vertical; :func:`quadrant_shares`), and the shares on the wrong half along ``long`` and along
  ``across`` (stored for both maps, printed for FM);
* what the training objective says (:data:`OBJECTIVE`, no geodesics): the row's own training
  loss of the pair, and eq. 8 of the hard NN maps' fmaps against eq. 8 of the ground truth's.
  A failed pair whose maps score as well as the truth is a failure the loss cannot see.

Means over the pairs with one of the shapes, split by whether it is shape 1 (the errors and
the frame are shape 1's) or shape 2, and over the pairs of two of them. ``--summary JSON``
reprints the means of a written file from its pairs; ``--table JSON...`` prints the markdown
table of written files that docs/results.md quotes.

The SMAL_r question behind it: the WKS rows fail on every pair of a hippo with another species
and read 3.0 on the pair of the two test hippos. Is that a flip (a map that is right up to a
symmetry), or no map at all? And does it happen on the training hippos too (``--split train``)?
The answers, with the commands: docs/results.md, "Where the hippo maps go".

Usage (from the repository root)::

    python experiments/shape_probe.py smal_unsup_dfn_wks_feature_pw1 --shapes hippo_alpha hippos
    python experiments/shape_probe.py smal_unsup_dfn_wks_feature_pw1 --split train \\
        --shapes Hippo_for_Nat hippo5 hippo_alpha_mouthopen2 hippo_walking --threads 1

and writes ``experiments/results/shape_probe_ROW_SPLIT_SHAPES.json`` (``SHAPES``: the shapes
joined by ``+``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from run import RESULTS, check_table_files, load_row, store_for, write_json  # noqa: E402

AXES = ("long", "across", "up")
MAPS = ("fm", "nn")


def body_frame(vertices, up: int = 1) -> np.ndarray:
    """``(3, 3)`` rows: the unit axes ``long``, ``across`` and ``up`` of a shape (module
    docstring). ``up`` is the coordinate axis of the vertical; ``long`` is the principal axis of
    the vertices' horizontal coordinates, ``across`` the horizontal axis at right angles to it.
    The signs are arbitrary: the probe compares two points of one shape along the same axis."""
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] < 3:
        raise ValueError(f"`vertices` must be (n, 3) with n >= 3, got shape {v.shape}")
    if up not in (0, 1, 2):
        raise ValueError(f"`up` must be 0, 1 or 2, got {up!r}")
    flat = [i for i in range(3) if i != up]
    h = v[:, flat] - v[:, flat].mean(0)
    _, vecs = np.linalg.eigh(h.T @ h)  # ascending: the last is the axis of largest spread
    frame = np.zeros((3, 3))
    frame[0, flat], frame[1, flat] = vecs[:, 1], vecs[:, 0]
    frame[2, up] = 1.0
    return frame


def _point_pairs(vertices, predicted, truth, frame):
    """The inputs of :func:`axis_correlations` and :func:`quadrant_shares` as arrays, checked;
    ``frame`` defaults to :func:`body_frame`."""
    v = np.asarray(vertices, dtype=np.float64)
    predicted, truth = np.asarray(predicted), np.asarray(truth)
    if predicted.shape != truth.shape or predicted.ndim != 1:
        raise ValueError(f"`predicted` and `truth` must be (m,) of one shape, got {predicted.shape} and "
                         f"{truth.shape}")
    frame = body_frame(v) if frame is None else np.asarray(frame, dtype=np.float64)
    return v, predicted, truth, frame


def axis_correlations(vertices, predicted, truth, frame=None) -> dict:
    """Per axis of ``frame`` (default :func:`body_frame`), the Pearson correlation between the
    coordinates of ``vertices[predicted]`` and ``vertices[truth]`` (``predicted``, ``truth``:
    ``(m,)`` int vertex indices of one shape, point for point). NaN on an axis where either set
    of coordinates is constant (a map onto one point has no order)."""
    v, predicted, truth, frame = _point_pairs(vertices, predicted, truth, frame)
    a, b = v[predicted] @ frame.T, v[truth] @ frame.T
    out = {}
    for i, axis in enumerate(AXES):
        if np.ptp(a[:, i]) == 0 or np.ptp(b[:, i]) == 0:  # constant: no order to compare
            out[axis] = float("nan")
            continue
        x, y = a[:, i] - a[:, i].mean(), b[:, i] - b[:, i].mean()
        out[axis] = float(x @ y / np.sqrt((x @ x) * (y @ y)))
    return out


def quadrant_shares(vertices, predicted, truth, frame=None) -> dict:
    """The share of the points whose predicted point lies in the same horizontal quadrant of
    shape 1 as the true point (``same``), in the quadrant mirrored front to back (``long``:
    the other side of the centre along ``long``, the same side along ``across``), mirrored left
    to right (``across``), or in the opposite quadrant (``turned``: both sides changed, as a
    half turn about the vertical would). The quadrants are the signs of the coordinates along
    ``long`` and ``across`` of :func:`body_frame` (or ``frame``) about the vertices' centroid;
    a map that keeps no order scores about a quarter on each."""
    v, predicted, truth, frame = _point_pairs(vertices, predicted, truth, frame)
    side = ((v - v.mean(0)) @ frame[:2].T) >= 0  # (n, 2): the side along long, across
    flip = side[predicted] != side[truth]
    return {"same": float(np.mean(~flip[:, 0] & ~flip[:, 1])), "long": float(np.mean(flip[:, 0] & ~flip[:, 1])),
            "across": float(np.mean(~flip[:, 0] & flip[:, 1])), "turned": float(np.mean(flip[:, 0] & flip[:, 1]))}


QUADRANTS = ("same", "long", "across", "turned")
#: every number of a pair's row: the errors, the correlations, the quadrant shares, and the
#: shares of the points on the wrong half along ``long`` (``long`` + ``turned``) and along
#: ``across`` (``across`` + ``turned``)
#: what the training objective says about the pair (no geodesics): ``loss``, the row's own
#: training loss of the pair (:func:`geofmap_learn.training.pair_losses`, the model in eval
#: mode); ``eq8_nn`` and ``eq8_truth``, eq. 8 (bijectivity + orthogonality) of the fmaps of the
#: hard NN maps in both directions and of the ground truth, both read from point maps alike
OBJECTIVE = ("loss", "eq8_nn", "eq8_truth")
STORED = (tuple(f"{m}_error" for m in MAPS) + tuple(f"{m}_r_{ax}" for m in MAPS for ax in AXES)
          + tuple(f"{m}_q_{q}" for m in MAPS for q in QUADRANTS)
          + tuple(f"{m}_wrong_{ax}" for m in MAPS for ax in AXES[:2]) + OBJECTIVE)
#: the columns printed, with their headers
COLUMNS = {"fm_error": "FM err", "nn_error": "NN err", "fm_r_long": "r long", "fm_r_across": "r across",
           "fm_r_up": "r up", "fm_q_same": "same q", "fm_wrong_long": "off long", "fm_wrong_across": "off acr",
           "loss": "loss", "eq8_nn": "eq8 NN", "eq8_truth": "eq8 GT"}


def with_wrong_halves(row: dict) -> dict:
    """``row`` with its ``{map}_wrong_{long,across}`` shares, from its quadrant shares."""
    out = dict(row)
    for m in MAPS:
        out[f"{m}_wrong_long"] = row[f"{m}_q_long"] + row[f"{m}_q_turned"]
        out[f"{m}_wrong_across"] = row[f"{m}_q_across"] + row[f"{m}_q_turned"]
    return out


GROUPS = ("with one", "with one, it as shape 1", "with one, it as shape 2", "between")


def summarise(rows, shapes) -> list:
    """Means of :data:`STORED` over the pairs with one of ``shapes`` (all of them; those where it
    is shape 1, on which the errors are measured; those where it is shape 2) and over the pairs
    of two of them (``between``); NaN for an empty group."""
    shapes = set(shapes)
    keep = {"with one": lambda r: r["probed"] == 1,
            "with one, it as shape 1": lambda r: r["probed"] == 1 and r["shape1"] in shapes,
            "with one, it as shape 2": lambda r: r["probed"] == 1 and r["shape1"] not in shapes,
            "between": lambda r: r["probed"] == 2}
    out = []
    for label in GROUPS:
        sel = [with_wrong_halves(r) for r in rows if keep[label](r)]
        out.append({"pairs": label, "n_pairs": len(sel),
                    **{c: float(np.nanmean([r[c] for r in sel])) if sel else float("nan") for c in STORED}})
    return out


#: the columns of :func:`markdown_table`: summary keys and headers
TABLE_COLUMNS = {"fm_r_long": "r long", "fm_r_across": "r across", "fm_r_up": "r up", "fm_q_same": "same q",
                 "fm_wrong_long": "off long", "fm_wrong_across": "off acr", "loss": "loss", "eq8_nn": "eq8 NN",
                 "eq8_truth": "eq8 GT"}


def markdown_table(paths) -> str:
    """A markdown table of written probe files: per file, its groups ``with one`` and
    ``between`` that have pairs, the means recomputed from the file's pairs
    (:func:`summarise`; FM / NN errors and :data:`TABLE_COLUMNS`, two decimals)."""
    head = ("| probe file (`experiments/results/`) | pairs | n | FM / NN | "
            + " | ".join(TABLE_COLUMNS.values()) + " |")
    lines = [head, "|" + "---|" * (4 + len(TABLE_COLUMNS))]
    for path in paths:
        path = Path(path)
        res = json.loads(path.read_text())
        for g in summarise(res["pairs"], res["shapes"]):
            if g["pairs"] not in ("with one", "between") or not g["n_pairs"]:
                continue
            cells = [f"{g[c]:.2f}" for c in TABLE_COLUMNS]
            lines.append(f"| `{path.name}` | {g['pairs']} | {g['n_pairs']} | {g['fm_error']:.2f} / "
                         f"{g['nn_error']:.2f} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def print_summary(summary) -> None:
    for g in summary:
        print(f"{'mean, ' + g['pairs']:>40s} {g['n_pairs']:>20d} " + " ".join(f"{g[c]:8.2f}" for c in COLUMNS))


def probe(name: str, shapes, split: str = "test") -> dict:
    """The rows of the module docstring for the pairs of ``split`` with a shape in ``shapes``,
    and their means (:func:`summarise`)."""
    import torch

    from geofmap import conversion
    from geofmap.evaluation import geodesic_errors
    from geofmap_learn import functional as Fm
    from geofmap_learn.evaluate import core_basis, descriptors, evaluating
    from geofmap_learn.training import open_dataset, pair_losses, supervised_pair_config

    shapes = list(dict.fromkeys(shapes))
    if not shapes:
        raise SystemExit("--shapes: give at least one shape")
    state, model, saved = load_row(name)
    ds = open_dataset(saved)
    all_pairs = ds.pairs(split, "unordered")
    names = {n for p in all_pairs for n in p}
    missing = [s for s in shapes if s not in names]
    if missing:
        raise SystemExit(f"--shapes: {missing} not among the {split} shapes of {name} ({saved.dataset})")
    pairs = [p for p in all_pairs if p[0] in shapes or p[1] in shapes]
    store = store_for(ds, pairs, saved)
    feats, bases, descr, rows = {}, {}, {}, []
    sup_cfg, supervised = supervised_pair_config(saved), saved.supervised_shapes_set
    with evaluating(model):
        for n1, n2 in pairs:
            t0 = time.perf_counter()
            for n in (n1, n2):
                if n not in feats:
                    feats[n] = model.features(store.network_input(n), store.ops[n])
                    bases[n], descr[n] = core_basis(store.ops[n], model.k), descriptors(model, feats[n])
            o1, o2 = store.ops[n1], store.ops[n2]
            t12, t21 = model.fmaps(feats[n1], feats[n2], o1, o2)  # the fmap layer's fmap_12, fmap_21
            p12, p21 = model.proper_fmaps(feats[n1], feats[n2], t12, t21, o1, o2)
            gt = (store.gt_fmap(n1, n2, model.k), store.gt_fmap(n2, n1, model.k))  # fmap_12, fmap_21
            pair_cfg = sup_cfg if n1 in supervised or n2 in supervised else saved  # as train() chose it
            loss = pair_losses({"fmap_12": t12, "fmap_21": t21, "fmap_12_proper": p12, "fmap_21_proper": p21},
                               pair_cfg, gt=gt, evals=(o1.evals, o2.evals))["loss"]
            c12 = t12.double().cpu().numpy()
            p2p_21 = {"fm": conversion.fmap_to_p2p(c12, bases[n1], bases[n2]),
                      "nn": conversion.features_to_p2p(descr[n1], descr[n2])}
            v1, v2 = store.vts[n1], store.vts[n2]
            phi1, phi2 = o1.evecs[:, :model.k], o2.evecs[:, :model.k]
            nn21 = torch.as_tensor(p2p_21["nn"])  # (n2,) into shape 1
            nn12 = torch.as_tensor(conversion.features_to_p2p(descr[n2], descr[n1]))  # (n1,) into shape 2
            objective = {"loss": float(loss),
                         "eq8_nn": float(Fm.unsupervised_loss(Fm.gt_fmap(nn21[v2], v2, phi1, phi2),
                                                              Fm.gt_fmap(nn12[v1], v1, phi2, phi1))),
                         "eq8_truth": float(Fm.unsupervised_loss(*gt))}
            mesh1 = ds.mesh(n1)
            vts1, vts2 = ds.ground_truth(n1, n2)
            preds = np.stack([p2p_21[m][vts2] for m in MAPS])
            errors = geodesic_errors(mesh1, preds, vts1)
            frame = body_frame(mesh1.vertices)
            row = {"shape1": n1, "shape2": n2, "probed": sum(n in shapes for n in (n1, n2))}
            for m, pred, err in zip(MAPS, preds, errors):
                row[f"{m}_error"] = 100 * float(np.mean(err))
                for ax, r in axis_correlations(mesh1.vertices, pred, vts1, frame).items():
                    row[f"{m}_r_{ax}"] = r
                for q, share in quadrant_shares(mesh1.vertices, pred, vts1, frame).items():
                    row[f"{m}_q_{q}"] = share
            row = {**with_wrong_halves(row), **objective}
            row["seconds"] = time.perf_counter() - t0
            rows.append(row)
            print(f"{n1:>40s} {n2:>20s} " + " ".join(f"{row[c]:8.2f}" for c in COLUMNS), flush=True)
    summary = summarise(rows, shapes)
    return {"row": name, "step": int(state["step"]), "dataset": saved.dataset, "split": split,
            "shapes": shapes, "eval_threads": torch.get_num_threads(), "pairs": rows, "summary": summary,
            "command": f"python experiments/shape_probe.py {name} --split {split} --shapes {' '.join(shapes)} "
                       f"--threads 1"}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("row", nargs="?")
    p.add_argument("--shapes", nargs="+")
    p.add_argument("--split", default="test", choices=("test", "train"))
    p.add_argument("--threads", type=int, default=0)
    p.add_argument("--summary", metavar="JSON", help="print (and write back) the means of a written probe file, "
                                                     "recomputed from its pairs, without the model")
    p.add_argument("--table", nargs="+", metavar="JSON", help="print the markdown table of written probe files "
                                                              "(docs/results.md quotes it)")
    a = p.parse_args(argv)
    if a.threads < 0:
        p.error(f"--threads must be >= 0, got {a.threads}")
    if a.table:
        check_table_files(p, a.table, row=a.row, **{"--shapes": a.shapes, "--summary": a.summary})
        print(markdown_table(a.table))
        return 0

    if a.summary:
        if a.row or a.shapes:
            p.error("--summary reads a written file: give no row and no --shapes")
        path = Path(a.summary)
        if not path.is_file():
            p.error(f"--summary: no file {path}")
        res = json.loads(path.read_text())
        res["summary"] = summarise(res["pairs"], res["shapes"])
        print(f"{res['row']} ({res['split']}, {' '.join(res['shapes'])}) " + " ".join(f"{h:>8s}" for h in COLUMNS.values()))
        print_summary(res["summary"])
        write_json(path, res)
        return 0
    if not a.row or not a.shapes:
        p.error("give a row and --shapes (or --summary JSON)")
    if a.threads:
        import torch

        torch.set_num_threads(a.threads)
    print(f"{'shape1':>40s} {'shape2':>20s} " + " ".join(f"{h:>8s}" for h in COLUMNS.values()))
    res = probe(a.row, a.shapes, a.split)
    print_summary(res["summary"])
    out = RESULTS / f"shape_probe_{a.row}_{a.split}_{'+'.join(res['shapes'])}.json"
    write_json(out, res)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
