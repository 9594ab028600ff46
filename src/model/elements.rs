//! Force elements: one type per physical contact, each a deflection that is
//! linear in the coordinates, a force law and the deflection's gradient.
//! The right-hand side, the Jacobian, the linearisation and the per-mesh
//! outputs all go through these, so they cannot disagree.

use super::layout::Layout;
use super::params::{BearingParams, ContactLaw, GearboxParams, MeshParams};
use crate::integrate::piecewise::Guard;
use serde::Serialize;

/// Which gear a planet meshes with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Gear {
    Sun,
    Ring,
}

impl Gear {
    pub fn as_str(self) -> &'static str {
        match self {
            Gear::Sun => "sun",
            Gear::Ring => "ring",
        }
    }
}

/// Contact state of one mesh, decided from the forces.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum ContactState {
    /// No force on either flank (tooth separation).
    #[default]
    Separated = 0,
    /// Drive flank only (normal operation).
    Drive = 1,
    /// Back flank only.
    Back = 2,
    /// Both flanks at once (tooth wedging).
    Wedged = 3,
}

impl ContactState {
    pub fn from_forces(drive_n: f64, back_n: f64, threshold_n: f64) -> Self {
        match (drive_n > threshold_n, back_n > threshold_n) {
            (false, false) => ContactState::Separated,
            (true, false) => ContactState::Drive,
            (false, true) => ContactState::Back,
            (true, true) => ContactState::Wedged,
        }
    }
    pub fn as_str(self) -> &'static str {
        match self {
            ContactState::Separated => "separated",
            ContactState::Drive => "drive",
            ContactState::Back => "back",
            ContactState::Wedged => "wedged",
        }
    }
}

/// The unilateral contact function `<z>` and its slope.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Law {
    Exact,
    Smoothed { sigma_per_m: f64 },
}

impl Law {
    pub(crate) fn new(law: &ContactLaw) -> Self {
        match *law {
            ContactLaw::Exact => Law::Exact,
            ContactLaw::Smoothed {
                sigma,
                characteristic_length_m,
            } => Law::Smoothed {
                sigma_per_m: sigma / characteristic_length_m,
            },
        }
    }

    /// `<z>`.
    #[inline(always)]
    pub(crate) fn value(self, z: f64) -> f64 {
        match self {
            Law::Exact => z.max(0.0),
            Law::Smoothed { sigma_per_m } => 0.5 * z * (1.0 + (sigma_per_m * z).tanh()),
        }
    }

    /// `(<z>, d<z>/dz)`.
    #[inline(always)]
    pub(crate) fn value_slope(self, z: f64) -> (f64, f64) {
        match self {
            Law::Exact => {
                if z > 0.0 {
                    (z, 1.0)
                } else {
                    (0.0, 0.0)
                }
            }
            Law::Smoothed { sigma_per_m } => {
                let th = (sigma_per_m * z).tanh();
                (
                    0.5 * z * (1.0 + th),
                    0.5 * (1.0 + th) + 0.5 * sigma_per_m * z * (1.0 - th * th),
                )
            }
        }
    }

    /// Step indicator `[z > 0]` (smoothed alike) and its slope.
    #[inline(always)]
    pub(crate) fn indicator(self, z: f64) -> (f64, f64) {
        match self {
            Law::Exact => (if z > 0.0 { 1.0 } else { 0.0 }, 0.0),
            Law::Smoothed { sigma_per_m } => {
                let th = (sigma_per_m * z).tanh();
                (0.5 * (1.0 + th), 0.5 * sigma_per_m * (1.0 - th * th))
            }
        }
    }
}

/// The drive-flank force law of one mesh over one interval between
/// stiffness switches: `f_d = k <dd - e> + k2 <dd - e2>`. A healthy mesh
/// has one term (`e = 0`, `k2 = 0`); a spalled tooth pair gets its own term
/// with its profile loss as the offset (docs/MODEL.md, "Faults").
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Drive {
    pub k_n_per_m: f64,
    pub offset_m: f64,
    pub k2_n_per_m: f64,
    pub offset2_m: f64,
}

