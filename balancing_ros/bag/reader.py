"""Reading the project's bags: messages (raw and decoded) and the runs they hold."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rosbags.rosbag2 import Reader

from balancing_ros.bag.types import GENERATION_TYPE, PROJECT_TYPES, RESULT_TYPE, typestore
from balancing_ros.bag.writer import RUN_ID_KEY, custom_data


class BagError(Exception):
    """A path is not a readable bag of the project's topics."""


@dataclass(frozen=True)
class BagMessage:
    topic: str
    msgtype: str
    timestamp: int
    data: bytes
    msg: Any  # a rosbags message object


@dataclass
class Run:
    """One run's messages from a bag, decoded (rosbags message objects)."""

    run_id: str
    generations: list[Any] = field(default_factory=list)
    result: Any | None = None

    @property
    def last(self) -> Any:
        """The result, or the last generation report of a run without one."""
        return self.result or (self.generations[-1] if self.generations else None)


def read_bag(path: Path | str, topics: Iterable[str] | None = None) -> list[BagMessage]:
    """Every message of the project's topics in a bag, in time order, raw and decoded.

    Raises BagError for a missing path, something that is not a rosbag2 bag, a truncated or
    corrupt bag, a bag without any of the project's topics, or requested topics it lacks.
    """
    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: no such bag")
    store = typestore()
    try:
        with Reader(path) as reader:
            found = {c.topic: c.msgtype for c in reader.connections}
            ours = [c for c in reader.connections if c.msgtype in PROJECT_TYPES]
            if not ours:
                listed = ", ".join(f"{t} ({m})" for t, m in sorted(found.items())) or "none"
                raise BagError(f"{path}: holds none of balancing_ros's topics (topics: {listed})")
            if topics is not None:
                wanted = set(topics)
                missing = wanted - {c.topic for c in ours}
                if missing:
                    raise BagError(
                        f"{path}: no such topic of balancing_ros: {', '.join(sorted(missing))}"
                    )
                ours = [c for c in ours if c.topic in wanted]
            return [
                BagMessage(
                    c.topic, c.msgtype, stamp, bytes(data), store.deserialize_cdr(data, c.msgtype)
                )
                for c, stamp, data in reader.messages(connections=ours)
            ]
    except BagError:
        raise
    except Exception as exc:  # rosbags, sqlite and decoding errors all mean an unreadable bag
        raise BagError(
            f"{path}: not a readable rosbag2 bag ({type(exc).__name__}: {exc})"
        ) from None


def runs_of(messages: Iterable[BagMessage]) -> list[Run]:
    """Group decoded messages by run id, in the order the runs first appear."""
    runs: dict[str, Run] = {}
    for message in messages:
        run = runs.setdefault(message.msg.run_id, Run(message.msg.run_id))
        if message.msgtype == GENERATION_TYPE:
            run.generations.append(message.msg)
        elif message.msgtype == RESULT_TYPE:
            run.result = message.msg
    return list(runs.values())


def read_runs(path: Path | str) -> list[Run]:
    return runs_of(read_bag(path))


def run_id_of(path: Path | str) -> str | None:
    """The run id the recorder stored in a bag's metadata (None for other bags)."""
    return custom_data(Path(path)).get(RUN_ID_KEY)


def list_bags(folder: Path | str) -> list[Path]:
    """The bag folders (with a ``metadata.yaml``) directly inside a folder, by name."""
    return sorted(p for p in Path(folder).iterdir() if (p / "metadata.yaml").is_file())


def list_runs(folder: Path | str) -> list[tuple[Path, str]]:
    """The recorder's bags in a folder with their run ids (other bags are left out)."""
    return [(bag, run_id) for bag in list_bags(folder) if (run_id := run_id_of(bag)) is not None]
