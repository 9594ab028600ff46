//! Guards and events: the functions of the probe's deflections that stay
//! positive while a regime holds, the check that none can dip to zero
//! inside a window (Hermite interpolation and Bernstein bounds), the root
//! of one that crossed, and bisection on the exact solution.

use super::PiecewiseExact;
use super::PiecewiseLinear;

/// A function of the regime probe's deflections `d` that is positive
/// while a regime holds; the exact stepper watches it between the ends of
/// a substep (see `integrate::piecewise`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Guard {
    /// `sign (d[row] - offset_m)`.
    Linear { row: usize, sign: f64, offset_m: f64 },
    /// `radius_m^2 - d[p]^2 - d[q]^2`: a clearance bearing stays open.
    Radial { p: usize, q: usize, radius_m: f64 },
}

impl PiecewiseExact {
    /// Deflections, rates and accelerations at the window start (`z`), and
    /// the guards of `key` there.
    pub(super) fn measure_start<S: PiecewiseLinear>(&mut self, sys: &S, key: u128) {
        let n = self.n;
        let (x, v) = self.z[..2 * n].split_at(n);
        (self.kernel2)(&self.probe, x, v, &mut self.d0, &mut self.dv0);
        self.accelerations(true);
        self.select_guards(sys, key);
        self.start_valid = true;
    }

    /// The deflections' accelerations at `z` (start) or `z_end` into `da0`
    /// or `da1`: `(P A_v) z`, the constant-force part cached per regime.
    pub(super) fn accelerations(&mut self, start: bool) {
        let (z, out) = if start {
            (&self.z, &mut self.da0)
        } else {
            (&self.z_end, &mut self.da1)
        };
        self.regimes[self.cur]
            .probe_accel
            .apply(self.kernel, self.rows, self.u_gen, z, out);
    }

    pub(super) fn select_guards<S: PiecewiseLinear>(&mut self, sys: &S, key: u128) {
        self.guards.clear();
        sys.guards(key, &self.d0[..self.m], &mut self.guards);
        self.jets0.clear();
        for g in &self.guards {
            self.jets0.push(guard_jet(g, &self.d0, &self.dv0, &self.da0));
        }
    }

    /// The regime at `z_end`, its deflections left in `d1`.
    pub(super) fn regime_at_end<S: PiecewiseLinear>(&mut self, sys: &S) -> Option<u128> {
        (self.kernel)(&self.probe, &self.z_end[..self.n], &mut self.d1);
        sys.regime_from_probe(&self.d1[..self.m])
    }

    /// Deflections, rates and accelerations at `z_end`, and its regime.
    pub(super) fn measure_end<S: PiecewiseLinear>(&mut self, sys: &S) -> Option<u128> {
        let n = self.n;
        let (x, v) = self.z_end[..2 * n].split_at(n);
        (self.kernel2)(&self.probe, x, v, &mut self.d1, &mut self.dv1);
        self.accelerations(false);
        sys.regime_from_probe(&self.d1[..self.m])
    }

    /// Computes the guards' jets at the window's end and returns, in
    /// seconds after its start, the earliest point where a guard positive
    /// at both ends could dip to zero (see [`first_dip`]), and the earliest
    /// root of a guard that is not positive at the end (its quintic
    /// interpolant's first root).
    pub(super) fn scan_guards(&mut self, span: f64) -> (Option<f64>, Option<f64>) {
        let w = DipWindow::new(span, self.omega_bound, self.opts.guard_safety);
        self.jets1.clear();
        self.flagged.clear();
        // The common case first: every guard provably positive throughout.
        // The others are looked at closer below.
        for (i, (g, &a)) in self.guards.iter().zip(&self.jets0).enumerate() {
            let b = guard_jet(g, &self.d1, &self.dv1, &self.da1);
            if !w.clearly_positive(a, b) {
                self.flagged.push(i);
            }
            self.jets1.push(b);
        }
        self.guards_hold = true;
        let (mut dip, mut cross) = (f64::INFINITY, f64::INFINITY);
        for &i in &self.flagged {
            let (a, b) = (self.jets0[i], self.jets1[i]);
            if b[0] > 0.0 {
                if let Some(f) = w.dip_if_not_clear(a, b) {
                    dip = dip.min(f * span);
                }
            } else {
                self.guards_hold = false;
                cross = cross.min(quintic_first_root(a, b, span) * span);
            }
        }
        let some = |v: f64| v.is_finite().then_some(v);
        (some(dip), some(cross))
    }

