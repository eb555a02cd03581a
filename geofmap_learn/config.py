"""Training configuration: one validated, frozen record, read from TOML/YAML or flags."""

from __future__ import annotations

import dataclasses
import json
import math
import numbers
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["TrainConfig", "load_config"]

_DATASETS = ("FAUST_r", "SMAL_r", "TOSCA_r", "SCAPE", "folder")
_FLOAT_KEYS = ("lr", "lr_decay", "grad_clip", "temperature", "lap_weight", "resolvent_weight", "commute_weight",
               "noise", "scale_min", "scale_max", "proper_weight")


@dataclass(frozen=True)
class TrainConfig:
    """Every option of ``geofmap-learn train`` (each is also a ``--flag``).

    Attributes
    ----------
    dataset : str
        ``FAUST_r``, ``SMAL_r``, ``TOSCA_r``, ``SCAPE`` or ``folder`` (with ``root`` holding
        the shapes and ``corres_dir`` the ``.vts`` files).
    root : str
        Dataset root.
    split : str
        Training split (``train``; ``all`` for every shape).
    corres_dir : str
        ``.vts`` folder for ``dataset = "folder"``.
    align_to : str
        A shape of the dataset: every shape (training and test) is turned about the vertical
        axis onto its heading (:func:`geofmap.datasets.heading_aligned`, the yaw measured from
        the ground-truth template points). An oracle preprocessing, a protocol of its own: the
        benchmarks' shapes face different ways. Empty (default): the shapes as stored.
    extractor : {'diffusionnet', 'dgcnn', 'deltaconv'}
    input : {'xyz', 'hks', 'wks'}
    smooth : bool
        The as-smooth-as-possible wrapper (sec. 4.2); ``n_eig`` eigenfunctions.
    properness : {'none', 'adjoint', 'feature'}
    loss : {'supervised', 'unsupervised'}
    proper_weight : float or None
        Weight of ``||C - C_proper||^2``. Default (``None``): 1 for supervised (eq. 7), 0 for
        unsupervised (the paper applies eq. 8 to the proper maps instead).
    lap_weight, resolvent_weight : float
        Regularisation of the fmap layer.
    commute_weight : float
        Weight of a Laplacian-commutativity term ``||C12 L1 - L2 C12||^2 + ||C21 L2 - L1 C21||^2``
        (:func:`geofmap_learn.functional.laplacian_commutativity_loss`, eigenvalues scaled by the
        largest of the pair's first ``k``) added to the fmap loss, on the same fmaps as the loss (the proper
        ones for unsupervised training with properness). It penalises maps that do not commute
        with the Laplacians, which bijectivity and orthogonality alone allow (a head-to-tail
        reversal, for one). Default 0: the paper's losses. Its value is part of ``fmap_loss``
        in ``metrics.csv``.
    iterations, lr, seed : int, float, int
    lr_decay_every, lr_decay : int, float
        A step schedule: the learning rate of step ``s`` (counted from 0 over the whole run,
        a warm start's steps included) is ``lr * lr_decay ** (s // lr_decay_every)``, as
        DiffusionNet's training scripts decay theirs. ``lr_decay_every = 0`` (default): a
        constant ``lr``, the paper's protocol. ``lr_decay`` in (0, 1] (0.5).
    grad_clip : float
        Scale the gradients down to this global L2 norm when it is larger
        (``torch.nn.utils.clip_grad_norm_``'s rule). 0 (default): no clipping. Either way
        ``metrics.csv`` logs the norm before clipping (``grad_norm``).
    k : int
        Fmap size (30).
    n_eig : int
        Eigenpairs per shape (128: diffusion and smoothing).
    width, n_blocks, out_channels : int
        Extractor sizes (DiffusionNet width/blocks; both: output channels).
    temperature : float
        Soft-map temperature (0.07).
    similarity : {'dot', 'euclidean'}
        Score of the soft maps (the paper: dot).
    normalize_features : bool
        Feature-based properness on L2-normalised features (cosine scores; default true),
        and NN matching of such a model on the same normalised features.
    rotate : {'so3', 'y', 'none'}
        Random rotation augmentation (any rotation, about the vertical axis, none).
    noise : float
        Std of the Gaussian vertex noise, in units of the unit-area shape.
    scale_min, scale_max : float
        Random scaling range ([0.9, 1.1]).
    laplacian : {'cotan', 'robust'}
    cache_dir : str
        Operator cache (default: ``<out_dir>/cache``).
    out_dir : str
        Checkpoints (``checkpoint.pt``), ``metrics.csv`` and ``config.toml``.
    checkpoint_every, log_every : int
        A checkpoint (a ``metrics.csv`` row) every this many steps and at the last step of
        a run; a resumed run's log therefore also holds a row where the earlier part stopped
        (an uninterrupted run has it only when that step is a multiple of ``log_every``).
    snapshot_every : int
        Also keep ``<out_dir>/snapshots/step_NNNNNN.pt`` (weights and config only) every this
        many steps, to evaluate a run at several lengths (0: never).
    exclude_shapes : str
        Shapes of the split left out of training (and of the validation shapes), as a
        comma-separated list of names (``"hippo5,hippo_walking"``); each must be in the
        split. Empty (default): none.
    supervised_shapes : str
        Unsupervised runs only: a training pair with one of these shapes (comma-separated
        names, each a training shape) is trained with the supervised loss (eq. 7, on its
        ground truth) in place of eq. 8, with the same properness weight; the other pairs
        stay unsupervised, and ``metrics.csv``'s ``fmap_loss`` is whichever loss the step's
        pair had. Empty (default): none.
    max_shapes : int
        Use only the first ``max_shapes`` shapes of the split, once ``exclude_shapes`` are
        left out (0: all).
    threads : int
        torch threads (0: torch's default).
    warm_start : str
        Start from the weights of another geofmap_learn checkpoint (a path, or
        ``pretrained:NAME`` for a shipped model) instead of a random initialisation: same
        architecture required; the optimiser starts afresh; the step counter, the training
        wall time and the log continue from that checkpoint's (so ``iterations`` stays the
        total; the log is read from the source run's ``metrics.csv``, beside the checkpoint
        or, for a snapshot, in its run folder; a shipped model has none, so the log starts
        at its step). Empty (default): a fresh network.
    val_shapes : int
        Hold the last ``val_shapes`` shapes of the split out of training, as a validation
        set (0: train on every shape; otherwise at least 2, leaving at least 2). They need
        ground truth; it is read for validation only, never by the losses.
    val_pairs : int
        Validate on this many unordered pairs of the held-out shapes, drawn once with
        ``seed`` (0: every pair).
    val_every : int
        At every multiple of this many steps (only there, so that a run whose ``iterations``
        is raised later validates as an uninterrupted one: make ``iterations`` a multiple),
        the mean FM and NN errors (x100) of the validation pairs go to
        ``<out_dir>/validation.csv``, a checkpoint is written, and a new lowest FM error
        writes ``<out_dir>/best.pt`` (weights and config, like a snapshot). 0: never. The
        training seconds of ``metrics.csv`` include the validations (``val_seconds`` of
        validation.csv says how long each took).
    patience : int
        Stop training after this many validations in a row without a lower FM error (the
        checkpoint records the count: resuming such a run does not train further unless
        ``patience`` is raised or set to 0). 0: train to ``iterations``.
    """

    dataset: str = "FAUST_r"
    root: str = ""
    split: str = "train"
    corres_dir: str = ""
    align_to: str = ""
    extractor: str = "diffusionnet"
    input: str = "xyz"
    smooth: bool = False
    properness: str = "none"
    loss: str = "unsupervised"
    proper_weight: float | None = None
    lap_weight: float = 0.0
    resolvent_weight: float = 1e-3
    commute_weight: float = 0.0
    iterations: int = 1000
    lr: float = 1e-3
    lr_decay_every: int = 0
    lr_decay: float = 0.5
    grad_clip: float = 0.0
    seed: int = 0
    k: int = 30
    n_eig: int = 128
    width: int = 128
    n_blocks: int = 4
    out_channels: int = 128
    temperature: float = 0.07
    similarity: str = "dot"
    normalize_features: bool = True
    rotate: str = "so3"
    noise: float = 0.005
    scale_min: float = 0.9
    scale_max: float = 1.1
    laplacian: str = "cotan"
    cache_dir: str = ""
    out_dir: str = "runs/default"
    checkpoint_every: int = 100
    log_every: int = 10
    snapshot_every: int = 0
    exclude_shapes: str = ""
    supervised_shapes: str = ""
    max_shapes: int = 0
    threads: int = 0
    warm_start: str = ""
    val_shapes: int = 0
    val_pairs: int = 0
    val_every: int = 0
    patience: int = 0
    extra: dict = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self):
        if self.extra:
            raise ValueError(f"unknown config key(s): {sorted(self.extra, key=str)}")
        for f in dataclasses.fields(self):  # NumPy scalars and the like -> plain Python numbers
            val = getattr(self, f.name)  # (subclasses too: np.float64 is a float, np.str_ a str)
            if isinstance(val, numbers.Integral) and not isinstance(val, bool) and type(val) is not int:
                object.__setattr__(self, f.name, int(val))
            elif isinstance(val, numbers.Real) and not isinstance(val, (bool, int)) and type(val) is not float:
                object.__setattr__(self, f.name, float(val))
            elif type(val).__module__ == "numpy" and type(val).__name__ in ("bool_", "bool"):  # NumPy 2: "bool"
                object.__setattr__(self, f.name, bool(val))
            elif isinstance(val, str) and type(val) is not str:
                object.__setattr__(self, f.name, str(val))
        choices = {
            "dataset": _DATASETS, "extractor": ("diffusionnet", "dgcnn", "deltaconv"), "input": ("xyz", "hks", "wks"),
            "properness": ("none", "adjoint", "feature"), "loss": ("supervised", "unsupervised"),
            "rotate": ("so3", "y", "none"), "laplacian": ("cotan", "robust"), "similarity": ("dot", "euclidean"),
        }
        for key, allowed in choices.items():
            if getattr(self, key) not in allowed:
                raise ValueError(f"config `{key}` must be one of {allowed}, got {getattr(self, key)!r}")
        for f in dataclasses.fields(self):
            if f.name == "extra":
                continue
            val = getattr(self, f.name)
            want = f.type if isinstance(f.type, str) else f.type.__name__
            if "bool" in want and not isinstance(val, bool):
                raise TypeError(f"config `{f.name}` must be true or false, got {val!r}")
            if want == "int" and (isinstance(val, bool) or not isinstance(val, numbers.Integral)):
                raise TypeError(f"config `{f.name}` must be an integer, got {val!r}")
            if "float" in want and val is not None and (isinstance(val, bool) or not isinstance(val, numbers.Real)):
                raise TypeError(f"config `{f.name}` must be a number, got {val!r}")
            if want == "str" and not isinstance(val, str):
                raise TypeError(f"config `{f.name}` must be a string, got {val!r}")
        for key in ("iterations", "k", "n_eig", "width", "n_blocks", "out_channels", "checkpoint_every", "log_every"):
            if getattr(self, key) < 1:
                raise ValueError(f"config `{key}` must be >= 1, got {getattr(self, key)}")
        for key in ("max_shapes", "threads", "snapshot_every", "val_shapes", "val_pairs", "val_every", "patience",
                    "lr_decay_every"):
            if getattr(self, key) < 0:
                raise ValueError(f"config `{key}` must be >= 0, got {getattr(self, key)}")
        if not 0 <= self.seed < 2**63:
            raise ValueError(f"config `seed` must be in [0, 2**63), got {self.seed}")
        for key in ("lr", "temperature"):
            if not 0 < getattr(self, key) < math.inf:
                raise ValueError(f"config `{key}` must be finite and > 0, got {getattr(self, key)}")
        if not 0 < self.lr_decay <= 1:
            raise ValueError(f"config `lr_decay` must be in (0, 1], got {self.lr_decay}")
        for key in ("lap_weight", "resolvent_weight", "commute_weight", "noise", "grad_clip"):
            if not 0 <= getattr(self, key) < math.inf:
                raise ValueError(f"config `{key}` must be finite and >= 0, got {getattr(self, key)}")
        if self.proper_weight is not None and not 0 <= self.proper_weight < math.inf:
            raise ValueError(f"config `proper_weight` must be finite and >= 0, got {self.proper_weight}")
        if not 0 < self.scale_min <= self.scale_max < math.inf:
            raise ValueError(f"config `scale_min` and `scale_max` must satisfy 0 < scale_min <= scale_max < inf, "
                             f"got {self.scale_min}, {self.scale_max}")
        if self.k > self.n_eig:
            raise ValueError(f"config `k` ({self.k}) must be <= `n_eig` ({self.n_eig})")
        if self.out_channels < self.k and self.lap_weight == 0 and self.resolvent_weight == 0:
            raise ValueError(f"config `out_channels` ({self.out_channels}) < `k` ({self.k}) with no regulariser "
                             "(`lap_weight` and `resolvent_weight` 0): the fmap layer's least squares would be "
                             "rank-deficient; raise `out_channels` or set a regulariser weight")
        for key in ("exclude_shapes", "supervised_shapes"):
            names = _shape_names(getattr(self, key))
            if any(not n for n in names):
                raise ValueError(f"config `{key}` must be comma-separated shape names, got an empty name "
                                 f"in {getattr(self, key)!r}")
            if len(set(names)) < len(names):
                raise ValueError(f"config `{key}` names a shape twice: {getattr(self, key)!r}")
        if self.supervised_shapes_set and self.loss == "supervised":
            raise ValueError("config `supervised_shapes` is for unsupervised runs; with `loss` 'supervised' every "
                             "pair is supervised")
        both = sorted(set(self.excluded_shapes) & self.supervised_shapes_set)
        if both:
            raise ValueError(f"config `supervised_shapes` names shapes that `exclude_shapes` leaves out: {both}")
        if self.val_shapes == 1:
            raise ValueError("config `val_shapes` must be 0 or >= 2 (a validation pair needs two shapes), got 1")
        if self.val_every and not self.val_shapes:
            raise ValueError(f"config `val_every` ({self.val_every}) needs `val_shapes` (the held-out shapes), "
                             f"which is 0")
        if self.patience and not self.val_every:
            raise ValueError(f"config `patience` ({self.patience}) needs `val_every` (validations to count), "
                             f"which is 0")

    def lr_at(self, step: int) -> float:
        """The learning rate of step ``step`` (counted from 0) under the step schedule."""
        if not self.lr_decay_every:
            return self.lr
        return self.lr * self.lr_decay ** (int(step) // self.lr_decay_every)

    @property
    def excluded_shapes(self) -> tuple:
        """``exclude_shapes`` as a tuple of names (stripped; empty: none)."""
        return _shape_names(self.exclude_shapes)

    @property
    def supervised_shapes_set(self) -> frozenset:
        """``supervised_shapes`` as a set of names (stripped; empty: none)."""
        return frozenset(_shape_names(self.supervised_shapes))

    @property
    def effective_proper_weight(self) -> float:
        """``proper_weight`` with its default resolved."""
        if self.proper_weight is not None:
            return float(self.proper_weight)
        return 1.0 if self.loss == "supervised" else 0.0

    @classmethod
    def from_dict(cls, values: dict) -> "TrainConfig":
        """Build from a mapping; unknown keys raise a ``ValueError`` naming them."""
        if not isinstance(values, dict):
            raise TypeError(f"a config must be a mapping, got {type(values).__name__}")
        names = {f.name for f in dataclasses.fields(cls)} - {"extra"}
        known = {k: v for k, v in values.items() if k in names}
        extra = {k: v for k, v in values.items() if k not in names}
        for key in _FLOAT_KEYS:
            val = known.get(key)
            if isinstance(val, int) and not isinstance(val, bool):
                known[key] = float(val)

        return cls(**known, extra=extra)

    def to_dict(self) -> dict:
        """Plain mapping (no ``extra``), suitable for TOML/JSON and checkpoints."""
        d = dataclasses.asdict(self)
        d.pop("extra")
        return d

    def replace(self, **changes) -> "TrainConfig":
        """A copy with some options changed (validated)."""
        d = self.to_dict()
        d.update(changes)
        return TrainConfig.from_dict(d)

    def to_toml(self) -> str:
        """The config as TOML text (``None`` values are omitted)."""
        lines = []
        for key, val in self.to_dict().items():
            if val is None:
                continue
            if isinstance(val, bool):
                lines.append(f"{key} = {'true' if val else 'false'}")
            elif isinstance(val, (int, float)):
                lines.append(f"{key} = {val!r}")
            else:  # a JSON string is a valid TOML basic string (same escapes), but for the characters
                # outside the BMP: JSON escapes them as surrogate pairs, TOML as one \UXXXXXXXX
                lines.append(f"{key} = {_toml_string(val)}")
        return "\n".join(lines) + "\n"


def _toml_string(value: str) -> str:
    """``value`` as a TOML basic string: JSON's escapes, with ``\\UXXXXXXXX`` for a character
    outside the BMP (TOML has no surrogate pairs)."""
    return "".join(c if ord(c) < 0x7f else f"\\u{ord(c):04x}" if ord(c) <= 0xffff else f"\\U{ord(c):08x}"
                   for c in json.dumps(value, ensure_ascii=False))


def _shape_names(value: str) -> tuple:
    """A comma-separated list of shape names as a tuple (stripped; an empty string: none)."""
    if not value.strip():
        return ()
    return tuple(n.strip() for n in value.split(","))


def load_config(path) -> TrainConfig:
    """Read a ``.toml``, ``.yaml`` or ``.yml`` config file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"config file not found: {path}")
    suffix = path.suffix.lower()
    if suffix == ".toml":
        try:
            import tomllib
        except ImportError:  # Python 3.10
            import tomli as tomllib
        try:
            values = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"invalid TOML in {path}: {exc}") from None
    elif suffix in (".yaml", ".yml"):
        try:
            import yaml
        except ImportError as exc:
            raise ImportError("YAML configs need PyYAML: pip install 'geofmap[learn]'") from exc
        try:
            values = yaml.safe_load(path.read_text())
        except yaml.YAMLError as exc:
            raise ValueError(f"invalid YAML in {path}: {exc}") from None
        if values is None:  # an empty file (not `[]`, `0` or `false`: not a mapping, refused below)
            values = {}
        if isinstance(values, dict):  # YAML 1.1 reads 1e-3 (no dot) as a string: take it as the number
            for key in _FLOAT_KEYS:
                if isinstance(values.get(key), str):
                    try:
                        values[key] = float(values[key])
                    except ValueError:
                        pass  # reported by TrainConfig with the key's name
    else:
        raise ValueError(f"config file must end in .toml, .yaml or .yml, got {path.name}")
    try:
        return TrainConfig.from_dict(values)
    except (TypeError, ValueError) as exc:
        raise type(exc)(f"{path}: {exc}") from None