impl Drive {
    /// One term, no offset: the healthy wave's level `k`.
    pub const fn healthy(k: f64) -> Self {
        Drive {
            k_n_per_m: k,
            offset_m: 0.0,
            k2_n_per_m: 0.0,
            offset2_m: 0.0,
        }
    }
    /// Total stiffness with every term touching (N/m).
    pub fn total_n_per_m(&self) -> f64 {
        self.k_n_per_m + self.k2_n_per_m
    }
    /// Same force law, bit for bit (the regime key identifies levels by it).
    pub(crate) fn same(&self, o: &Drive) -> bool {
        self.k_n_per_m.to_bits() == o.k_n_per_m.to_bits()
            && self.offset_m.to_bits() == o.offset_m.to_bits()
            && self.k2_n_per_m.to_bits() == o.k2_n_per_m.to_bits()
            && self.offset2_m.to_bits() == o.offset2_m.to_bits()
    }
    #[inline(always)]
    fn force(&self, law: Law, dd: f64) -> f64 {
        // `dd - 0.0` is `dd` exactly, so the healthy law is unchanged.
        let mut f = self.k_n_per_m * law.value(dd - self.offset_m);
        if self.k2_n_per_m != 0.0 {
            f += self.k2_n_per_m * law.value(dd - self.offset2_m);
        }
        f
    }
    /// `d f_d / d dd`.
    #[inline(always)]
    fn slope(&self, law: Law, dd: f64) -> f64 {
        // Exact law: count z = 0 as in contact, so that a start from zero is not singular.
        let s = |z: f64| match law {
            Law::Exact => {
                if z >= 0.0 {
                    1.0
                } else {
                    0.0
                }
            }
            _ => law.value_slope(z).1,
        };
        let mut k = self.k_n_per_m * s(dd - self.offset_m);
        if self.k2_n_per_m != 0.0 {
            k += self.k2_n_per_m * s(dd - self.offset2_m);
        }
        k
    }
}

/// Regime bits of one mesh (8 per mesh in the model's key): bits 0-3 the
/// drive level (index into the model's level table: 0 healthy one pair, 1
/// healthy two pairs, 2.. faulted), bit 4 drive term 1 touching, bit 5 drive
/// term 2 touching, bits 6-7 back flank (0 open, 1 touching with the
/// backlash threshold, 2 touching with the wedged threshold).
pub(crate) const MESH_KEY_BITS: u32 = 8;
const DRIVE1_BIT: u8 = 1 << 4;
const DRIVE2_BIT: u8 = 1 << 5;
const BACK_SHIFT: u8 = 6;

/// One sun-planet or ring-planet tooth mesh: drive flank, back flank and
/// the radial approach that decides wedging.
///
/// Coefficients act on the six coordinates
/// `[x_q, y_q, u_q, zeta_j, eta_j, u_j]` (q the central gear, j the planet).
#[derive(Debug, Clone)]
pub struct ToothMesh {
    pub gear: Gear,
    pub planet: usize,
    pub(crate) dofs: [usize; 6],
    pub(crate) grad_drive: [f64; 6],
    pub(crate) grad_back: [f64; 6],
    pub(crate) grad_radial: [f64; 6],
    pub(crate) mean_stiffness_n_per_m: f64,
    /// One-pair and two-pair stiffness (N/m).
    pub(crate) k_one_pair: f64,
    pub(crate) k_two_pair: f64,
    /// Fraction of a mesh cycle with two pairs in contact (`c - 1`).
    pub(crate) two_pair_fraction: f64,
    /// Lag behind the first sun-planet mesh, in mesh cycles, in [0, 1).
    pub(crate) phase_cycles: f64,
    pub(crate) backlash_m: f64,
    pub(crate) radial_gap_m: f64,
    /// Back-side threshold once wedged: `2 Delta sin a`.
    pub(crate) wedged_threshold_m: f64,
    pub(crate) sin_pressure_angle: f64,
}

/// Forces and deflections of one mesh at one instant.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct MeshForce {
    pub drive_n: f64,
    pub back_n: f64,
    pub drive_deflection_m: f64,
    pub back_deflection_m: f64,
    /// Radial approach `dR` of the two gears (m).
    pub radial_closure_m: f64,
    /// The tooth radial gap `Delta` it is compared with (m).
    pub radial_gap_m: f64,
    /// `dR > Delta`: the wedging rule switched the back-side threshold.
    pub radial_gap_closed: bool,
    pub state: ContactState,
}