    /// Bisection on the exact solution for the first regime change in
    /// `(0, span]` after `z`; leaves `z_end` just past it (to
    /// `span / 2^event_bisections`) and returns its offset.
    pub(super) fn bisect_event<S: PiecewiseLinear>(&mut self, sys: &S, key: u128, span: f64) -> f64 {
        self.z_lo.copy_from_slice(&self.z);
        let mut lo = 0.0;
        let mut half = span;
        for _ in 0..self.opts.event_bisections {
            half *= 0.5;
            self.propagate(half, false);
            if self.regime_at_end(sys) == Some(key) {
                lo += half;
                std::mem::swap(&mut self.z_lo, &mut self.z_end);
            }
        }
        self.propagate(half, false);
        lo + half
    }
}

/// `(g, g', g'')` of a guard from the deflections, rates and accelerations.
#[inline(always)]
pub(super) fn guard_jet(g: &Guard, d: &[f64], dv: &[f64], da: &[f64]) -> [f64; 3] {
    match *g {
        Guard::Linear { row, sign, offset_m } => [sign * (d[row] - offset_m), sign * dv[row], sign * da[row]],
        Guard::Radial { p, q, radius_m } => [
            radius_m * radius_m - d[p] * d[p] - d[q] * d[q],
            -2.0 * (d[p] * dv[p] + d[q] * dv[q]),
            -2.0 * (dv[p] * dv[p] + d[p] * da[p] + dv[q] * dv[q] + d[q] * da[q]),
        ],
    }
}

/// Could a function with jets `a = (g, g', g'')` at 0 and `b` at `s`, both
/// values positive, reach zero inside `[0, s]`? Returns the earliest
/// fraction of `s` where that cannot be ruled out.
///
/// The quintic Hermite interpolant `p` of the two jets differs from the
/// function by at most `max|g^(6)| t^3 (s - t)^3 / 720`. Between events the
/// function is a sum of damped modes no faster than `omega`, so
/// `|g^(6)| <= omega^6 A` with `A` the fastest mode's amplitude, taken as
/// `max(|g'| / omega + |g''| / omega^2)` over the ends, times `safety`. The
/// function is then provably positive where `p - err` is: that difference
/// is a degree-6 polynomial whose Bernstein coefficients bound it, and de
/// Casteljau subdivision finds where it may go negative.
pub fn first_dip(a: [f64; 3], b: [f64; 3], s: f64, omega: f64, safety: f64) -> Option<f64> {
    DipWindow::new(s, omega, safety).first_dip(a, b)
}

/// The per-window constants of [`first_dip`].
pub(super) struct DipWindow {
    /// `s / 5` and `s^2 / 20`, the Hermite-to-Bernstein weights.
    pub(super) c1: f64,
    pub(super) c2: f64,
    pub(super) inv_omega: f64,
    pub(super) inv_omega_sq: f64,
    /// `safety omega^6 s^6 / 14400`: the error term's Bernstein coefficient
    /// per unit amplitude.
    pub(super) err_per_amplitude: f64,
}

impl DipWindow {
    pub(super) fn new(s: f64, omega: f64, safety: f64) -> Self {
        DipWindow {
            c1: s / 5.0,
            c2: s * s / 20.0,
            inv_omega: 1.0 / omega,
            inv_omega_sq: 1.0 / (omega * omega),
            err_per_amplitude: safety * (omega * s).powi(6) / 14400.0,
        }
    }

    /// The interpolation-error bound of the window for jets `a` and `b`.
    #[inline(always)]
    pub(super) fn error_bound(&self, a: [f64; 3], b: [f64; 3]) -> f64 {
        let amp = |j: [f64; 3]| j[1].abs() * self.inv_omega + j[2].abs() * self.inv_omega_sq;
        self.err_per_amplitude * amp(a).max(amp(b))
    }

