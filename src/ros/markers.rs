//! The gear-set schematic of the Rerun views as a
//! `visualization_msgs/MarkerArray` for RViz and Foxglove: the same
//! [`crate::schematic`] frame, drawn in the carrier frame in metres, with
//! displacements exaggerated and contact-state colours as in the replay.
//!
//! Every array carries every marker (namespaces below, ids from 0 per
//! planet or mesh), so a viewer that joins late has the whole picture at
//! once; the first one after start or reset begins with a DELETEALL, so
//! markers of an earlier run do not linger. [`MarkerBuilder::update`]
//! rewrites poses, arrow end points and colours in place.

use super::wire::{
    ColorRGBA, Header, Marker, MarkerArray, Point, Pose, RosDuration, TickParts, Time, Vector3, CARRIER_FRAME_ID,
};
use crate::schematic::{self, DofIndex, Geometry, Schematic};

/// Marker namespaces: outlines, arrows and points of the schematic.
pub const NS_RING: &str = "ring";
pub const NS_SUN: &str = "sun";
pub const NS_CARRIER: &str = "carrier";
/// One per planet (id = planet index from 0).
pub const NS_PLANETS: &str = "planets";
pub const NS_PLANET_BEARINGS: &str = "planet_bearings";
pub const NS_BEARING_LOADS: &str = "planet_bearing_loads";
pub const NS_LABELS: &str = "planet_labels";
/// Four per planet (id = 4 j + i: sun drive, sun back, ring drive, ring back).
pub const NS_MESH_FORCES: &str = "mesh_forces";
/// Two per planet (id = 2 j: sun mesh, 2 j + 1: ring mesh), coloured by contact state.
pub const NS_MESH_CONTACTS: &str = "mesh_contacts";
pub const NS_GRAVITY: &str = "gravity";

/// Segments of a drawn circle.
const CIRCLE_SEGMENTS: usize = 72;
/// Line width of the outlines (m).
const OUTLINE_M: f64 = 0.005;

/// Builds the marker array for one gear set; see the module docs.
pub struct MarkerBuilder {
    schematic: Schematic,
    dofs: Option<DofIndex>,
    /// The next message starts with a DELETEALL.
    pending_delete: bool,
    delete_all: Marker,
    msg: MarkerArray,
}

fn point([x, y]: [f64; 2]) -> Point {
    Point { x, y, z: 0.0 }
}

fn add(a: [f64; 2], b: [f64; 2], k: f64) -> [f64; 2] {
    [a[0] + k * b[0], a[1] + k * b[1]]
}