fn frac(x: f64) -> f64 {
    x - x.floor()
}

impl ToothMesh {
    pub(crate) fn new(
        gear: Gear,
        planet: usize,
        psi: f64,
        mesh: &MeshParams,
        layout: &Layout,
        phase_cycles: f64,
    ) -> Self {
        let a = mesh.pressure_angle_rad;
        let (sa, ca) = a.sin_cos();
        let (sp, cp) = psi.sin_cos();
        let central = match gear {
            Gear::Sun => layout.sun(),
            Gear::Ring => layout.ring(),
        };
        let p = layout.planet(planet);
        let dofs = [central, central + 1, central + 2, p, p + 1, p + 2];
        let (grad_drive, grad_back, grad_radial) = match gear {
            Gear::Sun => {
                let (s_d, c_d) = (psi - a).sin_cos();
                let (s_b, c_b) = (psi + a).sin_cos();
                (
                    [-s_d, c_d, 1.0, -sa, -ca, 1.0],
                    [s_b, -c_b, -1.0, -sa, ca, -1.0],
                    [cp, sp, 0.0, -1.0, 0.0, 0.0],
                )
            }
            Gear::Ring => {
                let (s_d, c_d) = (psi + a).sin_cos();
                let (s_b, c_b) = (psi - a).sin_cos();
                (
                    [-s_d, c_d, 1.0, sa, -ca, -1.0],
                    [s_b, -c_b, -1.0, sa, ca, 1.0],
                    [-cp, -sp, 0.0, 1.0, 0.0, 0.0],
                )
            }
        };
        let c = mesh.contact_ratio;
        let r = mesh.two_pair_stiffness_ratio;
        // mean = (c-1) k2 + (2-c) k1 with k2 = r k1.
        let k_one_pair = mesh.mean_stiffness_n_per_m / (1.0 + (r - 1.0) * (c - 1.0));
        ToothMesh {
            gear,
            planet,
            dofs,
            grad_drive,
            grad_back,
            grad_radial,
            mean_stiffness_n_per_m: mesh.mean_stiffness_n_per_m,
            k_one_pair,
            k_two_pair: r * k_one_pair,
            two_pair_fraction: c - 1.0,
            phase_cycles: frac(phase_cycles),
            backlash_m: mesh.backlash_m,
            radial_gap_m: mesh.radial_gap_m,
            wedged_threshold_m: 2.0 * mesh.radial_gap_m * sa,
            sin_pressure_angle: sa,
        }
    }

    /// A new tooth radial gap (fault): the wedging rule's thresholds.
    pub(crate) fn set_radial_gap(&mut self, gap_m: f64) {
        self.radial_gap_m = gap_m;
        self.wedged_threshold_m = 2.0 * gap_m * self.sin_pressure_angle;
    }

    /// Drive-side stiffness at mesh phase `mesh_cycles = f_m t` (rectangular wave).
    #[inline]
    pub(crate) fn stiffness_at(&self, mesh_cycles: f64) -> f64 {
        if frac(mesh_cycles - self.phase_cycles) < self.two_pair_fraction {
            self.k_two_pair
        } else {
            self.k_one_pair
        }
    }

    /// First stiffness switching instant strictly after `mesh_cycles`, in mesh cycles.
    pub(crate) fn next_switch_cycles(&self, mesh_cycles: f64) -> f64 {
        // Small guard so that a time we just landed on is not found again.
        const EPS: f64 = 1e-9;
        let s = mesh_cycles - self.phase_cycles;
        let base = s.floor();
        let mut best = f64::INFINITY;
        for cand in [
            base + self.two_pair_fraction,
            base + 1.0,
            base + 1.0 + self.two_pair_fraction,
        ] {
            if cand > s + EPS && cand < best {
                best = cand;
            }
        }
        best + self.phase_cycles
    }

