"""Loaders for the standard shape-correspondence benchmarks and for a user's own folders.

No downloads: every loader takes the root folder of a dataset laid out as published
(``../shared/data/README.md`` describes the copies this project tests against) and raises
a clear error naming the expected file when something is missing.

Ground truth (``.vts`` files): line ``i`` holds the **1-based** vertex of this shape matched
to point ``i`` of a shared template. Between shapes A and B the ground truth pairs
``A.vts[i]`` with ``B.vts[i]``. :meth:`ShapeCollection.ground_truth` returns them 0-based; a
map ``p2p_21`` (for each vertex of shape 2 a vertex of shape 1) is evaluated by comparing
``p2p_21[vts2]`` with ``vts1`` on shape 1.

Pair protocols (:meth:`ShapeCollection.pairs`):

- ``"unordered"``: every unordered pair of distinct shapes of the split, each once
  (FAUST_r test: 20 shapes, 190 pairs);
- ``"ordered"``: every ordered pair of distinct shapes, both directions (FAUST_r test: 380);
- ``"file"``: the dataset's published pair list (FAUST_r ``test_pairs.txt``: the BCICP
  paper's 300 pairs; TOSCA_r ``test_pairs.txt``: 284 within-class pairs).

Datasets whose shapes fall into classes (TOSCA_r) only pair shapes of the same class.

Headings: the benchmarks are y-up, but their shapes face different ways about the vertical
axis (SMAL_r's 49 animals face over about 270 degrees of the circle). :func:`heading_aligned` returns a copy of a
collection whose meshes are turned about the vertical axis onto a reference shape's heading,
by the yaw :func:`yaw_onto` measures from the ground-truth template points. It reads the ground
truth of every shape, test shapes included: an **oracle** preprocessing, a protocol of its own
and never the benchmark's.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from functools import lru_cache
from itertools import combinations, permutations
from pathlib import Path

import numpy as np

from geofmap._validation import check_positive_int
from geofmap.io import load_mesh
from geofmap.mesh import Mesh

__all__ = [
    "ShapeCollection",
    "faust_r",
    "smal_r",
    "tosca_r",
    "scape",
    "folder",
    "load_dataset",
    "DATASETS",
    "PROTOCOLS",
    "read_vts",
    "heading_aligned",
    "yaw_onto",
    "turn_about_vertical",
]

PROTOCOLS = ("unordered", "ordered", "file")
_MESH_SUFFIXES = (".off", ".obj", ".ply")


def read_vts(path, n_vertices: int | None = None, n_template: int | None = None) -> np.ndarray:
    """Read a ``.vts`` ground-truth file and return **0-based** vertex indices.

    Parameters
    ----------
    path : str or os.PathLike
    n_vertices : int, optional
        Vertices of the shape; every index must lie in ``[1, n_vertices]`` (1-based).
    n_template : int, optional
        Required number of lines.

    Returns
    -------
    vts : (t,) int array
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"ground-truth file not found: {path}")
    try:
        raw = np.loadtxt(path, dtype=np.float64, ndmin=1)
    except ValueError as err:
        raise ValueError(f"{path}: not a list of integers, one per line ({err})") from None
    if raw.ndim != 1 or raw.size == 0:
        raise ValueError(f"{path}: expected one vertex index per line, got an array of shape {raw.shape}")
    if not np.all(raw == np.round(raw)):
        raise ValueError(f"{path}: vertex indices must be integers")
    vts = raw.astype(np.intp)
    if n_template is not None and vts.size != n_template:
        raise ValueError(f"{path}: expected {n_template} lines (one per template point), got {vts.size}")
    lo, hi = int(vts.min()), int(vts.max())
    if lo < 1 or (n_vertices is not None and hi > n_vertices):
        bound = f"[1, {n_vertices}]" if n_vertices is not None else ">= 1"
        raise ValueError(f"{path}: 1-based vertex indices must lie in {bound}, got [{lo}, {hi}]")
    return vts - 1


