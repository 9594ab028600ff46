//! Exact integration of a piecewise-linear mechanical system.
//!
//! With the exact contact law, frozen mesh stiffness and every clearance
//! bearing either open or clearance-free, the gearbox is linear between
//! events: `M x'' + C x' + K_r x = c_r + F(t)`, where the regime `r` (which
//! flanks touch, which stiffness level each mesh has) fixes `K_r` and `c_r`,
//! and `F(t)` is a constant plus sinusoids of the carrier angle (gravity,
//! aerodynamic harmonics). Appending the forcing as states,
//! `z = [x, v, sin(m phi), cos(m phi)..., u]` with `u` the constant force,
//! makes the system autonomous, `z' = A_r z`, solved exactly by
//! `z(t + s) = exp(A_r s) z(t)`. Per regime the stepper precomputes
//! `exp(A_r h / 2^k)`, `k = 0..L`, by squaring from a tiny Taylor step; a
//! step of any length is then a few matrix-vector products, with no
//! truncation error and no stability limit, so the 2.8 kHz mesh modes cost
//! nothing to resolve. Regime changes (state events) are detected at the
//! end of every substep and located by bisection on the exact solution.
//! Where the system is not piecewise linear (smoothed contact, a clearance
//! bearing in contact), the stepper hands over to an embedded DOPRI5.

use super::{clip_step, Dopri5, IntegrateError, OdeSystem, Statistics, Stepper, StopReason};
use nalgebra::DMatrix;
use std::collections::HashMap;

/// External force as a constant plus sinusoids of `phi = rate t + phase`:
/// `F(t) = constant + sum_h (sin(m_h phi) S_h + cos(m_h phi) C_h)`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct HarmonicForcing {
    pub phase_rate_rad_per_s: f64,
    pub phase0_rad: f64,
    pub constant: Vec<f64>,
    pub harmonics: Vec<Harmonic>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Harmonic {
    /// Multiple `m` of the base angle.
    pub multiple: f64,
    pub sin: Vec<f64>,
    pub cos: Vec<f64>,
}

impl HarmonicForcing {
    /// Writes `F(t)` into `out`.
    #[inline]
    pub fn evaluate(&self, t: f64, out: &mut [f64]) {
        out.copy_from_slice(&self.constant);
        let phi = self.phase_rate_rad_per_s * t + self.phase0_rad;
        for h in &self.harmonics {
            let (s, c) = (h.multiple * phi).sin_cos();
            for ((o, a), b) in out.iter_mut().zip(&h.sin).zip(&h.cos) {
                *o += s * a + c * b;
            }
        }
    }

    /// Same harmonic content (the part baked into the regime matrices)?
    fn same_harmonics(&self, other: &HarmonicForcing) -> bool {
        self.phase_rate_rad_per_s == other.phase_rate_rad_per_s
            && self.phase0_rad == other.phase0_rad
            && self.harmonics == other.harmonics
    }
}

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

/// A second-order system that is linear within regimes.
pub trait PiecewiseLinear: OdeSystem {
    /// Degrees of freedom `n`; the ODE state is `[x; v]`.
    fn dofs(&self) -> usize;
    /// Regime at displacement `x` under the current interval's frozen
    /// parts; `None` where the system is not linear (fallback to DOPRI5).
    fn regime(&self, x: &[f64]) -> Option<u128>;
    /// Internal force `K x - c` of a regime: writes `K` (row-major) and `c`.
    fn regime_system(&self, key: u128, k: &mut [f64], c: &mut [f64]);
    fn inv_mass(&self) -> &[f64];
    /// `M^-1 C`, row-major, or empty when undamped.
    fn damping_over_mass(&self) -> &[f64];
    fn forcing(&self) -> &HarmonicForcing;
    /// The probe `P`: the regime-deciding deflections are `d = P x`.
    /// Column-major, `probe_rows()` rows, `dofs()` columns.
    fn probe(&self) -> &[f64];
    fn probe_rows(&self) -> usize;
    /// The regime at deflections `d = P x` (as `regime(x)`).
    fn regime_from_probe(&self, d: &[f64]) -> Option<u128>;
    /// Appends to `out` the guards of regime `key` at deflections `d`:
    /// functions of `d` that are positive at `d` and stay positive for as
    /// long as the regime holds (at most `probe_rows()` of them).
    fn guards(&self, key: u128, d: &[f64], out: &mut Vec<Guard>);
    /// An upper bound on the natural frequency of every regime (rad/s): the
    /// fastest content a guard can have between events.
    fn frequency_bound_rad_per_s(&self) -> f64;
    /// How many outputs a sampler reads instead of the state (see
    /// [`SampleKind::Outputs`]); 0: none.
    fn output_count(&self) -> usize {
        0
    }
    /// The outputs in regime `key` as linear functions of the state:
    /// `o = Cs y + Ca a + d`, `y = [x; v]`, `a` the accelerations; `cs`
    /// row-major `output_count() x 2n`, `ca` row-major `output_count() x n`
    /// (both zeroed on entry), `d` the constants.
    fn regime_outputs(&self, _key: u128, _cs: &mut [f64], _ca: &mut [f64], _d: &mut [f64]) {}
    /// The outputs at state `y` with accelerations `a`, as
    /// [`regime_outputs`](Self::regime_outputs) defines them (used where no
    /// regime holds).
    fn outputs(&self, _y: &[f64], _a: &[f64], _out: &mut [f64]) {}
}

/// What the exact stepper produces at each sample time inside its steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SampleKind {
    /// The state and the accelerations (`2n + n` values).
    States,
    /// Only the system's outputs ([`PiecewiseLinear::output_count`] values),
    /// from per-regime output propagators `C exp(A j p)`: a product with a
    /// few rows per sample instead of the whole state's.
    Outputs,
}

/// Settings of the exact stepper.
#[derive(Debug, Clone)]
pub struct PiecewiseOptions {
    /// Longest step; regime changes are looked for at the end of each (s).
    pub substep_secs: f64,
    /// Precomputed powers `exp(A substep / 2^k)`, `k = 0..=levels`; shorter
    /// remainders take a 4th-order Taylor step of the exact ODE.
    pub levels: usize,
    /// Bisection depth of event location: events are placed to
    /// `substep / 2^event_bisections`.
    pub event_bisections: usize,
    /// At most this many events located per step; past it (chatter) the
    /// rest of the step goes to the DOPRI5 fallback.
    pub max_events_per_step: usize,
    /// Events are placed to within this much after the crossing (s).
    pub event_tolerance_secs: f64,
    /// Watch the guards between the ends of every substep (see
    /// [`first_dip`]). Off, a contact that opens and closes within one
    /// substep goes unseen; kept as a switch for tests and benchmarks.
    pub watch_guards: bool,
    /// Safety factor on the estimated interpolation error of the guard
    /// check (see [`first_dip`]).
    pub guard_safety: f64,
    /// Most regimes kept; the cache is cleared when full.
    pub max_cached_regimes: usize,
}

impl Default for PiecewiseOptions {
    fn default() -> Self {
        PiecewiseOptions {
            substep_secs: 1e-4,
            levels: 4,
            event_bisections: 8,
            max_events_per_step: 256,
            event_tolerance_secs: 1e-10,
            watch_guards: true,
            guard_safety: 4.0,
            max_cached_regimes: 4096,
        }
    }
}

/// Counters specific to the exact stepper (the common ones are in `Statistics`).
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct PiecewiseStatistics {
    pub regimes_built: u64,
    /// Regimes kept through a rebuild or adopted from another stepper and
    /// found, when first used, to be this system's (their systems
    /// unchanged by the change, e.g. the regimes without the cracked tooth
    /// when a crack grows).
    pub regimes_kept: u64,
    pub events_located: u64,
    pub fallback_steps: u64,
    pub matvecs: u64,
    /// Calls of the propagator (full substeps, shorter windows, aiming).
    pub propagations: u64,
    /// Windows re-propagated to aim at a guard's crossing.
    pub aims: u64,
    /// Windows shortened because a guard could dip to zero inside.
    pub window_splits: u64,
    /// Events found inside a substep whose ends share the regime (a contact
    /// that opens and closes within it): each one a miss before the guards.
    pub hidden_events: u64,
    /// Windows accepted at the finest length with a guard still flagged.
    pub unresolved_dips: u64,
    /// Steps handed to DOPRI5 after `max_events_per_step` events.
    pub event_cap_fallbacks: u64,
    /// States produced at sample times inside steps (see
    /// [`PiecewiseExact::set_sampling`]).
    pub samples: u64,
    /// Sample times whose window started off the sample grid (one extra
    /// propagation to the first sample).
    pub off_grid_samples: u64,
}

