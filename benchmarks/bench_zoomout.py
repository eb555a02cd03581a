"""ZoomOut refinement: geofmap vs pyFM on FAUST_r test pairs, same eigenvectors, same start.

Run from the repository root, once with the default threads and once single-threaded:

    .venv/bin/python benchmarks/bench_zoomout.py
    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_zoomout.py

Options: ``--pairs N`` (default 5), ``--samples 1000 2000`` (farthest-point sample sizes),
``--data DIR`` (the folder holding ``FAUST_r/``; default ``$GEOFMAP_DATA`` or
``../shared/data``), ``--out FILE`` (also write the report there; nothing is written
otherwise). Exits 0 with a message when the data is absent.

Protocol, per pair (shape 1 = first name of the line, shape 2 = second):

- one ``laplacian_basis(mesh, 100)`` per shape, computed once and shared by every method
  (not timed);
- ``C0``: the leading 20 x 20 block of the ``fmap_12_init`` of
  ``geofmap.pipeline.match(mesh1, mesh2, k=30, k_final=30)`` (the default WKS fit, not
  timed); the script checks that ``match``'s own 30-function bases equal the leading 30
  columns of the 100-function ones, so ``C0`` is valid in them. (A WKS fit at k = 20
  itself, this script's start before, flips left and right on three of the five pairs
  with the current fit defaults, and ZoomOut keeps such a flip: both libraries then
  end near 16 instead of below 2, which says nothing about ZoomOut);
- timed on those arrays: pyFM ``zoomout_refine(C0, Phi1, Phi2, nit=80, step=1, A2=M2)`` then
  ``FM_to_p2p`` (its default, pullback conversion); geofmap ``zoomout(C0, b1, b2,
  k_final=100)`` then ``fmap_to_p2p`` with ``method='pullback'`` and ``'adjoint'`` (the
  zoomout is run once; each row's time is zoomout + its own conversion); and for each sample
  size s: ``farthest_point_sampling`` of s vertices on each shape (timed, counted in both
  rows), then geofmap ``zoomout(..., samples1, samples2)`` and, as its reference, pyFM
  ``zoomout_refine(..., subsample=(s1, s2))`` on the same samples, each followed by a
  full-resolution pullback conversion; and geofmap's coarse-to-fine variant
  ``zoomout(..., samples1, samples2, k_full=80)`` (sampled iterations up to k = 80, then
  full-resolution ones), compared with pyFM's full-resolution run;
- the order of the timed blocks rotates from pair to pair so that drift of a noisy machine
  does not favour one method;
- error: ``geofmap.evaluation.geodesic_errors(mesh1, p2p_21[vts2], vts1)`` (Dijkstra on
  shape 1, divided by sqrt(area)), mean x 100, averaged over pairs.
"""

from __future__ import annotations

import argparse
import sys
import time

import _common as cm
import numpy as np


def _now():
    """(wall, process CPU) clock readings; CPU time sums every thread of the process."""
    return np.array([time.perf_counter(), time.process_time()])


def _since(t0):
    return _now() - t0


