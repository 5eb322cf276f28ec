"""The messages of an MCAP file read record by record from its start, as far as it goes.

rosbags reads an MCAP file through its summary at the end, so a file cut short (a recorder
killed while writing it, a copy that stopped) is unreadable to it. This scan needs only the
beginning: schema, channel and message records, also inside uncompressed chunks (as the
project's writer makes them), up to the first record that is cut. A message cut in the middle
is left out. Compressed chunks cannot be read partly: a cut one ends the scan.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path

MAGIC = b"\x89MCAP0\r\n"
_SCHEMA, _CHANNEL, _MESSAGE, _CHUNK, _FOOTER = 0x03, 0x04, 0x05, 0x06, 0x02


class McapScanError(ValueError):
    """Not an MCAP file, or one of its records is malformed."""


@dataclass
class Scan:
    """What the scan found: channels (id -> (topic, message type)), messages (channel id, log
    time in ns, CDR bytes) in file order, whether the file ends properly (its footer and end
    magic), and ``stopped``: why the scan ended early ("" when it read the whole file)."""

    channels: dict[int, tuple[str, str]] = field(default_factory=dict)
    messages: list[tuple[int, int, bytes]] = field(default_factory=list)
    complete: bool = False
    stopped: str = ""


def _string(data: bytes, at: int) -> tuple[str, int]:
    (size,) = struct.unpack_from("<I", data, at)
    end = at + 4 + size
    if end > len(data):
        raise McapScanError("a string runs past its record")
    return data[at + 4 : end].decode("utf-8"), end


def _records(data: bytes, scan: Scan, schemas: dict[int, str], inside_chunk: bool) -> bool:
    """Read the records of ``data``; False when one is cut (the scan stops there)."""
    at = 0
    while at < len(data):
        if at + 9 > len(data):
            scan.stopped = "a record header is cut"
            return False
        op = data[at]
        (size,) = struct.unpack_from("<Q", data, at + 1)
        body = data[at + 9 : at + 9 + size]
        if len(body) < size:
            if op == _CHUNK and not inside_chunk:
                return _chunk(body, scan, schemas, cut=True)
            scan.stopped = f"record 0x{op:02x} at byte {at} is cut"
            return False
        if op == _SCHEMA:
            (schema_id,) = struct.unpack_from("<H", body, 0)
            schemas[schema_id], _ = _string(body, 2)
        elif op == _CHANNEL:
            channel_id, schema_id = struct.unpack_from("<HH", body, 0)
            topic, _ = _string(body, 4)
            scan.channels[channel_id] = (topic, schemas.get(schema_id, ""))
        elif op == _MESSAGE:
            channel_id, _, log_time, _ = struct.unpack_from("<HIQQ", body, 0)
            scan.messages.append((channel_id, log_time, bytes(body[22:])))
        elif op == _CHUNK and not inside_chunk:
            if not _chunk(body, scan, schemas, cut=False):
                return False
        elif op == _FOOTER and not inside_chunk:
            scan.complete = data[at + 9 + size :] == MAGIC
            return True
        at += 9 + size
    return True


def _chunk(body: bytes, scan: Scan, schemas: dict[int, str], cut: bool) -> bool:
    """The records of a chunk record's body (or of what is left of it when ``cut``)."""
    header = 8 + 8 + 8 + 4
    if len(body) < header + 4:
        scan.stopped = "a chunk is cut in its header"
        return False
    compression, at = _string(body, header)
    if compression:
        if not cut:
            raise McapScanError(f"{compression} chunks are not scanned")
        scan.stopped = f"a {compression} chunk is cut (it cannot be read in part)"
        return False
    if len(body) < at + 8:
        scan.stopped = "a chunk is cut in its header"
        return False
    (size,) = struct.unpack_from("<Q", body, at)
    whole = _records(body[at + 8 : at + 8 + size], scan, schemas, inside_chunk=True)
    if cut:
        scan.stopped = scan.stopped or "a chunk is cut"
        return False
    return whole


def scan_mcap(path: Path) -> Scan:
    """Scan an MCAP file from its start (see the module docstring); McapScanError when it does
    not start as an MCAP file of the ros2 profile."""
    data = Path(path).read_bytes()
    if not data.startswith(MAGIC):
        raise McapScanError("not an MCAP file (no MCAP magic at its start)")
    scan = Scan()
    try:
        if _records(data[len(MAGIC) :], scan, {}, inside_chunk=False) and not scan.complete:
            scan.stopped = scan.stopped or "the file ends without its footer"
    except (struct.error, UnicodeDecodeError) as exc:
        raise McapScanError(f"a malformed record ({exc})") from None
    return scan
