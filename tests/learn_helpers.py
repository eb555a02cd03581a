"""Helpers shared by the geofmap_learn tests (torch is imported by the caller's importorskip first)."""

import numpy as np
import torch

from geofmap_learn.operators import Operators


def with_gradients(ops: Operators, gx, gy) -> Operators:
    """``ops`` with other (dense or sparse) gradient operators."""
    return Operators(ops.vertices, ops.faces, ops.mass, ops.evals, ops.evecs, gx.to_sparse(), gy.to_sparse(),
                     ops.scale)


def rotate_frames(ops: Operators, seed: int = 1) -> Operators:
    """The same operators in tangent frames turned by a random angle at every vertex: each
    vertex's gradient coordinates rotate, ``g -> exp(-i theta) g``."""
    gx, gy = ops.grad_x.to_dense(), ops.grad_y.to_dense()
    theta = torch.rand(ops.n_vertices, 1, dtype=gx.dtype, generator=torch.Generator().manual_seed(seed)) * 2 * np.pi
    c, s = torch.cos(theta), torch.sin(theta)
    return with_gradients(ops, c * gx + s * gy, -s * gx + c * gy)