def _parse(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--pairs", type=int, default=5, help="number of test pairs (default 5)")
    p.add_argument("--samples", type=int, nargs="*", default=[1000, 2000],
                   help="farthest-point sample sizes per shape (default 1000 2000; none to skip)")
    cm.add_data_args(p)
    return p.parse_args(argv)


def main(argv=None):
    args = _parse(argv)
    faust = cm.faust_or_skip(args)
    if args.pairs < 1:
        raise SystemExit("--pairs must be >= 1")

    from pyFM.refine.zoomout import zoomout_refine
    from pyFM.spectral import FM_to_p2p

    from geofmap import conversion, io, pipeline, spectral
    from geofmap.evaluation import geodesic_errors
    from geofmap.mesh import farthest_point_sampling

    K, K0, K_FIT, NIT, K_FULL = 100, 20, 30, 80, 80
    pairs, how = cm.select_pairs(faust, args.pairs)
    samples = sorted(set(args.samples))

    meshes, bases, vts = {}, {}, {}

    def shape(name):
        if name not in meshes:
            meshes[name] = io.load_mesh(faust / "shapes" / f"{name}.off")
            bases[name] = spectral.laplacian_basis(meshes[name], K)
            vts[name] = cm.load_vts(faust, name)
        return meshes[name], bases[name], vts[name]

    # row keys, in table order
    rows = [("init", None), ("pyfm", None), ("geo_pb", None), ("geo_adj", None)]
    for s in samples:
        rows += [("pyfm_s", s), ("geo_s", s), ("geo_c2f", s)]
    label = {
        "init": "start: 20x20 block of the WKS fmap (k=30 fit) + adjoint p2p (not timed)",
        "pyfm": "pyFM zoomout_refine + FM_to_p2p (pullback)",
        "geo_pb": "geofmap zoomout + fmap_to_p2p pullback",
        "geo_adj": "geofmap zoomout + fmap_to_p2p adjoint",
        "pyfm_s": "pyFM zoomout_refine(subsample) + FM_to_p2p",
        "geo_s": "geofmap zoomout(samples) + fmap_to_p2p pullback",
        "geo_c2f": f"geofmap zoomout(samples, k_full={K_FULL}) + fmap_to_p2p pullback",
    }
    ref_of = {"geo_pb": ("pyfm", None), "geo_adj": ("pyfm", None), "pyfm": ("pyfm", None),
              "geo_c2f": ("pyfm", None)}
    times = {r: [] for r in rows}
    errs = {r: [] for r in rows}
    fdiff = {r: [] for r in rows}
    agree = {r: [] for r in rows}
    basis_check = 0.0
    env_line = cm.thread_summary()
    t_start = time.perf_counter()

    for ip, (n1, n2) in enumerate(pairs):
        m1, b1, v1 = shape(n1)
        m2, b2, v2 = shape(n2)
        mb1, mb2, res = pipeline.match(m1, m2, k=K_FIT, k_final=K_FIT)
        basis_check = max(basis_check,
                          float(np.abs(mb1.evecs[:, :K_FIT] - b1.evecs[:, :K_FIT]).max()),
                          float(np.abs(mb2.evecs[:, :K_FIT] - b2.evecs[:, :K_FIT]).max()))
        C0 = np.array(res.fmap_12_init)[:K0, :K0]
        e1, e2, mass2 = b1.evecs, b2.evecs, b2.mass
        fm, p2p, t = {}, {}, {}
        p2p[("init", None)] = conversion.fmap_to_p2p(C0, b1.truncate(K0), b2.truncate(K0), method="adjoint")
        fm[("init", None)] = C0

        def run_pyfm():
            t0 = _now()
            C = zoomout_refine(C0, e1, e2, nit=NIT, step=1, A2=mass2)
            pp = FM_to_p2p(C, e1, e2)
            t[("pyfm", None)] = _since(t0)
            fm[("pyfm", None)], p2p[("pyfm", None)] = C, pp

        def run_geo():
            t0 = _now()
            C = conversion.zoomout(C0, b1, b2, k_final=K)
            tz = _since(t0)
            for key, meth in (("geo_pb", "pullback"), ("geo_adj", "adjoint")):
                t0 = _now()
                pp = conversion.fmap_to_p2p(C, b1, b2, method=meth)
                t[(key, None)] = tz + _since(t0)
                fm[(key, None)], p2p[(key, None)] = C, pp

        def run_sampled(s, flip):
            def fps():
                return (farthest_point_sampling(m1.vertices, s), farthest_point_sampling(m2.vertices, s))

            t0 = _now()
            s1, s2 = fps()
            t_fps = _since(t0)

            def pyfm_s():
                t0 = _now()
                C = zoomout_refine(C0, e1, e2, nit=NIT, step=1, subsample=(s1, s2))
                pp = FM_to_p2p(C, e1, e2)
                t[("pyfm_s", s)] = t_fps + _since(t0)
                fm[("pyfm_s", s)], p2p[("pyfm_s", s)] = C, pp

            def geo_s():
                t0 = _now()
                C = conversion.zoomout(C0, b1, b2, k_final=K, samples1=s1, samples2=s2)
                pp = conversion.fmap_to_p2p(C, b1, b2, method="pullback")
                t[("geo_s", s)] = t_fps + _since(t0)
                fm[("geo_s", s)], p2p[("geo_s", s)] = C, pp

            def geo_c2f():
                t0 = _now()
                C = conversion.zoomout(C0, b1, b2, k_final=K, samples1=s1, samples2=s2, k_full=K_FULL)
                pp = conversion.fmap_to_p2p(C, b1, b2, method="pullback")
                t[("geo_c2f", s)] = t_fps + _since(t0)
                fm[("geo_c2f", s)], p2p[("geo_c2f", s)] = C, pp

            for f in ((geo_s, geo_c2f, pyfm_s) if flip else (pyfm_s, geo_s, geo_c2f)):
                f()

        blocks = [run_pyfm, run_geo] + [
            (lambda s=s: run_sampled(s, flip=ip % 2 == 1)) for s in samples
        ]
        shift = ip % len(blocks)
        for block in blocks[shift:] + blocks[:shift]:
            block()

        # one Dijkstra pass per pair for every method: stack the predictions
        keys = list(rows)
        pred = np.concatenate([p2p[k][v2] for k in keys])
        gt = np.tile(v1, len(keys))
        err = geodesic_errors(m1, pred, gt).reshape(len(keys), -1)
        for i, key in enumerate(keys):
            errs[key].append(100.0 * float(err[i].mean()))
            if key in t:
                times[key].append(t[key])
            ref = ref_of.get(key[0], ("pyfm_s", key[1]))
            if key[0] != "init":
                fdiff[key].append(float(np.abs(fm[key] - fm[ref]).max()))
                agree[key].append(float(np.mean(p2p[key] == p2p[ref])))
        print(f"# pair {ip + 1}/{len(pairs)} {n1} -> {n2}: "
              + ", ".join(f"{k[0]}{'' if k[1] is None else '/' + str(k[1])} {t[k][0]:.2f}s "
                          f"(err {errs[k][-1]:.1f})" for k in keys if k in t), file=sys.stderr, flush=True)

    total = time.perf_counter() - t_start
    wall = {k: np.array([x[0] for x in v]) for k, v in times.items()}
    cpu = {k: np.array([x[1] for x in v]) for k, v in times.items()}
    w_pyfm = wall[("pyfm", None)]
    header = ["method", "samples", "mean s/pair", "median s/pair", "CPU s/pair", "time / pyFM full",
              "median ratio / pyFM full", "median ratio / pyFM same samples", "geo. err x100",
              "max |C - C_pyFM| (same config)", "p2p = pyFM (%)"]
    table = []
    for key in rows:
        name, s = key
        cells = ["-"] * 6
        if times[key]:
            w = wall[key]
            cells = [f"{w.mean():.3f}", f"{np.median(w):.3f}", f"{cpu[key].mean():.2f}",
                     f"{w.sum() / w_pyfm.sum():.2f}", f"{np.median(w / w_pyfm):.2f}",
                     f"{np.median(w / wall[('pyfm_s', s)]):.2f}" if s is not None else "-"]
        fd = f"{max(fdiff[key]):.1e}" if fdiff[key] else "-"
        ag = f"{100 * min(agree[key]):.2f}" if agree[key] else "-"
        if name in ("pyfm", "pyfm_s"):
            fd, ag = "(reference)", "(reference)"
        table.append([label[name], "all" if s is None else s, *cells, f"{np.mean(errs[key]):.3f}", fd, ag])

    lines = [
        "# bench_zoomout",
        "",
        "command: " + " ".join(["python", "benchmarks/bench_zoomout.py"] + sys.argv[1:]),
        "",
        "ZoomOut 20 -> 100 (step 1, 80 iterations), FAUST_r",
        "",
        f"- {env_line}",
        f"- {cm.versions('numpy', 'scipy', 'pyFM', 'sklearn', 'geofmap')}",
        f"- pairs ({how}): " + ", ".join(f"{a}->{b}" for a, b in pairs),
        f"- bases: geofmap.spectral.laplacian_basis(mesh, {K}), shared by all methods; match()'s own "
        f"{K_FIT}-function bases differ from their leading {K_FIT} columns by at most {basis_check:.1e}",
        "- times are wall-clock; CPU s = process CPU time (all threads); time / pyFM full = ratio of the "
        "summed times over the pairs; median ratio = median over pairs of the per-pair ratio (more robust "
        "on a shared, noisy machine); sampled rows include the farthest-point sampling of both shapes; "
        "the two geofmap full rows share one zoomout run",
        "- max |C - C_pyFM| and p2p = pyFM: worst pair, against the pyFM run of the same configuration "
        "(full, or the same samples)",
        f"- wall time of the whole run: {total:.0f} s; at the end {cm.loadavg()}",
        "",
        cm.markdown_table(header, table),
    ]
    cm.emit("\n".join(lines), args.out)


if __name__ == "__main__":
    main()
