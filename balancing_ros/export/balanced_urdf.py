"""A run's URDF with its design built in, written by inserting elements into the original text.

Everything of the original (links, joints, limits, meshes, comments, layout) stays byte for
byte; the new elements go in one block before the closing ``</robot>``, so a diff of the two
files shows only them:

- each counterweight: a link ``<name>_counterweight`` on its link by a fixed joint
  ``<name>_counterweight_joint`` at its position, with an ``<inertial>`` holding its mass as the
  point mass the optimisation used (zero inertia about its centre) and a ``<visual>`` and
  ``<collision>`` sphere of that mass at ``density`` (kg/m^3, steel by default); a massless one
  has no geometry;
- the run's payload (a setting of the run, not of the design; only when its mass is not zero):
  a link ``payload`` (numbered when taken) on its frame's link, a point mass without geometry,
  so the file alone gives the loads the run optimised;
- each spring's two ends: frames (links without inertia, fixed joints) ``<spring>_end_a`` and
  ``<spring>_end_b`` on their links. URDF has no element for a spring between two links: the
  springs themselves (k, l0, F0, length limits, maximum force, their two frames) go in a YAML
  file beside the URDF (``springs_yaml``).
"""

from __future__ import annotations

import math
import os
import re
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from balancing_ros.export import STEEL_DENSITY
from balancing_ros.models import BalancingModel, ModelInputError
from balancing_ros.models.urdf import UrdfModel
from balancing_ros.models.urdf_check import check_urdf, parse_without_dtd
from balancing_ros.service.refusals import ErrorCode

SPRINGS_SUFFIX = ".springs.yaml"
EQUIVALENT = "urdf_equivalent"
"""The method of a model with a URDF: the ``urdf`` model with the same designs and loads."""
_CLOSING = re.compile(r"</robot\s*>")
_COMMENT = re.compile(r"<!--.*?-->|<!\[CDATA\[.*?\]\]>", re.S)


class ExportError(Exception):
    """A balanced URDF that cannot be made or written; ``code`` says why (ErrorCode)."""

    def __init__(self, message: str, code: ErrorCode = ErrorCode.INVALID_REQUEST) -> None:
        super().__init__(message)
        self.code = ErrorCode(code)


class NoDescription(ExportError):
    """The model has no URDF to write a design into (a model of equations, not of a file)."""


@dataclass(frozen=True)
class SpringEnds:
    """One spring of a design: k (N/m), l0 (m), F0 (N), its ends (link, xyz in the link's
    frame, m), its length limits (m, or None) and maximum force (N, or None)."""

    name: str
    stiffness: float
    free_length: float
    initial_tension: float
    link_a: str
    xyz_a: tuple[float, float, float]
    link_b: str
    xyz_b: tuple[float, float, float]
    length_limits: tuple[float, float] | None = None
    max_force: float | None = None

    @property
    def frames(self) -> tuple[str, str]:
        return f"{self.name}_end_a", f"{self.name}_end_b"

    def tension(self, length: np.ndarray) -> np.ndarray:
        """Tension (N) at lengths (m): F0 + k (L - l0) while L >= l0, zero (slack) below."""
        extended = length >= self.free_length
        force = self.initial_tension + self.stiffness * (length - self.free_length)
        return np.where(extended, force, 0.0)


@dataclass(frozen=True)
class BalancedDescription:
    """The balanced URDF (XML text), the springs' YAML ("" without springs) and the names of
    the added links."""

    urdf: str
    springs_yaml: str
    counterweight_links: tuple[str, ...]
    spring_frames: tuple[str, ...]
    root_link: str


def sphere_radius(mass: float, density: float) -> float:
    """Radius (m) of a sphere of ``mass`` kg at ``density`` kg/m^3."""
    return float((3.0 * mass / (4.0 * math.pi * density)) ** (1.0 / 3.0))


def _num(value: float) -> str:
    """A float as the shortest text that reads back as the same double."""
    text = repr(float(value))
    return "0" if text in ("0.0", "-0.0") else text.removesuffix(".0")


def _xyz(values: Sequence[float]) -> str:
    return " ".join(_num(v) for v in values)


