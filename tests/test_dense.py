"""The compiled kernels' small dense solves and products against numpy's."""

from __future__ import annotations

import numpy as np

from mjplan.dense import chol_solve, lu_solve, mul_bt, sym_bt


def test_the_small_solves_and_products_are_numpys():
    rng = np.random.default_rng(7)
    for m in (1, 2, 3, 5, 6):
        A = rng.standard_normal((m, m))
        b = rng.standard_normal(m)
        x = np.zeros(m)
        assert lu_solve(A.copy(), b, x)
        np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-10, atol=1e-12)
        J = rng.standard_normal((m, m + 3))
        W = rng.uniform(0.5, 2.0, m + 3)
        G = np.zeros((m, m))
        sym_bt(J * W, J, G)
        np.testing.assert_allclose(G, (J * W) @ J.T, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(mul_bt(J, J * W), J @ (J * W).T, rtol=1e-13, atol=1e-13)
        B = rng.standard_normal((m, 2))
        ok, X = chol_solve(G, B)
        assert ok
        np.testing.assert_allclose(X, np.linalg.solve(G, B), rtol=1e-9, atol=1e-11)


def test_a_singular_system_is_reported_not_solved():
    A = np.array([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 0.0, 0.0]])  # rank 1
    assert not lu_solve(A.copy(), np.ones(3), np.zeros(3))
    J = np.array([[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])  # J J^T singular
    G = np.zeros((2, 2))
    sym_bt(J, J, G)
    assert not chol_solve(G, np.ones((2, 1)))[0]
