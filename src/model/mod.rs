//! The Guo-Parker lumped-parameter planetary gear model: parameters, state
//! layout, force elements, right-hand side, linearisation, modal analysis
//! and static equilibrium. Pure computation: no I/O, and no allocation in
//! the right-hand side.

pub mod elements;
pub mod faults;
pub mod layout;
pub mod modal;
pub mod outputs;
pub mod params;
pub mod statics;

pub use elements::{BearingForce, ContactState, Drive, Gear, MeshForce};
pub use faults::{Fault, FaultError, FaultKind, GearRef, MeshRef, MeshTeeth, ToothContacts, ToothPair};
pub use layout::Layout;
pub use modal::{ModeKind, Modes};
pub use params::*;

use crate::integrate::piecewise::{Guard, Harmonic, HarmonicForcing, PiecewiseLinear};
use crate::integrate::OdeSystem;
use elements::{Elements, Law, MESH_KEY_BITS};
use faults::ToothFaults;
use thiserror::Error;

/// Errors of the model area.
#[derive(Debug, Error)]
pub enum ModelError {
    #[error("static equilibrium did not converge after {iterations} Newton iterations (residual {residual_n:.3e} N)")]
    StaticNotConverged { iterations: usize, residual_n: f64 },
    #[error(
        "the stiffness matrix is singular at the static solve (the gear set is not held: check supports and torque)"
    )]
    SingularStiffness,
    #[error("static equilibrium at {fraction:.3} of the carrier cycle")]
    SweepPoint {
        fraction: f64,
        #[source]
        source: Box<ModelError>,
    },
}

/// Loads that may change from one tick to the next (commands).
#[derive(Debug, Clone, PartialEq)]
pub struct Loads {
    /// Steady input torque on the carrier (N m); positive drives.
    pub carrier_torque_n_m: f64,
    /// External force on the carrier, carrier frame (N).
    pub external_force_x_n: f64,
    pub external_force_y_n: f64,
    /// External torque on the carrier (N m), positive drives.
    pub external_torque_n_m: f64,
    pub gravity_enabled: bool,
    pub aero: AeroLoads,
}

impl Loads {
    pub fn from_params(p: &GearboxParams) -> Self {
        Loads {
            carrier_torque_n_m: p.carrier_torque_n_m,
            external_force_x_n: 0.0,
            external_force_y_n: 0.0,
            external_torque_n_m: 0.0,
            gravity_enabled: p.gravity_enabled,
            aero: p.aero.clone(),
        }
    }
}

/// How the drive-side mesh stiffness is taken in an evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StiffnessMode {
    /// Mean stiffness at every mesh (static equilibrium, linearisation).
    Mean,
    /// The time-varying stiffness at the evaluation time.
    TimeVarying,
}

/// A built gearbox model: elements, masses, damping and current loads.
#[derive(Debug, Clone)]
pub struct GearboxModel {
    params: GearboxParams,
    layout: Layout,
    elements: Elements,
    law: Law,
    mass: Vec<f64>,
    inv_mass: Vec<f64>,
    /// `M^-1 C`, dense row-major `n x n` (empty when undamped).
    damping_over_mass: Vec<f64>,
    modes: Modes,
    loads: Loads,
    /// Drive-side force law per mesh, frozen over the current integration
    /// interval (the stepper never crosses a switching instant), and its
    /// index in the mesh's level table (`u8::MAX`: not in it).
    drive: Vec<Drive>,
    drive_level: Vec<u8>,
    /// The frozen interval's start and its next breakpoint: `drive` holds
    /// on `[frozen_from, frozen_until)`. The breakpoint is found on the
    /// first [`stiffness_holds_after`](Self::stiffness_holds_after) (NaN
    /// until then), so steppers that never ask do not pay for it.
    frozen_from: f64,
    frozen_until: std::cell::Cell<f64>,
    /// The outputs the sensors read (`outputs`).
    output_set: outputs::OutputSet,
    /// The elements as built from the parameters; distributed faults are
    /// applied to a copy of these.
    baseline: Elements,
    faults: Vec<Fault>,
    teeth: Vec<MeshTeeth>,
    tooth_faults: ToothFaults,
    /// Time the distributed faults were last brought to (s), and how many
    /// had begun then.
    structure_secs: f64,
    structure_applied: usize,
    carrier_speed_rad_per_s: f64,
    /// `F(t)` as constant plus harmonics, rebuilt whenever the loads change.
    forcing: HarmonicForcing,
    /// Dense deflection gradients for regime detection; `None` where the
    /// model is never piecewise linear (smoothed law, too many meshes).
    regime_probe: Option<RegimeProbe>,
    /// Upper bound on every regime's natural frequencies (rad/s).
    frequency_bound_rad_per_s: f64,
}

