"""Does a row's evaluation depend on the thread count? (a reproducibility diagnostic)

Evaluates the first ``--pairs`` test pairs of a row's checkpoint with each thread count of
``--threads`` (one process per count, so that BLAS and torch start with it) and prints the
per-pair FM / NN errors beside those of ``experiments/results/ROW.json``. Float32 results
depend on the thread count (every DGCNN row probed, smoothed or not: docs/results.md), so a
result is reproduced bit for bit only with the count it was computed with
(``meta["eval_threads"]``). ``--layers`` finds where the counts part: it runs the
extractor on the first test shape once per count, in this process, and prints each inner
layer's largest difference from the first count (and, for DGCNN's layers 0 and 1, whose
outputs build the next EdgeConv's graph, how many vertices' k-NN rows differ). Writes nothing. Usage::

    python experiments/threads_probe.py faust_unsup_dgcnn_ours [--pairs 1] [--threads 1 2]
    python experiments/threads_probe.py faust_unsup_dgcnn_vanilla --layers
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from run import RESULTS, load_row, store_for  # noqa: E402


def errors(name: str, n_pairs: int) -> list:
    """``[(shape1, shape2, fm_error, nn_error)]`` of the first test pairs, in this process."""
    from geofmap_learn.evaluate import evaluate_model
    from geofmap_learn.training import open_dataset

    _, model, saved = load_row(name)
    ds = open_dataset(saved)
    pairs = ds.pairs("test", "unordered")[:n_pairs]
    store = store_for(ds, pairs, saved)
    return [(r["shape1"], r["shape2"], r["fm_error"], r["nn_error"]) for r in evaluate_model(model, store, pairs).rows]


def layers(name: str, counts) -> list:
    """``[(layer, max |difference| from counts[0] per count, k-NN rows differing per count)]``
    of the extractor's inner layers (then its output) on the first test shape; a DGCNN's
    list starts with the k-NN search alone (one input searched with each count)."""
    import torch

    from geofmap_learn.evaluate import evaluating
    from geofmap_learn.models import DGCNN, Smoothed, knn_graph, layer_outputs
    from geofmap_learn.training import open_dataset

    _, model, saved = load_row(name)
    ds = open_dataset(saved)
    shape = ds.pairs("test", "unordered")[0][0]
    store = store_for(ds, [(shape, shape)], saved)
    ops, x = store.ops[shape], store.network_input(shape)
    ex = model.extractor
    inner = ex.extractor if isinstance(ex, Smoothed) else ex
    dynamic = isinstance(inner, DGCNN)
    before = torch.get_num_threads()
    outs = {}
    try:
        with evaluating(model):
            for t in counts:
                torch.set_num_threads(t)
                layers, out = layer_outputs(ex, x, ops)  # each layer after its smoothing: what the next reads
                outs[t] = [after for _, after in layers] + [out]
    finally:
        torch.set_num_threads(before)
    ref = outs[counts[0]]
    rows = []
    if dynamic:  # the k-NN search alone: layer 0's output of the first count, searched with each count
        graphs = []
        for t in counts:
            torch.set_num_threads(t)
            graphs.append(knn_graph(ref[0], inner.k))
        torch.set_num_threads(before)
        rows.append(("k-NN of the same input", [0.0] * len(counts),
                     [int((g != graphs[0]).any(1).sum()) for g in graphs]))
    for i in range(len(ref)):
        diffs = [float((outs[t][i] - ref[i]).abs().max()) for t in counts]
        graphs = [int((knn_graph(outs[t][i], inner.k) != knn_graph(ref[i], inner.k)).any(1).sum()) for t in counts] \
            if dynamic and i < 2 else None  # EdgeConv 2 and 3 build their graphs from layers 0 and 1
        rows.append(("output" if i == len(ref) - 1 else f"layer {i}", diffs, graphs))
    return rows


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("row")
    p.add_argument("--pairs", type=int, default=1)
    p.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    p.add_argument("--layers", action="store_true", help="where the counts part: each inner layer's difference")
    p.add_argument("--child", type=int, help=argparse.SUPPRESS)  # one thread count, in a fresh process
    a = p.parse_args(argv)
    if a.pairs < 1 or any(t < 1 for t in a.threads):
        raise SystemExit("--pairs and --threads must be >= 1")
    if a.layers:
        print(f"{a.row}, first test shape: largest difference from {a.threads[0]} thread(s)")
        for label, diffs, graphs in layers(a.row, a.threads):
            cells = [f"{t} thread(s): {d:.3g}" + (f" (k-NN rows differing: {g})" if graphs is not None else "")
                     for t, d, g in zip(a.threads, diffs, graphs or [None] * len(diffs))]
            print(f"{label:8s} " + "  ".join(cells))
        return 0
    if a.child:
        import torch

        torch.set_num_threads(a.child)
        print(json.dumps(errors(a.row, a.pairs)))
        return 0
    saved = json.loads((RESULTS / f"{a.row}.json").read_text()) if (RESULTS / f"{a.row}.json").is_file() else None
    runs = {}
    for t in a.threads:
        env = {**os.environ, "OPENBLAS_NUM_THREADS": str(t), "OMP_NUM_THREADS": str(t)}
        out = subprocess.run([sys.executable, __file__, a.row, "--pairs", str(a.pairs), "--child", str(t)],
                             env=env, check=True, capture_output=True, text=True).stdout
        runs[t] = json.loads(out.strip().splitlines()[-1])
    if saved:
        print(f"results file: {a.row}.json, evaluated with {saved['meta'].get('eval_threads', 'an unrecorded number of')} "
              "thread(s)")
    for i in range(a.pairs):
        s1, s2 = runs[a.threads[0]][i][:2]
        cells = [f"{t} thread(s): {runs[t][i][2]:.6f} / {runs[t][i][3]:.6f}" for t in a.threads]
        if saved:
            r = saved["pairs"][i]
            cells.append(f"file: {r['fm_error']:.6f} / {r['nn_error']:.6f}")
        print(f"{s1} {s2}  " + "  ".join(cells))
    return 0


if __name__ == "__main__":
    sys.exit(main())
