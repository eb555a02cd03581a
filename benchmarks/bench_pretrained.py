"""Re-evaluate every shipped pretrained model on its test pairs and compare with the FM / NN
errors recorded in its metadata (they must be reproduced).

    .venv/bin/python benchmarks/bench_pretrained.py [--limit N] [--data DIR] [--out FILE]

For each model of ``geofmap_learn.pretrained.available()``: its dataset's test pairs under
the recorded protocol, as many as the record was measured on (``--limit N``: only the first
N, compared with the record's per-pair errors of those pairs when the metadata holds them,
else marked partial and not compared), the mean FM and NN errors from
``geofmap_learn.evaluate.evaluate_model``, the recorded ones, and their difference. Exits
0 with a message when the data is absent. Exit status 1 if a compared re-evaluation differs
from the record by more than 0.01 (x100 error units: eigenbases recomputed in another
cache folder can differ in the last bits, which may move a few nearest neighbours).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from _common import add_data_args, emit, loadavg, markdown_table, versions


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_data_args(p)
    p.add_argument("--limit", type=int, default=0)
    args = p.parse_args(argv)
    import torch

    from geofmap_learn import pretrained
    from geofmap_learn.evaluate import evaluate_model
    from geofmap_learn.training import ShapeStore, open_dataset

    torch.set_num_threads(1)
    names = pretrained.available()
    lines = ["# bench_pretrained", "", f"command: python benchmarks/bench_pretrained.py {' '.join(sys.argv[1:])}".rstrip(),
             versions("numpy", "scipy", "torch"), loadavg(), ""]
    if not names:
        emit("\n".join(lines + ["no pretrained model is shipped"]), args.out)
        return 0
    rows, bad = [], False
    for name in names:
        net = pretrained.load(name)
        meta = net.metadata
        root = Path(args.data) / meta["dataset"]
        if not root.is_dir():
            rows.append([name, meta["dataset"], "SKIPPED (no data)", "", "", "", "", ""])
            continue
        cfg = net.config.replace(root=str(root))
        ds = open_dataset(cfg)
        pairs = ds.pairs(meta.get("split", "test"), meta.get("protocol", "unordered"))
        pairs = pairs[:meta.get("n_pairs", len(pairs))]  # the pairs the record was measured on
        full = not args.limit or args.limit >= len(pairs)
        pairs = pairs if full else pairs[:args.limit]
        t = time.perf_counter()
        store = ShapeStore(ds, sorted({n for pr in pairs for n in pr}), cfg,
                           cache_dir=Path(__file__).resolve().parent / "results" / "cache")
        res = evaluate_model(net.model, store, pairs).mean()
        dt = time.perf_counter() - t
        rec_fm, rec_nn, compared = meta["fm_error"], meta["nn_error"], full
        recorded = {(a, b): (fm, nn) for a, b, fm, nn in meta.get("pairs", [])}
        if not full and all(tuple(pr) in recorded for pr in pairs):
            rec_fm = sum(recorded[tuple(pr)][0] for pr in pairs) / len(pairs)
            rec_nn = sum(recorded[tuple(pr)][1] for pr in pairs) / len(pairs)
            compared = True
        d_fm, d_nn = res["fm_error"] - rec_fm, res["nn_error"] - rec_nn
        if compared and max(abs(d_fm), abs(d_nn)) > 0.01:
            bad = True
        rows.append([name, f"{meta['dataset']} ({len(pairs)} pairs{'' if full else ', first of the record'})",
                     f"{res['fm_error']:.3f}", f"{rec_fm:.3f}", f"{res['nn_error']:.3f}",
                     f"{rec_nn:.3f}", f"{max(abs(d_fm), abs(d_nn)):.2e}" if compared else "n/a (partial)",
                     f"{dt:.0f}"])
    lines.append(markdown_table(["model", "pairs", "FM now", "FM recorded", "NN now", "NN recorded",
                                 "max |diff|", "seconds"], rows))
    emit("\n".join(lines), args.out)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