/// Gradients of every regime-deciding deflection as one dense matrix
/// (column-major): per mesh `dd, db, dR`, then `p, q` of each bearing that
/// has a clearance.
#[derive(Debug, Clone)]
struct RegimeProbe {
    rows: usize,
    matrix: Vec<f64>,
    /// Per mesh, the row of a copy of its `dd` (for a second drive term,
    /// a spalled pair), or `usize::MAX`.
    second_drive_row: Vec<usize>,
    /// First bearing row.
    bearing_row0: usize,
    /// (index into the element bearings, clearance) of clearance bearings.
    bearings: Vec<(usize, f64)>,
    /// A clearance bearing has a seat offset: its open region is a disc off
    /// the origin, which the stepper's radial guard cannot express; such
    /// states go to the fallback integrator.
    offset_clearance: bool,
}

impl RegimeProbe {
    const MAX_ROWS: usize = 128;

    fn new(elements: &Elements, law: Law, n: usize, tooth_faults: &ToothFaults) -> Option<Self> {
        // The key holds MESH_KEY_BITS per mesh.
        if !matches!(law, Law::Exact) || elements.meshes.len() > (128 / MESH_KEY_BITS) as usize {
            return None;
        }
        let clearance: Vec<_> = elements
            .bearings()
            .enumerate()
            .filter(|(_, b)| b.stiffness_n_per_m > 0.0 && b.clearance_m > 0.0)
            .collect();
        let offset_clearance = clearance.iter().any(|(_, b)| b.has_offset());
        let bearings: Vec<(usize, f64)> = clearance.iter().map(|&(i, b)| (i, b.clearance_m)).collect();
        let meshes = elements.meshes.len();
        let mut second_drive_row = vec![usize::MAX; meshes];
        let mut next = 3 * meshes;
        for (e, mf) in tooth_faults.meshes.iter().enumerate() {
            if mf.has_spall {
                second_drive_row[e] = next;
                next += 1;
            }
        }
        let bearing_row0 = next;
        let rows = bearing_row0 + 2 * bearings.len();
        if rows > Self::MAX_ROWS {
            return None;
        }
        let mut matrix = vec![0.0; rows * n];
        for (e, m) in elements.meshes.iter().enumerate() {
            for (r, g) in [&m.grad_drive, &m.grad_back, &m.grad_radial].into_iter().enumerate() {
                for (a, &dof) in m.dofs.iter().enumerate() {
                    matrix[dof * rows + 3 * e + r] += g[a];
                }
            }
            if second_drive_row[e] != usize::MAX {
                for (a, &dof) in m.dofs.iter().enumerate() {
                    matrix[dof * rows + second_drive_row[e]] += m.grad_drive[a];
                }
            }
        }
        for (i, (_, b)) in clearance.iter().enumerate() {
            for (a, &dof) in b.dofs.iter().enumerate() {
                matrix[dof * rows + bearing_row0 + 2 * i] += b.grad_p[a];
                matrix[dof * rows + bearing_row0 + 2 * i + 1] += b.grad_q[a];
            }
        }
        Some(RegimeProbe {
            rows,
            matrix,
            second_drive_row,
            bearing_row0,
            bearings,
            offset_clearance,
        })
    }
}

