"""Issue 11 gaps 1-5, seen by rclpy on Fast DDS: one type per topic, REP 2016
type hashes on every endpoint of the node (equal to the Jazzy wheels' and the
colcon build's `share/<pkg>/<msg|srv>/<Type>.json`), describe_parameters,
the rosout logger name, ~/get_type_description.

Run by tests/rclpy_graph.rs inside a private network namespace with
GEARBOX_NS (the node's namespace) and GEARBOX_SHARE (share/ directories,
`:`-separated). Prints one JSON line: {"ok": bool, "failures": [...], ...}.
"""

import json
import math
import os
import sys
import time

import rclpy
from rcl_interfaces.msg import Log
from rcl_interfaces.srv import DescribeParameters
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64
from type_description_interfaces.srv import GetTypeDescription

NS = os.environ.get("GEARBOX_NS", "/gearbox")
NAME = "gearbox_sim"
# rcl's logger name: namespace without the leading slash, dots for slashes, then the name.
LOGGER = ".".join([p for p in NS.split("/") if p] + [NAME])
SHARES = [p for p in os.environ.get("GEARBOX_SHARE", "").split(":") if p]
failures = []


def fail(msg):
    failures.append(msg)


def reference_hash(type_name):
    """The hash rosidl generated for `pkg/msg/Type` or `pkg/srv/Type`."""
    rel = type_name + ".json"
    for share in SHARES:
        path = os.path.join(share, rel)
        if os.path.exists(path):
            with open(path) as f:
                return json.load(f)["type_hashes"][0]["hash_string"]
    return None


def ours(info):
    return info.node_name == NAME and info.node_namespace == NS