    /// Both values positive and the function provably so throughout: the
    /// common case, decided without branches. Raised to degree 6 each
    /// Bernstein coefficient is a convex mix of two of the quintic's, and
    /// the error bound `t^3 (s-t)^3 s^6 / 720` is `s^6 / 14400` times
    /// `B_3^6`: all positive and the middle one above the error suffices.
    #[inline(always)]
    pub(super) fn clearly_positive(&self, a: [f64; 3], b: [f64; 3]) -> bool {
        let err = self.error_bound(a, b);
        let q = hermite_bernstein_with(a, b, self.c1, self.c2);
        (q[0] >= 0.0)
            & (q[1] >= 0.0)
            & (q[2] >= 0.0)
            & (q[3] >= 0.0)
            & (q[4] >= 0.0)
            & (q[5] > 0.0)
            & (0.5 * (q[2] + q[3]) >= err)
    }

    #[inline]
    pub(super) fn first_dip(&self, a: [f64; 3], b: [f64; 3]) -> Option<f64> {
        if self.clearly_positive(a, b) {
            return None;
        }
        self.dip_if_not_clear(a, b)
    }

    /// `first_dip` for jets that `clearly_positive` did not clear.
    pub(super) fn dip_if_not_clear(&self, a: [f64; 3], b: [f64; 3]) -> Option<f64> {
        let err = self.error_bound(a, b);
        let mut c = elevate(hermite_bernstein_with(a, b, self.c1, self.c2));
        c[3] -= err;
        first_negative(c, 0.0, 1.0, 7)
    }
}

/// The first root in `(0, 1]` (as a fraction of `s`) of the quintic
/// Hermite interpolant of jets `a` (value positive) and `b` (value not).
pub(super) fn quintic_first_root(a: [f64; 3], b: [f64; 3], s: f64) -> f64 {
    let q = hermite_bernstein(a, b, s);
    let eval = |tau: f64| {
        let mut w = q;
        for level in 1..6 {
            for i in 0..6 - level {
                w[i] += tau * (w[i + 1] - w[i]);
            }
        }
        w[0]
    };
    // Raised to degree 6 for the shared subdivision search: no root can lie
    // before the first piece whose hull reaches zero.
    let mut lo = first_negative(elevate(q), 0.0, 1.0, 7).unwrap_or(0.0);
    let mut hi = 1.0;
    if eval(lo) <= 0.0 {
        return lo;
    }
    // Bisection on the polynomial (cheap: no propagation).
    for _ in 0..48 {
        let mid = 0.5 * (lo + hi);
        if eval(mid) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-12 {
            break;
        }
    }
    hi
}

/// The quintic Hermite interpolant of jets `a` at 0 and `b` at `s`, as its
/// degree-5 Bernstein coefficients on `[0, s]`.
#[inline(always)]
pub(super) fn hermite_bernstein(a: [f64; 3], b: [f64; 3], s: f64) -> [f64; 6] {
    hermite_bernstein_with(a, b, s / 5.0, s * s / 20.0)
}

/// As [`hermite_bernstein`], with `c1 = s / 5` and `c2 = s^2 / 20` given.
#[inline(always)]
pub(super) fn hermite_bernstein_with(a: [f64; 3], b: [f64; 3], c1: f64, c2: f64) -> [f64; 6] {
    let (q1, q4) = (a[0] + c1 * a[1], b[0] - c1 * b[1]);
    [
        a[0],
        q1,
        q1 + c1 * a[1] + c2 * a[2],
        q4 - c1 * b[1] + c2 * b[2],
        q4,
        b[0],
    ]
}

/// The same polynomial's degree-6 Bernstein coefficients.
#[inline]
pub(super) fn elevate(q: [f64; 6]) -> [f64; 7] {
    let mut c = [0.0; 7];
    c[0] = q[0];
    c[6] = q[5];
    for k in 1..6 {
        let w = k as f64 / 6.0;
        c[k] = w * q[k - 1] + (1.0 - w) * q[k];
    }
    c
}