impl GearboxModel {
    /// Builds the model: elements, mass matrix, modal analysis and modal damping.
    pub fn new(params: GearboxParams) -> Self {
        let layout = Layout::new(params.planet_count());
        let n = layout.dim();
        let elements = Elements::new(&params, &layout);
        let mut mass = vec![0.0; n];
        for (base, m) in [
            (layout.carrier(), &params.carrier),
            (layout.ring(), &params.ring),
            (layout.sun(), &params.sun),
        ] {
            mass[base] = m.mass_kg;
            mass[base + 1] = m.mass_kg;
            mass[base + 2] = m.equivalent_mass_kg;
        }
        for j in 0..layout.planets() {
            let b = layout.planet(j);
            mass[b] = params.planet.mass_kg;
            mass[b + 1] = params.planet.mass_kg;
            mass[b + 2] = params.planet.equivalent_mass_kg;
        }
        let inv_mass = mass.iter().map(|m| 1.0 / m).collect();
        let drive: Vec<Drive> = elements
            .meshes
            .iter()
            .map(|m| Drive::healthy(m.mean_stiffness_n_per_m))
            .collect();
        let teeth = MeshTeeth::for_model(&params, &elements);
        let tooth_faults = ToothFaults::compile(&[], &params, &elements, &teeth).expect("no faults compile");
        let mut model = GearboxModel {
            law: Law::new(&params.contact),
            loads: Loads::from_params(&params),
            carrier_speed_rad_per_s: params.carrier_speed_rad_per_s(),
            forcing: Self::build_forcing(&params, &Loads::from_params(&params), &layout),
            regime_probe: RegimeProbe::new(&elements, Law::new(&params.contact), n, &tooth_faults),
            params,
            layout,
            baseline: elements.clone(),
            elements,
            mass,
            inv_mass,
            damping_over_mass: Vec::new(),
            modes: Modes::default(),
            drive_level: vec![0; drive.len()],
            drive,
            frozen_from: 0.0,
            frozen_until: std::cell::Cell::new(f64::NAN),
            output_set: outputs::OutputSet::default(),
            faults: Vec::new(),
            teeth,
            tooth_faults,
            structure_secs: 0.0,
            structure_applied: 0,
            frequency_bound_rad_per_s: 0.0,
        };
        model.frequency_bound_rad_per_s = modal::stiffest_omega_rad_per_s(&model);
        model.modes = modal::analyse(&model);
        model.damping_over_mass = model
            .modes
            .damping_over_mass(model.params.modal_damping_ratio, &model.mass);
        model.prepare_interval(0.0, 0.0);
        model
    }

    pub fn params(&self) -> &GearboxParams {
        &self.params
    }
    pub fn layout(&self) -> &Layout {
        &self.layout
    }
    /// Degrees of freedom.
    pub fn dofs(&self) -> usize {
        self.layout.dim()
    }
    pub fn mass_diag(&self) -> &[f64] {
        &self.mass
    }
    pub fn modes(&self) -> &Modes {
        &self.modes
    }
    pub fn loads(&self) -> &Loads {
        &self.loads
    }
    /// Replaces the loads; takes effect at the next evaluation. Steppers
    /// must be told (`Stepper::invalidate`) since the right-hand side changed.
    pub fn set_loads(&mut self, loads: Loads) {
        self.forcing = Self::build_forcing(&self.params, &loads, &self.layout);
        self.loads = loads;
    }
    pub fn elements(&self) -> &Elements {
        &self.elements
    }
    pub(crate) fn law(&self) -> Law {
        self.law
    }

    /// Carrier angle relative to gravity at time `t` (rad).
    pub fn carrier_angle_rad(&self, t: f64) -> f64 {
        self.carrier_speed_rad_per_s * t + self.params.initial_carrier_angle_rad
    }

    /// Drive stiffness of mesh `e` at time `t` (every drive term touching).
    pub fn mesh_stiffness_at(&self, e: usize, t: f64, mode: StiffnessMode) -> f64 {
        self.mesh_drive_at(e, t, mode).total_n_per_m()
    }

    /// Drive-flank force law of mesh `e` at time `t`: the rectangular wave
    /// with the tooth faults' per-pair changes.
    pub fn mesh_drive_at(&self, e: usize, t: f64, mode: StiffnessMode) -> Drive {
        let m = &self.elements.meshes[e];
        match (mode, self.params.stiffness_variation) {
            (StiffnessMode::TimeVarying, StiffnessVariation::Rectangular) => {
                let s = self.params.mesh_frequency_hz * t;
                self.tooth_faults.drive_at(e, m.stiffness_at(s), &self.teeth[e], t, s)
            }
            _ => Drive::healthy(m.mean_stiffness_n_per_m),
        }
    }