@dataclass(frozen=True, eq=False)
class ShapeCollection:
    """A benchmark: shape files, ground truth, splits and pair protocols.

    Use the loaders (:func:`faust_r`, :func:`smal_r`, :func:`tosca_r`, :func:`scape`,
    :func:`folder`) rather than building one by hand.

    Attributes
    ----------
    name : str
    root : pathlib.Path
    shape_paths : dict
        Shape name -> mesh file.
    vts_paths : dict
        Shape name -> ``.vts`` file (empty when the ground truth is the identity).
    sym_paths : dict
        Shape name -> left-right flipped ``.sym.vts`` file, where available.
    splits : dict
        Split name (``"train"``, ``"test"``, ``"all"``) -> tuple of shape names.
    pair_files : dict
        Split name -> published pair-list file.
    n_template : int or None
        Lines of every ``.vts`` file.
    classes : dict
        Shape name -> class; pairs are only formed within a class. Empty: one class.
    identity_template : tuple of int or None
        With identity ground truth (no ``.vts``), the vertices that serve as template points
        on every shape; ``None``: every vertex.
    turns : dict
        Shape name -> degrees: :meth:`mesh` returns that shape turned about the vertical
        (y) axis through its vertex centroid (:func:`turn_about_vertical`). Empty for the
        loaders; :func:`heading_aligned` fills it.
    """

    name: str
    root: Path
    shape_paths: dict
    vts_paths: dict = field(default_factory=dict)
    sym_paths: dict = field(default_factory=dict)
    splits: dict = field(default_factory=dict)
    pair_files: dict = field(default_factory=dict)
    n_template: int | None = None
    classes: dict = field(default_factory=dict)
    identity_template: tuple | None = None
    turns: dict = field(default_factory=dict)

    @property
    def names(self) -> tuple:
        """Every shape name, sorted."""
        return tuple(sorted(self.shape_paths))

    def split(self, split: str = "test") -> tuple:
        """Shape names of a split (``"all"`` is always available)."""
        if split == "all":
            return self.names
        if split not in self.splits:
            raise ValueError(f"`split` must be one of {sorted(set(self.splits) | {'all'})} for {self.name}, got {split!r}")
        return self.splits[split]

    def _check_name(self, name):
        if name not in self.shape_paths:
            raise ValueError(f"unknown shape {name!r} in {self.name} (root {self.root})")

    def mesh(self, name: str) -> Mesh:
        """Load one shape (turned by ``turns[name]`` degrees about the vertical axis, if set)."""
        self._check_name(name)
        path = self.shape_paths[name]
        degrees = self.turns.get(name, 0.0)
        if degrees:
            return _load_turned_mesh(path, *_file_stamp(path), float(degrees))
        return _load_cached_mesh(path, *_file_stamp(path))

    def vts(self, name: str, *, symmetric: bool = False) -> np.ndarray:
        """0-based template correspondences of one shape (``symmetric``: the flipped ones)."""
        self._check_name(name)
        path = self.shape_paths[name]
        mesh = _load_cached_mesh(path, *_file_stamp(path))  # as stored: a turn keeps the vertices' order
        if symmetric:
            if name not in self.sym_paths:
                raise ValueError(f"{self.name} has no symmetric ground truth (.sym.vts) for {name!r}")
            path = self.sym_paths[name]
            return _read_vts_cached(path, *_file_stamp(path), mesh.n_vertices, self.n_template).copy()
        if not self.vts_paths:  # identity ground truth: the same vertices on every shape
            if self.identity_template is not None:
                return np.asarray(self.identity_template, dtype=np.int64)
            return np.arange(mesh.n_vertices)
        path = self.vts_paths[name]
        return _read_vts_cached(path, *_file_stamp(path), mesh.n_vertices, self.n_template).copy()

    def template_points(self, name: str) -> np.ndarray:
        """``(n_template, 3)`` float: the shape's vertices (turned, if ``turns`` says so) at
        its template points, so that row ``i`` is the same template point on every shape."""
        return self.mesh(name).vertices[self.vts(name)]

    @property
    def has_symmetry(self) -> bool:
        """Whether every shape has a ``.sym.vts``."""
        return bool(self.sym_paths) and set(self.sym_paths) == set(self.shape_paths)

    def ground_truth(self, name1: str, name2: str, *, symmetric: bool = False):
        """``(vts1, vts2)``: 0-based vertices of shape 1 and shape 2 that correspond.

        A map ``p2p_21`` is right at template point ``i`` when ``p2p_21[vts2[i]] == vts1[i]``.
        ``symmetric=True`` returns the left-right flipped truth of shape 1 instead.
        """
        vts1, vts2 = self.vts(name1, symmetric=symmetric), self.vts(name2)
        if vts1.shape != vts2.shape:
            raise ValueError(f"{self.name}: shape {name1!r} has {vts1.size} template points and {name2!r} {vts2.size}: "
                             f"no ground truth pairs them")
        return vts1, vts2

    def pairs(self, split: str = "test", protocol: str = "unordered") -> list:
        """Pairs ``(name1, name2)`` of a split under a named protocol (module docstring)."""
        if protocol not in PROTOCOLS:
            raise ValueError(f"`protocol` must be one of {PROTOCOLS}, got {protocol!r}")
        if protocol == "file":
            if split not in self.pair_files:
                raise ValueError(f"{self.name} has no pair-list file for split {split!r} "
                                 f"(available: {sorted(self.pair_files) or 'none'})")
            return read_pair_file(self.pair_files[split], self.shape_paths)
        names = self.split(split)
        gen = combinations(names, 2) if protocol == "unordered" else permutations(names, 2)
        return [(a, b) for a, b in gen if self.classes.get(a) == self.classes.get(b)]


