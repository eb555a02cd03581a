"""Training deep functional map networks (layer 4 of geofmap_learn).

``train(config)`` runs the loop of :class:`~geofmap_learn.config.TrainConfig`: random
training pairs, augmentation, the fmap layer, the losses of Attaiki & Ovsjanikov, Adam.
Metrics go to ``<out_dir>/metrics.csv``; checkpoints (model, optimiser, config, step and
every random state) are written atomically to ``<out_dir>/checkpoint.pt`` and loaded with
``torch.load(..., weights_only=True)``; ``resume=True`` continues exactly where the last
checkpoint stopped: a resumed run gives the same weights as an uninterrupted one on the same
number of threads (torch's reductions round differently on another count, so a resume with
other ``threads``, or with ``threads = 0`` on a machine with another core count, continues the
same run but not bit for bit).
"""

from __future__ import annotations

import csv
import io
import math
import os
import time
from pathlib import Path

import numpy as np
import torch

from geofmap.datasets import folder, heading_aligned, load_dataset
from geofmap.io import atomic_write
from geofmap_learn import functional as Fm
from geofmap_learn.config import TrainConfig
from geofmap_learn.models import build_extractor, input_features
from geofmap_learn.modules import DeepFmapNet
from geofmap_learn.operators import compute_operators

__all__ = ["ShapeStore", "operators_for", "build_model", "train", "save_checkpoint", "load_checkpoint", "load_model",
           "resolve_checkpoint", "split_validation", "validation_pairs", "validate",
           "random_rotation", "augment", "CHECKPOINT_FORMAT"]

CHECKPOINT_FORMAT = "geofmap_learn-checkpoint-v1"
#: Columns of metrics.csv; ``seconds`` is the training wall time so far (across resumes).
_METRICS = ("step", "loss", "fmap_loss", "proper_loss", "seconds", "lr", "grad_norm")
#: Columns of validation.csv: mean errors (x100) on the validation pairs, the mean
#: properness of their fmaps, the step of the best FM error so far, the validation's seconds.
_VALIDATION = ("step", "val_fm", "val_nn", "val_properness", "best_step", "val_seconds")


def open_dataset(cfg: TrainConfig, *, align_option: str = "config `align_to`"):
    """The :class:`geofmap.datasets.ShapeCollection` a config names (turned onto the heading
    of shape ``align_to``, when set). ``align_option`` is how an error about an unknown
    ``align_to`` shape names the option (a CLI passes its flag)."""
    if not cfg.root:
        raise ValueError("config `root` (the dataset folder) is required")
    ds = folder(cfg.root, cfg.corres_dir or None) if cfg.dataset == "folder" else load_dataset(cfg.dataset, cfg.root)
    if cfg.align_to:
        if cfg.align_to not in ds.shape_paths:
            raise ValueError(f"{align_option} must name a shape of {ds.name} (root {cfg.root}), "
                             f"got {cfg.align_to!r}")
        ds = heading_aligned(ds, cfg.align_to)
    return ds


def operators_for(mesh, cfg: TrainConfig, *, cache_dir=None):
    """The operators a config's network needs for one mesh: ``n_eig`` eigenpairs of the
    config's Laplacian (the robust one for a point cloud) and, for DiffusionNet and
    DeltaConv, gradients."""
    if cfg.n_eig >= mesh.n_vertices:
        raise ValueError(f"config `n_eig` ({cfg.n_eig}) must be below the number of vertices of every shape; "
                         f"one has {mesh.n_vertices}")
    return compute_operators(mesh, k=cfg.n_eig, laplacian=cfg.laplacian if mesh.n_faces else "robust",
                             gradients=cfg.extractor in ("diffusionnet", "deltaconv"), cache_dir=cache_dir)