    /// The faults in effect (as last given to `set_faults`).
    pub fn faults(&self) -> &[Fault] {
        &self.faults
    }

    /// Replaces every fault, all or nothing: on error nothing changes.
    /// Tooth faults act from their onset through the stiffness wave (time
    /// breakpoints); distributed faults that have begun by the model's
    /// structure time (see [`Self::set_structure_time`]) are applied now.
    /// Steppers must be told (`Engine::rebuild`): the probe may change.
    pub fn set_faults(&mut self, faults: &[Fault]) -> Result<(), FaultError> {
        faults::validate_all(faults, &self.params)?;
        let compiled = ToothFaults::compile(faults, &self.params, &self.baseline, &self.teeth)?;
        self.faults = faults.to_vec();
        self.tooth_faults = compiled;
        self.structure_applied = usize::MAX;
        self.set_structure_time(self.structure_secs);
        Ok(())
    }

    /// Ground truth: the tooth pairs in contact at mesh `mesh` (`2 j` sun,
    /// `2 j + 1` ring mesh of planet `j`) at time `t`.
    pub fn teeth_in_contact(&self, mesh: usize, t: f64) -> ToothContacts {
        self.teeth[mesh].contacts(mesh, self.params.mesh_frequency_hz * t)
    }

    /// Tooth indexing of every mesh.
    pub fn mesh_teeth(&self) -> &[MeshTeeth] {
        &self.teeth
    }

    /// Brings the distributed faults (bearing clearances, pin errors, radial
    /// gaps) to time `t`: those with onset `<= t` set their elements, in
    /// onset order, on top of the healthy elements. Returns whether the
    /// elements changed (the engine must then be rebuilt). Works backwards
    /// too (a rewind).
    pub fn set_structure_time(&mut self, t: f64) -> bool {
        self.structure_secs = t;
        let due = |f: &&Fault| !f.kind.is_tooth_fault() && f.onset_secs <= t;
        let count = self.faults.iter().filter(due).count();
        if count == self.structure_applied {
            return false;
        }
        self.structure_applied = count;
        let mut active: Vec<&Fault> = self.faults.iter().filter(due).collect();
        active.sort_by(|a, b| a.onset_secs.total_cmp(&b.onset_secs));
        let mut el = self.baseline.clone();
        for f in active {
            match f.kind {
                FaultKind::PlanetBearingWear { planet, clearance_m } => {
                    el.planet_bearings[planet].clearance_m = clearance_m;
                }
                FaultKind::CarrierRingClearance { clearance_m } => el.carrier_ring.clearance_m = clearance_m,
                FaultKind::PinError {
                    planet,
                    tangential_m,
                    radial_m,
                } => {
                    el.planet_bearings[planet].offset_p_m = radial_m;
                    el.planet_bearings[planet].offset_q_m = tangential_m;
                }
                FaultKind::RadialGap { mesh, gap_m } => el.meshes[mesh.index()].set_radial_gap(gap_m),
                FaultKind::Crack { .. } | FaultKind::Spall { .. } => {}
            }
        }
        self.elements = el;
        self.regime_probe = RegimeProbe::new(&self.elements, self.law, self.dofs(), &self.tooth_faults);
        true
    }

    /// The next onset of a distributed fault after the structure time
    /// (`INFINITY`: none).
    pub fn next_structure_change_secs(&self) -> f64 {
        self.faults
            .iter()
            .filter(|f| !f.kind.is_tooth_fault() && f.onset_secs > self.structure_secs)
            .map(|f| f.onset_secs)
            .fold(f64::INFINITY, f64::min)
    }

    /// External generalised forces `F(t)` into `f` (overwrites).
    pub fn external_forces(&self, t: f64, f: &mut [f64]) {
        self.forcing.evaluate(t, f);
    }

