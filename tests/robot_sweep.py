"""Every URDF of example-robot-data, loaded to each of its leaf links and checked.

Shared by ``tests/test_robot_sweep.py`` (which asserts) and ``tools/sweep_robots.py``
(which prints the counts the README quotes). A *case* is one URDF file and one leaf link
(a link that is the parent of no joint) as the tool frame, with the default chain: every
joint that moves it; leaves that share their chain are one case (:func:`cases`). A file
without any link is one case. Each case either loads and
matches Pinocchio (value, J and J' at random states, on the reduced model and on the model
as loaded), or raises an :class:`MjplanError` whose reason is one of :data:`REASONS`.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from mjplan.exceptions import ChainError, MjplanError, UnsupportedJointError, UrdfStructureError
from mjplan.kinematics import task_kinematics
from mjplan.robot import Robot, example_robot_data_dir, frame_index
from mjplan.tasks import TaskSpace

#: Relative error allowed against Pinocchio (scaled by the reference, at least 1).
TOL = 1e-9
#: Random states per loaded case.
STATES = 3

#: The refusals expected on the wheel: label -> (exception type, message pattern).
REASONS: dict[str, tuple[type[MjplanError], str]] = {
    "the leaf is fixed to the root link (no joint moves it)": (
        ChainError,
        r"no joint moves tool frame .* it is fixed to the root link",
    ),
    "a mimic joint on the chain": (UnsupportedJointError, r"mimics .*mimic joints are not"),
    "a revolute chain joint without position limits": (
        UrdfStructureError,
        r"revolute joint .* has lower=.* >= upper=.* it is on the planning chain",
    ),
    "no `<link>` in the file (an unexpanded xacro stub)": (UrdfStructureError, r"no <link>"),
}

POSE = TaskSpace("pose")


@dataclass(frozen=True)
class Case:
    """One URDF file and one leaf link as the tool frame."""

    urdf: Path
    tool: str

    @property
    def label(self) -> str:
        """``package/.../file.urdf:tool`` relative to the wheel's robots folder."""
        return f"{self.urdf.relative_to(robots_dir())}:{self.tool}"


@dataclass(frozen=True)
class Outcome:
    """What loading one case gave: the robot's errors against Pinocchio, or a refusal.

    Attributes:
        case: The case.
        reason: The refusal's label in :data:`REASONS`, ``"unexpected: ..."`` for an
            MjplanError no reason explains, or None when the robot loaded.
        errors: Largest relative error of value, J and J' against Pinocchio (reduced and
            as-loaded models), when it loaded.
        joints: Number of chain joints, when it loaded.
        continuous: Number of continuous chain joints, when it loaded.
    """

    case: Case
    reason: str | None
    errors: dict[str, float]
    joints: int = 0
    continuous: int = 0


def robots_dir() -> Path:
    """The ``robots`` folder of the installed example-robot-data wheel."""
    return example_robot_data_dir() / "example-robot-data" / "robots"


def urdf_files() -> list[Path]:
    """Every URDF file of the wheel, sorted."""
    return sorted(robots_dir().glob("**/*.urdf"))


def leaf_chains(urdf: Path) -> dict[str, tuple[str, ...]]:
    """Each leaf link (the parent of no joint), in file order, with its moving joints.

    The moving joints are the non-fixed joints from the root to the leaf, read from the
    XML: the chain ``Robot.from_urdf(urdf, leaf)`` plans for by default.
    """
    root = ET.parse(urdf).getroot()
    up: dict[str, tuple[str, str, str]] = {}  # child link -> (joint, type, parent link)
    for j in root.findall("joint"):
        parent, child = j.find("parent"), j.find("child")
        if parent is not None and child is not None:
            up[child.get("link", "")] = (
                j.get("name", ""),
                j.get("type", ""),
                parent.get("link", ""),
            )
    parents = {parent for _, _, parent in up.values()}
    out: dict[str, tuple[str, ...]] = {}
    for el in root.findall("link"):
        leaf = el.get("name", "")
        if leaf in parents:
            continue
        chain, link = [], leaf
        while link in up and len(chain) <= len(up):  # the bound: a loop cannot hang this
            joint, jtype, link = up[link]
            if jtype != "fixed":
                chain.append(joint)
        out[leaf] = tuple(reversed(chain))
    return out


def cases_of(urdf: Path, every_leaf: bool = False) -> list[Case]:
    """The sweep's cases for one URDF: each distinct chain to a leaf link.

    Leaves reached through the same joints (a foot and the camera beside it on the same
    shank, every sensor fixed to the base) share their chain; the first in file order
    stands for them, unless ``every_leaf``. A file with no link is one case.
    """
    leaves = leaf_chains(urdf)
    if not leaves:
        return [Case(urdf, "(no link)")]
    out, seen = [], set()
    for leaf, chain in leaves.items():
        if every_leaf or chain not in seen:
            seen.add(chain)
            out.append(Case(urdf, leaf))
    return out


