"""geofmap_learn speed and memory: one training iteration on a FAUST_r pair, and the soft-map
memory of a 50k-vertex pair, against the naive dense implementation a user would write.

Run from the repository root (needs torch):

    .venv/bin/python benchmarks/bench_learn.py                 # torch's default threads (2 here)
    .venv/bin/python benchmarks/bench_learn.py --threads 1

Options: ``--repeat 5`` (timed iterations per row, after 2 untimed warm-up ones),
``--sizes 2000 5000 10000 50000`` (soft-map table), ``--skip-train`` / ``--skip-memory``,
``--skip-dropout``, ``--roofline`` (the dense-product table below), ``--only TEXT ...`` (training
rows whose label contains one of the texts, e.g. ``--only DGCNN``), ``--data DIR`` (the folder
holding ``FAUST_r/``), ``--out FILE`` (also write the report).
Exits 0 with a message when FAUST_r is absent (the memory table still runs: it needs no data).

Table 1, one training iteration = forward of both shapes + fmap layer (k=30, resolvent
1e-3) + loss + backward + Adam step, on the pair tr_reg_000 / tr_reg_001 of FAUST_r
(about 5k vertices each), operators precomputed (cached) and excluded, augmentation
included. Rows: DiffusionNet width 128 / 4 blocks / xyz input, without properness, with
feature-based properness (the target row: <= 0.6 s), with adjoint properness; DGCNN without
anything (also laid out as the reference DGCNN code does: the edge input formed and the
global feature copied to every point, to show what the per-point products save), and with
feature-based properness + smoothing (j=128); DeltaConv the same two ways. Median and min of ``--repeat`` iterations.

Table 2, soft proper fmaps of both directions (``soft_proper_fmaps``, 128-d unit features,
k=30) forward + backward: peak resident memory above the process's baseline (measured in a
fresh subprocess per row with ``resource.getrusage``), and time, for geofmap_learn's
default path (unit features: one shared exponential for both directions, by blocks of rows,
recomputed in the backward pass), its ``dense=False`` path (two chunked soft maps with
recomputation, the path of scores without the shared exponential) and the naive dense
autograd formula ``softmax(F2 F1^T / tau) @ Phi1`` (both directions); the naive rows whose
matrices would not fit in memory are not run and say so.

With ``--roofline``, an estimated floor for each training row: a dispatch mode counts the
FLOPs of the dense products (``mm``, ``addmm``, ``bmm``, ``baddbmm``; the DGCNN k-NN
distances are ``addmm`` and are included) of one iteration, forward and backward, and
dividing by the best ``torch.mm`` rate measured in the same run (the best of the four
:data:`GEMM_SHAPES`, not the machine's peak) estimates the time those products need at that
rate. Sparse products, ``topk``, element-wise work and Adam are not in it. The count is of
the code as it is, including any deliberate recomputation (the soft maps recompute their
score blocks in the backward pass instead of storing ``n x n`` matrices). ``bound /
measured`` near 1 means the step is as fast as its dense products allow at that rate.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

from _common import add_data_args, emit, faust_dir, loadavg, markdown_table, thread_summary, versions

CONFIGS = [
    ("DiffusionNet, no properness", {"extractor": "diffusionnet", "properness": "none"}),
    ("DiffusionNet + feature properness", {"extractor": "diffusionnet", "properness": "feature"}),
    ("DiffusionNet + adjoint properness", {"extractor": "diffusionnet", "properness": "adjoint"}),
    ("DGCNN, no properness, no smoothing", {"extractor": "dgcnn", "properness": "none"}),
    ("DGCNN, no properness, no smoothing, reference layout (edge input, global feature copied)",
     {"extractor": "dgcnn", "properness": "none", "_reference_layout": True}),
    ("DGCNN + feature properness + smoothing", {"extractor": "dgcnn", "properness": "feature", "smooth": True}),
    ("DeltaConv, no properness, no smoothing", {"extractor": "deltaconv", "properness": "none"}),
    ("DeltaConv + feature properness + smoothing", {"extractor": "deltaconv", "properness": "feature",
                                                    "smooth": True}),
]


def _explicit_edge_conv(layers, x, idx):
    """EdgeConv as the reference DGCNN code lays it out: the ``(n, k, 2c)`` edge input
    ``[x_j - x_i, x_i]`` formed, every layer applied per edge, ``amax`` over neighbours (the
    same function as ``geofmap_learn.models._edge_conv``, which applies the first linear
    map per point)."""
    import torch

    nbr = x[idx]
    h = torch.cat([nbr - x[:, None, :], x[:, None, :].expand_as(nbr)], dim=-1)
    for layer in layers:
        h = layer(h)
    return h.amax(dim=1)


def _concatenated_head(net, local, ops, hook, first_hook):
    """The segmentation head as the reference code lays it out: the global feature copied to
    every point and concatenated (the same function as ``models._segmentation_head``, which
    computes the first layer's product with the global feature once)."""
    import torch

    g = net.glob(local).amax(dim=0, keepdim=True).expand(local.shape[0], -1)
    h = torch.cat([g, local], dim=-1)
    for i, layer in enumerate(net.head):
        h = layer(h)
        if i < 2:
            h = net.drop(h)
        h = hook(first_hook + i, h, ops)
    return net.last(h)


def _training_steps(faust: Path, cache: Path, only=None):
    """Yield ``(label, vertices, step)`` for every selected config; ``step()`` runs one
    training iteration (forward of both shapes, loss, backward, Adam)."""
    import torch

    from geofmap_learn import models
    from geofmap_learn.config import TrainConfig
    from geofmap_learn.training import ShapeStore, augment, build_model, open_dataset, pair_losses

    fast = models._edge_conv, models._segmentation_head
    try:
        for label, over in CONFIGS:
            if only and not any(o.lower() in label.lower() for o in only):
                continue
            over = dict(over)
            reference = over.pop("_reference_layout", False)
            models._edge_conv, models._segmentation_head = (
                (_explicit_edge_conv, _concatenated_head) if reference else fast)
            cfg = TrainConfig(dataset="FAUST_r", root=str(faust), loss="unsupervised", **over)
            ds = open_dataset(cfg)
            names = ("tr_reg_000", "tr_reg_001")
            store = ShapeStore(ds, names, cfg, cache_dir=cache)
            torch.manual_seed(0)
            model = build_model(cfg)
            opt = torch.optim.Adam(model.parameters(), lr=1e-3)
            gen = torch.Generator().manual_seed(0)
            o1, o2 = store.ops[names[0]], store.ops[names[1]]

            def step(model=model, opt=opt, gen=gen, o1=o1, o2=o2, cfg=cfg):
                out = model(augment(o1.vertices, cfg, gen), augment(o2.vertices, cfg, gen), o1, o2)
                loss = pair_losses(out, cfg)["loss"]
                opt.zero_grad()
                loss.backward()
                opt.step()

            yield label, f"{o1.n_vertices} / {o2.n_vertices}", step
    finally:
        models._edge_conv, models._segmentation_head = fast


def _time_steps(step, repeat: int, warmup: int = 2):
    times = []
    for it in range(repeat + warmup):
        t = time.perf_counter()
        step()
        if it >= warmup:
            times.append(time.perf_counter() - t)
    return times


def train_table(faust: Path, repeat: int, cache: Path, only=None):
    rows = []
    for label, verts, step in _training_steps(faust, cache, only):
        times = _time_steps(step, repeat)
        rows.append([label, verts, f"{statistics.median(times):.3f}", f"{min(times):.3f}", len(times)])
    return rows


#: GEMM shapes (m, k, n) timed for the machine's dense float32 rate: two of a DiffusionNet
#: block (a vertex MLP layer, a transfer to 128 eigenfunctions), the soft map's score
#: product, and a large square product (the most favourable case).
GEMM_SHAPES = [(5000, 384, 128), (128, 5000, 128), (5000, 128, 5000), (2048, 2048, 2048)]


def gemm_rates(repeat: int = 5):
    """``[(shape, GFLOP/s)]``: the median rate of ``torch.mm`` on each of :data:`GEMM_SHAPES`."""
    import torch

    g = torch.Generator().manual_seed(0)
    out = []
    for m, k, n in GEMM_SHAPES:
        a, b = torch.randn(m, k, generator=g), torch.randn(k, n, generator=g)
        c = torch.empty(m, n)
        reps = max(3, int(2e10 // (2 * m * k * n)))  # at least about 20 GFLOP per timing
        times = []
        for _ in range(repeat + 1):
            t = time.perf_counter()
            for _ in range(reps):
                torch.mm(a, b, out=c)
            times.append((time.perf_counter() - t) / reps)
        out.append(((m, k, n), 2.0 * m * k * n / statistics.median(times[1:]) / 1e9))
    return out


_DENSE_PRODUCTS = {"aten.mm": (0, 1), "aten.addmm": (1, 2), "aten.bmm": (0, 1), "aten.baddbmm": (1, 2)}
_SPARSE_PRODUCTS = ("aten.mm", "aten.addmm", "aten._sparse_addmm")


def count_products(step):
    """``(dense, sparse, seconds)`` of the matrix products in one call of ``step()``: FLOPs
    of the dense ``mm`` / ``addmm`` / ``bmm`` / ``baddbmm`` at ``2 m k n`` (batched: times
    the batch), FLOPs of the products with a sparse operand at ``2 nnz`` per column of the
    dense one, and the seconds spent in the dense products (each call timed; CPU kernels are
    synchronous).

    (torch's own ``FlopCounterMode`` counts some products with a sparse ``n x n`` operand as
    dense ones, for DiffusionNet's gradient operators about a hundred GFLOP a step that do
    not happen, and misses others.)
    """
    import torch
    from torch.utils._python_dispatch import TorchDispatchMode

    totals = {"dense": 0, "sparse": 0, "seconds": 0.0}

    class Counter(TorchDispatchMode):
        def __torch_dispatch__(self, func, types, args=(), kwargs=None):
            name = str(func.overloadpacket)
            tensors = [a for a in args if isinstance(a, torch.Tensor)]
            sparse = [t for t in tensors if t.layout != torch.strided]
            if sparse and name in _SPARSE_PRODUCTS:
                i, j = (1, 2) if name in ("aten.addmm", "aten._sparse_addmm") else (0, 1)
                a, b = args[i], args[j]
                # sparse @ dense: 2 nnz per column of the dense factor; dense @ sparse: per row
                other = b.shape[1] if a.layout != torch.strided else a.shape[0]
                totals["sparse"] += 2 * (a if a.layout != torch.strided else b)._nnz() * other
            elif not sparse and name in _DENSE_PRODUCTS:
                i, j = _DENSE_PRODUCTS[name]
                a, b = args[i], args[j]
                batch = a.shape[0] if a.dim() == 3 else 1
                totals["dense"] += 2 * batch * a.shape[-2] * a.shape[-1] * b.shape[-1]
                t = time.perf_counter()
                out = func(*args, **(kwargs or {}))
                totals["seconds"] += time.perf_counter() - t
                return out
            return func(*args, **(kwargs or {}))

    with Counter():
        step()
    return totals["dense"], totals["sparse"], totals["seconds"]


def roofline_table(faust: Path, repeat: int, cache: Path, only=None):
    """One row per config: the FLOPs of the dense products of one training step (forward
    and backward, :func:`count_products`), the time they need at the best GEMM rate measured
    in the run (an estimated floor for these products; sparse products, ``topk``,
    element-wise work and Adam come on top), the measured step
    and the ratio of the two; also the seconds the step's dense products took, timed one by
    one (at the rates torch reaches on those shapes)."""
    rates = gemm_rates()
    best = max(r for _, r in rates)
    rows = []
    for label, verts, step in _training_steps(faust, cache, only):
        if "reference layout" in label:
            continue
        step()  # warm-up (operators, k-d trees, allocator)
        dense, sparse, in_products = count_products(step)
        times = _time_steps(step, repeat, warmup=0)
        med = statistics.median(times)
        bound = dense / 1e9 / best
        rows.append([label, verts, f"{dense / 1e9:.1f}", f"{sparse / 1e9:.2f}", f"{bound:.3f}", f"{in_products:.3f}",
                     f"{med:.3f}", f"{bound / med:.2f}"])
    gemm = [[f"{m} x {k} @ {k} x {n}", f"{r:.1f}"] for (m, k, n), r in rates]
    return rows, gemm, best


_CHILD = r"""
import json, resource, sys, time, torch
n, mode, threads = int(sys.argv[1]), sys.argv[2], int(sys.argv[3])
if threads: torch.set_num_threads(threads)
from geofmap_learn import functional as Fm
g = torch.Generator().manual_seed(0)
f1 = torch.nn.functional.normalize(torch.randn(n, 128, generator=g), dim=-1).requires_grad_()
f2 = torch.nn.functional.normalize(torch.randn(n, 128, generator=g), dim=-1).requires_grad_()
phi1, phi2 = torch.randn(n, 30, generator=g), torch.randn(n, 30, generator=g)
m1 = m2 = torch.full((n,), 1.0 / n)
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t = time.perf_counter()
if mode == "naive":
    p21 = torch.softmax(f2 @ f1.T / 0.07, dim=1)
    p12 = torch.softmax(f1 @ f2.T / 0.07, dim=1)
    c12 = phi2.T @ (m2[:, None] * (p21 @ phi1))
    c21 = phi1.T @ (m1[:, None] * (p12 @ phi2))
else:
    assert mode != "default" or Fm._shared_exp_shift(f1, f2, 0.07) is not None  # the shared-exp. path
    c12, c21 = Fm.soft_proper_fmaps(f1, f2, phi1, phi2, m1, m2, dense=None if mode == "default" else False)
(c12.square().sum() + c21.square().sum()).backward()
dt = time.perf_counter() - t
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"seconds": dt, "peak_mib": (peak - base) / 1024}))
"""


def dropout_table(repeat=50):
    """DiffusionNet's dropout mask (p = 0.5) on one 5000 x 128 activation: the bits of random
    words (``models._fair_bits``, what ``_Dropout`` uses) against ``rand_like(x) >= 0.5``."""
    import torch

    from geofmap_learn.models import _fair_bits

    x = torch.randn(5000, 128)
    rows = []
    for label, fn in (("rand_like(x) >= 0.5", lambda: torch.rand_like(x) >= 0.5),
                      ("models._fair_bits (32 bits a draw)", lambda: _fair_bits(x.shape, x.device))):
        fn()
        times = []
        for _ in range(repeat):
            t = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t)
        rows.append([label, f"{1e3 * statistics.median(times):.2f}", f"{1e3 * min(times):.2f}", repeat])
    return rows


def memory_table(sizes, threads, budget_gib=20.0):
    labels = {"default": "geofmap_learn (shared exp., blocks)", "chunked": "geofmap_learn, dense=False (chunked)",
              "naive": "naive dense"}
    rows = []
    for n in sizes:
        for mode in ("default", "chunked", "naive"):
            label = labels[mode]
            need_gib = 5 * n * n * 4 / 2**30  # scores + two softmaxes + their saved outputs, float32
            if mode == "naive" and need_gib > budget_gib:
                rows.append([n, label, "not run", f"needs ~{need_gib:.0f} GiB", ""])
                continue
            res = subprocess.run([sys.executable, "-c", _CHILD, str(n), mode, str(threads)],
                                 capture_output=True, text=True, timeout=3600)
            if res.returncode != 0:
                rows.append([n, label, "failed", res.stderr.strip().splitlines()[-1][:60] if res.stderr else "", ""])
                continue
            out = json.loads(res.stdout.strip().splitlines()[-1])
            rows.append([n, label, f"{out['seconds']:.2f}", f"{out['peak_mib']:.0f}", f"{n * n * 4 / 2**20:.0f}"])
    return rows


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_data_args(p)
    p.add_argument("--threads", type=int, default=0, help="torch threads (0: default)")
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--sizes", type=int, nargs="+", default=[2000, 5000, 10000, 50000])
    p.add_argument("--skip-train", action="store_true")
    p.add_argument("--skip-memory", action="store_true")
    p.add_argument("--skip-dropout", action="store_true")
    p.add_argument("--roofline", action="store_true",
                   help="also count the dense FLOPs of each training row and compare with the GEMM rate")
    p.add_argument("--only", nargs="+", metavar="TEXT",
                   help="training rows whose label contains one of these (case-insensitive)")
    args = p.parse_args(argv)
    import torch

    if args.threads:
        torch.set_num_threads(args.threads)
    lines = ["# bench_learn", "", f"command: python benchmarks/bench_learn.py {' '.join(sys.argv[1:])}".rstrip(),
             versions("numpy", "scipy", "torch"), f"torch threads: {torch.get_num_threads()}; {thread_summary()}", ""]
    if not args.skip_train:
        faust = faust_dir(args.data)
        if faust is None:
            lines.append(f"Table 1 SKIPPED: FAUST_r not found under {args.data}.")
        else:
            rows = train_table(faust, args.repeat, Path(__file__).resolve().parent / "results" / "cache",
                               args.only)
            lines += ["## Training iteration (forward + backward + Adam), FAUST_r tr_reg_000 / tr_reg_001", "",
                      markdown_table(["config", "vertices", "median s", "min s", "iterations"], rows),
                      "", f"after: {loadavg()}", ""]
            if args.roofline:
                rrows, gemm, best = roofline_table(faust, args.repeat,
                                                   Path(__file__).resolve().parent / "results" / "cache", args.only)
                lines += ["## Dense float32 products, torch.mm (median of 5 timings)", "",
                          markdown_table(["product", "GFLOP/s"], gemm), "",
                          f"## Training iteration against its dense products (at the best rate, {best:.1f} GFLOP/s)",
                          "",
                          markdown_table(["config", "vertices", "dense GFLOP (fwd + bwd)",
                                          "sparse GFLOP", "lower bound s", "s in dense products",
                                          "measured median s", "bound / measured"], rrows),
                          "", f"after: {loadavg()}", ""]
    if not args.skip_dropout:
        lines += ["## Dropout mask, p = 0.5, one 5000 x 128 activation (16 a DiffusionNet training step)", "",
                  markdown_table(["mask", "median ms", "min ms", "repeats"], dropout_table()), ""]
    if not args.skip_memory:
        rows = memory_table(args.sizes, args.threads)
        lines += ["## Soft proper fmaps, both directions, forward + backward (128-d features, k=30)", "",
                  markdown_table(["n1 = n2", "implementation", "seconds", "peak MiB above baseline",
                                  "one n x n float32 matrix, MiB"], rows), "", f"after: {loadavg()}"]
    emit("\n".join(lines), args.out)


if __name__ == "__main__":
    main()
