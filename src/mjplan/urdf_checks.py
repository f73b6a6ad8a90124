"""Checks on a URDF document that Pinocchio's parser lets through or reports vaguely.

Pinocchio (urdfdom) reports a bad URDF in one vague line and sends the details to C-level
stderr; yourdfpy's ``validate()`` catches some of what urdfdom accepts (missing limits)
but accepts what urdfdom refuses (two roots, duplicate names); neither refuses a zero
joint axis. This module reads the XML itself so that every problem gets a message naming
the element and what would be valid, before Pinocchio builds the model.

The checks come in two parts. :func:`check_urdf` refuses what makes the whole file
unusable (what urdfdom would refuse, and what no tree can be built from). :func:`check_chain`
refuses what matters for the chain being planned only: position limits on its joints and
the axes of the joints that move the tool. A joint elsewhere (a wheel, a finger, the other
arm) may be continuous, unlimited or lack its limits: it is locked, so they never matter.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.metadata
import json
import math
import os
import tempfile
import xml.etree.ElementTree as ET
from collections import Counter
from collections.abc import Collection
from dataclasses import dataclass
from pathlib import Path

from mjplan.exceptions import UrdfNotFoundError, UrdfParseError, UrdfStructureError

#: Joint types a URDF may declare (URDF specification).
URDF_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")

#: Joint types with an axis (the URDF default axis is (1, 0, 0)).
AXIS_JOINT_TYPES = ("revolute", "continuous", "prismatic")


@dataclass(frozen=True)
class UrdfLimit:
    """A joint's ``<limit>`` element, as numbers.

    Attributes:
        lower: Lower position limit [rad or m], or None when the attribute is absent
            (the URDF default is 0).
        upper: Upper position limit [rad or m], or None when absent (default 0).
        effort: Effort limit [N m or N].
        velocity: Velocity limit [rad/s or m/s]; 0 is what URDFs write for "unknown".
    """

    lower: float | None
    upper: float | None
    effort: float
    velocity: float


@dataclass(frozen=True)
class UrdfJointInfo:
    """What the URDF says about one joint, beyond what Pinocchio keeps.

    Attributes:
        name: Joint name.
        type: URDF joint type (``revolute``, ``prismatic``, ``continuous``, ...).
        parent: Parent link name.
        child: Child link name.
        mimic: Name of the joint this one mimics, or None.
        limit: The ``<limit>`` element, or None when there is none.
        axis: The joint axis as written (the URDF default (1, 0, 0) when absent).
    """

    name: str
    type: str
    parent: str
    child: str
    mimic: str | None
    limit: UrdfLimit | None = None
    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)


def _float_attr(element: ET.Element, key: str) -> float | None:
    """The attribute as a float, None when absent, NaN when it is not a number."""
    raw = element.get(key)
    if raw is None:
        return None
    try:
        return float(raw)
    except ValueError:
        return math.nan


def check_urdf(path: Path) -> dict[str, UrdfJointInfo]:
    """Check that a URDF file describes a tree Pinocchio can build; return its joints.

    These are the checks that matter for the whole file, whatever chain is planned:
    urdfdom refuses the file (vaguely) for any of them, or no single tree exists.

    Args:
        path: Path to the URDF file.

    Returns:
        Joint information by joint name.

    Raises:
        UrdfNotFoundError: The file does not exist.
        UrdfParseError: The file is not well-formed XML, or its root is not ``<robot>``.
        UrdfStructureError: A link or joint is named twice, the tree has no single root or
            links in a closed loop apart from it, a joint names a missing link or has an
            unknown type, a revolute or prismatic joint has no ``<limit>``, a ``<limit>``
            lacks its effort or velocity or holds a value that is not a finite number (or
            a negative effort or velocity), an axis
            is not three finite numbers, or an origin (of a joint, or of a link's
            inertial, visual or collision element) is not three finite numbers within
            :data:`MAX_ORIGIN`.
    """
    if not path.is_file():
        raise UrdfNotFoundError(f"URDF file {str(path)!r} does not exist (or is not a file)")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        raise UrdfParseError(f"URDF file {str(path)!r} is not well-formed XML: {e}") from e
    if root.tag != "robot":
        raise UrdfParseError(
            f"URDF file {str(path)!r} has root element <{root.tag}>; a URDF's root is <robot>"
        )
    where = f"in URDF file {str(path)!r}"

    links = [el.get("name", "") for el in root.findall("link")]
    joints = root.findall("joint")
    joint_names = [el.get("name", "") for el in joints]
    for kind, names in (("link", links), ("joint", joint_names)):
        if "" in names:
            raise UrdfStructureError(f"a <{kind}> without a name attribute {where}")
        twice = sorted(n for n, c in Counter(names).items() if c > 1)
        if twice:
            raise UrdfStructureError(
                f"{kind} name(s) {twice} appear more than once {where}; names must be unique"
            )
    if not links:
        raise UrdfStructureError(f"no <link> {where}; a robot needs at least one link")

    for el in root.findall("link"):
        for part in ("inertial", "visual", "collision"):
            for sub in el.findall(part):
                _check_origins(sub, f"link {el.get('name')!r} ({part})", where)
    link_set = set(links)
    info: dict[str, UrdfJointInfo] = {}
    children: list[str] = []
    for el in joints:
        name = el.get("name", "")
        jtype = el.get("type", "")
        if jtype not in URDF_JOINT_TYPES:
            raise UrdfStructureError(
                f"joint {name!r} has type {jtype!r} {where}; valid types are {URDF_JOINT_TYPES}"
            )
        parent_el, child_el = el.find("parent"), el.find("child")
        parent = parent_el.get("link", "") if parent_el is not None else ""
        child = child_el.get("link", "") if child_el is not None else ""
        for role, link in (("parent", parent), ("child", child)):
            if link not in link_set:
                raise UrdfStructureError(
                    f"joint {name!r} names {role} link {link!r}, which is not a <link> {where}"
                )
        children.append(child)
        limit = _read_limit(el, name, where)
        if limit is None and jtype in ("revolute", "prismatic"):
            raise UrdfStructureError(
                f"{jtype} joint {name!r} has no <limit> {where}; urdfdom refuses the file "
                "without one on every revolute and prismatic joint, on the chain or not: add "
                '<limit lower="..." upper="..." effort="..." velocity="..."/> (make it '
                "continuous if it has no position limits)"
            )
        _check_origins(el, f"joint {name!r}", where)
        mimic_el = el.find("mimic")
        mimic = mimic_el.get("joint") if mimic_el is not None else None
        info[name] = UrdfJointInfo(
            name,
            jtype,
            parent,
            child,
            mimic,
            limit=limit,
            axis=_read_axis(el, name, where) if jtype in AXIS_JOINT_TYPES else (1.0, 0.0, 0.0),
        )

    twice_child = sorted(n for n, c in Counter(children).items() if c > 1)
    if twice_child:
        raise UrdfStructureError(
            f"link(s) {twice_child} are the child of more than one joint {where}; "
            "a URDF describes a tree (no closed loops)"
        )
    roots = [n for n in links if n not in set(children)]
    if len(roots) != 1:
        raise UrdfStructureError(
            f"{len(roots)} root links {roots} {where}; a URDF tree has exactly one root link "
            "(every other link is the child of one joint)"
        )
    # one root and one parent each, yet links the root does not reach: they form a loop of
    # their own (Pinocchio then builds the root's part alone and misses the tool frame)
    parent_of = {j.child: (j.parent, j.name) for j in info.values()}
    reached, todo = {roots[0]}, [roots[0]]
    below: dict[str, list[str]] = {}
    for j in info.values():
        below.setdefault(j.parent, []).append(j.child)
    while todo:
        for child in below.get(todo.pop(), []):
            if child not in reached:
                reached.add(child)
                todo.append(child)
    if len(reached) < len(links):
        link, loop = next(n for n in links if n not in reached), []
        while link not in loop:
            loop.append(link)
            link = parent_of[link][0]
        loop = loop[loop.index(link) :]
        names = [parent_of[n][1] for n in loop]
        raise UrdfStructureError(
            f"joints {names} form a closed loop {' <- '.join([*loop, loop[0]])} {where}, "
            f"apart from the root link {roots[0]!r}; a URDF describes a tree: every link "
            "hangs from the root through its parents"
        )
    return info


def _read_limit(el: ET.Element, name: str, where: str) -> UrdfLimit | None:
    """Read a joint's ``<limit>``; refuse what urdfdom refuses (for any joint)."""
    limit = el.find("limit")
    if limit is None:
        return None
    values: dict[str, float | None] = {}
    for key in ("lower", "upper", "effort", "velocity"):
        value = _float_attr(limit, key)
        if value is not None and not math.isfinite(value):
            raise UrdfStructureError(
                f"joint {name!r} has <limit {key}={limit.get(key)!r}> {where}; a limit is a "
                "finite number"
            )
        values[key] = value
    return UrdfLimit(
        values["lower"],
        values["upper"],
        _rate(values["effort"], "effort", limit, name, where),
        _rate(values["velocity"], "velocity", limit, name, where),
    )


