"""What the axiomatic baseline's defaults are worth: ``WKSPipeline(k=30, k_final=100)`` with one
setting changed at a time, on 19 FAUST_r test pairs, beside pyFM's README pipeline on the same
pairs.

Run from the repository root:

    .venv/bin/python benchmarks/baseline_ablation.py [--out benchmarks/results/baseline_ablation.md]

The pairs are every 10th of the 190 unordered FAUST_r test pairs (080-099, shape 1 the lower
index; ``--stride``): 0, 10, ..., 180, 19 pairs spread over the test shapes. Each line gives,
over those pairs, the mean geodesic error x100 (Dijkstra on shape 1, / sqrt(area),
``geofmap.evaluation.pair_errors``) of the fitted map's pullback (``p2p_21_init``) and of the
map after ZoomOut to k = 100 (``p2p_21``), the median of the latter and the pairs it leaves
above 15 (a left-right flip that ZoomOut keeps: a few such pairs move the means more than any
setting). pyFM's errors are read from ``benchmarks/results/baseline/FAUST_r.csv``
(``baseline_table.py``) where that file has the pair, and computed otherwise; the same file's
geofmap columns check the defaults' line (the largest difference is printed). The last line
prints the range of the areas of the 20 test shapes (which the unit-area bases remove).
``docs/benchmarks.md`` quotes the output.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import _common as cm
import numpy as np
from baseline_table import _pyfm_pair, _read_rows

# (label, WKSPipeline keywords changed from the defaults)
VARIANTS = [
    ("none (current defaults)", {}),
    ("adjoint instead of pullback conversion of the fitted map", {"p2p_method": "adjoint"}),
    ("raw bases instead of unit-area ones", {"unit_area": False}),
    ("first column of C free (`fix_constant=False`)", {"fix_constant": False}),
    ("WKS from 100 instead of 128 eigenpairs", {"k_descr": 100}),
    ("WKS from the 30 fmap eigenpairs instead of 128", {"k_descr": None}),
    ("no descriptor commutativity", {"descr_comm_weight": 0.0}),
    ("resolvent Laplacian mask (weight 0.05) instead of the standard one",
     {"lap_weight": 0.0, "resolvent_weight": 0.05}),
    ("the former pipeline (WKS from 30 eigenpairs, no descriptor commutativity, `lap_weight=30`, raw bases, "
     "adjoint)", {"k_descr": None, "descr_comm_weight": 0.0, "lap_weight": 30.0, "unit_area": False,
                  "p2p_method": "adjoint"}),
]


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", default=str(cm.DEFAULT_DATA))
    p.add_argument("--cache-dir", default=str(Path.home() / ".cache" / "geofmap"))
    p.add_argument("--baseline-csv", default=str(Path(__file__).resolve().parent / "results" / "baseline"
                                                 / "FAUST_r.csv"))
    p.add_argument("--stride", type=int, default=10, help="every STRIDE-th unordered test pair (default: 19 pairs)")
    p.add_argument("--out", default=None, help="also write the table here")
    args = p.parse_args(argv)
    from geofmap import datasets, evaluation, spectral
    from geofmap._validation import check_positive_int
    from geofmap.mesh import face_areas
    from geofmap.pipeline import WKSPipeline

    stride = check_positive_int(args.stride, "stride")
    root = Path(args.data) / "FAUST_r"
    if not root.is_dir():
        print(f"# not run: no FAUST_r under {args.data}")
        return 0
    ds = datasets.load_dataset("FAUST_r", root)
    pairs = ds.pairs("test", "unordered")[::stride]
    t0 = time.perf_counter()
    meshes = {s: ds.mesh(s) for pair in pairs for s in pair}
    bases = {s: spectral.laplacian_basis(m, max(WKSPipeline(k=30, k_final=100, **o).basis_size for _, o in VARIANTS),
                                         cache_dir=args.cache_dir)
             for s, m in meshes.items()}
    errors = {label: [] for label, _ in VARIANTS}
    for a, b in pairs:
        for label, over in VARIANTS:
            res = WKSPipeline(k=30, k_final=100, **over).run(meshes[a], meshes[b], bases[a], bases[b])
            errors[label].append((100 * evaluation.pair_errors(ds, a, b, res.p2p_21_init).mean(),
                                  100 * evaluation.pair_errors(ds, a, b, res.p2p_21).mean()))
    known = {pair: r for pair, r in _read_rows(Path(args.baseline_csv)).items() if r["pyfm_zoomout_x100"] != ""}
    pyfm, source, check = [], "baseline_table.py's FAUST_r.csv", []
    for (a, b), (g_fmap, g_zo) in zip(pairs, errors[VARIANTS[0][0]]):
        if (a, b) in known:
            r = known[(a, b)]
            pyfm.append((float(r["pyfm_fmap_x100"]), float(r["pyfm_zoomout_x100"])))
            check.append(max(abs(g_fmap - float(r["geofmap_fmap_x100"])), abs(g_zo - float(r["geofmap_zoomout_x100"]))))
        else:
            p_fmap, p_zo, _ = _pyfm_pair(meshes[a], meshes[b])
            pyfm.append((100 * evaluation.pair_errors(ds, a, b, p_fmap).mean(),
                         100 * evaluation.pair_errors(ds, a, b, p_zo).mean()))
            source = "computed here"

    def cells(errs):
        fm, zo = np.array([e[0] for e in errs]), np.array([e[1] for e in errs])
        return [f"{fm.mean():.2f}", f"{zo.mean():.2f}", f"{np.median(zo):.2f}", str(int((zo > 15).sum()))]

    rows = [[label] + cells(errors[label]) for label, _ in VARIANTS]
    rows.append([f"pyFM's README pipeline ({source})"] + cells(pyfm))
    areas = [float(face_areas(np.asarray(m.vertices), np.asarray(m.faces)).sum())
             for m in (ds.mesh(s) for s in ds.split("test"))]
    header = ["# baseline_ablation", "",
              "command: python benchmarks/baseline_ablation.py " + " ".join(sys.argv[1:] if argv is None else argv),
              cm.versions("numpy", "scipy"), cm.thread_summary(), f"at end: {cm.loadavg()}; {time.perf_counter() - t0:.0f} s",
              "",
              f"`WKSPipeline(k=30, k_final=100)`, one setting changed at a time: mean geodesic error x100 (Dijkstra, "
              f"/ sqrt(area)) over {len(pairs)} FAUST_r test pairs (every {args.stride}th unordered pair: "
              + ", ".join(f"{a[-3:]}-{b[-3:]}" for a, b in pairs) + ")", "", ""]
    footer = (f"\n\n# the defaults' line against baseline_table.py's geofmap columns: {len(check)} of {len(pairs)} pairs "
              f"there, largest difference {max(check):.4f}" if check else "\n\n# baseline_table.py's CSV has none of these pairs")
    footer += f"\n# areas of the {len(areas)} FAUST_r test shapes: {min(areas):.2f} to {max(areas):.2f}"
    cm.emit("\n".join(header) + cm.markdown_table(["change from the current defaults", "fmap", "+ ZoomOut", "+ ZoomOut median",
                                                "+ ZoomOut above 15"], rows)
            + footer, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