class ShapeStore:
    """Operators, network inputs and ground truth of a set of dataset shapes, computed once.

    Parameters
    ----------
    dataset : geofmap.datasets.ShapeCollection
    names : sequence of str
    cfg : TrainConfig
        Reads ``n_eig``, ``laplacian``, ``input`` and ``extractor`` (not ``cache_dir``: pass
        ``cache_dir``, as :func:`train` does with the config's).
    progress : bool
    cache_dir : path, optional
        Where the operators are cached (default: not cached).
    """

    def __init__(self, dataset, names, cfg: TrainConfig, *, progress: bool = False, cache_dir=None):
        self.dataset = dataset
        self.names = tuple(names)
        self.cfg = cfg
        self.ops, self.inputs, self.vts, self._gt = {}, {}, {}, {}
        it = self.names
        if progress:
            from tqdm.auto import tqdm

            it = tqdm(it, desc="operators", leave=False)
        for name in it:
            ops = operators_for(dataset.mesh(name), cfg, cache_dir=cache_dir)
            self.ops[name] = ops
            self.inputs[name] = None if cfg.input == "xyz" else input_features(ops, cfg.input)
            try:
                self.vts[name] = torch.as_tensor(np.asarray(dataset.vts(name), dtype=np.int64))
            except ValueError:
                self.vts[name] = None

    def network_input(self, name, vertices=None):
        """The ``(n, c_in)`` input of shape ``name`` (``vertices``: augmented xyz)."""
        if self.cfg.input == "xyz":
            return self.ops[name].vertices if vertices is None else vertices
        return self.inputs[name]

    def gt_fmap(self, name1, name2, k):
        """Ground-truth ``fmap_12`` (k, k) from the template correspondences (computed once per pair)."""
        key = (name1, name2, k)
        if key not in self._gt:
            v1, v2 = self.vts[name1], self.vts[name2]
            if v1 is None or v2 is None:
                raise ValueError(f"supervised training needs ground truth (.vts) for {name1!r} and {name2!r}")
            self._gt[key] = Fm.gt_fmap(v1, v2, self.ops[name1].evecs[:, :k], self.ops[name2].evecs[:, :k])
        return self._gt[key]


def in_channels(cfg: TrainConfig) -> int:
    """Input channels of the extractor for a config."""
    return 3 if cfg.input == "xyz" else 128


def build_model(cfg: TrainConfig) -> DeepFmapNet:
    """The network a config describes (random initial weights from the current torch seed)."""
    kw = {"width": cfg.width, "n_blocks": cfg.n_blocks} if cfg.extractor == "diffusionnet" else {}
    extractor = build_extractor(cfg.extractor, in_channels=in_channels(cfg), out_channels=cfg.out_channels,
                                smooth=cfg.smooth, n_eig=cfg.n_eig, **kw)
    return DeepFmapNet(extractor, k=cfg.k, lap_weight=cfg.lap_weight, resolvent_weight=cfg.resolvent_weight,
                       properness=cfg.properness, temperature=cfg.temperature, similarity=cfg.similarity,
                       normalize_features=cfg.normalize_features)


