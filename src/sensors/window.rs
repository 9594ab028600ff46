//! The transmission-path weight of a planet's meshes at a housing sensor as
//! a function of the planet's angular distance from it (McFadden & Smith
//! 1985; Inalpolat & Kahraman 2009): largest when the planet is under the
//! sensor, falling off as it moves away.

use super::settings::WindowShape;
use std::f64::consts::{PI, TAU};

/// A window of given shape and width, evaluated on the angle between a
/// planet and the sensor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Window {
    shape: WindowShape,
    width_rad: f64,
    /// Gaussian: `4 ln 2 / w^2`.
    gauss_rate: f64,
}

impl Window {
    /// `width_rad`: full width (Hann: at zero; Gaussian: at half maximum), > 0.
    pub fn new(shape: WindowShape, width_rad: f64) -> Self {
        Window {
            shape,
            width_rad,
            gauss_rate: 4.0 * std::f64::consts::LN_2 / (width_rad * width_rad),
        }
    }

    pub fn is_hann(&self) -> bool {
        self.shape == WindowShape::Hann
    }

    pub fn width_rad(&self) -> f64 {
        self.width_rad
    }

    /// Weight in [0, 1] at angular distance `d` (rad, any value: wrapped to
    /// `(-pi, pi]`, so the window is periodic in the planet's angle).
    #[inline]
    pub fn weight(&self, d: f64) -> f64 {
        self.weight_wrapped(wrap(d))
    }

    /// [`weight`](Self::weight) for `d` already in `(-pi, pi]`.
    #[inline]
    pub fn weight_wrapped(&self, d: f64) -> f64 {
        match self.shape {
            WindowShape::Hann => {
                if 2.0 * d.abs() >= self.width_rad {
                    0.0
                } else {
                    let c = (PI * d / self.width_rad).cos();
                    c * c
                }
            }
            WindowShape::Gaussian => (-self.gauss_rate * d * d).exp(),
        }
    }
}

/// `d` wrapped to `(-pi, pi]`.
#[inline]
pub fn wrap(d: f64) -> f64 {
    let w = (d + PI).rem_euclid(TAU) - PI;
    if w == -PI {
        PI
    } else {
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hann_and_gaussian_have_their_widths() {
        let h = Window::new(WindowShape::Hann, 1.0);
        assert_eq!(h.weight(0.0), 1.0);
        assert!((h.weight(0.25) - 0.5).abs() < 1e-12, "half at a quarter width");
        assert_eq!(h.weight(0.5), 0.0);
        assert_eq!(h.weight(-0.7), 0.0);
        assert!((h.weight(TAU + 0.25) - 0.5).abs() < 1e-12, "periodic");
        let g = Window::new(WindowShape::Gaussian, 1.0);
        assert!((g.weight(0.5) - 0.5).abs() < 1e-12, "half maximum at half the width");
        assert!((g.weight(-0.5) - 0.5).abs() < 1e-12);
        assert!((wrap(3.0 * PI) - PI).abs() < 1e-12 && (wrap(-0.5 * PI) + 0.5 * PI).abs() < 1e-15);
    }
}
