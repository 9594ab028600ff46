#!/usr/bin/env python3
"""What RViz and Foxglove get from gearbox-sim, decoded by rclpy on Fast DDS.

Subscribes to the gear-set MarkerArray (<ns>/gear_markers) and /tf, and to
the telemetry (<ns>/state, <ns>/mesh_states) to check them against: frame
ids, the markers of every gear and mesh, contact-state colours equal to the
mesh states at the same stamp, planet positions (displacements x100), and
the housing -> carrier rotation equal to `state.carrier_angle_rad`. Midway
it sends a negative carrier torque (rclpy publisher), so the meshes turn
from DRIVE (green) to BACK (blue) and the colours must follow.

Run by tests/rviz.rs inside a private network namespace, with the colcon
install of msg/ (gearbox_msgs, tf2_msgs) sourced. Prints one JSON line;
exits 0 when every check passed.
"""
import json
import math
import os
import sys
import time

import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy, DurabilityPolicy, HistoryPolicy
from std_msgs.msg import Float64
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import Marker, MarkerArray
from gearbox_msgs.msg import GearboxState, MeshStates

NS = os.environ.get("GEARBOX_NS", "/gearbox")
PLANETS = 3
EXAGGERATION = 100.0
# Geometry of the paper example (launch_configs/paper_example.yaml).
CENTRE_DISTANCE_M = 0.294
PLANET_ANGLES = [2 * math.pi * j / PLANETS for j in range(PLANETS)]
# Contact-state colours (src/schematic): SEPARATED, DRIVE, BACK, WEDGED.
STATE_RGB = [(150, 150, 150), (60, 180, 75), (70, 130, 230), (230, 40, 40)]
# Markers per namespace: shared bodies once, per planet, per mesh.
EXPECTED = {
    "ring": 1, "sun": 1, "carrier": 1, "gravity": 1,
    "planets": PLANETS, "planet_bearings": PLANETS, "planet_bearing_loads": PLANETS,
    "planet_labels": PLANETS, "mesh_forces": 4 * PLANETS, "mesh_contacts": 2 * PLANETS,
}

failures = []


def check(ok, what):
    if not ok and len(failures) < 30:
        failures.append(what)
    return ok


def stamp_ns(h):
    return h.stamp.sec * 1_000_000_000 + h.stamp.nanosec


def drain(sub, into):
    """Takes every waiting message (rclpy's executor manages fewer than the 1 kHz topics carry)."""
    while True:
        with sub.handle:
            got = sub.handle.take_message(sub.msg_type, sub.raw)
        if got is None:
            return
        into.append(got[0])


def colour_of(m):
    return tuple(round(c * 255) for c in (m.color.r, m.color.g, m.color.b))