def random_rotation(generator: torch.Generator, mode: str = "so3", dtype=torch.float32) -> torch.Tensor:
    """A random ``(3, 3)`` rotation: uniform on SO(3) (``'so3'``), about the y axis (``'y'``), identity."""
    if mode == "none":
        return torch.eye(3, dtype=dtype)
    if mode == "y":
        a = float(torch.rand(1, generator=generator)) * 2 * math.pi
        c, s = math.cos(a), math.sin(a)
        return torch.tensor([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=dtype)
    q, r = torch.linalg.qr(torch.randn(3, 3, generator=generator, dtype=torch.float64))
    q = q * torch.sign(torch.diagonal(r))
    if torch.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q.to(dtype)


def augment(vertices, cfg: TrainConfig, generator: torch.Generator) -> torch.Tensor:
    """Random rotation, Gaussian vertex noise and random scaling (the paper's augmentation)."""
    rot = random_rotation(generator, cfg.rotate, vertices.dtype)
    v = vertices @ rot.T
    if cfg.noise > 0:
        v = v + cfg.noise * torch.randn(v.shape, generator=generator, dtype=v.dtype)
    scale = cfg.scale_min + (cfg.scale_max - cfg.scale_min) * float(torch.rand(1, generator=generator))
    return v * scale


def pair_commutativity(fmap_12, fmap_21, evals1, evals2):
    """``||C12 L1 - L2 C12||^2 + ||C21 L2 - L1 C21||^2`` of a pair's two fmaps (the term that
    ``commute_weight`` weighs; :func:`geofmap_learn.functional.laplacian_commutativity_loss`)."""
    return (Fm.laplacian_commutativity_loss(fmap_12, evals1, evals2)
            + Fm.laplacian_commutativity_loss(fmap_21, evals2, evals1))


def pair_losses(out: dict, cfg: TrainConfig, gt=None, evals=None) -> dict:
    """The training loss of one pair's forward output (and its parts).

    ``evals``: the pair's eigenvalues ``(evals1, evals2)``, needed when ``cfg.commute_weight``
    is positive (the Laplacian-commutativity term, part of ``fmap_loss``)."""
    w_p = cfg.effective_proper_weight
    c12, c21, p12, p21 = out["fmap_12"], out["fmap_21"], out["fmap_12_proper"], out["fmap_21_proper"]
    zero = c12.new_zeros(())
    proper = zero
    if p12 is not None and w_p > 0:
        proper = Fm.properness_loss(c12, p12) + Fm.properness_loss(c21, p21)
    if cfg.loss == "supervised":
        f12, f21 = c12, c21
        fmap_loss = Fm.supervised_loss(c12, gt[0]) + Fm.supervised_loss(c21, gt[1])
    else:  # eq. 8, on the proper maps when there are
        f12, f21 = (p12, p21) if p12 is not None else (c12, c21)
        fmap_loss = Fm.unsupervised_loss(f12, f21)
    if cfg.commute_weight > 0:  # on the maps the fmap loss reads
        if evals is None:
            raise ValueError("`evals` (the pair's eigenvalues) is needed for config `commute_weight` > 0")
        fmap_loss = fmap_loss + cfg.commute_weight * pair_commutativity(f12, f21, *evals)
    return {"loss": fmap_loss + w_p * proper, "fmap_loss": fmap_loss, "proper_loss": proper}


def without_excluded(names, cfg: TrainConfig, where: str = "the split") -> tuple:
    """``names`` less the shapes of ``cfg.exclude_shapes``, in their order.

    Raises
    ------
    ValueError
        Naming ``exclude_shapes`` and ``where`` when it names a shape not in ``names``.
    """
    names = tuple(names)
    drop = cfg.excluded_shapes
    missing = [n for n in drop if n not in names]
    if missing:
        raise ValueError(f"config `exclude_shapes` names shapes not in {where}: {missing}")
    return tuple(n for n in names if n not in drop)


def split_validation(names, cfg: TrainConfig) -> tuple[tuple, tuple]:
    """``(training shapes, validation shapes)``: the last ``cfg.val_shapes`` of ``names``
    are held out.

    Raises
    ------
    ValueError
        Naming ``val_shapes`` when fewer than 2 training shapes would remain.
    """
    names = tuple(names)
    if not cfg.val_shapes:
        return names, ()
    if len(names) - cfg.val_shapes < 2:
        raise ValueError(f"config `val_shapes` ({cfg.val_shapes}) leaves {len(names) - cfg.val_shapes} of the "
                         f"{len(names)} shapes for training; at least 2 are needed")
    return names[:-cfg.val_shapes], names[-cfg.val_shapes:]


def validation_pairs(names, n_pairs: int = 0, seed: int = 0) -> list:
    """Unordered pairs ``(a, b)`` (``a`` before ``b`` in ``names``) of the validation shapes:
    all of them (``n_pairs`` 0 or at least their number), else ``n_pairs`` drawn without
    replacement by a NumPy generator seeded with ``seed``, in their original order."""
    names = tuple(names)
    pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1:]]
    if not n_pairs or n_pairs >= len(pairs):
        return pairs
    keep = np.sort(np.random.default_rng(seed).choice(len(pairs), size=n_pairs, replace=False))
    return [pairs[i] for i in keep]


def validate(model: DeepFmapNet, store: ShapeStore, pairs) -> dict:
    """Mean FM and NN errors (x100) and fmap properness of ``model`` on ``pairs``
    (:func:`geofmap_learn.evaluate.evaluate_model`), leaving the model's mode and torch's
    random state as they were (a validated run trains exactly as one that is not)."""
    from geofmap_learn.evaluate import evaluate_model

    rng = torch.get_rng_state()
    try:  # evaluate_model puts back each submodule's mode itself (evaluate.evaluating)
        mean = evaluate_model(model, store, pairs).mean()
    finally:
        torch.set_rng_state(rng)
    return {"val_fm": mean["fm_error"], "val_nn": mean["nn_error"], "val_properness": mean["properness"]}


#: A new best model waits here until the checkpoint that records it is written, then becomes
#: ``best.pt``: a crash between the two leaves ``best.pt`` and the checkpoint agreeing.
_BEST_PENDING = "best.pending.pt"


def _settle_pending_best(out_dir: Path, best_step: int) -> None:
    """On resume, a leftover pending best becomes ``best.pt`` if the checkpoint records its
    step (the crash came after the checkpoint), else it is dropped (the resume replays it)."""
    pending = out_dir / _BEST_PENDING
    if not pending.is_file():
        return
    try:
        step = int(load_checkpoint(pending)["step"])
    except Exception:  # a half-written pending file: never recorded, so never needed
        step = -1
    if best_step and step == best_step:
        os.replace(pending, out_dir / "best.pt")
    else:
        pending.unlink()


