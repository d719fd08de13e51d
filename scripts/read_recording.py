#!/usr/bin/env python3
"""Reads a gsnav recording with independent Python readers (not gsnav's code) and prints a JSON
summary: per channel the schema and encodings and the message count, the event steps, and how
many messages decoded.

- gsnav's channels are JSON with a JSON schema: every message is parsed, and the images inside
  the events (base64 of little-endian pixels, or of a PNG for 8-bit RGB) are checked against
  their width and height.
- Foxglove's channels are protobuf: every message is decoded with Foxglove's own published
  classes (the `foxglove-schemas-protobuf` package), whatever descriptor the file carries,
  and checked (PNG data is a PNG, a raw image fills width x height, a point cloud's data is a
  whole number of points).

Usage: read_recording.py REC.mcap [--stream]   (--stream: NonSeekingReader, for a cut file)
"""
import base64
import importlib
import json
import sys

from mcap.reader import NonSeekingReader, make_reader

PIXEL_BYTES = {"u8": 1, "rgb8": 3, "u16": 2, "f32": 4, "u32": 4, "i32": 4, "f32x3": 12, "f32x4": 16}


def foxglove_class(schema_name):
    """Foxglove's published message class for a schema name such as `foxglove.RawImage`."""
    short = schema_name.split(".", 1)[1]
    module = importlib.import_module(f"foxglove_schemas_protobuf.{short}_pb2")
    return getattr(module, short)


def check_images(value, found):
    """Every serialised image inside a gsnav event fills its width x height."""
    if isinstance(value, dict):
        if set(value) == {"width", "height", "pixel", "data"}:
            n = len(base64.b64decode(value["data"]))
            assert n == value["width"] * value["height"] * PIXEL_BYTES[value["pixel"]], (value["width"], value["height"], value["pixel"], n)
            found[0] += 1
        elif set(value) == {"width", "height", "pixel", "png"}:
            png = base64.b64decode(value["png"])
            # The signature, then IHDR: width and height (big-endian), 8-bit, colour type 2 (RGB).
            assert png[:8] == b"\x89PNG\r\n\x1a\n" and png[12:16] == b"IHDR", png[:16]
            assert (int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big"), png[24], png[25]) == (value["width"], value["height"], 8, 2)
            found[0] += 1
        for v in value.values():
            check_images(v, found)
    elif isinstance(value, list):
        for v in value:
            check_images(v, found)


def check_foxglove(name, m):
    if name == "foxglove.CompressedImage":
        assert m.format == "png" and m.data[:8] == b"\x89PNG\r\n\x1a\n", m.format
    elif name == "foxglove.RawImage":
        assert m.encoding == "32FC1" and len(m.data) == m.step * m.height and m.step == 4 * m.width
    elif name == "foxglove.PointCloud":
        assert m.point_stride > 0 and len(m.data) % m.point_stride == 0
        assert {f.name for f in m.fields} >= {"x", "y", "z", "red", "green", "blue", "alpha", "opacity", "scale_0", "rot_0"}
    elif name == "foxglove.CameraCalibration":
        assert len(m.K) == 9 and m.width > 0 and m.height > 0
    elif name == "foxglove.FrameTransforms":
        assert {t.child_frame_id for t in m.transforms} == {"world", "camera"}
    elif name == "foxglove.SceneUpdate":
        assert all(e.id and e.frame_id == "world" for e in m.entities)
    elif name == "foxglove.Log":
        assert m.message.startswith("step ")


def main() -> int:
    path = sys.argv[1]
    stream = "--stream" in sys.argv[2:]
    channels = {}
    steps = set()
    decoded = 0
    images = [0]
    with open(path, "rb") as f:
        reader = NonSeekingReader(f) if stream else make_reader(f)
        try:
            # In file order: a cut file yields its complete part before the error.
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                entry = channels.setdefault(
                    channel.topic,
                    {"schema": schema.name if schema else "", "schema_encoding": schema.encoding if schema else "", "message_encoding": channel.message_encoding, "messages": 0},
                )
                entry["messages"] += 1
                if channel.message_encoding == "json":
                    value = json.loads(message.data)
                    if channel.topic.startswith("/gsnav/event/"):
                        assert value["schema"] >= 1
                        ((kind, body),) = value["event"].items()
                        assert channel.topic.endswith("/" + kind), (channel.topic, kind)
                        steps.add(body["step"])
                    check_images(value, images)
                else:
                    assert channel.message_encoding == "protobuf" and schema.encoding == "protobuf" and schema.name.startswith("foxglove.")
                    check_foxglove(schema.name, foxglove_class(schema.name).FromString(message.data))
                decoded += 1
        except Exception as e:  # a cut file ends in an error after its complete part
            if not stream:
                raise
            print(json.dumps({"stopped": str(e)}), file=sys.stderr)
    print(json.dumps({"channels": channels, "steps": max(steps) if steps else 0, "decoded": decoded, "images": images[0]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
