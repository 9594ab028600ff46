//! Modal analysis of the linearised system (every bearing in contact, every
//! mesh at its mean stiffness) and the modal damping matrix built from it.

use super::GearboxModel;
use nalgebra::{DMatrix, SymmetricEigen};
use serde::Serialize;

/// Type of a vibration mode (Lin & Parker's classification).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ModeKind {
    /// Central members rotate only; planets move alike.
    Rotational,
    /// Central members translate only.
    Translational,
    /// Central members do not move (only with four or more planets).
    Planet,
}

impl ModeKind {
    pub fn as_str(self) -> &'static str {
        match self {
            ModeKind::Rotational => "rotational",
            ModeKind::Translational => "translational",
            ModeKind::Planet => "planet",
        }
    }
}

/// Natural frequencies (ascending) and mass-normalised mode shapes
/// (`U^T M U = I`, one column per mode).
#[derive(Debug, Clone, Default)]
pub struct Modes {
    pub omegas_rad_per_s: Vec<f64>,
    pub shapes: DMatrix<f64>,
    pub kinds: Vec<ModeKind>,
}

impl Modes {
    pub fn frequencies_hz(&self) -> impl Iterator<Item = f64> + '_ {
        self.omegas_rad_per_s.iter().map(|w| w / std::f64::consts::TAU)
    }

    /// `M^-1 C` with `C = M U diag(2 xi w) U^T M`, i.e. `U diag(2 xi w) U^T M`,
    /// dense row-major; empty when `xi == 0`.
    pub fn damping_over_mass(&self, xi: f64, mass: &[f64]) -> Vec<f64> {
        if xi == 0.0 {
            return Vec::new();
        }
        let n = mass.len();
        let u = &self.shapes;
        let mut out = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                let mut s = 0.0;
                for (m, w) in self.omegas_rad_per_s.iter().enumerate() {
                    s += u[(i, m)] * 2.0 * xi * w * u[(j, m)];
                }
                out[i * n + j] = s * mass[j];
            }
        }
        out
    }
}

/// Solves `K u = w^2 M u` for the linear system of `model`.
pub fn analyse(model: &GearboxModel) -> Modes {
    let n = model.dofs();
    let k = model.linear_stiffness();
    let m = model.mass_diag();
    let inv_sqrt: Vec<f64> = m.iter().map(|mi| 1.0 / mi.sqrt()).collect();
    // Symmetric form M^-1/2 K M^-1/2.
    let a = DMatrix::from_fn(n, n, |i, j| {
        0.5 * (k[i * n + j] + k[j * n + i]) * inv_sqrt[i] * inv_sqrt[j]
    });
    let eig = SymmetricEigen::new(a);
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let layout = model.layout();
    let mut omegas = Vec::with_capacity(n);
    let mut shapes = DMatrix::zeros(n, n);
    let mut kinds = Vec::with_capacity(n);
    for (col, &idx) in order.iter().enumerate() {
        omegas.push(eig.eigenvalues[idx].max(0.0).sqrt());
        for i in 0..n {
            shapes[(i, col)] = eig.eigenvectors[(i, idx)] * inv_sqrt[i];
        }
        // Kinetic-energy shares of the central translations and rotations.
        let (mut trans, mut rot, mut total) = (0.0, 0.0, 0.0);
        for i in 0..n {
            let e = m[i] * shapes[(i, col)].powi(2);
            total += e;
            if i < 9 {
                if layout.is_rotation(i) {
                    rot += e;
                } else {
                    trans += e;
                }
            }
        }
        kinds.push(if trans + rot < 1e-9 * total {
            ModeKind::Planet
        } else if rot > trans {
            ModeKind::Rotational
        } else {
            ModeKind::Translational
        });
    }
    Modes {
        omegas_rad_per_s: omegas,
        shapes,
        kinds,
    }
}

/// The largest natural frequency of the stiffest regime the model can be
/// in: every drive flank at its higher stiffness level, every back flank
/// and every clearance bearing in contact. Adding stiffness never lowers an
/// eigenvalue of `K u = w^2 M u`, so this bounds the frequencies of every
/// regime (damping is light and ignored).
pub fn stiffest_omega_rad_per_s(model: &GearboxModel) -> f64 {
    let n = model.dofs();
    let mut k = model.linear_stiffness();
    for mesh in &model.elements().meshes {
        let kd = mesh.k_one_pair.max(mesh.k_two_pair).max(mesh.mean_stiffness_n_per_m);
        let extra = kd - mesh.mean_stiffness_n_per_m;
        for a in 0..6 {
            for b in 0..6 {
                k[mesh.dofs[a] * n + mesh.dofs[b]] += extra * mesh.grad_drive[a] * mesh.grad_drive[b]
                    + mesh.mean_stiffness_n_per_m * mesh.grad_back[a] * mesh.grad_back[b];
            }
        }
    }
    let m = model.mass_diag();
    let inv_sqrt: Vec<f64> = m.iter().map(|mi| 1.0 / mi.sqrt()).collect();
    let a = DMatrix::from_fn(n, n, |i, j| {
        0.5 * (k[i * n + j] + k[j * n + i]) * inv_sqrt[i] * inv_sqrt[j]
    });
    let top = SymmetricEigen::new(a).eigenvalues.iter().cloned().fold(0.0, f64::max);
    top.sqrt()
}