def _check_best(path: Path, best_step: int) -> None:
    """A resumed run's ``best.pt`` must be the one its checkpoint records (step ``best_step``;
    none if 0): anything else is from another run or from steps the resume will replay."""
    _settle_pending_best(path.parent, best_step)
    if not path.is_file():
        if best_step:
            raise FileNotFoundError(f"--resume: the checkpoint records a best model at step {best_step}, "
                                    f"but {path} is missing")
        return
    found = int(load_checkpoint(path)["step"])
    if found != best_step:
        raise ValueError(f"--resume: {path} is at step {found}, but the checkpoint records "
                         + (f"its best validation at step {best_step}" if best_step else "no validation")
                         + "; move that best.pt away (it is not this run's) and resume again")


def _serialize(obj) -> bytes:
    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()


def save_checkpoint(path, model, optimizer, cfg: TrainConfig, step: int, generator: torch.Generator,
                    metrics: dict | None = None, train_shapes=None) -> Path:
    """Write a checkpoint atomically (a crash mid-write leaves the previous one intact).
    ``train_shapes``: the names the weights were trained on (a later warm start checks its
    held-out shapes against them)."""
    state = {
        "format": CHECKPOINT_FORMAT,
        "config": cfg.to_dict(),
        "step": int(step),
        "model": model.state_dict(),
        "optimizer": optimizer.state_dict() if optimizer is not None else None,
        "generator": generator.get_state() if generator is not None else None,
        "torch_rng": torch.get_rng_state(),
        "metrics": dict(metrics or {}),
    }
    if train_shapes is not None:
        state["train_shapes"] = [str(n) for n in train_shapes]
    data = _serialize(state)
    return atomic_write(path, lambda fh: fh.write(data))


def _check_exported_hash(path: Path, data: bytes) -> None:
    """A weights file exported with a record beside it (``NAME.pt`` and ``NAME.json``, as
    :func:`geofmap_learn.pretrained.export` writes them) must be the weights the record names
    by SHA-256, whichever way it is loaded (``pretrained.load``, ``pretrained:NAME`` on the
    command line, a warm start)."""
    import hashlib
    import json

    record = path.with_suffix(".json")
    if path.suffix != ".pt" or not record.is_file():
        return
    try:
        want = json.loads(record.read_text()).get("weights_sha256")
    except (OSError, ValueError, AttributeError):
        return  # not an export record
    if want is None:
        return
    got = hashlib.sha256(data).hexdigest()
    if got != want:
        raise ValueError(f"{path.name} is not the weights its {record.name} records (SHA-256 {got[:12]}... against "
                         f"{want[:12]}...): export it again")