    #[inline(always)]
    pub(crate) fn dot(&self, g: &[f64; 6], x: &[f64]) -> f64 {
        let d = &self.dofs;
        g[0] * x[d[0]] + g[1] * x[d[1]] + g[2] * x[d[2]] + g[3] * x[d[3]] + g[4] * x[d[4]] + g[5] * x[d[5]]
    }

    /// Drive and back forces, plus the wedge indicator, at displacement `x`.
    #[inline(always)]
    pub(crate) fn forces(&self, law: Law, drive: &Drive, x: &[f64]) -> (f64, f64, f64, f64, f64, f64) {
        let dd = self.dot(&self.grad_drive, x);
        let db = self.dot(&self.grad_back, x);
        let dr = self.dot(&self.grad_radial, x);
        let f_d = drive.force(law, dd);
        let (w, _) = law.indicator(dr - self.radial_gap_m);
        let kb = self.mean_stiffness_n_per_m;
        let f_b = kb * ((1.0 - w) * law.value(db - self.backlash_m) + w * law.value(db - self.wedged_threshold_m));
        (f_d, f_b, w, dd, db, dr)
    }

    /// Subtracts `f_d g_d + f_b g_b` (this mesh's internal force) from `out`.
    #[inline(always)]
    pub(crate) fn subtract_force(&self, law: Law, drive: &Drive, x: &[f64], out: &mut [f64]) {
        let (f_d, f_b, ..) = self.forces(law, drive, x);
        for i in 0..6 {
            out[self.dofs[i]] -= f_d * self.grad_drive[i] + f_b * self.grad_back[i];
        }
    }

    /// Adds the tangent stiffness of this mesh into `k` (dense, row-major, n x n).
    pub(crate) fn add_jacobian(&self, law: Law, drive: &Drive, x: &[f64], k: &mut [f64], n: usize) {
        let dd = self.dot(&self.grad_drive, x);
        let db = self.dot(&self.grad_back, x);
        let dr = self.dot(&self.grad_radial, x);
        let (w, dw) = law.indicator(dr - self.radial_gap_m);
        let (v1, s1) = law.value_slope(db - self.backlash_m);
        let (v2, s2) = law.value_slope(db - self.wedged_threshold_m);
        let kb = self.mean_stiffness_n_per_m;
        let cd = drive.slope(law, dd);
        let cb = kb * ((1.0 - w) * s1 + w * s2);
        let cbr = kb * dw * (v2 - v1); // d f_b / d dR
        for a in 0..6 {
            for b in 0..6 {
                let v = cd * self.grad_drive[a] * self.grad_drive[b]
                    + cb * self.grad_back[a] * self.grad_back[b]
                    + cbr * self.grad_back[a] * self.grad_radial[b];
                k[self.dofs[a] * n + self.dofs[b]] += v;
            }
        }
    }

    /// Full evaluation for outputs.
    pub(crate) fn evaluate(&self, law: Law, drive: &Drive, x: &[f64], threshold_n: f64) -> MeshForce {
        let (f_d, f_b, w, dd, db, dr) = self.forces(law, drive, x);
        MeshForce {
            drive_n: f_d,
            back_n: f_b,
            drive_deflection_m: dd,
            back_deflection_m: db,
            radial_closure_m: dr,
            radial_gap_m: self.radial_gap_m,
            radial_gap_closed: w > 0.5,
            state: ContactState::from_forces(f_d, f_b, threshold_n),
        }
    }

    /// Regime bits under the exact law (see [`MESH_KEY_BITS`]) for drive
    /// level `level` (its index in the level table) at deflections `(dd, db, dR)`.
    #[inline]
    pub(crate) fn regime_bits_from(&self, level: u8, drive: &Drive, dd: f64, db: f64, dr: f64) -> u8 {
        let mut bits = level;
        if drive.k_n_per_m != 0.0 && dd > drive.offset_m {
            bits |= DRIVE1_BIT;
        }
        if drive.k2_n_per_m != 0.0 && dd > drive.offset2_m {
            bits |= DRIVE2_BIT;
        }
        let wedged = dr > self.radial_gap_m;
        let thr = if wedged {
            self.wedged_threshold_m
        } else {
            self.backlash_m
        };
        if db > thr {
            bits |= (if wedged { 2 } else { 1 }) << BACK_SHIFT;
        }
        bits
    }

