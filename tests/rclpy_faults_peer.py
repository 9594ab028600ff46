#!/usr/bin/env python3
"""An rclpy peer for gearbox-sim's faults (issue 12): ROS 2 Jazzy's Python
client on Fast DDS, gearbox_msgs colcon-built from msg/. tests/rclpy_faults.rs
runs it inside a private network namespace next to `gearbox-sim run` (started
with a pending fault in its `faults:` configuration) and checks the report
(one JSON line on stdout).

What it does, as a condition-monitoring developer's tooling would:
  - subscribes to the faults topic late, transient local, and gets the
    configured fault;
  - with the simulation paused, compares runs of N stepped ticks from a
    reset: plain (A), after a batch of bad inject_fault requests (B: each
    refused with a reason; A and B must be bit-identical and the faults topic
    silent), and after a good one (C: a sun-tooth crack, which must change
    the tooth forces first at a tick where that tooth is in contact);
  - a second late-joining transient-local subscriber then sees the injected
    fault; clear_faults clears (and refuses an unknown name);
  - /diagnostics counts, /rosout warnings.
Telemetry is drained with take_message by a thread (rclpy's executor only
runs the service clients).
Environment: GEARBOX_NS, ROS_DOMAIN_ID, GEARBOX_STEPS (N).
"""
import json
import math
import os
import sys
import threading
import time

import rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from diagnostic_msgs.msg import DiagnosticArray
from gearbox_msgs.msg import FaultState, ToothContacts, ToothForces
from gearbox_msgs.srv import ClearFaults, InjectFault
from rcl_interfaces.msg import Log
from std_srvs.srv import Trigger

NS = os.environ.get("GEARBOX_NS", "/gearbox")
NODE = "gearbox_sim"
STEPS = int(os.environ.get("GEARBOX_STEPS", "200"))
SUN_TEETH = 16
CRACKED_TOOTH = 3


