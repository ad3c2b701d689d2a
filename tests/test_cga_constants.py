"""Module constants are read-only: an in-place edit must raise, not change the algebra."""

from __future__ import annotations

import numpy as np
import pytest

from cgavs import cga
from cgavs.cga import _tables, entities, multivector

CONSTANTS = ["e1", "e2", "e3", "e4", "e5", "einf", "e0", "I", "Ie"]


@pytest.mark.parametrize("name", CONSTANTS)
def test_constant_values_are_read_only(name):
    c = getattr(cga, name)
    before = c.values.copy()
    with pytest.raises(ValueError, match="read-only"):
        c.values[0] = 7.0
    with pytest.raises(ValueError, match="read-only"):
        c.values *= 2.0
    with pytest.raises(ValueError, match="read-only"):
        c[...].values[1] = 3.0  # a view of the constant is read-only too
    assert np.array_equal(c.values, before)


def test_internal_copies_and_basis_blades_are_read_only():
    for c in (entities.einf, entities.e0, multivector.I, cga.basis_blade("e24")):
        with pytest.raises(ValueError, match="read-only"):
            c.values[3] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        cga.IDENTITY_MOTOR[1] = 0.5
    for table in (_tables.PRODUCT_SIGN, _tables.PRODUCT_INDEX, _tables.REVERSE_SIGN,
                  _tables.SIGNS["gp"], _tables.GRADES):
        with pytest.raises(ValueError, match="read-only"):
            table.flat[0] = table.flat[0]


def test_constants_keep_their_values_and_results_are_writable():
    # independent truth: einf . e0 = -1, e0^2 = einf^2 = 0, I^2 = -1
    assert np.isclose((cga.einf | cga.e0).scalar(), -1.0)
    assert np.allclose((cga.e0 * cga.e0).values, 0) and np.allclose((cga.einf * cga.einf).values, 0)
    assert np.isclose((cga.I * cga.I).scalar(), -1.0)
    assert cga.einf is entities.einf and cga.e0 is entities.e0
    # results computed from constants are fresh, writable arrays
    for r in (cga.e1 + cga.e2, cga.e1 * cga.e2, ~cga.I, -cga.e0, cga.e1 * 2.0, cga.up(np.ones(3))):
        r.values[0] = 1.0
