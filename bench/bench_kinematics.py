"""Cost of one exact-kinematics evaluation (value, J, J', J'', J''' and x', x'', x''').

Run: python bench/bench_kinematics.py
Prints medians over repeated runs, for one state and per state in a batch of 50 (the
optimizer's way: all collocation nodes of a window in one call), beside Pinocchio's own
forward kinematics + frame Jacobian at one state for scale; and the closure's Newton
iteration per state in a batch of 650 (a window's samples) whose states are on the task
already, so each is one evaluation of the task error and Jacobian (the compiled
``chain_state`` and ``task_error_jacobian``, what the nominal's filter runs per sample).
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from mjplan import Robot, TaskSpace, task_kinematics
from mjplan.kinematics import task_value_jacobian
from mjplan.optimize.manifold import _newton

ROOT = Path(__file__).resolve().parents[1]


def median_time(fn, repeat: int = 30, number: int = 20) -> float:
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        samples.append((time.perf_counter() - t0) / number)
    return statistics.median(samples)


def main() -> None:
    cases = [
        ("rrrrr", Robot.from_urdf(ROOT / "urdf" / "rrrrr.urdf", "tool"), "planar"),
        ("panda", Robot.from_example("panda"), "pose"),
    ]
    print(
        f"{'robot':8s} {'task':8s} {'1 state':>12s} {'+partials':>12s} {'per state, B=50':>16s} "
        f"{'pinocchio FK+J':>15s} {'ratio':>7s} {'Newton, B=650':>14s}"
    )
    for name, robot, task_name in cases:
        measure(name, robot, TaskSpace(task_name))


def measure(name: str, robot: Robot, task: TaskSpace) -> None:
    rng = np.random.default_rng(0)
    one = [rng.uniform(-1, 1, robot.nq) for _ in range(4)]
    batch = [rng.uniform(-1, 1, (50, robot.nq)) for _ in range(4)]
    t_one = median_time(lambda: task_kinematics(robot, task, *one, partials=False))
    t_part = median_time(lambda: task_kinematics(robot, task, *one, partials=True))
    t_batch = median_time(lambda: task_kinematics(robot, task, *batch), repeat=15, number=5) / 50
    q = one[0]

    def pin_fk_j():
        pin.computeFrameJacobian(
            robot.model, robot.data, q, robot.tool_frame_id, pin.LOCAL_WORLD_ALIGNED
        )
        pin.updateFramePlacement(robot.model, robot.data, robot.tool_frame_id)

    t_pin = median_time(pin_fk_j, number=200)
    states = rng.uniform(-1, 1, (650, robot.nq))
    x, _ = task_value_jacobian(robot, task, states)
    mi = tuple(range(task.m))

    def newton() -> None:
        _newton(robot, task, states, x, mi=mi, tol=1e-12, max_iter=5, what="bench")

    newton()  # the kernel loaded from numba's cache before it is timed
    t_newton = median_time(newton, repeat=15, number=5) / 650
    print(
        f"{name:8s} {task.name:8s} {t_one * 1e6:10.1f}us {t_part * 1e6:10.1f}us "
        f"{t_batch * 1e6:14.1f}us {t_pin * 1e6:13.2f}us {t_one / t_pin:7.0f}x "
        f"{t_newton * 1e6:12.2f}us"
    )


if __name__ == "__main__":
    main()
