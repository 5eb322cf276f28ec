"""One bag per run, written crash-safely: a journal while the run lasts, a rosbag2 bag at its end.

:class:`RunBag` reserves the run's bag name inside the output folder (the run id made safe for a
file name, with ``-1``, ``-2``... when the name is taken; nothing is ever overwritten) and appends
every message to ``<name>.journal``. :func:`finalise` turns a journal into a standard rosbag2 bag
``<name>/`` (messages in time order, the journal's notes as ``custom_data``, written as rosbag2
Jazzy writes bags; built in a hidden folder, synced to disk, then renamed into place) and only
then deletes the journal; the same function makes a killed recorder's journal a
bag again, so a crash at any point loses at most what was never written to the journal.
"""

from __future__ import annotations

import errno
import itertools
import os
import re
import shutil
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Any

import yaml
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin

from balancing_ros.bag.cdr import trim
from balancing_ros.bag.jazzy import JazzyWriter
from balancing_ros.bag.journal import (
    SUFFIX,
    Contents,
    HeaderlessJournal,
    JournalWriter,
    read_journal,
    try_lock,
)
from balancing_ros.bag.types import typestore

STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
RUN_ID_KEY = "balancing_ros.run_id"
# custom_data the recorder writes at the end of a run (values are strings, as rosbag2 keeps them)
MISSING_KEY = "missing_reports"  # reports the run published that the bag lacks
PUBLISHED_KEY = "reports_published"
RECORDED_KEY = "reports_recorded"
RECOVERED_KEY = "reports_recovered"  # fetched from the optimiser after the run
NO_RESULT_KEY = "result_missing"
TOKEN_KEY = "balancing_ros.journal_token"
MAX_NAME = 96
INFINITE_NS = 2**63 - 1  # RMW_DURATION_INFINITE


class JournalInUse(RuntimeError):
    """Another process still writes the journal."""


def safe_name(run_id: str) -> str:
    """A file name for a run id that cannot leave its folder (no ``/``, no leading dots)."""
    name = re.sub(r"[^A-Za-z0-9._-]+", "_", run_id)
    name = re.sub(r"_{2,}", "_", re.sub(r"\.{2,}", "_", name)).strip("._-")
    return name[:MAX_NAME].rstrip("._-") or "run"


def _free_names(folder: Path, name: str, own_journal: bool = False) -> Iterator[str]:
    for index in itertools.count():
        candidate = name if index == 0 else f"{name}-{index}"
        journal_taken = (folder / f"{candidate}{SUFFIX}").exists() and not (
            own_journal and index == 0
        )
        if not (folder / candidate).exists() and not journal_taken:
            yield candidate


def qos_dict(qos: Qos) -> dict:
    """A rosbags QoS profile as plain data (for the journal)."""
    data: dict = {}
    for key, value in qos._asdict().items():
        if isinstance(value, QosTime):
            data[key] = [value.sec, value.nsec]
        elif isinstance(value, Enum):
            data[key] = value.name
        else:
            data[key] = value
    return data