def load_checkpoint(path) -> dict:
    """Read a checkpoint safely (``weights_only=True``) and check its format; an exported
    ``NAME.pt`` with a ``NAME.json`` record beside it must match the record's SHA-256.

    Raises
    ------
    FileNotFoundError, ValueError
        A missing file, a corrupted or truncated file, or a file that is not a
        geofmap_learn checkpoint.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint not found: {path}")
    data = path.read_bytes()  # read once: the bytes checked below are the bytes loaded
    _check_exported_hash(path, data)
    try:
        state = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
    except Exception as exc:
        raise ValueError(f"cannot read checkpoint {path}: corrupted or not a torch file ({type(exc).__name__}: "
                         f"{str(exc).splitlines()[0] if str(exc) else ''})") from None
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
        raise ValueError(f"{path} is not a geofmap_learn checkpoint (format {CHECKPOINT_FORMAT!r} expected)")
    for key in ("config", "step", "model"):
        if key not in state:
            raise ValueError(f"checkpoint {path} lacks {key!r}")
    return state


def resolve_checkpoint(spec, argument: str = "checkpoint") -> Path:
    """The file behind a checkpoint spec: a path, or ``pretrained:NAME`` for a shipped model.

    Raises
    ------
    FileNotFoundError
        Naming ``argument`` when the file (or the shipped model) does not exist.
    """
    from geofmap_learn import pretrained  # imports this module: resolved at call time

    spec = str(spec)
    if spec.startswith(pretrained.PREFIX):
        name = spec[len(pretrained.PREFIX):]
        try:
            return pretrained.weights_path(name)
        except ValueError:
            raise FileNotFoundError(f"`{argument}`: no shipped model {name!r}; available: "
                                    f"{pretrained.available() or 'none'}") from None
    path = Path(spec)
    if not path.is_file():
        raise FileNotFoundError(f"`{argument}`: checkpoint not found: {path}")
    return path


#: Buffers of BatchNorm layers that kept running statistics; checkpoints written before the
#: extractors normalised every shape with its own statistics hold them (ignored on loading).
_RUNNING_STATS = ("running_mean", "running_var", "num_batches_tracked")


def load_weights(model: torch.nn.Module, weights: dict) -> None:
    """``model.load_state_dict(weights)``, strict, except that BatchNorm running statistics
    the model does not keep (``models._shape_norm``) are dropped: checkpoints from before
    that change load, and evaluate with per-shape statistics."""
    expected = model.state_dict().keys()
    stale = {k for k in weights if k not in expected and k.rsplit(".", 1)[-1] in _RUNNING_STATS}
    if stale:
        weights = {k: v for k, v in weights.items() if k not in stale}
    model.load_state_dict(weights)


def load_model(path_or_state, *, cfg: TrainConfig | None = None) -> tuple[DeepFmapNet, TrainConfig]:
    """The model of a checkpoint, in eval mode, and its config.

    ``cfg`` (optional) must describe the same architecture; a mismatch raises a
    ``ValueError`` naming the differing options.
    """
    state = path_or_state if isinstance(path_or_state, dict) else load_checkpoint(path_or_state)
    saved = TrainConfig.from_dict(dict(state["config"]))
    if cfg is not None:
        arch = ("extractor", "input", "smooth", "k", "n_eig", "width", "n_blocks", "out_channels")
        diff = [a for a in arch if getattr(cfg, a) != getattr(saved, a)]
        if diff:
            raise ValueError("checkpoint architecture differs from the config in: "
                             + ", ".join(f"{a} ({getattr(saved, a)!r} vs {getattr(cfg, a)!r})" for a in diff))
    model = build_model(saved)
    try:
        load_weights(model, state["model"])
    except RuntimeError as exc:
        raise ValueError(f"checkpoint weights do not fit the {saved.extractor} architecture of its config: "
                         f"{str(exc).splitlines()[0]}") from None
    model.eval()
    return model, saved


def clip_gradients(parameters, max_norm: float) -> float:
    """The global L2 norm of the gradients (before clipping); when ``max_norm`` > 0 and the
    norm is larger, every gradient is scaled by ``max_norm / norm`` (``clip_grad_norm_``'s
    rule, without its epsilon). ``max_norm = 0`` leaves the gradients untouched."""
    grads = [p.grad for p in parameters if p.grad is not None]
    if not grads:
        return 0.0
    norm = float(torch.linalg.vector_norm(torch.stack([torch.linalg.vector_norm(g.detach()) for g in grads])))
    if max_norm and norm > max_norm:
        scale = max_norm / norm
        for g in grads:
            g.mul_(scale)
    return norm


def _read_metrics(path: Path, max_step: int) -> list:
    if not path.is_file():
        return []
    with path.open(newline="") as fh:
        return [row for row in csv.DictReader(fh) if int(row["step"]) <= max_step]


def _run_metrics_of(ckpt: Path) -> Path | None:
    """``metrics.csv`` of the training run a checkpoint belongs to (beside ``checkpoint.pt``;
    the run folder's for ``<run>/snapshots/step_N.pt``), or None."""
    ckpt = Path(ckpt)
    folder = ckpt.parent.parent if ckpt.parent.name == "snapshots" else ckpt.parent
    path = folder / "metrics.csv"
    return path if path.is_file() else None


def _write_metrics(path: Path, rows: list, columns=_METRICS) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns)
    w.writeheader()
    w.writerows(rows)
    atomic_write(path, lambda fh: fh.write(buf.getvalue()), mode="w")


#: Options a resumed run may change (its length, logging, threads, validation cadence, patience).
_RESUME_FREE = ("iterations", "checkpoint_every", "log_every", "threads", "snapshot_every", "val_every", "patience")


def _resume_conflicts(saved: dict, cfg: dict) -> list:
    """The options in which ``cfg`` differs from a checkpoint's ``saved`` config, beyond what
    a resumed run may change. A run may move: the output and cache folders are not compared,
    and the dataset and ground-truth folders and a warm start's file only by their names
    (``FAUST_r``), so a run copied to another machine or checkout resumes."""
    out = []
    for key, value in saved.items():
        if key in _RESUME_FREE or key in ("out_dir", "cache_dir"):
            continue
        mine = cfg.get(key)
        if key in ("root", "corres_dir", "warm_start") and value and mine:
            value, mine = Path(str(value)).name, Path(str(mine)).name
        if value != mine:
            out.append(key)
    return out


