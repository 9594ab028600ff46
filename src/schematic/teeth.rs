//! Where a tooth is on the schematic. The tooth-contact ground truth
//! (`gearbox_msgs/ToothContacts`) says which teeth are in contact at each
//! mesh, not where the others are; a tooth of the same gear is placed by
//! counting pitches from a mesh's pitch point, upstream in the direction the
//! gear turns relative to the carrier (the tooth `d` numbers after the one
//! entering contact enters `d` mesh cycles later). Exact to about one tooth
//! pitch: the message says which pair is in contact, not how far along it is.

use super::Geometry;
use std::f64::consts::{PI, TAU};

/// The gear a tooth belongs to; `Planet` is 0-based.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ToothGear {
    Sun,
    Ring,
    Planet(usize),
}

/// The newest pair in contact at one mesh: its sun or ring tooth and its
/// planet tooth (0-based).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct NewestPair {
    pub gear_tooth: u32,
    pub planet_tooth: u32,
}

/// The angle (rad, carrier frame, counter-clockwise from +x, about the
/// gear's own centre) of `tooth` of `gear`, from `newest[m]`, the newest
/// pair of mesh `m` (model order: `2 j` sun-planet, `2 j + 1` ring-planet
/// of planet `j`). `None` when the tooth counts are unknown or the mesh is
/// missing.
pub fn tooth_angle_rad(geo: &Geometry, gear: ToothGear, tooth: u32, newest: &[Option<NewestPair>]) -> Option<f64> {
    // The carrier turns counter-clockwise for a positive speed; relative to
    // it the sun turns the same way, the ring and the planets the other.
    let s = if geo.carrier_speed_rad_per_s < 0.0 { -1.0 } else { 1.0 };
    let ahead = |tooth: u32, reference: u32, z: u32| ((tooth as i64 - reference as i64).rem_euclid(z as i64)) as f64;
    let angle = match gear {
        ToothGear::Sun => {
            let z = nonzero(geo.sun_teeth)?;
            let p = (*newest.first()?)?;
            geo.planet_angles_rad[0] - s * ahead(tooth, p.gear_tooth, z) * TAU / z as f64
        }
        ToothGear::Ring => {
            let z = nonzero(geo.ring_teeth)?;
            let p = (*newest.get(1)?)?;
            geo.planet_angles_rad[0] + s * ahead(tooth, p.gear_tooth, z) * TAU / z as f64
        }
        ToothGear::Planet(j) => {
            let z = nonzero(geo.planet_teeth)?;
            let p = (*newest.get(2 * j)?)?;
            // From the planet's sun-mesh pitch point, which faces the sun.
            geo.planet_angles_rad.get(j)? + PI + s * ahead(tooth, p.planet_tooth, z) * TAU / z as f64
        }
    };
    Some(angle.rem_euclid(TAU))
}

fn nonzero(z: u32) -> Option<u32> {
    (z > 0).then_some(z)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{GearboxModel, GearboxParams};

    /// Angular distance in pitches of a `z`-tooth gear.
    fn pitches(a: f64, b: f64, z: u32) -> f64 {
        let d = (a - b).rem_euclid(TAU);
        d.min(TAU - d) / (TAU / z as f64)
    }

    /// The placement from planet 1's meshes agrees with the contacts the
    /// model reports at every other mesh (where the tooth is at that mesh's
    /// pitch point), over a few hundred mesh cycles, for 3 and 4 planets;
    /// the wrong turning direction would put them a third of a turn off.
    #[test]
    fn placement_agrees_with_the_contacts_at_the_other_meshes() {
        for n in [3usize, 4, 5] {
            let mut p = GearboxParams::paper_example();
            p.planet_angles_rad = crate::model::params::equally_spaced(n);
            let m = GearboxModel::new(p.clone());
            let geo = Geometry::from_params(&p, super::super::GeometrySource::Running);
            let mut worst = [0.0f64; 3];
            for k in 0..400 {
                let t = k as f64 * 0.37 / p.mesh_frequency_hz;
                let newest: Vec<Option<NewestPair>> = (0..2 * n)
                    .map(|mesh| {
                        let c = m.teeth_in_contact(mesh, t);
                        c.as_slice().last().map(|q| NewestPair {
                            gear_tooth: q.central_tooth as u32,
                            planet_tooth: q.planet_tooth as u32,
                        })
                    })
                    .collect();
                for j in 0..n {
                    let psi = geo.planet_angles_rad[j];
                    let sun = newest[2 * j].unwrap();
                    let ring = newest[2 * j + 1].unwrap();
                    let a = tooth_angle_rad(&geo, ToothGear::Sun, sun.gear_tooth, &newest).unwrap();
                    worst[0] = worst[0].max(pitches(a, psi, p.geometry.sun_teeth));
                    let a = tooth_angle_rad(&geo, ToothGear::Ring, ring.gear_tooth, &newest).unwrap();
                    worst[1] = worst[1].max(pitches(a, psi, p.geometry.ring_teeth));
                    // The planet tooth at its ring mesh faces outwards (psi).
                    let a = tooth_angle_rad(&geo, ToothGear::Planet(j), ring.planet_tooth, &newest).unwrap();
                    worst[2] = worst[2].max(pitches(a, psi, p.geometry.planet_teeth));
                }
            }
            assert!(worst.iter().all(|&w| w <= 1.5), "{n} planets: worst {worst:?} pitches");
        }
    }

    #[test]
    fn unknown_tooth_counts_place_nothing() {
        let mut geo = Geometry::default_config();
        geo.sun_teeth = 0;
        let newest = vec![Some(NewestPair::default()); 6];
        assert_eq!(tooth_angle_rad(&geo, ToothGear::Sun, 3, &newest), None);
        assert!(tooth_angle_rad(&geo, ToothGear::Ring, 3, &newest).is_some());
        assert_eq!(tooth_angle_rad(&geo, ToothGear::Planet(0), 3, &[None; 6]), None);
    }
}
