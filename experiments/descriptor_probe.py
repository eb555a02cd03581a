"""Why the SMAL_r hippos fail: their spectra, and what the WKS input alone says about their pairs.

The WKS rows of SMAL_r fail on every pair of a hippo with another species, test and training
pairs alike, and map hippo to hippo well (docs/results.md, "Where the hippo maps go"). This probe
looks at the network's input, no network involved:

* ``--spectrum``: per shape of the dataset (training and test shapes), the eigenvalues of the
  unit-area shape (the datasets' meshes are scaled to unit area) ``lambda_1``, ``lambda_2``, their
  ratio, ``lambda_max`` (the last of the ``n_eig`` the rows use) and ``log(lambda_max /
  lambda_1)``: the span of the log-energies over which :func:`geofmap.spectral.wks` spreads its
  energies on each shape, and so the span that each WKS channel's energy is relative to.
* per pair of a split (the default): the WKS descriptors (128 energies, the rows' input) on two
  energy grids, ``shape``, each shape's own (:func:`geofmap.spectral.wks`'s default, what the rows
  feed the network), and ``shared``, one grid for every shape (:func:`shared_energies`: the same
  rule over the log-eigenvalues of all the dataset's shapes pooled), so that a channel is one
  energy on every shape. For each grid: the error (x100) of the nearest-neighbour map in
  descriptor space (each column scaled to unit M-norm on its shape), and the median rank of the
  true point among shape 1's vertices by descriptor distance, in percent of shape 1's vertices
  (0: the nearest; 50: no better than chance), over the ground-truth points.

Means over the pairs with one of ``--shapes``, the pairs of two of them, the others, and the
others whose input is as poor as on a pair with one of the shapes (a truth rank on the per-shape
grid at least the lowest of those pairs'). Two questions: were the hippos' input alone what fails
them, the other pairs with input as poor would fail too (the row's FM / NN beside say whether
they do); were the per-shape grid what sets the hippos apart, their pairs would read worse than
the others on ``shape`` and close to them on ``shared``.

Usage (from the repository root)::

    python experiments/descriptor_probe.py smal_unsup_dfn_wks_feature_pw1 --spectrum \\
        --shapes Hippo_for_Nat hippo5 hippo_alpha hippo_alpha_mouthopen2 hippo_walking hippos
    python experiments/descriptor_probe.py smal_unsup_dfn_wks_feature_pw1 \\
        --shapes hippo_alpha hippos --threads 1

The row names the dataset and the operators (its config; its model is not used); where the row
has been evaluated on the split (``experiments/results/ROW.json``), its FM / NN errors of each
pair are stored beside. The pair probe writes
``experiments/results/descriptor_probe_ROW_SPLIT_SHAPES.json``, the spectrum
``experiments/results/descriptor_probe_ROW_spectrum_SHAPES.json`` (``SHAPES``: the shapes joined
by ``+``, ``all`` without), and both print their markdown table (``--table JSON...`` prints it
again from the files).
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

from run import RESULTS, check_table_files, config_for, store_for, write_json  # noqa: E402

GRIDS = ("shape", "shared")
GROUPS = ("with one", "between", "others", "others, input as poor")
#: the rows' WKS channels (geofmap_learn.models.input_features' default)
N_ENERGIES = 128


def shared_energies(evals_list, n_energies: int = N_ENERGIES):
    """``(energies, sigma)``: :func:`geofmap.spectral.wks`'s default grid (evenly spaced in
    ``[e_min + 2 sigma, e_max - 2 sigma]``, ``sigma = 7 (e_max - e_min) / n_energies``) over the
    log of the positive eigenvalues of all the given spectra pooled."""
    logs = [np.log(np.asarray(ev, dtype=np.float64)[np.asarray(ev) > 1e-8]) for ev in evals_list]
    if not logs or any(v.size == 0 for v in logs):
        raise ValueError("`evals_list` must hold spectra with positive eigenvalues")
    e_min, e_max = min(v[0] for v in logs), max(v[-1] for v in logs)
    sigma = 7.0 * (e_max - e_min) / n_energies
    return np.linspace(e_min + 2 * sigma, e_max - 2 * sigma, n_energies), sigma


def truth_ranks(descr1, descr2, vts1, vts2, chunk: int = 1024) -> np.ndarray:
    """Per ground-truth point ``i``: the share (percent) of shape 1's vertices nearer to
    ``descr2[vts2[i]]`` in descriptor space than the true point ``descr1[vts1[i]]`` is."""
    d1, d2 = np.asarray(descr1, dtype=np.float64), np.asarray(descr2, dtype=np.float64)
    vts1, vts2 = np.asarray(vts1), np.asarray(vts2)
    if vts1.shape != vts2.shape:
        raise ValueError(f"`vts1` and `vts2` must have the same shape, got {vts1.shape} and {vts2.shape}")
    sq1 = np.einsum("ij,ij->i", d1, d1)
    out = np.empty(vts1.size)
    for s in range(0, vts1.size, chunk):
        q = d2[vts2[s:s + chunk]]
        dist = sq1[None, :] - 2 * q @ d1.T  # the squared distance less |q|^2, the same for a row
        true = dist[np.arange(q.shape[0]), vts1[s:s + chunk]]
        out[s:s + chunk] = 100.0 * (dist < true[:, None]).sum(1) / d1.shape[0]
    return out


SPECTRUM_KEYS = {"lambda_1": "lambda_1", "lambda_2": "lambda_2", "ratio_21": "lambda_2 / lambda_1",
                 "lambda_max": "lambda_max", "log_span": "log(lambda_max / lambda_1)"}


def spectrum(name: str, shapes=()) -> dict:
    """The ``--spectrum`` rows of every shape of the row's dataset (split ``all``), and per
    group (``shapes`` / the others) the range of each column."""
    from geofmap_learn.training import open_dataset

    cfg = config_for(name)
    ds = open_dataset(cfg)
    names = sorted(ds.split("all"))
    shapes = list(dict.fromkeys(shapes))
    missing = [s for s in shapes if s not in names]
    if missing:
        raise SystemExit(f"--shapes: {missing} not among the shapes of {name} ({cfg.dataset})")
    test = set(ds.split("test"))
    store = store_for(ds, [(n,) for n in names], cfg)
    rows = []
    for n in names:
        ops = store.ops[n]
        lam = ops.evals.double().cpu().numpy()
        pos = lam[lam > 1e-8]
        rows.append({"shape": n, "split": "test" if n in test else "train", "probed": n in shapes,
                     "area": float(ops.mass.double().sum()), "lambda_1": float(pos[0]), "lambda_2": float(pos[1]),
                     "ratio_21": float(pos[1] / pos[0]), "lambda_max": float(pos[-1]),
                     "log_span": float(np.log(pos[-1] / pos[0]))})
    summary = []
    for label, probed in (("the shapes", True), ("the others", False)):
        sel = [r for r in rows if r["probed"] == probed]
        summary.append({"shapes": label, "n_shapes": len(sel),
                        **{k: [min(r[k] for r in sel), max(r[k] for r in sel)] if sel else None
                           for k in SPECTRUM_KEYS}})
    return {"row": name, "dataset": cfg.dataset, "n_eig": cfg.n_eig, "shapes": shapes, "spectra": rows,
            "summary": summary, "command": f"python experiments/descriptor_probe.py {name} --spectrum"
                                           + (f" --shapes {' '.join(shapes)}" if shapes else "")}


def group_of(n1, n2, shapes) -> str:
    """The stored group of a pair: ``with one`` of ``shapes``, ``between`` two, or ``others``."""
    k = (n1 in shapes) + (n2 in shapes)
    return GROUPS[{1: 0, 2: 1, 0: 2}[k]]


def summarise(rows) -> list:
    """Per group (:data:`GROUPS`): the number of pairs and the mean of each stored column over
    the pairs that have it (NaN where none has: the row's errors of pairs it was not evaluated on).
    ``others, input as poor``: the other pairs whose median truth rank on the per-shape grid is
    at least the lowest of the pairs ``with one`` (input as far from the truth as on one of them)."""
    cols = list(dict.fromkeys(c for r in rows for c in r if c.endswith(("_error", "_rank"))))
    floor = min((r["shape_rank"] for r in rows if r["group"] == "with one"), default=np.inf)
    keep = {g: (lambda r, g=g: r["group"] == g) for g in GROUPS[:3]}
    keep["others, input as poor"] = lambda r: r["group"] == "others" and r["shape_rank"] >= floor
    out = []
    for g in GROUPS:
        sel = [r for r in rows if keep[g](r)]
        out.append({"pairs": g, "n_pairs": len(sel),
                    **{c: float(np.mean([r[c] for r in sel if c in r])) if any(c in r for r in sel)
                       else float("nan") for c in cols}})
    return out


def probe(name: str, shapes, split: str = "test") -> dict:
    """The pair rows of the module docstring for every pair of ``split``, and their means."""
    from geofmap import conversion, spectral
    from geofmap.evaluation import geodesic_errors
    from geofmap_learn.operators import core_basis
    from geofmap_learn.training import open_dataset

    cfg = config_for(name)
    ds = open_dataset(cfg)
    pairs = ds.pairs(split, "unordered")
    names = sorted({n for p in pairs for n in p})
    shapes = list(dict.fromkeys(shapes or ()))
    missing = [s for s in shapes if s not in names]
    if missing:
        raise SystemExit(f"--shapes: {missing} not among the {split} shapes of {name} ({cfg.dataset})")
    store = store_for(ds, pairs, cfg)
    bases = {n: core_basis(store.ops[n]) for n in names}
    energies, sigma = shared_energies([bases[n].evals for n in names])
    descr = {}
    for n in names:
        b = bases[n]
        descr[n] = {"shape": spectral.normalize_descriptors(spectral.wks(b, n_energies=N_ENERGIES), b),
                    "shared": spectral.normalize_descriptors(spectral.wks(b, energies, sigma=sigma), b)}
    model = {}
    evaluated = RESULTS / f"{name}.json"  # run.py eval ROW: the same pairs, the same order of shapes
    if evaluated.is_file():
        res = json.loads(evaluated.read_text())
        if res["meta"].get("split", split) == split:
            model = {(r["shape1"], r["shape2"]): (r["fm_error"], r["nn_error"]) for r in res["pairs"]}
    rows = []
    for n1, n2 in pairs:
        t0 = time.perf_counter()
        vts1, vts2 = ds.ground_truth(n1, n2)
        # each grid's p2p_21 (n2,) into shape 1, read at shape 2's ground-truth points
        preds = np.stack([conversion.features_to_p2p(descr[n1][g], descr[n2][g])[vts2] for g in GRIDS])
        errors = geodesic_errors(ds.mesh(n1), preds, vts1)
        row = {"shape1": n1, "shape2": n2, "group": group_of(n1, n2, set(shapes))}
        for g, err in zip(GRIDS, errors):
            row[f"{g}_error"] = 100 * float(np.mean(err))
            row[f"{g}_rank"] = float(np.median(truth_ranks(descr[n1][g], descr[n2][g], vts1, vts2)))
        if (n1, n2) in model:  # the row's own evaluated errors, to set beside its input's
            row["model_fm_error"], row["model_nn_error"] = model[n1, n2]
        row["seconds"] = time.perf_counter() - t0
        rows.append(row)
        print(f"{n1:>40s} {n2:>32s} {row['group']:>9s} " + " ".join(
            f"{row[f'{g}_{c}']:10.2f}" for g in GRIDS for c in ("error", "rank")), flush=True)
    return {"row": name, "dataset": cfg.dataset, "split": split, "shapes": shapes, "n_energies": N_ENERGIES,
            "shared_energies": [float(energies[0]), float(energies[-1])], "shared_sigma": float(sigma),
            "pairs": rows, "summary": summarise(rows),
            "command": f"python experiments/descriptor_probe.py {name} --split {split}"
                       + (f" --shapes {' '.join(shapes)}" if shapes else "") + " --threads 1"}


#: the pair table's columns: (header, the two stored columns)
PAIR_COLUMNS = (("WKS NN error / truth rank, each shape's grid", ("shape_error", "shape_rank")),
                ("WKS NN error / truth rank, shared grid", ("shared_error", "shared_rank")),
                ("the row's FM / NN", ("model_fm_error", "model_nn_error")))


def markdown_table(path) -> str:
    """The markdown table of a written probe file (docs/results.md quotes it): a spectrum file's
    ranges per group, or a pair file's means per group recomputed from its pairs."""
    res = json.loads(Path(path).read_text())
    if "spectra" in res:
        lines = ["| shapes | n | " + " | ".join(SPECTRUM_KEYS.values()) + " |", "|---|---|" + "---|" * len(SPECTRUM_KEYS)]
        for g in res["summary"]:
            if g["n_shapes"]:
                lines.append(f"| {g['shapes']} | {g['n_shapes']} | "
                             + " | ".join(f"{g[k][0]:.2f}-{g[k][1]:.2f}" for k in SPECTRUM_KEYS) + " |")
        return "\n".join(lines)
    lines = ["| pairs | n | " + " | ".join(h for h, _ in PAIR_COLUMNS) + " |", "|---|---|" + "---|" * len(PAIR_COLUMNS)]
    for g in summarise(res["pairs"]):
        if g["n_pairs"]:
            cells = [" / ".join(f"{g[c]:.2f}" for c in cols) if all(np.isfinite(g.get(c, np.nan)) for c in cols)
                     else "-"
                     for _, cols in PAIR_COLUMNS]
            lines.append(f"| {g['pairs']} | {g['n_pairs']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("row", nargs="?")
    p.add_argument("--shapes", nargs="+", default=[], help="the shapes whose pairs (or spectra) are set apart")
    p.add_argument("--split", default="test", choices=("test", "train"))
    p.add_argument("--spectrum", action="store_true", help="the spectra of all the dataset's shapes")
    p.add_argument("--threads", type=int, default=0)
    p.add_argument("--table", nargs="+", metavar="JSON", help="print the markdown tables of written probe files "
                                                              "(docs/results.md quotes them)")
    a = p.parse_args(argv)
    if a.threads < 0:
        p.error(f"--threads must be >= 0, got {a.threads}")
    if a.table:
        check_table_files(p, a.table, row=a.row, **{"--shapes": a.shapes, "--spectrum": a.spectrum})
        print("\n\n".join(markdown_table(f) for f in a.table))
        return 0
    if not a.row:
        p.error("give a row (or --table JSON...)")
    if a.threads:
        import torch

        torch.set_num_threads(a.threads)
    tag = "+".join(dict.fromkeys(a.shapes)) or "all"
    if a.spectrum:
        res = spectrum(a.row, a.shapes)
        print(f"{'shape':>45s} {'split':>5s} {'lambda_1':>9s} {'lambda_2':>9s} {'l2/l1':>6s} {'l_max':>8s} "
              f"{'log span':>8s}")
        for r in res["spectra"]:
            print(f"{r['shape']:>45s} {r['split']:>5s} {r['lambda_1']:9.3f} {r['lambda_2']:9.3f} {r['ratio_21']:6.2f} "
                  f"{r['lambda_max']:8.1f} {r['log_span']:8.3f}")
        out = RESULTS / f"descriptor_probe_{a.row}_spectrum_{tag}.json"
    else:
        print(f"{'shape1':>40s} {'shape2':>32s} {'group':>9s} "
              + " ".join(f"{g[:5] + ' ' + c[:4]:>10s}" for g in GRIDS for c in ("error", "rank")))
        res = probe(a.row, a.shapes, a.split)
        out = RESULTS / f"descriptor_probe_{a.row}_{a.split}_{tag}.json"
    write_json(out, res)
    print(markdown_table(out))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