    /// The guards of this mesh in regime `bits` at deflections `(dd, db, dR)`
    /// (probe rows `row0`, `row0 + 1`, `row0 + 2`, and `row2` for a second
    /// drive term: a copy of the `dd` row): linear functions of the
    /// deflections that stay positive while the bits hold. Pushes 1 to 4.
    pub(crate) fn push_guards(
        &self,
        bits: u8,
        drive: &Drive,
        rows: (usize, usize),
        db: f64,
        dr: f64,
        out: &mut Vec<Guard>,
    ) {
        let (row0, row2) = rows;
        let (b, t2, gap) = (self.backlash_m, self.wedged_threshold_m, self.radial_gap_m);
        let lin = |row: usize, sign: f64, offset_m: f64| Guard::Linear { row, sign, offset_m };
        let side = |bit: u8| if bits & bit != 0 { 1.0 } else { -1.0 };
        // Drive flank: term 1 touches iff dd > e (term 2: dd > e2).
        if drive.k_n_per_m != 0.0 {
            out.push(lin(row0, side(DRIVE1_BIT), drive.offset_m));
        }
        if drive.k2_n_per_m != 0.0 {
            out.push(lin(row2, side(DRIVE2_BIT), drive.offset2_m));
        }
        match (bits >> BACK_SHIFT) & 3 {
            // Touching through the backlash: db > b and not wedged (dR <= Delta).
            1 => {
                out.push(lin(row0 + 1, 1.0, b));
                out.push(lin(row0 + 2, -1.0, gap));
            }
            // Touching while wedged: db > 2 Delta sin a and dR > Delta.
            2 => {
                out.push(lin(row0 + 1, 1.0, t2));
                out.push(lin(row0 + 2, 1.0, gap));
            }
            // Open. Below both thresholds it stays open whatever dR does;
            // between them, only as long as dR keeps its side of Delta.
            _ => {
                let lower = b.min(t2);
                if db <= lower {
                    out.push(lin(row0 + 1, -1.0, lower));
                } else {
                    let wedged = dr > gap;
                    out.push(lin(row0 + 1, -1.0, if wedged { t2 } else { b }));
                    out.push(lin(row0 + 2, if wedged { 1.0 } else { -1.0 }, gap));
                }
            }
        }
    }

    /// Adds the linear system of a regime: `K += k g g^T` for each touching
    /// drive term and back flank, `c += k e g` per touching term with
    /// offset `e` (internal force `k (g x - e) g = K x - c`). `drive` is the
    /// level the key's level bits name.
    pub(crate) fn add_regime_system(&self, bits: u8, drive: &Drive, k: &mut [f64], c: &mut [f64], n: usize) {
        let kd = if bits & DRIVE1_BIT != 0 { drive.k_n_per_m } else { 0.0 };
        let kd2 = if bits & DRIVE2_BIT != 0 { drive.k2_n_per_m } else { 0.0 };
        let kb = self.mean_stiffness_n_per_m;
        let back = (bits >> BACK_SHIFT) & 3;
        for a in 0..6 {
            for b in 0..6 {
                let mut v = 0.0;
                if bits & DRIVE1_BIT != 0 {
                    v += kd * self.grad_drive[a] * self.grad_drive[b];
                }
                if bits & DRIVE2_BIT != 0 {
                    v += kd2 * self.grad_drive[a] * self.grad_drive[b];
                }
                if back != 0 {
                    v += kb * self.grad_back[a] * self.grad_back[b];
                }
                k[self.dofs[a] * n + self.dofs[b]] += v;
            }
        }
        let c_drive = kd * drive.offset_m + kd2 * drive.offset2_m;
        if c_drive != 0.0 {
            for a in 0..6 {
                c[self.dofs[a]] += c_drive * self.grad_drive[a];
            }
        }
        if back != 0 {
            let thr = if back == 2 {
                self.wedged_threshold_m
            } else {
                self.backlash_m
            };
            for a in 0..6 {
                c[self.dofs[a]] += kb * thr * self.grad_back[a];
            }
        }
    }

