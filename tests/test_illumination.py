"""Pieces of the illumination model on their own."""

from __future__ import annotations

import numba as nb
import numpy as np
import pytest

from scanline.illumination import power


@nb.njit
def _power(base, exponent):
    return power(base, exponent)


@pytest.mark.parametrize("exponent", [0.0, 1.0, 2.0, 3.0, 7.0, 25.0, 40.0, 64.0, 1000.0, 0.5, 2.5, 1500.0])
def test_power_matches_pow(exponent):
    bases = np.random.default_rng(7).random(500)
    ours = np.array([_power(b, exponent) for b in bases])
    np.testing.assert_allclose(ours, bases**exponent, rtol=1e-12, atol=1e-300)


def test_power_edge_values():
    assert _power(0.0, 0.0) == 1.0  # as pow: a zero highlight exponent makes the term constant
    assert _power(0.0, 3.0) == 0.0
    assert _power(1.0, 1000.0) == 1.0
