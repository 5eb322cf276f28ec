"""A URDF checked before Pinocchio parses it: read safely, a tree, physical inertials (no ROS).

Pinocchio's parser is handed only text that passes here: it overflows its stack on a loop of
joints and fails with an index error on a link with two parents, and it takes impossible
inertials (a negative or NaN mass, a NaN inertia) without a word.

- ``read_urdf``: the text given, or a regular file, below a size limit; a file is opened
  without blocking (a FIFO or a device is refused), and at most limit + 1 bytes are read;
- ``check_urdf``: well-formed XML without a DTD (so no entity can expand), a ``<robot>`` whose
  links and joints form one tree (no loop, one parent per link, one root link, every joint's
  links present, names unique), and physical inertials: mass in (0, ``MAX_MASS``] kg (or 0 with
  a zero inertia: a massless link), an inertia that is finite, positive semidefinite (a point
  mass has a zero one) and obeys the triangle inequality, a finite origin.
"""

from __future__ import annotations

import os
import stat
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass
from xml.parsers import expat

import numpy as np

from balancing_ros.models.urdf_inputs import UrdfInputError

DEFAULT_MAX_FILE_BYTES = 4_000_000
"""Largest URDF accepted (file, description or message), bytes: the setting
``urdf.max_file_bytes``'s default."""

MAX_MASS = 1e6
"""Largest link mass accepted, kg."""

JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
"""The joint types of the URDF format."""

_INERTIA_RTOL = 1e-9  # of the largest principal moment: rounding in the URDF's digits
_INERTIA_ATOL = 1e-15  # kg m^2: below any real body


@dataclass(frozen=True)
class UrdfTree:
    """What the check found: the root link and each joint's type (document order)."""

    root: str
    joint_types: dict[str, str]


def read_urdf(
    file: str | None, description: str | None, max_bytes: int = DEFAULT_MAX_FILE_BYTES
) -> str:
    """The URDF text from a file path or from the XML itself (exactly one must be given), at
    most ``max_bytes`` bytes; raises UrdfInputError."""
    if bool(file) == bool(description):
        raise UrdfInputError("give exactly one of file (a URDF path) and description (URDF XML)")
    if not isinstance(max_bytes, int) or isinstance(max_bytes, bool) or max_bytes < 1:
        raise UrdfInputError(f"max_file_bytes must be a positive integer, got {max_bytes!r}")
    if description:
        check_size(str(description), max_bytes)
        return str(description)
    return read_urdf_file(str(file), max_bytes)