def spring_from_values(values: Mapping[str, Any], record: object = None) -> SpringEnds:
    """A SpringEnds from one entry of ``spring_values(design)`` (name, stiffness, free_length,
    initial_tension, link_a, xyz_a, link_b, xyz_b; length_limits and max_force taken from the
    entry or from the model's spring ``record``); ExportError naming a missing key."""
    needed = ("name", "stiffness", "free_length", "initial_tension")
    needed_ends = ("link_a", "xyz_a", "link_b", "xyz_b")
    missing = [key for key in (*needed, *needed_ends) if key not in values]
    if missing:
        raise ExportError(f"spring values lack {', '.join(missing)}: {dict(values)!r}")

    def optional(key: str) -> Any:
        value = values.get(key, getattr(record, key, None))
        return None if value is None or (np.ndim(value) and len(value) == 0) else value

    limits, max_force = optional("length_limits"), optional("max_force")
    try:
        spring = SpringEnds(
            name=str(values["name"]),
            stiffness=float(values["stiffness"]),
            free_length=float(values["free_length"]),
            initial_tension=float(values["initial_tension"]),
            link_a=str(values["link_a"]),
            xyz_a=_triple(values["xyz_a"]),
            link_b=str(values["link_b"]),
            xyz_b=_triple(values["xyz_b"]),
            length_limits=None if limits is None else (float(limits[0]), float(limits[1])),
            max_force=None if max_force is None or float(max_force) == 0 else float(max_force),
        )
    except (TypeError, ValueError, IndexError) as exc:
        raise ExportError(f"spring values cannot be read: {exc}: {dict(values)!r}") from None
    numbers = [spring.stiffness, spring.free_length, spring.initial_tension, *spring.xyz_a]
    if not all(math.isfinite(v) for v in [*numbers, *spring.xyz_b]):
        raise ExportError(f"spring {spring.name!r}: its values must be finite")
    return spring


def _triple(values: Any) -> tuple[float, float, float]:
    a, b, c = (float(v) for v in values)
    return (a, b, c)


def model_springs(model: BalancingModel, design: np.ndarray) -> list[SpringEnds]:
    """The springs of a model with springs (``spring_values``), [] for one without."""
    values = getattr(model, "spring_values", None)
    if values is None:
        return []
    records = {str(getattr(r, "name", "")): r for r in getattr(model, "springs", ())}
    return [spring_from_values(v, records.get(str(v.get("name")))) for v in values(design)]


def _insertion_point(text: str) -> int:
    """Index of the closing ``</robot>`` (outside comments and CDATA)."""
    hidden = [m.span() for m in _COMMENT.finditer(text)]
    closings = [
        m.start() for m in _CLOSING.finditer(text) if not any(a <= m.start() < b for a, b in hidden)
    ]
    if not closings:
        raise ExportError("the URDF has no closing </robot> tag")
    return closings[-1]


def _indent(text: str) -> str:
    """The indentation of the first child element of <robot> (two spaces when none)."""
    match = re.search(r"\n([ \t]+)<(link|joint)\b", text)
    return match.group(1) if match else "  "


def _fixed(name: str, parent: str, child: str, xyz: Sequence[float], pad: str) -> list[str]:
    return [
        f'{pad}<joint name="{name}" type="fixed">',
        f'{pad}{pad}<parent link="{parent}"/>',
        f'{pad}{pad}<child link="{child}"/>',
        f'{pad}{pad}<origin xyz="{_xyz(xyz)}" rpy="0 0 0"/>',
        f"{pad}</joint>",
    ]


def _mass_link(name: str, mass: float, density: float, pad: str, shown: bool = True) -> list[str]:
    p2, p3 = pad * 2, pad * 3
    lines = [
        f'{pad}<link name="{name}">',
        f"{p2}<inertial>",
        f'{p3}<origin xyz="0 0 0" rpy="0 0 0"/>',
        f'{p3}<mass value="{_num(mass)}"/>',
        f'{p3}<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>',
        f"{p2}</inertial>",
    ]
    if mass > 0 and shown:
        sphere = f'{p3}<geometry><sphere radius="{_num(sphere_radius(mass, density))}"/></geometry>'
        for tag in ("visual", "collision"):
            lines += [f"{p2}<{tag}>", f'{p3}<origin xyz="0 0 0" rpy="0 0 0"/>', sphere]
            lines.append(f"{p2}</{tag}>")
    return [*lines, f"{pad}</link>"]


def _names(root: Any) -> set[str]:
    return {str(e.get("name")) for e in root if e.tag in ("link", "joint")}


