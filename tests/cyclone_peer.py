#!/usr/bin/env python3
"""A non-RustDDS peer for gearbox-sim: Eclipse Cyclone DDS (PyPI `cyclonedds`).

Builds its DDS types from the `.msg` files in msg/ (and the standard
definitions below, as in ROS 2's std_msgs and builtin_interfaces), subscribes
to the tooth forces, sends a carrier torque step and checks that the mean
drive-side sun-mesh force follows in proportion. Run by tests/cyclone.rs
inside a private network namespace; prints one JSON line and exits 0 on
success.
"""
import json
import os
import sys
import time

from cyclonedds.core import Qos, Policy
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import make_idl_struct
from cyclonedds.idl import types as t
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

HERE = os.path.dirname(os.path.abspath(__file__))
MSG_DIR = os.path.join(HERE, "..", "msg", "msg")

# Standard definitions (ROS 2 Humble/Jazzy), field for field.
STANDARD = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "std_msgs/Float64": "float64 data\n",
}

PRIMITIVES = {
    "bool": bool, "byte": t.uint8, "char": t.uint8, "float32": t.float32, "float64": t.float64,
    "int8": t.int8, "uint8": t.uint8, "int16": t.int16, "uint16": t.uint16, "int32": t.int32,
    "uint32": t.uint32, "int64": t.int64, "uint64": t.uint64, "string": str,
}

_cache = {}


def definition(full):
    if full in STANDARD:
        return STANDARD[full]
    pkg, name = full.split("/")
    assert pkg == "gearbox_msgs", full
    with open(os.path.join(MSG_DIR, name + ".msg")) as f:
        return f.read()


def idl_type(full):
    """The Cyclone type of `pkg/Type`, built from its .msg text."""
    if full in _cache:
        return _cache[full]
    pkg, name = full.split("/")
    fields = {}
    for raw in definition(full).splitlines():
        line = raw.split("#")[0].strip()
        if not line:
            continue
        ty, rest = line.split(None, 1)
        if "=" in rest:
            continue  # a constant
        fname = rest.split()[0]
        array = None
        if "[" in ty:
            ty, inner = ty.split("[", 1)
            inner = inner.rstrip("]")
            array = "seq" if inner == "" or inner.startswith("<=") else int(inner)
        if ty in PRIMITIVES:
            base = PRIMITIVES[ty]
        else:
            ref = "std_msgs/Header" if ty == "Header" else (ty if "/" in ty else pkg + "/" + ty)
            base = idl_type(ref)
        if array == "seq":
            base = t.sequence[base]
        elif array is not None:
            base = t.array[base, array]
        fields[fname] = base
    cls = make_idl_struct(name + "_", f"{pkg}::msg::dds_::{name}_", fields)
    _cache[full] = cls
    return cls


def main():
    ns = os.environ.get("GEARBOX_NS", "/gearbox")
    domain = int(os.environ.get("ROS_DOMAIN_ID", "0"))
    dp = DomainParticipant(domain)
    qos = Qos(Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100)), Policy.Durability.Volatile, Policy.History.KeepLast(200))
    Tooth = idl_type("gearbox_msgs/ToothForces")
    Float64 = idl_type("std_msgs/Float64")
    reader = DataReader(dp, Topic(dp, "rt" + ns + "/tooth_forces", Tooth, qos=qos), qos=qos)
    writer = DataWriter(dp, Topic(dp, "rt" + ns + "/carrier_torque", Float64, qos=qos), qos=qos)

    def collect(n, timeout):
        got, end = [], time.time() + timeout
        while len(got) < n and time.time() < end:
            got.extend(reader.take(N=500))
            time.sleep(0.005)
        return got

    def mean_drive(samples):
        vals = [f for s in samples for f in s.sun_drive_force_n]
        return sum(vals) / max(len(vals), 1)

    first = collect(300, 30.0)
    if len(first) < 300:
        print(json.dumps({"ok": False, "why": f"only {len(first)} tooth_forces samples"}))
        return 1
    base = mean_drive(first[-100:])
    # Wait for the node to match our writer, then step the torque by 1.5x.
    end = time.time() + 10
    while writer.get_matched_subscriptions() == [] and time.time() < end:
        time.sleep(0.05)
    writer.write(Float64(data=270000.0))
    time.sleep(1.0)
    reader.take(N=10000)
    after = mean_drive(collect(200, 10.0))
    stamps = [s.header.stamp.sec * 1_000_000_000 + s.header.stamp.nanosec for s in first]
    steps = {b - a for a, b in zip(stamps, stamps[1:])}
    ratio = after / base
    ok = abs(base - 113.87e3) < 0.01 * 113.87e3 and abs(ratio - 1.5) < 0.02 and steps == {1_000_000}
    print(json.dumps({"ok": ok, "base_n": base, "after_n": after, "ratio": ratio, "stamp_steps_ns": sorted(steps), "frame_id": first[0].header.frame_id}))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