def bag_qos(profile: Any, resolved: bool = False) -> Qos:
    """The rosbags form of an rclpy QoS profile, stored as the topic's offered QoS.

    A publisher's discovered profile is stored as it is; ``resolved`` fills in what rmw offers
    for a profile's system defaults (automatic liveliness, infinite durations), for a topic whose
    publisher is no longer seen.
    """

    def duration(value: Any) -> QosTime:
        nanoseconds = int(value.nanoseconds)
        if resolved and nanoseconds == 0:
            nanoseconds = INFINITE_NS
        sec, nsec = divmod(nanoseconds, 1_000_000_000)
        return QosTime(sec, nsec)

    liveliness = profile.liveliness.name
    if resolved and liveliness == "SYSTEM_DEFAULT":
        liveliness = "AUTOMATIC"
    return Qos(
        history=QosHistory[profile.history.name],
        depth=profile.depth,
        reliability=QosReliability[profile.reliability.name],
        durability=QosDurability[profile.durability.name],
        deadline=duration(profile.deadline),
        lifespan=duration(profile.lifespan),
        liveliness=QosLiveliness[liveliness],
        liveliness_lease_duration=duration(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions,
    )


def qos_from_dict(data: dict) -> Qos:
    kinds = {
        "history": QosHistory,
        "reliability": QosReliability,
        "durability": QosDurability,
        "liveliness": QosLiveliness,
    }
    values: dict[str, Any] = {}
    for key, value in data.items():
        if key in kinds:
            values[key] = kinds[key][value]
        elif isinstance(value, list):
            values[key] = QosTime(*value)
        else:
            values[key] = value
    return Qos(**values)


class RunBag:
    """The recording of one run, durable message by message."""

    def __init__(self, folder: Path, run_id: str, storage: str = "mcap", sync_every: int = 1):
        if storage not in STORAGES:
            raise ValueError(f"storage must be one of {', '.join(STORAGES)}, not {storage!r}")
        self.run_id = run_id
        self.messages = 0
        for name in _free_names(folder, safe_name(run_id)):
            header = {
                "run_id": run_id,
                "name": name,
                "storage": storage,
                "token": uuid.uuid4().hex,
                "created_ns": time.time_ns(),
            }
            try:
                self._journal = JournalWriter(folder / f"{name}{SUFFIX}", header, sync_every)
            except FileExistsError:
                continue
            break
        self.journal_path = self._journal.path
        self.path = folder / name

    def write(self, topic: str, msgtype: str, qos: list[Qos], timestamp: int, data: bytes) -> None:
        """Append one message (CDR bytes as received; trimmed when the bag is built)."""
        conn = self._journal.known_connection(topic, msgtype)
        if conn is None:  # the QoS are converted once per topic, not per message
            conn = self._journal.connection(topic, msgtype, [qos_dict(q) for q in qos])
        self._journal.write(conn, timestamp, data)
        self.messages += 1

    def note(self, **facts: Any) -> None:
        """Facts for the bag's ``custom_data`` (e.g. ``missing_reports=3``)."""
        self._journal.note({key: str(value) for key, value in facts.items()})

    @property
    def closed(self) -> bool:
        """The journal is closed (a bag that failed to build can be built by another close)."""
        return self._journal.closed

    def close(self) -> Path | None:
        """Write the bag and remove the journal; returns the bag's path (None without messages)."""
        self._journal.close()
        path = finalise(self.journal_path).path
        self.path = path or self.path
        return path


@dataclass(frozen=True)
class Finalised:
    journal: Path
    path: Path | None
    messages: int
    torn_bytes: int


def finalise(journal: Path) -> Finalised:
    """Build the bag a journal stands for, then delete the journal.

    Raises JournalInUse while a recorder still writes it, JournalError when it is not a journal.
    A journal without messages (even one killed before its header was whole) is deleted and
    yields no bag.
    """
    fd = try_lock(journal)
    if fd is None:
        raise JournalInUse(f"{journal} is being written by a running recorder")
    try:
        try:
            contents = read_journal(journal)
        except HeaderlessJournal:
            size = journal.stat().st_size
            journal.unlink()
            return Finalised(journal, None, 0, size)
        folder, header = journal.parent, contents.header
        existing = folder / header["name"]
        path: Path | None
        if custom_data(existing).get(TOKEN_KEY) == header["token"]:
            path = existing
        elif contents.messages:
            path = _build(folder, contents)
        else:
            path = None
        journal.unlink()
        _sync(folder)
    finally:
        os.close(fd)
    return Finalised(journal, path, len(contents.messages), contents.torn_bytes)


def _build(folder: Path, contents: Contents) -> Path:
    header = contents.header
    staging = folder / f".{header['name']}.building"
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir()
    try:
        target = next(_free_names(folder, header["name"], own_journal=True))
        built = staging / target
        writer = JazzyWriter(
            built, version=JazzyWriter.VERSION_LATEST, storage_plugin=STORAGES[header["storage"]]
        )
        writer.set_custom_data(RUN_ID_KEY, header["run_id"])
        writer.set_custom_data(TOKEN_KEY, header["token"])
        for key, value in contents.notes.items():
            writer.set_custom_data(str(key), str(value))
        store = typestore()
        with writer:
            conns = {
                c.id: writer.add_connection(
                    c.topic,
                    c.msgtype,
                    typestore=store,
                    offered_qos_profiles=[qos_from_dict(q) for q in c.qos],
                )
                for c in contents.connections.values()
            }
            types = {c.id: c.msgtype for c in contents.connections.values()}
            for message in sorted(contents.messages, key=lambda m: m.timestamp):
                data = trim(message.data, types[message.connection])
                writer.write(conns[message.connection], message.timestamp, data)
        for item in built.iterdir():
            _sync(item)
        _sync(built)
        for name in _free_names(folder, header["name"], own_journal=True):
            try:
                os.rename(built, folder / name)
            except OSError as exc:  # taken since it was chosen: try the next free name
                if exc.errno not in (errno.EEXIST, errno.ENOTEMPTY):
                    raise
                continue
            _sync(folder)
            return folder / name
        raise AssertionError("unreachable: the free names never end")
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def custom_data(bag: Path) -> dict:
    """The ``custom_data`` of a bag's metadata ({} when unreadable or absent)."""
    try:
        meta = yaml.safe_load((bag / "metadata.yaml").read_text())
        return dict(meta["rosbag2_bagfile_information"].get("custom_data") or {})
    except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError, ValueError):
        return {}


def _sync(path: Path) -> None:
    """fsync a file or a folder (a folder's entries: renames and deletions)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
