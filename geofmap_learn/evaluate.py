"""Evaluating a trained network on dataset pairs with the core's evaluation and diagnostics.

For every pair: the learned features, the fmap from the fmap layer, the **FM** map (the
adjoint map of the fmap, :func:`geofmap.conversion.fmap_to_p2p`) and the **NN** map
(nearest neighbours in feature space, :func:`geofmap.conversion.features_to_p2p`), their
mean geodesic errors (x100, normalised by the square root of shape 1's area,
:func:`geofmap.evaluation.pair_errors`; both maps share one geodesic pass), and the diagnostics of :mod:`geofmap.diagnostics`
on the fmap (properness, basis alignment) and the features (completeness).
"""

from __future__ import annotations

import contextlib
import json
import time
from dataclasses import dataclass

import numpy as np
import torch

from geofmap import conversion, diagnostics
from geofmap.evaluation import error_curve, geodesic_errors, symmetric_geodesic_errors
from geofmap_learn.modules import DeepFmapNet
from geofmap_learn.operators import Operators, core_basis

__all__ = ["core_basis", "evaluating", "extract_features", "evaluate_model", "LearnedEvaluation", "descriptors", "COLUMNS",
           "SYMMETRIC_COLUMNS"]

COLUMNS = ("fm_error", "nn_error", "properness", "basis_alignment", "completeness1", "completeness2", "seconds")
#: Symmetry-aware FM and NN errors (``evaluate_model(..., symmetric=True)``): point by point the
#: smaller of the errors against the ground truth and against its left-right flip
#: (:func:`geofmap.evaluation.symmetric_geodesic_errors`; forgives swapped sides: a diagnostic,
#: reported beside the plain errors, never in their place).
SYMMETRIC_COLUMNS = ("fm_error_sym", "nn_error_sym")


@contextlib.contextmanager
def evaluating(model: torch.nn.Module):
    """Run a block with ``model`` in eval mode and without gradients, then put back the mode
    each of its submodules was in (also when the block raises).

    Parameters
    ----------
    model : torch.nn.Module
        Any module; a submodule left in eval mode inside a training model stays so.

    Notes
    -----
    Do not ``yield`` from a generator inside the block: eval mode and no-grad would hold
    for the consumer between the yields.

    Examples
    --------
    >>> with evaluating(model):                                    # doctest: +SKIP
    ...     feats = model.features(x, ops)
    """
    if not isinstance(model, torch.nn.Module):
        raise TypeError(f"`model` must be a torch.nn.Module, got {type(model).__name__}")
    modes = [(m, m.training) for m in model.modules()]
    model.eval()
    try:
        with torch.no_grad():
            yield model
    finally:
        for m, was in modes:  # parents before children (modules() order): each ends in its own mode
            m.train(was)


def extract_features(model: DeepFmapNet, x, ops: Operators) -> torch.Tensor:
    """Features of one shape in eval mode (no dropout; BatchNorm layers use the shape's own
    statistics), without gradients; the model's modes are left as they were (:func:`evaluating`)."""
    with evaluating(model):
        return model.features(x, ops)


def descriptors(model: DeepFmapNet, features: torch.Tensor) -> np.ndarray:
    """The features used for NN matching (the paper's ``min ||Pi F1 - F2||``): the model's
    features as float64, L2-normalised per vertex for a model with ``unit_features``.
    :meth:`DeepFmapNet.features` already returns unit rows for those models; the
    normalisation here only matters for raw extractor outputs passed in."""
    f = features
    if model.unit_features:
        f = torch.nn.functional.normalize(f, dim=-1)
    return f.double().cpu().numpy()


@dataclass(frozen=True)
class LearnedEvaluation:
    """Per-pair rows and their means (:data:`COLUMNS`), and the mean cumulative error curves.

    ``curves`` maps ``"thresholds"``, ``"fm"`` and ``"nn"`` to lists: the fraction of
    template points under each normalised geodesic error threshold, averaged over pairs.
    """

    rows: tuple
    meta: dict
    curves: dict

    def mean(self) -> dict:
        """Mean of every column over the pairs (:data:`COLUMNS`, and :data:`SYMMETRIC_COLUMNS`
        when the rows have them)."""
        cols = COLUMNS + tuple(c for c in SYMMETRIC_COLUMNS if self.rows and c in self.rows[0])
        return {c: float(np.mean([r[c] for r in self.rows])) for c in cols}

    def table(self) -> str:
        """A plain-text summary table (means)."""
        m = self.mean()
        head = f"{'pairs':>6} {'FM err':>8} {'NN err':>8} {'proper':>8} {'align':>8} {'compl1':>8} {'s/pair':>8}"
        line = (f"{len(self.rows):>6} {m['fm_error']:8.2f} {m['nn_error']:8.2f} {m['properness']:8.3f} "
                f"{m['basis_alignment']:8.3f} {m['completeness1']:8.3f} {m['seconds']:8.2f}")
        if "fm_error_sym" in m:  # symmetry-aware errors, labelled as such
            head += f" {'FM sym':>8} {'NN sym':>8}"
            line += f" {m['fm_error_sym']:8.2f} {m['nn_error_sym']:8.2f}"
        return head + "\n" + line

    def to_dict(self) -> dict:
        """JSON-ready: ``meta``, ``mean`` and ``pairs``."""
        return {"meta": self.meta, "mean": self.mean(), "pairs": list(self.rows), "curves": self.curves}

    def to_json(self) -> str:
        """:meth:`to_dict` as JSON text."""
        return json.dumps(self.to_dict(), indent=2)


