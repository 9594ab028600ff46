//! What the sensors read at each sample time, as outputs of the model: the
//! ring's absolute acceleration and the tooth forces. Within a regime they
//! are linear in the state, so the exact stepper propagates them alone
//! (`integrate::piecewise::SampleKind::Outputs`) instead of the whole state
//! per sample; elsewhere they come from the state. It propagates every row
//! at every sample, so a run gives only the rows its sensors read
//! ([`OutputSet`]).

use super::GearboxModel;

/// The ring's absolute (fixed-frame) acceleration resolved on the carrier
/// axes, `a_c + 2 W x v_c - W^2 r_c` (m/s^2): x, then y.
pub const RING_X: usize = 0;
pub const RING_Y: usize = 1;
/// With [`OutputSet::Meshes`]: the ring's rotational acceleration as a
/// length at its base circle (m/s^2).
pub const RING_U: usize = 2;
/// With [`OutputSet::Meshes`]: mesh `e`'s net tooth force `drive - back`
/// (N) is output `MESH0 + e`.
pub const MESH0: usize = 3;

/// Which outputs a model gives, after `RING_X` and `RING_Y`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum OutputSet {
    /// `RING_U`, then every mesh's net force from `MESH0`.
    #[default]
    Meshes,
    /// The ring's u if `ring_u`, then, with `gains = Some((sun, ring))`,
    /// one path force per planet j, `sun F_sun,j + ring F_ring,j` (N scaled
    /// by the gains): all that accelerometers with these path gains read.
    PlanetPaths { ring_u: bool, gains: Option<(f64, f64)> },
}

impl OutputSet {
    /// Outputs of a model with `meshes` meshes (two per planet).
    pub fn count(self, meshes: usize) -> usize {
        match self {
            OutputSet::Meshes => MESH0 + meshes,
            OutputSet::PlanetPaths { gains, .. } => self.paths_start() + if gains.is_some() { meshes / 2 } else { 0 },
        }
    }

    /// Index of the ring's u, if given.
    pub fn ring_u(self) -> Option<usize> {
        match self {
            OutputSet::Meshes | OutputSet::PlanetPaths { ring_u: true, .. } => Some(RING_U),
            OutputSet::PlanetPaths { ring_u: false, .. } => None,
        }
    }

    /// Index of the first mesh or planet path force.
    pub fn paths_start(self) -> usize {
        2 + usize::from(self.ring_u().is_some())
    }
}

impl GearboxModel {
    /// See [`OutputSet::count`].
    pub fn output_count(&self) -> usize {
        self.output_set.count(self.elements.meshes.len())
    }

    pub fn output_set(&self) -> OutputSet {
        self.output_set
    }

    /// The outputs to give from now on (before the exact stepper's sampling starts).
    pub fn set_output_set(&mut self, set: OutputSet) {
        self.output_set = set;
    }

    /// The outputs at state `y = [x, v]` with accelerations `a` (the
    /// right-hand side's second half), the mesh forces with the stiffness
    /// of the current interval, as the right-hand side uses it.
    pub fn outputs_from_state(&self, y: &[f64], a: &[f64], out: &mut [f64]) {
        let n = self.dofs();
        let r = self.layout().ring();
        let w = self.carrier_speed_rad_per_s;
        out[RING_X] = a[r] - 2.0 * w * y[n + r + 1] - w * w * y[r];
        out[RING_Y] = a[r + 1] + 2.0 * w * y[n + r] - w * w * y[r + 1];
        if let Some(u) = self.output_set.ring_u() {
            out[u] = a[r + 2];
        }
        let p0 = self.output_set.paths_start();
        let net = |e: usize| {
            let (f_d, f_b, ..) = self.elements.meshes[e].forces(self.law, &self.drive[e], &y[..n]);
            f_d - f_b
        };
        match self.output_set {
            OutputSet::Meshes => {
                for e in 0..self.elements.meshes.len() {
                    out[p0 + e] = net(e);
                }
            }
            OutputSet::PlanetPaths { gains: None, .. } => {}
            OutputSet::PlanetPaths {
                gains: Some((sun, ring)),
                ..
            } => {
                // Planet j: sun mesh 2j, ring mesh 2j + 1.
                for j in 0..self.elements.meshes.len() / 2 {
                    out[p0 + j] = sun * net(2 * j) + ring * net(2 * j + 1);
                }
            }
        }
    }

    /// The outputs in regime `key` as `o = Cs y + Ca a + d` (see
    /// `PiecewiseLinear::regime_outputs`).
    pub(crate) fn regime_outputs_into(&self, key: u128, cs: &mut [f64], ca: &mut [f64], d: &mut [f64]) {
        let n = self.dofs();
        let r = self.layout().ring();
        let w = self.carrier_speed_rad_per_s;
        let (row, n2) = (|o: usize, j: usize| o * 2 * n + j, 2 * n);
        cs[row(RING_X, n + r + 1)] = -2.0 * w;
        cs[row(RING_X, r)] = -w * w;
        ca[RING_X * n + r] = 1.0;
        cs[row(RING_Y, n + r)] = 2.0 * w;
        cs[row(RING_Y, r + 1)] = -w * w;
        ca[RING_Y * n + r + 1] = 1.0;
        if let Some(u) = self.output_set.ring_u() {
            ca[u * n + r + 2] = 1.0;
        }
        let p0 = self.output_set.paths_start();
        d[..p0].fill(0.0);
        // The net force of mesh `e` as `row x + offset`: adds into `row`, returns the offset.
        let net = |e: usize, row: &mut [f64]| {
            let bits = super::mesh_bits(key, e);
            let drive = &self.tooth_faults.meshes[e].levels[(bits & 0xf) as usize];
            self.elements.meshes[e].add_regime_net_force(bits, drive, row)
        };
        match self.output_set {
            OutputSet::Meshes => {
                for e in 0..self.elements.meshes.len() {
                    let o = p0 + e;
                    d[o] = net(e, &mut cs[o * n2..o * n2 + n]);
                }
            }
            OutputSet::PlanetPaths { gains: None, .. } => {}
            OutputSet::PlanetPaths {
                gains: Some((sun, ring)),
                ..
            } => {
                // Once per regime: a scratch row per mesh.
                let mut row = vec![0.0; n];
                for j in 0..self.elements.meshes.len() / 2 {
                    let o = p0 + j;
                    d[o] = 0.0;
                    for (e, g) in [(2 * j, sun), (2 * j + 1, ring)] {
                        row.fill(0.0);
                        d[o] += g * net(e, &mut row);
                        for (c, r) in cs[o * n2..o * n2 + n].iter_mut().zip(&row) {
                            *c += g * r;
                        }
                    }
                }
            }
        }
    }
}
