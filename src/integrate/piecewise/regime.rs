//! The regime cache: each regime's propagators built once, found by key;
//! kept through a structure change (or taken from another stepper) as long
//! as the system gives, bit for bit, what they were built from.

use super::expm::column_major_padded;
use super::kernels::MatVec;
use super::sampling::OutputStack;
use super::{PiecewiseExact, PiecewiseLinear, SampleKind};
use nalgebra::DMatrix;
use std::collections::HashMap;

/// Propagators of one regime: `exp(A h / 2^k)` for `k = 0..=L`, the rows
/// of `[x, v, harmonics]` only (the `u` rows are the identity), stored
/// column-major so the product vectorises; and `A` itself for remainders.
pub(super) struct Regime {
    /// `levels[k]`, `k = 0..=L`; with sampling on, `levels[L + 1]` is
    /// `exp(A p)` for the sample period `p`.
    pub(super) levels: Vec<Vec<f64>>,
    /// The rows of `A` below the positions' (`x' = v` needs no product),
    /// column-major with stride `lower_stride`, over the augmented state:
    /// `A z = [z_v, A_lower z]`, for remainders.
    pub(super) a_lower: Vec<f64>,
    pub(super) c: Vec<f64>,
    /// What the system gave for this key when it was built (`K`, `c`, and
    /// with output sampling `Cs`, `Ca`, `d`): a regime kept through a
    /// rebuild, or adopted, stands while the system still gives exactly these.
    pub(super) inputs: Vec<f64>,
    /// `inputs` are known to be the system's (false for a regime kept
    /// through a rebuild or adopted, until it is checked).
    pub(super) verified: bool,
    /// Per level, the response to the constant force `u` (the `u` columns
    /// times `u`), valid while `forced_gen[k]` equals the stepper's `u_gen`.
    pub(super) forced: Vec<Vec<f64>>,
    pub(super) forced_gen: Vec<u64>,
    /// `P A_v`: the guards' second derivatives are `(P A_v) z`, with the
    /// probe's padded stride.
    pub(super) probe_accel: Affine,
    /// With state sampling on: `A_v`, the acceleration rows of `A` (stride
    /// `n` rounded up to 8); empty otherwise.
    pub(super) accel: Affine,
    /// With output sampling on: the output propagators (empty otherwise).
    pub(super) outputs: OutputStack,
}

impl Regime {
    /// The cached forced responses (for a `u` of another stepper or
    /// system) are recomputed at their next use.
    pub(super) fn mark_stale(&mut self) {
        self.forced_gen.fill(u64::MAX);
        self.outputs.gen = u64::MAX;
        self.probe_accel.gen = u64::MAX;
        self.accel.gen = u64::MAX;
    }
}

/// `M z` for a column-major `M` over the augmented state, whose `u`
/// columns times `u` are cached while the stepper's `u_gen` is unchanged.
pub(super) struct Affine {
    pub(super) m: Vec<f64>,
    pub(super) forced: Vec<f64>,
    pub(super) gen: u64,
}

impl Affine {
    pub(super) fn new(m: Vec<f64>, stride: usize) -> Self {
        Affine {
            m,
            forced: vec![0.0; stride],
            gen: 0,
        }
    }