def turn_about_vertical(vertices, degrees: float) -> np.ndarray:
    """``vertices`` turned by ``degrees`` about the vertical (y) axis through their centroid.

    Parameters
    ----------
    vertices : (n, 3) float array
    degrees : float
        Positive turns the +x axis towards -z (``x' = cos a x + sin a z``,
        ``z' = -sin a x + cos a z``), the convention of :func:`yaw_onto`.

    Returns
    -------
    (n, 3) float array
    """
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"`vertices` must have shape (n, 3), got {v.shape}")
    if not math.isfinite(degrees):
        raise ValueError(f"`degrees` must be finite, got {degrees}")
    a = math.radians(degrees)
    c, s = math.cos(a), math.sin(a)
    rot = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    centre = v.mean(0)
    return (v - centre) @ rot.T + centre


def yaw_onto(points, ref) -> float:
    """Degrees of the turn about the vertical (y) axis that best maps ``points`` onto ``ref``.

    The least-squares fit over rotations about y alone (a 2D Procrustes problem in the
    x-z plane, closed form), of the centred point sets: ``turn_about_vertical(points, yaw)``
    is then as close to ``ref`` (up to a translation) as a turn about y can make it.

    Parameters
    ----------
    points, ref : (m, 3) float array
        Corresponding points: row ``i`` of both is the same template point (for a
        collection, ``mesh.vertices[vts]``).

    Returns
    -------
    float
        In (-180, 180].
    """
    p, r = np.asarray(points, dtype=np.float64), np.asarray(ref, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"`points` must have shape (m, 3), got {p.shape}")
    if r.shape != p.shape:
        raise ValueError(f"`ref` must have the shape of `points` {p.shape}, got {r.shape}")
    for arg, arr in (("points", p), ("ref", r)):
        if not np.isfinite(arr).all():
            raise ValueError(f"`{arg}` must be finite")
    p, r = p - p.mean(0), r - r.mean(0)
    # maximise sum r . R p = cos a * A + sin a * B over the angle a
    a_term = float(np.sum(r[:, 0] * p[:, 0] + r[:, 2] * p[:, 2]))
    b_term = float(np.sum(r[:, 0] * p[:, 2] - r[:, 2] * p[:, 0]))
    if a_term == 0.0 and b_term == 0.0:
        raise ValueError("`points` and `ref` do not fix a heading (no spread in the x-z plane)")
    yaw = math.degrees(math.atan2(b_term, a_term))
    return yaw + 360.0 if yaw <= -180.0 else yaw  # atan2 gives -180 for a half turn


def heading_aligned(collection: ShapeCollection, reference: str) -> ShapeCollection:
    """A copy of ``collection`` whose every shape faces the way ``reference`` does.

    Each shape is turned about the vertical (y) axis by :func:`yaw_onto` of its ground-truth
    template points onto those of ``reference``. An **oracle** preprocessing: it reads the
    ground truth of every shape, test shapes included, so results on such a copy are a
    protocol of their own, never the benchmark's.

    Parameters
    ----------
    collection : ShapeCollection
        Its shapes must be y-up and have template ground truth (``.vts`` or identity).
    reference : str
        A shape of ``collection``.

    Returns
    -------
    ShapeCollection
        The same shapes, splits and ground truth, with ``turns`` set.
    """
    if reference not in collection.shape_paths:
        raise ValueError(f"`reference` must be a shape of {collection.name}, got {reference!r}")
    if collection.turns:
        raise ValueError(f"`collection` ({collection.name}) is already turned; align the loader's collection")
    plain = replace(collection, turns={})
    ref = plain.template_points(reference)
    turns = {}
    for name in plain.names:
        points = plain.template_points(name)
        if points.shape != ref.shape:
            raise ValueError(f"{collection.name}: shape {name!r} has {len(points)} template points and the "
                             f"`reference` {reference!r} {len(ref)}: no correspondence to fit a heading on")
        turns[name] = yaw_onto(points, ref)
    return replace(plain, turns=turns)


