"""Where the time of the feature-based proper fmaps goes: a torch profile of
``soft_proper_fmaps`` (both directions, dense path) forward + backward on a random pair.

Run from the repository root (needs torch)::

    .venv/bin/python benchmarks/profile_soft_maps.py [--n 5000] [--threads 1]

Prints the mean time of ``--repeat`` calls and the profiler's table of operators sorted by
self time, plus the FLOP count of the matrix products (``2 n1 n2 (p + k)`` forward, twice
that backward) and the rate it implies.
"""

from __future__ import annotations

import argparse
import time


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=5000, help="vertices of each shape")
    p.add_argument("--features", type=int, default=128)
    p.add_argument("--k", type=int, default=30)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--repeat", type=int, default=3)
    a = p.parse_args(argv)

    import torch
    from torch.profiler import profile

    from geofmap_learn import functional as Fm

    torch.set_num_threads(a.threads)
    gen = torch.Generator().manual_seed(0)
    n, d, k = a.n, a.features, a.k
    f1 = torch.nn.functional.normalize(torch.randn(n, d, generator=gen), dim=1).requires_grad_()
    f2 = torch.nn.functional.normalize(torch.randn(n, d, generator=gen), dim=1).requires_grad_()
    e1, e2 = torch.randn(n, k, generator=gen), torch.randn(n, k, generator=gen)
    m1, m2 = torch.rand(n, generator=gen), torch.rand(n, generator=gen)

    def step():
        c12, c21 = Fm.soft_proper_fmaps(f1, f2, e1, e2, m1, m2)
        (c12.square().sum() + c21.square().sum()).backward()

    step()
    t0 = time.perf_counter()
    for _ in range(a.repeat):
        step()
    sec = (time.perf_counter() - t0) / a.repeat
    with profile() as prof:
        step()
    events = prof.key_averages()
    mm = sum(e.self_cpu_time_total for e in events if e.key == "aten::mm") / 1e6
    flop = 2.0 * n * n * (d + 2 * k) * 3  # scores, two transfers; backward twice the forward
    print(f"n1 = n2 = {n}, {d} features, k = {k}, torch threads {torch.get_num_threads()}")
    print(f"forward + backward: {sec:.3f} s (mean of {a.repeat})")
    print(f"matrix products: {flop / 1e9:.1f} GFLOP in {mm:.3f} s of profiled self time "
          f"({flop / mm / 1e9:.0f} GFLOP/s)")
    print(events.table(sort_by="self_cpu_time_total", row_limit=8))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
