"""The messages of one topic, column-wise: what every container reader hands to the channel extraction.

A container (an MCAP file, a rosbag2 directory in sqlite3 or MCAP storage, a ROS 1 bag) is read
into one :class:`TopicColumns` per topic: its name, message encoding and schema, and its
messages as :class:`MessageColumns` (the raw bytes of every message in one buffer, with integer
offsets, sizes and times). :mod:`tiltlog.io.mcap` then finds, maps and decodes channels from these
columns the same way whatever the container was (the hot ROS 2 types vectorised by
:mod:`tiltlog.io.cdr`, anything else through mcap_ros2's generic decoder).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory

from tiltlog.errors import LogFormatError
from tiltlog.io import cdr

__all__ = ["MessageColumns", "TopicColumns"]


class MessageColumns:
    """The messages of one topic, column-wise; their bytes stay in one (decompressed) buffer.

    Parameters
    ----------
    buf : bytes
        Holds every message's serialized data (possibly among other bytes).
    u8 : numpy.ndarray
        ``buf`` as uint8, shape (len(buf),).
    start, size : numpy.ndarray
        int64, shape (n,): message ``i``'s data is ``buf[start[i]:start[i] + size[i]]``.
    log_time, publish_time : numpy.ndarray
        uint64 ns, shape (n,). Order is the container's.
    """

    def __init__(self, buf: bytes, u8: np.ndarray, start, size, log_time, publish_time):
        self.buf, self.u8 = buf, u8
        self.start, self.size, self.log_time, self.publish_time = start, size, log_time, publish_time

    @classmethod
    def from_payloads(cls, payloads: Sequence[bytes], log_time_ns, publish_time_ns=None) -> MessageColumns:
        """Columns for messages given one by one (``payloads[i]`` at ``log_time_ns[i]``; publish time defaults
        to log time)."""
        sizes = np.fromiter(map(len, payloads), dtype=np.int64, count=len(payloads))
        start = np.zeros(len(payloads), dtype=np.int64)
        if len(payloads) > 1:
            np.cumsum(sizes[:-1], out=start[1:])
        buf = b"".join(payloads)
        log = np.asarray(log_time_ns, dtype=np.uint64)
        pub = log if publish_time_ns is None else np.asarray(publish_time_ns, dtype=np.uint64)
        return cls(buf, np.frombuffer(buf, dtype=np.uint8), start, sizes, log, pub)

    def __len__(self) -> int:
        return int(self.start.shape[0])

    def data(self, i: int) -> bytes:
        """The serialized data of message ``i``."""
        s = int(self.start[i])
        return self.buf[s:s + int(self.size[i])]


@dataclass
class TopicColumns:
    """One topic of a container: name, message encoding, schema, and its messages column-wise.

    Attributes
    ----------
    topic : str
        The topic name, e.g. ``/imu/data``.
    message_encoding : str
        ``"cdr"`` (ROS 2), ``"json"``, or ``"ros1"`` (ROS 1 serialization, with ``to_cdr``); others are
        listed but cannot be decoded.
    schema : mcap.records.Schema or None
        The message definition (``name`` e.g. ``sensor_msgs/msg/Imu``, ``encoding`` ``ros2msg`` /
        ``jsonschema``, ``data`` the definition text). Its ``id`` must be unique among the topics of
        one container (the decoder cache is keyed by it).
    messages : MessageColumns or None
    to_cdr : callable, optional
        ``"ros1"`` messages: one message's bytes to CDR (the generic decoder then decodes the CDR with
        ``schema``, whose definition describes both: ROS 1 ``time`` as ``builtin_interfaces/Time``).
    """

    topic: str
    message_encoding: str
    schema: Schema | None
    messages: MessageColumns | None = None
    to_cdr: Callable[[bytes], bytes] | None = None
    _decoder: object = None
    _layout: object = False

    @property
    def schema_name(self) -> str:
        """The message type, e.g. ``sensor_msgs/msg/Imu`` (empty when schemaless)."""
        return self.schema.name if self.schema is not None else ""

    def decoder(self, factory: DecoderFactory):
        """A function from one message's bytes to its decoded object (dict for JSON).

        Raises
        ------
        LogFormatError
            The encoding is not one tiltlog decodes.
        """
        if self._decoder is None:
            enc = self.message_encoding
            if enc == "json":
                self._decoder = json.loads
            elif enc == "cdr" and self.schema is not None:
                self._decoder = factory.decoder_for(enc, self.schema)
            elif enc == "ros1" and self.schema is not None and self.to_cdr is not None:
                decode, to_cdr = factory.decoder_for("cdr", self.schema), self.to_cdr
                self._decoder = lambda data: decode(to_cdr(data))
            if self._decoder is None:
                raise LogFormatError(f"topic {self.topic}: unsupported message encoding {enc!r} "
                                     f"(schema {self.schema_name or 'none'}); tiltlog reads json and ros2 cdr")
        return self._decoder

    def layout(self) -> cdr.Layout | None:
        """The compiled CDR layout for the vectorised reader, or None (then: the generic decoder)."""
        if self._layout is False:
            self._layout = None
            enc = self.message_encoding
            if enc in ("cdr", "ros1") and self.schema is not None and self.schema.encoding == "ros2msg":
                try:
                    self._layout = cdr.compile_layout(self.schema.name, self.schema.data.decode(), enc == "ros1")
                except UnicodeDecodeError:
                    pass
        return self._layout
