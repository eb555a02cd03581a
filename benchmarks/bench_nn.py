"""Nearest neighbours in spectral embeddings: geofmap.conversion.nearest_neighbors vs
scipy cKDTree, a float64 blocked brute force and scikit-learn, on a FAUST_r pair.

Run from the repository root, once with the default threads and once single-threaded:

    .venv/bin/python benchmarks/bench_nn.py
    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_nn.py

Options: ``--pair A B`` (default: the first pair of ``test_pairs.txt`` with both shapes in
080-099), ``--dims 10 20 30 50 100``, ``--repeat 5``, ``--data DIR`` (the folder holding
``FAUST_r/``; default ``$GEOFMAP_DATA`` or ``../shared/data``), ``--out FILE`` (also write
the report there; nothing is written otherwise). Exits 0 with a message when the data is
absent.

Inputs, per dimension d: reference ``Phi1[:, :d]`` (all vertices of shape 1), queries
``Phi2[:, :d] @ C`` (all vertices of shape 2) with ``C`` the least-squares functional map of
the ground truth, ``C = argmin ||Phi2[vts2, :d] C - Phi1[vts1, :d]||`` (the adjoint
embeddings of a near-perfect map). Bases: ``laplacian_basis(mesh, 100)``.

Methods (each called once untimed, then timed as the median of ``--repeat`` calls, index
building included):
geofmap ``nearest_neighbors``; ``cKDTree(ref).query(qry, workers=1)`` and ``workers=-1``;
a float64 blocked brute force (``argmin_j |r_j|^2 / 2 - q . r_j`` in blocks of about 4M
distances, the textbook GEMM argmin); ``sklearn.neighbors.NearestNeighbors(algorithm='brute')``
if scikit-learn is installed; pyFM's ``knn_query`` (what ``pyFM.spectral.FM_to_p2p`` calls).

Agreement: every result is compared with an exact reference, the argmin of the distances
``sum((q - r_j)^2)`` computed directly in float64 (no cancellation-prone expansion).
A differing row is called a tie when its two candidates' exact distances agree to a
relative 1e-12. Memory: peak of ``tracemalloc`` (which sees NumPy's array allocations,
not BLAS's internal buffers) during one call, against the size of the dense distance
matrix ``n_query x n_ref`` in float64, also on enlarged inputs (shapes stacked with
jitter) to show that the peak does not grow with ``n_query`` nor with ``n_ref``.
"""

from __future__ import annotations

import argparse
import gc
import sys
import time
import tracemalloc

import _common as cm
import numpy as np
from scipy.spatial import cKDTree

_BLOCK_ENTRIES = 1 << 22  # same budget as the library's blocks


