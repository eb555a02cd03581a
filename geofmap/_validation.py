"""Argument checks shared by every public function (layer 0).

Every check raises :class:`ValueError` or :class:`TypeError` whose message names the
argument, says what was expected and what was given. Nothing here uses ``assert``.
"""

from __future__ import annotations

import numbers

import numpy as np

__all__ = [
    "check_vertices",
    "check_faces",
    "check_positive_int",
    "check_choice",
    "check_array",
    "check_p2p",
    "check_fmap",
    "check_features_pair",
    "check_temperature",
]


def _shape_str(shape) -> str:
    return "(" + ", ".join(str(s) for s in shape) + (",)" if len(shape) == 1 else ")")


def check_array(values, name: str, *, ndim=None, dtype_kind="f", finite=True) -> np.ndarray:
    """Return ``values`` as a float64 (or integer) array after checking its rank.

    ``dtype_kind`` is ``"f"`` (coerced to float64) or ``"i"`` (must be integer-valued).
    """
    if isinstance(values, (str, bytes)) or values is None:
        raise TypeError(f"`{name}` must be an array, got {type(values).__name__}")
    arr = np.asarray(values)
    if arr.dtype == object:
        raise TypeError(f"`{name}` must be a numeric array, got dtype object")
    if ndim is not None:
        ndims = (ndim,) if isinstance(ndim, int) else tuple(ndim)
        if arr.ndim not in ndims:
            want = " or ".join(f"{d}-D" for d in ndims)
            raise ValueError(f"`{name}` must be {want}, got shape {_shape_str(arr.shape)}")
    if dtype_kind == "f":
        if not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
            raise TypeError(f"`{name}` must be numeric, got dtype {arr.dtype}")
        if np.iscomplexobj(arr):
            raise TypeError(f"`{name}` must be real, got dtype {arr.dtype}")
        arr = arr.astype(np.float64, copy=False)
        if finite and not np.all(np.isfinite(arr)):
            bad = int(np.count_nonzero(~np.isfinite(arr)))
            raise ValueError(f"`{name}` contains {bad} NaN or inf value(s)")
    elif dtype_kind == "i":
        if not np.issubdtype(arr.dtype, np.integer):
            if np.issubdtype(arr.dtype, np.floating) and arr.size and np.all(np.isfinite(arr)) and np.all(arr == np.round(arr)):
                arr = arr.astype(np.intp)
            elif arr.size == 0:
                arr = arr.astype(np.intp)
            else:
                raise TypeError(f"`{name}` must be an integer array, got dtype {arr.dtype}")
        arr = arr.astype(np.intp, copy=False)
    return arr


def check_vertices(vertices, *, name: str = "vertices") -> np.ndarray:
    """Check an ``(n, 3) float`` array of finite coordinates with ``n >= 1``."""
    v = check_array(vertices, name, ndim=2)
    if v.shape[1] != 3:
        raise ValueError(f"`{name}` must have shape (n, 3), got {_shape_str(v.shape)}")
    if v.shape[0] == 0:
        raise ValueError(f"`{name}` is empty: a mesh needs at least one vertex, got shape {_shape_str(v.shape)}")
    return v


def check_faces(faces, n_vertices: int, *, name: str = "faces", allow_empty: bool = True) -> np.ndarray:
    """Check an ``(m, 3) int`` array of triangle indices into ``[0, n_vertices)``."""
    if faces is None:
        faces = np.zeros((0, 3), dtype=np.intp)
    f = check_array(faces, name, ndim=2, dtype_kind="i")
    if f.shape[1] != 3 and not (f.size == 0 and f.shape[0] == 0):
        raise ValueError(f"`{name}` must have shape (m, 3), got {_shape_str(f.shape)}")
    f = f.reshape(-1, 3)
    if f.shape[0] == 0:
        if not allow_empty:
            raise ValueError(f"`{name}` is empty: this function needs a triangle mesh, got shape (0, 3)")
        return f
    lo, hi = int(f.min()), int(f.max())
    if lo < 0 or hi >= n_vertices:
        raise ValueError(f"`{name}` must index [0, {n_vertices}), got indices in [{lo}, {hi}]")
    return f


