"""Pretrained networks shipped with the package (layer 4 of geofmap_learn).

Each model is two files in ``geofmap_learn/pretrained_models/``: ``NAME.pt`` (a
geofmap_learn checkpoint without optimiser state, loaded with ``weights_only=True``) and
``NAME.json`` (its metadata: the training config and data, iterations, wall time, seed,
and the FM / NN errors measured on the test pairs by ``experiments/run.py``;
``benchmarks/bench_pretrained.py`` re-evaluates them and must reproduce those numbers).

>>> from geofmap_learn import pretrained
>>> names = pretrained.available()              # doctest: +SKIP
>>> net = pretrained.load(names[0])             # doctest: +SKIP
>>> feats = net.features(mesh)                  # doctest: +SKIP
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from geofmap.io import atomic_write
from geofmap.mesh import Mesh
from geofmap_learn.config import TrainConfig
from geofmap_learn.modules import DeepFmapNet
from geofmap_learn.training import CHECKPOINT_FORMAT, load_checkpoint, load_model, operators_for

__all__ = ["available", "load", "metadata", "weights_path", "export", "Pretrained", "MODEL_DIR", "PREFIX", "match",
           "table"]

MODEL_DIR = Path(__file__).resolve().parent / "pretrained_models"
#: How a shipped model is named where a checkpoint path is also accepted (``pretrained:NAME``).
PREFIX = "pretrained:"


def available() -> list:
    """Names of the shipped models (sorted)."""
    if not MODEL_DIR.is_dir():
        return []
    return sorted(p.stem for p in MODEL_DIR.glob("*.pt") if (MODEL_DIR / f"{p.stem}.json").is_file())


@dataclass(frozen=True, eq=False)
class Pretrained:
    """A loaded pretrained network with its config and metadata."""

    name: str
    model: DeepFmapNet
    config: TrainConfig
    metadata: dict

    def operators(self, mesh: Mesh, *, cache_dir=None):
        """The operators the network needs for ``mesh``."""
        return operators_for(mesh, self.config, cache_dir=cache_dir)

    def features(self, mesh: Mesh, *, ops=None, cache_dir=None) -> np.ndarray:
        """Learned per-vertex features ``(n, out_channels)`` of a mesh (float64)."""
        from geofmap_learn.evaluate import extract_features
        from geofmap_learn.models import input_features

        ops = self.operators(mesh, cache_dir=cache_dir) if ops is None else ops
        return extract_features(self.model, input_features(ops, self.config.input), ops).double().numpy()


def weights_path(name: str) -> Path:
    """``NAME.pt`` of a shipped model; a ``ValueError`` listing the available ones otherwise."""
    names = available()
    if name not in names:
        raise ValueError(f"unknown pretrained model {name!r}; available: {names or 'none'}")
    return MODEL_DIR / f"{name}.pt"


def metadata(name: str) -> dict:
    """The metadata (``NAME.json``) of a shipped model, without loading its weights."""
    return json.loads(weights_path(name).with_suffix(".json").read_text())


#: Columns of :func:`table`.
TABLE_HEADER = ("model", "extractor (input)", "properness", "smoothing", "loss", "trained on", "iterations",
                "test pairs", "FM", "NN", "MB")


def _pairs_note(m: dict) -> str:
    """``"all 190 (FAUST_r test)"`` or ``"first 60 of 190 (FAUST_r test)"``: the test pairs a
    model's recorded errors cover (``n_pairs_total`` unknown: just the count)."""
    n, total = m.get("n_pairs", "?"), m.get("n_pairs_total")
    where = f"({m.get('dataset', '?')} {m.get('split', '?')})"
    if total is None or n == "?":
        return f"{n} {where}"
    return f"all {n} {where}" if n == total else f"**first {n} of {total}** {where}"


def _num(x) -> str:
    """An error to two decimals; ``?`` for a missing, non-numeric or non-finite value."""
    ok = isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
    return f"{x:.2f}" if ok else "?"


