"""The input scale of DeltaConv's first layer, with and without the operator normalisation.

    .venv/bin/python benchmarks/bench_deltaconv_scale.py [--shapes tr_reg_000 tr_reg_080] [--data DIR] [--out FILE]

DeltaConv's first layer concatenates, per point, the xyz input with div, curl and the norm
of its gradient (the scalar stream) and the gradient with its Hodge Laplacian, itself and
its 90-degree turn (the vector stream); a linear layer then mixes them. This script prints
the root mean square over points and channels of every block of the first two layers of
an untrained DeltaConv (default configuration, seed 0; layer 2 sees layer 1's outputs), on
FAUST_r shapes as the training code prepares them (unit area, tangent-gradient operators,
no augmentation), once with the raw tangent gradient ``G`` and once with ``G / |G|_inf``
(``models.gradient_operator_norm``, the ``normalize_operators=True`` default of ``DeltaConv``).
Blocks whose scale differs by orders of magnitude make the linear layer at initialisation
(and the gradient steps after it) see mostly the largest one. Exits 0 with a message when
FAUST_r is absent.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from _common import add_data_args, emit, faust_or_skip, markdown_table, versions


def block_scales(x, v, ops, scale: float):
    """``[(block, rms)]`` of a DeltaConv layer's inputs: scalars ``x``, vectors ``v``, the
    operators of ``scale G``."""
    import torch

    from geofmap_learn.models import _vector_norm, hodge_laplacian, tangent_curl, tangent_div, tangent_grad

    def rms(t):
        return float(torch.sqrt((t * t).mean()))

    def vrms(w):
        return float(torch.sqrt((w[0] ** 2 + w[1] ** 2).mean()))

    g = tangent_grad(x, ops, operator_scale=scale)
    return [("scalar: x", rms(x)), ("scalar: div v", rms(tangent_div(v, ops, operator_scale=scale))),
            ("scalar: curl v", rms(tangent_curl(v, ops, operator_scale=scale))), ("scalar: |v|", rms(_vector_norm(v))),
            ("vector: v", vrms(v)), ("vector: Hodge Laplacian of v", vrms(hodge_laplacian(v, ops, operator_scale=scale))),
            ("vector: grad x (and J grad x)", vrms(g))]


def layer_inputs(ops, normalize: bool, seed: int = 0):
    """``[(layer, block, rms)]`` for the first two layers of an untrained default DeltaConv
    (seed ``seed``): layer 1 sees xyz and its gradient, layer 2 the outputs of layer 1."""
    import torch

    from geofmap_learn.models import DeltaConv, _fixed_knn, tangent_grad

    torch.manual_seed(seed)
    model = DeltaConv(normalize_operators=normalize).double().eval()
    ops = ops.to(dtype=torch.float64)
    scale = model.operator_scale(ops)
    x = ops.vertices
    v = tangent_grad(x, ops, operator_scale=scale)
    out = [("1", b, r) for b, r in block_scales(x, v, ops, scale)]
    with torch.no_grad():
        h, w = model.layers[0](x, v, ops, _fixed_knn(ops, model.k), scale)
        out += [("2", b, r) for b, r in block_scales(h, w, ops, scale)]
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_data_args(p)
    p.add_argument("--shapes", nargs="+", default=["tr_reg_000", "tr_reg_080"])
    args = p.parse_args(argv)
    faust = faust_or_skip(args)

    from geofmap_learn.config import TrainConfig
    from geofmap_learn.models import gradient_operator_norm
    from geofmap_learn.training import ShapeStore, open_dataset

    cfg = TrainConfig(dataset="FAUST_r", root=str(faust), loss="unsupervised", extractor="deltaconv")
    store = ShapeStore(open_dataset(cfg), args.shapes, cfg,
                       cache_dir=Path(__file__).resolve().parent / "results" / "cache")
    rows = []
    for name in args.shapes:
        ops = store.ops[name]
        norm = gradient_operator_norm(ops)
        for (layer, block, a), (_, _, b) in zip(layer_inputs(ops, False), layer_inputs(ops, True)):
            rows.append([f"{name} (n={ops.n_vertices}, |G|_inf={norm:.1f})", layer, block, f"{a:.3g}", f"{b:.3g}"])
    lines = ["# bench_deltaconv_scale", "",
             f"command: python benchmarks/bench_deltaconv_scale.py --shapes {' '.join(args.shapes)}",
             versions("numpy", "scipy", "torch"), "",
             "## RMS of the input blocks of DeltaConv's first two layers (untrained, seed 0, eval mode)", "",
             markdown_table(["shape", "layer", "block", "raw G", "G / |G|_inf"], rows)]
    emit("\n".join(lines), args.out)


if __name__ == "__main__":
    main()
