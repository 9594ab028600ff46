#!/usr/bin/env python3
"""Independent reader for the recorder's tests: the PyPI `mcap` and
`mcap-ros2-support` packages decode every message from the schema text
embedded in the file (not from the Rust types).

  record_decode.py compare BAG_DIR EXPECTED.jsonl
      every message of every .mcap file in BAG_DIR, in file order, must equal
      the expected line {"topic", "log_time", "publish_time", "msg"}.
  record_decode.py scan FILE.mcap
      decodes every message readable from a (possibly cut) file; prints
      {"messages": N, "per_topic": {...}, "error": str|null} as JSON.
  record_decode.py read FILE.mcap
      the seeking reader (footer, summary, indexes) of the PyPI `mcap`
      package, decoding every message in log-time order; prints
      {"messages": N, "per_topic": {...}, "summary_messages": N|null}.
  record_decode.py rosbags BAG_DIR
      the bag directory as rosbags' AnyReader opens it (metadata.yaml, then
      each file), every message deserialized with the types from the bag;
      prints {"messages": N, "per_topic": {...}, "metadata_message_count": N}.
"""

import json
import math
import os
import sys

from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.records import Channel, Message, Schema
from mcap_ros2.decoder import DecoderFactory


def plain(v):
    """Decoded ROS message -> JSON-like values."""
    if isinstance(v, (bytes, bytearray)):
        return list(v)
    if isinstance(v, (list, tuple)):
        return [plain(x) for x in v]
    if hasattr(v, "__slots__"):
        return {k: plain(getattr(v, k)) for k in v.__slots__}
    return v


def same(a, b, path):
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) != set(b):
            return f"{path}: fields {sorted(a)} != expected {sorted(b)}"
        for k in a:
            e = same(a[k], b[k], f"{path}.{k}")
            if e:
                return e
        return None
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return f"{path}: length {len(a)} != expected {len(b)}"
        for i, (x, y) in enumerate(zip(a, b)):
            e = same(x, y, f"{path}[{i}]")
            if e:
                return e
        return None
    if isinstance(a, float) or isinstance(b, float):
        # Exact: JSON round-trips f64; NaN never occurs in the telemetry.
        if not (a == b or (math.isnan(a) and math.isnan(b))):
            return f"{path}: {a!r} != expected {b!r}"
        return None
    if a != b:
        return f"{path}: {a!r} != expected {b!r}"
    return None


def mcap_files(bag):
    files = [f for f in os.listdir(bag) if f.endswith(".mcap")]
    files.sort(key=lambda f: int(f.rsplit("_", 1)[1].split(".")[0]))
    return [os.path.join(bag, f) for f in files]


def compare(bag, expected_path):
    with open(expected_path) as f:
        expected = [json.loads(line) for line in f if line.strip()]
    got = 0
    for path in mcap_files(bag):
        with open(path, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            header = reader.get_header()
            assert header.profile == "ros2", header.profile
            for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
                assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
                if got >= len(expected):
                    sys.exit(f"more messages than expected ({len(expected)})")
                e = expected[got]
                where = f"message {got} ({channel.topic})"
                if channel.topic != e["topic"]:
                    sys.exit(f"{where}: topic != expected {e['topic']}")
                if message.log_time != e["log_time"] or message.publish_time != e["publish_time"]:
                    sys.exit(f"{where}: times {message.log_time}/{message.publish_time} != expected {e['log_time']}")
                err = same(plain(decoded), e["msg"], where)
                if err:
                    sys.exit(err)
                got += 1
    if got != len(expected):
        sys.exit(f"decoded {got} messages, expected {len(expected)}")
    print(json.dumps({"compared": got}))


def scan(path):
    decoders = {}
    schemas = {}
    channels = {}
    factory = DecoderFactory()
    n = 0
    per_topic = {}
    error = None
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f, skip_magic=False).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    ch = channels[record.channel_id]
                    if ch.id not in decoders:
                        decoders[ch.id] = factory.decoder_for(ch.message_encoding, schemas[ch.schema_id])
                    decoders[ch.id](record.data)
                    n += 1
                    per_topic[ch.topic] = per_topic.get(ch.topic, 0) + 1
        except Exception as e:  # the cut end of the file
            error = f"{type(e).__name__}: {e}"
    print(json.dumps({"messages": n, "per_topic": per_topic, "error": error}))


def read(path):
    n = 0
    per_topic = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            n += 1
            per_topic[channel.topic] = per_topic.get(channel.topic, 0) + 1
    stats = summary.statistics if summary is not None else None
    print(json.dumps({"messages": n, "per_topic": per_topic, "summary_messages": stats.message_count if stats else None}))


def rosbags(bag):
    from pathlib import Path

    from rosbags.highlevel import AnyReader

    n = 0
    per_topic = {}
    with AnyReader([Path(bag)]) as reader:
        for connection, timestamp, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            assert msg is not None
            n += 1
            per_topic[connection.topic] = per_topic.get(connection.topic, 0) + 1
        metadata_count = reader.message_count
    print(json.dumps({"messages": n, "per_topic": per_topic, "metadata_message_count": metadata_count}))


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "compare":
        compare(sys.argv[2], sys.argv[3])
    elif len(sys.argv) == 3 and sys.argv[1] == "scan":
        scan(sys.argv[2])
    elif len(sys.argv) == 3 and sys.argv[1] == "read":
        read(sys.argv[2])
    elif len(sys.argv) == 3 and sys.argv[1] == "rosbags":
        rosbags(sys.argv[2])
    else:
        sys.exit(__doc__)
