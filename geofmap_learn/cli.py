"""``geofmap-learn``: train, evaluate and apply deep functional map networks.

Examples
--------
::

    geofmap-learn train --config experiments/configs/faust_dfn_feature.toml
    geofmap-learn train --root ../shared/data/FAUST_r --extractor dgcnn --smooth true --properness feature
    geofmap-learn train --config run.toml --resume
    geofmap-learn evaluate --checkpoint runs/x/checkpoint.pt --split test -o results.json
    geofmap-learn features --checkpoint runs/x/checkpoint.pt shape.off -o feats.npy
    geofmap-learn pretrained          # the shipped models, as a table
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import sys
from pathlib import Path

__all__ = ["main", "build_parser"]


def _bool(text: str) -> bool:
    low = text.lower()
    if low in ("1", "true", "yes", "on"):
        return True
    if low in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")


def _float_or_none(text: str):
    return None if text.lower() == "none" else float(text)


def _add_config_flags(p: argparse.ArgumentParser) -> None:
    from geofmap_learn.config import TrainConfig

    for f in dataclasses.fields(TrainConfig):
        if f.name == "extra":
            continue
        kind = f.type if isinstance(f.type, str) else f.type.__name__
        conv = _bool if "bool" in kind else int if kind == "int" else _float_or_none if "None" in kind else \
            float if "float" in kind else str
        p.add_argument("--" + f.name.replace("_", "-"), dest=f.name, type=conv, default=argparse.SUPPRESS,
                       help=f"(default {f.default!r})")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``geofmap-learn``."""
    parser = argparse.ArgumentParser(prog="geofmap-learn", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("train", help="train a network (checkpoints, metrics CSV, --resume)")
    p.add_argument("--config", help="TOML or YAML file; flags override its values")
    p.add_argument("--resume", action="store_true", help="continue from <out_dir>/checkpoint.pt")
    p.add_argument("--no-progress", action="store_true")
    _add_config_flags(p)

    p = sub.add_parser("evaluate", help="FM and NN errors and diagnostics of a checkpoint on test pairs")
    p.add_argument("--checkpoint", required=True, help="a checkpoint file, or pretrained:NAME")
    p.add_argument("--dataset", help="default: the checkpoint's training dataset")
    p.add_argument("--root", help="default: the checkpoint's dataset root")
    p.add_argument("--split", default="test")
    p.add_argument("--align-to", dest="align_to",
                   help="turn every shape onto this shape's heading (see TrainConfig.align_to); 'none' (exactly) "
                        "for the shapes as stored. Default: the checkpoint's; with another --dataset or --root "
                        "it must be given")
    p.add_argument("--pairs", default="unordered", help="pair protocol: unordered, ordered or file")
    p.add_argument("--limit", type=int, default=0, help="evaluate only the first N pairs")
    p.add_argument("--geodesic", default="dijkstra", choices=("dijkstra", "exact", "heat"))
    p.add_argument("--symmetric", action="store_true",
                   help="also the symmetry-aware errors fm_error_sym / nn_error_sym (a left-right swap "
                        "forgiven; needs a .sym.vts beside every shape's .vts)")
    p.add_argument("--cache-dir", help="operator cache (default: beside the checkpoint; for a shipped model "
                   "~/.cache/geofmap/learn)")
    p.add_argument("-o", "--output", help="JSON with per-pair rows and means")
    p.add_argument("--csv", help="per-pair CSV")
    p.add_argument("--no-progress", action="store_true")

    p = sub.add_parser("features", help="learned features of a mesh, saved as .npy")
    p.add_argument("--checkpoint", required=True, help="a checkpoint file, or pretrained:NAME")
    p.add_argument("mesh")
    p.add_argument("-o", "--output", required=True)
    p.add_argument("--cache-dir")

    sub.add_parser("pretrained", help="list the shipped pretrained models (a markdown table of their metadata)")
    return parser


def _train(args) -> int:
    from geofmap_learn.config import TrainConfig, load_config
    from geofmap_learn.training import train

    base = load_config(args.config) if args.config else TrainConfig()
    given = vars(args)  # only the flags actually given are present (argparse.SUPPRESS)
    overrides = {f.name: given[f.name] for f in dataclasses.fields(TrainConfig) if f.name in given}
    cfg = base.replace(**overrides) if overrides else base
    res = train(cfg, resume=args.resume, progress=not args.no_progress)
    print(f"trained {res['step']} steps; checkpoint {res['checkpoint']}; metrics {res['metrics_path']}")
    if "best" in res:
        print(("stopped early (patience); " if res["stopped_early"] else "")
              + (f"best validation at step {res['best_step']}: {res['best']}" if res["best"] else "no validation yet")
              + f"; validation log {res['validation_path']}")
    return 0


def _evaluate(args) -> int:
    from geofmap.io import atomic_write
    from geofmap_learn import pretrained
    from geofmap_learn.evaluate import COLUMNS, SYMMETRIC_COLUMNS, evaluate_model
    from geofmap_learn.training import ShapeStore, load_checkpoint, load_model, open_dataset, resolve_checkpoint

    if args.limit < 0:
        raise ValueError(f"`--limit` must be >= 0 (0: all pairs), got {args.limit}")
    outs = [(flag, Path(p)) for flag, p in (("--output", args.output), ("--csv", args.csv)) if p]
    for flag, p in outs:  # before the evaluation, not after it
        if p.is_dir():
            raise ValueError(f"`{flag}` {p} is a folder, not a file")
    if len(outs) == 2 and outs[0][1].resolve() == outs[1][1].resolve():
        raise ValueError(f"`--output` and `--csv` name the same file {outs[0][1]}")
    ckpt = resolve_checkpoint(args.checkpoint, "--checkpoint")
    state = load_checkpoint(ckpt)
    model, cfg = load_model(state)
    trained_align_to = cfg.align_to
    changes = {}
    if args.dataset and args.dataset != cfg.dataset:
        changes["dataset"] = args.dataset
    if args.root and Path(args.root).resolve() != Path(cfg.root).resolve():
        changes["root"] = args.root
    elif not args.root and not Path(cfg.root).is_dir():
        # shipped models record the root they were trained from, relative to where that was
        raise ValueError(f"the checkpoint's dataset root {cfg.root!r} ({cfg.dataset}) is not a folder here: "
                         f"give the dataset's folder with `--root`")
    if args.align_to is not None:
        changes["align_to"] = "" if args.align_to == "none" else args.align_to
    elif cfg.align_to and changes:
        raise ValueError(f"the checkpoint was trained on shapes turned onto {cfg.align_to!r}'s heading (align_to); "
                         f"with another `--dataset` or `--root`, name the shape to turn onto with "
                         f"`--align-to SHAPE`, or `--align-to none` for the shapes as stored")
    if changes:
        cfg = cfg.replace(**changes)
    dataset = open_dataset(cfg, align_option="`--align-to`" if "align_to" in changes else "the checkpoint's `align_to`")
    if args.symmetric and not dataset.has_symmetry:
        raise ValueError(f"`--symmetric` needs the flipped ground truth (a NAME.sym.vts beside every NAME.vts); "
                         f"{cfg.dataset} at {cfg.root} has {len(dataset.sym_paths)} of {len(dataset.shape_paths)}")
    pairs = dataset.pairs(args.split, args.pairs)
    if args.limit:
        pairs = pairs[:args.limit]
    if not pairs:
        raise ValueError(f"no pairs to evaluate in split {args.split!r} of {cfg.dataset} (`--pairs` {args.pairs})")
    names = sorted({n for p in pairs for n in p})
    if args.cache_dir:
        cache = args.cache_dir
    elif Path(ckpt).resolve().is_relative_to(pretrained.MODEL_DIR.resolve()):
        # a shipped model: never write into the installed package, use the user cache of geofmap
        from geofmap.io import default_cache_dir

        cache = default_cache_dir() / "learn"
    else:
        cache = ckpt.parent / "cache"
    store = ShapeStore(dataset, names, cfg, progress=not args.no_progress, cache_dir=cache)
    meta = {"checkpoint": str(args.checkpoint), "step": int(state["step"]), "dataset": cfg.dataset,
            "split": args.split, "protocol": args.pairs, "n_pairs": len(pairs), "config": cfg.to_dict(),
            "trained_align_to": trained_align_to}
    result = evaluate_model(model, store, pairs, geodesic=args.geodesic, progress=not args.no_progress, meta=meta,
                            symmetric=args.symmetric)
    print(result.table())
    if args.output:
        atomic_write(args.output, lambda fh: fh.write(result.to_json()), mode="w")
    if args.csv:
        import csv

        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=("shape1", "shape2") + COLUMNS + (SYMMETRIC_COLUMNS if args.symmetric else ()))
        w.writeheader()
        w.writerows(result.rows)
        atomic_write(args.csv, lambda fh: fh.write(buf.getvalue()), mode="w")
    return 0