def table() -> str:
    """A markdown table of the shipped models, read from their metadata: what each is, what
    it was trained on and for how long, and its recorded mean FM / NN errors (x100) with the
    test pairs they cover (``geofmap-learn pretrained`` prints it). A field the metadata
    lacks reads ``?``."""
    rows = []
    for name in available():
        m = metadata(name)
        cfg = m.get("config") or {}
        smooth = m.get("smooth")
        rows.append([f"`{name}`", f"{m.get('extractor', '?')} ({cfg.get('input', '?')})", str(m.get("properness", "?")),
                     "?" if smooth is None else "yes" if smooth else "no", str(m.get("loss", "?")),
                     str(m.get("training_data", "?")), str(m.get("iterations", "?")), _pairs_note(m),
                     _num(m.get("fm_error")), _num(m.get("nn_error")),
                     f"{weights_path(name).stat().st_size / 1e6:.1f}"])
    lines = ["| " + " | ".join(TABLE_HEADER) + " |", "|" + "|".join("---" for _ in TABLE_HEADER) + "|"]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def load(name: str) -> Pretrained:
    """Load a shipped model by name (see :func:`available`). A record that names its weights'
    SHA-256 (every :func:`export` since it wrote it) must match them: weights and metadata
    from two different exports are refused."""
    path = weights_path(name)
    meta = metadata(name)
    try:
        state = load_checkpoint(path)  # reads the file once and checks it against the record's SHA-256
    except ValueError as err:
        raise ValueError(f"pretrained model {name!r}: {err}") from None
    model, cfg = load_model(state)
    return Pretrained(name, model, cfg, meta)


def portable_config(config: dict) -> dict:
    """A config dict without this machine's paths: ``root`` keeps only the dataset folder's
    name (``warm_start`` its file's name), ``cache_dir`` and ``out_dir`` are emptied (a shipped model needs neither)."""
    out = dict(config)
    if out.get("root"):
        out["root"] = Path(str(out["root"])).name
    if out.get("warm_start") and not str(out["warm_start"]).startswith(PREFIX):
        out["warm_start"] = Path(str(out["warm_start"])).name
    for key in ("cache_dir", "out_dir"):
        if key in out:
            out[key] = ""
    return out


def export(checkpoint, name: str, metadata: dict, *, directory=None) -> Path:
    """Write ``NAME.pt`` (weights, config, step; no optimiser) and ``NAME.json`` atomically.

    The configs stored (in the weights file and in ``metadata['config']``) go through
    :func:`portable_config`: no absolute path of the training machine is shipped.
    """
    if not isinstance(name, str) or name in ("", ".", "..") or any(c in name for c in "/\\\0"):
        raise ValueError(f"a pretrained model's name must be a file name (no path), got {name!r}")
    state = load_checkpoint(checkpoint)
    metadata = dict(metadata)
    if isinstance(metadata.get("config"), dict):
        metadata["config"] = portable_config(metadata["config"])
    slim = {"format": CHECKPOINT_FORMAT, "config": portable_config(state["config"]), "step": state["step"],
            "model": state["model"],
            "optimizer": None, "generator": None, "torch_rng": torch.get_rng_state(),
            "metrics": state.get("metrics", {})}
    directory = MODEL_DIR if directory is None else Path(directory)
    import io

    buf = io.BytesIO()
    torch.save(slim, buf)
    metadata["weights_sha256"] = hashlib.sha256(buf.getvalue()).hexdigest()
    meta_text = json.dumps(metadata, indent=2)  # before any write: metadata JSON cannot hold leaves the old pair
    # the weights first, the metadata last: a failed weights write leaves the old pair as it
    # was, and a failed metadata write leaves new weights that load() refuses by their hash
    out = atomic_write(directory / f"{name}.pt", lambda fh: fh.write(buf.getvalue()))
    atomic_write(directory / f"{name}.json", lambda fh: fh.write(meta_text), mode="w")
    return out


def match(net: Pretrained, mesh1: Mesh, mesh2: Mesh, *, method: str = "fm", cache_dir=None):
    """Match two meshes with a pretrained network.

    Parameters
    ----------
    net : Pretrained
    mesh1, mesh2 : Mesh
    method : {'fm', 'nn'}, default='fm'
        ``'fm'``: the adjoint map of the network's fmap; ``'nn'``: nearest neighbours of
        the learned features.

    Returns
    -------
    p2p_21 : (n2,) int array
    fmap_12 : (k, k) float array
    """
    from geofmap import conversion
    from geofmap_learn.evaluate import core_basis, descriptors

    if method not in ("fm", "nn"):
        raise ValueError(f"`method` must be 'fm' or 'nn', got {method!r}")
    ops1, ops2 = net.operators(mesh1, cache_dir=cache_dir), net.operators(mesh2, cache_dir=cache_dir)
    f1 = torch.as_tensor(net.features(mesh1, ops=ops1), dtype=ops1.evecs.dtype)
    f2 = torch.as_tensor(net.features(mesh2, ops=ops2), dtype=ops2.evecs.dtype)
    with torch.no_grad():
        c12 = net.model.fmap_12(f1, f2, ops1, ops2).double().numpy()
    if method == "fm":
        p2p = conversion.fmap_to_p2p(c12, core_basis(ops1, net.model.k), core_basis(ops2, net.model.k))
    else:
        p2p = conversion.features_to_p2p(descriptors(net.model, f1), descriptors(net.model, f2))
    return p2p, c12