    /// The net tooth force `drive - back` in regime `bits` (drive level
    /// `drive`) as `row x + offset`: adds the gradient into `row` (over all
    /// degrees of freedom) and returns the offset.
    pub(crate) fn add_regime_net_force(&self, bits: u8, drive: &Drive, row: &mut [f64]) -> f64 {
        let kd = if bits & DRIVE1_BIT != 0 { drive.k_n_per_m } else { 0.0 };
        let kd2 = if bits & DRIVE2_BIT != 0 { drive.k2_n_per_m } else { 0.0 };
        let mut offset = -(kd * drive.offset_m + kd2 * drive.offset2_m);
        for a in 0..6 {
            row[self.dofs[a]] += (kd + kd2) * self.grad_drive[a];
        }
        let back = (bits >> BACK_SHIFT) & 3;
        if back != 0 {
            let kb = self.mean_stiffness_n_per_m;
            let thr = if back == 2 {
                self.wedged_threshold_m
            } else {
                self.backlash_m
            };
            for a in 0..6 {
                row[self.dofs[a]] -= kb * self.grad_back[a];
            }
            offset += kb * thr;
        }
        offset
    }

    /// Potential energy (exact law), for energy checks.
    pub(crate) fn potential(&self, drive: &Drive, x: &[f64]) -> f64 {
        let dd = self.dot(&self.grad_drive, x);
        let z1 = (dd - drive.offset_m).max(0.0);
        let z2 = (dd - drive.offset2_m).max(0.0);
        let db = self.dot(&self.grad_back, x);
        let dr = self.dot(&self.grad_radial, x);
        let thr = if dr > self.radial_gap_m {
            self.wedged_threshold_m
        } else {
            self.backlash_m
        };
        let zb = (db - thr).max(0.0);
        0.5 * drive.k_n_per_m * z1 * z1 + 0.5 * drive.k2_n_per_m * z2 * z2 + 0.5 * self.mean_stiffness_n_per_m * zb * zb
    }
}

/// A bearing with radial clearance between two bodies. The relative
/// displacement is `(p, q) = (G_p x, G_q x)`; the force is
/// `k <|(p, q)| - Delta>` along `(p, q)`.
#[derive(Debug, Clone)]
pub struct ClearanceBearing {
    pub(crate) dofs: [usize; 6],
    pub(crate) grad_p: [f64; 6],
    pub(crate) grad_q: [f64; 6],
    pub(crate) stiffness_n_per_m: f64,
    pub(crate) clearance_m: f64,
    /// Rest position of the outer body's seat (a pin error): the force acts
    /// on `(p + offset_p, q + offset_q)` (m). Zero unless a fault sets it.
    pub(crate) offset_p_m: f64,
    pub(crate) offset_q_m: f64,
}

/// Force of one bearing at one instant.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct BearingForce {
    /// Force on the outer body along the first axis (for a planet bearing:
    /// radial, `e1_j`; for carrier-ring / sun-ring: x of the carrier frame) (N).
    pub first_n: f64,
    /// Along the second axis (planet bearing: tangential `e2_j`; else y) (N).
    pub second_n: f64,
    pub magnitude_n: f64,
    /// Direction of the relative displacement, `atan2(q, p)` (rad).
    pub contact_angle_rad: f64,
    /// Relative displacement magnitude (m).
    pub deflection_m: f64,
    pub in_contact: bool,
}

impl ClearanceBearing {
    /// Planet bearing j (carrier to planet), in planet j's frame.
    pub(crate) fn planet(j: usize, psi: f64, b: &BearingParams, layout: &Layout) -> Self {
        let (s, c) = psi.sin_cos();
        let cr = layout.carrier();
        let p = layout.planet(j);
        ClearanceBearing {
            dofs: [cr, cr + 1, cr + 2, p, p + 1, p + 2],
            grad_p: [c, s, 0.0, -1.0, 0.0, 0.0],
            grad_q: [-s, c, 1.0, 0.0, -1.0, 0.0],
            stiffness_n_per_m: b.stiffness_n_per_m,
            clearance_m: b.clearance_m,
            offset_p_m: 0.0,
            offset_q_m: 0.0,
        }
    }

