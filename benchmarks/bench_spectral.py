"""Laplace-Beltrami eigenbases: geofmap.spectral.eigenpairs vs scipy eigsh shift-invert
(SuperLU, as pyFM and DiffusionNet call it), on FAUST_r shapes.

Run from the repository root (one invocation measures both thread settings, through
threadpoolctl):

    .venv/bin/python benchmarks/bench_spectral.py

Options: ``--shapes tr_reg_000 tr_reg_080``, ``--ks 30 128 200``, ``--threads default 1``
(thread settings to measure, each applied with ``threadpoolctl.threadpool_limits``;
``default`` leaves the pools as they are), ``--repeat 3``, ``--no-pyfm``,
``--no-superlu-variant``, ``--data DIR`` (the folder holding ``FAUST_r/``; default
``$GEOFMAP_DATA`` or ``../shared/data``), ``--out FILE`` (also write the report there;
nothing is written otherwise). Exits 0 with a message when the data is absent.

For each shape ``L = geofmap.laplacian.cotan_laplacian(V, F)`` and
``M = geofmap.laplacian.mass_matrix(V, F)`` (lumped). Methods, each timed as the median
of ``--repeat`` calls:

- baseline: ``scipy.sparse.linalg.eigsh(L, k=k, M=M, sigma=-0.01)`` (SuperLU factor of
  ``L + 0.01 M``, generalised mode, default Krylov size);
- ``geofmap.spectral.eigenpairs(L, M, k)`` with its default solver (sparse Cholesky from
  cholespy when present), and with ``solver='arpack'`` when the installed version has
  that option;
- the default solver with cholespy hidden, i.e. geofmap's SuperLU fallback
  (``--no-superlu-variant`` skips it);
- ``pyFM.mesh.laplacian.laplacian_spectrum(W, A, k)`` on pyFM's own ``cotangent_weights``
  and ``dia_area_mat`` of the same mesh (``--no-pyfm`` skips it; pyFM's ``W`` is compared
  with ``L`` in the header).

Accuracy: ``eval err`` = ``max_i |lam_i - lam_ref_i| / lam_max`` against the baseline's
eigenvalues (sorted); ``residual`` = ``max_i ||L v_i - lam_i M v_i|| / (lam_max ||M v_i||)``,
an accuracy measure that needs no reference; ``M-orth`` = ``max |V^T M V - I|``.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import inspect
import sys
import time

import _common as cm
import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import eigsh


@contextlib.contextmanager
def hidden_module(name):
    """Make ``import name`` raise ImportError inside the block."""
    saved = sys.modules.get(name, "missing")
    sys.modules[name] = None
    try:
        yield
    finally:
        if saved == "missing":
            del sys.modules[name]
        else:
            sys.modules[name] = saved


def _backend_name():
    """The sparse factorisation geofmap's eigensolver uses here (best effort: private API)."""
    try:
        from geofmap.spectral import _ShiftedInverse

        return _ShiftedInverse(sp.eye(3, format="csc")).backend
    except Exception:
        return "cholespy" if importlib.util.find_spec("cholespy") is not None else "superlu"


def quality(L, M, evals, evecs, lam_ref):
    order = np.argsort(evals)
    lam, V = np.asarray(evals)[order], np.asarray(evecs)[:, order]
    lam_max = float(np.abs(lam_ref).max())
    ev_err = float(np.abs(lam - lam_ref).max() / lam_max)
    MV = M @ V
    R = L @ V - MV * lam[None, :]
    res = float((np.linalg.norm(R, axis=0) / np.linalg.norm(MV, axis=0)).max() / lam_max)
    orth = float(np.abs(V.T @ MV - np.eye(V.shape[1])).max())
    return ev_err, res, orth


