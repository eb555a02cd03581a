"""Helpers shared by the benchmark scripts (not part of the library).

The scripts import this module as ``_common``: run them as ``python benchmarks/NAME.py``
so that ``benchmarks/`` is on ``sys.path``.
"""

from __future__ import annotations

import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

#: Where the research benchmarks live: ``$GEOFMAP_DATA``, else ``../shared/data`` beside the repo.
DEFAULT_DATA = Path(os.environ.get("GEOFMAP_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))


def faust_dir(data_root) -> Path | None:
    """``data_root/FAUST_r`` if it holds shapes and correspondences, else None."""
    d = Path(data_root) / "FAUST_r"
    if (d / "shapes").is_dir() and (d / "corres").is_dir():
        return d
    return None


def add_data_args(parser) -> None:
    """The ``--data`` and ``--out`` options every benchmark takes."""
    parser.add_argument("--data", default=str(DEFAULT_DATA), help="folder that holds FAUST_r/")
    parser.add_argument("--out", default=None, help="also write the report to this file")


def faust_or_skip(args) -> Path:
    """``args.data/FAUST_r``, or print why the benchmark is skipped and exit 0."""
    faust = faust_dir(args.data)
    if faust is None:
        skip_no_data(args.data)
    return faust


def skip_no_data(data_root) -> None:
    """Print why the benchmark is skipped and exit with status 0."""
    print(f"SKIPPED: FAUST_r not found under {data_root} (set GEOFMAP_DATA or --data to the folder "
          "that holds FAUST_r/); nothing was measured.")
    sys.exit(0)


def load_vts(faust: Path, name: str) -> np.ndarray:
    """0-based vertex index of shape ``name`` for every template point."""
    return np.loadtxt(faust / "corres" / f"{name}.vts", dtype=np.int64) - 1


def select_pairs(faust: Path, n_pairs: int):
    """``n_pairs`` pairs of ``test_pairs.txt``: those with both shapes in 080-099 if any,
    else the first lines of the file. Returns (pairs, how they were chosen)."""
    lines = [ln.split("\t") for ln in (faust / "test_pairs.txt").read_text().splitlines() if ln.strip()]
    pairs = [(a.strip(), b.strip()) for a, b in lines]

    def in_test_split(name):
        try:
            return 80 <= int(name.rsplit("_", 1)[1]) <= 99
        except (IndexError, ValueError):
            return False

    test = [p for p in pairs if in_test_split(p[0]) and in_test_split(p[1])]
    if test:
        return test[:n_pairs], "first pairs of test_pairs.txt with both shapes in 080-099"
    return pairs[:n_pairs], "first lines of test_pairs.txt (no pair has both shapes in 080-099)"


def thread_summary() -> str:
    """One line: OPENBLAS_NUM_THREADS, os.cpu_count() and what threadpoolctl sees."""
    env = os.environ.get("OPENBLAS_NUM_THREADS", "unset")
    omp = os.environ.get("OMP_NUM_THREADS", "unset")
    try:
        from threadpoolctl import threadpool_info

        pools = ", ".join(f"{p['internal_api']}({p.get('prefix', '')})={p['num_threads']}" for p in threadpool_info())
    except Exception as err:  # pragma: no cover - threadpoolctl is a core dependency
        pools = f"threadpoolctl unavailable ({err})"
    return (f"OPENBLAS_NUM_THREADS={env}, OMP_NUM_THREADS={omp}, os.cpu_count()={os.cpu_count()}; "
            f"thread pools: {pools}; at start {loadavg()}")


def loadavg() -> str:
    """The machine's load averages (other processes share the cores: read timings with it)."""
    try:
        return "load average (1, 5, 15 min) " + ", ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:  # pragma: no cover - not on every platform
        return "load average unavailable"


def versions(*modules) -> str:
    parts = [f"python {platform.python_version()}"]
    from importlib import metadata

    dist_names = {"pyFM": "pyfmaps", "sklearn": "scikit-learn"}
    for name in modules:
        try:
            mod = __import__(name)
        except ImportError:
            parts.append(f"{name} (not installed)")
            continue
        try:  # the installed distribution's version first: some modules report a stale one
            version = metadata.version(dist_names.get(name, name))
        except metadata.PackageNotFoundError:
            version = getattr(mod, "__version__", "?")
        parts.append(f"{name} {version}")
    return ", ".join(parts)


def timed(fn, *args, **kwargs):
    """(seconds, result) of one call."""
    t = time.perf_counter()
    out = fn(*args, **kwargs)
    return time.perf_counter() - t, out


def median_time(fn, *, repeat=3, budget=None):
    """(median seconds, last result) over ``repeat`` calls; stops early once the calls so
    far took more than ``budget`` seconds (at least one call is always made)."""
    times, out, spent = [], None, 0.0
    for _ in range(repeat):
        t, out = timed(fn)
        times.append(t)
        spent += t
        if budget is not None and spent > budget:
            break
    return statistics.median(times), len(times), out


def markdown_table(header, rows) -> str:
    cells = [[str(c) for c in header]] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    fmt = lambda r: "| " + " | ".join(c.ljust(w) for c, w in zip(r, widths)) + " |"  # noqa: E731
    sep = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    return "\n".join([fmt(cells[0]), sep] + [fmt(r) for r in cells[1:]])


def emit(text: str, out: str | None) -> None:
    """Print ``text``; also write it to ``out`` when given."""
    print(text)
    if out:
        from geofmap.io import atomic_write

        atomic_write(out, lambda fh: fh.write((text + "\n").encode()))