def _features(args) -> int:
    import numpy as np

    from geofmap.io import atomic_write, load_mesh
    from geofmap_learn.evaluate import extract_features
    from geofmap_learn.models import input_features
    from geofmap_learn.training import load_model, operators_for, resolve_checkpoint

    out = Path(args.output)
    if out.suffix != ".npy":
        raise ValueError(f"`--output` must end in .npy, got {out.name}")
    model, cfg = load_model(resolve_checkpoint(args.checkpoint, "--checkpoint"))
    mesh = load_mesh(args.mesh)
    ops = operators_for(mesh, cfg, cache_dir=args.cache_dir)
    feats = extract_features(model, input_features(ops, cfg.input), ops).double().numpy()
    atomic_write(out, lambda fh: np.save(fh, feats, allow_pickle=False))
    print(f"wrote {feats.shape[0]} x {feats.shape[1]} features to {out}")
    return 0


def _pretrained(args) -> int:
    from geofmap_learn import pretrained

    print(pretrained.table())
    return 0


def main(argv=None) -> int:
    """Entry point of ``geofmap-learn``; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        return {"train": _train, "evaluate": _evaluate, "features": _features,
                "pretrained": _pretrained}[args.command](args)
    except (ValueError, TypeError, OSError, ImportError, FloatingPointError) as exc:
        print(f"geofmap-learn {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