def read_urdf_file(path: str, max_bytes: int = DEFAULT_MAX_FILE_BYTES) -> str:
    """The text of a URDF file; raises UrdfInputError unless it is a regular file of at most
    ``max_bytes`` bytes in UTF-8. Opened non-blocking, so a FIFO cannot hold the caller."""
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise UrdfInputError(f"URDF file {path!r} does not exist") from None
    except OSError as exc:
        raise UrdfInputError(f"URDF file {path!r} cannot be read: {exc}") from None
    _check_regular(path, info.st_mode, info.st_size, max_bytes)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as exc:
        raise UrdfInputError(f"URDF file {path!r} cannot be read: {exc}") from None
    try:
        opened = os.fstat(fd)  # the file opened, should the path have changed since
        _check_regular(path, opened.st_mode, opened.st_size, max_bytes)
        chunks, size = [], 0
        while size <= max_bytes:
            chunk = os.read(fd, max_bytes + 1 - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise UrdfInputError(f"URDF file {path!r} cannot be read: {exc}") from None
    finally:
        os.close(fd)
    data = b"".join(chunks)
    if len(data) > max_bytes:
        raise UrdfInputError(f"URDF file {path!r} grew above the limit of {max_bytes} bytes")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise UrdfInputError(f"URDF file {path!r} is not UTF-8 text: {exc}") from None


def _check_regular(path: str, mode: int, size: int, max_bytes: int) -> None:
    if not stat.S_ISREG(mode):
        kind = (
            "a FIFO"
            if stat.S_ISFIFO(mode)
            else "a device"
            if stat.S_ISCHR(mode) or stat.S_ISBLK(mode)
            else "a directory"
            if stat.S_ISDIR(mode)
            else "a socket"
            if stat.S_ISSOCK(mode)
            else "not a regular file"
        )
        raise UrdfInputError(f"URDF file {path!r} is {kind}; give a regular file")
    if size > max_bytes:
        raise UrdfInputError(
            f"URDF file {path!r} has {size} bytes, above the limit of {max_bytes} "
            "(urdf.max_file_bytes)"
        )


def check_size(xml: str, max_bytes: int = DEFAULT_MAX_FILE_BYTES) -> None:
    """Raise UrdfInputError when URDF text has more than ``max_bytes`` bytes in UTF-8."""
    size = len(xml) if len(xml) * 4 <= max_bytes else len(xml.encode("utf-8", "replace"))
    if size > max_bytes:
        raise UrdfInputError(
            f"the URDF has {size} bytes, above the limit of {max_bytes} (urdf.max_file_bytes)"
        )


def parse_without_dtd(xml: str) -> ElementTree.Element:
    """The XML's root element; raises UrdfInputError for malformed XML or any DTD (a
    ``<!DOCTYPE``, hence no entity declaration and no entity to expand)."""
    builder = ElementTree.TreeBuilder()
    parser = expat.ParserCreate()

    def refuse_dtd(*_: object) -> None:
        raise UrdfInputError("the URDF has a DTD (<!DOCTYPE ...>); URDF needs none, remove it")

    parser.StartDoctypeDeclHandler = refuse_dtd
    parser.EntityDeclHandler = refuse_dtd
    parser.StartElementHandler = builder.start
    parser.EndElementHandler = lambda tag: builder.end(tag)
    try:
        parser.Parse(xml, True)
    except expat.ExpatError as exc:
        raise UrdfInputError(f"the URDF is not well-formed XML: {exc}") from None
    return builder.close()


def check_urdf(xml: str) -> UrdfTree:
    """Check URDF text (see the module's docstring); raises UrdfInputError naming the link or
    joint at fault."""
    robot = parse_without_dtd(xml)
    if robot.tag != "robot":
        raise UrdfInputError(f"the URDF's root element must be <robot>, got <{robot.tag}>")
    links = _unique_names(robot.findall("link"), "link")
    if not links:
        raise UrdfInputError("the URDF has no <link>")
    joint_types: dict[str, str] = {}
    parents: dict[str, list[str]] = {link: [] for link in links}  # joints naming it the child
    children: dict[str, list[str]] = {link: [] for link in links}
    for name, joint in _unique_names(robot.findall("joint"), "joint").items():
        kind = joint.get("type", "")
        if kind not in JOINT_TYPES:
            raise UrdfInputError(
                f"joint {name!r} has type {kind!r}; URDF joints are {', '.join(JOINT_TYPES)}"
            )
        parent, child = (_joint_link(joint, name, end, links) for end in ("parent", "child"))
        if parent == child:
            raise UrdfInputError(f"joint {name!r} joins link {child!r} to itself (a loop)")
        joint_types[name] = kind
        parents[child].append(name)
        children[parent].append(child)
    loop = _loop(children)
    if loop:
        raise UrdfInputError(f"the joints form a loop: {' -> '.join(loop)} (a URDF is a tree)")
    for link, joints in parents.items():
        if len(joints) > 1:
            raise UrdfInputError(
                f"link {link!r} has {len(joints)} parents: joints {', '.join(map(repr, joints))} "
                "name it as their child (a URDF is a tree)"
            )
    roots = [link for link, joints in parents.items() if not joints]
    if len(roots) != 1:  # no loop and one parent each: a forest, a tree with one root
        raise UrdfInputError(
            "the URDF must have one root link (a link no joint has as its child), got "
            f"{len(roots)}: {', '.join(roots)}"
        )
    for name, element in links.items():
        _check_inertial(name, element)
    return UrdfTree(roots[0], joint_types)


def _loop(children: dict[str, list[str]]) -> list[str]:
    """The links of a loop (the first repeated at the end) in a parent -> children graph, or []."""
    state = dict.fromkeys(children, 0)  # 0: not seen, 1: on the path, 2: done
    for start in children:
        if state[start]:
            continue
        path, branches = [start], [iter(children[start])]
        state[start] = 1
        while path:
            child = next(branches[-1], None)
            if child is None:
                state[path.pop()] = 2
                branches.pop()
            elif state[child] == 1:
                return [*path[path.index(child) :], child]
            elif state[child] == 0:
                state[child] = 1
                path.append(child)
                branches.append(iter(children[child]))
    return []


def _unique_names(elements: list[ElementTree.Element], kind: str) -> dict[str, ElementTree.Element]:
    out: dict[str, ElementTree.Element] = {}
    for element in elements:
        name = element.get("name", "")
        if not name:
            raise UrdfInputError(f"a <{kind}> of the URDF has no name")
        if name in out:
            raise UrdfInputError(f"the URDF has two {kind}s named {name!r}")
        out[name] = element
    return out


def _joint_link(
    joint: ElementTree.Element, name: str, end: str, links: dict[str, ElementTree.Element]
) -> str:
    tags = joint.findall(end)
    if len(tags) != 1 or not tags[0].get("link"):
        raise UrdfInputError(f"joint {name!r} needs one <{end} link=...>, got {len(tags)}")
    link = str(tags[0].get("link"))
    if link not in links:
        raise UrdfInputError(f"joint {name!r}: its {end} link {link!r} is not a <link> of the URDF")
    return link


def _numbers(text: str | None, count: int, what: str) -> np.ndarray:
    """``count`` finite numbers from a URDF attribute's text (None: zeros)."""
    if text is None:
        return np.zeros(count)
    wanted = "a finite number" if count == 1 else f"{count} finite numbers"
    try:
        values = np.array([float(v) for v in text.split()])
    except ValueError:
        raise UrdfInputError(f"{what} must be {wanted}, got {text!r}") from None
    if values.shape != (count,) or not np.isfinite(values).all():
        raise UrdfInputError(f"{what} must be {wanted}, got {text!r}")
    return values


def _check_inertial(name: str, link: ElementTree.Element) -> None:
    inertials = link.findall("inertial")
    if len(inertials) > 1:
        raise UrdfInputError(f"link {name!r} has {len(inertials)} <inertial> elements")
    if not inertials:
        return
    inertial = inertials[0]
    origin = inertial.find("origin")
    if origin is not None:
        _numbers(origin.get("xyz"), 3, f"link {name!r}: the inertial origin's xyz")
        _numbers(origin.get("rpy"), 3, f"link {name!r}: the inertial origin's rpy")
    mass_tag = inertial.find("mass")
    mass_text = None if mass_tag is None else mass_tag.get("value")
    if mass_text is None:
        raise UrdfInputError(f"link {name!r}: its <inertial> has no <mass value=...>")
    (mass,) = _numbers(mass_text, 1, f"link {name!r}: the mass")
    tag = inertial.find("inertia")
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    values = [
        _numbers(None if tag is None else tag.get(k), 1, f"link {name!r}: inertia {k}")[0]
        for k in keys
    ]
    if mass == 0 and not any(values):
        return  # a massless link (a frame), as if it had no <inertial>
    if not 0 < mass <= MAX_MASS:
        raise UrdfInputError(
            f"link {name!r}: mass {mass_text} kg is not physical; it must be > 0 and at most "
            f"{MAX_MASS:g} kg (or 0 with a zero inertia, a massless link)"
        )
    ixx, ixy, ixz, iyy, iyz, izz = values
    moments = np.linalg.eigvalsh(np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]))
    tolerance = _INERTIA_RTOL * float(np.abs(moments).max()) + _INERTIA_ATOL
    if moments[0] < -tolerance:
        raise UrdfInputError(
            f"link {name!r}: the inertia is not positive semidefinite (principal moments "
            f"{_moments(moments)} kg m^2)"
        )
    if moments[2] > moments[0] + moments[1] + tolerance:
        raise UrdfInputError(
            f"link {name!r}: the principal moments {_moments(moments)} kg m^2 break the "
            "triangle inequality (the largest must not exceed the sum of the others)"
        )


def _moments(moments: np.ndarray) -> str:
    return ", ".join(f"{m:.6g}" for m in moments)
