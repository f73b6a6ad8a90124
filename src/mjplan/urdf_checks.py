"""Checks on a URDF document that Pinocchio's parser lets through or reports vaguely.

Pinocchio (urdfdom) reports a bad URDF in one vague line and sends the details to C-level
stderr; yourdfpy's ``validate()`` catches some of what urdfdom accepts (missing limits)
but accepts what urdfdom refuses (two roots, duplicate names); neither refuses a zero
joint axis. This module reads the XML itself so that every problem gets a message naming
the element and what would be valid, before Pinocchio builds the model.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from mjplan.exceptions import UrdfNotFoundError, UrdfParseError, UrdfStructureError

#: Joint types a URDF may declare (URDF specification).
URDF_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")


@dataclass(frozen=True)
class UrdfJointInfo:
    """What the URDF says about one joint, beyond what Pinocchio keeps.

    Attributes:
        name: Joint name.
        type: URDF joint type (``revolute``, ``prismatic``, ``continuous``, ...).
        parent: Parent link name.
        child: Child link name.
        mimic: Name of the joint this one mimics, or None.
    """

    name: str
    type: str
    parent: str
    child: str
    mimic: str | None


def _float_attr(element: ET.Element, key: str, default: float | None) -> float | None:
    raw = element.get(key)
    if raw is None:
        return default
    try:
        return float(raw)
    except ValueError:
        return math.nan


def check_urdf(path: Path) -> dict[str, UrdfJointInfo]:
    """Check a URDF file and return what it says about its joints.

    Args:
        path: Path to the URDF file.

    Returns:
        Joint information by joint name.

    Raises:
        UrdfNotFoundError: The file does not exist.
        UrdfParseError: The file is not well-formed XML, or its root is not ``<robot>``.
        UrdfStructureError: A link or joint is named twice, the tree has no single root, a
            joint names a missing link, a revolute or prismatic joint lacks finite limits
            with lower < upper, a joint axis is zero or not finite, or an origin (of a
            joint, or of a link's inertial, visual or collision element) is not three
            finite numbers within :data:`MAX_ORIGIN`.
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
        if jtype in ("revolute", "prismatic"):
            _check_limits(el, name, jtype, where)
        if jtype in ("revolute", "prismatic", "continuous"):
            _check_axis(el, name, where)
        _check_origins(el, f"joint {name!r}", where)
        mimic_el = el.find("mimic")
        mimic = mimic_el.get("joint") if mimic_el is not None else None
        info[name] = UrdfJointInfo(name, jtype, parent, child, mimic)

    twice_child = sorted(n for n, c in Counter(children).items() if c > 1)
    if twice_child:
        raise UrdfStructureError(
            f"link(s) {twice_child} are the child of more than one joint {where}; "
            "a URDF describes a tree"
        )
    roots = [n for n in links if n not in set(children)]
    if len(roots) != 1:
        raise UrdfStructureError(
            f"{len(roots)} root links {roots} {where}; a URDF tree has exactly one root link "
            "(every other link is the child of one joint)"
        )
    return info


def _check_limits(el: ET.Element, name: str, jtype: str, where: str) -> None:
    limit = el.find("limit")
    if limit is None:
        raise UrdfStructureError(
            f"{jtype} joint {name!r} has no <limit> {where}; add "
            '<limit lower="..." upper="..." effort="..." velocity="..."/> with lower < upper'
        )
    lower = _float_attr(limit, "lower", 0.0)
    upper = _float_attr(limit, "upper", 0.0)
    if lower is None or upper is None or not (math.isfinite(lower) and math.isfinite(upper)):
        raise UrdfStructureError(
            f"{jtype} joint {name!r} has non-numeric or non-finite limits "
            f"lower={limit.get('lower')!r}, upper={limit.get('upper')!r} {where}; "
            "limits must be finite numbers with lower < upper"
        )
    if not lower < upper:
        raise UrdfStructureError(
            f"{jtype} joint {name!r} has lower={lower} >= upper={upper} {where} (a missing "
            "attribute reads as 0); limits must satisfy lower < upper"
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


def _check_axis(el: ET.Element, name: str, where: str) -> None:
    axis_el = el.find("axis")
    if axis_el is None:
        return  # URDF default axis (1, 0, 0)
    raw = axis_el.get("xyz", "1 0 0")
    try:
        axis = [float(v) for v in raw.split()]
    except ValueError:
        axis = []
    if len(axis) != 3 or not all(math.isfinite(v) for v in axis):
        raise UrdfStructureError(
            f"joint {name!r} has axis xyz={raw!r} {where}; an axis is three finite numbers"
        )
    if math.sqrt(sum(v * v for v in axis)) < 1e-9:
        raise UrdfStructureError(
            f"joint {name!r} has a zero axis xyz={raw!r} {where}; the axis must be non-zero"
        )


def yourdfpy_errors(path: Path) -> list[str]:
    """Return the problems yourdfpy's strict validation finds in a URDF file.

    Args:
        path: Path to a URDF file that :func:`check_urdf` accepted.

    Returns:
        One message per problem; empty when yourdfpy finds none.
    """
    import yourdfpy  # imported here: only this check needs it

    try:
        urdf = yourdfpy.URDF.load(
            str(path), build_scene_graph=False, load_meshes=False, load_collision_meshes=False
        )
    except Exception as e:  # yourdfpy raises many kinds; all mean "cannot read"
        return [f"yourdfpy cannot read it: {e}"]
    urdf.validate()
    return [str(err) for err in urdf.errors]
