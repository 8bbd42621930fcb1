"""The one validation module (issue 28 item 4): the checks the core's modules share, with
the refusal texts their callers showed before (the private checkers they replace)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from marine_gnc.core import validation as v


def test_finite_number():
    assert v.finite_number('T', 3) == 3.0 and isinstance(v.finite_number('T', 3), float)
    for bad, why in ((True, 'T must be a number'), ('x', 'T must be a number'),
                     (None, 'T must be a number'), (math.inf, 'T must be finite'),
                     (math.nan, 'T must be finite')):
        with pytest.raises(ValueError, match=why):
            v.finite_number('T', bad)


def test_positive_finite():
    assert v.positive_finite('lookahead', 2) == 2.0
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ValueError, match='lookahead must be > 0 and finite'):
            v.positive_finite('lookahead', bad)
    with pytest.raises(ValueError, match='lookahead must be > 0 and finite, got 0.0'):
        v.positive_finite('lookahead', 0)


def test_positive_numbers():
    v.positive_numbers(Hs=2.0, Tp=8)
    with pytest.raises(ValueError, match='Tp must be positive and finite, got 0'):
        v.positive_numbers(Hs=2.0, Tp=0)
    with pytest.raises(ValueError, match="Hs must be positive and finite, got '2'"):
        v.positive_numbers(Hs='2')


def test_finite_matrix_promotes_and_checks():
    assert v.finite_matrix('R', 5.0).shape == (1, 1)
    assert v.finite_matrix('x0', [1.0, 2.0], (1, 2)).shape == (1, 2)
    with pytest.raises(ValueError, match=r"B must have shape \(2, 'n'\), got \(3, 1\)"):
        v.finite_matrix('B', np.ones((3, 1)), (2, None))
    with pytest.raises(ValueError, match='A contains NaN or Inf'):
        v.finite_matrix('A', [[0.0, np.nan]])
    with pytest.raises(ValueError, match='A must be a matrix, got 3 dimensions'):
        v.finite_matrix('A', np.ones((2, 2, 2)))


def test_shaped_array_keeps_the_number_of_dimensions():
    assert v.shaped_array('b', [1.0, 2.0], (2, 1)).shape == (2, 1)
    assert v.shaped_array('b', [1.0, 2.0], (2,)).shape == (2,)
    with pytest.raises(ValueError, match=r"B must have shape \(5, 'n'\), got \(5,\)"):
        v.shaped_array('B', np.ones(5), (5, None))
    with pytest.raises(ValueError, match='A contains NaN or Inf'):
        v.shaped_array('A', [np.inf], (1,))


def test_symmetric_part_and_positive_semidefinite():
    X = np.array([[2.0, 1.0], [1.0 + 1e-14, 3.0]])
    S = v.symmetric_part('Q', X)
    assert np.array_equal(S, S.T)
    with pytest.raises(ValueError, match='Q must be symmetric'):
        v.symmetric_part('Q', np.array([[1.0, 2.0], [0.0, 1.0]]))
    assert v.positive_semidefinite('Q', np.diag([1.0, 0.0])) is not None
    with pytest.raises(ValueError, match='Q must be positive semi-definite'):
        v.positive_semidefinite('Q', np.diag([1.0, -1.0]))