/// The earliest point of `[lo, hi]` where the Bernstein polynomial `c` may
/// be negative (to within `(hi - lo) / 2^depth`), or `None`.
pub(super) fn first_negative(c: [f64; 7], lo: f64, hi: f64, depth: u32) -> Option<f64> {
    if c.iter().all(|&v| v >= 0.0) {
        return None;
    }
    if c[0] < 0.0 {
        return Some(lo);
    }
    let mid = 0.5 * (lo + hi);
    if depth == 0 {
        return Some(mid);
    }
    // de Casteljau at 1/2: the left half's coefficients are the first
    // entries of each level, the right half's the last.
    let (mut left, mut right) = ([0.0; 7], [0.0; 7]);
    let mut w = c;
    for level in 0..7 {
        left[level] = w[0];
        right[6 - level] = w[6 - level];
        for i in 0..6 - level {
            w[i] = 0.5 * (w[i] + w[i + 1]);
        }
    }
    first_negative(left, lo, mid, depth - 1).or_else(|| first_negative(right, mid, hi, depth - 1))
}

#[cfg(test)]
mod tests {
    use super::super::testing::Oscillator;
    use super::super::PiecewiseOptions;
    use super::*;

    /// A Bernstein polynomial's value at `tau` (de Casteljau).
    fn bernstein<const N: usize>(c: [f64; N], tau: f64) -> f64 {
        let mut w = c;
        for level in 1..N {
            for i in 0..N - level {
                w[i] += tau * (w[i + 1] - w[i]);
            }
        }
        w[0]
    }

    /// `(p, p', p'')` of the polynomial with coefficients `c` (ascending) at `t`.
    fn jet(c: &[f64], t: f64) -> [f64; 3] {
        let p = |c: &[f64]| c.iter().rev().fold(0.0, |acc, &k| acc * t + k);
        let d: Vec<f64> = c.iter().enumerate().skip(1).map(|(i, &k)| i as f64 * k).collect();
        let dd: Vec<f64> = d.iter().enumerate().skip(1).map(|(i, &k)| i as f64 * k).collect();
        [p(c), p(&d), p(&dd)]
    }

    #[test]
    fn hermite_interpolant_reproduces_a_quintic() {
        // Six conditions fix a quintic: the interpolant is the polynomial.
        let c = [0.3, -1.2, 0.7, 2.0, -1.5, 0.4];
        let s = 0.8;
        let q = hermite_bernstein(jet(&c, 0.0), jet(&c, s), s);
        let r = elevate(q);
        for k in 0..=20 {
            let tau = k as f64 / 20.0;
            let want = jet(&c, tau * s)[0];
            assert!((bernstein(q, tau) - want).abs() < 1e-14, "tau {tau}");
            assert!((bernstein(r, tau) - want).abs() < 1e-14, "elevated, tau {tau}");
        }
    }

    #[test]
    fn quintic_root_is_found_to_the_bisection_tolerance() {
        // g(t) = (0.37 - t)(1 + t^2) (1 + t/2) on [0, 1]: one root, 0.37.
        let c = [0.37, -0.815, -0.13, -0.815, -0.5];
        // Either bisected to 1e-12, or (when the subdivision's point is
        // already past the root) that point, at most 2^-8 of the window
        // late: `bisect_event` then places the event on the exact solution.
        let near = |root: f64| (-1e-11..=1.0 / 256.0).contains(&(root - 0.37));
        let check = |c: &[f64]| {
            let root = quintic_first_root(jet(c, 0.0), jet(c, 1.0), 1.0);
            assert!(near(root), "{root}");
        };
        // Expanded: (0.37 - t + 0.37 t^2 - t^3)(1 + t/2).
        let g = |t: f64| (0.37 - t) * (1.0 + t * t) * (1.0 + 0.5 * t);
        for t in [0.0, 0.2, 0.37, 0.9] {
            assert!((jet(&c, t)[0] - g(t)).abs() < 1e-15, "coefficients at {t}");
        }
        check(&c);
        // Scaled to a window of 3 us: the fraction is the same.
        let s: f64 = 3e-6;
        let sc: Vec<f64> = c.iter().enumerate().map(|(i, &k)| k / s.powi(i as i32)).collect();
        let root = quintic_first_root(jet(&sc, 0.0), jet(&sc, s), s);
        assert!(near(root), "{root}");
    }

