"""The nominal planner, the joint-limit penalty, the jerk measure and the windows."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import derivative

from mjplan.metrics import find_windows, instantaneous_cost, jerk_cost, jerk_samples
from mjplan.nominal import JointLimitPenalty, NominalSettings, plan_nominal
from mjplan.tasks import TaskSpace
from mjplan.trajectory import TaskTrajectory

Q = (100.0, 100.0, 1.0, 1.0, 1.0)
SEED = [np.pi / 3, -2 * np.pi / 3, np.pi / 3, 0.0, 0.0]


def test_penalty_shape():
    H = JointLimitPenalty((3, 4), (-0.1, -0.2), (0.1, 0.2))
    q = np.zeros(5)
    for x in (0.0, 0.049, -0.05):  # central 50 % of joint 4's stroke
        q[3] = x
        assert H.value(q) == 0.0
    q[3] = 0.1
    assert H.value(q) == pytest.approx(0.5)
    q[3], q[4] = -0.1, -0.2
    assert H.value(q) == pytest.approx(1.0)
    rng = np.random.default_rng(0)
    for _ in range(10):
        q = rng.uniform(-0.3, 0.3, 5)
        g = H.gradient(q)
        fd = np.array(
            [derivative(lambda e, i=i, q=q: H.value(q + e * np.eye(5)[i]), 1e-6) for i in range(5)]
        )
        np.testing.assert_allclose(g, fd, atol=1e-6)


def test_five_point_jerk_is_exact_on_cubics():
    T = 0.01
    t = np.arange(50) * T
    q = np.stack([2.0 * t**3 - t**2 + 3, -0.5 * t**3 + t], axis=1)
    np.testing.assert_allclose(
        jerk_samples(q, T), np.broadcast_to([12.0, -3.0], (46, 2)), rtol=1e-6
    )


def test_cost_and_peak_against_a_direct_sum():
    T = 0.001
    rng = np.random.default_rng(1)
    q = np.cumsum(np.cumsum(rng.normal(size=(300, 3)), axis=0), axis=0) * 1e-6
    W = np.array([4.0, 1.0, 9.0])
    inst = instantaneous_cost(q, T, W)
    direct = []
    for k in range(2, 298):
        j = (q[k + 2] - 2 * q[k + 1] + 2 * q[k - 1] - q[k - 2]) / (2 * T**3)
        direct.append(np.sqrt(np.sum(W * j * j)))
    c = jerk_cost(inst, T)
    assert c.cost == pytest.approx(T * sum(direct), rel=1e-12)
    assert c.peak == pytest.approx(max(direct), rel=1e-12)


def test_windows_widen_merge_and_clip():
    T = 0.001
    t = np.arange(1000) * T
    q = np.outer(t, np.ones(2))
    inst = np.zeros(1000)
    inst[100:110] = 600  # two runs 0.05 s apart merge with a 0.1 s lead
    inst[160:170] = 700
    inst[900:995] = 800  # clipped at the end
    wins = find_windows(t, q, inst, 500.0, 0.1)
    # clipped to 3 .. N-4, where the boundary states have a jerk (seven-point difference)
    assert [(w.i0, w.i_f) for w in wins] == [(3, 269), (800, 996)]
    assert all(w.start.qddd is not None and w.end.qddd is not None for w in wins)
    assert wins[0].nominal.peak == 700
    assert wins[0].nominal.cost == pytest.approx(T * (10 * 600 + 10 * 700))
    np.testing.assert_allclose(wins[0].start.qd, 1.0)
    np.testing.assert_allclose(wins[0].start.qdd, 0.0, atol=1e-9)


@pytest.mark.parametrize("gain", [0.0, 0.25])
def test_nominal_tracks_the_task_and_holds_the_stroke(rrrtt, gain):
    task = TaskSpace("planar")
    via = [(1, 0, 0), (1, 1.5, 0), (0.1, 1.5, 0), (0.1, -0.8, 0), (1, -0.8, 0), (1, 0, 0)]
    traj = TaskTrajectory.lspb(task, via, [1] * 5, 0.075)
    pen = JointLimitPenalty((3, 4), (-0.1, -0.1), (0.1, 0.1))
    nom = plan_nominal(rrrtt, task, traj, SEED, NominalSettings(0.001, Q, gain, pen))
    assert nom.tracking_error < 1e-5
    # independent check: forward kinematics of the samples against the task trajectory
    for k in range(0, nom.t.size, 97):
        x = task.value(rrrtt.placement(nom.q[k]))
        assert np.linalg.norm(task.error(x, traj.at(nom.t[k])[0])) < 1e-5
    micro = np.abs(nom.q[:, 3:]).max()
    if gain == 0.0:
        assert micro > 1.0  # unconstrained: the micro joints travel over the path
    else:
        assert micro < 0.2  # the penalty keeps them near their +-0.1 m stroke


def test_a_fresh_process_loads_the_kernels_without_numbas_whole_context() -> None:
    """The kernels load from numba's cache without its target context's refresh.

    The refresh imports every implementation numba has, its linear algebra first (and
    SciPy's with it): a third of a second of every fresh process. A fresh process plans a
    config from the cache without importing it, and plans the same motion to the byte. Nor
    does it import ``scipy.sparse`` (0.2 s): the windows' sparse matrices are mjplan's own,
    nor numba's array and ufunc implementations (0.05 s), which the cached environments
    name but no nopython code reads.
    """
    import dataclasses
    import hashlib
    import json
    import subprocess
    import sys
    from pathlib import Path

    from mjplan.config import load_config
    from mjplan.planner import build, plan

    config = Path(__file__).resolve().parents[1] / "configs" / "rrrtt_unconstrained.yaml"
    problem = dataclasses.replace(build(load_config(config)), workers=1)
    q = plan(problem).q  # compiles what is not in the cache yet
    code = (
        "import dataclasses, hashlib, json, sys\n"
        "from mjplan.config import load_config\n"
        "from mjplan.planner import build, plan\n"
        "problem = dataclasses.replace(build(load_config(sys.argv[1])), workers=1)\n"
        "q = plan(problem).q\n"
        "heavy = ('numba.np.linalg', 'numba.np.polynomial', 'numba.np.arrayobj',\n"
        "         'numba.np.npyimpl', 'scipy.linalg', 'scipy.sparse')\n"
        "print(json.dumps([sorted(m for m in heavy if m in sys.modules),\n"
        "                  hashlib.sha1(q.tobytes()).hexdigest()]))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, str(config)], capture_output=True, text=True, check=True
    )
    loaded, digest = json.loads(out.stdout)
    assert loaded == []
    assert digest == hashlib.sha1(q.tobytes()).hexdigest()


def test_a_path_that_ends_at_rest_leaves_the_joints_at_rest_with_the_penalty_on(rrrtt):
    """The null-space motion fades out before a stop, as the term fades in after the start.

    Held in full to the last sample, the penalty keeps the micro joints moving in the null
    space while the tool stops (0.8 mrad/s here), and the robot holding its last pose then
    steps its jerk (417 rad/s^3 against 1.5 over the plan's last 0.2 s). With the fade-out
    every joint stops with the tool, and holding the end adds no jerk the plan's last 0.2 s
    did not have; the tool is on the path throughout.
    """
    task = TaskSpace("planar")
    via = [(1, 0, 0), (1, 1.5, 0), (0.1, 1.5, 0)]
    traj = TaskTrajectory.lspb(task, via, [1.0, 1.0], 0.075, start_at_rest=True, end_at_rest=True)
    T = 0.001
    pen = JointLimitPenalty((3, 4), (-0.1, -0.1), (0.1, 0.1))
    nom = plan_nominal(rrrtt, task, traj, SEED, NominalSettings(T, Q, 0.25, pen))
    n = nom.q.shape[0]
    held = np.vstack([nom.q, np.repeat(nom.q[-1:], 3, axis=0)])  # the robot stays there
    jerk = np.abs(jerk_samples(held, T)).max(axis=1)
    assert np.abs(nom.q[-1] - nom.q[-2]).max() / T < 1e-5  # [rad/s or m/s]
    assert jerk[n - 4 :].max() <= jerk[n - 204 : n - 4].max()
    assert nom.tracking_error < 1e-9


def test_a_kernel_compiled_with_an_edited_callee_is_compiled_again(tmp_path):
    """A cached kernel holds the kernels it calls; editing one of them makes it stale.

    numba keys each function's cache by its own file. ``task_error_jacobian`` (in
    ``kinematics.py``) calls ``mul_bt`` (in ``dense.py``) for a pose error: a copy of the
    package, its kernels cached, then ``mul_bt`` edited to return twice the product, must
    give another error in a fresh process, and the restored file the first one again.
    """
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    src = Path(__file__).resolve().parents[1] / "src" / "mjplan"
    pkg = tmp_path / "mjplan"
    shutil.copytree(src, pkg, ignore=shutil.ignore_patterns("*.nbi", "*.nbc"))
    code = (
        "import numpy as np\n"
        "from mjplan.tasks import TaskSpace\n"
        "from mjplan.kinematics import task_error_jacobian, task_kernel_args\n"
        "kind, chart, axis = task_kernel_args(TaskSpace('pose'))\n"
        "c, s = np.cos(0.4), np.sin(0.4)\n"
        "R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])\n"
        "Jv, Jw = np.zeros((3, 4)), np.zeros((3, 4))\n"
        "e, J = np.zeros(6), np.zeros((6, 4))\n"
        "x = np.array([1.0, 0.2, 0.0, 0.0, 0.0, 0.0, 1.0])\n"
        "task_error_jacobian(kind, R, np.zeros(3), Jv, Jw, x, chart, axis, e, J)\n"
        "print(repr(e[3:].tolist()))\n"
    )

    def error() -> str:
        env = {**__import__("os").environ, "PYTHONPATH": str(tmp_path)}
        out = subprocess.run(
            [sys.executable, "-c", code],
            capture_output=True, text=True, check=True, env=env, cwd=tmp_path,
        )  # fmt: skip
        return out.stdout.strip()

    dense = pkg / "dense.py"
    original = dense.read_text()
    first = error()
    assert error() == first  # from the cache
    edited = original.replace("            C[i, j] = acc\n", "            C[i, j] = 2.0 * acc\n")
    assert edited != original
    dense.write_text(edited)
    assert error() != first
    dense.write_text(original)
    assert error() == first


_KINOVA_AXIS = {  # a sweep's path: from the middle of the strokes joint 4 rides its limit
    "robot": {"example": "kinova"},
    "task_space": "axis",
    "tool_axis": [0.0, 0.0, 1.0],
    "trajectory": {
        "via": [
            [-0.0766541, 0.2284762, 0.6315448, 0.1185495, 0.5703201, 0.8128229],
            [0.0921564, 0.2702014, 0.6816102, -0.3782052, 0.5482105, 0.7459397],
            [0.185483, 0.151158, 0.8078263, -0.6091864, 0.7511563, 0.2542757],
        ],
        "speeds": [0.1, 0.1],
        "blend_radius": 0.02,
        "start_at_rest": True,
        "end_at_rest": True,
    },
    "planner": {"period": 0.001},
    "limits": {"position": {"j2s6s200_joint_1": [2.8, 3.8], "j2s6s200_joint_4": [2.5, 4.0]}},
}


def _built(data: dict):
    from mjplan.config import from_dict
    from mjplan.planner import build, check_reachable

    problem = build(from_dict(data, "test.yaml"))
    return problem, check_reachable(problem)[0]


def test_a_path_the_preferred_start_cannot_follow_plans_from_another():
    from mjplan.limits import LimitError
    from mjplan.nominal import other_starts, plan_nominal_from_a_start, tracking_errors

    problem, start = _built(_KINOVA_AXIS)
    robot, task, traj, settings = problem.robot, problem.task, problem.trajectory, problem.settings
    with pytest.raises(LimitError):
        plan_nominal(robot, task, traj, None, settings, q_start=start, check_hint=False)
    nom = plan_nominal_from_a_start(robot, task, traj, settings, start)
    assert nom.starts_tried >= 2
    others = other_starts(robot, task, traj.via[0], settings, start)
    np.testing.assert_array_equal(nom.q_start, others[nom.starts_tried - 2])
    lim = settings.limits_of(robot)
    assert np.all(nom.q >= lim.lower) and np.all(nom.q <= lim.upper)
    # every sample on the path, by Pinocchio's forward kinematics, the first included
    x = traj.sample(nom.t).value
    assert tracking_errors(robot, task, nom.q, x).max() < 1e-9
    assert np.linalg.norm(task.error(task.value(robot.placement(nom.q[0])), x[0])) < 1e-9
    # the other starts are distinct poses on the first via point, inside the limits
    for q in others:
        assert np.linalg.norm(task.error(task.value(robot.placement(q)), traj.via[0])) < 1e-9
        assert np.all(q >= lim.lower) and np.all(q <= lim.upper)
        assert np.abs(q - start).max() > 1e-3


def test_a_path_no_start_can_follow_says_how_many_were_tried():
    from mjplan.limits import LimitError
    from mjplan.nominal import other_starts, plan_nominal_from_a_start

    data = {
        **_KINOVA_AXIS,
        "limits": {"velocity": {f"j2s6s200_joint_{i}": 0.05 for i in (1, 2, 3)}},
    }
    problem, start = _built(data)
    robot, task, traj, settings = problem.robot, problem.task, problem.trajectory, problem.settings
    count = len(other_starts(robot, task, traj.via[0], settings, start))
    assert count >= 2
    with pytest.raises(LimitError) as alone:
        plan_nominal(robot, task, traj, None, settings, q_start=start, check_hint=False)
    with pytest.raises(LimitError) as info:
        plan_nominal_from_a_start(robot, task, traj, settings, start, check_hint=False)
    assert str(info.value) == (
        f"{alone.value}; planned from {count} other start poses on via point 0 too, it fails "
        "from each"
    )


def test_the_run_says_from_which_start_it_planned(tmp_path, capsys):
    import json

    import yaml

    from mjplan.cli import main

    cfg = tmp_path / "kinova.yaml"
    cfg.write_text(yaml.safe_dump(_KINOVA_AXIS))
    out = tmp_path / "run"
    assert main(["run", str(cfg), "--out", str(out), "--nominal-only"]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("start"))
    report = json.loads((out / "report.json").read_text())
    k = report["nominal"]["starts_tried"]
    assert k >= 2 and f"this is start {k} of those tried (planner.seed picks one)" in line
    problem, start = _built(_KINOVA_AXIS)
    from mjplan.nominal import other_starts

    others = other_starts(
        problem.robot, problem.task, problem.trajectory.via[0], problem.settings, start
    )
    np.testing.assert_allclose(report["q_start"], others[k - 2], rtol=0, atol=0)


def test_the_kernels_loaded_before_a_plan_are_the_ones_it_runs():
    """``kernels_s`` loads each compiled kernel with the argument types the plan calls it with.

    A loader whose types differ (a read-only array, an int for a float) would compile a
    second specialization in every fresh process, seconds each, inside the nominal's time:
    a fresh process's plan must leave every kernel it ran with one signature, and the
    nominal's own time must not hold that load.
    """
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    code = (
        "import json, sys\n"
        "from mjplan.config import load_config\n"
        "from mjplan.planner import build, plan\n"
        "import mjplan._jit as jit\n"
        "result = plan(build(load_config(sys.argv[1])))\n"
        "sigs = {k.py_func.__name__: len(k.dispatcher.signatures) for k in jit._MARKED\n"
        "        if k.dispatcher is not None and k.dispatcher.signatures}\n"
        "print(json.dumps({'sigs': sigs, 'timings': result.timings}))\n"
    )
    env = {**__import__("os").environ, "PYTHONPATH": str(root / "src")}
    for config in ("rrrtt_constrained", "panda_pose"):
        out = subprocess.run(
            [sys.executable, "-c", code, str(root / "configs" / f"{config}.yaml")],
            capture_output=True, text=True, check=True, env=env, cwd=root,
        )  # fmt: skip
        got = __import__("json").loads(out.stdout.strip().splitlines()[-1])
        assert {"_filter", "_horner", "chain_kernel", "_newton_states"} <= set(got["sigs"])
        assert set(got["sigs"].values()) == {1}, got["sigs"]
        t = got["timings"]
        parts = t["start_s"] + t["kernels_s"] + t["nominal_s"] + t["optimize_s"]
        assert 0.0 < t["kernels_s"] and parts <= t["total_s"]
