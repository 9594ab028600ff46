//! The gear-set schematic, independent of where it is drawn: the Rerun
//! views (`viz`) and the RViz/Foxglove markers (`ros::markers`) both lay
//! out one [`Frame`] per shown instant from the same telemetry, so they
//! show the same picture. Carrier frame, metres; no I/O, and
//! [`Schematic::update`] reuses its buffers.

pub mod geometry;
pub mod teeth;

pub use geometry::{Geometry, GeometrySource};

/// Displacements are drawn this many times larger by default (they are
/// micrometres on a metre-sized gear set).
pub const DEFAULT_EXAGGERATION: f64 = 100.0;

/// Contact states, as recorded (`MeshStates` constants) and shown.
pub const STATE_NAMES: [&str; 4] = ["SEPARATED", "DRIVE", "BACK", "WEDGED"];
/// Contact-state colours (sRGB): grey separated, green drive, blue back, red wedged.
pub const STATE_RGB: [[u8; 3]; 4] = [[150, 150, 150], [60, 180, 75], [70, 130, 230], [230, 40, 40]];
/// Planet bearings: their outline and their load arrow.
pub const BEARING_RGB: [u8; 3] = [160, 110, 200];
pub const RING_RGB: [u8; 3] = [120, 120, 140];
pub const SUN_RGB: [u8; 3] = [220, 170, 40];
/// Carrier arms (with alpha: drawn behind the planets).
pub const CARRIER_RGBA: [u8; 4] = [200, 200, 200, 90];
pub const GRAVITY_RGB: [u8; 3] = [235, 235, 235];

/// Planet `j`'s colour (1-based), shared by its outline in the schematic
/// and all its series, so a curve can be traced back to its planet. None
/// is red, green, blue or grey: those are the contact states.
pub fn planet_rgb(j: usize) -> [u8; 3] {
    const PALETTE: [[u8; 3]; 8] = [
        [255, 140, 20],
        [0, 200, 210],
        [230, 110, 200],
        [200, 200, 40],
        [160, 110, 230],
        [170, 110, 70],
        [255, 200, 150],
        [120, 230, 190],
    ];
    PALETTE[(j.max(1) - 1) % PALETTE.len()]
}

/// The colour of contact state `s` (out-of-range values as WEDGED's neighbour:
/// clamped to the last state).
pub fn state_rgb(s: u8) -> [u8; 3] {
    STATE_RGB[(s as usize).min(3)]
}

/// Points of a closed circle of radius `r` about the origin, first point
/// repeated at the end.
pub fn circle(r: f64, segments: usize) -> impl Iterator<Item = [f64; 2]> {
    (0..=segments).map(move |i| {
        let a = std::f64::consts::TAU * i as f64 / segments as f64;
        [r * a.cos(), r * a.sin()]
    })
}

/// Indices in the state vector of the coordinates the schematic draws.
#[derive(Debug, Clone, PartialEq)]
pub struct DofIndex {
    pub ring: [usize; 2],
    pub sun: [usize; 2],
    pub carrier: [usize; 2],
    /// Per planet: (zeta, eta).
    pub planets: Vec<[usize; 2]>,
}

impl DofIndex {
    /// The model's own layout (`model::Layout`).
    pub fn for_planets(planets: usize) -> Self {
        Self::from_names(&[], planets)
    }

    /// From coordinate names (`GearboxState::names`, e.g. `planet_2.zeta`),
    /// falling back to the model's layout for names not found.
    pub fn from_names(names: &[String], planets: usize) -> Self {
        let layout = crate::model::Layout::new(planets);
        let find = |name: &str, fallback: usize| names.iter().position(|n| n == name).unwrap_or(fallback);
        let pair = |body: &str, a: &str, b: &str, base: usize| {
            [
                find(&format!("{body}.{a}"), base),
                find(&format!("{body}.{b}"), base + 1),
            ]
        };
        DofIndex {
            carrier: pair("carrier", "x", "y", layout.carrier()),
            ring: pair("ring", "x", "y", layout.ring()),
            sun: pair("sun", "x", "y", layout.sun()),
            planets: (0..planets)
                .map(|j| pair(&format!("planet_{}", j + 1), "zeta", "eta", layout.planet(j)))
                .collect(),
        }
    }
}

