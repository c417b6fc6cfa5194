"""TensorBoard event files read without TensorBoard."""

from __future__ import annotations

import struct
from pathlib import Path


def scalar_tags(event_file: Path) -> dict[str, list[int]]:
    """TensorBoard scalars of an event file (TFRecord of ``Event`` protos): tag -> steps."""
    from tensorboardX.proto import event_pb2

    data, i, tags = event_file.read_bytes(), 0, {}
    while i < len(data):
        (n,) = struct.unpack("<Q", data[i : i + 8])
        event = event_pb2.Event()
        event.ParseFromString(data[i + 12 : i + 12 + n])
        i += 12 + n + 4
        for value in event.summary.value:
            tags.setdefault(value.tag, []).append(event.step)
    return tags