def latched():
    """What a ground-truth subscriber asks for: reliable, transient local."""
    return QoSProfile(
        depth=1,
        history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


def stamp_ns(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def plain(v):
    """JSON has no NaN: non-finite numbers as text."""
    return str(v) if isinstance(v, float) and not math.isfinite(v) else v


def fault_json(f):
    return {
        k: plain(getattr(f, k))
        for k in (
            "name",
            "kind",
            "gear",
            "mesh",
            "planet",
            "tooth",
            "severity",
            "onset_s",
            "depth_m",
            "length_fraction",
            "clearance_m",
            "tangential_m",
            "radial_m",
            "gap_m",
        )
    }


class Drain:
    """Takes every message of its subscriptions in a thread, serialized."""

    def __init__(self):
        self.lock = threading.Lock()
        self.subs = {}
        self.got = {}
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.thread.start()

    def add(self, key, sub):
        with self.lock:
            self.subs[key] = sub
            self.got[key] = []

    def run(self):
        while not self.stop.is_set():
            idle = True
            with self.lock:
                subs = list(self.subs.items())
            for key, sub in subs:
                with sub.handle:
                    taken = sub.handle.take_message(sub.msg_type, sub.raw)
                if taken is not None:
                    idle = False
                    with self.lock:
                        self.got[key].append(bytes(taken[0]))
            if idle:
                time.sleep(0.0002)

    def take(self, key):
        with self.lock:
            out, self.got[key] = self.got[key], []
        return out

    def count(self, key):
        with self.lock:
            return len(self.got[key])

    def wait(self, key, n, timeout=10.0):
        """Until `n` messages of `key` are waiting; returns them all (taken)."""
        deadline = time.monotonic() + timeout
        while self.count(key) < n and time.monotonic() < deadline:
            time.sleep(0.01)
        return self.take(key)


class Peer:
    def __init__(self):
        rclpy.init()
        self.node = rclpy.create_node("gearbox_faults_peer", namespace="/test")
        self.listener = rclpy.create_node("gearbox_faults_listener", namespace="/test")
        self.drain = Drain()
        self.clients = {}
        self.seen = {}
        self.report = {}

    def client(self, srv_type, name):
        if name not in self.clients:
            c = self.node.create_client(srv_type, name)
            if not c.wait_for_service(timeout_sec=20.0):
                raise RuntimeError(f"service {name} not available")
            self.clients[name] = c
        return self.clients[name]

    def call(self, srv_type, name, request, timeout=10.0):
        future = self.client(srv_type, name).call_async(request)
        rclpy.spin_until_future_complete(self.node, future, timeout_sec=timeout)
        if not future.done():
            raise RuntimeError(f"no response from {name}")
        return future.result()

    def trigger(self, what):
        r = self.call(Trigger, f"{NS}/{what}", Trigger.Request())
        if not r.success:
            raise RuntimeError(f"{what}: {r.message}")

    def wait_for_graph(self, timeout=30.0):
        deadline = time.monotonic() + timeout
        wanted = [f"{NS}/{s}" for s in ("pause", "step", "reset", "inject_fault", "clear_faults")]
        topics = [f"{NS}/{t}" for t in ("faults", "tooth_forces", "tooth_contacts")]
        while time.monotonic() < deadline:
            # Asking a node's services before discovery has brought the node raises.
            if (NODE, NS) not in self.node.get_node_names_and_namespaces():
                time.sleep(0.1)
                continue
            srvs = dict(self.node.get_service_names_and_types_by_node(NODE, NS))
            if all(s in srvs for s in wanted) and all(self.node.get_publishers_info_by_topic(t) for t in topics):
                self.report["service_types"] = {s: srvs[s] for s in wanted}
                pubs = self.node.get_publishers_info_by_topic(f"{NS}/faults")
                self.report["faults_offered_qos"] = [
                    {
                        "durability": p.qos_profile.durability.name,
                        "reliability": p.qos_profile.reliability.name,
                        "type": p.topic_type,
                    }
                    for p in pubs
                ]
                return
            time.sleep(0.1)
        raise RuntimeError(f"{NS}/{NODE}, its fault services and topics never appeared in the ROS graph")

    def subscribe(self, key, cls, topic, qos):
        self.drain.add(key, self.listener.create_subscription(cls, topic, lambda _m: None, qos, raw=True))

    def faults_msgs(self, key, n=0, timeout=0.0):
        """The faults messages received on `key` since the last call (waiting for `n`)."""
        raw = self.drain.wait(key, n, timeout) if n else self.drain.take(key)
        self.seen[key] = self.seen.get(key, 0) + len(raw)
        return [deserialize_message(m, FaultState) for m in raw]

    def run_steps(self):
        """N stepped ticks: the raw tooth forces and the decoded tooth contacts."""
        for _ in range(STEPS):
            self.trigger("step")
        forces = self.drain.wait("tooth_forces", STEPS)
        contacts = self.drain.wait("tooth_contacts", STEPS)
        return forces, [deserialize_message(m, ToothContacts) for m in contacts]

    def reset(self):
        self.trigger("reset")
        # Nothing is published while paused; drop what came before.
        time.sleep(0.3)
        self.drain.take("tooth_forces")
        self.drain.take("tooth_contacts")

    def inject(self, **fields):
        req = InjectFault.Request()
        for k, v in fields.items():
            setattr(req.fault, k, v)
        r = self.call(InjectFault, f"{NS}/inject_fault", req)
        return {"accepted": r.accepted, "reason": r.reason, "fault": fault_json(r.fault)}

    def clear(self, names):
        r = self.call(ClearFaults, f"{NS}/clear_faults", ClearFaults.Request(names=names))
        return {"accepted": r.accepted, "reason": r.reason, "cleared": list(r.cleared)}

    def main(self):
        self.wait_for_graph()
        # Late by construction: the node published its faults at start.
        self.subscribe("faults_1", FaultState, f"{NS}/faults", latched())
        first = self.faults_msgs("faults_1", 1, 10.0)
        self.report["initial"] = [[fault_json(f) for f in m.faults] for m in first]
        reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.subscribe("tooth_forces", ToothForces, f"{NS}/tooth_forces", reliable)
        self.subscribe("tooth_contacts", ToothContacts, f"{NS}/tooth_contacts", reliable)
        self.subscribe("diagnostics", DiagnosticArray, "/diagnostics", QoSProfile(depth=10))
        self.subscribe("rosout", Log, "/rosout", QoSProfile(depth=100))
        time.sleep(1.0)  # matching
        self.trigger("pause")
        changes = 1  # the start

        self.reset()
        changes += 1
        a, a_contacts = self.run_steps()

        self.reset()
        changes += 1
        self.faults_msgs("faults_1")  # the reset's republication
        bad = {
            "sun_tooth_99": dict(kind="crack", gear="sun", tooth=99, severity=0.3),
            "severity_1": dict(kind="crack", gear="sun", tooth=CRACKED_TOOTH, severity=1.0),
            "negative_clearance": dict(kind="carrier_ring_clearance", clearance_m=-1e-4, severity=0.2),
            "unknown_kind": dict(kind="dent", gear="sun", tooth=CRACKED_TOOTH, severity=0.3),
            "nan_severity": dict(kind="crack", gear="sun", tooth=CRACKED_TOOTH, severity=math.nan),
            "nan_onset": dict(kind="crack", gear="sun", tooth=CRACKED_TOOTH, severity=0.3, onset_s=math.nan),
            "planet_5": dict(kind="planet_bearing_wear", planet=5, clearance_m=1e-4, severity=0.2),
            "field_of_another_kind": dict(kind="crack", gear="sun", tooth=CRACKED_TOOTH, severity=0.3, gap_m=1e-4),
            "unknown_gear": dict(kind="crack", gear="carrier", tooth=CRACKED_TOOTH, severity=0.3),
            "name_in_use": dict(name="configured", kind="crack", gear="ring", tooth=2, severity=0.3),
        }
        self.report["bad"] = {k: self.inject(**v) for k, v in bad.items()}
        time.sleep(0.5)
        self.report["faults_after_bad"] = len(self.faults_msgs("faults_1"))
        b, _ = self.run_steps()

        self.reset()
        changes += 1
        self.faults_msgs("faults_1")
        good = self.inject(kind="crack", gear="sun", tooth=CRACKED_TOOTH, severity=0.5, onset_s=-1.0)
        self.report["good"] = good
        changes += 1
        after_good = self.faults_msgs("faults_1", 1, 5.0)
        self.report["faults_after_good"] = [[fault_json(f) for f in m.faults] for m in after_good]
        c, c_contacts = self.run_steps()

        # A subscriber joining now learns the current set.
        self.subscribe("faults_2", FaultState, f"{NS}/faults", latched())
        late = self.faults_msgs("faults_2", 1, 10.0)
        self.report["late_joiner"] = [[fault_json(f) for f in m.faults] for m in late]

        self.report["clear_unknown"] = self.clear(["no_such_fault"])
        self.report["clear_all"] = self.clear([])
        changes += 1
        cleared = self.faults_msgs("faults_2", 1, 5.0)
        self.report["after_clear"] = [[fault_json(f) for f in m.faults] for m in cleared]
        time.sleep(0.3)
        self.faults_msgs("faults_1")
        self.report["faults_1_total"] = self.seen["faults_1"]
        self.report["changes"] = changes

        self.compare(a, a_contacts, b, c, c_contacts)
        time.sleep(1.5)  # a diagnostics period
        diags = [deserialize_message(m, DiagnosticArray) for m in self.drain.take("diagnostics")]
        values = {kv.key: kv.value for d in diags[-1:] for s in d.status for kv in s.values}
        self.report["diagnostics"] = {k: values.get(k) for k in ("fault_requests_accepted", "fault_requests_refused")}
        logs = [deserialize_message(m, Log) for m in self.drain.take("rosout")]
        self.report["warnings"] = [l.msg for l in logs if l.level == Log.WARN]

    def compare(self, a, a_contacts, b, c, c_contacts):
        r = {"ticks": [len(a), len(b), len(c), len(a_contacts), len(c_contacts)]}
        r["a_equals_b"] = a == b
        fa = [deserialize_message(m, ToothForces) for m in a]
        fc = [deserialize_message(m, ToothForces) for m in c]

        def forces(m):
            return (m.sun_drive_force_n, m.sun_back_force_n, m.ring_drive_force_n, m.ring_back_force_n)

        first = next((k for k, (x, y) in enumerate(zip(fa, fc)) if forces(x) != forces(y)), None)
        r["first_difference"] = first
        if first is not None:
            r["first_difference_stamp_ns"] = stamp_ns(fc[first])
            by_stamp = {stamp_ns(m): m for m in c_contacts}

            def sun_has(k):
                m = by_stamp.get(stamp_ns(fc[k])) if 0 <= k < len(fc) else None
                if m is None:
                    return None
                return any(
                    t == CRACKED_TOOTH for mesh in m.meshes if mesh.mesh == 0 for t in mesh.gear_tooth
                )

            r["cracked_tooth_in_contact"] = {"at": sun_has(first), "before": sun_has(first - 1), "two_before": sun_has(first - 2)}
        # The contacts themselves: one entry per mesh, 1 or 2 pairs, in range.
        shapes = set()
        ok = True
        for m in c_contacts:
            shapes.add(tuple((e.mesh, e.planet, len(e.gear_tooth)) for e in m.meshes))
            for e in m.meshes:
                central = SUN_TEETH if e.mesh == 0 else None
                ok &= len(e.gear_tooth) == len(e.planet_tooth) and 1 <= len(e.gear_tooth) <= 2
                ok &= central is None or all(t < central for t in e.gear_tooth)
        r["contacts_well_formed"] = ok
        r["mesh_layout"] = sorted({tuple((e[0], e[1]) for e in s) for s in shapes})
        # Sun tooth indices seen at planet 0's sun mesh over the run (the
        # index advances one per mesh cycle, modulo 16).
        r["sun_teeth_seen_planet_0"] = sorted({t for m in c_contacts for t in m.meshes[0].gear_tooth})
        self.report["compare"] = r


def main():
    peer = Peer()
    try:
        peer.main()
        peer.report["ok"] = True
    except Exception as e:  # reported, so the test shows how far it got
        peer.report["ok"] = False
        peer.report["error"] = f"{type(e).__name__}: {e}"
    peer.report["rmw"] = rclpy.get_rmw_implementation_identifier()
    print(json.dumps(peer.report, default=str, allow_nan=False))
    sys.stdout.flush()
    os._exit(0 if peer.report["ok"] else 1)


if __name__ == "__main__":
    main()
