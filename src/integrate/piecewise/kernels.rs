//! The column-major matrix-vector products every propagation is made of,
//! chosen once per CPU: AVX2 with FMA where the CPU has them (the same
//! fixed-size code compiled with those features), else a portable loop.

/// `out = M v`, `M` column-major with column stride `out.len()`.
pub(super) type MatVec = fn(&[f64], &[f64], &mut [f64]);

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
pub(super) type MatVecPrefix = fn(&[f64], usize, &[f64], &mut [f64]);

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
pub(super) type MatVec2 = fn(&[f64], &[f64], &[f64], &mut [f64], &mut [f64]);

pub(super) fn select_kernel() -> (MatVec, MatVec2, MatVecPrefix) {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
        return (matvec_avx2_fma, matvec2_avx2_fma, matvec_prefix_avx2_fma);
    }
    (matvec_generic, matvec2_generic, matvec_prefix_generic)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Deterministic values in (-1, 1) with varied exponents.
    fn values(n: usize, seed: u64) -> Vec<f64> {
        let mut s = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
        (0..n)
            .map(|i| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                let u = (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
                u * 10f64.powi((i % 5) as i32 - 2)
            })
            .collect()
    }

    /// Row by row, column after column, each term fused: the order every
    /// FMA kernel keeps.
    fn reference_fma(m: &[f64], stride: usize, v: &[f64], rows: usize) -> Vec<f64> {
        (0..rows)
            .map(|i| {
                v.iter()
                    .enumerate()
                    .fold(0.0, |acc, (j, &vj)| m[j * stride + i].mul_add(vj, acc))
            })
            .collect()
    }

    /// The strides the stepper uses (the whole-column cases and the
    /// blocked ones) and some it does not.
    const STRIDES: &[usize] = &[4, 8, 12, 16, 20, 24, 32, 40, 48, 56, 64, 72, 88, 96, 104, 136, 200];

    fn bits(a: &[f64]) -> Vec<u64> {
        a.iter().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn fma_kernels_equal_the_fused_reference_bit_for_bit() {
        let (mv, mv2, prefix) = select_kernel();
        let fma = std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma");
        // Without AVX2 the portable kernel is chosen: the blocked code still
        // runs here (the blocks call `mul_add`, exact either way).
        let blocked: MatVec = if fma { mv } else { |m, v, o| matvec_blocks(m, v, o) };
        for &stride in STRIDES {
            for cols in [1, 3, 8, 13, 41] {
                let m = values(stride * cols, (stride * 131 + cols) as u64);
                let (v1, v2) = (values(cols, 7 + cols as u64), values(cols, 11 + stride as u64));
                let mut out = vec![f64::NAN; stride];
                blocked(&m, &v1, &mut out);
                assert_eq!(
                    bits(&out),
                    bits(&reference_fma(&m, stride, &v1, stride)),
                    "stride {stride}, {cols} columns"
                );
                if fma {
                    let (mut o1, mut o2) = (vec![f64::NAN; stride], vec![f64::NAN; stride]);
                    mv2(&m, &v1, &v2, &mut o1, &mut o2);
                    assert_eq!(bits(&o1), bits(&reference_fma(&m, stride, &v1, stride)));
                    assert_eq!(bits(&o2), bits(&reference_fma(&m, stride, &v2, stride)));
                    // A prefix of the rows (multiples of 8) reads only those.
                    for rows in (8..=stride).step_by(8) {
                        let mut o = vec![f64::NAN; rows];
                        prefix(&m, stride, &v1, &mut o);
                        assert_eq!(
                            bits(&o),
                            bits(&reference_fma(&m, stride, &v1, rows)),
                            "prefix {rows} of {stride}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn portable_kernel_is_within_the_summation_bound() {
        // Unfused, each sum of `c` products is within `c eps` of the exact
        // one relative to `sum |m v|` (Higham's gamma_c), so it is within
        // `2 c eps` of the fused reference.
        for &stride in &[8, 24, 104] {
            let cols = 29;
            let m = values(stride * cols, stride as u64);
            let v = values(cols, 3);
            let mut out = vec![0.0; stride];
            matvec_generic(&m, &v, &mut out);
            let want = reference_fma(&m, stride, &v, stride);
            for i in 0..stride {
                let mag: f64 = (0..cols).map(|j| (m[j * stride + i] * v[j]).abs()).sum();
                let bound = 2.0 * cols as f64 * f64::EPSILON * mag;
                assert!((out[i] - want[i]).abs() <= bound, "row {i}: {} vs {}", out[i], want[i]);
            }
            let mut two = (vec![0.0; stride], vec![0.0; stride]);
            matvec2_generic(&m, &v, &v, &mut two.0, &mut two.1);
            assert_eq!(bits(&two.0), bits(&out));
            assert_eq!(bits(&two.1), bits(&out));
        }
    }

    #[test]
    fn padding_rows_and_columns_past_the_vector_do_not_count() {
        // A 3x2 matrix in stride 8: the rows past 3 are zero and stay zero;
        // m = [[1, 4], [2, 5], [3, 6]], v = [1, -1].
        let mut m = vec![0.0; 16];
        m[..3].copy_from_slice(&[1.0, 2.0, 3.0]);
        m[8..11].copy_from_slice(&[4.0, 5.0, 6.0]);
        let (mv, _, _) = select_kernel();
        let mut out = vec![f64::NAN; 8];
        mv(&m, &[1.0, -1.0], &mut out);
        assert_eq!(out, vec![-3.0, -3.0, -3.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    }
}