    /// The external forces as a constant plus harmonics of the carrier
    /// angle: gravity (first harmonic) and aerodynamic loads (third).
    /// Both harmonics are always present (zero when switched off), so the
    /// layout of the forcing never changes at run time.
    fn build_forcing(params: &GearboxParams, loads: &Loads, layout: &Layout) -> HarmonicForcing {
        let n = layout.dim();
        let rc = params.geometry.centre_distance_m;
        let c = layout.carrier();
        let mut constant = vec![0.0; n];
        let mut torque = loads.carrier_torque_n_m + loads.external_torque_n_m;
        constant[c] += loads.external_force_x_n;
        constant[c + 1] += loads.external_force_y_n;
        let mut aero_sin = vec![0.0; n];
        if loads.aero.enabled {
            constant[c] += loads.aero.mean_force_x_n;
            constant[c + 1] += loads.aero.mean_force_y_n;
            torque += loads.aero.mean_torque_n_m;
            aero_sin[c] = loads.aero.amplitude_force_x_n;
            aero_sin[c + 1] = loads.aero.amplitude_force_y_n;
            aero_sin[c + 2] = -loads.aero.amplitude_torque_n_m / rc;
        }
        // A driving torque pushes the planets against the drive flanks,
        // i.e. along -uc with the deflection signs of MODEL.md.
        constant[c + 2] -= torque / rc;
        let (mut g_sin, mut g_cos) = (vec![0.0; n], vec![0.0; n]);
        if loads.gravity_enabled {
            let g = params.gravity_m_per_s2;
            // Central members: -m g (sin phi, cos phi).
            for (base, m) in [
                (c, &params.carrier),
                (layout.ring(), &params.ring),
                (layout.sun(), &params.sun),
            ] {
                g_sin[base] = -m.mass_kg * g;
                g_cos[base + 1] = -m.mass_kg * g;
            }
            // Planets: -m g (sin(phi + psi), cos(phi + psi)), expanded.
            let mp = params.planet.mass_kg * g;
            for (j, psi) in params.planet_angles_rad.iter().enumerate() {
                let (s, co) = psi.sin_cos();
                let b = layout.planet(j);
                g_sin[b] = -mp * co;
                g_cos[b] = -mp * s;
                g_sin[b + 1] = mp * s;
                g_cos[b + 1] = -mp * co;
            }
        }
        HarmonicForcing {
            phase_rate_rad_per_s: params.carrier_speed_rad_per_s(),
            phase0_rad: params.initial_carrier_angle_rad,
            constant,
            harmonics: vec![
                Harmonic {
                    multiple: 1.0,
                    sin: g_sin,
                    cos: g_cos,
                },
                Harmonic {
                    multiple: 3.0,
                    sin: aero_sin,
                    cos: vec![0.0; n],
                },
            ],
        }
    }

    /// Internal (elastic) forces `sum_e f_e g_e + K_support x`, subtracted from `out`.
    #[inline]
    pub(crate) fn subtract_internal(&self, drive: &[Drive], x: &[f64], out: &mut [f64]) {
        for (i, k) in self.elements.support_diag.iter().enumerate() {
            out[i] -= k * x[i];
        }
        let law = self.law;
        for (m, d) in self.elements.meshes.iter().zip(drive) {
            m.subtract_force(law, d, x, out);
        }
        for b in self.elements.bearings() {
            b.subtract_force(law, x, out);
        }
    }

    /// Tangent stiffness `d(internal forces)/dx`, dense row-major, into `k`.
    pub fn tangent_stiffness(&self, x: &[f64], t: f64, mode: StiffnessMode, k: &mut [f64]) {
        let n = self.dofs();
        k.fill(0.0);
        for (i, s) in self.elements.support_diag.iter().enumerate() {
            k[i * n + i] += s;
        }
        for (e, m) in self.elements.meshes.iter().enumerate() {
            m.add_jacobian(self.law, &self.mesh_drive_at(e, t, mode), x, k, n);
        }
        for b in self.elements.bearings() {
            b.add_jacobian(self.law, x, k, n);
        }
    }

