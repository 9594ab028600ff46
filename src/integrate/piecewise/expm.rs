//! The exponential of a regime's matrix and its application: `exp(A h)`
//! by a degree-6 Taylor step and squaring (only the top block row of the
//! augmented matrix is formed), and `exp(A s) z` for any `s` up to the
//! substep from the stored powers plus a Taylor remainder.

use super::kernels::{MatVec, MatVecPrefix};
use super::regime::Regime;
use nalgebra::DMatrix;

/// What a propagation needs besides the regime and the buffers.
pub(super) struct Propagator {
    pub(super) kernel: MatVec,
    pub(super) kernel_prefix: MatVecPrefix,
    pub(super) u_gen: u64,
    /// Degrees of freedom (the position rows, whose rates are the velocities).
    pub(super) n: usize,
    pub(super) rows: usize,
    pub(super) stride: usize,
    pub(super) lower_stride: usize,
    pub(super) substep_secs: f64,
    pub(super) levels: usize,
}

impl Propagator {
    /// The constant-force response of level `k`, for the `u` of `z`.
    pub(super) fn forced<'r>(&self, regime: &'r mut Regime, k: usize, z: &[f64]) -> &'r [f64] {
        let (rows, stride) = (self.rows, self.stride);
        if regime.forced_gen[k] != self.u_gen {
            (self.kernel)(&regime.levels[k][stride * rows..], &z[rows..], &mut regime.forced[k]);
            regime.forced_gen[k] = self.u_gen;
        }
        &regime.forced[k]
    }

    /// `z = exp(A h_k) z` with the stored power `k`.
    pub(super) fn apply_level_in_place(&self, regime: &mut Regime, k: usize, z: &mut [f64], tmp: &mut [f64]) {
        let (rows, stride) = (self.rows, self.stride);
        (self.kernel)(&regime.levels[k][..stride * rows], &z[..rows], &mut tmp[..stride]);
        let g = self.forced(regime, k, z);
        for ((o, t), g) in z[..rows].iter_mut().zip(&tmp[..rows]).zip(g) {
            *o = t + g;
        }
    }

    /// `dst = exp(A h_k) src`.
    pub(super) fn apply_level(&self, regime: &mut Regime, k: usize, src: &[f64], dst: &mut [f64], tmp: &mut [f64]) {
        dst.copy_from_slice(src);
        self.apply_level_in_place(regime, k, dst, tmp);
    }

    /// `out = A z` over the first `z.len()` columns (all of them, or the
    /// `rows` before `u`): the velocities, then one product for the rest.
    /// Row for row the same sums as the product with all of `A`.
    pub(super) fn a_times(&self, regime: &Regime, z: &[f64], out: &mut [f64]) {
        let (n, ls) = (self.n, self.lower_stride);
        (self.kernel)(&regime.a_lower[..ls * z.len()], z, &mut out[n..n + ls]);
        out[..n].copy_from_slice(&z[n..2 * n]);
    }

    /// `dst = exp(A s) src` for `0 < s <= substep`: the binary digits of
    /// `s / substep` pick the stored powers; what is left below the finest
    /// one is a Taylor step.
    #[allow(clippy::too_many_arguments, reason = "disjoint buffers of the stepper")]
    pub(super) fn run(
        &self,
        regime: &mut Regime,
        s: f64,
        src: &[f64],
        dst: &mut [f64],
        tmp: &mut [f64],
        tay: &mut [f64],
        count: &mut u64,
    ) {
        let rows = self.rows;
        dst.copy_from_slice(src);
        let mut q = s / self.substep_secs;
        // A full substep up to rounding of `(t + h) - t`.
        if q >= 1.0 - 1e-7 {
            self.apply_level_in_place(regime, 0, dst, tmp);
            *count += 1;
            return;
        }
        let mut frac = 1.0;
        for k in 1..=self.levels {
            frac *= 0.5;
            if q >= frac {
                self.apply_level_in_place(regime, k, dst, tmp);
                *count += 1;
                q -= frac;
            }
        }
        // What is left is below the finest power: a 4th-order Taylor step of
        // the exact linear ODE, error ~ (w r)^5 / 120 (about 1e-7 at 2.8 kHz
        // with the default finest power of 100 us / 16; about 2e-5 at 3.9 kHz with 200 us / 16).
        let r = q * self.substep_secs;
        if r > 0.0 {
            let (mut term, mut next) = (tmp, tay);
            self.a_times(regime, &dst[..], term);
            let mut coef = r;
            for k in 2..=5 {
                for i in 0..rows {
                    dst[i] += coef * term[i];
                }
                if k == 5 {
                    break;
                }
                // The u part of A^k z is zero for k >= 1 (u is constant).
                self.a_times(regime, &term[..rows], next);
                std::mem::swap(&mut term, &mut next);
                coef *= r / k as f64;
            }
        }
    }
}

