"""The axiomatic baseline table: geofmap's WKS pipeline and pyFM's documented pipeline on
the very same test pairs of FAUST_r, SMAL_r and TOSCA_r.

Run from the repository root (resumable: finished pairs are kept in the CSV files and
skipped on the next run):

    .venv/bin/python benchmarks/baseline_table.py [--datasets FAUST_r SMAL_r TOSCA_r] [--limit N]

Per pair (shape 1 = first name, shape 2 = second), every map evaluated by
``geofmap.evaluation.pair_errors`` (Dijkstra on shape 1, / sqrt(area), mean x 100):

- geofmap: ``laplacian_basis(mesh, 128)`` per shape (``WKSPipeline.basis_size``; cached
  in ``--cache-dir``; its time is counted once per shape, in the ``bases`` part of the
  time column), then ``WKSPipeline(k=30, k_final=100)`` with its defaults (unit-area
  bases; WKS, 100 energies from 128 eigenpairs; fmap with descriptor preservation and
  commutativity, orientation preservation and Laplacian commutativity, weights 1, 1, 1,
  0.05, the constant function preserved) -> pullback map, then ZoomOut (step 1) to
  k = 100 -> pullback map;
- pyFM: its README pipeline — ``TriMesh(v, f, area_normalize=True, center=True)``,
  ``preprocess(descr_type="WKS", subsample_step=2)``, ``fit(K=30, w_descr=1, w_lap=0.1,
  w_dcomm=1, w_orient=1)``, ``get_p2p()``, then ``zoomout_refine(nit=14, step=5)`` to
  k = 100 and ``get_p2p`` of it; its time includes its own eigenbases (200 per shape).

``--report-only`` prints the table from the CSV files without computing anything.

Pairs: FAUST_r test (080-099) unordered, 190; SMAL_r ``shapes_test`` unordered, 136;
TOSCA_r ``test_pairs.txt``, 284. Per-pair rows go to ``--out-dir``/DATASET.csv (rewritten
atomically after each pair); the summary table is printed (and written with ``--out``).
"""

from __future__ import annotations

import argparse
import csv
import io as _io
import sys
import time
from pathlib import Path

import _common as cm
import numpy as np

PROTOCOL = {"FAUST_r": ("test", "unordered"), "SMAL_r": ("test", "unordered"), "TOSCA_r": ("test", "file")}
COLUMNS = ["name1", "name2", "geofmap_fmap_x100", "geofmap_zoomout_x100", "geofmap_s",
           "pyfm_fmap_x100", "pyfm_zoomout_x100", "pyfm_s"]


def _read_rows(path: Path) -> dict:
    if not path.is_file():
        return {}
    with path.open() as fh:
        return {(r["name1"], r["name2"]): r for r in csv.DictReader(fh)}


def _write_rows(path: Path, rows: dict) -> None:
    from geofmap.io import atomic_write

    buf = _io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS)
    w.writeheader()
    for r in rows.values():
        w.writerow(r)
    atomic_write(path, lambda fh: fh.write(buf.getvalue().encode()))


