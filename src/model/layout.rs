//! Layout of the coordinate vector:
//! `[xc, yc, uc, xr, yr, ur, xs, ys, us, zeta_1, eta_1, u_1, ..., zeta_N, eta_N, u_N]`.

/// Index arithmetic for the `3 (N + 3)` degrees of freedom.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    planets: usize,
}

impl Layout {
    pub fn new(planets: usize) -> Self {
        Layout { planets }
    }
    pub fn planets(&self) -> usize {
        self.planets
    }
    /// Number of degrees of freedom, `3 (N + 3)`.
    pub fn dim(&self) -> usize {
        3 * (self.planets + 3)
    }
    pub fn carrier(&self) -> usize {
        0
    }
    pub fn ring(&self) -> usize {
        3
    }
    pub fn sun(&self) -> usize {
        6
    }
    /// First index of planet `j` (0-based): zeta, eta, u follow.
    pub fn planet(&self, j: usize) -> usize {
        9 + 3 * j
    }
    /// Name of coordinate `i`, e.g. `carrier.x`, `planet_2.eta` (planets 1-based).
    pub fn dof_name(&self, i: usize) -> String {
        const CENTRAL: [&str; 3] = ["carrier", "ring", "sun"];
        if i < 9 {
            format!("{}.{}", CENTRAL[i / 3], ["x", "y", "u"][i % 3])
        } else {
            let j = (i - 9) / 3 + 1;
            format!("planet_{j}.{}", ["zeta", "eta", "u"][(i - 9) % 3])
        }
    }
    /// Is coordinate `i` a rotation (`u`)?
    pub fn is_rotation(&self, i: usize) -> bool {
        i % 3 == 2
    }
}
