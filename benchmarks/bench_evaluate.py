"""Wall time of ``geofmap evaluate`` on the whole FAUST_r test set, serial and with ``-j 2``.

Run from the repository root, on an otherwise idle machine:

    .venv/bin/python benchmarks/bench_evaluate.py [--pipeline wks-fmap] [--jobs 1 2]

Options: ``--pipeline`` (default ``wks-fmap``), ``--jobs`` (the ``-j`` values timed, default
1 and 2), ``--limit N`` (only the first N of the 190 pairs), ``--data DIR``, ``--out FILE``.
Exits 0 with a message when the data is absent.

Protocol: every test shape's eigenbasis is first computed into a fresh cache folder
(``laplacian_basis`` with the pipeline's basis size, untimed), so that every timed run reads
the same cached bases, as a user's second run does; then, for each ``-j`` value, the command
``geofmap evaluate --dataset FAUST_r --root ... --pipeline P -j J --cache-dir C -o OUT --quiet``
runs as a subprocess, timed by wall clock. The table gives the wall time, the time per pair
and the mean error of each run (the runs must agree exactly).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _common as cm


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--pipeline", default="wks-fmap")
    p.add_argument("--jobs", type=int, nargs="+", default=[1, 2])
    p.add_argument("--limit", type=int, default=0)
    cm.add_data_args(p)
    args = p.parse_args(argv)
    faust = cm.faust_or_skip(args)

    from geofmap import datasets, pipeline, spectral

    ds = datasets.faust_r(faust)
    pairs = ds.pairs("test", "unordered")
    if args.limit:
        pairs = pairs[:args.limit]
    pipe = pipeline.get_pipeline(args.pipeline)
    load_start, env_line = cm.loadavg(), cm.thread_summary()
    rows, means = [], []
    with tempfile.TemporaryDirectory() as tmp:
        cache = Path(tmp) / "cache"
        t0 = time.perf_counter()
        shapes = sorted({n for pr in pairs for n in pr})
        for name in shapes:
            spectral.laplacian_basis(ds.mesh(name), pipe.basis_size, cache_dir=cache)
        t_bases = time.perf_counter() - t0
        for jobs in args.jobs:
            out = Path(tmp) / f"out_j{jobs}"
            cmd = [sys.executable, "-m", "geofmap.cli", "evaluate", "--dataset", "FAUST_r", "--root", str(faust),
                   "--pipeline", args.pipeline, "-j", str(jobs), "--cache-dir", str(cache), "-o", str(out), "--quiet"]
            if args.limit:
                cmd += ["--limit", str(args.limit)]
            t0 = time.perf_counter()
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
            wall = time.perf_counter() - t0
            summary = json.loads((out / "summary.json").read_text())
            mean = summary["mean_x100"]
            means.append(mean)
            rows.append([f"-j {jobs}", len(pairs), f"{wall:.1f}", f"{wall / len(pairs):.2f}", f"{mean:.4f}"])
    same = "yes" if len(set(map(str, means))) == 1 else "NO"
    text = "\n".join([
        "# bench_evaluate", "",
        "command: python benchmarks/bench_evaluate.py " + " ".join(sys.argv[1:] if argv is None else argv),
        cm.versions("numpy", "scipy"), env_line, f"at start: {load_start}; at end: {cm.loadavg()}", "",
        f"`geofmap evaluate --dataset FAUST_r --pipeline {args.pipeline}` on {len(pairs)} test pairs, bases of the "
        f"{len(shapes)} shapes cached beforehand ({t_bases:.1f} s, not in the times below)", "",
        cm.markdown_table(["run", "pairs", "wall s", "s / pair", "mean error x100"], rows), "",
        f"identical mean errors across runs: {same}",
    ])
    cm.emit(text, args.out)
    return 0 if same == "yes" else 1


if __name__ == "__main__":
    raise SystemExit(main())
