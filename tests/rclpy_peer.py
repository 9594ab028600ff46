#!/usr/bin/env python3
"""An rclpy peer for gearbox-sim: ROS 2 Jazzy's Python client on Fast DDS
(rmw_fastrtps_cpp, the PyPI ros-jazzy-* wheels), gearbox_msgs colcon-built
from msg/.

Does what a ROS 2 user's tools do and reports what it saw; tests/rclpy.rs runs
it inside a private network namespace next to `gearbox-sim run` and checks the
report (one JSON line on stdout):
  - every topic, subscribed with the QoS `ros2 topic echo` picks (matched to
    the publishers' offered QoS), rates measured over a wall-clock window;
  - a carrier torque step and a rejected NaN command;
  - pause, step, resume and reset (std_srvs/Trigger);
  - list, get and set on the parameter services;
  - the ROS graph: node, topics and types, publishers, subscriptions and
    services by node.
rclpy's executor cannot keep up with several 1 kHz topics, so the telemetry
subscriptions live on a second node that no executor spins, drained with
take_message by a thread; the executor only runs the service clients. The
thread takes serialized messages (deserializing six 1 kHz streams in Python
would be the bottleneck) and reads the header stamp from the CDR bytes; the
messages a check looks into are deserialized by rclpy when taken.
Environment: GEARBOX_NS (the node's namespace), ROS_DOMAIN_ID.
"""
import json
import math
import os
import struct
import sys
import threading
import time

import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from diagnostic_msgs.msg import DiagnosticArray
from gearbox_msgs.msg import BearingLoads, GearboxState, MeshStates, ToothForces, Vibration
from rcl_interfaces.msg import Log, Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

NS = os.environ.get("GEARBOX_NS", "/gearbox")
NODE = "gearbox_sim"
TELEMETRY = {
    "tooth_forces": ToothForces,
    "bearing_loads": BearingLoads,
    "mesh_states": MeshStates,
    "state": GearboxState,
    "vibration": Vibration,
}
TOPICS = {f"{NS}/{k}": v for k, v in TELEMETRY.items()}
TOPICS.update({"/clock": Clock, "/diagnostics": DiagnosticArray, "/rosout": Log})


def type_name(cls):
    """`pkg/msg/Type`, as the ROS graph names it."""
    return cls.__module__.split(".")[0] + "/msg/" + cls.__name__


def stamp_ns(msg):
    t = msg.clock if isinstance(msg, Clock) else msg.header.stamp
    return t.sec * 1_000_000_000 + t.nanosec


def raw_stamp_ns(data):
    """The leading builtin_interfaces/Time (header.stamp, or Clock.clock) of a
    serialized message: after the 4-byte CDR encapsulation header."""
    sec, nanosec = struct.unpack_from("<iI" if data[1] == 1 else ">iI", data, 4)
    return sec * 1_000_000_000 + nanosec


def echo_qos(node, topic):
    """The QoS `ros2 topic echo` subscribes with (ros2topic's choose_qos):
    depth 10, reliable only if every publisher offers it, transient local only
    if every publisher offers it."""
    pubs = node.get_publishers_info_by_topic(topic)
    qos = QoSProfile(depth=10)
    if pubs and all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in pubs):
        qos.reliability = ReliabilityPolicy.RELIABLE
    else:
        qos.reliability = ReliabilityPolicy.BEST_EFFORT
    if pubs and all(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in pubs):
        qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
    else:
        qos.durability = DurabilityPolicy.VOLATILE
    return qos, [(p.node_name, p.node_namespace, p.topic_type) for p in pubs]


class Drain:
    """Takes every message of the telemetry subscriptions in a thread."""

    def __init__(self, subs):
        self.subs = subs
        self.lock = threading.Lock()
        self.got = {t: [] for t in subs}
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.thread.start()

    def run(self):
        while not self.stop.is_set():
            idle = True
            for topic, sub in self.subs.items():
                with sub.handle:
                    taken = sub.handle.take_message(sub.msg_type, sub.raw)
                if taken is not None:
                    idle = False
                    with self.lock:
                        self.got[topic].append((time.monotonic(), bytes(taken[0])))
            if idle:
                time.sleep(0.0002)

    def take(self, topic):
        """Everything received on `topic` since the last take, deserialized."""
        with self.lock:
            out, self.got[topic] = self.got[topic], []
        return [deserialize_message(m, TOPICS[topic]) for _, m in out]

    def clear(self):
        with self.lock:
            for t in self.got:
                self.got[t] = []

    def window(self, secs):
        """Per topic: the serialized messages received over `secs`, and the
        wall time that took."""
        self.clear()
        start = time.monotonic()
        time.sleep(secs)
        with self.lock:
            out = {t: list(v) for t, v in self.got.items()}
        return out, time.monotonic() - start


