"""Append-only journal of one run's serialised messages, readable after any crash.

Layout: an 8-byte magic, then records of ``kind (u8) | length (u32) | crc32 (u32) | payload``.
The first record is the header (JSON), connection records (JSON) precede the messages that use
them, a message record holds ``connection id (u16) | timestamp ns (i64) | CDR bytes``, and note
records (JSON) hold facts for the bag's metadata (the last value of a key wins). Every record goes
to the file in one ``write`` call before :meth:`JournalWriter.write` returns, so a killed process
keeps every record it wrote; a record torn by a crash fails its length or CRC check and the reader
stops there. A write that fails (a full disk) is cut off again, so later records stay readable.
While a writer holds the journal it keeps an exclusive ``flock`` on it, so recovery can tell a
live journal from an orphaned one.
"""

from __future__ import annotations

import fcntl
import json
import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

MAGIC = b"BALJRNL1"
SUFFIX = ".journal"
_RECORD = struct.Struct("<BII")
_MESSAGE = struct.Struct("<Hq")
HEADER, CONNECTION, MESSAGE, NOTE = 1, 2, 3, 4


class JournalError(Exception):
    """A file is not a readable journal."""


class HeaderlessJournal(JournalError):
    """A journal killed before its header was complete: it holds no messages."""


@dataclass(frozen=True)
class Connection:
    id: int
    topic: str
    msgtype: str
    qos: list[dict]


@dataclass(frozen=True)
class Message:
    connection: int
    timestamp: int
    data: bytes


@dataclass
class Contents:
    """What a journal holds up to its first torn or missing record."""

    header: dict
    connections: dict[int, Connection] = field(default_factory=dict)
    messages: list[Message] = field(default_factory=list)
    notes: dict = field(default_factory=dict)
    valid_bytes: int = 0
    total_bytes: int = 0

    @property
    def torn_bytes(self) -> int:
        return self.total_bytes - self.valid_bytes


def _record(kind: int, payload: bytes) -> bytes:
    crc = zlib.crc32(payload, zlib.crc32(bytes([kind])))
    return _RECORD.pack(kind, len(payload), crc) + payload


class JournalWriter:
    """Creates a new journal (never an existing one) and appends records to it.

    ``sync_every`` > 0 also calls ``fdatasync`` every that many messages, so an operating-system
    crash or power cut loses at most that many; a killed process loses none that were written.
    A journal whose header cannot be written (a full disk) is removed again and its descriptor
    closed before the error is raised.
    """

    def __init__(self, path: Path, header: dict, sync_every: int = 1) -> None:
        self.path = path
        self.sync_every = sync_every
        self._unsynced = 0
        self._size = 0
        self._connections: dict[tuple[str, str], int] = {}
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_APPEND, 0o644)
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX)
            self._append(MAGIC + _record(HEADER, json.dumps(header).encode()))
            os.fdatasync(self._fd)
        except BaseException:
            os.close(self._fd)
            self._fd = -1
            path.unlink(missing_ok=True)
            raise

    def connection(self, topic: str, msgtype: str, qos: list[dict]) -> int:
        """The id of a topic's connection, journalled the first time it is asked for."""
        key = (topic, msgtype)
        if key not in self._connections:
            conn_id = len(self._connections) + 1
            record = {"id": conn_id, "topic": topic, "msgtype": msgtype, "qos": qos}
            self._append(_record(CONNECTION, json.dumps(record).encode()))
            self._connections[key] = conn_id
        return self._connections[key]

    def known_connection(self, topic: str, msgtype: str) -> int | None:
        """The id of a topic's connection if it is journalled already."""
        return self._connections.get((topic, msgtype))

    def note(self, facts: dict) -> None:
        """Journal facts for the bag's ``custom_data`` (string keys; values become strings)."""
        self._append(_record(NOTE, json.dumps(facts).encode()))

    def write(self, connection: int, timestamp: int, data: bytes) -> None:
        self._append(_record(MESSAGE, _MESSAGE.pack(connection, timestamp) + bytes(data)))
        self._unsynced += 1
        if self.sync_every > 0 and self._unsynced >= self.sync_every:
            os.fdatasync(self._fd)
            self._unsynced = 0

    def close(self) -> None:
        """Sync and close; the descriptor is closed (and the lock released) even if sync fails."""
        if self._fd >= 0:
            fd, self._fd = self._fd, -1
            try:
                os.fdatasync(fd)
            finally:
                os.close(fd)

    @property
    def closed(self) -> bool:
        return self._fd < 0

    def _append(self, blob: bytes) -> None:
        """Write a whole record, or none of it: a failed write is truncated away again."""
        if self._fd < 0:
            raise ValueError(f"{self.path} is closed")
        view = memoryview(blob)
        try:
            while view:
                view = view[os.write(self._fd, view) :]
        except OSError:
            os.ftruncate(self._fd, self._size)
            raise
        self._size += len(blob)


def read_journal(path: Path) -> Contents:
    """Read a journal up to its first torn record; raises JournalError without a valid header."""
    blob = path.read_bytes()
    if not blob.startswith(MAGIC):
        if MAGIC.startswith(blob):
            raise HeaderlessJournal(f"{path} ends before its header")
        raise JournalError(f"{path} is not a recorder journal (bad magic)")
    contents: Contents | None = None
    pos = len(MAGIC)
    while pos + _RECORD.size <= len(blob):
        kind, length, crc = _RECORD.unpack_from(blob, pos)
        payload = blob[pos + _RECORD.size : pos + _RECORD.size + length]
        if len(payload) < length or zlib.crc32(payload, zlib.crc32(bytes([kind]))) != crc:
            break
        if contents is None:
            if kind != HEADER:
                break
            contents = Contents(header=json.loads(payload))
        elif kind == CONNECTION:
            conn = Connection(**json.loads(payload))
            contents.connections[conn.id] = conn
        elif kind == NOTE:
            contents.notes.update(json.loads(payload))
        elif kind == MESSAGE:
            conn_id, stamp = _MESSAGE.unpack_from(payload)
            if conn_id not in contents.connections:
                break
            contents.messages.append(Message(conn_id, stamp, payload[_MESSAGE.size :]))
        else:
            break
        pos += _RECORD.size + length
        contents.valid_bytes = pos
    if contents is None:
        raise HeaderlessJournal(f"{path} has no complete header record")
    contents.total_bytes = len(blob)
    return contents


def try_lock(path: Path) -> int | None:
    """Open a journal and take its exclusive lock; None while another writer holds it."""
    fd = os.open(path, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    return fd