/// Scratch of a regime's set-up, allocated once per stepper: top block
/// rows `[U1, U2]` (`rows` x `na`), column-major with the propagators'
/// padded stride, as the levels store them. `e` ends up holding
/// `[E, F]` of `exp(A h)`.
pub(super) struct ExpWork {
    pub(super) rows: usize,
    pub(super) stride: usize,
    pub(super) e: Vec<f64>,
    pub(super) e2: Vec<f64>,
    pub(super) x: Vec<f64>,
    pub(super) p: Vec<f64>,
    pub(super) q: Vec<f64>,
    pub(super) r: Vec<f64>,
}

impl ExpWork {
    pub(super) fn new(rows: usize, stride: usize, na: usize) -> Self {
        let z = || vec![0.0; stride * na];
        ExpWork {
            rows,
            stride,
            e: z(),
            e2: z(),
            x: z(),
            p: z(),
            q: z(),
            r: z(),
        }
    }

    /// `out = [U1 V1, U1 V2]`: the top rows of the product of two matrices
    /// whose `u` rows are zero, a column at a time with the stepper's
    /// matrix-vector kernel (`U1` stays in cache; far fewer instructions
    /// than a general GEMM at these sizes).
    pub(super) fn top_mul(kernel: MatVec, rows: usize, stride: usize, u: &[f64], v: &[f64], out: &mut [f64]) {
        let u1 = &u[..stride * rows];
        for (vc, oc) in v.chunks_exact(stride).zip(out.chunks_exact_mut(stride)) {
            kernel(u1, &vc[..rows], oc);
        }
    }

    /// `[E, F]` of `exp(A h)` into `e` by a degree-6 Taylor series, from
    /// `A`'s top rows `a` (the `u` rows of `A` are zero, so
    /// `A = [[A11, B], [0, 0]]` and `exp(A h) = [[E, F], [0, I]]`).
    pub(super) fn taylor_top(&mut self, kernel: MatVec, a: &[f64], h: f64) {
        // Paterson-Stockmeyer: I + X + X^2/2 + X^3/6 + X^3 (X/24 + X^2/120 + X^3/720)
        // with X = A h, three products instead of six.
        let (rows, stride) = (self.rows, self.stride);
        for (x, a) in self.x.iter_mut().zip(a) {
            *x = a * h;
        }
        Self::top_mul(kernel, rows, stride, &self.x, &self.x, &mut self.p);
        Self::top_mul(kernel, rows, stride, &self.p, &self.x, &mut self.q);
        for (((r, x), p), q) in self.r.iter_mut().zip(&self.x).zip(&self.p).zip(&self.q) {
            *r = x / 24.0 + p / 120.0 + q / 720.0;
        }
        Self::top_mul(kernel, rows, stride, &self.q, &self.r, &mut self.e2);
        for ((((e, s), x), p), q) in self.e.iter_mut().zip(&self.e2).zip(&self.x).zip(&self.p).zip(&self.q) {
            *e = x + p / 2.0 + q / 6.0 + s;
        }
        for i in 0..rows {
            self.e[i * stride + i] += 1.0;
        }
    }

    /// `[[E, F], [0, I]]^2 = [[E^2, E F + F], [0, I]]`, in place.
    pub(super) fn square_top(&mut self, kernel: MatVec) {
        let (rows, stride) = (self.rows, self.stride);
        Self::top_mul(kernel, rows, stride, &self.e, &self.e, &mut self.e2);
        for (o, f) in self.e2[stride * rows..].iter_mut().zip(&self.e[stride * rows..]) {
            *o += f;
        }
        std::mem::swap(&mut self.e, &mut self.e2);
    }
}

/// The first `rows` rows of `m`, column-major with column stride `stride`
/// (the padding rows stay zero).
pub(super) fn column_major_padded(m: &DMatrix<f64>, rows: usize, stride: usize) -> Vec<f64> {
    let mut cm = Vec::with_capacity(stride * m.ncols());
    // DMatrix is column-major too: whole column prefixes at a time.
    for src in m.as_slice().chunks_exact(m.nrows()) {
        cm.extend_from_slice(&src[..rows]);
        cm.resize(cm.len() + stride - rows, 0.0);
    }
    cm
}

#[cfg(test)]
mod tests {
    use super::super::kernels::select_kernel;
    use super::super::testing::{max_rel, Oscillator};
    use super::super::PiecewiseOptions;
    use super::*;

    /// `[E, F]` of `exp(A h)` by Taylor at `h / 2^squarings`, then squaring.
    fn top_exp(a: &DMatrix<f64>, rows: usize, h: f64, squarings: u32) -> Vec<f64> {
        let (kernel, _, _) = select_kernel();
        let stride = rows.next_multiple_of(8);
        let mut w = ExpWork::new(rows, stride, a.ncols());
        w.taylor_top(
            kernel,
            &column_major_padded(a, rows, stride),
            h / f64::from(1u32 << squarings),
        );
        for _ in 0..squarings {
            w.square_top(kernel);
        }
        w.e
    }

