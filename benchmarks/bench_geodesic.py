"""Geodesic evaluation of one FAUST_r pair: geofmap (sources only) vs pyFM (dense matrix).

Run from the repository root:

    .venv/bin/python benchmarks/bench_geodesic.py [--pair tr_reg_080 tr_reg_081] [--exact-points 300]

For the pair's WKS + fmap + ZoomOut map (``geofmap.pipeline.match``, not timed), it times:

- geofmap ``evaluation.geodesic_errors`` with ``dijkstra`` and ``heat`` on all 5,000
  template points (distances from the distinct ground-truth vertices only);
- pyFM's documented route: the dense all-pairs matrix ``geodesic_distmat_dijkstra`` of
  shape 1, then ``pyFM.eval.accuracy`` on it (time and the matrix's size);
- Dijkstra against the exact polyhedral geodesic (libigl, ``--exact-points`` template points,
  which keeps the slow exact method within a minute): how much Dijkstra overestimates;
- two maps against the same truth, as a learned model's evaluation has them (FM and NN):
  the ZoomOut map and its left-right swap (through shape 1's ``.sym.vts``), and two swapped
  maps: one call per map against one stacked ``(2, p)`` call; and, the plain errors at hand,
  the symmetry-aware errors from a full search against the flipped truth per map against
  ``symmetric_geodesic_errors`` with the plain errors given (its flipped search stops at
  the plain error). The results must be equal; the table prints the largest difference.

Peak memory is traced with tracemalloc (NumPy allocations). Prints a markdown table;
``--out FILE`` also writes it. Exits 0 with a message when the data is absent.
"""

from __future__ import annotations

import argparse
import sys
import time
import tracemalloc

import _common as cm
import numpy as np


def _measure(fn):
    tracemalloc.start()
    t = time.perf_counter()
    out = fn()
    elapsed = time.perf_counter() - t
    peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    return elapsed, peak, out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--pair", nargs=2, default=["tr_reg_080", "tr_reg_081"])
    p.add_argument("--exact-points", type=int, default=300)
    cm.add_data_args(p)
    args = p.parse_args(argv)
    faust = cm.faust_or_skip(args)
    from geofmap import datasets, evaluation, pipeline

    d = datasets.faust_r(faust)
    a, b = args.pair
    m1, m2 = d.mesh(a), d.mesh(b)
    _, _, res = pipeline.match(m1, m2)
    vts1, vts2 = d.ground_truth(a, b)
    pred, gt = res.p2p_21[vts2], vts1
    rows = []
    for method in ("dijkstra", "heat"):
        t, mem, err = _measure(lambda method=method: evaluation.geodesic_errors(m1, pred, gt, method=method))
        rows.append([f"geofmap geodesic_errors({method})", f"{t:.2f}", f"{mem:.0f}", f"{100 * err.mean():.3f}"])
    dijkstra_err = evaluation.geodesic_errors(m1, pred, gt)
    try:
        from pyFM.eval.evaluate import accuracy
        from pyFM.mesh.geometry import geodesic_distmat_dijkstra
    except ImportError:
        rows.append(["pyFM dense matrix + accuracy", "not run (pyFM missing)", "", ""])
    else:
        def pyfm():
            D = geodesic_distmat_dijkstra(np.asarray(m1.vertices), np.asarray(m1.faces))
            return accuracy(res.p2p_21[vts2], vts1, D, sqrt_area=np.sqrt(m1.area))

        t, mem, acc = _measure(pyfm)
        rows.append([f"pyFM geodesic_distmat_dijkstra ({m1.n_vertices}^2 matrix) + accuracy", f"{t:.2f}",
                     f"{mem:.0f}", f"{100 * acc:.3f}"])
    rng = np.random.default_rng(0)
    idx = rng.choice(gt.size, size=min(args.exact_points, gt.size), replace=False)
    t_ex, _, exact = _measure(lambda: evaluation.geodesic_errors(m1, pred[idx], gt[idx], method="exact"))
    dj = dijkstra_err[idx]
    keep = exact > 0
    ratio = dj[keep] / exact[keep]
    table = cm.markdown_table(["method", "seconds", "peak traced MiB", "mean error x100"], rows)
    lines = [
        "# bench_geodesic", "",
        "command: python benchmarks/bench_geodesic.py " + " ".join(sys.argv[1:] if argv is None else argv),
        cm.versions("numpy", "scipy"), f"{cm.thread_summary()}; at end: {cm.loadavg()}", "",
        f"Geodesic evaluation, FAUST_r {a} -> {b} ({m1.n_vertices} vertices, {gt.size} template points)",
        "",
        table,
        "",
        f"Dijkstra vs exact (libigl) on {idx.size} template points (exact took {t_ex:.1f} s): "
        f"mean error x100 {100 * dj.mean():.3f} vs {100 * exact.mean():.3f} "
        f"(+{100 * (dj.mean() / exact.mean() - 1):.1f}%); per point, Dijkstra / exact: median {np.median(ratio):.3f}, "
        f"90th percentile {np.percentile(ratio, 90):.3f}, max {ratio.max():.3f}.",
    ]
    lines += ["", *_stacked_section(d, a, b, pred, gt, m1)]
    cm.emit("\n".join(lines), args.out)
    return 0


