"""The ``geofmap`` command line: ``demo``, ``match``, ``diagnose`` and ``evaluate``.

A thin layer over the Python API: each command calls public functions with the same names
a script would use (:func:`geofmap.pipeline.match`, :func:`geofmap.diagnostics.diagnose`,
:func:`geofmap.evaluation.evaluate_pairs`).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["main"]

#: How ``--features`` names a shipped network; the same string as
#: ``geofmap_learn.pretrained.PREFIX`` (spelled here: geofmap never imports torch at import).
PRETRAINED_PREFIX = "pretrained:"


def _write_text(path, text: str):
    from geofmap.io import atomic_write

    atomic_write(path, lambda fh: fh.write(text.encode()))


def _save_array(path, array):
    from geofmap.io import atomic_write

    path = Path(path)
    if path.suffix == ".npy":
        atomic_write(path, lambda fh: np.save(fh, array))
    else:
        atomic_write(path, lambda fh: np.savetxt(fh, array, fmt="%d" if array.dtype.kind == "i" else "%.17g"))


def _load_array(path, name):
    path = Path(path)
    if not path.is_file():
        raise SystemExit(f"error: {name} file not found: {path}")
    try:
        return np.load(path, allow_pickle=False) if path.suffix == ".npy" else np.loadtxt(path, ndmin=2)
    except ValueError as err:
        raise SystemExit(f"error: cannot read {name} from {path}: {err}") from None


def _check_outputs(outputs: dict, inputs=()) -> None:
    """Refuse, before any work, an output path that is a folder, a suffix its writer refuses,
    one of the inputs, or the same path as another output (``outputs``: option -> path or None;
    ``--render`` must end in ``.png``)."""
    seen = {Path(p).resolve(): f"the input {p}" for p in inputs}
    for option, path in outputs.items():
        if not path:
            continue
        path = Path(path)
        if path.is_dir():
            raise SystemExit(f"error: {option} {path} is a folder, not a file")
        if option == "--render" and path.suffix.lower() != ".png":
            raise SystemExit(f"error: {option} must end in .png, got {path.name!r}")
        key = path.resolve()
        if key in seen:
            raise SystemExit(f"error: {option} {path} is {seen[key]}: it would be overwritten")
        seen[key] = f"the path of {option} too"


def _cmd_demo(args) -> int:
    from geofmap import diagnostics, evaluation, pipeline
    from geofmap.shapes import demo_pair

    _check_outputs({"--json": args.json})
    if args.render and Path(args.render).exists() and not Path(args.render).is_dir():
        raise SystemExit(f"error: --render {args.render} is a file; it names a folder for the pictures")
    t0 = time.perf_counter()
    mesh1, mesh2, p2p_21_gt = demo_pair(args.subdivisions, bend=args.bend, seed=args.seed)
    print(f"demo pair: shape 2 is shape 1 bent by {args.bend} rad/unit, moved and shuffled")
    print(f"  shape 1: {mesh1}\n  shape 2: {mesh2}")
    basis1, basis2, res = pipeline.match(mesh1, mesh2, k=args.k, k_final=args.k_final, progress=not args.quiet)
    b1, b2 = basis1.truncate(args.k), basis2.truncate(args.k)
    report = diagnostics.diagnose(res.fmap_12_init, b1, b2, features1=res.descr1, features2=res.descr2)
    print(f"\ndiagnostics of the fitted {args.k} x {args.k} fmap (WKS features):")
    print(report)
    print(f"\ndiagnostics after ZoomOut to {args.k_final}:")
    print(diagnostics.diagnose(res.fmap_12, basis1, basis2))
    rows = [("fitted fmap (pullback)", res.p2p_21_init), (f"+ ZoomOut to {args.k_final}", res.p2p_21)]
    print("\naccuracy against the known ground truth (geodesic error on shape 1 / sqrt(area), x100):")
    print(f"  {'map':<22} {'mean':>8} {'median':>8} {'exact':>8}")
    summary, errors = {}, {}
    for name, p2p in rows:
        errors[name] = evaluation.geodesic_errors(mesh1, p2p, p2p_21_gt)
        err = 100 * errors[name]
        exact = float(np.mean(p2p == p2p_21_gt))
        summary[name] = {"mean": float(err.mean()), "median": float(np.median(err)), "exact": exact}
        print(f"  {name:<22} {err.mean():8.3f} {np.median(err):8.3f} {100 * exact:7.1f}%")
    print("\ntimings: " + ", ".join(f"{k} {v:.2f}s" for k, v in res.timings.items())
          + f"; total {time.perf_counter() - t0:.1f}s")
    if args.json:
        _write_text(args.json, json.dumps({"accuracy": summary, "diagnostics": report.to_dict(),
                                           "timings": res.timings}, indent=2))
    if args.render:
        from geofmap import viz

        out = Path(args.render)
        viz.render_correspondence(mesh1, mesh2, res.p2p_21, out / "correspondence.png")
        viz.plot_fmap(res.fmap_12_init, out / "fmap.png")
        curves = {name: evaluation.error_curve(err) for name, err in errors.items()}
        viz.plot_error_curves(curves, out / "error_curves.png")
        print(f"wrote correspondence.png, fmap.png and error_curves.png to {out}")
    return 0


def _cmd_match(args) -> int:
    from geofmap import io, pipeline

    _check_outputs({"-o": args.output, "--fmap-out": args.fmap_out, "--render": args.render},
                   inputs=(args.source, args.target))
    if args.features:
        given = [opt for opt, value in (("--k", args.k), ("--k-final", args.k_final),
                                        ("--laplacian", args.laplacian)) if value is not None]
        if given:
            raise SystemExit(f"error: {', '.join(given)} do not apply with --features (the network's own basis "
                             "and map are used)")
    elif args.method is not None:
        raise SystemExit("error: --method applies only with --features (the WKS pipeline has one map)")
    mesh1, mesh2 = io.load_mesh(args.source), io.load_mesh(args.target)
    if args.features:
        return _match_learned(args, mesh1, mesh2)
    k = 30 if args.k is None else args.k
    k_final = 100 if args.k_final is None else args.k_final
    _, _, res = pipeline.match(mesh1, mesh2, k=k, k_final=k_final, laplacian=args.laplacian or "cotan",
                               cache_dir=args.cache_dir, progress=not args.quiet)
    _save_array(args.output, res.p2p_21.astype(np.int64))
    if args.fmap_out:
        _save_array(args.fmap_out, res.fmap_12)
    if args.render:
        from geofmap import viz

        viz.render_correspondence(mesh1, mesh2, res.p2p_21, args.render)
    if not args.quiet:
        print(f"wrote p2p_21 ({mesh2.n_vertices} lines: for each vertex of {args.target}, a 0-based vertex of "
              f"{args.source}) to {args.output}")
    return 0


def _match_learned(args, mesh1, mesh2) -> int:
    """``--features pretrained:NAME``: a geofmap_learn network (imported only here, on demand)."""
    prefix = PRETRAINED_PREFIX
    if not args.features.startswith(prefix):
        raise SystemExit(f"error: --features must be pretrained:NAME, got {args.features!r}")
    try:
        from geofmap_learn import pretrained
    except ImportError as exc:  # torch missing
        raise SystemExit(f"error: --features pretrained:NAME needs geofmap_learn and torch "
                         f"(pip install 'geofmap[learn]'): {exc}") from None
    try:
        net = pretrained.load(args.features[len(prefix):])
    except ValueError as exc:
        raise SystemExit(f"error: --features: {exc}") from None
    method = args.method or "fm"
    p2p_21, fmap_12 = pretrained.match(net, mesh1, mesh2, method=method, cache_dir=args.cache_dir)
    _save_array(args.output, p2p_21.astype(np.int64))
    if args.fmap_out:
        _save_array(args.fmap_out, fmap_12)
    if args.render:
        from geofmap import viz

        viz.render_correspondence(mesh1, mesh2, p2p_21, args.render)
    if not args.quiet:
        print(f"wrote p2p_21 ({method.upper()} map of {net.name}; {mesh2.n_vertices} lines: for each vertex of "
              f"{args.target}, a 0-based vertex of {args.source}) to {args.output}")
    return 0


def _cmd_diagnose(args) -> int:
    from geofmap import diagnostics, io, spectral
    from geofmap._validation import check_fmap

    if (args.features1 is None) != (args.features2 is None):
        raise SystemExit("error: --features1 and --features2 go together")
    _check_outputs({"--json": args.json}, inputs=[p for p in (args.shape1, args.shape2, args.fmap, args.features1,
                                                               args.features2) if p])
    fmap_12 = check_fmap(_load_array(args.fmap, "fmap"), None, None, name="fmap")
    mesh1, mesh2 = io.load_mesh(args.shape1), io.load_mesh(args.shape2)
    k2, k1 = fmap_12.shape
    b1 = spectral.laplacian_basis(mesh1, k1, laplacian=args.laplacian, cache_dir=args.cache_dir)
    b2 = spectral.laplacian_basis(mesh2, k2, laplacian=args.laplacian, cache_dir=args.cache_dir)
    feats = {}
    if args.features1:
        feats = dict(features1=_load_array(args.features1, "features1"),
                     features2=_load_array(args.features2, "features2"))
    report = diagnostics.diagnose(fmap_12, b1, b2, **feats)
    print(report)
    if args.json:
        _write_text(args.json, json.dumps(report.to_dict(), indent=2))
    return 0


def _cmd_evaluate(args) -> int:
    from geofmap import datasets, evaluation
    from geofmap.io import default_cache_dir

    if args.limit < 0:
        raise SystemExit(f"error: --limit must be >= 0 (0: all pairs), got {args.limit}")
    if args.no_cache and args.cache_dir:
        raise SystemExit("error: --no-cache and --cache-dir contradict each other: give one")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise SystemExit(f"error: -o/--out {out} is a file, not a folder")
    ds = datasets.load_dataset(args.dataset, args.root)
    pairs = ds.pairs(args.split, args.pairs)
    if args.limit:
        pairs = pairs[: args.limit]
    out.mkdir(parents=True, exist_ok=True)  # before hours of matching, not after
    features = None
    if args.features_dir:
        fdir = Path(args.features_dir)

        def features(name, fdir=fdir):
            return np.load(fdir / f"{name}.npy", allow_pickle=False)

    cache = None if args.no_cache else (args.cache_dir or default_cache_dir())
    res = evaluation.evaluate_pairs(ds, pairs, args.pipeline, features=features, laplacian=args.laplacian,
                                    cache_dir=cache, method=args.geodesic, symmetric=args.symmetric, n_jobs=args.jobs,
                                    progress=not args.quiet, protocol=f"{args.split}/{args.pairs}")
    print(res.table())
    _write_text(out / "pairs.csv", res.to_csv())
    _write_text(out / "summary.json", json.dumps(res.summary, indent=2))
    _save_array(out / "curve.txt", res.curve)
    try:
        from geofmap import viz

        viz.plot_error_curves({f"{args.dataset} {args.pipeline}": res.curve}, out / "error_curve.png")
    except ImportError as err:  # matplotlib is optional: say so, keep the numbers
        print(f"note: no error_curve.png ({err})", file=sys.stderr)
    if not args.quiet:
        print(f"wrote {out / 'pairs.csv'}, {out / 'summary.json'} and {out / 'curve.txt'}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``geofmap``."""
    p = argparse.ArgumentParser(prog="geofmap", description="Functional maps: match shapes and diagnose maps.")
    sub = p.add_subparsers(dest="command", required=True)

    d = sub.add_parser("demo", help="match the built-in shape pair and report accuracy and diagnostics")
    d.add_argument("--subdivisions", type=int, default=4, help="icosphere subdivisions (4: 2562 vertices)")
    d.add_argument("--bend", type=float, default=0.05, help="bending of shape 2 in rad per unit length")
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--k", type=int, default=30, help="size of the fitted fmap")
    d.add_argument("--k-final", type=int, default=100, help="size after ZoomOut")
    d.add_argument("--json", help="also write the numbers to this JSON file")
    d.add_argument("--render", help="folder for pictures: the correspondence, the fmap, the error curves")
    d.add_argument("--quiet", action="store_true", help="no progress bars")
    d.set_defaults(func=_cmd_demo)

    m = sub.add_parser("match", help="match SOURCE (shape 1) to TARGET (shape 2), write p2p_21")
    m.add_argument("source", help="shape 1 (.off/.obj/.ply)")
    m.add_argument("target", help="shape 2 (.off/.obj/.ply)")
    m.add_argument("-o", "--output", required=True, help="p2p_21: one 0-based index of SOURCE per TARGET vertex")
    m.add_argument("--fmap-out", help="also write fmap_12 (k2 x k1), .npy or text")
    m.add_argument("--k", type=int, default=None, help="size of the fitted fmap (default 30)")
    m.add_argument("--k-final", type=int, default=None, help="ZoomOut target size (default 100; = --k to skip)")
    m.add_argument("--laplacian", choices=("cotan", "robust"), default=None, help="default cotan")
    m.add_argument("--cache-dir", help="eigenbasis cache folder")
    m.add_argument("--render", help="PNG of the correspondence (colours of SOURCE carried to TARGET)")
    m.add_argument("--features", help="pretrained:NAME: match with a shipped geofmap_learn network "
                   "(see geofmap_learn.pretrained.available()) instead of WKS")
    m.add_argument("--method", choices=("fm", "nn"), default=None,
                   help="with --features: the fmap's adjoint map (fm, the default) or feature nearest neighbours (nn)")
    m.add_argument("--quiet", action="store_true")
    m.set_defaults(func=_cmd_match)

    g = sub.add_parser("diagnose", help="diagnostics of a saved fmap_12 between two meshes")
    g.add_argument("shape1")
    g.add_argument("shape2")
    g.add_argument("fmap", help="fmap_12, shape (k2, k1), .npy or text")
    g.add_argument("--features1")
    g.add_argument("--features2")
    g.add_argument("--laplacian", choices=("cotan", "robust"), default="cotan")
    g.add_argument("--cache-dir")
    g.add_argument("--json")
    g.set_defaults(func=_cmd_diagnose)

    e = sub.add_parser("evaluate", help="run a pipeline on a benchmark's test pairs and report geodesic errors")
    e.add_argument("--dataset", required=True, choices=("FAUST_r", "SMAL_r", "TOSCA_r", "SCAPE"))
    e.add_argument("--root", required=True, help="the dataset's folder")
    e.add_argument("--pipeline", default="wks-zoomout",
                   help="wks-fmap, wks-zoomout, features-nn or features-fmap (see geofmap.pipeline)")
    e.add_argument("--split", default="test")
    e.add_argument("--pairs", default="unordered", choices=("unordered", "ordered", "file"), help="pair protocol")
    e.add_argument("--limit", type=int, default=0, help="only the first N pairs (0: all)")
    e.add_argument("--features-dir", help="NAME.npy per-vertex features, for the feature pipelines")
    e.add_argument("--laplacian", choices=("cotan", "robust"), default="cotan")
    e.add_argument("--geodesic", choices=("dijkstra", "exact", "heat"), default="dijkstra")
    e.add_argument("--symmetric", action="store_true", help="symmetry-aware errors (needs .sym.vts)")
    e.add_argument("-j", "--jobs", type=int, default=1, help="pairs in parallel (joblib processes)")
    e.add_argument("--cache-dir", help="eigenbasis cache (default: ~/.cache/geofmap)")
    e.add_argument("--no-cache", action="store_true")
    e.add_argument("-o", "--out", default="geofmap-eval", help="folder for pairs.csv, summary.json, curve.txt")
    e.add_argument("--quiet", action="store_true")
    e.set_defaults(func=_cmd_evaluate)
    return p


def main(argv=None) -> int:
    """Entry point of the ``geofmap`` command."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, TypeError, OSError) as err:  # OSError: a folder for a file, no permission, ...
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
