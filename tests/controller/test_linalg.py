"""The tick's LAPACK wrappers return numpy.linalg's results bit for bit (the closed loop
amplifies a 1e-15 difference to 1e-6 N in the sole forces), and fail as numpy does."""

from __future__ import annotations

import numpy as np
import pytest

from controller import linalg

SHAPES = [(14, 12), (12, 18), (6, 12), (3, 6), (12, 12)]  # the tick's shapes


@pytest.mark.parametrize("shape", SHAPES)
def test_svd_pinv_and_singular_values_are_numpys(shape: tuple[int, int]) -> None:
    m = np.random.default_rng(sum(shape)).normal(size=shape)
    for full in (False, True):
        for ours, theirs in zip(
            linalg.svd(m, full_matrices=full), np.linalg.svd(m, full_matrices=full), strict=True
        ):
            assert np.array_equal(ours, theirs)
            assert ours.flags.c_contiguous
    assert np.array_equal(linalg.singular_values(m), np.linalg.svd(m, compute_uv=False))
    assert np.array_equal(linalg.pinv(m), np.linalg.pinv(m))


def test_solve_and_inv_are_numpys() -> None:
    rng = np.random.default_rng(3)
    a = rng.normal(size=(18, 18))
    for rhs in (rng.normal(size=18), rng.normal(size=(18, 7))):
        assert np.array_equal(linalg.solve(a, rhs), np.linalg.solve(a, rhs))
    assert np.array_equal(linalg.inv(a), np.linalg.inv(a))


def test_a_singular_matrix_or_nan_raises_linalgerror() -> None:
    with pytest.raises(np.linalg.LinAlgError):
        linalg.solve(np.ones((3, 3)), np.ones(3))
    with pytest.raises(np.linalg.LinAlgError):
        linalg.svd(np.full((3, 3), np.nan))
