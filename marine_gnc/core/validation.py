"""Input checks shared by the core's estimators and laws (pure Python/numpy).

Every core function that takes numbers from outside (a message, a parameter, a YAML file)
checks them here and raises ValueError naming the input and the reason, so the ROS shell can
refuse the message with that reason and keep its last good state.
"""

from __future__ import annotations

import math

import numpy as np


#: the dtype of the arrays :func:`finite_array` passes on its quick path
_F64 = np.dtype(np.float64)


def finite_array(name: str, value, shape: tuple) -> np.ndarray:
    """``value`` as a float array of ``shape`` with finite entries, else ValueError.

    A float64 3-vector whose sum is finite (so are its entries) is returned as it is, as
    ``np.asarray`` would return it, without the array checks: 0.2 us against 1.3 us a call
    (timeit), for the 3-vectors the loops pass every step; a sum that overflows, and
    anything else, takes the full check.
    """
    if type(value) is np.ndarray and value.dtype is _F64 and value.shape == shape == (3,):
        a, b, c = value.tolist()
        if math.isfinite(a + b + c):
            return value
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f'{name}: expected numbers, got {value!r}') from None
    if a.shape != shape:
        raise ValueError(f'{name}: expected shape {shape}, got {a.shape}')
    if not np.isfinite(a).all():
        raise ValueError(f'{name}: must be finite, got {a.tolist()}')
    return a


def as_number(name: str, value, verb: str) -> float:
    """``float(value)``, else ValueError ``<name><verb> a number, got <value!r>`` for a bool
    or a value ``float()`` refuses. ``verb``: ``': expected'`` or ``' must be'``, the
    wording of the validator that calls it."""
    if isinstance(value, bool):
        raise ValueError(f'{name}{verb} a number, got {value!r}')
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f'{name}{verb} a number, got {value!r}') from None


def finite_scalar(name: str, value) -> float:
    """``value`` as a finite float (a bool is refused), else ValueError."""
    if type(value) is float and math.isfinite(value):
        return value            # what the loops pass, every step: no conversion to make
    v = as_number(name, value, ': expected')
    if not math.isfinite(v):
        raise ValueError(f'{name}: must be finite, got {v}')
    return v


def positive_scalar(name: str, value) -> float:
    """``value`` as a finite float > 0, else ValueError."""
    v = finite_scalar(name, value)
    if not v > 0.0:
        raise ValueError(f'{name}: must be positive, got {v}')
    return v


def vec3(name: str, value) -> np.ndarray:
    """A finite float 3-vector from a scalar (repeated) or a sequence of 3, else ValueError."""
    a = np.array(value, dtype=float)
    if a.ndim == 0:
        a = np.full(3, float(a))
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f'{name} must be a finite scalar or 3-vector, got {value!r}')
    return a


def finite_number(name: str, value) -> float:
    """``value`` as a finite float (a bool is refused), else ValueError ``<name> must be a
    number`` / ``<name> must be finite``."""
    f = as_number(name, value, ' must be')
    if not np.isfinite(f):
        raise ValueError(f'{name} must be finite, got {value!r}')
    return f


def positive_finite(name: str, value) -> float:
    """``float(value)`` if finite and > 0, else ValueError ``<name> must be > 0 and finite``
    (``float()``'s own error for a value that is no number)."""
    x = float(value)
    if not (math.isfinite(x) and x > 0.0):
        raise ValueError(f'{name} must be > 0 and finite, got {x}')
    return x


def positive_numbers(**values: float) -> None:
    """Each keyword a finite int or float > 0, else ValueError ``<key> must be positive and
    finite`` for the first one that is not."""
    for k, v in values.items():
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f'{k} must be positive and finite, got {v!r}')


def finite_matrix(name: str, value,
                  shape: tuple[int | None, int | None] | None = None) -> np.ndarray:
    """``value`` as a finite 2-D float array (a scalar or 1-D vector becomes a 1 x n matrix)
    of ``shape`` (None entries: any size), else ValueError naming ``name``."""
    X = np.atleast_2d(np.asarray(value, dtype=float))
    if X.ndim != 2:
        raise ValueError(f'{name} must be a matrix, got {X.ndim} dimensions')
    if not np.all(np.isfinite(X)):
        raise ValueError(f'{name} contains NaN or Inf')
    if shape is not None:
        for k, want in enumerate(shape):
            if want is not None and X.shape[k] != want:
                raise ValueError(f'{name} must have shape {tuple(s or "n" for s in shape)}, '
                                 f'got {X.shape}')
    return X


def shaped_array(name: str, value, shape: tuple[int | None, ...]) -> np.ndarray:
    """``value`` as a finite float array with ``len(shape)`` dimensions of ``shape`` (None
    entries: any size; a 1-D vector is taken as the column of an (n, 1) shape), else
    ValueError naming ``name``."""
    X = np.asarray(value, dtype=float)
    if X.ndim == 1 and len(shape) == 2 and shape[1] == 1:
        X = X.reshape(-1, 1)
    if X.ndim != len(shape) or any(w is not None and s != w for s, w in zip(X.shape, shape)):
        raise ValueError(f'{name} must have shape {tuple(w or "n" for w in shape)}, '
                         f'got {X.shape}')
    if not np.all(np.isfinite(X)):
        raise ValueError(f'{name} contains NaN or Inf')
    return X


def symmetric_part(name: str, X: np.ndarray) -> np.ndarray:
    """The exactly symmetric part 0.5 (X + X^T) of a matrix symmetric to rounding (1e-10 of
    its largest entry), else ValueError ``<name> must be symmetric``."""
    scale = max(np.abs(X).max(), 1e-300)
    if np.abs(X - X.T).max() > 1e-10 * scale:
        raise ValueError(f'{name} must be symmetric')
    return 0.5 * (X + X.T)


def positive_semidefinite(name: str, X: np.ndarray) -> np.ndarray:
    """A symmetric ``X`` unchanged if positive semi-definite (to rounding), else ValueError
    ``<name> must be positive semi-definite``."""
    if np.linalg.eigvalsh(X).min() < -1e-12 * max(1.0, np.abs(X).max()):
        raise ValueError(f'{name} must be positive semi-definite')
    return X


def number(name: str, x, lo: float | None = None, lo_open: bool = False,
           allow_inf: bool = False) -> float:
    """A finite float (or inf when allowed), checked against a lower bound.

    The check of the autopilot laws, reference and depth models (their refusal texts,
    ``<name> must be ...``, are part of the node's behaviour; the other checks here word
    them differently).

    Raises
    ------
    ValueError
        Not a number, NaN, inf (unless ``allow_inf``) or below ``lo`` (at ``lo`` when
        ``lo_open``), naming ``name``.
    """
    try:
        x = float(x)
    except (TypeError, ValueError) as exc:
        raise ValueError(f'{name} must be a number, got {x!r}') from exc
    if math.isnan(x) or (not allow_inf and not math.isfinite(x)):
        raise ValueError(f'{name} must be finite, got {x}')
    if lo is not None and (x <= lo if lo_open else x < lo):
        raise ValueError(f'{name} must be {">" if lo_open else ">="} {lo}, got {x}')
    return x