    #[test]
    fn first_negative_brackets_the_first_dip() {
        // (t - 0.6)^2 - 0.01 < 0 on (0.5, 0.7): as Bernstein coefficients of
        // degree 6 (from the monomials 0.35 - 1.2 t + t^2).
        let q = hermite_bernstein(jet(&[0.35, -1.2, 1.0], 0.0), jet(&[0.35, -1.2, 1.0], 1.0), 1.0);
        let depth = 12;
        let at = first_negative(elevate(q), 0.0, 1.0, depth).expect("a dip");
        // The hull is conservative: a little early, never past the piece
        // that holds the root.
        let res = 1.0 / f64::from(1u32 << depth);
        assert!(at <= 0.5 + res && at > 0.5 - 4.0 * res, "{at}");
        // Lifted by 0.02: positive throughout.
        let lifted = hermite_bernstein(jet(&[0.37, -1.2, 1.0], 0.0), jet(&[0.37, -1.2, 1.0], 1.0), 1.0);
        assert_eq!(first_negative(elevate(lifted), 0.0, 1.0, depth), None);
    }

    #[test]
    fn dip_check_clears_slow_guards_and_flags_a_fast_mode() {
        let w = 1e4;
        // A guard far from zero moving slowly: clear.
        let (a, b) = ([1e-3, 1e-3, 0.0], [1.0e-3 + 1e-7, 1e-3, 0.0]);
        assert_eq!(first_dip(a, b, 1e-4, w, 4.0), None);
        // Positive at both ends of a period of a mode that dips below zero
        // from a quarter period on (cos(w t) = -0.01): flagged no later.
        let g = |t: f64| 1e-3 * ((w * t).cos() + 0.01);
        let jet_at = |t: f64| [g(t), -1e-3 * w * (w * t).sin(), -1e-3 * w * w * (w * t).cos()];
        let s = 2.0 * std::f64::consts::PI / w;
        let first_zero = (-0.01f64).acos() / (2.0 * std::f64::consts::PI);
        let f = first_dip(jet_at(0.0), jet_at(s), s, w, 4.0).expect("flagged");
        assert!(f <= first_zero, "{f} > {first_zero}");
    }

    #[test]
    fn radial_guard_jet_is_the_derivative_of_the_clearance() {
        // d(t) = (a cos t, b sin t): g = r^2 - a^2 cos^2 t - b^2 sin^2 t.
        let (a, b, r, t) = (0.3, 0.2, 0.5, 0.7f64);
        let guard = Guard::Radial {
            p: 0,
            q: 1,
            radius_m: r,
        };
        let (s, c) = t.sin_cos();
        let d = [a * c, b * s];
        let dv = [-a * s, b * c];
        let da = [-a * c, -b * s];
        let j = guard_jet(&guard, &d, &dv, &da);
        let g = r * r - a * a * c * c - b * b * s * s;
        let g1 = 2.0 * (a * a - b * b) * c * s;
        let g2 = 2.0 * (a * a - b * b) * (c * c - s * s);
        for (got, want) in j.iter().zip([g, g1, g2]) {
            assert!((got - want).abs() < 1e-15, "{got} vs {want}");
        }
        let lin = Guard::Linear {
            row: 1,
            sign: -1.0,
            offset_m: 0.25,
        };
        assert_eq!(guard_jet(&lin, &d, &dv, &da), [-(b * s - 0.25), -(b * c), b * s]);
    }

    #[test]
    fn bisection_places_a_contact_within_its_resolution() {
        // From x = 0 moving up at v0 towards a stop at the gap: the crossing
        // is at asin(gap w / v0) / w.
        let mut sys = Oscillator::free(500.0, 0.0);
        sys.k_c = 625.0 * sys.w_sq;
        sys.gap_m = 1e-3;
        let w = sys.w_sq.sqrt();
        let v0 = 8e-3 * w;
        let mut st = sys.stepper(PiecewiseOptions::default(), &[0.0, v0]);
        st.ensure_regime(&sys, 0);
        st.load_z(0.0);
        let span = 1e-4;
        let at = st.bisect_event(&sys, 0, span);
        let want = (sys.gap_m * w / v0).asin() / w;
        let res = span / f64::from(1u32 << st.opts.event_bisections);
        assert!(at >= want && at - want <= res, "{at} vs {want} (resolution {res})");
        // `z_end` is just past it, in contact.
        assert_eq!(sys.regime_from_probe(&st.z_end[..1]), Some(1));
    }
}
