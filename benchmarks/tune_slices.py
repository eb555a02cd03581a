"""Grid over the spectrum-slicing eigensolver's slice size on FAUST_r shapes.

Run from the repository root (on an otherwise idle machine: the ratios are what counts):

    .venv/bin/python benchmarks/tune_slices.py [--ks 128 200] [--targets 32 43 56 64 128]

Prints a markdown table: for each shape, ``k`` and ``_SLICE_TARGET`` (the number of
eigenpairs one slice aims at; ``k / target`` rounded is the number of slices) the median
time of ``geofmap.spectral.eigenpairs(L, M, k)`` and its ratio to scipy's
``eigsh(L, k, M, sigma=-0.01)`` measured in the same block, single-threaded
(``threadpoolctl.threadpool_limits(1)``) and with the default pools. The eigenvalues of
every setting are checked against the baseline's (``eval err``, relative to the largest).
The default ``geofmap._eigsolve._SLICE_TARGET`` comes from this table.

Options: ``--shapes``, ``--ks``, ``--targets``, ``--threads default 1``, ``--repeat 5``,
``--data DIR``, ``--out FILE``.
"""

from __future__ import annotations

import argparse
import sys
import time

import _common as cm
import numpy as np
from scipy.sparse.linalg import eigsh


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--shapes", nargs="+", default=["tr_reg_000", "tr_reg_080"])
    p.add_argument("--ks", type=int, nargs="+", default=[128, 200])
    p.add_argument("--targets", type=int, nargs="+", default=[32, 43, 56, 64, 128])
    p.add_argument("--threads", nargs="+", default=["1", "default"])
    p.add_argument("--repeat", type=int, default=5)
    cm.add_data_args(p)
    args = p.parse_args(argv)
    if any(t < 1 for t in args.targets):
        raise SystemExit("--targets takes positive integers")
    faust = cm.faust_or_skip(args)
    from threadpoolctl import threadpool_limits

    from geofmap import _eigsolve, io
    from geofmap.laplacian import cotan_laplacian, mass_matrix
    from geofmap.spectral import eigenpairs

    default_target = _eigsolve._SLICE_TARGET
    shapes = []
    for name in args.shapes:
        mesh = io.load_mesh(faust / "shapes" / f"{name}.off")
        shapes.append((name, mesh.n_vertices, cotan_laplacian(mesh.vertices, mesh.faces),
                       mass_matrix(mesh.vertices, mesh.faces)))
    env_line = cm.thread_summary()
    rows = []
    t_start = time.perf_counter()
    try:
        for setting in args.threads:
            with threadpool_limits(limits=None if setting == "default" else int(setting)):
                for name, n, L, M in shapes:
                    for k in args.ks:
                        t_ref, _, (lam_ref, _) = cm.median_time(lambda: eigsh(L, k=k, M=M, sigma=-0.01),
                                                                repeat=args.repeat)
                        lam_ref = np.sort(lam_ref)
                        for target in args.targets:
                            _eigsolve._SLICE_TARGET = target
                            t, _, (lam, _) = cm.median_time(lambda: eigenpairs(L, M, k), repeat=args.repeat)
                            err = float(np.abs(np.sort(lam) - lam_ref).max() / abs(lam_ref).max())
                            mark = " (default)" if target == default_target else ""
                            rows.append([setting, f"{name} (n={n})", k, f"{target}{mark}",
                                         _eigsolve._n_slices(n, k), f"{t_ref:.3f}", f"{t:.3f}",
                                         f"{t / t_ref:.2f}", f"{err:.1e}"])
                        print(f"# threads={setting} {name} k={k} done", file=sys.stderr, flush=True)
    finally:
        _eigsolve._SLICE_TARGET = default_target
    lines = [
        "## Slice size of the spectrum-slicing eigensolver, FAUST_r",
        "",
        f"- command: `{' '.join([sys.executable] + sys.argv)}`",
        f"- before the limits: {env_line}",
        f"- {cm.versions('numpy', 'scipy', 'cholespy', 'geofmap')}",
        f"- median of {args.repeat} calls; baseline = scipy eigsh(sigma=-0.01) in the same block",
        f"- wall time: {time.perf_counter() - t_start:.0f} s; at the end {cm.loadavg()}",
        "",
        cm.markdown_table(["threads", "shape", "k", "slice target", "slices", "eigsh s", "geofmap s",
                           "geofmap / eigsh", "eval err"], rows),
    ]
    cm.emit("\n".join(lines), args.out)


if __name__ == "__main__":
    main()