def supervised_pair_config(cfg: TrainConfig) -> TrainConfig:
    """The config a pair with one of ``cfg.supervised_shapes`` is trained with: the supervised
    loss (eq. 7) with the run's own properness weight; ``cfg`` itself without such shapes."""
    if not cfg.supervised_shapes_set:
        return cfg
    return cfg.replace(loss="supervised", supervised_shapes="", proper_weight=cfg.effective_proper_weight)


def train(cfg: TrainConfig, *, resume: bool = False, progress: bool = True, store: ShapeStore | None = None,
          callback=None) -> dict:
    """Train a network; returns ``{"model", "config", "step", "metrics_path", "checkpoint"}``,
    and with validation (``val_every``) also ``validation_path``, ``best`` (the path of
    ``best.pt``), ``best_step`` and ``stopped_early`` (``patience`` ended the run).

    Parameters
    ----------
    cfg : TrainConfig
    resume : bool, default=False
        Continue from ``<out_dir>/checkpoint.pt`` (its config must equal ``cfg`` except for
        ``iterations``, ``checkpoint_every``, ``log_every``, ``threads``, ``snapshot_every``,
        ``val_every`` and ``patience``). Bit-exact against an uninterrupted run on the same
        thread count only (module docstring).
    progress : bool, default=True
        A tqdm bar with the running loss.
    store : ShapeStore, optional
        Precomputed shapes (default: the config's training split, less ``exclude_shapes``,
        then its first ``max_shapes``); ``exclude_shapes`` also leaves shapes of a given
        store out (``max_shapes`` does not cut a given store).
    callback : callable, optional
        ``callback(step, losses)`` after every step (tests).
    """
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    out_dir = Path(cfg.out_dir)
    ckpt_path = out_dir / "checkpoint.pt"
    metrics_path = out_dir / "metrics.csv"
    state = None
    if resume:
        if not ckpt_path.is_file():
            raise FileNotFoundError(f"--resume: no checkpoint at {ckpt_path}")
        state = load_checkpoint(ckpt_path)
        if state.get("optimizer") is None or state.get("generator") is None:
            raise ValueError(f"--resume: {ckpt_path} holds weights only (a snapshot or a shipped model), not "
                             f"a training state; start from it with `warm_start` instead")
        if int(state["step"]) > cfg.iterations:
            raise ValueError(f"--resume: the checkpoint is at step {int(state['step'])}, past `iterations` "
                             f"({cfg.iterations}, the total step count); raise `iterations` or start afresh")
        saved = TrainConfig.from_dict(dict(state["config"]))
        diff = _resume_conflicts(saved.to_dict(), cfg.to_dict())
        if diff:
            raise ValueError("--resume: the config differs from the checkpoint's in: " + ", ".join(
                f"{k} ({saved.to_dict()[k]!r} vs {cfg.to_dict()[k]!r})" for k in diff))
    warm = warm_metrics = None
    if cfg.warm_start and state is None:
        warm_path = resolve_checkpoint(cfg.warm_start, "warm_start")
        warm = load_checkpoint(warm_path)
        warm_metrics = _run_metrics_of(warm_path)
        load_model(warm, cfg=cfg)  # same architecture, or a ValueError naming the options
        if int(warm["step"]) >= cfg.iterations:
            raise ValueError(f"config `warm_start` is at step {int(warm['step'])}, which already reaches "
                             f"`iterations` ({cfg.iterations}); raise `iterations` (the total step count)")
        src = dict(warm["config"])
        # a checkpoint without its shape names (older, or shipped): judged by its split alone
        if (cfg.val_shapes and warm.get("train_shapes") is None and src.get("dataset") == cfg.dataset
                and src.get("split") == cfg.split
                and int(src.get("val_shapes", 0)) < cfg.val_shapes):
            raise ValueError(f"config `warm_start`: its weights were trained on {cfg.dataset} {cfg.split!r} with "
                             f"`val_shapes` {int(src.get('val_shapes', 0))}, so some of the {cfg.val_shapes} "
                             f"held-out shapes (`val_shapes`) were trained on; validation would be biased")
    torch.manual_seed(cfg.seed)
    generator = torch.Generator().manual_seed(cfg.seed)
    if store is None:
        dataset = open_dataset(cfg)
        names = without_excluded(dataset.split(cfg.split), cfg, f"the {cfg.split!r} split of {dataset.name}")
        if len(names) >= 2 and cfg.max_shapes == 1:
            raise ValueError("config `max_shapes` is 1: training needs at least 2 shapes (0: all)")
        if cfg.max_shapes:
            names = names[:cfg.max_shapes]
        store = ShapeStore(dataset, names, cfg, progress=progress, cache_dir=cfg.cache_dir or out_dir / "cache")
        names = store.names
    else:  # a given store: its shapes, less the excluded ones
        names = without_excluded(store.names, cfg, "the given store")
    if len(names) < 2:
        left = " once `exclude_shapes` are left out" if cfg.excluded_shapes else ""
        raise ValueError(f"training needs at least 2 shapes, the split {cfg.split!r} has {len(names)}{left}")
    names, val_names = split_validation(names, cfg)
    # the shapes these weights have seen: a warm start's own, then this run's
    trained_on = sorted(set(names) | set((warm or state or {}).get("train_shapes") or ()))
    if warm is not None and val_names and warm.get("train_shapes") is not None:
        seen = sorted(set(val_names) & set(warm["train_shapes"]))
        if seen:
            raise ValueError(f"config `warm_start`: its weights were trained on {len(seen)} of this run's "
                             f"held-out shapes (`val_shapes`, `max_shapes`, `exclude_shapes`): {seen}; "
                             "validation would be biased")
    supervised = cfg.supervised_shapes_set
    if supervised - set(names):
        raise ValueError(f"config `supervised_shapes` names shapes that are not training shapes: "
                         f"{sorted(supervised - set(names))}")
    sup_cfg = supervised_pair_config(cfg)
    val_pairs = validation_pairs(val_names, cfg.val_pairs, cfg.seed) if cfg.val_every else []
    for a, b in val_pairs:  # fail now, not at the first validation
        try:
            store.dataset.ground_truth(a, b)
        except Exception as exc:
            raise ValueError(f"config `val_every`: validation needs ground truth for the held-out shapes "
                             f"(`val_shapes`), and {a!r}-{b!r} has none ({type(exc).__name__}: {exc})") from None
    model = build_model(cfg)
    optimizer = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    step = 0
    if state is not None:
        load_weights(model, state["model"])
        optimizer.load_state_dict(state["optimizer"])
        generator.set_state(state["generator"])
        torch.set_rng_state(state["torch_rng"])
        step = int(state["step"])
    elif warm is not None:
        # weights only: a fresh optimiser, and random streams seeded apart from the first run's
        load_weights(model, warm["model"])
        step = int(warm["step"])
        torch.manual_seed(cfg.seed + step)
        generator.manual_seed(cfg.seed + step)
    origin = state if state is not None else warm
    # the step a warm-started run took its weights at (kept across resumes; None otherwise)
    if warm is not None:
        warm_step = int(warm["step"])
    elif state is not None:
        warm_step = (state.get("metrics") or {}).get("warm_start_step")
    else:
        warm_step = None
    extra = {} if warm_step is None else {"warm_start_step": int(warm_step)}
    elapsed0 = float((origin.get("metrics") or {}).get("elapsed", 0.0)) if origin is not None else 0.0
    val_path = out_dir / "validation.csv"
    # the best validation so far and the validations since: from the checkpoint being resumed
    vstate = {"best_val_fm": math.inf, "best_val_step": 0, "bad_validations": 0}
    carried = False  # a resumed run keeps its validation state, even through a resume without validation
    if state is not None:
        saved_v = {k: v for k, v in (state.get("metrics") or {}).items() if k in vstate}
        vstate.update(saved_v)
        carried = bool(saved_v)
        if carried or cfg.val_every:
            _check_best(out_dir / "best.pt", vstate["best_val_step"])
    val_rows = _read_metrics(val_path, step) if state is not None else []
    if state is not None:
        rows = _read_metrics(metrics_path, step)
    elif warm_metrics is not None:  # the log of the run the weights come from, up to their step
        rows = _read_metrics(warm_metrics, step)
    else:  # a fresh run (or a shipped model's weights): a fresh log, whatever out_dir held
        rows = []
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write(out_dir / "config.toml", lambda fh: fh.write(cfg.to_toml()), mode="w")
    model.train()
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=cfg.iterations, initial=step, desc="train", dynamic_ncols=True)
    running = None
    t0 = time.perf_counter()
    last = {}
    stopped = bool(cfg.patience) and vstate["bad_validations"] >= cfg.patience
    while step < cfg.iterations and not stopped:
        i, j = torch.randperm(len(names), generator=generator)[:2].tolist()
        n1, n2 = names[i], names[j]
        ops1, ops2 = store.ops[n1], store.ops[n2]
        x1 = store.network_input(n1, augment(ops1.vertices, cfg, generator))
        x2 = store.network_input(n2, augment(ops2.vertices, cfg, generator))
        pair_cfg = sup_cfg if n1 in supervised or n2 in supervised else cfg
        gt = None
        if pair_cfg.loss == "supervised":
            gt = (store.gt_fmap(n1, n2, cfg.k), store.gt_fmap(n2, n1, cfg.k))
        out = model(x1, x2, ops1, ops2)
        losses = pair_losses(out, pair_cfg, gt, (ops1.evals, ops2.evals))
        optimizer.zero_grad(set_to_none=True)
        losses["loss"].backward()
        lr_now = cfg.lr_at(step)
        for group in optimizer.param_groups:
            group["lr"] = lr_now
        grad_norm = clip_gradients(model.parameters(), cfg.grad_clip)
        optimizer.step()
        step += 1
        last = {k: float(v.detach()) for k, v in losses.items()}
        if not math.isfinite(last["loss"]):
            raise FloatingPointError(f"loss is {last['loss']} at step {step} (pair {n1}, {n2}); "
                                     f"the last checkpoint in {ckpt_path} is intact")
        running = last["loss"] if running is None else 0.95 * running + 0.05 * last["loss"]
        if callback is not None:
            callback(step, last)
        if bar is not None:
            bar.update(1)
            bar.set_postfix(loss=f"{running:.4g}")
        validated = bool(cfg.val_every) and step % cfg.val_every == 0
        if validated:
            tv = time.perf_counter()
            val = validate(model, store, val_pairs)
            if val["val_fm"] < vstate["best_val_fm"]:
                vstate.update(best_val_fm=val["val_fm"], best_val_step=step, bad_validations=0)
                save_checkpoint(out_dir / _BEST_PENDING, model, None, cfg, step, None,
                                metrics={**last, **extra, **val, "elapsed": elapsed0 + time.perf_counter() - t0},
                                train_shapes=trained_on)
            else:
                vstate["bad_validations"] += 1
            val_rows.append({"step": step, **{k: f"{v:.6g}" for k, v in val.items()},
                             "best_step": vstate["best_val_step"], "val_seconds": f"{time.perf_counter() - tv:.3f}"})
            _write_metrics(val_path, val_rows, _VALIDATION)
            stopped = bool(cfg.patience) and vstate["bad_validations"] >= cfg.patience
        if step % cfg.log_every == 0 or step == cfg.iterations or stopped:
            rows.append({"step": step, **{k: f"{v:.6g}" for k, v in last.items()},
                         "seconds": f"{elapsed0 + time.perf_counter() - t0:.3f}", "lr": f"{lr_now:.6g}",
                         "grad_norm": f"{grad_norm:.6g}"})
        vmetrics = vstate if (cfg.val_every or carried) else {}
        # a checkpoint at every validation too: best.pt is never ahead of the checkpoint's record
        if step % cfg.checkpoint_every == 0 or step == cfg.iterations or stopped or validated:
            _write_metrics(metrics_path, rows)
            save_checkpoint(ckpt_path, model, optimizer, cfg, step, generator,
                            metrics={**last, **extra, **vmetrics, "elapsed": elapsed0 + time.perf_counter() - t0},
                            train_shapes=trained_on)
            if (out_dir / _BEST_PENDING).is_file():  # the checkpoint now records it
                os.replace(out_dir / _BEST_PENDING, out_dir / "best.pt")
        if cfg.snapshot_every and step % cfg.snapshot_every == 0:
            save_checkpoint(out_dir / "snapshots" / f"step_{step:06d}.pt", model, None, cfg, step, None,
                            metrics={**last, **extra, "elapsed": elapsed0 + time.perf_counter() - t0},
                            train_shapes=trained_on)
    if bar is not None:
        bar.close()
    model.eval()
    out = {"model": model, "config": cfg, "step": step, "metrics_path": metrics_path, "checkpoint": ckpt_path}
    if cfg.val_every:
        out.update(validation_path=val_path, best=out_dir / "best.pt" if vstate["best_val_step"] else None,
                   best_step=int(vstate["best_val_step"]), stopped_early=stopped and step < cfg.iterations)
    return out
