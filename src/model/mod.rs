//! The Guo-Parker lumped-parameter planetary gear model: parameters, state
//! layout, force elements, right-hand side, linearisation, modal analysis
//! and static equilibrium. Pure computation: no I/O, and no allocation in
//! the right-hand side.

pub mod elements;
pub mod layout;
pub mod modal;
pub mod params;
pub mod statics;

pub use elements::{BearingForce, ContactState, Gear, MeshForce};
pub use layout::Layout;
pub use modal::{ModeKind, Modes};
pub use params::*;

use crate::integrate::piecewise::{Guard, Harmonic, HarmonicForcing, PiecewiseLinear};
use crate::integrate::OdeSystem;
use elements::{Elements, Law};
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
    /// Drive-side stiffness per mesh, frozen over the current integration
    /// interval (the stepper never crosses a switching instant).
    k_drive: Vec<f64>,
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
    meshes: usize,
    matrix: Vec<f64>,
    /// (index into the element bearings, clearance) of clearance bearings.
    bearings: Vec<(usize, f64)>,
}

impl RegimeProbe {
    const MAX_ROWS: usize = 128;

    fn new(elements: &Elements, law: Law, n: usize) -> Option<Self> {
        if !matches!(law, Law::Exact) || elements.meshes.len() > 32 {
            return None;
        }
        let bearings: Vec<(usize, f64)> = elements
            .bearings()
            .enumerate()
            .filter(|(_, b)| b.stiffness_n_per_m > 0.0 && b.clearance_m > 0.0)
            .map(|(i, b)| (i, b.clearance_m))
            .collect();
        let meshes = elements.meshes.len();
        let rows = 3 * meshes + 2 * bearings.len();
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
        }
        let all: Vec<_> = elements.bearings().collect();
        for (i, &(bi, _)) in bearings.iter().enumerate() {
            let b = all[bi];
            for (a, &dof) in b.dofs.iter().enumerate() {
                matrix[dof * rows + 3 * meshes + 2 * i] += b.grad_p[a];
                matrix[dof * rows + 3 * meshes + 2 * i + 1] += b.grad_q[a];
            }
        }
        Some(RegimeProbe {
            rows,
            meshes,
            matrix,
            bearings,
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
        let k_drive = elements.meshes.iter().map(|m| m.mean_stiffness_n_per_m).collect();
        let mut model = GearboxModel {
            law: Law::new(&params.contact),
            loads: Loads::from_params(&params),
            carrier_speed_rad_per_s: params.carrier_speed_rad_per_s(),
            forcing: Self::build_forcing(&params, &Loads::from_params(&params), &layout),
            regime_probe: RegimeProbe::new(&elements, Law::new(&params.contact), n),
            params,
            layout,
            elements,
            mass,
            inv_mass,
            damping_over_mass: Vec::new(),
            modes: Modes::default(),
            k_drive,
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

    /// Drive stiffness of mesh `e` at time `t`.
    pub fn mesh_stiffness_at(&self, e: usize, t: f64, mode: StiffnessMode) -> f64 {
        let m = &self.elements.meshes[e];
        match (mode, self.params.stiffness_variation) {
            (StiffnessMode::TimeVarying, StiffnessVariation::Rectangular) => {
                m.stiffness_at(self.params.mesh_frequency_hz * t)
            }
            _ => m.mean_stiffness_n_per_m,
        }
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
    pub(crate) fn subtract_internal(&self, k_drive: &[f64], x: &[f64], out: &mut [f64]) {
        for (i, k) in self.elements.support_diag.iter().enumerate() {
            out[i] -= k * x[i];
        }
        let law = self.law;
        for (m, &k) in self.elements.meshes.iter().zip(k_drive) {
            m.subtract_force(law, k, x, out);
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
            m.add_jacobian(self.law, self.mesh_stiffness_at(e, t, mode), x, k, n);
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
    pub fn static_residual(&self, x: &[f64], t: f64, mode: StiffnessMode, k_drive: &mut [f64], r: &mut [f64]) {
        for (e, k) in k_drive.iter_mut().enumerate() {
            *k = self.mesh_stiffness_at(e, t, mode);
        }
        self.external_forces(t, r);
        self.subtract_internal(k_drive, x, r);
    }

    /// Every mesh's forces and state at time `t`, displacement `x`.
    pub fn mesh_forces(&self, t: f64, x: &[f64], out: &mut [MeshForce]) {
        self.mesh_forces_with_mode(t, x, StiffnessMode::TimeVarying, out);
    }

    /// Mesh forces with the stiffness taken as `mode` says.
    pub fn mesh_forces_with_mode(&self, t: f64, x: &[f64], mode: StiffnessMode, out: &mut [MeshForce]) {
        self.mesh_forces_with(x, out, |e| self.mesh_stiffness_at(e, t, mode));
    }

    /// Mesh forces with the stiffness frozen for the current interval (what
    /// the integrator used for the step that just ended).
    /// Mesh forces at `x` with the stiffness that holds just after `t`: at
    /// a stiffness switch, the level of the next interval (a force jump at
    /// the switch is then seen on both sides).
    pub fn mesh_forces_after(&self, t: f64, x: &[f64], out: &mut [MeshForce]) {
        let next = self.next_breakpoint(t);
        let tm = if next.is_finite() { 0.5 * (t + next) } else { t };
        self.mesh_forces_with_mode(tm, x, StiffnessMode::TimeVarying, out);
    }

    pub fn mesh_forces_frozen(&self, x: &[f64], out: &mut [MeshForce]) {
        self.mesh_forces_with(x, out, |e| self.k_drive[e]);
    }

    fn mesh_forces_with(&self, x: &[f64], out: &mut [MeshForce], k: impl Fn(usize) -> f64) {
        for (e, (m, o)) in self.elements.meshes.iter().zip(out.iter_mut()).enumerate() {
            // Anything above a micronewton-per-stiffness-unit counts as touching.
            let threshold = m.mean_stiffness_n_per_m * 1e-12;
            *o = m.evaluate(self.law, k(e), x, threshold);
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
            e += m.potential(self.mesh_stiffness_at(i, t, StiffnessMode::TimeVarying), x);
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
        self.subtract_internal(&self.k_drive, x, dv);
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
        if self.params.stiffness_variation == StiffnessVariation::Constant {
            return f64::INFINITY;
        }
        let fm = self.params.mesh_frequency_hz;
        let s = fm * t;
        let next = self
            .elements
            .meshes
            .iter()
            .map(|m| m.next_switch_cycles(s))
            .fold(f64::INFINITY, f64::min);
        next / fm
    }

    fn prepare_interval(&mut self, t0: f64, t1: f64) {
        // The stepper guarantees no stiffness switch inside (t0, t1), so the
        // midpoint gives the value for the whole interval unambiguously.
        let tm = 0.5 * (t0 + t1);
        for e in 0..self.k_drive.len() {
            self.k_drive[e] = self.mesh_stiffness_at(e, tm, StiffnessMode::TimeVarying);
        }
    }
}

impl PiecewiseLinear for GearboxModel {
    fn dofs(&self) -> usize {
        self.layout.dim()
    }

    /// Four bits per mesh: stiffness level, drive flank touching, back
    /// flank touching (with the normal or the wedged threshold); `None`
    /// with the smoothed law or a clearance bearing in contact.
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
        for (i, &(_, clearance)) in probe.bearings.iter().enumerate() {
            let (p, q) = (d[3 * probe.meshes + 2 * i], d[3 * probe.meshes + 2 * i + 1]);
            if p * p + q * q > clearance * clearance {
                return None;
            }
        }
        let mut key = 0u128;
        for (e, m) in self.elements.meshes.iter().enumerate() {
            key |= (m.regime_bits_from(self.k_drive[e], d[3 * e], d[3 * e + 1], d[3 * e + 2]) as u128) << (4 * e);
        }
        Some(key)
    }

    fn guards(&self, key: u128, d: &[f64], out: &mut Vec<Guard>) {
        let Some(probe) = self.regime_probe.as_ref() else {
            return;
        };
        for (e, m) in self.elements.meshes.iter().enumerate() {
            let bits = ((key >> (4 * e)) & 0xf) as u8;
            m.push_guards(bits, 3 * e, d[3 * e + 1], d[3 * e + 2], out);
        }
        // Linear regimes have every clearance bearing open.
        for (i, &(_, clearance)) in probe.bearings.iter().enumerate() {
            let p = 3 * probe.meshes + 2 * i;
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
            }
        }
        let constant = self.params.stiffness_variation == StiffnessVariation::Constant;
        for (e, m) in self.elements.meshes.iter().enumerate() {
            m.add_regime_system(((key >> (4 * e)) & 0xf) as u8, constant, k, c, n);
        }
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
