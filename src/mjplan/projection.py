r"""The weighted pseudo-inverse and the projection of a pose onto a task value (Algorithm 3.3).

The Q-weighted pseudo-inverse gives the joint step of least :math:`\|dq\|_Q =
\sqrt{dq^T Q\, dq}` that produces a task step. With :math:`Q = L L^T` (Cholesky),

.. math:: J_Q^+ = L^{-T} (J L^{-T})^+,

which for a diagonal Q is :math:`Q^{-1/2} (J Q^{-1/2})^+`. Algorithm 3.3 prints
:math:`Q^{-1}(J Q^{-1})^+`: the same construction with its Q standing for the square root
of the cost weight. Both equal :math:`Q^{-1} J^T (J Q^{-1} J^T)^{-1}` when the weight is
read consistently; mjplan keeps the cost's Q everywhere.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mjplan.exceptions import ConvergenceError, ShapeError
from mjplan.robot import Robot
from mjplan.tasks import TaskSpace

FloatArray = NDArray[np.float64]


def weight_factor(Q: ArrayLike | None, n: int) -> FloatArray:
    """Return the lower Cholesky factor L of a joint weight (Q = L L^T).

    Args:
        Q: The weight: None (identity), its diagonal (n,), or a symmetric positive
            definite (n, n) matrix.
        n: Number of joints.

    Raises:
        ShapeError: Q has the wrong shape or is not positive definite.
    """
    if Q is None:
        return np.eye(n)
    W = np.asarray(Q, dtype=float)
    if W.shape == (n,):
        if not np.all(np.isfinite(W)) or np.any(W <= 0):
            raise ShapeError(f"weight diagonal {W.tolist()} must be {n} finite numbers > 0")
        return np.diag(np.sqrt(W))
    if W.shape != (n, n) or not np.allclose(W, W.T):
        raise ShapeError(f"weight must be ({n},) or a symmetric ({n}, {n}) matrix; got {W.shape}")
    try:
        return np.linalg.cholesky(W)
    except np.linalg.LinAlgError as e:
        raise ShapeError(f"weight matrix {W.tolist()} is not positive definite") from e


def weighted_pinv(J: FloatArray, L: FloatArray, rcond: float = 1e-12) -> FloatArray:
    """Return :math:`J_Q^+ = L^{-T} (J L^{-T})^+` for the weight factor ``L``.

    Args:
        J: An m x n Jacobian.
        L: Lower Cholesky factor of the weight (see :func:`weight_factor`).
        rcond: Relative cut-off for small singular values.
    """
    Linv_t = np.linalg.inv(L).T
    return Linv_t @ np.linalg.pinv(J @ Linv_t, rcond=rcond)


@dataclass(frozen=True)
class Projection:
    """Result of :func:`project_to_task`.

    Attributes:
        q: The configuration on the task value [rad or m].
        residual: Norm of the remaining task error.
        iterations: Newton iterations taken.
    """

    q: FloatArray
    residual: float
    iterations: int


def project_to_task(
    robot: Robot,
    task: TaskSpace,
    q_seed: ArrayLike,
    x_target: ArrayLike,
    *,
    Q: ArrayLike | None = None,
    tol: float = 1e-12,
    max_iter: int = 100,
) -> Projection:
    """Move a configuration onto a task value by weighted Newton steps (Algorithm 3.3).

    Each step is ``dq = J_Q^+ e`` with ``e`` the task error from the current value to the
    target; a step that does not lower ``||e||`` is halved (up to 30 times), which keeps the
    iteration from overshooting far from the solution.

    Args:
        robot: The robot.
        task: The task space.
        q_seed: Starting configuration.
        x_target: Task value to reach (see :attr:`TaskSpace.value_names`).
        Q: Joint weight (see :func:`weight_factor`); default identity.
        tol: Stop when the task error norm is at most this.
        max_iter: Iteration cap.

    Returns:
        The projected configuration, its residual and the iteration count.

    Raises:
        ConvergenceError: The error did not fall to ``tol`` within ``max_iter`` steps; the
            message names the target and the residual.
    """
    q = robot.check_q(q_seed, "q_seed").copy()
    x_t = task.check_value(x_target, "x_target")
    L = weight_factor(Q, robot.nq)

    def err(qq: FloatArray) -> FloatArray:
        return task.error(task.value(robot.placement(qq)), x_t)

    e = err(q)
    norm = float(np.linalg.norm(e))
    for it in range(max_iter + 1):
        if norm <= tol:
            return Projection(q=q, residual=norm, iterations=it)
        if it == max_iter:
            break
        M = robot.placement(q)
        J = task.jacobian(robot.frame_jacobian(q), M.rotation)
        dq = weighted_pinv(J, L) @ e
        step = 1.0
        for _ in range(30):
            q_new = q + step * dq
            e_new = err(q_new)
            n_new = float(np.linalg.norm(e_new))
            if n_new < norm:
                break
            step *= 0.5
        else:
            break  # no descent along the Newton direction: singular or unreachable
        q, e, norm = q_new, e_new, n_new
    raise ConvergenceError(
        f"projection onto task value {np.round(x_t, 6).tolist()} did not converge: residual "
        f"{norm:.3e} > tol {tol:.1e} after {max_iter} iterations (target out of reach, or "
        "the robot is at a singularity)",
        residual=norm,
    )
