"""The ``urdf`` model's registry entry: its ``urdf.*`` settings (``docs/urdf_model.md``).

Kept apart from ``urdf.py`` so that the registry needs no Pinocchio until a URDF model is built.
"""

from __future__ import annotations

from balancing_ros.models.base import BalancingModel
from balancing_ros.models.spec import ModelSpec, Setting, Values
from balancing_ros.models.urdf_check import DEFAULT_MAX_FILE_BYTES
from balancing_ros.models.urdf_inputs import UrdfInputError, settings_from_parameters


def _ready(values: Values) -> bool:
    """A model can be built once the URDF is given (a file or its text, e.g. from a topic)."""
    return bool(values.get("file")) or bool(values.get("description"))


_SOURCES = ("file", "description", "description_topic")
_MAX_FILE_BYTES_LIMIT = 1_000_000_000


def _check(values: Values) -> None:
    limit = values.get("max_file_bytes", DEFAULT_MAX_FILE_BYTES)
    if not 1 <= limit <= _MAX_FILE_BYTES_LIMIT:
        raise UrdfInputError(
            f"urdf.max_file_bytes must lie in [1, {_MAX_FILE_BYTES_LIMIT}], got {limit}"
        )
    given = [f"urdf.{key}" for key in _SOURCES if values.get(key)]
    if len(given) > 1:
        raise UrdfInputError(
            f"{' and '.join(given)} are set: give only one of urdf.file, urdf.description and "
            "urdf.description_topic"
        )


def _construct(**kwargs: object) -> BalancingModel:
    from balancing_ros.models.urdf import UrdfModel  # Pinocchio is imported when first needed

    return UrdfModel(**kwargs)  # type: ignore[arg-type]


def _build(case: int, values: Values) -> BalancingModel:
    flat = {k: v for k, v in values.items() if k != "description_topic"}
    for key in ("file", "description"):
        if not flat[key]:
            flat[key] = None
    return _construct(**settings_from_parameters(flat))


def _strings(name: str, description: str) -> Setting:
    return Setting(name, "string_array", [], description)


def _doubles(name: str, description: str, default: list[float] | None = None) -> Setting:
    return Setting(name, "double_array", default or [], description)


SPEC = ModelSpec(
    name="urdf",
    summary="counterweight and spring balancing of any serial arm given as URDF (Pinocchio)",
    construct=_construct,
    build=_build,
    cases=(0,),
    case_aliases={1: 0},  # as the puma560 model's
    ready=_ready,
    check=_check,
    topic_setting=("description_topic", "description"),
    settings=(
        Setting("file", "string", "", "URDF file path (relative: from the working directory)"),
        Setting("description", "string", "", "URDF XML instead of a file (exactly one of them)"),
        Setting(
            "description_topic",
            "string",
            "",
            "std_msgs/String topic (transient local) whose URDF fills description, e.g. "
            "/robot_description of robot_state_publisher; empty: none",
        ),
        Setting(
            "max_file_bytes",
            "integer",
            DEFAULT_MAX_FILE_BYTES,
            "largest URDF accepted (file, description or topic message), bytes",
        ),
        _strings("balanced_joints", "revolute joints to balance, in objective order"),
        _strings("held_joints", "other movable joints given a position (default 0)"),
        _doubles("held_positions", "positions of held_joints, rad or m"),
        _strings("counterweight_names", "one name per counterweight (default cw1, cw2, ...)"),
        _strings("counterweight_links", "the link each counterweight is mounted on"),
        _doubles("counterweight_origins", "3 per counterweight: its line's origin, m, link frame"),
        _doubles("counterweight_directions", "3 per counterweight: its line's direction"),
        _doubles("counterweight_position_bounds", "2 per counterweight: min, max along it, m"),
        _doubles("counterweight_mass_bounds", "2 per counterweight: min >= 0, max mass, kg"),
        _strings("spring_names", "one name per spring (default s1, s2, ...)"),
        _strings("spring_links_a", "link of each spring's end A (the root link: the fixed base)"),
        _strings("spring_links_b", "link of each spring's end B"),
        _doubles("spring_origins_a", "3 per spring: end A's line origin, m, link A's frame"),
        _doubles("spring_directions_a", "3 per spring: end A's line direction (empty: x axis)"),
        _doubles("spring_position_bounds_a", "2 per spring: min, max of end A along it, m"),
        _doubles("spring_origins_b", "3 per spring: end B's line origin, m, link B's frame"),
        _doubles("spring_directions_b", "3 per spring: end B's line direction (empty: x axis)"),
        _doubles("spring_position_bounds_b", "2 per spring: min, max of end B along it, m"),
        _doubles("spring_stiffness_bounds", "2 per spring: min >= 0, max stiffness k, N/m"),
        _doubles("spring_free_length_bounds", "2 per spring: free length l0, m (empty: 0)"),
        _doubles("spring_initial_tension_bounds", "2 per spring: initial tension F0, N (0)"),
        _doubles("spring_length_limits", "2 per spring: L_min, L_max over the grid, m (none)"),
        _doubles("spring_max_force", "1 per spring: F_max, N (0 or empty: none)"),
        Setting("payload_mass", "double", 0.0, "payload point mass at payload_frame, kg", low=0.0),
        Setting("payload_frame", "string", "", "frame of the payload"),
        _doubles(
            "payload_mass_range",
            "min, max payload at payload_frame, kg: the worst of both ends (payload_mass 0; "
            "empty: payload_mass alone)",
        ),
        Setting(
            "step_deg",
            "double",
            20.0,
            "grid step of the balanced joints, degrees",
            low=0.01,
            high=360.0,
        ),
        _doubles("lower_deg", "per balanced joint, degrees (empty: the URDF's limits)"),
        _doubles("upper_deg", "per balanced joint, degrees (empty: the URDF's limits)"),
        _doubles("max_speed", "per balanced joint, rad/s (empty: 0, statics)"),
        _doubles("max_acceleration", "per balanced joint, rad/s^2 (empty: 0, statics)"),
        Setting("profile", "string", "trapezoidal", "'trapezoidal' or 'trapezoidal_phases'"),
        Setting("reaction_forces", "bool", False, "also minimise max |joint force| per joint"),
        _strings(
            "objectives",
            "objectives, each at most once, of torque, force, added_mass, added_inertia, "
            "spring_force, effort_fraction (empty: torque, and force with reaction_forces)",
        ),
        Setting(
            "max_added_mass", "double", 0.0, "counterweights' total mass, kg (0: none)", low=0.0
        ),
        _doubles("max_added_inertia", "per balanced joint: added M_kk, kg m^2 (empty: none)"),
        Setting(
            "max_effort_fraction",
            "double",
            0.0,
            "max |torque| / URDF effort limit per joint (0: none)",
            low=0.0,
        ),
        _doubles("gravity", "m/s^2 in the URDF's root frame", [0.0, 0.0, -9.81]),
    ),
)
"""The registry's entry: the ``urdf.*`` settings (``docs/urdf_model.md``)."""