def evaluate_model(model: DeepFmapNet, store, pairs, *, geodesic: str = "dijkstra", progress: bool = False,
                   meta: dict | None = None, symmetric: bool = False) -> LearnedEvaluation:
    """FM and NN errors and diagnostics of a model on dataset pairs.

    Parameters
    ----------
    model : DeepFmapNet
    store : geofmap_learn.training.ShapeStore
        Operators of every shape in ``pairs`` (and its dataset, for the ground truth).
    pairs : sequence of (str, str)
    geodesic : {'dijkstra', 'exact', 'heat'}, default='dijkstra'
    progress : bool, default=False
    meta : dict, optional
        Copied into the result.
    symmetric : bool, default=False
        Also the symmetry-aware errors (:data:`SYMMETRIC_COLUMNS`), from shape 1's
        ``.sym.vts`` (a dataset without them raises).

    Returns
    -------
    LearnedEvaluation
    """
    k = model.k
    pairs = list(pairs)  # read twice below (the check, the loop): an iterator would be used up by the check
    feats, bases, descr = {}, {}, {}
    for name in {n for p in pairs for n in p}:
        if name not in store.ops:
            raise ValueError(f"shape {name!r} of `pairs` is not in the store")
    it = pairs
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(pairs, desc="evaluate", leave=False)
    rows = []
    curve_fm = curve_nn = thresholds = None
    with evaluating(model):  # features and fmap layer in eval mode, once for every pair
        for n1, n2 in it:
            t0 = time.perf_counter()
            for n in (n1, n2):
                if n not in feats:
                    feats[n] = model.features(store.network_input(n), store.ops[n])  # in evaluating
                    bases[n] = core_basis(store.ops[n], k)
                    descr[n] = descriptors(model, feats[n])
            c12 = model.fmap_12(feats[n1], feats[n2], store.ops[n1], store.ops[n2])
            c12 = c12.double().cpu().numpy()
            b1, b2 = bases[n1], bases[n2]
            p2p_fm = conversion.fmap_to_p2p(c12, b1, b2)
            p2p_nn = conversion.features_to_p2p(descr[n1], descr[n2])
            # both maps against the same truth: one geodesic computation serves the two
            mesh1 = store.dataset.mesh(n1)
            vts1, vts2 = store.dataset.ground_truth(n1, n2)
            preds = np.stack([p2p_fm[vts2], p2p_nn[vts2]])
            err_fm, err_nn = geodesic_errors(mesh1, preds, vts1, method=geodesic)
            fm, nn = 100 * float(np.mean(err_fm)), 100 * float(np.mean(err_nn))
            sym = {}
            if symmetric:  # the plain errors are at hand: only the flipped truth costs geodesics
                both = symmetric_geodesic_errors(mesh1, preds, vts1, store.dataset.vts(n1, symmetric=True),
                                                 method=geodesic, errors=np.stack([err_fm, err_nn]))
                sym = {key: 100 * float(np.mean(e)) for key, e in zip(SYMMETRIC_COLUMNS, both)}
            thresholds, frac_fm = error_curve(err_fm)
            curve_fm = curve_fm + frac_fm if curve_fm is not None else frac_fm
            frac_nn = error_curve(err_nn, thresholds)[1]
            curve_nn = curve_nn + frac_nn if curve_nn is not None else frac_nn
            f1 = feats[n1].double().cpu().numpy()
            f2 = feats[n2].double().cpu().numpy()
            rows.append({
                "shape1": n1, "shape2": n2, "fm_error": fm, "nn_error": nn,
                "properness": float(diagnostics.properness(c12, b1, b2)),
                "basis_alignment": float(diagnostics.basis_alignment(c12, b1, b2)),
                "completeness1": float(diagnostics.completeness(f1, b1)),
                "completeness2": float(diagnostics.completeness(f2, b2)),
                "seconds": time.perf_counter() - t0, **sym,
            })
    curves = {}
    if rows:
        curves = {"thresholds": thresholds.tolist(), "fm": (curve_fm / len(rows)).tolist(),
                  "nn": (curve_nn / len(rows)).tolist()}
    return LearnedEvaluation(tuple(rows), dict(meta or {}), curves)
