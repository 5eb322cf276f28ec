"""A rosbags ``Writer`` that writes bags as rosbag2 Jazzy does.

rosbags marks its bags ``ros_distro: rosbags`` and gives MCAP channels only their offered QoS.
Jazzy's recorder writes ``ros_distro: jazzy`` (in ``metadata.yaml`` and in the copy of the
metadata inside the storage file) and, in the MCAP storage plugin, each channel's
``topic_type_hash`` (the RIHS01 hash its readers check) beside ``offered_qos_profiles``.
"""

from __future__ import annotations

import re
from io import BytesIO
from pathlib import Path
from typing import Any, ClassVar

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.storage_mcap import Channel, McapWriter, write_channel, write_string
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer

ROS_DISTRO = "jazzy"
_DISTRO_LINE = re.compile(r"^(\s*ros_distro:) rosbags$", re.M)


def _jazzy_metadata(text: str) -> str:
    return _DISTRO_LINE.sub(rf"\1 {ROS_DISTRO}", text)


class JazzyMcapWriter(McapWriter):
    """MCAP storage whose channels carry ``offered_qos_profiles`` and ``topic_type_hash``."""

    def add_connection(self, connection: Any, offered_qos_profiles: str) -> None:
        metadata = BytesIO()
        write_string(metadata, "offered_qos_profiles")
        write_string(metadata, offered_qos_profiles)
        write_string(metadata, "topic_type_hash")
        write_string(metadata, connection.digest)
        channel = Channel(
            connection.id,
            connection.msgtype,
            connection.topic,
            connection.ext.serialization_format,
            metadata.getvalue(),
        )
        self.channels.append(channel)
        self.channel_stats[connection.id] = 0
        write_channel(self.chunk.bio, channel, self.schemas)

    def close(self, version: int, metadata: str) -> None:
        super().close(version, _jazzy_metadata(metadata))


class JazzySqlite3Writer(Sqlite3Writer):
    """sqlite3 storage whose stored metadata names the Jazzy distribution."""

    def close(self, version: int, metadata: str) -> None:
        super().close(version, _jazzy_metadata(metadata))


class JazzyWriter(Writer):
    """rosbags' Writer with Jazzy's storage details (see the module docstring)."""

    STORAGE_PLUGINS: ClassVar = {  # type: ignore[misc]  # rosbags declares it per instance
        StoragePlugin.SQLITE3: JazzySqlite3Writer,
        StoragePlugin.MCAP: JazzyMcapWriter,
    }

    def close(self) -> None:
        super().close()
        meta = Path(self.metapath)
        meta.write_text(_jazzy_metadata(meta.read_text()))