def _link_of_frame(root: Any, frame: str) -> str:
    """The link a frame name stands for: the link itself, or a joint's child link."""
    for element in root:
        if element.tag == "link" and element.get("name") == frame:
            return frame
        if element.tag == "joint" and element.get("name") == frame:
            child = element.find("child")
            if child is not None:
                return str(child.get("link"))
    raise ExportError(f"no link or joint named {frame!r} in the URDF")


def balanced_urdf(
    text: str,
    counterweights: Sequence[Mapping[str, Any]],
    springs: Sequence[SpringEnds] = (),
    payload: tuple[str, float] | None = None,
    density: float = STEEL_DENSITY,
    label: str = "",
) -> BalancedDescription:
    """The URDF ``text`` with the counterweights (``counterweight_values`` entries: name, link,
    xyz (m), mass (kg)), the payload (frame, kg) and the springs' end frames inserted.

    label: a line said in the comment that opens the block (the run, the design). Raises
    ExportError for a name the URDF uses already, an unknown link or a density <= 0.
    """
    if not (math.isfinite(density) and density > 0):
        raise ExportError(f"density must be a finite number > 0 kg/m^3, got {density}")
    root = parse_without_dtd(text)
    tree_root = check_urdf(text).root
    links = {str(e.get("name")) for e in root if e.tag == "link"}
    taken = _names(root)
    pad = _indent(text)
    header = "the balanced design, added to the original above"
    lines = [f"{pad}<!-- {header}{': ' + label if label else ''} -->"]

    def add(name: str) -> str:
        if name in taken:
            raise ExportError(f"the URDF has a link or joint named {name!r} already")
        taken.add(name)
        return name

    cw_links = []
    for w in counterweights:
        name, link, mass = str(w["name"]), str(w["link"]), float(w["mass"])
        if link not in links:
            raise ExportError(f"counterweight {name!r}: no link {link!r} in the URDF")
        child = add(f"{name}_counterweight")
        joint = add(f"{name}_counterweight_joint")
        lines.append(
            f"{pad}<!-- counterweight {name}: {_num(mass)} kg on {link}, a point mass; shown as "
            f"a sphere of that mass at {_num(density)} kg/m^3 -->"
        )
        lines += _fixed(joint, link, child, w["xyz"], pad) + _mass_link(child, mass, density, pad)
        cw_links.append(child)
    if payload is not None and payload[1] > 0:
        frame, mass = payload
        link = _link_of_frame(root, frame)
        name = next(n for k in range(len(taken) + 1) if (n := f"payload_{k}") not in taken)
        name = "payload" if "payload" not in taken else name
        lines.append(
            f"{pad}<!-- the run's payload: {_num(mass)} kg at {frame} (not the design) -->"
        )
        lines += _fixed(add(f"{name}_joint"), link, add(name), (0.0, 0.0, 0.0), pad)
        lines += _mass_link(name, mass, density, pad, shown=False)
    frames = []
    for s in springs:
        lines.append(
            f"{pad}<!-- spring {s.name}: its two ends (the spring is in the springs' YAML) -->"
        )
        for end, link, xyz in zip(s.frames, (s.link_a, s.link_b), (s.xyz_a, s.xyz_b), strict=True):
            if link not in links:
                raise ExportError(f"spring {s.name!r}: no link {link!r} in the URDF")
            add(end)
            lines += _fixed(add(f"{end}_joint"), link, end, xyz, pad)
            lines.append(f'{pad}<link name="{end}"/>')
            frames.append(end)
    at = _insertion_point(text)
    start = text.rfind("\n", 0, at) + 1
    before = text[:start] if not text[start:at].strip() else text[:at] + "\n"
    tail = text[start:] if not text[start:at].strip() else text[at:]
    urdf = before + "\n".join(lines) + "\n" + tail
    return BalancedDescription(
        urdf, springs_yaml(springs, tree_root), tuple(cw_links), tuple(frames), tree_root
    )


