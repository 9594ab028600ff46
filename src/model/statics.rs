//! Quasi-static equilibrium `internal(x) = F(t)`: Newton's method with a
//! backtracking line search on the residual norm, as in the paper.

use super::elements::Law;
use super::{ContactState, GearboxModel, MeshForce, ModelError, StiffnessMode};
use nalgebra::{DMatrix, DVector};
use serde::Serialize;

/// Options of the static solve.
#[derive(Debug, Clone)]
pub struct StaticOptions {
    pub max_iterations: usize,
    /// Converged when the last Newton update is below this (m)...
    pub displacement_tol_m: f64,
    /// ...and the largest residual force is below this (N).
    pub residual_tol_n: f64,
    pub stiffness: StiffnessMode,
}

impl Default for StaticOptions {
    fn default() -> Self {
        StaticOptions {
            max_iterations: 200,
            displacement_tol_m: 1e-11,
            residual_tol_n: 1e-2,
            stiffness: StiffnessMode::Mean,
        }
    }
}

/// A converged equilibrium.
#[derive(Debug, Clone)]
pub struct StaticSolution {
    pub t: f64,
    /// Displacements (m).
    pub x: Vec<f64>,
    pub iterations: usize,
    pub residual_n: f64,
    /// The exact contact law had no equilibrium within tolerance (the
    /// wedging rule's back-side force jumps at `dR = Delta`) and the
    /// smoothed law (`sigma = 500`) gave this one.
    pub smoothed_fallback: bool,
}

/// Equilibrium at time `t` (gravity direction and, with
/// `StiffnessMode::TimeVarying`, mesh stiffness at `t`), starting from `x0`
/// or from the linear solution.
pub fn solve(
    model: &GearboxModel,
    t: f64,
    opts: &StaticOptions,
    x0: Option<&[f64]>,
) -> Result<StaticSolution, ModelError> {
    match newton(model, t, opts, x0) {
        Ok(s) => Ok(s),
        Err(e) if matches!(model.law(), Law::Exact) => {
            let mut smooth = model.clone();
            smooth.law = Law::Smoothed {
                sigma_per_m: 500.0 / 1e-6,
            };
            let mut s = newton(&smooth, t, opts, x0).map_err(|_| e)?;
            s.smoothed_fallback = true;
            Ok(s)
        }
        Err(e) => Err(e),
    }
}

/// One mesh over a quasi-static carrier-cycle sweep ([`sweep`]).
#[derive(Debug, Clone, Serialize)]
pub struct SweepMesh {
    /// 1-based, as printed and in the JSON.
    pub planet: usize,
    pub gear: &'static str,
    /// Wedged intervals as fractions of the carrier cycle.
    pub wedged_intervals: Vec<[f64; 2]>,
    pub max_drive_force_n: f64,
    pub max_back_force_n: f64,
}

/// Equilibrium at `points` (at least 2) carrier angles over one cycle,
/// time-varying stiffness, each point warm-started from the one before.
pub fn sweep(model: &GearboxModel, points: usize) -> Result<Vec<SweepMesh>, ModelError> {
    let n_mesh = model.elements().meshes.len();
    let period = model.params().carrier_period_secs();
    let opts = StaticOptions {
        stiffness: StiffnessMode::TimeVarying,
        ..Default::default()
    };
    let mut x: Option<Vec<f64>> = None;
    let mut f = vec![MeshForce::default(); n_mesh];
    let mut wedged = vec![Vec::with_capacity(points); n_mesh];
    let mut rows: Vec<SweepMesh> = model
        .elements()
        .meshes
        .iter()
        .map(|m| SweepMesh {
            planet: m.planet + 1,
            gear: m.gear.as_str(),
            wedged_intervals: vec![],
            max_drive_force_n: 0.0,
            max_back_force_n: 0.0,
        })
        .collect();
    for k in 0..points {
        let fraction = k as f64 / points as f64;
        let t = period * fraction;
        let sol = solve(model, t, &opts, x.as_deref()).map_err(|source| ModelError::SweepPoint {
            fraction,
            source: Box::new(source),
        })?;
        model.mesh_forces(t, &sol.x, &mut f);
        for (e, mf) in f.iter().enumerate() {
            wedged[e].push(mf.state == ContactState::Wedged);
            rows[e].max_drive_force_n = rows[e].max_drive_force_n.max(mf.drive_n);
            rows[e].max_back_force_n = rows[e].max_back_force_n.max(mf.back_n);
        }
        x = Some(sol.x);
    }
    for (e, w) in wedged.iter().enumerate() {
        rows[e].wedged_intervals = intervals(w);
    }
    Ok(rows)
}