def _file_stamp(path: Path) -> tuple:
    """``(mtime_ns, size)`` of a file: part of the cache keys below, so that a file rewritten
    during a session is read again instead of served from the cache."""
    st = Path(path).stat()
    return st.st_mtime_ns, st.st_size


@lru_cache(maxsize=64)
def _load_cached_mesh(path: Path, mtime_ns: int, size: int) -> Mesh:
    return load_mesh(path)


@lru_cache(maxsize=64)
def _load_turned_mesh(path: Path, mtime_ns: int, size: int, degrees: float) -> Mesh:
    """The stored mesh turned about the vertical axis (read-only like every ``Mesh``, so
    sharing it between calls is safe)."""
    mesh = _load_cached_mesh(path, mtime_ns, size)
    return Mesh(turn_about_vertical(mesh.vertices, degrees), mesh.faces)


@lru_cache(maxsize=256)
def _read_vts_cached(path: Path, mtime_ns: int, size: int, n_vertices: int, n_template: int | None) -> np.ndarray:
    return read_vts(path, n_vertices, n_template)


def read_pair_file(path, known) -> list:
    """Read a pair list (two shape names a line, whitespace separated, blank lines ignored)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"pair-list file not found: {path}")
    pairs = []
    for lineno, line in enumerate(path.read_text().splitlines(), 1):
        parts = line.split()
        if not parts:
            continue
        if len(parts) != 2:
            raise ValueError(f"{path}:{lineno}: expected two shape names, got {line!r}")
        for p in parts:
            if p not in known:
                raise ValueError(f"{path}:{lineno}: unknown shape {p!r}")
        pairs.append((parts[0], parts[1]))
    return pairs


def _require_dir(path: Path, what: str) -> Path:
    if not path.is_dir():
        raise FileNotFoundError(f"{what}: folder not found: {path}")
    return path


def _shapes_in(folder: Path, suffixes=_MESH_SUFFIXES) -> dict:
    shapes = {}
    for p in sorted(folder.iterdir()):
        if p.suffix.lower() in suffixes and not p.name.startswith("."):
            if p.stem in shapes:
                raise ValueError(f"{folder}: two mesh files for shape {p.stem!r}: {shapes[p.stem].name} and {p.name}")
            shapes[p.stem] = p
    return shapes


def _match_vts(shapes: dict, corres: Path, dataset: str, layout: str):
    vts, sym = {}, {}
    missing = []
    for name in shapes:
        v = corres / f"{name}.vts"
        if not v.is_file():
            missing.append(v.name)
            continue
        vts[name] = v
        s = corres / f"{name}.sym.vts"
        if s.is_file():
            sym[name] = s
    if missing:
        raise FileNotFoundError(
            f"{dataset}: {len(missing)} shape(s) have no ground truth in {corres} (first: {missing[0]}); "
            f"expected layout: {layout}"
        )
    return vts, sym


_FAUST_LAYOUT = "ROOT/shapes/tr_reg_000.off .. tr_reg_099.off, ROOT/corres/tr_reg_XXX.vts (+ .sym.vts), ROOT/test_pairs.txt"


def faust_r(root) -> ShapeCollection:
    """FAUST remeshed (Ren et al. 2018): 100 shapes, train 000-079, test 080-099.

    Parameters
    ----------
    root : path
        The folder holding ``shapes/``, ``corres/`` and ``test_pairs.txt``.
    """
    root = Path(root)
    shapes = _shapes_in(_require_dir(root / "shapes", f"FAUST_r (expected {_FAUST_LAYOUT})"))
    expected = {f"tr_reg_{i:03d}" for i in range(100)}
    if set(shapes) != expected:
        missing, extra = sorted(expected - set(shapes)), sorted(set(shapes) - expected)
        raise FileNotFoundError(f"FAUST_r at {root}: missing {missing[:3]}, unexpected {extra[:3]}; expected {_FAUST_LAYOUT}")
    vts, sym = _match_vts(shapes, _require_dir(root / "corres", f"FAUST_r (expected {_FAUST_LAYOUT})"), "FAUST_r",
                          _FAUST_LAYOUT)
    names = sorted(shapes)
    pair_files = {"test": root / "test_pairs.txt"} if (root / "test_pairs.txt").is_file() else {}
    return ShapeCollection("FAUST_r", root, shapes, vts, sym,
                           splits={"train": tuple(names[:80]), "test": tuple(names[80:])},
                           pair_files=pair_files, n_template=5000)


_SMAL_LAYOUT = "ROOT/shapes_train/*.off, ROOT/shapes_test/*.off, ROOT/corres/NAME.vts"


def smal_r(root) -> ShapeCollection:
    """SMAL remeshed as published with DUO-FM: ``shapes_train`` (32) and ``shapes_test`` (17).

    The seed paper speaks of a 25/25 split it did not publish: a protocol difference.
    """
    root = Path(root)
    train = _shapes_in(_require_dir(root / "shapes_train", f"SMAL_r (expected {_SMAL_LAYOUT})"))
    test = _shapes_in(_require_dir(root / "shapes_test", f"SMAL_r (expected {_SMAL_LAYOUT})"))
    both = set(train) & set(test)
    if both:
        raise ValueError(f"SMAL_r at {root}: shapes in both splits: {sorted(both)[:3]}")
    shapes = {**train, **test}
    vts, sym = _match_vts(shapes, _require_dir(root / "corres", f"SMAL_r (expected {_SMAL_LAYOUT})"), "SMAL_r",
                          _SMAL_LAYOUT)
    return ShapeCollection("SMAL_r", root, shapes, vts, sym, splits={"train": tuple(sorted(train)),
                                                                      "test": tuple(sorted(test))}, n_template=3889)


_TOSCA_LAYOUT = "ROOT/shapes/CLASSN.off (cat0.off, ...), ROOT/corres/CLASSN.vts (+ .sym.vts), ROOT/test_pairs.txt"


def tosca_r(root) -> ShapeCollection:
    """TOSCA isometric, remeshed: 76 shapes in 8 classes; pairs only within a class.

    There is no training split: ``"test"`` holds every shape, and ``"file"`` pairs come from
    ``test_pairs.txt`` (284 within-class pairs).
    """
    root = Path(root)
    shapes = _shapes_in(_require_dir(root / "shapes", f"TOSCA_r (expected {_TOSCA_LAYOUT})"))
    if not shapes:
        raise FileNotFoundError(f"TOSCA_r at {root}: no meshes in shapes/; expected {_TOSCA_LAYOUT}")
    vts, sym = _match_vts(shapes, _require_dir(root / "corres", f"TOSCA_r (expected {_TOSCA_LAYOUT})"), "TOSCA_r",
                          _TOSCA_LAYOUT)
    classes = {}
    for name in shapes:
        m = re.fullmatch(r"([a-z]+)\d+", name)
        if m is None:
            raise ValueError(f"TOSCA_r at {root}: shape name {name!r} is not CLASS + number")
        classes[name] = m.group(1)
    pair_files = {"test": root / "test_pairs.txt"} if (root / "test_pairs.txt").is_file() else {}
    return ShapeCollection("TOSCA_r", root, shapes, vts, sym, splits={"test": tuple(sorted(shapes))},
                           pair_files=pair_files, n_template=5000, classes=classes)


_SCAPE_LAYOUT = "ROOT/shapes/mesh000.off .. mesh071.off (vertex i of every mesh is the same body point)"


#: SCAPE's splits: train mesh000-mesh050, test mesh052-mesh071 (a mesh051, where present, is in neither)
_SCAPE_SPLITS = {"train": tuple(f"mesh{i:03d}" for i in range(51)), "test": tuple(f"mesh{i:03d}" for i in range(52, 72))}


def scape(root, *, n_template: int | None = None) -> ShapeCollection:
    """SCAPE, original meshes (not the remeshed SCAPE_r): identity ground truth.

    Train ``mesh000``-``mesh050``, test ``mesh052``-``mesh071`` (there is no ``mesh051``).

    Parameters
    ----------
    root : path
    n_template : int, optional
        Evaluate at this many template points: the farthest-point sample of ``mesh000``'s
        vertices (Euclidean, starting at vertex 0; the same vertices on every mesh, since
        vertex ``i`` is the same body point on all of them). Default: all 12,500 vertices,
        which makes a geodesic evaluation 12,500 single-source searches per map.
    """
    root = Path(root)
    shapes = _shapes_in(_require_dir(root / "shapes", f"SCAPE (expected {_SCAPE_LAYOUT})"))
    expected = set(_SCAPE_SPLITS["train"] + _SCAPE_SPLITS["test"])
    missing, extra = sorted(expected - set(shapes)), sorted(set(shapes) - expected - {"mesh051"})
    if missing or extra:
        raise FileNotFoundError(f"SCAPE at {root}: missing {missing[:3]}, unexpected {extra[:3]}; expected {_SCAPE_LAYOUT}")
    names = sorted(shapes)
    template = None
    if n_template is not None:
        from geofmap.mesh import farthest_point_sampling

        first = _load_cached_mesh(shapes[names[0]], *_file_stamp(shapes[names[0]]))
        n_template = check_positive_int(n_template, "n_template", maximum=first.n_vertices)
        template = tuple(int(i) for i in farthest_point_sampling(first.vertices, n_template))
    return ShapeCollection("SCAPE", root, shapes, splits=dict(_SCAPE_SPLITS), n_template=n_template,
                           identity_template=template)


def folder(shapes_dir, corres_dir=None, *, pair_file=None, train=None, test=None, n_template=None,
           name="folder") -> ShapeCollection:
    """A user's own data: a folder of meshes and a folder of ``.vts`` files named after them.

    Parameters
    ----------
    shapes_dir : path
        Meshes (``.off``, ``.obj``, ``.ply``); the file stem is the shape name.
    corres_dir : path, optional
        ``NAME.vts`` (and optionally ``NAME.sym.vts``) per shape. ``None``: identity ground
        truth (all meshes share their vertex order).
    pair_file : path, optional
        Pair list for ``protocol="file"`` on the ``"test"`` split.
    train, test : sequences of str, optional
        Shape names of the splits (default: every shape is in ``"test"``). Given both, they
        must not share a shape; neither may name one twice.
    n_template : int, optional
        Required line count of every ``.vts``.
    name : str, default='folder'
    """
    shapes_dir = Path(shapes_dir)
    shapes = _shapes_in(_require_dir(shapes_dir, "shapes_dir"))
    if not shapes:
        raise FileNotFoundError(f"`shapes_dir` holds no .off/.obj/.ply meshes: {shapes_dir}")
    vts, sym = {}, {}
    if corres_dir is not None:
        vts, sym = _match_vts(shapes, _require_dir(Path(corres_dir), "corres_dir"), name,
                              "SHAPES/NAME.off with CORRES/NAME.vts")
    for split, members in (("train", train), ("test", test)):
        if isinstance(members, (str, Path)):
            raise TypeError(f"`{split}` must be a sequence of shape names, got {type(members).__name__} {members!r}")
    splits = {"test": tuple(sorted(test)) if test is not None else tuple(sorted(shapes))}
    if train is not None:
        splits["train"] = tuple(sorted(train))
    for split, members in splits.items():
        unknown = [m for m in members if m not in shapes]
        if unknown:
            raise ValueError(f"`{split}` names shapes not in {shapes_dir}: {unknown[:3]}")
        repeated = sorted({m for m in members if members.count(m) > 1})
        if repeated:
            raise ValueError(f"`{split}` names shapes more than once: {repeated[:3]}")
    if train is not None and test is not None:
        both = sorted(set(splits["train"]) & set(splits["test"]))
        if both:
            raise ValueError(f"`train` and `test` share shapes: {both[:3]}")
    pair_files = {"test": Path(pair_file)} if pair_file is not None else {}
    return ShapeCollection(name, shapes_dir, shapes, vts, sym, splits=splits, pair_files=pair_files,
                           n_template=n_template)


DATASETS = {"FAUST_r": faust_r, "SMAL_r": smal_r, "TOSCA_r": tosca_r, "SCAPE": scape}


def load_dataset(name: str, root) -> ShapeCollection:
    """A dataset by name: ``"FAUST_r"``, ``"SMAL_r"``, ``"TOSCA_r"`` or ``"SCAPE"``."""
    if name not in DATASETS:
        raise ValueError(f"`name` must be one of {sorted(DATASETS)}, got {name!r}")
    return DATASETS[name](root)
