#!/usr/bin/env python3
"""Independent reader for tests/sensors.rs: decodes the sensor topics of a
bag with the PyPI `mcap` + `mcap-ros2-support` packages (from the schema
text in the file, not the Rust types), and counts them with rosbags.

  sensors_decode.py BAG_DIR
      prints JSON: accelerometers {messages, channel_names, first_sample_index,
      contiguous, channels: [[...] per channel]}, tacho {messages,
      carrier_pulse_times_s, sun_pulse_times_s}, vibration_messages,
      rosbags_per_topic.
"""

import json
import os
import sys
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def main(bag):
    files = sorted(f for f in os.listdir(bag) if f.endswith(".mcap"))
    acc = {"messages": 0, "channel_names": None, "first_sample_index": None, "contiguous": True, "channels": None}
    tacho = {"messages": 0, "carrier_pulse_times_s": [], "sun_pulse_times_s": []}
    vibration = 0
    next_index = None
    for f in files:
        with open(os.path.join(bag, f), "rb") as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            for schema, channel, message, msg in reader.iter_decoded_messages(log_time_order=True):
                if channel.topic.endswith("/accelerometers"):
                    assert schema.name == "gearbox_msgs/msg/Accelerometers", schema.name
                    names = list(msg.channel_names)
                    if acc["channel_names"] is None:
                        acc["channel_names"] = names
                        acc["first_sample_index"] = msg.first_sample_index
                        acc["channels"] = [[] for _ in names]
                    assert names == acc["channel_names"]
                    if next_index is not None and msg.first_sample_index != next_index:
                        acc["contiguous"] = False
                    data = list(msg.data)
                    c = len(names)
                    assert len(data) % c == 0
                    next_index = msg.first_sample_index + len(data) // c
                    # samples x channels, row-major
                    for k in range(len(data) // c):
                        for j in range(c):
                            acc["channels"][j].append(data[k * c + j])
                    acc["messages"] += 1
                elif channel.topic.endswith("/tacho"):
                    assert schema.name == "gearbox_msgs/msg/Tacho", schema.name
                    assert 0.0 <= msg.carrier_angle_rad < 6.283185307179587
                    tacho["carrier_pulse_times_s"] += list(msg.carrier_pulse_times_s)
                    tacho["sun_pulse_times_s"] += list(msg.sun_pulse_times_s)
                    tacho["messages"] += 1
                elif channel.topic.endswith("/vibration"):
                    vibration += 1

    from rosbags.highlevel import AnyReader

    per_topic = {}
    with AnyReader([Path(bag)]) as reader:
        for connection, _, raw in reader.messages():
            if connection.topic.endswith(("/accelerometers", "/tacho")):
                assert reader.deserialize(raw, connection.msgtype) is not None
            per_topic[connection.topic] = per_topic.get(connection.topic, 0) + 1
    print(
        json.dumps(
            {"accelerometers": acc, "tacho": tacho, "vibration_messages": vibration, "rosbags_per_topic": per_topic}
        )
    )


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