/// Propagators of one regime: `exp(A h / 2^k)` for `k = 0..=L`, the rows
/// of `[x, v, harmonics]` only (the `u` rows are the identity), stored
/// column-major so the product vectorises; and `A` itself for remainders.
struct Regime {
    /// `levels[k]`, `k = 0..=L`; with sampling on, `levels[L + 1]` is
    /// `exp(A p)` for the sample period `p`.
    levels: Vec<Vec<f64>>,
    /// The rows of `A` below the positions' (`x' = v` needs no product),
    /// column-major with stride `lower_stride`, over the augmented state:
    /// `A z = [z_v, A_lower z]`, for remainders.
    a_lower: Vec<f64>,
    c: Vec<f64>,
    /// What the system gave for this key when it was built (`K`, `c`, and
    /// with output sampling `Cs`, `Ca`, `d`): a regime kept through a
    /// rebuild, or adopted, stands while the system still gives exactly these.
    inputs: Vec<f64>,
    /// `inputs` are known to be the system's (false for a regime kept
    /// through a rebuild or adopted, until it is checked).
    verified: bool,
    /// Per level, the response to the constant force `u` (the `u` columns
    /// times `u`), valid while `forced_gen[k]` equals the stepper's `u_gen`.
    forced: Vec<Vec<f64>>,
    forced_gen: Vec<u64>,
    /// `P A_v`: the guards' second derivatives are `(P A_v) z`, with the
    /// probe's padded stride.
    probe_accel: Affine,
    /// With state sampling on: `A_v`, the acceleration rows of `A` (stride
    /// `n` rounded up to 8); empty otherwise.
    accel: Affine,
    /// With output sampling on: the output propagators (empty otherwise).
    outputs: OutputStack,
}

impl Regime {
    /// The cached forced responses (for a `u` of another stepper or
    /// system) are recomputed at their next use.
    fn mark_stale(&mut self) {
        self.forced_gen.fill(u64::MAX);
        self.outputs.gen = u64::MAX;
        self.probe_accel.gen = u64::MAX;
        self.accel.gen = u64::MAX;
    }
}

/// `C exp(A j p)` for `j = 0..=J` (`J` sample periods per substep) stacked
/// by `j` (block `j` is rows `j no .. (j + 1) no`), column-major over the
/// augmented state: the outputs at every sample time of a window are one
/// product with the window's base state, not one call per sample.
struct OutputStack {
    m: Vec<f64>,
    /// Column stride: `(J + 1) no` rounded up to 8.
    stride: usize,
    /// `J + 1`.
    blocks: usize,
    /// The `u` columns times `u`, valid while `gen` is the stepper's `u_gen`.
    forced: Vec<f64>,
    gen: u64,
    /// The outputs' constants `d`.
    offset: Vec<f64>,
}

impl OutputStack {
    fn empty() -> Self {
        OutputStack {
            m: Vec::new(),
            stride: 0,
            blocks: 0,
            forced: Vec::new(),
            gen: 0,
            offset: Vec::new(),
        }
    }

    /// Appends the outputs of blocks `from..to` (`no` each) from base `z`
    /// to `dst`: `M z + forced` over the rows up to block `to` only, in
    /// `scratch` (the stack's stride long), plus `d`.
    #[allow(clippy::too_many_arguments, reason = "disjoint buffers of the stepper")]
    fn push(
        &mut self,
        prop: &Propagator,
        z: &[f64],
        (from, to): (usize, usize),
        no: usize,
        scratch: &mut [f64],
        dst: &mut Vec<f64>,
    ) {
        let (stride, rows) = (self.stride, prop.rows);
        if self.gen != prop.u_gen {
            (prop.kernel)(&self.m[stride * rows..], &z[rows..], &mut self.forced);
            self.gen = prop.u_gen;
        }
        let out = &mut scratch[..(to * no).next_multiple_of(8)];
        (prop.kernel_prefix)(&self.m[..stride * rows], stride, &z[..rows], out);
        for (o, f) in out[from * no..to * no]
            .chunks_exact(no)
            .zip(self.forced[from * no..].chunks_exact(no))
        {
            dst.extend(o.iter().zip(f).zip(&self.offset).map(|((o, f), d)| o + f + d));
        }
    }
}

/// `M z` for a column-major `M` over the augmented state, whose `u`
/// columns times `u` are cached while the stepper's `u_gen` is unchanged.
struct Affine {
    m: Vec<f64>,
    forced: Vec<f64>,
    gen: u64,
}

impl Affine {
    fn new(m: Vec<f64>, stride: usize) -> Self {
        Affine {
            m,
            forced: vec![0.0; stride],
            gen: 0,
        }
    }

    /// `out = M z`; `rows` is where the `u` part of `z` starts.
    fn apply(&mut self, kernel: MatVec, rows: usize, u_gen: u64, z: &[f64], out: &mut [f64]) {
        let stride = self.forced.len();
        if self.gen != u_gen {
            kernel(&self.m[stride * rows..], &z[rows..], &mut self.forced);
            self.gen = u_gen;
        }
        kernel(&self.m[..stride * rows], &z[..rows], out);
        for (o, f) in out.iter_mut().zip(&self.forced) {
            *o += f;
        }
    }
}

/// Multiplicative hash for the `u128` regime keys (SipHash is needlessly
/// slow for a private cache).
#[derive(Default, Clone, Copy)]
struct KeyHasher(u64);

impl std::hash::Hasher for KeyHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 = (self.0.rotate_left(5) ^ *b as u64).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
        }
    }
    fn write_u128(&mut self, v: u128) {
        let x = (v as u64) ^ ((v >> 64) as u64).rotate_left(32);
        self.0 = (x ^ (x >> 29)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        self.0 ^= self.0 >> 32;
    }
}

type KeyMap = HashMap<u128, usize, std::hash::BuildHasherDefault<KeyHasher>>;

pub struct PiecewiseExact {
    opts: PiecewiseOptions,
    n: usize,
    /// Rows propagated: `2n + 2H`.
    rows: usize,
    /// Column stride of the stored matrices: `rows` rounded up to 8.
    stride: usize,
    /// Augmented size `2n + 2H + n`.
    na: usize,
    t: f64,
    y: Vec<f64>,
    z: Vec<f64>,
    z_tmp: Vec<f64>,
    z_lo: Vec<f64>,
    z_end: Vec<f64>,
    z_tay: Vec<f64>,
    /// Regimes built so far, found by key through `cache`; `cur` is the
    /// one of `key` (looked up once per regime change, not per window).
    regimes: Vec<Regime>,
    cache: KeyMap,
    cur: usize,
    /// Bumped whenever the constant force `u` changes.
    u_gen: u64,
    forcing: HarmonicForcing,
    fallback: Dopri5,
    stats: Statistics,
    pstats: PiecewiseStatistics,
    k_scratch: Vec<f64>,
    c_scratch: Vec<f64>,
    /// A regime's inputs, to check a kept one (grown once).
    inputs_scratch: Vec<f64>,
    /// Column-major matrix-vector products (one and two vectors), chosen
    /// once for this CPU.
    kernel: MatVec,
    kernel2: MatVec2,
    kernel_prefix: MatVecPrefix,
    /// `z` holds the state (and `key` its regime) between steps.
    z_valid: bool,
    key: Option<u128>,
    /// The system's parts are frozen for the current stretch between breakpoints.
    segment_ready: bool,
    /// Next breakpoint after `t`, cached (NaN: unknown).
    next_bp: f64,
    /// Probe rows `m` and their padded stride.
    m: usize,
    m_stride: usize,
    /// The probe `P`, column-major with stride `m_stride`.
    probe: Vec<f64>,
    /// `M^-1` and `M^-1 C` as the system gave them: shared by every regime.
    mass_inputs: Vec<f64>,
    /// Deflections, their rates and accelerations at a window's start (0)
    /// and end (1); `start_valid` says the start is current.
    d0: Vec<f64>,
    dv0: Vec<f64>,
    da0: Vec<f64>,
    d1: Vec<f64>,
    dv1: Vec<f64>,
    da1: Vec<f64>,
    start_valid: bool,
    guards: Vec<Guard>,
    /// `(g, g', g'')` of every guard at the window's start and end.
    jets0: Vec<[f64; 3]>,
    jets1: Vec<[f64; 3]>,
    /// Guards the quick test of a window could not clear.
    flagged: Vec<usize>,
    /// Every guard was still positive at the end of the last window (so
    /// the selection holds for the next one).
    guards_hold: bool,
    omega_bound: f64,
    /// The substep asked for; `opts.substep_secs` is it rounded down to a
    /// multiple of the sample period while sampling.
    base_substep: f64,
    sampling: Option<Sampling>,
    exp_work: ExpWork,
}

/// States at the multiples of a sample period inside steps, collected
/// into preallocated buffers during a step (taken with
/// [`PiecewiseExact::samples`]).
struct Sampling {
    period_secs: f64,
    kind: SampleKind,
    /// Outputs per sample time (output sampling).
    n_out: usize,
    /// Blocks of the regimes' output stacks: `J + 1`.
    blocks: usize,
    /// `n_out` values per sample time (output sampling).
    outputs: Vec<f64>,
    /// The outputs of one window's stack, padded to its stride.
    o_stack: Vec<f64>,
    /// Index `k` of the next sample time `k p` to produce.
    next: u64,
    times: Vec<f64>,
    /// `2n` values per sample time.
    states: Vec<f64>,
    /// `n` accelerations per sample time.
    accels: Vec<f64>,
    /// One acceleration vector, padded.
    a_tmp: Vec<f64>,
    /// The fallback's right-hand side.
    dy: Vec<f64>,
    /// The chain's state (augmented).
    z: Vec<f64>,
}