def _pyfm_pair(m1, m2):
    from pyFM.functional import FunctionalMapping
    from pyFM.mesh import TriMesh

    t = time.perf_counter()
    t1 = TriMesh(np.asarray(m1.vertices), np.asarray(m1.faces), area_normalize=True, center=True)
    t2 = TriMesh(np.asarray(m2.vertices), np.asarray(m2.faces), area_normalize=True, center=True)
    model = FunctionalMapping(t1, t2)
    model.preprocess(descr_type="WKS", subsample_step=2)
    model.fit(K=30, w_descr=1e0, w_lap=1e-1, w_dcomm=1e0, w_orient=1e0)
    p_fmap = model.get_p2p()
    fm_zo = model.zoomout_refine(nit=14, step=5)
    p_zo = model.get_p2p(fm_zo)
    return p_fmap, p_zo, time.perf_counter() - t


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--datasets", nargs="+", default=["FAUST_r", "SMAL_r", "TOSCA_r"])
    p.add_argument("--limit", type=int, default=0, help="only the first N pairs of each dataset (0: all)")
    p.add_argument("--no-pyfm", action="store_true")
    p.add_argument("--report-only", action="store_true", help="summarise the CSV files, compute no pair")
    p.add_argument("--data", default=str(cm.DEFAULT_DATA))
    p.add_argument("--cache-dir", default=str(Path.home() / ".cache" / "geofmap"))
    p.add_argument("--out-dir", default=str(Path(__file__).resolve().parent / "results" / "baseline"))
    p.add_argument("--out", default=None, help="also write the summary table here")
    args = p.parse_args(argv)
    from geofmap import datasets, evaluation, spectral
    from geofmap.pipeline import WKSPipeline

    summary, details = [], []
    for name in args.datasets:
        root = Path(args.data) / name
        if not root.is_dir():
            summary.append([name, "not run (data missing)"] + [""] * 6)
            continue
        ds = datasets.load_dataset(name, root)
        split, protocol = PROTOCOL[name]
        pairs = ds.pairs(split, protocol)
        n_total = len(pairs)
        if args.limit:
            pairs = pairs[: args.limit]
        out_csv = Path(args.out_dir) / f"{name}.csv"
        rows = _read_rows(out_csv)
        basis_time = {}
        pipe = WKSPipeline(k=30, k_final=100)  # p2p_21_init: fitted fmap; p2p_21: + ZoomOut
        for i, (a, b) in enumerate(pairs):
            if args.report_only or ((a, b) in rows and (args.no_pyfm or rows[(a, b)]["pyfm_s"] != "")):
                continue
            m1, m2 = ds.mesh(a), ds.mesh(b)
            bases = {}
            for s, m in ((a, m1), (b, m2)):
                t = time.perf_counter()
                bases[s] = spectral.laplacian_basis(m, pipe.basis_size, cache_dir=args.cache_dir)
                basis_time.setdefault(s, time.perf_counter() - t)
            t = time.perf_counter()
            res = pipe.run(m1, m2, bases[a], bases[b])
            g_time = time.perf_counter() - t
            row = {"name1": a, "name2": b,
                   "geofmap_fmap_x100": f"{100 * evaluation.pair_errors(ds, a, b, res.p2p_21_init).mean():.4f}",
                   "geofmap_zoomout_x100": f"{100 * evaluation.pair_errors(ds, a, b, res.p2p_21).mean():.4f}",
                   "geofmap_s": f"{g_time:.3f}", "pyfm_fmap_x100": "", "pyfm_zoomout_x100": "", "pyfm_s": ""}
            if not args.no_pyfm:
                p_fmap, p_zo, p_time = _pyfm_pair(m1, m2)
                row.update(pyfm_fmap_x100=f"{100 * evaluation.pair_errors(ds, a, b, p_fmap).mean():.4f}",
                           pyfm_zoomout_x100=f"{100 * evaluation.pair_errors(ds, a, b, p_zo).mean():.4f}",
                           pyfm_s=f"{p_time:.3f}")
            rows[(a, b)] = row
            _write_rows(out_csv, rows)
            print(f"# {name} {i + 1}/{len(pairs)} {a} {b}: " + ", ".join(f"{k}={v}" for k, v in row.items()
                                                                       if k not in ("name1", "name2")), flush=True)
        done = [rows[p_] for p_ in pairs if p_ in rows]

        def col(key):
            vals = [float(r[key]) for r in done if r[key] != ""]
            return (f"{np.mean(vals):.2f}", len(vals)) if vals else ("not run", 0)

        mean_basis = np.mean(list(basis_time.values())) if basis_time else float("nan")
        gf, gz, gs = col("geofmap_fmap_x100"), col("geofmap_zoomout_x100"), col("geofmap_s")
        pf, pz, ps = col("pyfm_fmap_x100"), col("pyfm_zoomout_x100"), col("pyfm_s")
        bases = f" (+ {2 * mean_basis:.2f} bases)" if basis_time else " (+ bases)"
        summary.append([name, f"{split}/{protocol}", f"{len(done)} of {n_total}", gf[0], gz[0],
                        f"{gs[0]}{bases}" if gs[1] else "not run", pf[0], pz[0], ps[0]])
        both = [r for r in done if r["pyfm_zoomout_x100"] != ""]
        if both:
            details.append(_details(name, both))
    table = cm.markdown_table(
        ["dataset", "pairs", "evaluated", "geofmap fmap", "geofmap + ZoomOut", "geofmap s/pair", "pyFM fmap",
         "pyFM + ZoomOut", "pyFM s/pair (incl. its bases)"], summary)
    header = ["# Axiomatic baseline: mean geodesic error x100 (Dijkstra, / sqrt(area)), same pairs for both",
              f"# {cm.thread_summary()}; {cm.loadavg()}", ""]
    detail_table = cm.markdown_table(
        ["dataset", "pairs (both run)", "median fmap (geofmap / pyFM)", "median + ZoomOut (geofmap / pyFM)",
         "+ ZoomOut: geofmap lower / pyFM lower", "+ ZoomOut above 15 (geofmap / pyFM)",
         "mean + ZoomOut by class of shape 1 (geofmap / pyFM)"], details) if details else ""
    cm.emit("\n".join(header) + table + ("\n\n# Per pair\n" + detail_table if detail_table else ""), args.out)
    return 0


def _details(name: str, rows: list) -> list:
    """Per-pair comparison of the two pipelines on one dataset (medians, wins, failures)."""
    g = np.array([float(r["geofmap_zoomout_x100"]) for r in rows])
    p = np.array([float(r["pyfm_zoomout_x100"]) for r in rows])
    gf = np.array([float(r["geofmap_fmap_x100"]) for r in rows])
    pf = np.array([float(r["pyfm_fmap_x100"]) for r in rows])
    by_class = ""
    if name == "TOSCA_r":  # shapes are named class + index
        classes = sorted({r["name1"].rstrip("0123456789") for r in rows})
        parts = []
        for c in classes:
            sel = np.array([r["name1"].rstrip("0123456789") == c for r in rows])
            parts.append(f"{c} ({sel.sum()}): {g[sel].mean():.2f} / {p[sel].mean():.2f}")
        by_class = "; ".join(parts)
    return [name, str(len(rows)), f"{np.median(gf):.2f} / {np.median(pf):.2f}",
            f"{np.median(g):.2f} / {np.median(p):.2f}", f"{int((g < p).sum())} / {int((p < g).sum())}",
            f"{int((g > 15).sum())} / {int((p > 15).sum())}", by_class]


if __name__ == "__main__":
    sys.exit(main())
