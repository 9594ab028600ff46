//! What the sensors read at each sample time, as outputs of the model: the
//! ring's absolute acceleration and every mesh's net tooth force. Within a
//! regime they are linear in the state, so the exact stepper propagates
//! them alone (`integrate::piecewise::SampleKind::Outputs`) instead of the
//! whole state per sample; elsewhere they come from the state.

use super::GearboxModel;

/// The ring's absolute (fixed-frame) acceleration resolved on the carrier
/// axes, `a_c + 2 W x v_c - W^2 r_c` (m/s^2): x, then y.
pub const RING_X: usize = 0;
pub const RING_Y: usize = 1;
/// The ring's rotational acceleration as a length at its base circle (m/s^2).
pub const RING_U: usize = 2;
/// Mesh `e`'s net tooth force `drive - back` (N) is output `MESH0 + e`.
pub const MESH0: usize = 3;

/// Outputs of a model with `meshes` meshes.
pub const fn count(meshes: usize) -> usize {
    MESH0 + meshes
}

impl GearboxModel {
    /// See [`count`].
    pub fn output_count(&self) -> usize {
        count(self.elements.meshes.len())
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
        out[RING_U] = a[r + 2];
        for (e, m) in self.elements.meshes.iter().enumerate() {
            let (f_d, f_b, ..) = m.forces(self.law, &self.drive[e], &y[..n]);
            out[MESH0 + e] = f_d - f_b;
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
        ca[RING_U * n + r + 2] = 1.0;
        d[..MESH0].fill(0.0);
        for (e, m) in self.elements.meshes.iter().enumerate() {
            let bits = super::mesh_bits(key, e);
            let drive = &self.tooth_faults.meshes[e].levels[(bits & 0xf) as usize];
            let o = MESH0 + e;
            d[o] = m.add_regime_net_force(bits, drive, &mut cs[o * n2..o * n2 + n]);
        }
    }
}