#: Largest origin coordinate accepted [m] and angle [rad]: a joint a kilometre from its
#: parent is a unit error (millimetres written as metres), not a robot.
MAX_ORIGIN = 1000.0


def _check_origins(el: ET.Element, what: str, where: str) -> None:
    """Refuse an ``<origin>`` whose xyz or rpy is not three finite, plausible numbers."""
    origin = el.find("origin")
    if origin is None:
        return
    for attr, unit in (("xyz", "m"), ("rpy", "rad")):
        raw = origin.get(attr)
        if raw is None:
            continue
        try:
            values = [float(v) for v in raw.split()]
        except ValueError:
            values = []
        shown = raw if len(raw) <= 60 else raw[:57] + "..."
        if len(values) != 3 or not all(math.isfinite(v) for v in values):
            raise UrdfStructureError(
                f"{what} has origin {attr}={shown!r} {where}; an origin's {attr} is three "
                "finite numbers"
            )
        if max(abs(v) for v in values) > MAX_ORIGIN:
            raise UrdfStructureError(
                f"{what} has origin {attr}={shown!r} {where}; each value must be within "
                f"+-{MAX_ORIGIN:g} {unit} (is it in the wrong unit?)"
            )


def _rate(value: float | None, key: str, limit: ET.Element, name: str, where: str) -> float:
    """An effort or velocity limit: urdfdom needs it, Pinocchio needs it >= 0."""
    if value is None:
        raise UrdfStructureError(
            f"joint {name!r} has a <limit> without {key} {where}; a <limit> needs "
            'effort="..." and velocity="..." (0 where unknown)'
        )
    if value < 0:
        raise UrdfStructureError(
            f"joint {name!r} has <limit {key}={limit.get(key)!r}> {where}; it must be >= 0"
        )
    return value


