"""A fast scan of CDR bytes: where a message ends, and a few top-level fields, without decoding it.

The recorder needs only a report's run id and generation on its message path, and the bag
writer needs each message's true end (Fast DDS can send bytes past it). Decoding whole messages
costs tens of microseconds each; this walks the fields' sizes and alignments instead, from the
message definitions in the typestore (XCDR1, as ROS 2 uses it).
"""

from __future__ import annotations

import struct
from functools import cache
from typing import Any

from rosbags.interfaces import Nodetype

from balancing_ros.bag.types import typestore

_PRIMITIVES = {
    "bool": "?",
    "byte": "B",
    "char": "B",
    "int8": "b",
    "uint8": "B",
    "int16": "h",
    "uint16": "H",
    "int32": "i",
    "uint32": "I",
    "int64": "q",
    "uint64": "Q",
    "float32": "f",
    "float64": "d",
}

# Plan steps: (kind, name, format char, count); kind is "prim", "str", "seq" (of the format
# char's primitive), "seqstr", "arr" (fixed count of primitives), "arrstr", "seqmsg" (count is the
# nested plan).
Step = tuple[str, str | None, str, Any]


@cache
def _plan(msgtype: str, top: bool = True) -> tuple[Step, ...]:
    steps: list[Step] = []
    fields: Any = typestore().fielddefs[msgtype][1]  # rosbags' field definitions
    for name, (node, detail) in fields:
        label = name if top else None
        if node == Nodetype.NAME:
            steps += _plan(detail, False)
        elif node == Nodetype.BASE:
            base = detail[0]
            if base == "string":
                steps.append(("str", label, "", 0))
            else:
                steps.append(("prim", label, _PRIMITIVES[base], 0))
        else:
            (inner, inner_detail), count = detail
            if inner == Nodetype.NAME:
                if node == Nodetype.ARRAY:
                    steps += _plan(inner_detail, False) * count
                else:
                    steps.append(("seqmsg", None, "", _plan(inner_detail, False)))
            elif inner_detail[0] == "string":
                steps.append(("arrstr" if node == Nodetype.ARRAY else "seqstr", None, "", count))
            else:
                kind = "arr" if node == Nodetype.ARRAY else "seq"
                steps.append((kind, None, _PRIMITIVES[inner_detail[0]], count))
    return tuple(steps)


def _walk(data: bytes, steps: tuple[Step, ...], pos: int, order: str, out: dict | None) -> int:
    """Skip the fields of ``steps`` from body offset ``pos``; returns the offset after them."""
    body = memoryview(data)[4:]
    u32 = struct.Struct(order + "I")
    for kind, name, fmt, count in steps:
        if kind == "prim":
            size = struct.calcsize(fmt)
            pos += -pos % size
            if name is not None and out is not None:
                out[name] = struct.unpack_from(order + fmt, body, pos)[0]
            pos += size
        elif kind == "str":
            pos += -pos % 4
            (length,) = u32.unpack_from(body, pos)
            if name is not None and out is not None:
                out[name] = bytes(body[pos + 4 : pos + 3 + length]).decode()
            pos += 4 + length
        elif kind in ("seq", "arr"):
            if kind == "seq":
                pos += -pos % 4
                (count,) = u32.unpack_from(body, pos)
                pos += 4
            size = struct.calcsize(fmt)
            if count:
                pos += -pos % size
            pos += size * count
        elif kind in ("seqstr", "arrstr"):
            if kind == "seqstr":
                pos += -pos % 4
                (count,) = u32.unpack_from(body, pos)
                pos += 4
            for _ in range(count):
                pos += -pos % 4
                pos += 4 + u32.unpack_from(body, pos)[0]
        else:  # seqmsg
            pos += -pos % 4
            (n,) = u32.unpack_from(body, pos)
            pos += 4
            for _ in range(n):
                pos = _walk(data, count, pos, order, None)
    if pos > len(body):
        raise ValueError("CDR data ends inside the message")
    return pos


def scan(data: bytes, msgtype: str) -> tuple[int, dict]:
    """The message's end (bytes from the start of ``data``) and its top-level scalar fields.

    Raises ValueError for data too short for the message.
    """
    if len(data) < 4:
        raise ValueError("CDR data shorter than its header")
    order = "<" if data[1] else ">"
    fields: dict = {}
    try:
        end = _walk(data, _plan(msgtype), 0, order, fields)
    except struct.error as exc:
        raise ValueError(f"CDR data ends inside the message ({exc})") from None
    return 4 + end, fields


def trim(data: bytes, msgtype: str) -> bytes:
    """CDR bytes cut after the message's end and its padding to 4 bytes (unchanged if unreadable).

    Fast DDS can send a few bytes past the end of a message (seen with RunResult); rosbag2's C++
    readers ignore them but rosbags refuses more than three, so bags store messages without them.
    """
    try:
        end, _ = scan(data, msgtype)
    except (ValueError, KeyError):
        return data
    return data[: min(len(data), end + (-end % 4))]
