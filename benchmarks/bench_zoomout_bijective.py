"""Bijective ZoomOut (both directions coupled) against two independent ZoomOuts, FAUST_r.

Run from the repository root:

    .venv/bin/python benchmarks/bench_zoomout_bijective.py [--pairs 5] [--weights 0.5 1 2]

Options: ``--pairs N`` (default 5 test pairs, as ``bench_zoomout.py`` picks them),
``--weights`` (the ``bijectivity_weight`` values to try), ``--data DIR``, ``--out FILE``.
Exits 0 with a message when the data is absent.

Protocol, per pair: ``laplacian_basis(mesh, 100)`` per shape; the initial 30 x 30 maps of
both directions from ``geofmap.pipeline.match(..., k=30, k_final=30)`` (WKS fit, not timed);
then, timed, ``zoomout_bijective(C12, C21, b1, b2, k_final=100, bijectivity_weight=w)`` for
``w = 0`` (exactly two independent ``zoomout`` runs), converted with ``method='pullback'`` and each ``--weights`` value. Columns:
mean geodesic error x100 of ``p2p_21`` and of ``p2p_12`` (Dijkstra, divided by sqrt(area),
at the template points), the share of vertices of shape 2 that come back to themselves
through ``p2p_12[p2p_21]`` (round trip), the share of shape 1's vertices hit by ``p2p_21``
(coverage), and the seconds per pair (both directions).
"""

from __future__ import annotations

import argparse
import statistics
import time

import _common as cm
import numpy as np


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--pairs", type=int, default=5)
    p.add_argument("--weights", type=float, nargs="+", default=[0.5, 1.0, 2.0])
    cm.add_data_args(p)
    args = p.parse_args(argv)
    faust = cm.faust_or_skip(args)

    from geofmap import conversion, io, pipeline, spectral
    from geofmap.evaluation import geodesic_errors

    K, K0 = 100, 30
    pairs, how = cm.select_pairs(faust, args.pairs)
    weights = [0.0] + [w for w in args.weights if w != 0.0]
    stats = {w: {"err21": [], "err12": [], "trip": [], "cov": [], "sec": []} for w in weights}
    cache = {}

    def shape(name):
        if name not in cache:
            mesh = io.load_mesh(faust / "shapes" / f"{name}.off")
            cache[name] = (mesh, spectral.laplacian_basis(mesh, K), cm.load_vts(faust, name))
        return cache[name]

    load_start, env_line = cm.loadavg(), cm.thread_summary()
    for n1, n2 in pairs:
        (m1, b1, v1), (m2, b2, v2) = shape(n1), shape(n2)
        c12 = np.array(pipeline.match(m1, m2, k=K0, k_final=K0)[2].fmap_12_init)  # (basis1, basis2, result)
        c21 = np.array(pipeline.match(m2, m1, k=K0, k_final=K0)[2].fmap_12_init)
        for w in weights:
            t0 = time.perf_counter()
            f12, f21 = conversion.zoomout_bijective(c12, c21, b1, b2, k_final=K, bijectivity_weight=w)
            p21 = conversion.fmap_to_p2p(f12, b1, b2, method="pullback")
            p12 = conversion.fmap_to_p2p(f21, b2, b1, method="pullback")
            s = stats[w]
            s["sec"].append(time.perf_counter() - t0)
            s["err21"].append(100 * geodesic_errors(m1, p21[v2], v1).mean())
            s["err12"].append(100 * geodesic_errors(m2, p12[v1], v2).mean())
            s["trip"].append(100 * np.mean(p12[p21] == np.arange(p21.size)))
            s["cov"].append(100 * np.unique(p21).size / m1.n_vertices)

    rows = []
    for w in weights:
        s = {k: statistics.mean(v) for k, v in stats[w].items()}
        label = "two independent zoomouts (w = 0)" if w == 0 else f"zoomout_bijective, w = {w:g}"
        rows.append([label, f"{s['err21']:.2f}", f"{s['err12']:.2f}", f"{s['trip']:.1f}", f"{s['cov']:.1f}",
                     f"{s['sec']:.2f}"])
    text = "\n".join([
        "# bench_zoomout_bijective", "",
        f"command: python benchmarks/bench_zoomout_bijective.py --pairs {args.pairs} --weights "
        + " ".join(f"{w:g}" for w in args.weights),
        cm.versions("numpy", "scipy"), env_line,
        f"FAUST_r, {len(pairs)} pairs ({how}): " + ", ".join(f"{a}-{b}" for a, b in pairs),
        f"at start: {load_start}; at end: {cm.loadavg()}", "",
        "ZoomOut 30 -> 100 (step 1) of both directions from WKS fmaps", "",
        cm.markdown_table(["method", "err p2p_21 x100", "err p2p_12 x100", "round trip %", "coverage %",
                           "s / pair"], rows),
    ])
    cm.emit(text, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