    /// The error bound of `taylor_top` then `q` squarings, relative to
    /// the solution's size, for a fastest mode at `w h = theta`: degree 6
    /// leaves `(theta / 2^q)^7 / 7!` per finest step, `2^q` of them, plus
    /// rounding that the squarings amplify as much.
    fn bound(theta: f64, q: u32) -> f64 {
        let k = f64::from(1u32 << q);
        2.0 * k * (theta / k).powi(7) / 5040.0 + k * 16.0 * f64::EPSILON
    }

    #[test]
    fn oscillator_exponential_matches_its_closed_form() {
        // z = [x, v, u]: x' = v, v' = -w^2 x + u. exp(A h) has
        // E = [[c, s/w], [-w s, c]] and F = [(1 - c)/w^2, s/w].
        let w = std::f64::consts::TAU * 2800.0;
        let a = DMatrix::from_row_slice(3, 3, &[0.0, 1.0, 0.0, -w * w, 0.0, 1.0, 0.0, 0.0, 0.0]);
        for (h, squarings) in [(1e-4, 4), (2e-4, 4), (3.7e-5, 2), (1e-3, 8)] {
            let e = top_exp(&a, 2, h, squarings);
            let (s, c) = (w * h).sin_cos();
            // Column-major, stride 8: column j holds rows 0 and 1.
            let want = [c, -w * s, s / w, c, (1.0 - c) / (w * w), s / w];
            let got = [e[0], e[1], e[8], e[9], e[16], e[17]];
            // Scaled per entry by its size in the solution (x ~ 1, v ~ w).
            let scale = [1.0, w, 1.0 / w, 1.0, 1.0 / (w * w), 1.0 / w];
            let tol = bound(w * h, squarings);
            for k in 0..6 {
                let err = (got[k] - want[k]).abs() / scale[k];
                assert!(
                    err < tol,
                    "h {h}: entry {k}: {} vs {} ({err:.1e} > {tol:.1e})",
                    got[k],
                    want[k]
                );
            }
        }
    }

    #[test]
    fn exponential_matches_pade_on_a_damped_forced_system() {
        // Two coupled damped masses, one harmonic and the constant force:
        // z = [x1, x2, v1, v2, sin, cos, u1, u2]; against nalgebra's
        // scaling-and-squaring Pade exponential of the whole matrix.
        let (wf, h) = (900.0, 2e-5);
        #[rustfmt::skip]
        let a = DMatrix::from_row_slice(8, 8, &[
            0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0,
            0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0,
            -3.0e8, 1.0e8, -40.0, 10.0, 0.5, 0.0, 1.0, 0.0,
            2.0e8, -5.0e8, 10.0, -60.0, 0.0, 0.3, 0.0, 0.5,
            0.0, 0.0, 0.0, 0.0, 0.0, wf, 0.0, 0.0,
            0.0, 0.0, 0.0, 0.0, -wf, 0.0, 0.0, 0.0,
            0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
            0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
        ]);
        let e = top_exp(&a, 6, h, 4);
        let pade = (&a * h).exp();
        let norm = pade.abs().max();
        // The fastest mode is below sqrt(7e8) rad/s (Gershgorin on K).
        let tol = bound(7e8f64.sqrt() * h, 4) + 1e-14;
        for i in 0..6 {
            for j in 0..8 {
                let err = (e[j * 8 + i] - pade[(i, j)]).abs() / norm;
                assert!(
                    err < tol,
                    "({i}, {j}): {} vs {} ({err:.1e} > {tol:.1e})",
                    e[j * 8 + i],
                    pade[(i, j)]
                );
            }
        }
    }

    #[test]
    fn propagation_of_any_length_matches_the_closed_form() {
        // Stored powers for the binary digits of s / substep, Taylor below
        // the finest (error ~ (w r)^5 / 120 relative, r < substep / 16).
        let sys = Oscillator::free(500.0, 3.0e3);
        let mut st = sys.stepper(PiecewiseOptions::default(), &[1e-3, 0.0]);
        st.ensure_regime(&sys, 0);
        st.load_z(0.0);
        let p = st.propagator();
        let regime = &mut st.regimes[st.cur];
        let mut count = 0;
        for frac in [1.0, 0.5, 0.75, 0.3, 0.0625, 0.01, 0.999] {
            let s = frac * p.substep_secs;
            let mut dst = vec![0.0; st.na];
            p.run(regime, s, &st.z, &mut dst, &mut st.z_tmp, &mut st.z_tay, &mut count);
            let (x, v) = sys.free_x((1e-3, 0.0), s);
            let w = sys.w_sq.sqrt();
            let err = max_rel(&dst[..1], &[x], 1e-3).max(max_rel(&dst[1..2], &[v], 1e-3 * w));
            // The remainder below substep / 16 is a 4th-order Taylor step.
            let r = p.substep_secs / 16.0;
            let tol = (w * r).powi(5) / 120.0 + 1e-13;
            assert!(
                err < tol,
                "s = {frac} substep: ({}, {}) vs ({x}, {v}): {err:.1e}",
                dst[0],
                dst[1]
            );
            // The constant force rides along unchanged.
            assert_eq!(dst[2], 3.0e3);
        }
        // One product per binary digit used: 1 + 1 + 2 + ...
        assert!(count >= 7, "{count}");
    }
}