impl MarkerBuilder {
    /// Markers of the gear set `geometry`, displacements `exaggeration`
    /// times larger, in `frame_id` (the telemetry's, `gearbox_carrier`).
    pub fn new(geometry: Geometry, exaggeration: f64, frame_id: &str) -> Self {
        let g = &geometry;
        let n = g.planets();
        let header = Header {
            stamp: Time::default(),
            frame_id: frame_id.to_string(),
        };
        let marker = |ns: &str, id: usize, type_: i32, scale: [f64; 3], rgba: [u8; 4]| Marker {
            header: header.clone(),
            ns: ns.to_string(),
            id: id as i32,
            type_,
            action: Marker::ADD,
            pose: Pose::default(),
            scale: Vector3 {
                x: scale[0],
                y: scale[1],
                z: scale[2],
            },
            color: ColorRGBA::from_rgba8(rgba),
            // Forever: each array replaces the last.
            lifetime: RosDuration::default(),
            ..Default::default()
        };
        let opaque = |[r, g, b]: [u8; 3]| [r, g, b, 255];
        let outline = |ns: &str, id: usize, r_m: f64, rgb: [u8; 3], width: f64| Marker {
            points: schematic::circle(r_m, CIRCLE_SEGMENTS).map(point).collect(),
            ..marker(ns, id, Marker::LINE_STRIP, [width, 0.0, 0.0], opaque(rgb))
        };
        let arrow = |ns: &str, id: usize, shaft: f64, rgb: [u8; 3]| Marker {
            points: vec![Point::default(); 2],
            ..marker(ns, id, Marker::ARROW, [shaft, 2.5 * shaft, 3.0 * shaft], opaque(rgb))
        };
        let delete_all = Marker {
            header: header.clone(),
            action: Marker::DELETEALL,
            ..Default::default()
        };
        let mut markers = vec![];
        markers.push(outline(
            NS_RING,
            0,
            g.ring_pitch_radius_m,
            schematic::RING_RGB,
            OUTLINE_M,
        ));
        markers.push(outline(NS_SUN, 0, g.sun_pitch_radius_m, schematic::SUN_RGB, OUTLINE_M));
        markers.push(Marker {
            points: g
                .planet_angles_rad
                .iter()
                .flat_map(|psi| {
                    [
                        [0.0, 0.0],
                        [g.centre_distance_m * psi.cos(), g.centre_distance_m * psi.sin()],
                    ]
                })
                .map(point)
                .collect(),
            ..marker(
                NS_CARRIER,
                0,
                Marker::LINE_LIST,
                [0.03, 0.0, 0.0],
                schematic::CARRIER_RGBA,
            )
        });
        for j in 0..n {
            let rgb = schematic::planet_rgb(j + 1);
            markers.push(outline(NS_PLANETS, j, g.planet_pitch_radius_m, rgb, OUTLINE_M));
            markers.push(outline(
                NS_PLANET_BEARINGS,
                j,
                0.3 * g.planet_pitch_radius_m,
                schematic::BEARING_RGB,
                0.6 * OUTLINE_M,
            ));
            markers.push(arrow(NS_BEARING_LOADS, j, 0.008, schematic::BEARING_RGB));
            markers.push(Marker {
                text: format!("planet {}", j + 1),
                // scale.z: text height.
                ..marker(NS_LABELS, j, Marker::TEXT_VIEW_FACING, [0.0, 0.0, 0.05], opaque(rgb))
            });
            for i in 0..4 {
                markers.push(arrow(NS_MESH_FORCES, 4 * j + i, 0.006, schematic::STATE_RGB[0]));
            }
            for k in 0..2 {
                markers.push(marker(
                    NS_MESH_CONTACTS,
                    2 * j + k,
                    Marker::SPHERE,
                    [0.03; 3],
                    opaque(schematic::STATE_RGB[0]),
                ));
            }
        }
        markers.push(arrow(NS_GRAVITY, 0, 0.01, schematic::GRAVITY_RGB));
        MarkerBuilder {
            schematic: Schematic::new(geometry, exaggeration),
            dofs: None,
            pending_delete: true,
            delete_all,
            msg: MarkerArray { markers },
        }
    }

    /// For the telemetry's frame, [`CARRIER_FRAME_ID`].
    pub fn in_carrier_frame(geometry: Geometry, exaggeration: f64) -> Self {
        Self::new(geometry, exaggeration, CARRIER_FRAME_ID)
    }

    /// The next message starts with a DELETEALL again (after a reset).
    pub fn restart(&mut self) {
        self.pending_delete = true;
    }

    /// Lays out one tick into the array, in place (no allocation).
    pub fn update(&mut self, parts: &TickParts<'_>) {
        let n = self.schematic.planets();
        let names = parts.state.map_or(&[][..], |s| s.names.as_slice());
        if self.dofs.is_none() {
            self.dofs = Some(DofIndex::from_names(names, n));
        }
        let stamp = parts.stamp().unwrap_or_default();
        let g = &self.schematic.geometry;
        let (k, rp, rs) = (g.metres_per_newton(), g.planet_pitch_radius_m, g.sun_pitch_radius_m);
        let f = self
            .schematic
            .update(&parts.frame_input(), self.dofs.as_ref().expect("set above"));
        let ms = &mut self.msg.markers;
        self.delete_all.header.stamp = stamp;
        for m in ms.iter_mut() {
            m.header.stamp = stamp;
        }
        // Order as built in `new`.
        let mut it = ms.iter_mut();
        let mut next = || it.next().expect("markers laid out in `new`");
        next().pose.position = point(f.ring_m);
        next().pose.position = point(f.sun_m);
        next().pose.position = point(f.carrier_m);
        for p in &f.planets {
            next().pose.position = point(p.centre_m);
            next().pose.position = point(p.centre_m);
            let b = next();
            b.points[0] = point(p.centre_m);
            b.points[1] = point(add(p.centre_m, p.bearing_n, k));
            let label = next();
            label.pose.position = point(add(p.centre_m, [0.0, 1.0], 1.15 * rp));
            for a in &p.arrows {
                let m = next();
                m.points[0] = point(a.origin_m);
                m.points[1] = point(add(a.origin_m, a.force_n, k));
                m.color = ColorRGBA::from_rgb8(schematic::state_rgb(a.state));
            }
            for (at, state) in [(p.sun_contact_m, p.sun_state), (p.ring_contact_m, p.ring_state)] {
                let m = next();
                m.pose.position = point(at);
                m.color = ColorRGBA::from_rgb8(schematic::state_rgb(state));
            }
        }
        let gr = next();
        gr.points[1] = point(add([0.0, 0.0], f.gravity_dir, 0.5 * rs));
    }