    /// `out = M z`; `rows` is where the `u` part of `z` starts.
    pub(super) fn apply(&mut self, kernel: MatVec, rows: usize, u_gen: u64, z: &[f64], out: &mut [f64]) {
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
pub(super) struct KeyHasher(u64);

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

pub(super) type KeyMap = HashMap<u128, usize, std::hash::BuildHasherDefault<KeyHasher>>;

/// The probe `P` column-major with stride `m_stride`.
pub(super) fn padded_probe<S: PiecewiseLinear>(sys: &S, m_stride: usize) -> Vec<f64> {
    let (n, m) = (sys.dofs(), sys.probe_rows());
    let mut probe = vec![0.0; m_stride * n];
    for (j, col) in sys.probe().chunks_exact(m.max(1)).enumerate().take(n) {
        probe[j * m_stride..j * m_stride + m].copy_from_slice(&col[..m]);
    }
    probe
}

/// `M^-1` and `M^-1 C`, which every regime's matrices are built from.
pub(super) fn mass_inputs<S: PiecewiseLinear>(sys: &S) -> Vec<f64> {
    sys.inv_mass().iter().chain(sys.damping_over_mass()).copied().collect()
}

/// Bit for bit equal (no tolerance: a kept regime must be the one a build
/// would give).
pub(super) fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// Column stride of `Regime::a_lower`: the `rows - n` rows below the positions, rounded up to 8.
pub(super) fn lower_stride(n: usize, rows: usize) -> usize {
    (rows - n).next_multiple_of(8)
}

impl PiecewiseExact {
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
    pub(super) fn rebuild_for<S: PiecewiseLinear>(&mut self, sys: &S) {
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
        self.fallback.drop_derivative();
        self.z_valid = false;
        self.key = None;
        self.segment_ready = false;
        self.next_bp = f64::NAN;
        self.start_valid = false;
        self.guards_hold = false;
    }

    /// What regime `key`'s matrices are built from (see `Regime::inputs`);
    /// leaves `K` and `c` in the scratch buffers.
    pub(super) fn regime_inputs<S: PiecewiseLinear>(&mut self, sys: &S, key: u128, out: &mut Vec<f64>) {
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

    pub(super) fn build_regime<S: PiecewiseLinear>(&mut self, sys: &S, key: u128) -> Regime {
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

    /// Makes `key` the current regime, building it if new.
    pub(super) fn ensure_regime<S: PiecewiseLinear>(&mut self, sys: &S, key: u128) {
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
}

#[cfg(test)]
mod tests {
    use super::super::testing::Oscillator;
    use super::super::PiecewiseOptions;
    use super::*;
    use std::hash::{BuildHasher, BuildHasherDefault};

    fn stop() -> Oscillator {
        let mut o = Oscillator::free(500.0, 0.0);
        o.k_c = 625.0 * o.w_sq;
        o.gap_m = 1e-3;
        o
    }

    #[test]
    fn keys_of_up_to_eight_meshes_hash_apart_and_collisions_stay_apart() {
        // Eight bits per mesh: keys one mesh byte apart are the common
        // neighbours; the low 64 bits (8 meshes) hash apart.
        let b = BuildHasherDefault::<KeyHasher>::default();
        let mut seen = std::collections::HashSet::new();
        for mesh in 0..8 {
            for byte in 1..=255u128 {
                assert!(seen.insert(b.hash_one(byte << (8 * mesh))), "mesh {mesh}, byte {byte}");
            }
        }
        // The halves are folded, so some keys share a hash (1 and 1 << 96);
        // the cache still keeps their regimes apart.
        assert_eq!(b.hash_one(1u128), b.hash_one(1u128 << 96));
        let sys = stop();
        let mut st = sys.stepper(PiecewiseOptions::default(), &[0.0, 0.0]);
        st.ensure_regime(&sys, 1);
        st.ensure_regime(&sys, 1 << 96);
        assert_eq!(st.regimes[st.cur].c, vec![0.0]);
        st.ensure_regime(&sys, 1);
        assert_eq!(st.regimes[st.cur].c, vec![sys.k_c * sys.gap_m]);
        assert_eq!(st.pstats.regimes_built, 2);
    }

    #[test]
    fn each_key_is_built_once_and_found_with_its_own_system() {
        let sys = stop();
        let mut st = sys.stepper(PiecewiseOptions::default(), &[0.0, 0.0]);
        for key in [0, 1, 0, 1, 1, 0] {
            st.ensure_regime(&sys, key);
            // The regime found is the key's: its constant force is `c`.
            let want = if key == 1 { sys.k_c * sys.gap_m } else { 0.0 };
            assert_eq!(st.regimes[st.cur].c, vec![want], "key {key}");
        }
        assert_eq!(st.pstats.regimes_built, 2);
        assert_eq!(st.regimes.len(), 2);
        // A's acceleration row: -k x + u.
        let a0 = &st.regimes[st.cache[&0]].a_lower;
        let a1 = &st.regimes[st.cache[&1]].a_lower;
        assert_eq!((a0[0], a1[0]), (-sys.w_sq, -(sys.w_sq + sys.k_c)));
    }

    #[test]
    fn a_full_cache_starts_over() {
        let sys = stop();
        let opts = PiecewiseOptions {
            max_cached_regimes: 1,
            ..Default::default()
        };
        let mut st = sys.stepper(opts, &[0.0, 0.0]);
        st.ensure_regime(&sys, 0);
        st.ensure_regime(&sys, 1);
        assert_eq!((st.regimes.len(), st.cache.len()), (1, 1));
        assert!(st.cache.contains_key(&1));
        st.ensure_regime(&sys, 0);
        assert_eq!(st.pstats.regimes_built, 3);
    }

    #[test]
    fn regimes_are_kept_through_a_rebuild_only_while_their_system_is_the_same() {
        let mut sys = stop();
        let mut st = sys.stepper(PiecewiseOptions::default(), &[0.0, 0.0]);
        st.ensure_regime(&sys, 0);
        st.ensure_regime(&sys, 1);
        let levels_before = st.regimes[st.cache[&1]].levels.clone();
        // The stop moves: key 1's system changes (c = k_c gap), key 0's not.
        sys.gap_m = 2e-3;
        st.rebuild_for(&sys);
        assert!(st.regimes.iter().all(|r| !r.verified));
        st.ensure_regime(&sys, 0);
        assert_eq!((st.pstats.regimes_kept, st.pstats.regimes_built), (1, 2));
        st.ensure_regime(&sys, 1);
        assert_eq!((st.pstats.regimes_kept, st.pstats.regimes_built), (1, 3));
        assert_eq!(st.regimes[st.cur].c, vec![sys.k_c * 2e-3]);
        // Same K: the same propagators, bit for bit, from the new build.
        assert!(same_bits(&st.regimes[st.cur].levels[0], &levels_before[0]));
        // A stiffness one ulp off: rebuilt, not kept.
        let mut stiffer = stop();
        stiffer.w_sq = f64::from_bits(stiffer.w_sq.to_bits() + 1);
        st.rebuild_for(&stiffer);
        st.ensure_regime(&stiffer, 0);
        assert_eq!((st.pstats.regimes_kept, st.pstats.regimes_built), (1, 4));
    }

    #[test]
    fn bits_not_values_decide_sameness() {
        assert!(same_bits(&[1.0, -0.0], &[1.0, -0.0]));
        assert!(!same_bits(&[0.0], &[-0.0]));
        assert!(!same_bits(&[1.0], &[1.0, 1.0]));
        assert!(!same_bits(&[f64::from_bits(1.0f64.to_bits() + 1)], &[1.0]));
    }
}
