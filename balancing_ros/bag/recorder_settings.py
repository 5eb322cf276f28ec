"""The recorder's settings: its parameter table, and the typed settings read from it (no ROS)."""

from __future__ import annotations

import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

from balancing_ros.bag.recording import RecordingSettings
from balancing_ros.bag.writer import STORAGES
from balancing_ros.models.spec import Setting

T = TypeVar("T")
GENERATION_TOPIC = "/balancing_optimizer/generation"
RESULT_TOPIC = "/balancing_optimizer/result"
DISPLAY_TOPICS = (
    "/balancing_optimizer/best_design_markers",
    "/balancing_optimizer/worst_configuration",
    "/balancing_optimizer/worst_configuration_unbalanced",
)

# Every recorder parameter; all are read at start-up only.
RECORDER_SETTINGS = (
    Setting(
        "output_dir", "string", "bags", "Folder for the bags (relative: to the working folder)"
    ),
    Setting("create_output_dir", "bool", False, "Create output_dir when it does not exist"),
    Setting(
        "topics",
        "string_array",
        [GENERATION_TOPIC, RESULT_TOPIC, *DISPLAY_TOPICS],
        "Topics to record; each name ends in 'generation', 'result', 'best_design_markers', "
        "'worst_configuration' or 'worst_configuration_unbalanced'",
    ),
    Setting("storage", "string", "mcap", f"Bag storage: {' or '.join(STORAGES)}"),
    Setting(
        "journal_sync",
        "integer",
        1000,
        "Sync the journal to disk every N messages, and at the end of each run (0: only "
        "then); an operating-system crash loses at most N, a killed recorder none it wrote",
        0,
        1_000_000,
    ),
    Setting(
        "queue_depth",
        "integer",
        100_000,
        "Messages each subscription queues while the recorder is busy",
        1,
        10_000_000,
    ),
    Setting(
        "close_timeout",
        "double",
        5.0,
        "Seconds without a message of a run, after its result, before the reports still "
        "missing are fetched from the optimiser and the bag is closed (DDS repairs a "
        "dropped sample only after the publisher's next heartbeat, a few seconds)",
        0.0,
        3600.0,
    ),
    Setting(
        "idle_timeout",
        "double",
        0.0,
        "Close a run's bag after this many seconds without its messages (0: never)",
        0.0,
        1e6,
    ),
    Setting(
        "fetch_timeout",
        "double",
        10.0,
        "Seconds to wait for each reply of the optimiser's ~/get_reports",
        0.1,
        3600.0,
    ),
    Setting("recover_on_start", "bool", True, "Turn journals left by a killed recorder into bags"),
)


class SettingsError(ValueError):
    """The recorder cannot start with these settings."""


@dataclass(frozen=True)
class RecorderSettings:
    """The recorder's parameters, typed (seconds for the timeouts); defaults as in the table."""

    output_dir: str = "bags"
    create_output_dir: bool = False
    topics: tuple[str, ...] = (GENERATION_TOPIC, RESULT_TOPIC, *DISPLAY_TOPICS)
    storage: str = "mcap"
    journal_sync: int = 1000
    queue_depth: int = 100_000
    close_timeout: float = 5.0
    idle_timeout: float = 0.0
    fetch_timeout: float = 10.0
    recover_on_start: bool = True

    def __post_init__(self) -> None:
        if self.storage not in STORAGES:
            raise SettingsError(f"storage must be {' or '.join(STORAGES)}, not {self.storage!r}")

    @classmethod
    def from_values(cls, values: Mapping[str, object]) -> RecorderSettings:
        """From setting name -> value, each value already of its setting's type."""
        topics = values["topics"]
        if not isinstance(topics, list | tuple):
            raise SettingsError(f"topics must be a list of names, got {topics!r}")
        return cls(
            output_dir=_typed(values, "output_dir", str),
            create_output_dir=_typed(values, "create_output_dir", bool),
            topics=tuple(str(t) for t in topics),
            storage=_typed(values, "storage", str),
            journal_sync=_typed(values, "journal_sync", int),
            queue_depth=_typed(values, "queue_depth", int),
            close_timeout=float(_typed(values, "close_timeout", float)),
            idle_timeout=float(_typed(values, "idle_timeout", float)),
            fetch_timeout=float(_typed(values, "fetch_timeout", float)),
            recover_on_start=_typed(values, "recover_on_start", bool),
        )

    def recording(self, generation_topics: Sequence[str]) -> RecordingSettings:
        """The state machine's settings, for these (resolved) generation topics."""
        return RecordingSettings(
            close_timeout=self.close_timeout,
            idle_timeout=self.idle_timeout,
            fetch_timeout=self.fetch_timeout,
            generation_topics=tuple(generation_topics),
        )


def _typed(values: Mapping[str, object], name: str, kind: type[T]) -> T:
    value = values[name]
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, kind):
        raise SettingsError(f"{name} must be {kind.__name__}, got {value!r}")
    return value


def check_output_dir(path: str, create: bool) -> Path:
    """The output folder, resolved; SettingsError when missing, not a folder or not writable."""
    folder = Path(path).expanduser()
    if create:
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise SettingsError(f"cannot create output_dir {folder}: {exc.strerror}") from None
    if not folder.exists():
        raise SettingsError(
            f"output_dir {folder} does not exist (create it or set create_output_dir:=true)"
        )
    if not folder.is_dir():
        raise SettingsError(f"output_dir {folder} is not a folder")
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise SettingsError(f"output_dir {folder} is not writable: {exc.strerror}") from None
    return folder.resolve()