    /// Linear stiffness with every bearing in contact, every drive flank at
    /// mean stiffness and no back contact: the system of Table 3.
    pub fn linear_stiffness(&self) -> Vec<f64> {
        let n = self.dofs();
        let mut k = vec![0.0; n * n];
        for (i, s) in self.elements.support_diag.iter().enumerate() {
            k[i * n + i] += s;
        }
        for m in &self.elements.meshes {
            for a in 0..6 {
                for b in 0..6 {
                    k[m.dofs[a] * n + m.dofs[b]] += m.mean_stiffness_n_per_m * m.grad_drive[a] * m.grad_drive[b];
                }
            }
        }
        for b in self.elements.bearings() {
            b.add_linear_stiffness(&mut k, n);
        }
        k
    }

    /// Residual of static equilibrium `F(t) - internal(x)` into `r`.
    pub fn static_residual(&self, x: &[f64], t: f64, mode: StiffnessMode, drive: &mut [Drive], r: &mut [f64]) {
        for (e, d) in drive.iter_mut().enumerate() {
            *d = self.mesh_drive_at(e, t, mode);
        }
        self.external_forces(t, r);
        self.subtract_internal(drive, x, r);
    }

    /// Every mesh's forces and state at time `t`, displacement `x`.
    pub fn mesh_forces(&self, t: f64, x: &[f64], out: &mut [MeshForce]) {
        self.mesh_forces_with_mode(t, x, StiffnessMode::TimeVarying, out);
    }

    /// Mesh forces with the stiffness taken as `mode` says.
    pub fn mesh_forces_with_mode(&self, t: f64, x: &[f64], mode: StiffnessMode, out: &mut [MeshForce]) {
        self.mesh_forces_with(x, out, |e| self.mesh_drive_at(e, t, mode));
    }

    /// Mesh forces at `x` with the stiffness that holds just after `t`: at
    /// a stiffness switch, the level of the next interval (a force jump at
    /// the switch is then seen on both sides).
    pub fn mesh_forces_after(&self, t: f64, x: &[f64], out: &mut [MeshForce]) {
        let next = self.next_breakpoint(t);
        let tm = if next.is_finite() { 0.5 * (t + next) } else { t };
        self.mesh_forces_with_mode(tm, x, StiffnessMode::TimeVarying, out);
    }

    /// Does the frozen stiffness still hold just after `t` (so that
    /// [`mesh_forces_after`](Self::mesh_forces_after) equals
    /// [`mesh_forces_frozen`](Self::mesh_forces_frozen))? False from a hair
    /// before the interval's breakpoint on: a step that ends on the switch
    /// up to rounding gets the later level computed.
    pub fn stiffness_holds_after(&self, t: f64) -> bool {
        let (from, mut until) = (self.frozen_from, self.frozen_until.get());
        if until.is_nan() {
            until = self.next_breakpoint(from);
            self.frozen_until.set(until);
        }
        t >= from && t < until - 1e-9 * (until - from).min(1.0)
    }

    /// Mesh forces with the stiffness frozen for the current interval (what
    /// the integrator used for the step that just ended).
    pub fn mesh_forces_frozen(&self, x: &[f64], out: &mut [MeshForce]) {
        self.mesh_forces_with(x, out, |e| self.drive[e]);
    }

    fn mesh_forces_with(&self, x: &[f64], out: &mut [MeshForce], k: impl Fn(usize) -> Drive) {
        for (e, (m, o)) in self.elements.meshes.iter().zip(out.iter_mut()).enumerate() {
            // Anything above a micronewton-per-stiffness-unit counts as touching.
            let threshold = m.mean_stiffness_n_per_m * 1e-12;
            *o = m.evaluate(self.law, &k(e), x, threshold);
        }
    }

    /// The components `(first_n, second_n)` of [`bearing_forces`](Self::bearing_forces)
    /// alone: what a per-step statistic needs, without an `atan2` and two roots per bearing.
    pub fn bearing_force_components(&self, x: &[f64], out: &mut [(f64, f64)]) {
        for (b, o) in self.elements.bearings().zip(out.iter_mut()) {
            *o = b.force(self.law, x);
        }
    }

    /// Planet bearings (N of them), then carrier-ring, then sun-ring.
    pub fn bearing_forces(&self, x: &[f64], out: &mut [BearingForce]) {
        for (b, o) in self.elements.bearings().zip(out.iter_mut()) {
            *o = b.evaluate(self.law, x);
        }
    }

