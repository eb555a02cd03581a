"""The adjoint variant's soft map: the scalar product of eq. 6 against the adjoint method's nearest neighbours.

The adjoint method (Ezuz & Ben-Chen 2017, Pai et al. 2021) sends vertex i of shape 2 to the row
of ``Phi1`` **nearest** to row i of ``Phi2 C12``. Eq. 6 of the paper softmaxes the **scalar
product** ``<(Phi2 C12)_i, Phi1_j> / tau``; its tau -> 0 limit is the argmax of the scalar
product, which differs from the nearest neighbour by ``-||Phi1_j||^2 / 2`` and so favours the
vertices where the first eigenfunctions are large. The feature-based variant does not meet the
question: its features are unit rows, for which both orders agree.

For the first test pairs of FAUST_r, with the ground-truth fmap (``gt_fmap`` of the ``.vts``)
and with a row's learned fmap, this prints for both similarities (``dot``, eq. 6 as written;
``euclidean``, the adjoint method; ``TrainConfig.similarity``):

* the error (x100) of the hard map (argmax of the scores);
* the share of shape 1's vertices that the hard map reaches;
* ``||C - C_proper||_F^2`` with the soft proper fmap of the training (tau = the row's
  temperature, 0.07).

Usage (from the repository root)::

    python experiments/adjoint_probe.py abl_dgcnn_adjoint [--pairs 5] [--threads 1]

and writes ``experiments/results/adjoint_probe_ROW.json``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from run import RESULTS, load_row, store_for, write_json  # noqa: E402

SIMILARITIES = ("dot", "euclidean")


def hard_map(emb1, emb2, similarity: str, block: int = 2048) -> np.ndarray:
    """``p2p_21`` ``(n2,)``: for each row of ``emb2``, the row of ``emb1`` of the highest score
    (``dot``: ``<e2, e1>``; ``euclidean``: ``<e2, e1> - ||e1||^2 / 2``, the nearest row)."""
    from geofmap.conversion import nearest_neighbors

    if similarity not in SIMILARITIES:
        raise ValueError(f"`similarity` must be one of {SIMILARITIES}, got {similarity!r}")
    if similarity == "euclidean":  # the adjoint method's map: the core's nearest neighbours
        return nearest_neighbors(emb1, emb2)
    emb1, emb2 = np.asarray(emb1, dtype=np.float64), np.asarray(emb2, dtype=np.float64)
    p2p_21 = np.empty(emb2.shape[0], dtype=np.int64)
    for lo in range(0, emb2.shape[0], block):
        p2p_21[lo:lo + block] = np.argmax(emb2[lo:lo + block] @ emb1.T, axis=1)
    return p2p_21


def pair_probe(c12, ops1, ops2, mesh1, vts1, vts2, temperature: float) -> dict:
    """The columns of one fmap (module docstring) for both similarities."""
    import torch

    from geofmap.evaluation import geodesic_errors
    from geofmap_learn import functional as Fm

    k2, k1 = c12.shape
    phi1, phi2 = ops1.evecs[:, :k1].double(), ops2.evecs[:, :k2].double()
    c = torch.as_tensor(c12, dtype=torch.float64)
    g1, g2 = Fm.adjoint_embeddings(c, phi1, phi2)
    preds, out = [], {}
    for sim in SIMILARITIES:
        p2p_21 = hard_map(g1.numpy(), g2.numpy(), sim)
        preds.append(p2p_21[vts2])
        out[f"reach_{sim}"] = float(np.unique(p2p_21).size / phi1.shape[0])
        with torch.no_grad():
            proper = Fm.soft_proper_fmap(g1, g2, phi1, phi2, ops2.mass.double(), temperature=temperature,
                                         similarity=sim)
        out[f"properness_{sim}"] = float(((c - proper) ** 2).sum())
    errors = geodesic_errors(mesh1, np.stack(preds), vts1)
    for sim, err in zip(SIMILARITIES, errors):
        out[f"error_{sim}"] = 100 * float(np.mean(err))
    return out


COLUMNS = ("error_dot", "error_euclidean", "reach_dot", "reach_euclidean", "properness_dot",
           "properness_euclidean")


def probe(name: str, n_pairs: int = 5) -> dict:
    import torch

    from geofmap_learn import functional as Fm
    from geofmap_learn.evaluate import extract_features
    from geofmap_learn.training import open_dataset

    if n_pairs < 1:
        raise SystemExit(f"--pairs must be >= 1, got {n_pairs}")
    state, model, saved = load_row(name)
    ds = open_dataset(saved)
    pairs = ds.pairs("test", "unordered")[:n_pairs]
    store = store_for(ds, pairs, saved)
    rows = []
    for n1, n2 in pairs:
        ops1, ops2 = store.ops[n1], store.ops[n2]
        vts1, vts2 = ds.ground_truth(n1, n2)
        truth = Fm.gt_fmap(torch.as_tensor(vts1), torch.as_tensor(vts2), ops1.evecs[:, :model.k].double(),
                           ops2.evecs[:, :model.k].double())
        with torch.no_grad():
            f1 = extract_features(model, store.network_input(n1), ops1)
            f2 = extract_features(model, store.network_input(n2), ops2)
            learned = model.fmap_12(f1, f2, ops1, ops2).double()
        for source, c12 in (("truth", truth), ("learned", learned)):
            cols = pair_probe(c12.numpy(), ops1, ops2, ds.mesh(n1), vts1, vts2, saved.temperature)
            rows.append({"shape1": n1, "shape2": n2, "fmap": source, **cols})
            print(f"{n1} {n2} {source:8s} " + " ".join(f"{cols[c]:8.3f}" for c in COLUMNS), flush=True)
    mean = {src: {c: float(np.mean([r[c] for r in rows if r["fmap"] == src])) for c in COLUMNS}
            for src in ("truth", "learned")}
    return {"row": name, "step": int(state["step"]), "temperature": saved.temperature,
            "eval_threads": torch.get_num_threads(), "rows": rows, "mean": mean,
            "command": f"python experiments/adjoint_probe.py {name} --pairs {n_pairs} --threads 1"}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("row")
    p.add_argument("--pairs", type=int, default=5)
    p.add_argument("--threads", type=int, default=0)
    a = p.parse_args(argv)
    if a.threads:
        import torch

        torch.set_num_threads(a.threads)
    print(f"{'pair':21s} {'fmap':8s} " + " ".join(f"{c[:8]:>8s}" for c in COLUMNS))
    res = probe(a.row, a.pairs)
    for src, m in res["mean"].items():
        print(f"{'mean':21s} {src:8s} " + " ".join(f"{m[c]:8.3f}" for c in COLUMNS))
    out = RESULTS / f"adjoint_probe_{a.row}.json"
    write_json(out, res)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