def _parse(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--shapes", nargs="+", default=["tr_reg_000", "tr_reg_080"])
    p.add_argument("--ks", type=int, nargs="+", default=[30, 128, 200])
    p.add_argument("--threads", nargs="+", default=["default", "1"],
                   help="thread settings: 'default' or a number (threadpoolctl limits)")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--no-pyfm", action="store_true", help="skip pyFM's laplacian_spectrum")
    p.add_argument("--no-superlu-variant", action="store_true",
                   help="skip geofmap eigenpairs with cholespy hidden")
    cm.add_data_args(p)
    return p.parse_args(argv)


def main(argv=None):
    args = _parse(argv)
    faust = cm.faust_or_skip(args)
    from threadpoolctl import threadpool_limits

    from geofmap import io
    from geofmap.laplacian import cotan_laplacian, mass_matrix
    from geofmap.spectral import eigenpairs

    pyfm_lap = None
    if not args.no_pyfm:
        try:
            from pyFM.mesh import laplacian as pyfm_lap
        except ImportError:
            pyfm_lap = None
    settings = []
    for s in args.threads:
        if s != "default" and (not s.isdigit() or int(s) < 1):
            raise SystemExit(f"--threads takes 'default' or positive integers, got {s!r}")
        settings.append(s)

    shapes, notes = [], []
    for name in args.shapes:
        mesh = io.load_mesh(faust / "shapes" / f"{name}.off")
        L = cotan_laplacian(mesh.vertices, mesh.faces)
        M = mass_matrix(mesh.vertices, mesh.faces)
        W = A = None
        if pyfm_lap is not None:
            W = pyfm_lap.cotangent_weights(mesh.vertices, mesh.faces)
            A = pyfm_lap.dia_area_mat(mesh.vertices, mesh.faces)
            notes.append(f"{name}: max |W_pyFM - L| = {abs(W - L).max():.1e}, "
                         f"max |A_pyFM - M| = {abs(A - M).max():.1e}")
        shapes.append((name, mesh.n_vertices, L, M, W, A))
    chol_backend = _backend_name()

    has_solver = "solver" in inspect.signature(eigenpairs).parameters
    methods = [
        ("scipy eigsh(sigma=-0.01), SuperLU (baseline)",
         lambda L, M, W, A, k: eigsh(L, k=k, M=M, sigma=-0.01)),
        ("geofmap eigenpairs (default solver)", lambda L, M, W, A, k: eigenpairs(L, M, k)),
    ]
    if has_solver:
        methods.append(("geofmap eigenpairs (solver='arpack')",
                        lambda L, M, W, A, k: eigenpairs(L, M, k, solver="arpack")))
    if not args.no_superlu_variant and chol_backend != "superlu":
        def eig_superlu(L, M, W, A, k):
            with hidden_module("cholespy"):
                return eigenpairs(L, M, k)

        methods.append(("geofmap eigenpairs (default solver, cholespy hidden)", eig_superlu))
    if pyfm_lap is not None:
        methods.append(("pyFM laplacian_spectrum (pyFM W, A)",
                        lambda L, M, W, A, k: pyfm_lap.laplacian_spectrum(W, A, spectrum_size=k)))

    header = ["threads", "shape", "k", "method", "median s", "time / baseline", "eval err",
              "residual", "M-orth"]
    table = []
    env_line = cm.thread_summary()
    t_start = time.perf_counter()
    for setting in settings:
        limits = None if setting == "default" else int(setting)
        with threadpool_limits(limits=limits):
            for name, n, L, M, W, A in shapes:
                for k in args.ks:
                    ref_t = None
                    lam_ref = None
                    for label, fn in methods:
                        t, n_run, (evals, evecs) = cm.median_time(lambda: fn(L, M, W, A, k),
                                                                  repeat=args.repeat, budget=30.0)
                        if lam_ref is None:
                            ref_t, lam_ref = t, np.sort(evals)
                        ev_err, res, orth = quality(L, M, evals, evecs, lam_ref)
                        table.append([setting, f"{name} (n={n})", k,
                                      label + ("" if n_run == args.repeat else f" ({n_run} runs)"),
                                      f"{t:.3f}", f"{t / ref_t:.2f}", f"{ev_err:.1e}", f"{res:.1e}",
                                      f"{orth:.1e}"])
                    print(f"# threads={setting} {name} k={k} done", file=sys.stderr, flush=True)
    total = time.perf_counter() - t_start

    lines = [
        "# bench_spectral",
        "",
        "command: " + " ".join(["python", "benchmarks/bench_spectral.py"] + sys.argv[1:]),
        "",
        "Laplace-Beltrami eigenpairs (cotan L, lumped M), FAUST_r",
        "",
        f"- before the limits: {env_line}",
        "- threads column: 'default' = pools untouched; a number = threadpoolctl.threadpool_limits(that) "
        "on BLAS and OpenMP",
        f"- {cm.versions('numpy', 'scipy', 'pyFM', 'cholespy', 'geofmap')}",
        f"- sparse Cholesky available to geofmap: {chol_backend} (the 'cholespy hidden' row makes "
        "`import cholespy` fail, so geofmap falls back to SuperLU)",
        f"- median of {args.repeat} calls (fewer when they passed 30 s); eval err is relative to the "
        "baseline row of the same block (so it reads 0 there)",
    ]
    lines += [f"- {s}" for s in notes]
    lines += [f"- wall time of the whole run: {total:.0f} s; at the end {cm.loadavg()}", "", cm.markdown_table(header, table)]
    cm.emit("\n".join(lines), args.out)


if __name__ == "__main__":
    main()