    /// Total mechanical energy for time-invariant loading: kinetic plus
    /// elastic minus the work potential of the external forces at `t`.
    /// Conserved by the undamped model when the loads do not vary in time
    /// (no gravity rotation, no aero harmonics) and stiffness is constant.
    pub fn energy(&self, t: f64, y: &[f64], scratch: &mut [f64]) -> f64 {
        let n = self.dofs();
        let (x, v) = y.split_at(n);
        let mut e = 0.0;
        for i in 0..n {
            e += 0.5 * self.mass[i] * v[i] * v[i] + 0.5 * self.elements.support_diag[i] * x[i] * x[i];
        }
        for (i, m) in self.elements.meshes.iter().enumerate() {
            e += m.potential(&self.mesh_drive_at(i, t, StiffnessMode::TimeVarying), x);
        }
        for b in self.elements.bearings() {
            e += b.potential(x);
        }
        self.external_forces(t, scratch);
        for i in 0..n {
            e -= scratch[i] * x[i];
        }
        e
    }

    /// Largest natural frequency (rad/s), for step-size and tolerance scales.
    pub fn max_omega_rad_per_s(&self) -> f64 {
        self.modes.omegas_rad_per_s.iter().cloned().fold(0.0, f64::max)
    }
}

impl OdeSystem for GearboxModel {
    fn dim(&self) -> usize {
        2 * self.dofs()
    }

    fn rhs(&self, t: f64, y: &[f64], dy: &mut [f64]) {
        let n = self.dofs();
        let (x, v) = y.split_at(n);
        let (dx, dv) = dy.split_at_mut(n);
        dx.copy_from_slice(v);
        self.external_forces(t, dv);
        self.subtract_internal(&self.drive, x, dv);
        for (a, im) in dv.iter_mut().zip(&self.inv_mass) {
            *a *= im;
        }
        if !self.damping_over_mass.is_empty() {
            for (row, a) in self.damping_over_mass.chunks_exact(n).zip(dv.iter_mut()) {
                let mut s = 0.0;
                for (c, vi) in row.iter().zip(v) {
                    s += c * vi;
                }
                *a -= s;
            }
        }
    }

    fn next_breakpoint(&self, t: f64) -> f64 {
        // Distributed faults change the elements at their onset.
        let next = self
            .faults
            .iter()
            .filter(|f| !f.kind.is_tooth_fault() && f.onset_secs > t)
            .map(|f| f.onset_secs)
            .fold(f64::INFINITY, f64::min);
        if self.params.stiffness_variation == StiffnessVariation::Constant {
            return next;
        }
        let fm = self.params.mesh_frequency_hz;
        let s = fm * t;
        let wave = self
            .elements
            .meshes
            .iter()
            .map(|m| m.next_switch_cycles(s))
            .fold(f64::INFINITY, f64::min);
        let tooth = self.tooth_faults.next_switch_secs(t, fm, &self.teeth);
        (wave / fm).min(next).min(tooth)
    }

    fn prepare_interval(&mut self, t0: f64, t1: f64) {
        // The stepper guarantees no stiffness switch inside (t0, t1), so the
        // midpoint gives the value for the whole interval unambiguously.
        let tm = 0.5 * (t0 + t1);
        self.frozen_from = t0;
        self.frozen_until.set(f64::NAN);
        for e in 0..self.drive.len() {
            let d = self.mesh_drive_at(e, tm, StiffnessMode::TimeVarying);
            let levels = &self.tooth_faults.meshes[e].levels;
            self.drive_level[e] = levels.iter().position(|l| l.same(&d)).map_or(u8::MAX, |i| i as u8);
            self.drive[e] = d;
        }
    }

    fn output_count(&self) -> usize {
        GearboxModel::output_count(self)
    }

    fn outputs(&self, y: &[f64], a: &[f64], out: &mut [f64]) {
        self.outputs_from_state(y, a, out);
    }
}

/// The regime bits of mesh `e` in key `key`.
#[inline]
fn mesh_bits(key: u128, e: usize) -> u8 {
    ((key >> (MESH_KEY_BITS as usize * e)) & 0xff) as u8
}

impl PiecewiseLinear for GearboxModel {
    fn dofs(&self) -> usize {
        self.layout.dim()
    }