    /// Bearing between central member at `inner` and the ring, on x and y.
    pub(crate) fn to_ring(inner: usize, b: &BearingParams, layout: &Layout) -> Self {
        let r = layout.ring();
        ClearanceBearing {
            dofs: [inner, inner + 1, inner + 2, r, r + 1, r + 2],
            grad_p: [1.0, 0.0, 0.0, -1.0, 0.0, 0.0],
            grad_q: [0.0, 1.0, 0.0, 0.0, -1.0, 0.0],
            stiffness_n_per_m: b.stiffness_n_per_m,
            clearance_m: b.clearance_m,
            offset_p_m: 0.0,
            offset_q_m: 0.0,
        }
    }

    #[inline(always)]
    fn pq(&self, x: &[f64]) -> (f64, f64) {
        let d = &self.dofs;
        let mut p = 0.0;
        let mut q = 0.0;
        for i in 0..6 {
            p += self.grad_p[i] * x[d[i]];
            q += self.grad_q[i] * x[d[i]];
        }
        // Branch, not `+ 0.0`: the healthy sums stay exactly as they were.
        if self.has_offset() {
            p += self.offset_p_m;
            q += self.offset_q_m;
        }
        (p, q)
    }

    /// Radial clearance (m).
    pub fn clearance_m(&self) -> f64 {
        self.clearance_m
    }

    pub(crate) fn has_offset(&self) -> bool {
        self.offset_p_m != 0.0 || self.offset_q_m != 0.0
    }

    /// `(f_p, f_q)`: components of the force along p and q.
    #[inline(always)]
    pub(crate) fn force_pq(&self, law: Law, p: f64, q: f64) -> (f64, f64) {
        let k = self.stiffness_n_per_m;
        if self.clearance_m == 0.0 {
            // Ordinary linear spring; no division by a zero deflection.
            return (k * p, k * q);
        }
        let delta = (p * p + q * q).sqrt();
        if delta <= 0.0 {
            return (0.0, 0.0);
        }
        let s = k * law.value(delta - self.clearance_m) / delta;
        (s * p, s * q)
    }

    /// Subtracts this bearing's internal force from `out`.
    #[inline(always)]
    pub(crate) fn subtract_force(&self, law: Law, x: &[f64], out: &mut [f64]) {
        if self.stiffness_n_per_m == 0.0 {
            return;
        }
        let (p, q) = self.pq(x);
        let (fp, fq) = self.force_pq(law, p, q);
        for i in 0..6 {
            out[self.dofs[i]] -= fp * self.grad_p[i] + fq * self.grad_q[i];
        }
    }

    pub(crate) fn add_jacobian(&self, law: Law, x: &[f64], k: &mut [f64], n: usize) {
        let (p, q) = self.pq(x);
        let kk = self.stiffness_n_per_m;
        // Tangent in (p, q) space: [[a, b], [b, c]].
        let (a, b, c) = if self.clearance_m == 0.0 {
            (kk, 0.0, kk)
        } else {
            let delta = (p * p + q * q).sqrt();
            if delta <= 1e-30 {
                (0.0, 0.0, 0.0)
            } else {
                let (v, s) = law.value_slope(delta - self.clearance_m);
                let (np, nq) = (p / delta, q / delta);
                let radial = kk * s;
                let hoop = kk * v / delta;
                (
                    radial * np * np + hoop * nq * nq,
                    (radial - hoop) * np * nq,
                    radial * nq * nq + hoop * np * np,
                )
            }
        };
        for i in 0..6 {
            for j in 0..6 {
                let gi = (self.grad_p[i], self.grad_q[i]);
                let gj = (self.grad_p[j], self.grad_q[j]);
                let v = gi.0 * (a * gj.0 + b * gj.1) + gi.1 * (b * gj.0 + c * gj.1);
                k[self.dofs[i] * n + self.dofs[j]] += v;
            }
        }
    }

    /// The constant part of a closed zero-clearance bearing's force with a
    /// seat offset: internal force `K x - c` with `c -= k (e_p g_p + e_q g_q)`.
    pub(crate) fn add_offset_force(&self, c: &mut [f64]) {
        if !self.has_offset() {
            return;
        }
        let k = self.stiffness_n_per_m;
        for i in 0..6 {
            c[self.dofs[i]] -= k * (self.offset_p_m * self.grad_p[i] + self.offset_q_m * self.grad_q[i]);
        }
    }