/// Runs of `true` in `flags` as `[start, end]` fractions of the whole.
pub fn intervals(flags: &[bool]) -> Vec<[f64; 2]> {
    let n = flags.len() as f64;
    let mut out = Vec::new();
    let mut start = None;
    for (i, &f) in flags.iter().enumerate() {
        match (f, start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                out.push([s as f64 / n, i as f64 / n]);
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        out.push([s as f64 / n, 1.0]);
    }
    out
}

fn newton(
    model: &GearboxModel,
    t: f64,
    opts: &StaticOptions,
    x0: Option<&[f64]>,
) -> Result<StaticSolution, ModelError> {
    let n = model.dofs();
    let mut k_drive = vec![crate::model::Drive::default(); model.elements().meshes.len()];
    let mut r = vec![0.0; n];
    let mut x = match x0 {
        Some(x0) => x0.to_vec(),
        None => {
            let k = DMatrix::from_row_slice(n, n, &model.linear_stiffness());
            model.external_forces(t, &mut r);
            let f = DVector::from_column_slice(&r);
            k.lu()
                .solve(&f)
                .ok_or(ModelError::SingularStiffness)?
                .as_slice()
                .to_vec()
        }
    };
    let mut kt = vec![0.0; n * n];
    let mut trial = vec![0.0; n];
    let mut r_trial = vec![0.0; n];
    model.static_residual(&x, t, opts.stiffness, &mut k_drive, &mut r);
    let mut norm = l2(&r);
    for it in 1..=opts.max_iterations {
        model.tangent_stiffness(&x, t, opts.stiffness, &mut kt);
        let mut j = DMatrix::from_row_slice(n, n, &kt);
        let rhs = DVector::from_column_slice(&r);
        let dx = match j.clone().lu().solve(&rhs) {
            Some(dx) => dx,
            None => {
                // A member momentarily held by nothing (all its contacts
                // open): a touch of stiffness keeps the step finite.
                let scale = (0..n).map(|i| j[(i, i)].abs()).fold(0.0, f64::max) * 1e-9;
                for i in 0..n {
                    j[(i, i)] += scale;
                }
                j.lu().solve(&rhs).ok_or(ModelError::SingularStiffness)?
            }
        };
        let mut alpha = 1.0;
        loop {
            for i in 0..n {
                trial[i] = x[i] + alpha * dx[i];
            }
            model.static_residual(&trial, t, opts.stiffness, &mut k_drive, &mut r_trial);
            let tn = l2(&r_trial);
            if tn <= (1.0 - 1e-4 * alpha) * norm || alpha < 1e-3 {
                norm = tn;
                break;
            }
            alpha *= 0.5;
        }
        std::mem::swap(&mut x, &mut trial);
        std::mem::swap(&mut r, &mut r_trial);
        let step = dx.amax() * alpha;
        let rmax = r.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        if step < opts.displacement_tol_m && rmax < opts.residual_tol_n {
            return Ok(StaticSolution {
                t,
                x,
                iterations: it,
                residual_n: rmax,
                smoothed_fallback: false,
            });
        }
    }
    Err(ModelError::StaticNotConverged {
        iterations: opts.max_iterations,
        residual_n: r.iter().fold(0.0f64, |a, v| a.max(v.abs())),
    })
}

fn l2(v: &[f64]) -> f64 {
    v.iter().map(|a| a * a).sum::<f64>().sqrt()
}