    /// The array as last laid out.
    pub fn array(&self) -> &MarkerArray {
        &self.msg
    }

    /// A copy of the array to publish (publishers take ownership), led by
    /// a DELETEALL the first time after start or [`Self::restart`].
    pub fn message(&mut self) -> MarkerArray {
        let mut markers = Vec::with_capacity(self.msg.markers.len() + 1);
        if std::mem::take(&mut self.pending_delete) {
            markers.push(self.delete_all.clone());
        }
        markers.extend_from_slice(&self.msg.markers);
        MarkerArray { markers }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros::wire::{MeshStates, TickMessages};
    use crate::schematic::state_rgb;

    #[test]
    fn markers_per_gear_and_mesh_coloured_by_state_with_one_delete_all() {
        let geo = Geometry::default_config();
        let mut b = MarkerBuilder::in_carrier_frame(geo, 100.0);
        let mut m = TickMessages::new(vec![]);
        let t = Time { sec: 2, nanosec: 5 };
        m.state.header.stamp = t;
        m.mesh_states.header.stamp = t;
        m.tooth_forces.header.stamp = t;
        m.bearing_loads.header.stamp = t;
        m.state.position_m = vec![0.0; 18];
        m.mesh_states.sun_state = vec![MeshStates::DRIVE, MeshStates::BACK, MeshStates::WEDGED];
        m.mesh_states.ring_state = vec![MeshStates::SEPARATED; 3];
        m.tooth_forces.sun_drive_force_n = vec![1e5; 3];
        b.update(&TickParts::all(&m));
        let first = b.message();
        assert_eq!(first.markers[0].action, Marker::DELETEALL);
        let second = b.message();
        assert!(second.markers.iter().all(|m| m.action == Marker::ADD));
        assert_eq!(second.markers.len(), first.markers.len() - 1);
        let count = |ns: &str| second.markers.iter().filter(|m| m.ns == ns).count();
        for (ns, n) in [
            (NS_RING, 1),
            (NS_SUN, 1),
            (NS_CARRIER, 1),
            (NS_GRAVITY, 1),
            (NS_PLANETS, 3),
            (NS_PLANET_BEARINGS, 3),
            (NS_BEARING_LOADS, 3),
            (NS_LABELS, 3),
            (NS_MESH_FORCES, 12),
            (NS_MESH_CONTACTS, 6),
        ] {
            assert_eq!(count(ns), n, "{ns}");
        }
        let find = |ns: &str, id: i32| second.markers.iter().find(|m| m.ns == ns && m.id == id).unwrap();
        for j in 0..3 {
            let sun = m.mesh_states.sun_state[j];
            let c = find(NS_MESH_CONTACTS, 2 * j as i32);
            assert_eq!(c.color, ColorRGBA::from_rgb8(state_rgb(sun)));
            assert_eq!(
                find(NS_MESH_FORCES, 4 * j as i32).color,
                ColorRGBA::from_rgb8(state_rgb(sun))
            );
            assert_eq!(
                find(NS_MESH_CONTACTS, 2 * j as i32 + 1).color,
                ColorRGBA::from_rgb8(state_rgb(MeshStates::SEPARATED))
            );
            // The sun drive arrow is 0.1 m long at the nominal load, scaled.
            let a = find(NS_MESH_FORCES, 4 * j as i32);
            let len = (a.points[1].x - a.points[0].x).hypot(a.points[1].y - a.points[0].y);
            let want = 1e5 * b.schematic.geometry.metres_per_newton();
            assert!((len - want).abs() < 1e-12, "{len} vs {want}");
        }
        assert!(second
            .markers
            .iter()
            .all(|m| m.header.frame_id == CARRIER_FRAME_ID && m.header.stamp == t));
        b.restart();
        assert_eq!(b.message().markers[0].action, Marker::DELETEALL);
    }
}
