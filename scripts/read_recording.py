#!/usr/bin/env python3
"""Reads a gsnav recording with the independent Python `mcap` reader (not gsnav's code) and
prints a JSON summary: per channel the schema and message encodings and the message count, the
event steps, and every message decoded as JSON (each gsnav channel is JSON with a JSON schema).

Usage: read_recording.py REC.mcap [--stream]   (--stream: NonSeekingReader, for a cut file)
"""
import json
import sys

from mcap.reader import NonSeekingReader, make_reader


def main() -> int:
    path = sys.argv[1]
    stream = "--stream" in sys.argv[2:]
    channels = {}
    steps = set()
    decoded = 0
    with open(path, "rb") as f:
        reader = NonSeekingReader(f) if stream else make_reader(f)
        try:
            # In file order: a cut file yields its complete part before the error.
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                entry = channels.setdefault(channel.topic, {"schema_encoding": schema.encoding if schema else "", "message_encoding": channel.message_encoding, "messages": 0, "schema_title": json.loads(schema.data).get("title") if schema else None})
                entry["messages"] += 1
                value = json.loads(message.data)
                decoded += 1
                if channel.topic.startswith("/gsnav/event/"):
                    assert value["schema"] >= 1
                    (kind, body), = value["event"].items()
                    assert channel.topic.endswith("/" + kind), (channel.topic, kind)
                    steps.add(body["step"])
        except Exception as e:  # a cut file ends in an error after its complete part
            if not stream:
                raise
            print(json.dumps({"stopped": str(e)}), file=sys.stderr)
    print(json.dumps({"channels": channels, "steps": max(steps) if steps else 0, "decoded": decoded}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