impl Sampling {
    /// The next sample time in the window `(t0, t1]`, moving past it;
    /// `None` past `t1`. Times before the window, or with no room left (which
    /// the capacity set for the substep rules out; the buffers never grow),
    /// are passed over.
    fn next_in(&mut self, t0: f64, t1: f64) -> Option<f64> {
        let eps = 1e-9 * self.period_secs;
        loop {
            let tk = self.next as f64 * self.period_secs;
            if tk > t1 + eps {
                return None;
            }
            self.next += 1;
            if tk > t0 + eps && self.times.len() < self.times.capacity() {
                return Some(tk);
            }
        }
    }
}

/// What a propagation needs besides the regime and the buffers.
struct Propagator {
    kernel: MatVec,
    kernel_prefix: MatVecPrefix,
    u_gen: u64,
    /// Degrees of freedom (the position rows, whose rates are the velocities).
    n: usize,
    rows: usize,
    stride: usize,
    lower_stride: usize,
    substep_secs: f64,
    levels: usize,
}

impl Propagator {
    /// The constant-force response of level `k`, for the `u` of `z`.
    fn forced<'r>(&self, regime: &'r mut Regime, k: usize, z: &[f64]) -> &'r [f64] {
        let (rows, stride) = (self.rows, self.stride);
        if regime.forced_gen[k] != self.u_gen {
            (self.kernel)(&regime.levels[k][stride * rows..], &z[rows..], &mut regime.forced[k]);
            regime.forced_gen[k] = self.u_gen;
        }
        &regime.forced[k]
    }

    /// `z = exp(A h_k) z` with the stored power `k`.
    fn apply_level_in_place(&self, regime: &mut Regime, k: usize, z: &mut [f64], tmp: &mut [f64]) {
        let (rows, stride) = (self.rows, self.stride);
        (self.kernel)(&regime.levels[k][..stride * rows], &z[..rows], &mut tmp[..stride]);
        let g = self.forced(regime, k, z);
        for ((o, t), g) in z[..rows].iter_mut().zip(&tmp[..rows]).zip(g) {
            *o = t + g;
        }
    }

    /// `dst = exp(A h_k) src`.
    fn apply_level(&self, regime: &mut Regime, k: usize, src: &[f64], dst: &mut [f64], tmp: &mut [f64]) {
        dst.copy_from_slice(src);
        self.apply_level_in_place(regime, k, dst, tmp);
    }

    /// `out = A z` over the first `z.len()` columns (all of them, or the
    /// `rows` before `u`): the velocities, then one product for the rest.
    /// Row for row the same sums as the product with all of `A`.
    fn a_times(&self, regime: &Regime, z: &[f64], out: &mut [f64]) {
        let (n, ls) = (self.n, self.lower_stride);
        (self.kernel)(&regime.a_lower[..ls * z.len()], z, &mut out[n..n + ls]);
        out[..n].copy_from_slice(&z[n..2 * n]);
    }

    /// `dst = exp(A s) src` for `0 < s <= substep`: the binary digits of
    /// `s / substep` pick the stored powers; what is left below the finest
    /// one is a Taylor step.
    #[allow(clippy::too_many_arguments, reason = "disjoint buffers of the stepper")]
    fn run(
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
struct ExpWork {
    rows: usize,
    stride: usize,
    e: Vec<f64>,
    e2: Vec<f64>,
    x: Vec<f64>,
    p: Vec<f64>,
    q: Vec<f64>,
    r: Vec<f64>,
}

impl ExpWork {
    fn new(rows: usize, stride: usize, na: usize) -> Self {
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
    fn top_mul(kernel: MatVec, rows: usize, stride: usize, u: &[f64], v: &[f64], out: &mut [f64]) {
        let u1 = &u[..stride * rows];
        for (vc, oc) in v.chunks_exact(stride).zip(out.chunks_exact_mut(stride)) {
            kernel(u1, &vc[..rows], oc);
        }
    }

    /// `[E, F]` of `exp(A h)` into `e` by a degree-6 Taylor series, from
    /// `A`'s top rows `a` (the `u` rows of `A` are zero, so
    /// `A = [[A11, B], [0, 0]]` and `exp(A h) = [[E, F], [0, I]]`).
    fn taylor_top(&mut self, kernel: MatVec, a: &[f64], h: f64) {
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
    fn square_top(&mut self, kernel: MatVec) {
        let (rows, stride) = (self.rows, self.stride);
        Self::top_mul(kernel, rows, stride, &self.e, &self.e, &mut self.e2);
        for (o, f) in self.e2[stride * rows..].iter_mut().zip(&self.e[stride * rows..]) {
            *o += f;
        }
        std::mem::swap(&mut self.e, &mut self.e2);
    }
}

/// The probe `P` column-major with stride `m_stride`.
fn padded_probe<S: PiecewiseLinear>(sys: &S, m_stride: usize) -> Vec<f64> {
    let (n, m) = (sys.dofs(), sys.probe_rows());
    let mut probe = vec![0.0; m_stride * n];
    for (j, col) in sys.probe().chunks_exact(m.max(1)).enumerate().take(n) {
        probe[j * m_stride..j * m_stride + m].copy_from_slice(&col[..m]);
    }
    probe
}

/// `M^-1` and `M^-1 C`, which every regime's matrices are built from.
fn mass_inputs<S: PiecewiseLinear>(sys: &S) -> Vec<f64> {
    sys.inv_mass().iter().chain(sys.damping_over_mass()).copied().collect()
}

/// Bit for bit equal (no tolerance: a kept regime must be the one a build
/// would give).
fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// The first `rows` rows of `m`, column-major with column stride `stride`
/// (the padding rows stay zero).
fn column_major_padded(m: &DMatrix<f64>, rows: usize, stride: usize) -> Vec<f64> {
    let mut cm = Vec::with_capacity(stride * m.ncols());
    // DMatrix is column-major too: whole column prefixes at a time.
    for src in m.as_slice().chunks_exact(m.nrows()) {
        cm.extend_from_slice(&src[..rows]);
        cm.resize(cm.len() + stride - rows, 0.0);
    }
    cm
}

/// `out = M v`, `M` column-major with column stride `out.len()`.
type MatVec = fn(&[f64], &[f64], &mut [f64]);

fn matvec_generic(m: &[f64], v: &[f64], out: &mut [f64]) {
    matvec_prefix_generic(m, out.len(), v, out)
}

/// `out = M v` with `M` column-major, column stride `out.len()` (a
/// multiple of 8, or 4, 12 or 20 for the few rows of the output
/// propagators; rows zero-padded). Rows go in blocks whose sums stay in
/// registers across all columns; blocks of 32 to 48 rows keep enough
/// independent FMA chains in flight to hide the FMA latency.
#[inline(always)]
fn matvec_blocks(m: &[f64], v: &[f64], out: &mut [f64]) {
    let stride = out.len();
    // Whole columns at once where they fit in registers: fixed-size
    // chunks, so the loop has no bounds checks.
    match stride {
        4 => return whole::<4>(m, v, out),
        8 => return whole::<8>(m, v, out),
        12 => return whole::<12>(m, v, out),
        20 => return whole::<20>(m, v, out),
        16 => return whole::<16>(m, v, out),
        24 => return whole::<24>(m, v, out),
        32 => return whole::<32>(m, v, out),
        40 => return whole::<40>(m, v, out),
        48 => return whole::<48>(m, v, out),
        _ => {}
    }
    // Larger: blocks of rows (every row of each column).
    matvec_prefix_blocks(m, stride, v, out)
}

#[inline(always)]
fn whole<const B: usize>(m: &[f64], v: &[f64], out: &mut [f64]) {
    let (cols, _) = m.as_chunks::<B>();
    let mut acc = [0.0f64; B];
    for (col, &vj) in cols.iter().zip(v) {
        for i in 0..B {
            acc[i] = col[i].mul_add(vj, acc[i]);
        }
    }
    out[..B].copy_from_slice(&acc);
}

/// `(o1, o2) = (M v1, M v2)`: one pass over `M` for two vectors (the
/// probe on positions and velocities).
#[inline(always)]
fn matvec2_whole<const B: usize>(m: &[f64], v1: &[f64], v2: &[f64], o1: &mut [f64], o2: &mut [f64]) {
    let (cols, _) = m.as_chunks::<B>();
    let (mut a1, mut a2) = ([0.0f64; B], [0.0f64; B]);
    for ((col, &x), &y) in cols.iter().zip(v1).zip(v2) {
        for i in 0..B {
            a1[i] = col[i].mul_add(x, a1[i]);
            a2[i] = col[i].mul_add(y, a2[i]);
        }
    }
    o1[..B].copy_from_slice(&a1);
    o2[..B].copy_from_slice(&a2);
}

#[inline(always)]
fn matvec2_blocks(m: &[f64], v1: &[f64], v2: &[f64], o1: &mut [f64], o2: &mut [f64]) {
    match o1.len() {
        8 => matvec2_whole::<8>(m, v1, v2, o1, o2),
        16 => matvec2_whole::<16>(m, v1, v2, o1, o2),
        24 => matvec2_whole::<24>(m, v1, v2, o1, o2),
        32 => matvec2_whole::<32>(m, v1, v2, o1, o2),
        _ => {
            matvec_blocks(m, v1, o1);
            matvec_blocks(m, v2, o2);
        }
    }
}

#[inline(always)]
fn block<const B: usize>(m: &[f64], v: &[f64], out: &mut [f64], r: usize, stride: usize, cols: usize) -> usize {
    let mut acc = [0.0f64; B];
    for (j, &vj) in v.iter().enumerate().take(cols) {
        let col = &m[j * stride + r..j * stride + r + B];
        for i in 0..B {
            acc[i] = col[i].mul_add(vj, acc[i]);
        }
    }
    out[r..r + B].copy_from_slice(&acc);
    B
}

/// `out = M v` over the first `out.len()` rows (a multiple of 8) of `M`,
/// column-major with column stride `stride`.
type MatVecPrefix = fn(&[f64], usize, &[f64], &mut [f64]);

#[inline(always)]
fn matvec_prefix_blocks(m: &[f64], stride: usize, v: &[f64], out: &mut [f64]) {
    let cols = m.len() / stride;
    let rows = out.len();
    // Few rows (a short window's samples, a window end): fixed-size column
    // prefixes, no bounds checks, the sums in registers.
    match rows {
        8 => return prefix_whole::<8>(m, stride, v, out),
        16 => return prefix_whole::<16>(m, stride, v, out),
        24 => return prefix_whole::<24>(m, stride, v, out),
        32 => return prefix_whole::<32>(m, stride, v, out),
        40 => return prefix_whole::<40>(m, stride, v, out),
        48 => return prefix_whole::<48>(m, stride, v, out),
        _ => {}
    }
    let mut r = 0;
    while r < rows {
        match rows - r {
            48.. => r += block::<48>(m, v, out, r, stride, cols),
            40 => r += block::<40>(m, v, out, r, stride, cols),
            32 => r += block::<32>(m, v, out, r, stride, cols),
            24 => r += block::<24>(m, v, out, r, stride, cols),
            16 => r += block::<16>(m, v, out, r, stride, cols),
            _ => r += block::<8>(m, v, out, r, stride, cols),
        }
    }
}

#[inline(always)]
fn prefix_whole<const B: usize>(m: &[f64], stride: usize, v: &[f64], out: &mut [f64]) {
    let mut acc = [0.0f64; B];
    for (col, &vj) in m.chunks_exact(stride).zip(v) {
        let col: &[f64; B] = col[..B].try_into().expect("B <= stride");
        for i in 0..B {
            acc[i] = col[i].mul_add(vj, acc[i]);
        }
    }
    out[..B].copy_from_slice(&acc);
}

fn matvec_prefix_generic(m: &[f64], stride: usize, v: &[f64], out: &mut [f64]) {
    // Without a hardware FMA, `mul_add` would be a slow libm call.
    out.fill(0.0);
    for (col, &vj) in m.chunks_exact(stride).zip(v) {
        for (o, &e) in out.iter_mut().zip(col) {
            *o += e * vj;
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn matvec_prefix_avx2_fma_inner(m: &[f64], stride: usize, v: &[f64], out: &mut [f64]) {
    matvec_prefix_blocks(m, stride, v, out)
}

#[cfg(target_arch = "x86_64")]
fn matvec_prefix_avx2_fma(m: &[f64], stride: usize, v: &[f64], out: &mut [f64]) {
    // SAFETY: only selected after `is_x86_feature_detected!` said yes.
    unsafe { matvec_prefix_avx2_fma_inner(m, stride, v, out) }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn matvec_avx2_fma_inner(m: &[f64], v: &[f64], out: &mut [f64]) {
    matvec_blocks(m, v, out)
}

#[cfg(target_arch = "x86_64")]
fn matvec_avx2_fma(m: &[f64], v: &[f64], out: &mut [f64]) {
    // SAFETY: only selected after `is_x86_feature_detected!` said yes.
    unsafe { matvec_avx2_fma_inner(m, v, out) }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn matvec2_avx2_fma_inner(m: &[f64], v1: &[f64], v2: &[f64], o1: &mut [f64], o2: &mut [f64]) {
    matvec2_blocks(m, v1, v2, o1, o2)
}

#[cfg(target_arch = "x86_64")]
fn matvec2_avx2_fma(m: &[f64], v1: &[f64], v2: &[f64], o1: &mut [f64], o2: &mut [f64]) {
    // SAFETY: only selected after `is_x86_feature_detected!` said yes.
    unsafe { matvec2_avx2_fma_inner(m, v1, v2, o1, o2) }
}

fn matvec2_generic(m: &[f64], v1: &[f64], v2: &[f64], o1: &mut [f64], o2: &mut [f64]) {
    matvec_generic(m, v1, o1);
    matvec_generic(m, v2, o2);
}

/// `(o1, o2) = (M v1, M v2)`, `M` column-major with column stride `o1.len()`.
type MatVec2 = fn(&[f64], &[f64], &[f64], &mut [f64], &mut [f64]);

/// Column stride of `Regime::a_lower`: the `rows - n` rows below the positions, rounded up to 8.
fn lower_stride(n: usize, rows: usize) -> usize {
    (rows - n).next_multiple_of(8)
}

fn select_kernel() -> (MatVec, MatVec2, MatVecPrefix) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
        return (matvec_avx2_fma, matvec2_avx2_fma, matvec_prefix_avx2_fma);
    }
    (matvec_generic, matvec2_generic, matvec_prefix_generic)
}

impl PiecewiseExact {
    pub fn new<S: PiecewiseLinear>(sys: &S, opts: PiecewiseOptions, fallback: Dopri5, t0: f64, y0: &[f64]) -> Self {
        let opts_substep = opts.substep_secs;
        let n = sys.dofs();
        let h = sys.forcing().harmonics.len();
        let rows = 2 * n + 2 * h;
        let na = rows + n;
        let stride = rows.next_multiple_of(8);
        let m = sys.probe_rows();
        let m_stride = m.next_multiple_of(8).max(8);
        let probe = padded_probe(sys, m_stride);
        PiecewiseExact {
            opts,
            n,
            rows,
            stride,
            na,
            t: t0,
            y: y0.to_vec(),
            z: vec![0.0; na],
            // Room for `Propagator::a_times`' padded product too.
            z_tmp: vec![0.0; na.max(stride).max(n + lower_stride(n, rows))],
            z_tay: vec![0.0; stride.max(n + lower_stride(n, rows))],
            z_lo: vec![0.0; na],
            z_end: vec![0.0; na],
            regimes: Vec::new(),
            cache: KeyMap::default(),
            cur: 0,
            u_gen: 1,
            forcing: sys.forcing().clone(),
            fallback,
            stats: Statistics::default(),
            pstats: PiecewiseStatistics::default(),
            k_scratch: vec![0.0; n * n],
            c_scratch: vec![0.0; n],
            inputs_scratch: Vec::new(),
            kernel: select_kernel().0,
            kernel2: select_kernel().1,
            kernel_prefix: select_kernel().2,
            z_valid: false,
            key: None,
            segment_ready: false,
            next_bp: f64::NAN,
            m,
            m_stride,
            probe,
            mass_inputs: mass_inputs(sys),
            d0: vec![0.0; m_stride],
            dv0: vec![0.0; m_stride],
            da0: vec![0.0; m_stride],
            d1: vec![0.0; m_stride],
            dv1: vec![0.0; m_stride],
            da1: vec![0.0; m_stride],
            start_valid: false,
            guards: Vec::with_capacity(m),
            jets0: Vec::with_capacity(m),
            jets1: Vec::with_capacity(m),
            flagged: Vec::with_capacity(m),
            guards_hold: false,
            omega_bound: sys.frequency_bound_rad_per_s().max(1.0),
            base_substep: opts_substep,
            sampling: None,
            exp_work: ExpWork::new(rows, stride, na),
        }
    }

    /// `kind` (states or the system's outputs, `outputs` of them: its
    /// [`output_count`](PiecewiseLinear::output_count)) at every multiple of
    /// `period_secs` inside later steps (`None`: off). Steps still end where
    /// they did; what lies inside comes from the exact solution of each
    /// window (the sample-period propagator `exp(A p)`, or the output
    /// propagators `C exp(A j p)`, from the window start), so a fast
    /// sampler costs a product per sample, not a step. While on, the
    /// substep is rounded down to a multiple of the period, so full
    /// windows start on sample times. Regimes are rebuilt on a change.
    pub fn set_sampling(&mut self, period_secs: Option<f64>, kind: SampleKind, outputs: usize) {
        let p = period_secs.filter(|p| p.is_finite() && *p > 0.0);
        if p == self.sampling.as_ref().map(|s| s.period_secs)
            && self
                .sampling
                .as_ref()
                .is_none_or(|s| s.kind == kind && s.n_out == outputs)
        {
            return;
        }
        self.cache.clear();
        self.regimes.clear();
        self.opts.substep_secs = self.base_substep;
        self.sampling = p.map(|p| {
            let per = (self.base_substep / p).floor();
            if per >= 1.0 {
                self.opts.substep_secs = per * p;
            }
            let cap = (self.opts.substep_secs / p).ceil() as usize + 2;
            let states = kind == SampleKind::States;
            // J + 1: the sample periods per substep, and j = 0.
            let blocks = (self.opts.substep_secs / p + 1e-6).floor() as usize + 1;
            Sampling {
                period_secs: p,
                kind,
                n_out: outputs,
                blocks,
                outputs: Vec::with_capacity(if states { 0 } else { cap * outputs }),
                o_stack: vec![
                    0.0;
                    if states {
                        0
                    } else {
                        (blocks * outputs).next_multiple_of(8)
                    }
                ],
                next: 0,
                times: Vec::with_capacity(cap),
                states: Vec::with_capacity(if states { cap * 2 * self.n } else { 0 }),
                accels: Vec::with_capacity(if states { cap * self.n } else { 0 }),
                a_tmp: vec![0.0; self.n.next_multiple_of(8)],
                dy: vec![0.0; 2 * self.n],
                z: vec![0.0; self.na],
            }
        });
        self.z_valid = false;
        self.start_valid = false;
    }

    /// Sample times in the last step `(t_prev, t]`, in order, with the
    /// states there (`2n` per time, `[x, v]`) and the accelerations (`n`).
    pub fn samples(&self) -> (&[f64], &[f64], &[f64]) {
        self.sampling
            .as_ref()
            .map_or((&[], &[], &[]), |s| (&s.times[..], &s.states[..], &s.accels[..]))
    }

    /// With output sampling: the sample times in the last step and the
    /// outputs there (`output_count` per time).
    pub fn sample_outputs(&self) -> (&[f64], &[f64]) {
        self.sampling
            .as_ref()
            .map_or((&[], &[]), |s| (&s.times[..], &s.outputs[..]))
    }

    pub fn t(&self) -> f64 {
        self.t
    }
    pub fn y(&self) -> &[f64] {
        &self.y
    }
    pub fn stats(&self) -> &Statistics {
        &self.stats
    }
    pub fn piecewise_stats(&self) -> &PiecewiseStatistics {
        &self.pstats
    }
    /// Zeroes the counters (the regime cache stays).
    pub fn reset_statistics(&mut self) {
        self.stats = Statistics::default();
        self.pstats = PiecewiseStatistics {
            regimes_built: self.pstats.regimes_built,
            regimes_kept: self.pstats.regimes_kept,
            ..Default::default()
        };
    }

    pub fn reset(&mut self, t: f64, y: &[f64]) {
        self.t = t;
        self.y.copy_from_slice(y);
        self.z_valid = false;
        self.segment_ready = false;
        self.next_bp = f64::NAN;
    }

    /// The system's loads changed: pick up the new forcing; regimes built
    /// with other harmonics are dropped.
    pub fn invalidate<S: PiecewiseLinear>(&mut self, sys: &S) {
        let f = sys.forcing();
        assert_eq!(
            f.harmonics.len(),
            self.forcing.harmonics.len(),
            "harmonic count is fixed per system"
        );
        if !f.same_harmonics(&self.forcing) {
            self.cache.clear();
            self.regimes.clear();
        }
        self.forcing = f.clone();
        self.fallback.invalidate();
        // New constant force: reload `z` (and `u`) at the next step.
        self.z_valid = false;
    }

    /// The system's structure changed (probe rows, the regime systems a key
    /// stands for; e.g. a fault changed a bearing clearance): starts afresh
    /// at the current state with the same options, keeping the statistics.
    /// Not for every step.
    ///
    /// Regimes whose systems the change left exactly as they were (same
    /// `K`, `c`, outputs, masses, damping, harmonics and probe, compared bit
    /// for bit, when the run next meets them) are kept: a growing crack
    /// costs only the regimes with the cracked tooth in contact, not every
    /// regime at every update.
    pub fn rebuild<S: PiecewiseLinear>(&mut self, sys: &S) {
        let (n, m) = (sys.dofs(), sys.probe_rows());
        if (n, 2 * n + 2 * sys.forcing().harmonics.len(), m) != (self.n, self.rows, self.m) {
            // Another shape: nothing carries over.
            let mut fresh = self.fresh(sys);
            fresh.stats = std::mem::take(&mut self.stats);
            fresh.pstats = std::mem::take(&mut self.pstats);
            *self = fresh;
            return;
        }
        // In place (no allocation of the buffers `new` makes), as `fresh`
        // would be but for the regimes, which are kept unverified: each is
        // checked against `sys` when first used (`ensure_regime`), so a
        // change costs the regimes the run meets, not every regime known.
        let probe = padded_probe(sys, self.m_stride);
        let mass = mass_inputs(sys);
        if same_bits(&probe, &self.probe)
            && same_bits(&mass, &self.mass_inputs)
            && self.forcing.same_harmonics(sys.forcing())
        {
            for r in &mut self.regimes {
                r.mark_stale();
                r.verified = false;
            }
        } else {
            self.cache.clear();
            self.regimes.clear();
        }
        self.probe = probe;
        self.mass_inputs = mass;
        self.forcing = sys.forcing().clone();
        self.omega_bound = sys.frequency_bound_rad_per_s().max(1.0);
        self.fallback.invalidate();
        self.z_valid = false;
        self.key = None;
        self.segment_ready = false;
        self.next_bp = f64::NAN;
        self.start_valid = false;
        self.guards_hold = false;
    }

    /// What regime `key`'s matrices are built from (see `Regime::inputs`);
    /// leaves `K` and `c` in the scratch buffers.
    fn regime_inputs<S: PiecewiseLinear>(&mut self, sys: &S, key: u128, out: &mut Vec<f64>) {
        sys.regime_system(key, &mut self.k_scratch, &mut self.c_scratch);
        out.clear();
        out.extend_from_slice(&self.k_scratch);
        out.extend_from_slice(&self.c_scratch);
        if let Some(sp) = self.sampling.as_ref().filter(|s| s.kind == SampleKind::Outputs) {
            let (n, no) = (self.n, sp.n_out);
            let start = out.len();
            out.resize(start + no * 2 * n + no * n + no, 0.0);
            let (cs, rest) = out[start..].split_at_mut(no * 2 * n);
            let (ca, d) = rest.split_at_mut(no * n);
            sys.regime_outputs(key, cs, ca, d);
        }
    }

    /// A stepper for `sys` at this one's time and state, with its settings
    /// and sampling but no regimes and no statistics.
    pub fn fresh<S: PiecewiseLinear>(&self, sys: &S) -> Self {
        let opts = PiecewiseOptions {
            substep_secs: self.base_substep,
            ..self.opts.clone()
        };
        let mut fresh = Self::new(sys, opts, self.fallback.clone(), self.t, &self.y);
        fresh.fallback.invalidate();
        // Sampling as before (the sample index comes from `t` at each step).
        if let Some(sp) = &self.sampling {
            fresh.set_sampling(Some(sp.period_secs), sp.kind, sp.n_out);
        }
        fresh
    }

    /// Takes from `other` (a stepper of the same system, or of the system
    /// after a coming change, e.g. one that ran ahead on another thread)
    /// every regime this one lacks or has only unchecked, up to the cache
    /// limit; returns how many. Nothing is taken unless both have the same
    /// shape, probe, masses, harmonics, substep and sampling. Each regime
    /// taken is checked against the system when first used (rebuilt if its
    /// system differs), and its cached forced responses are marked stale.
    /// What is not taken stays in `other`, and so does what a taken one
    /// replaces (outside `other`'s cache), to be dropped where it costs
    /// nothing.
    pub fn adopt(&mut self, other: &mut PiecewiseExact) -> usize {
        let sampling = |e: &PiecewiseExact| e.sampling.as_ref().map(|s| (s.period_secs, s.kind, s.n_out, s.blocks));
        if !self.forcing.same_harmonics(&other.forcing)
            || self.opts.substep_secs != other.opts.substep_secs
            || self.opts.levels != other.opts.levels
            || sampling(self) != sampling(other)
            || (self.n, self.na, self.m_stride) != (other.n, other.na, other.m_stride)
            || !same_bits(&self.probe, &other.probe)
            || !same_bits(&self.mass_inputs, &other.mass_inputs)
        {
            return 0;
        }
        let mut keys = vec![None; other.regimes.len()];
        for (&k, &i) in &other.cache {
            keys[i] = Some(k);
        }
        other.cache.clear();
        let mut taken = 0;
        for (mut r, k) in std::mem::take(&mut other.regimes).into_iter().zip(keys) {
            // One an earlier adoption displaced: not `other`'s to give.
            let Some(k) = k else {
                other.regimes.push(r);
                continue;
            };
            let own = self.cache.get(&k).copied();
            let full = own.is_none() && self.regimes.len() >= self.opts.max_cached_regimes;
            if own.is_some_and(|i| self.regimes[i].verified) || full {
                other.cache.insert(k, other.regimes.len());
                other.regimes.push(r);
                continue;
            }
            // Computed for the other stepper's `u`: never valid here. Built
            // for the other's system, which may differ (a warm-up for the
            // next step of a growing fault): checked at first use.
            r.mark_stale();
            r.verified = false;
            match own {
                // In place of one kept unchecked through a rebuild, which
                // goes with `other` (hundreds of propagators at a growth
                // update: about 1 ms to free on this thread).
                Some(i) => other.regimes.push(std::mem::replace(&mut self.regimes[i], r)),
                None => {
                    self.cache.insert(k, self.regimes.len());
                    self.regimes.push(r);
                }
            }
            taken += 1;
        }
        taken
    }

    fn build_regime<S: PiecewiseLinear>(&mut self, sys: &S, key: u128) -> Regime {
        let (n, na, rows, stride) = (self.n, self.na, self.rows, self.stride);
        let mut inputs = Vec::new();
        self.regime_inputs(sys, key, &mut inputs);
        let inv_m = sys.inv_mass();
        let d = sys.damping_over_mass();
        let mut a = DMatrix::<f64>::zeros(na, na);
        for i in 0..n {
            a[(i, n + i)] = 1.0;
            for j in 0..n {
                a[(n + i, j)] = -inv_m[i] * self.k_scratch[i * n + j];
                if !d.is_empty() {
                    a[(n + i, n + j)] = -d[i * n + j];
                }
            }
            a[(n + i, rows + i)] = inv_m[i];
        }
        let w = self.forcing.phase_rate_rad_per_s;
        for (hi, h) in self.forcing.harmonics.iter().enumerate() {
            let (s, c) = (2 * n + 2 * hi, 2 * n + 2 * hi + 1);
            for i in 0..n {
                a[(n + i, s)] = inv_m[i] * h.sin[i];
                a[(n + i, c)] = inv_m[i] * h.cos[i];
            }
            // d/dt sin(m phi) = m w cos(m phi), d/dt cos(m phi) = -m w sin(m phi)
            a[(s, c)] = h.multiple * w;
            a[(c, s)] = -h.multiple * w;
        }
        // exp(A h_min) by Taylor, then square up. The `u` rows of `A` are
        // zero, so `A = [[A11, B], [0, 0]]` and `exp(A h) = [[E, F], [0, I]]`:
        // only the top block row is formed (half the work of the full one).
        let l = self.opts.levels;
        let h_min = self.opts.substep_secs / (1u64 << l) as f64;
        let a_cm = column_major_padded(&a, rows, stride);
        let (kernel, w) = (self.kernel, &mut self.exp_work);
        w.taylor_top(kernel, &a_cm, h_min);
        let mut levels = vec![Vec::new(); l + 1];
        for k in (0..=l).rev() {
            if k < l {
                w.square_top(kernel);
            }
            levels[k] = w.e.clone();
        }
        if let Some(sp) = &self.sampling {
            // exp(A p): Taylor where |A p / 2^q| is below the levels' own
            // finest step, then q squarings.
            let p = sp.period_secs;
            let q = (p / h_min).log2().ceil().max(0.0) as u32;
            w.taylor_top(kernel, &a_cm, p / f64::from(1u32 << q));
            for _ in 0..q {
                w.square_top(kernel);
            }
            levels.push(w.e.clone());
        }
        self.pstats.regimes_built += 1;
        let count = levels.len();
        let forced = vec![vec![0.0; stride]; count];
        // P A_v: the probe applied to the acceleration rows of A.
        // Column j is P times the acceleration rows of A's column j.
        let ms = self.m_stride;
        let mut probe_accel = vec![0.0; ms * na];
        for (j, out) in probe_accel.chunks_exact_mut(ms).enumerate() {
            (self.kernel)(&self.probe, &a.column(j).as_slice()[n..2 * n], out);
        }
        // A_v for the samples' accelerations.
        let accel = if self.sampling.as_ref().is_some_and(|s| s.kind == SampleKind::States) {
            let ns = n.next_multiple_of(8);
            let mut av = vec![0.0; ns * na];
            for j in 0..na {
                for i in 0..n {
                    av[j * ns + i] = a[(n + i, j)];
                }
            }
            av
        } else {
            Vec::new()
        };
        let accel_stride = if accel.is_empty() { 0 } else { n.next_multiple_of(8) };
        let ls = lower_stride(n, rows);
        let mut a_lower = vec![0.0; ls * na];
        for (j, col) in a_lower.chunks_exact_mut(ls).enumerate() {
            for i in n..rows {
                col[i - n] = a[(i, j)];
            }
        }
        let outputs = match &self.sampling {
            Some(sp) if sp.kind == SampleKind::Outputs => self.output_propagators(sys, key, &a, levels.last()),
            _ => OutputStack::empty(),
        };
        Regime {
            outputs,
            accel: Affine::new(accel, accel_stride),
            levels,
            a_lower,
            c: self.c_scratch.clone(),
            inputs,
            verified: true,
            forced,
            forced_gen: vec![0; count],
            probe_accel: Affine::new(probe_accel, ms),
        }
    }

    /// The output propagators of regime `key` (`C exp(A j p)`, `j = 0..=J`,
    /// and the constants `d`): `C = [Cs, 0, 0] + Ca A_v` over the augmented
    /// state; `e_p` is `exp(A p)` (top block row, column-major, the levels'
    /// stride), unused when the period exceeds the substep (then `J = 0`).
    fn output_propagators<S: PiecewiseLinear>(
        &self,
        sys: &S,
        key: u128,
        a: &DMatrix<f64>,
        e_p: Option<&Vec<f64>>,
    ) -> OutputStack {
        let (n, na, rows, stride) = (self.n, self.na, self.rows, self.stride);
        let sp = self.sampling.as_ref().expect("output sampling");
        let no = sp.n_out;
        let (mut cs, mut ca, mut d) = (vec![0.0; no * 2 * n], vec![0.0; no * n], vec![0.0; no]);
        sys.regime_outputs(key, &mut cs, &mut ca, &mut d);
        // C column-major, its column stride `no` rounded up to 8 (the kernel's).
        let cst = no.next_multiple_of(8);
        let mut c = vec![0.0; cst * na];
        for o in 0..no {
            for j in 0..2 * n {
                c[j * cst + o] = cs[o * 2 * n + j];
            }
            for k in 0..n {
                let w = ca[o * n + k];
                if w != 0.0 {
                    for j in 0..na {
                        c[j * cst + o] += w * a[(n + k, j)];
                    }
                }
            }
        }
        let blocks = sp.blocks;
        let os = sp.o_stack.len();
        let mut m = vec![0.0; os * na];
        let put = |m: &mut [f64], b: usize, c: &[f64]| {
            for (col, src) in m.chunks_exact_mut(os).zip(c.chunks_exact(cst)) {
                col[b * no..(b + 1) * no].copy_from_slice(&src[..no]);
            }
        };
        put(&mut m, 0, &c);
        if let (Some(e_p), true) = (e_p, blocks > 1) {
            // exp(A p) = [[E, F], [0, I]], and
            // [C1, C2] [[E, F], [0, I]] = [C1 E, C1 F + C2]: column `k` of the
            // product is C1 times column `k` of [E, F] (plus C2's own).
            let mut next = vec![0.0; cst * na];
            for b in 1..blocks {
                for (k, oc) in next.chunks_exact_mut(cst).enumerate() {
                    (self.kernel)(&c[..cst * rows], &e_p[k * stride..k * stride + rows], oc);
                }
                for (o, c2) in next[cst * rows..].iter_mut().zip(&c[cst * rows..]) {
                    *o += c2;
                }
                std::mem::swap(&mut c, &mut next);
                put(&mut m, b, &c);
            }
        }
        OutputStack {
            m,
            stride: os,
            blocks,
            forced: vec![0.0; os],
            gen: 0,
            offset: d,
        }
    }

    /// Makes `key` the current regime, building it if new.
    fn ensure_regime<S: PiecewiseLinear>(&mut self, sys: &S, key: u128) {
        self.cur = match self.cache.get(&key) {
            Some(&i) if self.regimes[i].verified => i,
            Some(&i) => {
                // Kept through a rebuild or adopted: still this system's, or
                // built anew.
                let mut inputs = std::mem::take(&mut self.inputs_scratch);
                self.regime_inputs(sys, key, &mut inputs);
                if same_bits(&inputs, &self.regimes[i].inputs) {
                    self.regimes[i].verified = true;
                    self.pstats.regimes_kept += 1;
                } else {
                    self.regimes[i] = self.build_regime(sys, key);
                }
                self.inputs_scratch = inputs;
                i
            }
            None => {
                if self.regimes.len() >= self.opts.max_cached_regimes {
                    self.cache.clear();
                    self.regimes.clear();
                }
                let r = self.build_regime(sys, key);
                self.regimes.push(r);
                self.cache.insert(key, self.regimes.len() - 1);
                self.regimes.len() - 1
            }
        };
    }

    /// Loads `z` from `(t, y)` with the constant force of the current regime.
    fn load_z(&mut self, t: f64) {
        let n = self.n;
        self.z[..2 * n].copy_from_slice(&self.y);
        let phi = self.forcing.phase_rate_rad_per_s * t + self.forcing.phase0_rad;
        for (hi, h) in self.forcing.harmonics.iter().enumerate() {
            let (s, c) = (h.multiple * phi).sin_cos();
            self.z[2 * n + 2 * hi] = s;
            self.z[2 * n + 2 * hi + 1] = c;
        }
        self.set_u();
        self.z_valid = true;
    }

    /// The constant force of the current regime into `z`.
    fn set_u(&mut self) {
        let c = &self.regimes[self.cur].c;
        let rows = self.rows;
        let mut changed = false;
        let u_new = self.forcing.constant.iter().zip(c).map(|(k, c)| k + c);
        for (z, u) in self.z[rows..rows + self.n].iter_mut().zip(u_new) {
            changed |= *z != u;
            *z = u;
        }
        // Cached forced responses stay valid while `u` is unchanged.
        if changed {
            self.u_gen += 1;
        }
    }

    /// `z_end = exp(A s) src` for `0 < s <= substep` in regime `key`, with
    /// `src` = `z` or `z_lo`: the binary digits of `s / substep` pick the
    /// precomputed powers; what is left below the finest one is an Euler step.
    fn propagator(&self) -> Propagator {
        Propagator {
            kernel: self.kernel,
            kernel_prefix: self.kernel_prefix,
            u_gen: self.u_gen,
            n: self.n,
            rows: self.rows,
            stride: self.stride,
            lower_stride: lower_stride(self.n, self.rows),
            substep_secs: self.opts.substep_secs,
            levels: self.opts.levels,
        }
    }

    fn propagate(&mut self, s: f64, src_is_z: bool) {
        let src = if src_is_z { &self.z } else { &self.z_lo };
        self.pstats.propagations += 1;
        let p = self.propagator();
        p.run(
            &mut self.regimes[self.cur],
            s,
            src,
            &mut self.z_end,
            &mut self.z_tmp,
            &mut self.z_tay,
            &mut self.pstats.matvecs,
        );
    }

    /// With sampling on: the states at the sample times in the window
    /// `(t0, t1]` accepted in the current regime (`z` at its start, `z_end`
    /// at its end), after those of earlier windows.
    fn emit_samples(&mut self, t0: f64, t1: f64) {
        let prop = self.propagator();
        let Some(sp) = self.sampling.as_mut() else {
            return;
        };
        if sp.kind == SampleKind::Outputs {
            return self.emit_outputs(t0, t1);
        }
        let (p, n) = (sp.period_secs, self.n);
        let eps = 1e-9 * p;
        let s_level = self.opts.levels + 1;
        let regime = &mut self.regimes[self.cur];
        let mut first = true;
        while let Some(tk) = sp.next_in(t0, t1) {
            let state: &[f64] = if tk >= t1 - eps {
                &self.z_end
            } else {
                if first {
                    let dt = tk - t0;
                    if (dt - p).abs() <= eps {
                        prop.apply_level(regime, s_level, &self.z, &mut sp.z, &mut self.z_tmp);
                    } else {
                        self.pstats.off_grid_samples += 1;
                        prop.run(
                            regime,
                            dt,
                            &self.z,
                            &mut sp.z,
                            &mut self.z_tmp,
                            &mut self.z_tay,
                            &mut self.pstats.matvecs,
                        );
                    }
                    first = false;
                } else {
                    prop.apply_level_in_place(regime, s_level, &mut sp.z, &mut self.z_tmp);
                }
                &sp.z
            };
            regime
                .accel
                .apply(self.kernel, self.rows, self.u_gen, state, &mut sp.a_tmp);
            sp.times.push(tk);
            sp.states.extend_from_slice(&state[..2 * n]);
            sp.accels.extend_from_slice(&sp.a_tmp[..n]);
            self.pstats.samples += 1;
        }
    }

    /// [`emit_samples`](Self::emit_samples) for output sampling: the
    /// outputs at the window's sample times are `C exp(A j p) z_b + d`, all
    /// from one product of the output stack with a base state `z_b`: the
    /// window start when it is on the sample grid (`j` from 1), else the
    /// state propagated to the first sample (`j` from 0). No state is formed
    /// per sample.
    fn emit_outputs(&mut self, t0: f64, t1: f64) {
        let prop = self.propagator();
        let Some(sp) = self.sampling.as_mut() else {
            return;
        };
        let p = sp.period_secs;
        let eps = 1e-9 * p;
        let regime = &mut self.regimes[self.cur];
        let no = sp.n_out;
        let first = sp.times.len();
        while let Some(tk) = sp.next_in(t0, t1) {
            sp.times.push(tk);
        }
        // A sample at the window's end is the end state's (as the state
        // sampler has it), the others come from the base.
        let at_end = sp.times.len() > first && sp.times[sp.times.len() - 1] >= t1 - eps;
        let inner = sp.times.len() - usize::from(at_end);
        let mut k = first;
        while k < inner {
            let tk = sp.times[k];
            // Base and the block of its first sample.
            let (base_is_z, j0) = if k == first && regime.outputs.blocks > 1 && ((tk - t0) - p).abs() <= eps {
                (true, 1)
            } else {
                // Off the grid (or, by rounding, past the stored blocks):
                // propagate to this sample, the base from here.
                if k == first {
                    self.pstats.off_grid_samples += 1;
                }
                prop.run(
                    regime,
                    tk - t0,
                    &self.z,
                    &mut sp.z,
                    &mut self.z_tmp,
                    &mut self.z_tay,
                    &mut self.pstats.matvecs,
                );
                (false, 0)
            };
            let count = (inner - k).min(regime.outputs.blocks - j0);
            let base = if base_is_z { &self.z } else { &sp.z };
            let blocks = (j0, j0 + count);
            regime
                .outputs
                .push(&prop, base, blocks, no, &mut sp.o_stack, &mut sp.outputs);
            self.pstats.samples += count as u64;
            k += count;
        }
        if at_end {
            regime
                .outputs
                .push(&prop, &self.z_end, (0, 1), no, &mut sp.o_stack, &mut sp.outputs);
            self.pstats.samples += 1;
        }
    }

    /// Deflections, rates and accelerations at the window start (`z`), and
    /// the guards of `key` there.
    fn measure_start<S: PiecewiseLinear>(&mut self, sys: &S, key: u128) {
        let n = self.n;
        let (x, v) = self.z[..2 * n].split_at(n);
        (self.kernel2)(&self.probe, x, v, &mut self.d0, &mut self.dv0);
        self.accelerations(true);
        self.select_guards(sys, key);
        self.start_valid = true;
    }

    /// The deflections' accelerations at `z` (start) or `z_end` into `da0`
    /// or `da1`: `(P A_v) z`, the constant-force part cached per regime.
    fn accelerations(&mut self, start: bool) {
        let (z, out) = if start {
            (&self.z, &mut self.da0)
        } else {
            (&self.z_end, &mut self.da1)
        };
        self.regimes[self.cur]
            .probe_accel
            .apply(self.kernel, self.rows, self.u_gen, z, out);
    }

    fn select_guards<S: PiecewiseLinear>(&mut self, sys: &S, key: u128) {
        self.guards.clear();
        sys.guards(key, &self.d0[..self.m], &mut self.guards);
        self.jets0.clear();
        for g in &self.guards {
            self.jets0.push(guard_jet(g, &self.d0, &self.dv0, &self.da0));
        }
    }

    /// The regime at `z_end`, its deflections left in `d1`.
    fn regime_at_end<S: PiecewiseLinear>(&mut self, sys: &S) -> Option<u128> {
        (self.kernel)(&self.probe, &self.z_end[..self.n], &mut self.d1);
        sys.regime_from_probe(&self.d1[..self.m])
    }

    /// Deflections, rates and accelerations at `z_end`, and its regime.
    fn measure_end<S: PiecewiseLinear>(&mut self, sys: &S) -> Option<u128> {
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
    fn scan_guards(&mut self, span: f64) -> (Option<f64>, Option<f64>) {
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
    fn bisect_event<S: PiecewiseLinear>(&mut self, sys: &S, key: u128, span: f64) -> f64 {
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

    /// One step towards `t_stop`, never past it nor past a breakpoint.
    pub fn step<S: PiecewiseLinear>(&mut self, sys: &mut S, t_stop: f64) -> Result<StopReason, IntegrateError> {
        if t_stop < self.t {
            return Err(IntegrateError::StopTimeBehind {
                t_secs: self.t,
                stop_secs: t_stop,
            });
        }
        if t_stop == self.t {
            return Ok(StopReason::StopTimeReached);
        }
        if let Some(sp) = self.sampling.as_mut() {
            sp.times.clear();
            sp.states.clear();
            sp.accels.clear();
            sp.outputs.clear();
            // The first sample time after `t` (one at `t` was the last step's end).
            sp.next = (self.t / sp.period_secs + 1e-6).floor() as u64 + 1;
        }
        // Substeps on a fixed grid of multiples of `substep` (so ticks and
        // full substeps coincide after a breakpoint), cut at breakpoints.
        let h = self.opts.substep_secs;
        let mut grid = ((self.t / h).floor() + 1.0) * h;
        if grid - self.t < 1e-3 * h {
            grid += h;
        }
        // Not ahead of `t`, or NaN (not known yet): find the next one.
        if self.next_bp.partial_cmp(&self.t) != Some(std::cmp::Ordering::Greater) {
            self.next_bp = sys.next_breakpoint(self.t);
        }
        let (end, on_bp) = clip_step(self.t, grid - self.t, t_stop, self.next_bp);
        if !self.segment_ready {
            // Entering a new stretch between breakpoints: freeze its parts.
            sys.prepare_interval(self.t, end);
            self.segment_ready = true;
        }
        let n = self.n;
        let mut key = match self.key {
            Some(k) if self.z_valid => k,
            _ => match sys.regime(&self.y[..n]) {
                Some(k) => {
                    self.ensure_regime(sys, k);
                    self.load_z(self.t);
                    self.key = Some(k);
                    self.start_valid = false;
                    k
                }
                None => return self.fallback_to(sys, end, on_bp, t_stop),
            },
        };
        // The shortest window the guard check refines to.
        let min_window = self.opts.substep_secs / (1u64 << self.opts.event_bisections) as f64;
        let tol_t = self.opts.event_tolerance_secs;
        let mut t = self.t;
        let mut events = 0;
        while end - t > 0.0 {
            if !self.start_valid && self.opts.watch_guards {
                self.measure_start(sys, key);
            }
            // Propagate over a window and shorten it until it is clean (no
            // guard can reach zero inside) or ends just past a regime change.
            let mut span = end - t;
            let mut split = false;
            let mut tries = 0;
            let changed = loop {
                tries += 1;
                self.propagate(span, true);
                if !self.opts.watch_guards {
                    let changed = self.regime_at_end(sys) != Some(key);
                    if changed {
                        span = self.bisect_event(sys, key, span);
                    }
                    break changed;
                }
                let changed = self.measure_end(sys) != Some(key);
                let (dip, cross) = self.scan_guards(span);
                // A possible dip before any crossing: look closer there.
                if let Some(d) = dip.filter(|&d| d < cross.unwrap_or(f64::INFINITY)) {
                    if span > min_window && tries < 64 {
                        self.pstats.window_splits += 1;
                        split = true;
                        span = d.max(min_window);
                        continue;
                    }
                    self.pstats.unresolved_dips += 1;
                }
                match cross {
                    // Aim just past the first crossing until the window ends
                    // within `tol_t` of it.
                    Some(r) if span - r > tol_t && tries < 64 => {
                        self.pstats.aims += 1;
                        span = (r + 0.5 * tol_t).min(span)
                    }
                    // The window ends just past a crossing: an event, or a
                    // guard change that left the regime as it was.
                    Some(_) => break changed,
                    None if changed => {
                        // A change no guard saw (guards cover the regime, so
                        // this is a safety net): bisection.
                        span = self.bisect_event(sys, key, span);
                        break true;
                    }
                    None => break false,
                }
            };
            self.emit_samples(t, t + span);
            if !changed {
                // A clean window: its end is the next window's start.
                std::mem::swap(&mut self.z, &mut self.z_end);
                std::mem::swap(&mut self.d0, &mut self.d1);
                std::mem::swap(&mut self.dv0, &mut self.dv1);
                std::mem::swap(&mut self.da0, &mut self.da1);
                std::mem::swap(&mut self.jets0, &mut self.jets1);
                if self.opts.watch_guards && !self.guards_hold {
                    self.select_guards(sys, key);
                }
                t += span;
                continue;
            }
            if events >= self.opts.max_events_per_step {
                // Chatter: the rest of the step goes to DOPRI5.
                self.pstats.event_cap_fallbacks += 1;
                self.y.copy_from_slice(&self.z[..2 * n]);
                self.t = t;
                return self.fallback_to(sys, end, on_bp, t_stop);
            }
            if split {
                self.pstats.hidden_events += 1;
            }
            // `z_end` is just past the change, `span` after `t`.
            std::mem::swap(&mut self.z, &mut self.z_end);
            t += span;
            events += 1;
            self.pstats.events_located += 1;
            self.start_valid = false;
            match sys.regime(&self.z[..n]) {
                Some(k) => {
                    key = k;
                    self.key = Some(k);
                    self.ensure_regime(sys, key);
                    self.set_u();
                }
                None => {
                    // Not linear from here: DOPRI5 for the rest of the step.
                    self.y.copy_from_slice(&self.z[..2 * n]);
                    self.t = t;
                    return self.fallback_to(sys, end, on_bp, t_stop);
                }
            }
        }
        self.y.copy_from_slice(&self.z[..2 * n]);
        if !self.y.iter().all(|v| v.is_finite()) {
            return Err(IntegrateError::NonFinite { t_secs: self.t });
        }
        self.stats.record_step(end - self.t);
        self.t = end;
        if on_bp {
            self.stats.breakpoint_landings += 1;
            self.segment_ready = false;
            // The stiffness pattern changes here: the regime is read afresh.
            self.z_valid = false;
            self.start_valid = false;
            self.next_bp = sys.next_breakpoint(end);
        }
        Ok(if end >= t_stop {
            StopReason::StopTimeReached
        } else {
            StopReason::InternalStep
        })
    }

    fn fallback_to<S: PiecewiseLinear>(
        &mut self,
        sys: &mut S,
        end: f64,
        on_bp: bool,
        t_stop: f64,
    ) -> Result<StopReason, IntegrateError> {
        // DOPRI5 freezes the system's parts itself, step by step.
        self.z_valid = false;
        self.start_valid = false;
        self.segment_ready = false;
        self.fallback.reset(self.t, &self.y);
        while self.fallback.t() < end {
            // With sampling on, DOPRI5 lands on the sample times inside.
            let (stop, sample) = match &self.sampling {
                Some(sp) => {
                    let tk = sp.next as f64 * sp.period_secs;
                    if tk < end - 1e-9 * sp.period_secs {
                        (tk, true)
                    } else {
                        (end, (tk - end).abs() <= 1e-9 * sp.period_secs)
                    }
                }
                None => (end, false),
            };
            if stop <= self.fallback.t() {
                if let Some(sp) = self.sampling.as_mut() {
                    sp.next += 1;
                }
                continue;
            }
            let reason = self.fallback.step(sys, stop)?;
            self.pstats.fallback_steps += 1;
            if let (Some(sp), StopReason::StopTimeReached, true) = (self.sampling.as_mut(), reason, sample) {
                if sp.times.len() < sp.times.capacity() {
                    let n = self.n;
                    sys.rhs(stop, self.fallback.y(), &mut sp.dy);
                    sp.times.push(stop);
                    if sp.kind == SampleKind::States {
                        sp.states.extend_from_slice(self.fallback.y());
                        sp.accels.extend_from_slice(&sp.dy[n..]);
                    } else {
                        sys.outputs(self.fallback.y(), &sp.dy[n..], &mut sp.o_stack[..sp.n_out]);
                        sp.outputs.extend_from_slice(&sp.o_stack[..sp.n_out]);
                    }
                    self.pstats.samples += 1;
                }
                sp.next += 1;
            }
        }
        let f = self.fallback.stats();
        self.stats.rhs_evaluations = f.rhs_evaluations;
        self.stats.rejected_steps = f.rejected_steps;
        self.y.copy_from_slice(self.fallback.y());
        self.stats.record_step(end - self.t);
        if on_bp {
            self.stats.breakpoint_landings += 1;
        }
        self.next_bp = sys.next_breakpoint(end);
        self.t = end;
        Ok(if end >= t_stop {
            StopReason::StopTimeReached
        } else {
            StopReason::InternalStep
        })
    }
}

/// `(g, g', g'')` of a guard from the deflections, rates and accelerations.
#[inline(always)]
fn guard_jet(g: &Guard, d: &[f64], dv: &[f64], da: &[f64]) -> [f64; 3] {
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
struct DipWindow {
    /// `s / 5` and `s^2 / 20`, the Hermite-to-Bernstein weights.
    c1: f64,
    c2: f64,
    inv_omega: f64,
    inv_omega_sq: f64,
    /// `safety omega^6 s^6 / 14400`: the error term's Bernstein coefficient
    /// per unit amplitude.
    err_per_amplitude: f64,
}

impl DipWindow {
    fn new(s: f64, omega: f64, safety: f64) -> Self {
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
    fn error_bound(&self, a: [f64; 3], b: [f64; 3]) -> f64 {
        let amp = |j: [f64; 3]| j[1].abs() * self.inv_omega + j[2].abs() * self.inv_omega_sq;
        self.err_per_amplitude * amp(a).max(amp(b))
    }

    /// Both values positive and the function provably so throughout: the
    /// common case, decided without branches. Raised to degree 6 each
    /// Bernstein coefficient is a convex mix of two of the quintic's, and
    /// the error bound `t^3 (s-t)^3 s^6 / 720` is `s^6 / 14400` times
    /// `B_3^6`: all positive and the middle one above the error suffices.
    #[inline(always)]
    fn clearly_positive(&self, a: [f64; 3], b: [f64; 3]) -> bool {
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
    fn first_dip(&self, a: [f64; 3], b: [f64; 3]) -> Option<f64> {
        if self.clearly_positive(a, b) {
            return None;
        }
        self.dip_if_not_clear(a, b)
    }

    /// `first_dip` for jets that `clearly_positive` did not clear.
    fn dip_if_not_clear(&self, a: [f64; 3], b: [f64; 3]) -> Option<f64> {
        let err = self.error_bound(a, b);
        let mut c = elevate(hermite_bernstein_with(a, b, self.c1, self.c2));
        c[3] -= err;
        first_negative(c, 0.0, 1.0, 7)
    }
}

/// The first root in `(0, 1]` (as a fraction of `s`) of the quintic
/// Hermite interpolant of jets `a` (value positive) and `b` (value not).
fn quintic_first_root(a: [f64; 3], b: [f64; 3], s: f64) -> f64 {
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
fn hermite_bernstein(a: [f64; 3], b: [f64; 3], s: f64) -> [f64; 6] {
    hermite_bernstein_with(a, b, s / 5.0, s * s / 20.0)
}

/// As [`hermite_bernstein`], with `c1 = s / 5` and `c2 = s^2 / 20` given.
#[inline(always)]
fn hermite_bernstein_with(a: [f64; 3], b: [f64; 3], c1: f64, c2: f64) -> [f64; 6] {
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
fn elevate(q: [f64; 6]) -> [f64; 7] {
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
fn first_negative(c: [f64; 7], lo: f64, hi: f64, depth: u32) -> Option<f64> {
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