/// One instant's telemetry, as slices; an empty (or short) slice draws as
/// zero force / SEPARATED / no displacement (filtered bags, cut files).
#[derive(Debug, Clone, Copy, Default)]
pub struct FrameInput<'a> {
    pub t_secs: f64,
    /// Model coordinates (m), indexed by [`DofIndex`].
    pub position_m: &'a [f64],
    /// `None`: from the nominal carrier speed and `t_secs`.
    pub carrier_angle_rad: Option<f64>,
    /// Per planet.
    pub sun_drive_n: &'a [f64],
    pub sun_back_n: &'a [f64],
    pub ring_drive_n: &'a [f64],
    pub ring_back_n: &'a [f64],
    pub sun_state: &'a [u8],
    pub ring_state: &'a [u8],
    pub bearing_radial_n: &'a [f64],
    pub bearing_tangential_n: &'a [f64],
}

/// A tooth force on a planet, drawn from its pitch point.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ForceArrow {
    pub origin_m: [f64; 2],
    /// The force (N), carrier frame; scale with [`Geometry::metres_per_newton`].
    pub force_n: [f64; 2],
    /// Contact state of the mesh it belongs to.
    pub state: u8,
}

/// One planet in the frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PlanetFrame {
    /// Nominal pin position plus the exaggerated displacement.
    pub centre_m: [f64; 2],
    /// Pitch points of the sun and ring meshes.
    pub sun_contact_m: [f64; 2],
    pub ring_contact_m: [f64; 2],
    pub sun_state: u8,
    pub ring_state: u8,
    /// Sun drive, sun back, ring drive, ring back.
    pub arrows: [ForceArrow; 4],
    /// Bearing load on the planet (N), carrier frame.
    pub bearing_n: [f64; 2],
}

/// The laid-out schematic of one instant.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Frame {
    pub t_secs: f64,
    /// Exaggerated displacements of the central members (m).
    pub ring_m: [f64; 2],
    pub sun_m: [f64; 2],
    pub carrier_m: [f64; 2],
    pub planets: Vec<PlanetFrame>,
    /// Carrier angle (rad): the carrier frame's rotation in the housing frame.
    pub carrier_angle_rad: f64,
    /// Unit gravity direction in the carrier frame: -(sin phi, cos phi)
    /// (model::build_forcing).
    pub gravity_dir: [f64; 2],
}

/// Lays out frames for one gear set.
#[derive(Debug, Clone)]
pub struct Schematic {
    pub geometry: Geometry,
    /// Displacements are drawn this many times larger.
    pub exaggeration: f64,
    pub frame: Frame,
}

impl Schematic {
    pub fn new(geometry: Geometry, exaggeration: f64) -> Self {
        let n = geometry.planets();
        Schematic {
            geometry,
            exaggeration,
            frame: Frame {
                planets: vec![PlanetFrame::default(); n],
                ..Default::default()
            },
        }
    }

    pub fn planets(&self) -> usize {
        self.frame.planets.len()
    }