def check_positive_int(value, name: str, *, minimum: int = 1, maximum: int | None = None) -> int:
    """Check an integer in ``[minimum, maximum]``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"`{name}` must be an integer, got {type(value).__name__} {value!r}")
    value = int(value)
    if value < minimum:
        raise ValueError(f"`{name}` must be >= {minimum}, got {value}")
    if maximum is not None and value > maximum:
        raise ValueError(f"`{name}` must be <= {maximum}, got {value}")
    return value


def check_choice(value, name: str, choices) -> str:
    """Check that ``value`` is one of ``choices``."""
    if value not in choices:
        opts = ", ".join(repr(c) for c in choices)
        raise ValueError(f"`{name}` must be one of {opts}, got {value!r}")
    return value


def check_temperature(value, name: str = "temperature") -> float:
    """Check a finite, strictly positive float."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"`{name}` must be a positive float, got {type(value).__name__}")
    value = float(value)
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"`{name}` must be a finite float > 0, got {value}")
    return value


def check_p2p(p2p, n_source: int, *, name: str, n_target: int | None = None) -> np.ndarray:
    """Check a 1-D integer map whose entries index ``[0, n_source)``.

    ``n_target``, when given, is the required length.
    """
    p = check_array(p2p, name, ndim=1, dtype_kind="i")
    if n_target is not None and p.shape[0] != n_target:
        raise ValueError(f"`{name}` must have shape ({n_target},), got {_shape_str(p.shape)}")
    if p.size:
        lo, hi = int(p.min()), int(p.max())
        if lo < 0 or hi >= n_source:
            raise ValueError(f"`{name}` must index [0, {n_source}), got indices in [{lo}, {hi}]")
    return p


def check_fmap(fmap, k2: int | None, k1: int | None, *, name: str = "fmap_12") -> np.ndarray:
    """Check a ``(k2, k1)`` float functional map; ``None`` leaves a dimension free."""
    c = check_array(fmap, name, ndim=2)
    if 0 in c.shape:
        raise ValueError(f"`{name}` must have at least one row and one column, got shape {_shape_str(c.shape)}")
    want = (k2, k1)
    for axis, (got, exp) in enumerate(zip(c.shape, want)):
        if exp is not None and got > exp:
            wstr = "(" + ", ".join("?" if w is None else f"<= {w}" for w in want) + ")"
            raise ValueError(
                f"`{name}` has shape {_shape_str(c.shape)} but the bases hold {wstr} functions "
                f"(axis {axis}: {got} > {exp}); `{name}` must have shape (k2, k1)"
            )
    return c


def check_features_pair(features1, features2, n1: int | None = None, n2: int | None = None):
    """Check two ``(n, p)`` feature arrays with the same number of columns."""
    f1 = check_array(features1, "features1", ndim=(1, 2))
    f2 = check_array(features2, "features2", ndim=(1, 2))
    for f, name in ((f1, "features1"), (f2, "features2")):
        if f.shape[0] == 0:  # before the reshape, which cannot infer -1 from an empty array
            raise ValueError(f"`{name}` must have at least one row, got {_shape_str(f.shape)}")
    f1 = f1.reshape(f1.shape[0], -1)
    f2 = f2.reshape(f2.shape[0], -1)
    if f1.shape[1] != f2.shape[1]:
        raise ValueError(
            f"`features1` and `features2` must have the same number of columns, got "
            f"{_shape_str(f1.shape)} and {_shape_str(f2.shape)}"
        )
    if f1.shape[1] == 0:
        raise ValueError(f"`features1` and `features2` must have at least one column, got shapes "
                         f"{_shape_str(f1.shape)} and {_shape_str(f2.shape)}")
    if n1 is not None and f1.shape[0] != n1:
        raise ValueError(f"`features1` must have {n1} rows (one per vertex of shape 1), got {_shape_str(f1.shape)}")
    if n2 is not None and f2.shape[0] != n2:
        raise ValueError(f"`features2` must have {n2} rows (one per vertex of shape 2), got {_shape_str(f2.shape)}")
    return f1, f2