def main():
    rclpy.init()
    node = rclpy.create_node("rviz_peer", namespace="/test")
    reliable = lambda depth: QoSProfile(
        reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
        history=HistoryPolicy.KEEP_LAST, depth=depth)
    noop = lambda _m: None
    subs = {
        "markers": node.create_subscription(MarkerArray, NS + "/gear_markers", noop, reliable(50)),
        # tf2_ros::TransformListener's QoS.
        "tf": node.create_subscription(TFMessage, "/tf", noop, reliable(100)),
        "state": node.create_subscription(GearboxState, NS + "/state", noop, reliable(5000)),
        "mesh": node.create_subscription(MeshStates, NS + "/mesh_states", noop, reliable(5000)),
    }
    torque = node.create_publisher(Float64, NS + "/carrier_torque", reliable(10))
    got = {k: [] for k in subs}
    deadline = time.monotonic() + 60.0
    sent_at = None
    while time.monotonic() < deadline:
        for k, s in subs.items():
            drain(s, got[k])
        if sent_at is None and len(got["markers"]) >= 30:
            # Reverse torque: every mesh goes to BACK contact.
            torque.publish(Float64(data=-180000.0))
            sent_at = len(got["markers"])
        if sent_at is not None and len(got["markers"]) >= sent_at + 60:
            break
        time.sleep(0.002)
    # Telemetry for the last stamps may still be in flight.
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        for k, s in subs.items():
            drain(s, got[k])
        time.sleep(0.005)

    states = {stamp_ns(m.header): m for m in got["state"]}
    meshes = {stamp_ns(m.header): m for m in got["mesh"]}
    arrays = got["markers"]
    tfs = got["tf"]
    check(len(arrays) >= 60, f"only {len(arrays)} marker arrays")
    check(len(tfs) >= 60, f"only {len(tfs)} /tf messages")

    # /tf: one transform, housing -> carrier, a rotation by the carrier angle.
    tf_checked = 0
    for i, msg in enumerate(tfs):
        if not check(len(msg.transforms) == 1, f"/tf {i}: {len(msg.transforms)} transforms"):
            continue
        t = msg.transforms[0]
        check(t.header.frame_id == "gearbox_housing", f"/tf parent {t.header.frame_id!r}")
        check(t.child_frame_id == "gearbox_carrier", f"/tf child {t.child_frame_id!r}")
        s = states.get(stamp_ns(t.header))
        if s is None:
            continue
        phi = s.carrier_angle_rad
        r, tr = t.transform.rotation, t.transform.translation
        check(abs(r.x) < 1e-12 and abs(r.y) < 1e-12, f"/tf rotation not about z: {r}")
        check(abs(r.z - math.sin(phi / 2)) < 1e-9 and abs(r.w - math.cos(phi / 2)) < 1e-9,
              f"/tf rotation {r} vs carrier angle {phi}")
        check(tr.x == 0.0 and tr.y == 0.0 and tr.z == 0.0, f"/tf translation {tr}")
        tf_checked += 1
    check(tf_checked >= 50, f"only {tf_checked} /tf messages matched a state stamp")
    gaps = [stamp_ns(b.transforms[0].header) - stamp_ns(a.transforms[0].header) for a, b in zip(tfs, tfs[1:])]
    check(all(33_000_000 <= g <= 34_000_000 for g in gaps), f"/tf not at 30 Hz of sim time: {sorted(set(gaps))[:5]}")

    # Markers.
    seen_states = set()
    checked = 0
    for i, arr in enumerate(arrays):
        markers = list(arr.markers)
        if markers and markers[0].action == Marker.DELETEALL:
            check(i == 0, f"array {i}: DELETEALL after the first array")
            markers = markers[1:]
        counts = {}
        for m in markers:
            counts[m.ns] = counts.get(m.ns, 0) + 1
            check(m.header.frame_id == "gearbox_carrier", f"marker {m.ns}/{m.id} in {m.header.frame_id!r}")
            check(m.action == Marker.ADD, f"marker {m.ns}/{m.id} action {m.action}")
        check(counts == EXPECTED, f"array {i}: markers per namespace {counts}")
        stamps = {stamp_ns(m.header) for m in markers}
        if not check(len(stamps) == 1, f"array {i}: stamps {stamps}"):
            continue
        t = stamps.pop()
        s, ms = states.get(t), meshes.get(t)
        if s is None or ms is None:
            continue
        checked += 1
        by = {(m.ns, m.id): m for m in markers}
        for j in range(PLANETS):
            for k, st in enumerate([ms.sun_state[j], ms.ring_state[j]]):
                seen_states.add(st)
                c = by[("mesh_contacts", 2 * j + k)]
                check(c.type == Marker.SPHERE, f"contact type {c.type}")
                check(colour_of(c) == STATE_RGB[st], f"t={t}: mesh {j}/{k} state {st} drawn {colour_of(c)}")
                for a in range(2):
                    f = by[("mesh_forces", 4 * j + 2 * k + a)]
                    check(f.type == Marker.ARROW and len(f.points) == 2, f"force arrow {f.type}/{len(f.points)}")
                    check(colour_of(f) == STATE_RGB[st], f"t={t}: arrow of mesh {j}/{k} drawn {colour_of(f)}")
            # Planet centre: pin plus 100x its (zeta, eta) displacement.
            zi = list(s.names).index(f"planet_{j + 1}.zeta")
            zeta, eta = s.position_m[zi], s.position_m[zi + 1]
            psi = PLANET_ANGLES[j]
            ex = CENTRE_DISTANCE_M * math.cos(psi) + EXAGGERATION * (zeta * math.cos(psi) - eta * math.sin(psi))
            ey = CENTRE_DISTANCE_M * math.sin(psi) + EXAGGERATION * (zeta * math.sin(psi) + eta * math.cos(psi))
            p = by[("planets", j)]
            check(p.type == Marker.LINE_STRIP and len(p.points) > 10, f"planet outline {p.type}")
            check(abs(p.pose.position.x - ex) < 1e-9 and abs(p.pose.position.y - ey) < 1e-9,
                  f"planet {j + 1} at ({p.pose.position.x}, {p.pose.position.y}), expected ({ex}, {ey})")
        g = by[("gravity", 0)]
        phi = s.carrier_angle_rad
        gx, gy = g.points[1].x - g.points[0].x, g.points[1].y - g.points[0].y
        n = math.hypot(gx, gy)
        check(n > 0 and abs(gx / n + math.sin(phi)) < 1e-9 and abs(gy / n + math.cos(phi)) < 1e-9,
              f"gravity arrow ({gx}, {gy}) at carrier angle {phi}")
    check(checked >= 50, f"only {checked} marker arrays matched telemetry stamps")
    check({1, 2} <= seen_states, f"contact states seen: {sorted(seen_states)} (want DRIVE and BACK)")

    node.destroy_node()
    rclpy.shutdown()
    print(json.dumps({
        "ok": not failures, "failures": failures, "marker_arrays": len(arrays), "tf": len(tfs),
        "matched_arrays": checked, "matched_tf": tf_checked, "states_seen": sorted(seen_states),
    }))
    return 0 if not failures else 1


if __name__ == "__main__":
    sys.exit(main())