def _read_axis(el: ET.Element, name: str, where: str) -> tuple[float, float, float]:
    """Read a joint's axis; refuse one that is not three finite numbers."""
    axis_el = el.find("axis")
    if axis_el is None:
        return (1.0, 0.0, 0.0)  # URDF default axis
    raw = axis_el.get("xyz", "1 0 0")
    try:
        axis = [float(v) for v in raw.split()]
    except ValueError:
        axis = []
    if len(axis) != 3 or not all(math.isfinite(v) for v in axis):
        raise UrdfStructureError(
            f"joint {name!r} has axis xyz={raw!r} {where}; an axis is three finite numbers"
        )
    return (axis[0], axis[1], axis[2])


def check_chain(
    path: Path,
    info: dict[str, UrdfJointInfo],
    chain: Collection[str],
    moving: Collection[str],
) -> None:
    """Check what the planned chain needs of the URDF, and nothing else.

    Args:
        path: The URDF file (for messages).
        info: What :func:`check_urdf` returned for it.
        chain: The joints to plan for.
        moving: Every joint that moves the tool frame (the chain and the joints locked
            between it and the root).

    Raises:
        UrdfStructureError: A revolute or prismatic chain joint lacks position limits
            with lower < upper (urdfdom reads a missing ``lower`` or ``upper`` as 0), or a
            joint that moves the tool has a zero axis.
    """
    where = f"in URDF file {str(path)!r}"
    for name in moving:
        joint = info.get(name)
        if joint is None:
            continue  # not a URDF joint (cannot happen for a model built from this file)
        if joint.type in AXIS_JOINT_TYPES and math.hypot(*joint.axis) < 1e-9:
            raise UrdfStructureError(
                f"joint {name!r} has a zero axis xyz={' '.join(map(str, joint.axis))!r} "
                f"{where}; it moves the tool frame, so the axis must be non-zero"
            )
        if name in chain and joint.type in ("revolute", "prismatic"):
            _check_limits(joint, where)