def brute_gemm64(ref, qry):
    """Blocked float64 brute force through GEMM: argmin_j |r_j|^2 / 2 - q . r_j."""
    half_sq = 0.5 * np.einsum("ij,ij->i", ref, ref)
    ref_t = np.ascontiguousarray(ref.T)
    block = max(1, _BLOCK_ENTRIES // ref.shape[0])
    out = np.empty(qry.shape[0], dtype=np.intp)
    for s in range(0, qry.shape[0], block):
        scores = qry[s:s + block] @ ref_t
        np.subtract(half_sq[None, :], scores, out=scores)
        out[s:s + block] = scores.argmin(axis=1)
    return out


def exact_sqdist(ref, qry, idx):
    """Exact squared distances ``|qry[i] - ref[idx[i]]|^2`` in float64."""
    diff = qry - ref[idx]
    return np.einsum("ij,ij->i", diff, diff)


def exact_reference(ref, qry):
    """Argmin of directly computed float64 distances (slow but free of cancellation)."""
    block = max(1, (1 << 23) // (ref.shape[0] * ref.shape[1]))
    out = np.empty(qry.shape[0], dtype=np.intp)
    for s in range(0, qry.shape[0], block):
        q = qry[s:s + block]
        d2 = np.square(q[:, None, :] - ref[None, :, :]).sum(axis=2)
        out[s:s + block] = d2.argmin(axis=1)
    return out


def peak_bytes(fn):
    """(peak bytes traced by tracemalloc during fn(), result)."""
    gc.collect()
    tracemalloc.start()
    tracemalloc.reset_peak()
    base = tracemalloc.get_traced_memory()[0]
    out = fn()
    peak = tracemalloc.get_traced_memory()[1] - base
    tracemalloc.stop()
    return peak, out


def _parse(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--pair", nargs=2, metavar=("SHAPE1", "SHAPE2"), default=None)
    p.add_argument("--dims", type=int, nargs="+", default=[10, 20, 30, 50, 100])
    p.add_argument("--repeat", type=int, default=5)
    cm.add_data_args(p)
    return p.parse_args(argv)


def main(argv=None):
    args = _parse(argv)
    faust = cm.faust_or_skip(args)

    from geofmap import io, spectral
    from geofmap.conversion import nearest_neighbors

    try:
        from sklearn.neighbors import NearestNeighbors
    except ImportError:
        NearestNeighbors = None
    try:
        from pyFM.spectral.nearest_neighbor import knn_query
    except ImportError:
        knn_query = None

    if args.pair:
        (n1, n2), how = tuple(args.pair), "--pair"
    else:
        (n1, n2), how = cm.select_pairs(faust, 1)[0][0], "first test pair with both shapes in 080-099"
    K = max(100, max(args.dims))
    m1, m2 = (io.load_mesh(faust / "shapes" / f"{n}.off") for n in (n1, n2))
    b1, b2 = spectral.laplacian_basis(m1, K), spectral.laplacian_basis(m2, K)
    v1, v2 = cm.load_vts(faust, n1), cm.load_vts(faust, n2)
    env_line = cm.thread_summary()
    t_start = time.perf_counter()

    methods = [
        ("geofmap nearest_neighbors", lambda r, q: nearest_neighbors(r, q)),
        ("cKDTree workers=1", lambda r, q: cKDTree(r).query(q, k=1, workers=1)[1]),
        ("cKDTree workers=-1", lambda r, q: cKDTree(r).query(q, k=1, workers=-1)[1]),
        ("float64 blocked brute force (GEMM)", brute_gemm64),
    ]
    if NearestNeighbors is not None:
        methods.append(("sklearn NearestNeighbors brute", lambda r, q: NearestNeighbors(
            n_neighbors=1, algorithm="brute").fit(r).kneighbors(q, return_distance=False)[:, 0]))
    if knn_query is not None:
        methods.append(("pyFM knn_query (auto)", lambda r, q: knn_query(r, q)))

    header = ["d", "method", "median s", "time / geofmap", "rows != exact", "of which ties",
              "peak traced MiB"]
    table = []
    timings = {}
    for d in args.dims:
        C = np.linalg.lstsq(b2.evecs[v2, :d], b1.evecs[v1, :d], rcond=None)[0]
        ref = np.ascontiguousarray(b1.evecs[:, :d])
        qry = b2.evecs[:, :d] @ C
        exact = exact_reference(ref, qry)
        d_exact = exact_sqdist(ref, qry, exact)
        rows_d = []
        for name, fn in methods:
            fn(ref, qry)  # warm-up (first-touch of buffers, thread pools), not timed
            t, n_run, out = cm.median_time(lambda: fn(ref, qry), repeat=args.repeat, budget=10.0)
            out = np.asarray(out, dtype=np.intp)
            diff = np.flatnonzero(out != exact)
            d_out = exact_sqdist(ref, qry[diff], out[diff])
            ties = int(np.sum(np.abs(d_out - d_exact[diff]) <= 1e-12 * np.maximum(d_exact[diff], 1e-300)))
            peak = ""
            if name.startswith("geofmap") or name.startswith("float64"):
                peak = f"{peak_bytes(lambda: fn(ref, qry))[0] / 2**20:.1f}"
            timings[(d, name)] = t
            rows_d.append([d, name + ("" if n_run == args.repeat else f" ({n_run} run)"), f"{t:.4f}", None,
                           len(diff), ties, peak])
        t_geo = timings[(d, methods[0][0])]
        for r, (name, _) in zip(rows_d, methods):
            r[3] = f"{timings[(d, name)] / t_geo:.2f}"
        table += rows_d
        print(f"# d={d} done", file=sys.stderr, flush=True)

    # memory scaling: stacked copies of the embeddings with a small jitter
    d_mem = 50 if 50 in args.dims else args.dims[len(args.dims) // 2]
    C = np.linalg.lstsq(b2.evecs[v2, :d_mem], b1.evecs[v1, :d_mem], rcond=None)[0]
    ref0, qry0 = np.ascontiguousarray(b1.evecs[:, :d_mem]), b2.evecs[:, :d_mem] @ C
    rng = np.random.default_rng(0)
    scale = 1e-3 * float(np.abs(ref0).mean())

    def stack(x, times):
        return np.vstack([x] + [x + scale * rng.standard_normal(x.shape) for _ in range(times - 1)])

    mem_header = ["n_ref", "n_query", "d", "nearest_neighbors s", "peak traced MiB",
                  "inputs MiB (ref + query)", "dense n_query x n_ref float64 MiB"]
    mem_rows = []
    for f_ref, f_qry in ((1, 1), (1, 4), (1, 10), (4, 4)):
        ref, qry = stack(ref0, f_ref), stack(qry0, f_qry)
        t0 = time.perf_counter()
        peak, _ = peak_bytes(lambda: nearest_neighbors(ref, qry))
        t = time.perf_counter() - t0
        mem_rows.append([ref.shape[0], qry.shape[0], d_mem, f"{t:.2f}", f"{peak / 2**20:.1f}",
                         f"{(ref.nbytes + qry.nbytes) / 2**20:.1f}",
                         f"{ref.shape[0] * qry.shape[0] * 8 / 2**20:.0f}"])

    total = time.perf_counter() - t_start
    lines = [
        "# bench_nn",
        "",
        "command: " + " ".join(["python", "benchmarks/bench_nn.py"] + sys.argv[1:]),
        "",
        "Nearest neighbours in spectral embeddings (FAUST_r)",
        "",
        f"- {env_line}",
        f"- {cm.versions('numpy', 'scipy', 'sklearn', 'pyFM', 'geofmap')}",
        f"- pair ({how}): {n1} ({m1.n_vertices} vertices, reference) <- {n2} ({m2.n_vertices} vertices, "
        "queries); query = Phi2[:, :d] @ C_gt, reference = Phi1[:, :d]",
        f"- one warm-up call, then median of {args.repeat} calls (fewer if the calls passed 10 s); index building included; "
        "'rows != exact': rows whose index differs from the float64 direct-distance argmin; "
        "'ties': of those, rows whose two candidates are at the same exact distance (rel. 1e-12)",
        "- peak traced MiB: tracemalloc peak during one call (NumPy allocations; BLAS work buffers "
        "are not traced)",
        f"- wall time of the whole run: {total:.0f} s; at the end {cm.loadavg()}",
        "",
        cm.markdown_table(header, table),
        "",
        f"### Peak memory of geofmap nearest_neighbors vs size (d = {d_mem}, stacked jittered copies)",
        "",
        cm.markdown_table(mem_header, mem_rows),
    ]
    cm.emit("\n".join(lines), args.out)


if __name__ == "__main__":
    main()