    /// Linear stiffness with the clearance closed (for modal analysis).
    pub(crate) fn add_linear_stiffness(&self, k: &mut [f64], n: usize) {
        let kk = self.stiffness_n_per_m;
        for i in 0..6 {
            for j in 0..6 {
                let v = kk * (self.grad_p[i] * self.grad_p[j] + self.grad_q[i] * self.grad_q[j]);
                k[self.dofs[i] * n + self.dofs[j]] += v;
            }
        }
    }

    /// The force's components `(p, q)` alone (N), without the angles and
    /// magnitudes of [`evaluate`](Self::evaluate).
    pub(crate) fn force(&self, law: Law, x: &[f64]) -> (f64, f64) {
        let (p, q) = self.pq(x);
        self.force_pq(law, p, q)
    }

    pub(crate) fn evaluate(&self, law: Law, x: &[f64]) -> BearingForce {
        let (p, q) = self.pq(x);
        let (fp, fq) = self.force_pq(law, p, q);
        let magnitude_n = (fp * fp + fq * fq).sqrt();
        BearingForce {
            first_n: fp,
            second_n: fq,
            magnitude_n,
            contact_angle_rad: q.atan2(p),
            deflection_m: (p * p + q * q).sqrt(),
            in_contact: magnitude_n > 0.0,
        }
    }

    pub(crate) fn potential(&self, x: &[f64]) -> f64 {
        let (p, q) = self.pq(x);
        let z = ((p * p + q * q).sqrt() - self.clearance_m).max(0.0);
        0.5 * self.stiffness_n_per_m * z * z
    }
}

/// All the elements of one gearbox, built from its parameters.
#[derive(Debug, Clone)]
pub struct Elements {
    pub meshes: Vec<ToothMesh>,
    pub planet_bearings: Vec<ClearanceBearing>,
    pub carrier_ring: ClearanceBearing,
    pub sun_ring: ClearanceBearing,
    /// Diagonal support stiffness per DOF (translational and torsional).
    pub support_diag: Vec<f64>,
}

impl Elements {
    pub fn new(p: &GearboxParams, layout: &Layout) -> Self {
        use std::f64::consts::TAU;
        let zs = p.geometry.sun_teeth as f64;
        let zr = p.geometry.ring_teeth as f64;
        let mut meshes = Vec::with_capacity(2 * p.planet_count());
        // Order: for each planet, sun mesh then ring mesh.
        for (j, &psi) in p.planet_angles_rad.iter().enumerate() {
            let gamma_s = zs * psi / TAU;
            let gamma_r = -zr * psi / TAU + p.ring_sun_phase_offset_cycles;
            meshes.push(ToothMesh::new(Gear::Sun, j, psi, &p.sun_mesh, layout, gamma_s));
            meshes.push(ToothMesh::new(Gear::Ring, j, psi, &p.ring_mesh, layout, gamma_r));
        }
        let planet_bearings = p
            .planet_angles_rad
            .iter()
            .enumerate()
            .map(|(j, &psi)| ClearanceBearing::planet(j, psi, &p.planet_bearing, layout))
            .collect();
        let mut support_diag = vec![0.0; layout.dim()];
        for (base, m) in [
            (layout.carrier(), &p.carrier),
            (layout.ring(), &p.ring),
            (layout.sun(), &p.sun),
        ] {
            support_diag[base] = m.support_stiffness_n_per_m;
            support_diag[base + 1] = m.support_stiffness_n_per_m;
            support_diag[base + 2] = m.torsional_stiffness_n_per_m;
        }
        Elements {
            meshes,
            planet_bearings,
            carrier_ring: ClearanceBearing::to_ring(layout.carrier(), &p.carrier_ring_bearing, layout),
            sun_ring: ClearanceBearing::to_ring(layout.sun(), &p.sun_ring_bearing, layout),
            support_diag,
        }
    }

    /// Every bearing, planet bearings first.
    pub fn bearings(&self) -> impl Iterator<Item = &ClearanceBearing> {
        self.planet_bearings.iter().chain([&self.carrier_ring, &self.sun_ring])
    }
}