def mean_sun_drive(msgs):
    vals = [f for m in msgs for f in m.sun_drive_force_n]
    return sum(vals) / len(vals) if vals else float("nan")


def diag_value(arrays, key):
    vals = [kv.value for a in arrays for s in a.status for kv in s.values if kv.key == key]
    return vals[-1] if vals else None


class Peer:
    def __init__(self):
        rclpy.init()
        self.node = rclpy.create_node("gearbox_rclpy_peer", namespace="/test")
        self.listener = rclpy.create_node("gearbox_rclpy_listener", namespace="/test")
        self.report = {}

    def call(self, srv_type, name, request, timeout=10.0):
        client = self.node.create_client(srv_type, name)
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                raise RuntimeError(f"service {name} not available")
            future = client.call_async(request)
            rclpy.spin_until_future_complete(self.node, future, timeout_sec=timeout)
            if not future.done():
                raise RuntimeError(f"no response from {name}")
            return future.result()
        finally:
            self.node.destroy_client(client)

    def wait_for_graph(self, timeout=30.0):
        """Until the node is in the graph, publishes every topic and offers
        every world-control service (discovery brings endpoints one by one)."""
        deadline = time.monotonic() + timeout
        wanted = [f"{NS}/{s}" for s in ("pause", "step", "resume", "reset")] + [
            f"{NS}/{NODE}/{s}_parameters" for s in ("list", "get", "set")
        ]
        while time.monotonic() < deadline:
            if (
                (NODE, NS) in self.node.get_node_names_and_namespaces()
                and all(self.node.get_publishers_info_by_topic(t) for t in TOPICS)
                and all(
                    s in dict(self.node.get_service_names_and_types_by_node(NODE, NS)) for s in wanted
                )
            ):
                return
            time.sleep(0.1)
        raise RuntimeError(f"{NS}/{NODE} and its topics never appeared in the ROS graph")

    def graph(self):
        nodes = self.node.get_node_names_and_namespaces()
        topics = dict(self.node.get_topic_names_and_types())
        pubs = dict(self.node.get_publisher_names_and_types_by_node(NODE, NS))
        subs = dict(self.node.get_subscriber_names_and_types_by_node(NODE, NS))
        srvs = dict(self.node.get_service_names_and_types_by_node(NODE, NS))
        self.report["graph"] = {
            "node_found": (NODE, NS) in nodes,
            "nodes": [f"{ns.rstrip('/')}/{n}" for n, ns in nodes],
            "topic_types": {t: topics.get(t, []) for t in list(TOPICS) + [f"{NS}/carrier_torque", f"{NS}/aero_load"]},
            "expected_types": {t: [type_name(c)] for t, c in TOPICS.items()},
            "publishers_by_node": pubs,
            "subscriptions_by_node": subs,
            "services_by_node": srvs,
        }

    def subscribe(self):
        subs, offered = {}, {}
        for topic, cls in TOPICS.items():
            qos, pubs = echo_qos(self.node, topic)
            offered[topic] = {
                "reliability": qos.reliability.name,
                "durability": qos.durability.name,
                "publishers": pubs,
            }
            subs[topic] = self.listener.create_subscription(cls, topic, lambda _m: None, qos, raw=True)
        self.report["echo_qos"] = offered
        self.drain = Drain(subs)

    def rates(self):
        got, span = self.drain.window(3.0)
        out = {}
        for topic, items in got.items():
            raw = [m for _, m in items]
            entry = {"received": len(raw), "rate_hz": len(raw) / span, "wall_s": span}
            if topic in ("/diagnostics", "/rosout"):
                out[topic] = entry
                continue
            stamps = [raw_stamp_ns(m) for m in raw]
            steps = [b - a for a, b in zip(stamps, stamps[1:])]
            entry["min_stamp_step_ns"] = min(steps) if steps else None
            entry["stamps_increasing"] = all(s > 0 for s in steps)
            # Received vs published: one message per 1 ms tick of the span.
            entry["sim_span_s"] = (stamps[-1] - stamps[0]) * 1e-9 if stamps else 0.0
            entry["published_in_span"] = round(entry["sim_span_s"] * 1000) + 1 if stamps else 0
            if raw:
                first = deserialize_message(raw[0], TOPICS[topic])
                if topic != "/clock":
                    entry["frame_id"] = first.header.frame_id
                if topic.endswith("/vibration"):
                    entry["sample_rate_hz"] = first.sample_rate_hz
                    entry["samples_per_msg"] = len(first.accel_x_m_per_s2)
                if topic.endswith("/state"):
                    entry["dofs"] = len(first.names)
            out[topic] = entry
        self.report["rates"] = out

    def tooth_mean(self, settle=0.8, measure=0.3):
        time.sleep(settle)
        self.drain.take(f"{NS}/tooth_forces")
        time.sleep(measure)
        return mean_sun_drive(self.drain.take(f"{NS}/tooth_forces"))

    def commands(self):
        pub = self.node.create_publisher(Float64, f"{NS}/carrier_torque", 10)
        deadline = time.monotonic() + 10
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        base = self.tooth_mean(settle=0.2)
        pub.publish(Float64(data=270e3))
        after = self.tooth_mean()
        self.drain.take("/rosout")
        self.drain.take("/diagnostics")
        pub.publish(Float64(data=math.nan))
        time.sleep(1.5)
        logs = self.drain.take("/rosout")
        diags = self.drain.take("/diagnostics")
        still = self.tooth_mean(settle=0.0)
        self.report["commands"] = {
            "base_mean_n": base,
            "after_step_mean_n": after,
            "after_nan_mean_n": still,
            "rosout_warnings": [l.msg for l in logs if l.level == Log.WARN],
            "rosout_logger": sorted({l.name for l in logs}),
            "rejected_commands": diag_value(diags, "rejected_commands"),
        }

    def world_control(self):
        tf = f"{NS}/tooth_forces"
        r = {}
        r["pause"] = self.call(Trigger, f"{NS}/pause", Trigger.Request()).success
        time.sleep(0.2)
        self.drain.take(tf)
        time.sleep(0.3)
        r["while_paused"] = len(self.drain.take(tf))
        before = self.drain.take(tf)
        r["step"] = self.call(Trigger, f"{NS}/step", Trigger.Request()).success
        time.sleep(0.3)
        stepped = before + self.drain.take(tf)
        r["after_step"] = len(stepped)
        r["resume"] = self.call(Trigger, f"{NS}/resume", Trigger.Request()).success
        time.sleep(0.3)
        running = self.drain.take(tf)
        r["after_resume_300ms"] = len(running)
        if running and stepped:
            r["after_resume_sim_advance_s"] = (stamp_ns(running[-1]) - stamp_ns(stepped[-1])) * 1e-9
        r["before_reset_stamp_s"] = stamp_ns(running[-1]) * 1e-9 if running else None
        reset = self.call(Trigger, f"{NS}/reset", Trigger.Request())
        r["reset"] = reset.success
        r["reset_message"] = reset.message
        time.sleep(0.3)
        after = self.drain.take(tf)
        # The first messages may still be from before the reset.
        stamps = [stamp_ns(m) * 1e-9 for m in after]
        r["after_reset_min_stamp_s"] = min(stamps) if stamps else None
        r["after_reset_last_stamp_s"] = stamps[-1] if stamps else None
        self.report["world_control"] = r

    def parameters(self):
        node = f"{NS}/{NODE}"
        p = {}
        lst = self.call(ListParameters, f"{node}/list_parameters", ListParameters.Request())
        p["list_count"] = len(lst.result.names)
        p["list_has"] = {n: n in lst.result.names for n in ("simulation.tick_rate_hz", "gravity_enabled", "sun.mass_kg")}

        def get(names):
            res = self.call(GetParameters, f"{node}/get_parameters", GetParameters.Request(names=names))
            return [value(v) for v in res.values]

        p["get"] = get(["simulation.tick_rate_hz", "sun.mass_kg", "gravity_enabled"])

        def set_(name, v):
            res = self.call(
                SetParameters, f"{node}/set_parameters", SetParameters.Request(parameters=[Parameter(name=name, value=v)])
            )
            return {"successful": res.results[0].successful, "reason": res.results[0].reason}

        p["set_settable"] = set_("gravity_enabled", ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=True))
        p["get_after_set"] = get(["gravity_enabled"])
        p["set_structural"] = set_(
            "sun.mass_kg", ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=60.0)
        )
        p["get_after_refused"] = get(["sun.mass_kg"])
        self.report["parameters"] = p


def value(v):
    """A ParameterValue as plain JSON."""
    return {
        ParameterType.PARAMETER_BOOL: lambda: v.bool_value,
        ParameterType.PARAMETER_INTEGER: lambda: v.integer_value,
        ParameterType.PARAMETER_DOUBLE: lambda: v.double_value,
        ParameterType.PARAMETER_STRING: lambda: v.string_value,
    }.get(v.type, lambda: {"type": v.type})()


def main():
    peer = Peer()
    try:
        peer.wait_for_graph()
        peer.graph()
        peer.subscribe()
        time.sleep(1.0)  # matching
        peer.rates()
        peer.commands()
        peer.world_control()
        peer.parameters()
        peer.report["ok"] = True
    except Exception as e:  # reported, so the test shows how far it got
        peer.report["ok"] = False
        peer.report["error"] = f"{type(e).__name__}: {e}"
    peer.report["rmw"] = rclpy.get_rmw_implementation_identifier()
    print(json.dumps(peer.report, default=str))
    sys.stdout.flush()
    os._exit(0 if peer.report["ok"] else 1)


if __name__ == "__main__":
    main()
