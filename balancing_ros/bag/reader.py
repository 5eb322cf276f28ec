"""Reading the project's bags: messages (raw and decoded) and the runs they hold.

A bag is a rosbag2 folder (with its ``metadata.yaml``) or one MCAP storage file. An MCAP file cut
short (its end is missing) gives the messages before the cut, with a ``TruncatedBag`` warning
that says how many were read; one cut before its first message is a ``BagError``.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from rosbags.rosbag2 import Reader

from balancing_ros.bag.journal import SUFFIX
from balancing_ros.bag.mcap_scan import McapScanError, Scan, scan_mcap
from balancing_ros.bag.types import (
    DISPLAY_TYPES,
    GENERATION_TYPE,
    PROJECT_TYPES,
    RESULT_TYPE,
    typestore,
)
from balancing_ros.bag.writer import RUN_ID_KEY, custom_data


class BagError(Exception):
    """A path is not a readable bag of the project's topics."""


class TruncatedBag(UserWarning):
    """An MCAP file cut short: only the messages before the cut were read."""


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
    """Every message of the project's topics in a bag, in time order, raw and decoded (the
    reports and results, and the displays of a run's best design: ``DISPLAY_TYPES``).

    ``path``: a bag folder or an MCAP file. Raises BagError for a missing path, a folder without
    ``metadata.yaml`` (the message says how to get it back), something that is not a rosbag2
    bag, a corrupt bag or an MCAP file cut before its first message, a bag without any of the
    project's topics, or requested topics it lacks. An MCAP file cut short gives the messages
    before the cut and a ``TruncatedBag`` warning with their number.
    """
    path = Path(path)
    if not path.exists():
        raise BagError(f"{path}: no such bag")
    if path.is_file() and path.suffix == ".mcap":
        return _scanned(path, [path], topics)
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        raise BagError(_no_metadata(path))
    store = typestore()
    try:
        with Reader(path) as reader:
            ours = _ours(path, {c.topic: c.msgtype for c in reader.connections}, topics)
            connections = [c for c in reader.connections if c.topic in ours]
            return [
                BagMessage(
                    c.topic, c.msgtype, stamp, bytes(data), store.deserialize_cdr(data, c.msgtype)
                )
                for c, stamp, data in reader.messages(connections=connections)
            ]
    except BagError:
        raise
    except Exception as exc:  # rosbags, sqlite and decoding errors all mean an unreadable bag
        reason = f"{type(exc).__name__}: {exc}"
        files = _mcap_files(path)
        if files:
            return _scanned(path, files, topics, reason)
        raise BagError(f"{path}: not a readable rosbag2 bag ({reason})") from None


def _ours(path: Path, found: dict[str, str], topics: Iterable[str] | None) -> dict[str, str]:
    """The project's topics of a bag (topic -> type), those of ``topics`` when given; the
    displays count only beside the reports or results."""
    ours = {t: m for t, m in found.items() if m in PROJECT_TYPES + DISPLAY_TYPES}
    if not set(ours.values()) & set(PROJECT_TYPES):
        listed = ", ".join(f"{t} ({m})" for t, m in sorted(found.items())) or "none"
        raise BagError(f"{path}: holds none of balancing_ros's topics (topics: {listed})")
    if topics is not None:
        wanted = set(topics)
        missing = wanted - set(ours)
        if missing:
            raise BagError(f"{path}: no such topic of balancing_ros: {', '.join(sorted(missing))}")
        ours = {t: m for t, m in ours.items() if t in wanted}
    return ours


def _no_metadata(path: Path) -> str:
    """Why a folder is not a bag, and what to do about it."""
    text = f"{path}: not a readable rosbag2 bag: {path / 'metadata.yaml'} is missing"
    journal = path.with_name(path.name + SUFFIX)
    if journal.is_file():
        return text + (
            f"; the recording's journal {journal} is beside it: "
            f"'balancing-recorder --recover {journal}' makes the bag"
        )
    files = sorted(path.glob("*.mcap"))
    if files:
        return text + (
            f"; give the storage file itself (balancing-report {files[0]}) to read its messages, "
            f"or rebuild the metadata with 'ros2 bag reindex {path}'"
        )
    return text + " and the folder holds no MCAP storage file to read instead"


def _mcap_files(path: Path) -> list[Path]:
    """The MCAP storage files a bag folder's metadata names ([] for other storage)."""
    try:
        meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        names = [str(n) for n in meta.get("relative_file_paths") or []]
    except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError):
        return []
    files = [path / n for n in names if n.endswith(".mcap")]
    return files if files and len(files) == len(names) and all(f.is_file() for f in files) else []


def _scanned(
    path: Path, files: list[Path], topics: Iterable[str] | None, reason: str = ""
) -> list[BagMessage]:
    """The messages of MCAP files read record by record (``mcap_scan``); warns when cut."""
    scans: list[tuple[Path, Scan]] = []
    for file in files:
        try:
            scans.append((file, scan_mcap(file)))
        except (OSError, McapScanError) as exc:
            detail = reason or str(exc)
            raise BagError(f"{path}: not a readable rosbag2 bag ({file.name}: {detail})") from None
    found = {topic: kind for _, scan in scans for topic, kind in scan.channels.values()}
    cut = [(file, scan) for file, scan in scans if not scan.complete]
    if reason and not cut:  # whole files that rosbags refused: not a cut, a corrupt bag
        raise BagError(f"{path}: not a readable rosbag2 bag ({reason})")
    if cut and not any(scan.messages for _, scan in scans):
        file, scan = cut[0]
        raise BagError(
            f"{path}: cannot be read: {file.name} is cut short ({scan.stopped}) before its first "
            "complete message"
        )
    ours = _ours(path, found, topics)
    store = typestore()
    messages = []
    try:
        for _, scan in scans:
            for channel, stamp, data in scan.messages:
                topic, kind = scan.channels.get(channel, ("", ""))
                if topic in ours:
                    msg = store.deserialize_cdr(data, kind)
                    messages.append(BagMessage(topic, kind, stamp, data, msg))
    except Exception as exc:  # a message that does not decode: the bag is corrupt, not cut
        raise BagError(
            f"{path}: not a readable rosbag2 bag ({type(exc).__name__}: {exc})"
        ) from None
    messages.sort(key=lambda m: m.timestamp)
    if cut:
        names = ", ".join(f"{file.name} ({scan.stopped})" for file, scan in cut)
        read = sum(len(scan.messages) for _, scan in scans)
        warnings.warn(
            TruncatedBag(
                f"{path}: the MCAP file is truncated: {names}; read the {read} complete "
                f"messages before the cut ({len(messages)} of balancing_ros's topics)"
            ),
            stacklevel=3,
        )
    return messages


def runs_of(messages: Iterable[BagMessage]) -> list[Run]:
    """Group decoded reports and results by run id, in the order the runs first appear."""
    runs: dict[str, Run] = {}
    for message in messages:
        if message.msgtype not in PROJECT_TYPES:
            continue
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