def main():
    rclpy.init()
    node = rclpy.create_node("graph_probe")
    logs = []
    node.create_subscription(
        Log,
        "/rosout",
        logs.append,
        QoSProfile(depth=100, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE),
    )
    # Wait for the node and all its topics.
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.2)
        if (NAME, NS) in node.get_node_names_and_namespaces():
            topics = dict(node.get_topic_names_and_types())
            if f"{NS}/vibration" in topics and "/clock" in topics and f"{NS}/carrier_torque" in topics:
                break
    else:
        fail("node or its topics did not appear within 30 s")
    # Let discovery settle (all endpoints, all service endpoints).
    end = time.monotonic() + 3
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.1)

    # Gap 1: exactly one type on every topic.
    topics = dict(node.get_topic_names_and_types())
    for t, types in topics.items():
        if len(types) != 1:
            fail(f"{t} has {len(types)} types: {types}")
    if topics.get("/clock") != ["rosgraph_msgs/msg/Clock"]:
        fail(f"/clock types: {topics.get('/clock')}")
    clock_endpoints = node.get_publishers_info_by_topic("/clock") + node.get_subscriptions_info_by_topic("/clock")
    strangers = [(e.node_namespace, e.node_name) for e in clock_endpoints if not ours(e)]
    if strangers:
        fail(f"/clock endpoints of other nodes: {strangers}")

    # Gap 2: every endpoint of the node has the rosidl hash of its type.
    endpoints = 0
    node_topics = node.get_publisher_names_and_types_by_node(NAME, NS) + node.get_subscriber_names_and_types_by_node(
        NAME, NS
    )
    for topic, _ in node_topics:
        infos = node.get_publishers_info_by_topic(topic) + node.get_subscriptions_info_by_topic(topic)
        for e in infos:
            if not ours(e):
                continue
            endpoints += 1
            got = str(e.topic_type_hash)
            want = reference_hash(e.topic_type)
            if want is None:
                fail(f"{topic}: no reference JSON for {e.topic_type} in {SHARES}")
            elif got != want:
                fail(f"{topic} ({e.topic_type}, {e.endpoint_type.name}): hash {got}, rosidl {want}")
    if endpoints < 12:
        fail(f"only {endpoints} topic endpoints of the node found")

    # Gap 3: describe_parameters.
    cli = node.create_client(DescribeParameters, f"{NS}/{NAME}/describe_parameters")
    if not cli.wait_for_service(timeout_sec=10):
        fail("describe_parameters not available")
    else:
        names = ["teeth.sun", "simulation.real_time_factor", "sun_mesh.contact_ratio", "ring.mass_kg", "aero.enabled"]
        fut = cli.call_async(DescribeParameters.Request(names=names))
        rclpy.spin_until_future_complete(node, fut, timeout_sec=10)
        if fut.result() is None:
            fail("describe_parameters: no answer")
        else:
            d = {p.name: p for p in fut.result().descriptors}
            if not d["teeth.sun"].read_only or not d["ring.mass_kg"].read_only:
                fail("structural parameters not read_only")
            if d["simulation.real_time_factor"].read_only or d["aero.enabled"].read_only:
                fail("runtime parameters read_only")
            if "Unit: kg" not in d["ring.mass_kg"].description:
                fail(f"ring.mass_kg description: {d['ring.mass_kg'].description!r}")
            r = d["sun_mesh.contact_ratio"].floating_point_range
            if len(r) != 1 or (r[0].from_value, r[0].to_value) != (1.0, 2.0):
                fail(f"sun_mesh.contact_ratio range: {r}")
            r = d["simulation.real_time_factor"].floating_point_range
            if len(r) != 1 or (r[0].from_value, r[0].to_value) != (0.0, 1000.0):
                fail(f"simulation.real_time_factor range: {r}")
            for p in d.values():
                if not p.description or "missing" in p.description:
                    fail(f"{p.name}: description {p.description!r}")

    # Gap 5: ~/get_type_description.
    tcli = node.create_client(GetTypeDescription, f"{NS}/{NAME}/get_type_description")
    if not tcli.wait_for_service(timeout_sec=10):
        fail("get_type_description not available")
    else:
        want = reference_hash("gearbox_msgs/msg/ToothForces")
        req = GetTypeDescription.Request(
            type_name="gearbox_msgs/msg/ToothForces", type_hash=want or "", include_type_sources=True
        )
        fut = tcli.call_async(req)
        rclpy.spin_until_future_complete(node, fut, timeout_sec=10)
        r = fut.result()
        if r is None or not r.successful:
            fail(f"get_type_description failed: {r and r.failure_reason}")
        else:
            if r.type_description.type_description.type_name != "gearbox_msgs/msg/ToothForces":
                fail(f"described {r.type_description.type_description.type_name}")
            refs = [t.type_name for t in r.type_description.referenced_type_descriptions]
            if refs != ["builtin_interfaces/msg/Time", "std_msgs/msg/Header"]:
                fail(f"referenced types {refs}")
            if not any(s.type_name == "gearbox_msgs/msg/ToothForces" and "sun_drive_force_n" in s.raw_file_contents
                       for s in r.type_sources):
                fail("no ToothForces source")
        fut = tcli.call_async(GetTypeDescription.Request(type_name="x/msg/Y", type_hash="RIHS01_" + "0" * 64))
        rclpy.spin_until_future_complete(node, fut, timeout_sec=10)
        if fut.result() is None or fut.result().successful:
            fail("get_type_description accepted an unknown hash")

    # Gap 4: rosout logger name. A NaN command makes the node warn.
    pub = node.create_publisher(Float64, f"{NS}/carrier_torque", 10)
    end = time.monotonic() + 10
    while time.monotonic() < end and not any(m.name == LOGGER and m.level == Log.WARN for m in logs):
        pub.publish(Float64(data=math.nan))
        rclpy.spin_once(node, timeout_sec=0.2)
    names = sorted({m.name for m in logs})
    if LOGGER not in names or any(n == NAME for n in names):
        fail(f"rosout logger names {names}")

    out = {"ok": not failures, "failures": failures, "topics": topics, "endpoints": endpoints}
    print(json.dumps(out))
    node.destroy_node()
    rclpy.shutdown()
    return 0 if not failures else 1


if __name__ == "__main__":
    sys.exit(main())