def _stacked_section(d, a, b, pred, gt, m1):
    """Two maps and the flipped truth: separate calls against stacked / capped ones."""
    from geofmap import evaluation

    sym = d.vts(a, symmetric=True)
    flip = np.arange(m1.n_vertices)
    flip[gt] = sym  # shape 1's left-right flip at the template vertices
    cases = {"the ZoomOut map and its left-right swap": np.stack([pred, flip[pred]]),
             "two swapped maps (the swap of the ZoomOut map, the flipped truth)": np.stack([flip[pred], sym])}
    rows, notes = [], []
    for label, maps in cases.items():
        t_sep, _, sep = _measure(lambda maps=maps: np.stack([evaluation.geodesic_errors(m1, p, gt) for p in maps]))
        t_stk, _, stk = _measure(lambda maps=maps: evaluation.geodesic_errors(m1, maps, gt))

        def flipped_full(maps=maps, stk=stk):  # the plain errors are at hand in both rows
            return np.minimum(stk, np.stack([evaluation.geodesic_errors(m1, p, sym) for p in maps]))

        t_full, _, full = _measure(flipped_full)
        t_cap, _, cap = _measure(lambda maps=maps, stk=stk: evaluation.symmetric_geodesic_errors(m1, maps, gt, sym,
                                                                                               errors=stk))
        rows += [[label, "plain, one geodesic_errors call per map", f"{t_sep:.2f}", "1.00", ""],
                 ["", "plain, one stacked (2, p) call", f"{t_stk:.2f}", f"{t_stk / t_sep:.2f}",
                  f"{np.abs(stk - sep).max():.1e}"],
                 ["", "symmetry-aware from the plain errors: a full search against the flipped truth per map",
                  f"{t_full:.2f}", "1.00", ""],
                 ["", "symmetry-aware, symmetric_geodesic_errors(errors=plain), stacked", f"{t_cap:.2f}",
                  f"{t_cap / t_full:.2f}", f"{np.abs(cap - full).max():.1e}"]]
        notes.append(f"{label}: " + ", ".join(f"{100 * stk[i].mean():.2f} / {100 * full[i].mean():.2f}"
                                              for i in range(2)))
    return [f"Two maps against the truth of {a} -> {b} ({a}'s .sym.vts gives the flip); plain / symmetry-aware "
            f"mean errors x100 of the two maps: " + "; ".join(notes), "",
            cm.markdown_table(["maps", "computation", "seconds", "ratio to its reference row", "max |difference|"],
                              rows)]

if __name__ == "__main__":
    sys.exit(main())