def _check_limits(joint: UrdfJointInfo, where: str) -> None:
    jtype, name, limit = joint.type, joint.name, joint.limit
    fix = (
        "; it is on the planning chain, so it needs position limits with lower < upper"
        + (" (or type continuous)" if jtype == "revolute" else "")
        + ", or leave it out of `joints` to lock it"
    )
    # check_urdf refused a revolute or prismatic joint without <limit>; a missing
    # attribute reads as 0, as urdfdom reads it
    lower = 0.0 if limit is None or limit.lower is None else limit.lower
    upper = 0.0 if limit is None or limit.upper is None else limit.upper
    if not lower < upper:
        missing = [k for k in ("lower", "upper") if getattr(limit, k, None) is None]
        note = f" ({' and '.join(missing)} missing, read as 0)" if missing else ""
        raise UrdfStructureError(
            f"{jtype} joint {name!r} has lower={lower} >= upper={upper}{note} {where}{fix}"
        )


def yourdfpy_errors(path: Path, joints: Collection[str] | None = None) -> list[str]:
    """Return the problems yourdfpy's strict validation finds in a URDF file.

    yourdfpy imports trimesh and networkx, 0.3 s that a planning run spends on nothing
    else. Its verdict depends on the file's bytes, the joints and yourdfpy's version only,
    so it is kept on disk (:func:`cache_dir`) under a digest of the three and read back
    from there: an edited file, another chain or another yourdfpy is validated afresh.

    Args:
        path: Path to a URDF file that :func:`check_urdf` accepted.
        joints: Validate only these joints (and every link); default: every joint.
            yourdfpy's messages do not name the joint, so the filter is applied before
            validating, not to the messages.

    Returns:
        One message per problem; empty when yourdfpy finds none.
    """
    key = _verdict_key(path, joints)
    cached = _read_verdict(key) if key is not None else None
    if cached is not None:
        return cached
    problems = _validate_with_yourdfpy(path, joints)
    if key is not None:
        _write_verdict(key, problems)
    return problems


def _validate_with_yourdfpy(path: Path, joints: Collection[str] | None) -> list[str]:
    import yourdfpy  # imported here: only this check needs it

    try:
        urdf = yourdfpy.URDF.load(
            str(path), build_scene_graph=False, load_meshes=False, load_collision_meshes=False
        )
    except Exception as e:  # yourdfpy raises many kinds; all mean "cannot read"
        return [f"yourdfpy cannot read it: {e}"]
    if joints is not None:
        keep = set(joints)
        urdf.robot.joints = [j for j in urdf.robot.joints if j.name in keep]
    urdf.validate()
    return [str(err) for err in urdf.errors]


def cache_dir() -> Path:
    """Return where mjplan keeps what it can recompute.

    ``MJPLAN_CACHE_DIR`` when set, else ``mjplan`` in the user's cache folder
    (``XDG_CACHE_HOME``, default ``~/.cache``).
    """
    own = os.environ.get("MJPLAN_CACHE_DIR")
    if own:
        return Path(own)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "mjplan"


def _verdict_key(path: Path, joints: Collection[str] | None) -> str | None:
    try:
        version = importlib.metadata.version("yourdfpy")
        data = Path(path).read_bytes()
    except (OSError, importlib.metadata.PackageNotFoundError):
        return None  # no verdict to keep: validate (and report) as it comes
    h = hashlib.sha256(f"yourdfpy {version}\0".encode())
    h.update(("*" if joints is None else "\0".join(sorted(joints))).encode() + b"\0")
    h.update(data)
    return h.hexdigest()


def _verdict_file(key: str) -> Path:
    return cache_dir() / "urdf-verdicts" / f"{key}.json"


def _read_verdict(key: str) -> list[str] | None:
    try:
        value = json.loads(_verdict_file(key).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if isinstance(value, list) and all(isinstance(v, str) for v in value):
        return value
    return None  # not a verdict mjplan wrote: validate afresh (and write over it)


def _write_verdict(key: str, problems: list[str]) -> None:
    # written whole and moved into place, so a reader never sees half a verdict; a cache
    # that cannot be written (read-only home, full disk) only costs the next run 0.3 s
    target = _verdict_file(key)
    tmp: str | None = None
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=".tmp-", suffix=".json")
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(problems, f)
        os.replace(tmp, target)
    except OSError:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