def cases(every_leaf: bool = False) -> Iterator[Case]:
    """The sweep's cases for every URDF of the wheel (:func:`cases_of`)."""
    for urdf in urdf_files():
        yield from cases_of(urdf, every_leaf)


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


def _states(robot: Robot, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """Random states, q inside the limits and within two turns (or 1 m) of zero.

    Some URDFs write +-1e16 for "no limit"; angles that large would measure the rounding
    of sin and cos, not the kinematics.
    """
    span = np.array([2 * np.pi if j.kind == "revolute" else 1.0 for j in robot.chain])
    lo, hi = np.maximum(robot.lower, -span), np.minimum(robot.upper, span)
    lo, hi = np.where(lo < hi, lo, robot.lower), np.where(lo < hi, hi, robot.upper)
    q = rng.uniform(lo, hi, (STATES, robot.nq))
    return (q, *(rng.uniform(-1.0, 1.0, (STATES, robot.nq)) for _ in range(3)))


def compare_with_pinocchio(robot: Robot, rng: np.random.Generator) -> dict[str, float]:
    """Largest relative errors of mjplan's chain jets against Pinocchio at random states.

    ``reduced``: against Pinocchio on ``robot.model`` (the placement from
    ``robot.placement``, ``computeFrameJacobian`` and ``getFrameJacobianTimeVariation`` in
    LOCAL_WORLD_ALIGNED). ``full``: the same on the model as loaded (continuous joints as
    (cos, sin), locked joints at their values), which also checks the reduction.
    """
    q, qd, qdd, qddd = _states(robot, rng)
    kin = task_kinematics(robot, POSE, q, qd, qdd, qddd, partials=False)
    full = robot.full_model
    fdata = full.createData()
    ftool = frame_index(full, robot.tool_frame)
    cols = [full.joints[full.getJointId(n)].idx_v for n in robot.joint_names]
    lwa = pin.LOCAL_WORLD_ALIGNED
    worst = {"value": 0.0, "J": 0.0, "J'": 0.0}
    for b in range(STATES):
        R, p = kin.chain.R[0, b], kin.chain.p[0, b]
        J, Jd = kin.J[0, b], kin.J[1, b]
        # the reduced model, as mjplan's other modules use it
        M = robot.placement(q[b])
        x_pin = POSE.value(M)
        x = kin.value[b]
        quat = min(_rel(x[3:], x_pin[3:]), _rel(-x[3:], x_pin[3:]))  # q and -q: one rotation
        value = max(_rel(R, M.rotation), _rel(p, M.translation), _rel(x[:3], x_pin[:3]), quat)
        J_pin = robot.frame_jacobian(q[b])
        pin.computeJointJacobiansTimeVariation(robot.model, robot.data, q[b], qd[b])
        Jd_pin = pin.getFrameJacobianTimeVariation(
            robot.model, robot.data, robot.tool_frame_id, lwa
        ).reshape(6, robot.nq)  # eigenpy gives a 6 x 1 matrix as a vector
        # the model as loaded
        qf = robot.full_configuration(q[b])
        vf = np.zeros(full.nv)
        vf[cols] = qd[b]
        pin.forwardKinematics(full, fdata, qf)
        Mf = pin.updateFramePlacement(full, fdata, ftool)
        Jf = pin.computeFrameJacobian(full, fdata, qf, ftool, lwa)[:, cols]
        pin.computeJointJacobiansTimeVariation(full, fdata, qf, vf)
        Jdf = pin.getFrameJacobianTimeVariation(full, fdata, ftool, lwa)[:, cols]
        errors = {
            "value": max(value, _rel(R, Mf.rotation), _rel(p, Mf.translation)),
            "J": max(_rel(J, J_pin), _rel(J, Jf)),
            "J'": max(_rel(Jd, Jd_pin), _rel(Jd, Jdf)),
        }
        worst = {k: max(worst[k], v) for k, v in errors.items()}
    return worst


def reason_of(error: MjplanError) -> str:
    """The label of :data:`REASONS` that explains a refusal, else ``unexpected: ...``."""
    for label, (cls, pattern) in REASONS.items():
        if isinstance(error, cls) and re.search(pattern, str(error)):
            return label
    return f"unexpected: {type(error).__name__}: {error}"


def run_case(case: Case, seed: int = 0) -> Outcome:
    """Load one case and compare it with Pinocchio, or classify its refusal.

    Exceptions other than :class:`MjplanError` propagate: none is expected.
    """
    try:
        robot = Robot.from_urdf(case.urdf, case.tool)
    except MjplanError as e:
        return Outcome(case, reason_of(e), {})
    errors = compare_with_pinocchio(robot, np.random.default_rng(seed))
    return Outcome(case, None, errors, robot.nq, sum(robot.continuous))