    /// Eight bits per mesh (`elements::MESH_KEY_BITS`): drive level, drive
    /// terms touching, back flank touching (with the normal or the wedged
    /// threshold); `None` with the smoothed law or a clearance bearing in contact.
    fn regime(&self, x: &[f64]) -> Option<u128> {
        let probe = self.regime_probe.as_ref()?;
        // All deflections at once: one column sweep over the dense probe.
        let mut d = [0.0f64; RegimeProbe::MAX_ROWS];
        let d = &mut d[..probe.rows];
        for (col, &xj) in probe.matrix.chunks_exact(probe.rows).zip(x) {
            for (o, &g) in d.iter_mut().zip(col) {
                *o += g * xj;
            }
        }
        self.regime_from_probe(d)
    }

    fn probe(&self) -> &[f64] {
        self.regime_probe.as_ref().map_or(&[], |p| &p.matrix)
    }

    fn probe_rows(&self) -> usize {
        self.regime_probe.as_ref().map_or(0, |p| p.rows)
    }

    fn regime_from_probe(&self, d: &[f64]) -> Option<u128> {
        let probe = self.regime_probe.as_ref()?;
        if probe.offset_clearance {
            return None;
        }
        for (i, &(_, clearance)) in probe.bearings.iter().enumerate() {
            let (p, q) = (d[probe.bearing_row0 + 2 * i], d[probe.bearing_row0 + 2 * i + 1]);
            if p * p + q * q > clearance * clearance {
                return None;
            }
        }
        let mut key = 0u128;
        for (e, m) in self.elements.meshes.iter().enumerate() {
            let level = self.drive_level[e];
            if level == u8::MAX {
                return None;
            }
            let bits = m.regime_bits_from(level, &self.drive[e], d[3 * e], d[3 * e + 1], d[3 * e + 2]);
            key |= (bits as u128) << (MESH_KEY_BITS as usize * e);
        }
        Some(key)
    }

    fn guards(&self, key: u128, d: &[f64], out: &mut Vec<Guard>) {
        let Some(probe) = self.regime_probe.as_ref() else {
            return;
        };
        for (e, m) in self.elements.meshes.iter().enumerate() {
            let bits = mesh_bits(key, e);
            let drive = &self.tooth_faults.meshes[e].levels[(bits & 0xf) as usize];
            let rows = (3 * e, probe.second_drive_row[e]);
            m.push_guards(bits, drive, rows, d[3 * e + 1], d[3 * e + 2], out);
        }
        // Linear regimes have every clearance bearing open.
        for (i, &(_, clearance)) in probe.bearings.iter().enumerate() {
            let p = probe.bearing_row0 + 2 * i;
            out.push(Guard::Radial {
                p,
                q: p + 1,
                radius_m: clearance,
            });
        }
    }

    fn frequency_bound_rad_per_s(&self) -> f64 {
        self.frequency_bound_rad_per_s
    }

    fn regime_system(&self, key: u128, k: &mut [f64], c: &mut [f64]) {
        let n = self.dofs();
        k.fill(0.0);
        c.fill(0.0);
        for (i, s) in self.elements.support_diag.iter().enumerate() {
            k[i * n + i] += s;
        }
        for b in self.elements.bearings() {
            // Open clearance bearings carry nothing; closed ones never reach here.
            if b.clearance_m == 0.0 {
                b.add_linear_stiffness(k, n);
                b.add_offset_force(c);
            }
        }
        for (e, m) in self.elements.meshes.iter().enumerate() {
            let bits = mesh_bits(key, e);
            let drive = &self.tooth_faults.meshes[e].levels[(bits & 0xf) as usize];
            m.add_regime_system(bits, drive, k, c, n);
        }
    }

    fn regime_outputs(&self, key: u128, cs: &mut [f64], ca: &mut [f64], d: &mut [f64]) {
        self.regime_outputs_into(key, cs, ca, d);
    }

    fn inv_mass(&self) -> &[f64] {
        &self.inv_mass
    }
    fn damping_over_mass(&self) -> &[f64] {
        &self.damping_over_mass
    }
    fn forcing(&self) -> &HarmonicForcing {
        &self.forcing
    }
}