    /// Lays out `input` into [`Self::frame`] (no allocation).
    pub fn update(&mut self, input: &FrameInput<'_>, dofs: &DofIndex) -> &Frame {
        let g = &self.geometry;
        let x = self.exaggeration;
        let pos = input.position_m;
        let disp = |ix: [usize; 2]| -> [f64; 2] {
            [
                pos.get(ix[0]).copied().unwrap_or(0.0) * x,
                pos.get(ix[1]).copied().unwrap_or(0.0) * x,
            ]
        };
        let get = |v: &[f64], j: usize| v.get(j).copied().unwrap_or(0.0);
        let f = &mut self.frame;
        f.t_secs = input.t_secs;
        f.ring_m = disp(dofs.ring);
        f.sun_m = disp(dofs.sun);
        f.carrier_m = disp(dofs.carrier);
        // Directions of the force on the planet in (radial, tangential),
        // from the mesh deflection gradients (model::elements::ToothMesh).
        let (sa, ca) = g.sun_pressure_angle_rad.sin_cos();
        let (ra, rca) = g.ring_pressure_angle_rad.sin_cos();
        let dirs = [[sa, ca], [sa, -ca], [-ra, rca], [-ra, -rca]];
        for (j, p) in f.planets.iter_mut().enumerate() {
            let (sp, cp) = g.planet_angles_rad[j].sin_cos();
            let (er, et) = ([cp, sp], [-sp, cp]);
            let [zeta, eta] = dofs.planets.get(j).map_or([0.0; 2], |&ix| disp(ix));
            let rc = g.centre_distance_m;
            let c = [
                rc * cp + zeta * er[0] + eta * et[0],
                rc * sp + zeta * er[1] + eta * et[1],
            ];
            let rp = g.planet_pitch_radius_m;
            p.centre_m = c;
            p.sun_contact_m = [c[0] - rp * er[0], c[1] - rp * er[1]];
            p.ring_contact_m = [c[0] + rp * er[0], c[1] + rp * er[1]];
            p.sun_state = input.sun_state.get(j).copied().unwrap_or(0);
            p.ring_state = input.ring_state.get(j).copied().unwrap_or(0);
            let forces = [
                get(input.sun_drive_n, j),
                get(input.sun_back_n, j),
                get(input.ring_drive_n, j),
                get(input.ring_back_n, j),
            ];
            for (i, a) in p.arrows.iter_mut().enumerate() {
                let (d, f) = (dirs[i], forces[i]);
                a.origin_m = if i < 2 { p.sun_contact_m } else { p.ring_contact_m };
                a.force_n = [f * (d[0] * er[0] + d[1] * et[0]), f * (d[0] * er[1] + d[1] * et[1])];
                a.state = if i < 2 { p.sun_state } else { p.ring_state };
            }
            let (fr, ft) = (get(input.bearing_radial_n, j), get(input.bearing_tangential_n, j));
            p.bearing_n = [fr * er[0] + ft * et[0], fr * er[1] + ft * et[1]];
        }
        let phi = input
            .carrier_angle_rad
            .unwrap_or(g.carrier_speed_rad_per_s * input.t_secs + g.initial_carrier_angle_rad);
        f.carrier_angle_rad = phi;
        f.gravity_dir = [-phi.sin(), -phi.cos()];
        &self.frame
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_places_planets_and_points_forces_along_the_line_of_action() {
        let geo = Geometry::default_config();
        let n = geo.planets();
        let mut s = Schematic::new(geo.clone(), 100.0);
        let layout = crate::model::Layout::new(n);
        let mut x = vec![0.0; layout.dim()];
        x[layout.planet(0)] = 1e-5; // planet 1 zeta: 10 um outwards
        let drive = vec![1000.0; n];
        let states = vec![1u8, 2, 3];
        let input = FrameInput {
            t_secs: 0.5,
            position_m: &x,
            carrier_angle_rad: Some(0.25),
            sun_drive_n: &drive,
            sun_state: &states,
            ..Default::default()
        };
        let f = s.update(&input, &DofIndex::for_planets(n)).clone();
        let p0 = f.planets[0];
        let (sp, cp) = geo.planet_angles_rad[0].sin_cos();
        let r = geo.centre_distance_m + 1e-3; // x100
        assert!((p0.centre_m[0] - r * cp).abs() < 1e-12 && (p0.centre_m[1] - r * sp).abs() < 1e-12);
        assert_eq!(p0.sun_state, 1);
        assert_eq!(f.planets[2].sun_state, 3);
        assert_eq!(f.planets[2].ring_state, 0, "missing states draw as SEPARATED");
        // The sun drive force has magnitude 1000 N, at the pressure angle
        // to the tangential direction.
        let a = p0.arrows[0];
        assert!((a.force_n[0].hypot(a.force_n[1]) - 1000.0).abs() < 1e-9);
        assert_eq!(a.origin_m, p0.sun_contact_m);
        assert_eq!(p0.arrows[2].force_n, [0.0, 0.0]);
        assert_eq!(f.carrier_angle_rad, 0.25);
        assert!((f.gravity_dir[0] + 0.25f64.sin()).abs() < 1e-15);
    }
}