def springs_yaml(springs: Sequence[SpringEnds], root_link: str = "") -> str:
    """The springs as YAML text ("" without springs): per spring its frames, links, k, l0, F0,
    length limits and maximum force (null: none)."""
    if not springs:
        return ""
    entries = [
        {
            "name": s.name,
            "frame_a": s.frames[0],
            "frame_b": s.frames[1],
            "link_a": s.link_a,
            "xyz_a": list(s.xyz_a),
            "link_b": s.link_b,
            "xyz_b": list(s.xyz_b),
            "stiffness": s.stiffness,
            "free_length": s.free_length,
            "initial_tension": s.initial_tension,
            "length_limits": None if s.length_limits is None else list(s.length_limits),
            "max_force": s.max_force,
        }
        for s in springs
    ]
    head = (
        "# Springs of the balanced design (URDF has no spring between two links). Each is an\n"
        "# extension spring between frame_a and frame_b (links of the URDF beside this file):\n"
        "# tension F0 + k (L - l0) while its length L >= l0, slack below. Units: stiffness N/m,\n"
        "# free_length m, initial_tension N, xyz m (in the link's frame), length_limits m,\n"
        "# max_force N (null: none).\n"
    )
    body = {"root_link": root_link, "springs": entries} if root_link else {"springs": entries}
    return head + yaml.safe_dump(body, sort_keys=False, default_flow_style=None)


def export_model(model: BalancingModel) -> UrdfModel:
    """The ``urdf`` model whose URDF a design of ``model`` is written into (its
    ``urdf_equivalent``, with the same designs and loads); ExportError for a model without one."""
    equivalent = getattr(model, EQUIVALENT, None)
    if equivalent is None:
        raise NoDescription(f"model {model.name!r} has no URDF to write a design into")
    try:
        out = equivalent()
    except ModelInputError as exc:
        raise ExportError(f"model {model.name!r}: {exc}") from None
    if not isinstance(out, UrdfModel):
        raise ExportError(f"model {model.name!r} gives no urdf model to write a design into")
    return out


def design_vector(model: BalancingModel, design: object) -> np.ndarray:
    """One design as a float array (n_variables,); ExportError for a wrong length or a value
    that is not finite."""
    try:
        x = np.asarray(design, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        raise ExportError(f"the design must be numbers, got {design!r}") from None
    if x.size != model.n_variables:
        raise ExportError(
            f"the design has {x.size} values; model {model.name!r} has {model.n_variables} "
            f"design variables ({', '.join(model.variable_names)})"
        )
    if not np.all(np.isfinite(x)):
        raise ExportError(f"the design must be finite, got {x.tolist()}")
    return x


def describe_design(
    model: BalancingModel, design: object, density: float = STEEL_DENSITY, label: str = ""
) -> BalancedDescription:
    """The balanced URDF and springs' YAML of one design of ``model`` (a ``urdf`` model or one
    with a ``urdf_equivalent``); ExportError when it cannot be made."""
    urdf_model = export_model(model)
    x = design_vector(model, design)
    values = urdf_model.counterweight_values(x)
    springs = model_springs(urdf_model, x)
    mass = float(urdf_model.payload_mass)
    payload = (urdf_model.payload_frame, mass) if mass > 0 else None
    return balanced_urdf(urdf_model.description, values, springs, payload, density, label)


def springs_path(urdf_path: Path) -> Path:
    """``OUT.springs.yaml`` beside ``OUT.urdf``."""
    stem = urdf_path.name.removesuffix(".urdf")
    return urdf_path.with_name(stem + SPRINGS_SUFFIX)


def write_description(description: BalancedDescription, path: Path | str) -> list[Path]:
    """Write the URDF to ``path`` and, with springs, their YAML beside it; each file is written
    to a temporary file in its folder and renamed into place, so a failure leaves no partial
    file. Returns the files written; ExportError (code INVALID_REQUEST) when they cannot be."""
    target = Path(path)
    files = [(target, description.urdf)]
    if description.springs_yaml:
        files.insert(0, (springs_path(target), description.springs_yaml))
    for file, _ in files:
        if file.is_dir():
            raise ExportError(f"cannot write {file}: it is a folder")
    temporaries: list[tuple[str, Path]] = []
    placed: list[Path] = []
    try:
        for file, text in files:
            handle, temporary = tempfile.mkstemp(
                dir=file.parent, prefix=f".{file.name}.", suffix=".tmp"
            )
            temporaries.append((temporary, file))
            with os.fdopen(handle, "w", encoding="utf-8") as out:
                out.write(text)
                out.flush()
                os.fsync(out.fileno())
        for temporary, file in temporaries:
            os.replace(temporary, file)
            placed.append(file)
    except OSError as exc:
        for temporary, _ in temporaries:
            Path(temporary).unlink(missing_ok=True)
        for file in placed:  # the YAML of a URDF that could not be placed
            file.unlink(missing_ok=True)
        raise ExportError(f"cannot write {target}: {exc.strerror or exc}") from None
    return [file for file, _ in reversed(files)]
