//! Axis-aligned rectangles in the table frame: the table, or an initial uncertainty region.

use serde::{Deserialize, Serialize};

use crate::error::{DdafsError, Result};
use crate::math::{Point2, Real};

/// An axis-aligned rectangle `[x_min, x_max] × [y_min, y_max]` of positive area.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Bounds {
    x_min: Real,
    y_min: Real,
    x_max: Real,
    y_max: Real,
}

impl Bounds {
    /// Validates and builds the rectangle.
    pub fn new(x_min: Real, y_min: Real, x_max: Real, y_max: Real) -> Result<Self> {
        let err = |reason| DdafsError::InvalidBounds {
            x_min,
            y_min,
            x_max,
            y_max,
            reason,
        };
        if ![x_min, y_min, x_max, y_max].iter().all(|v| v.is_finite()) {
            return Err(err("every bound must be finite"));
        }
        if x_max <= x_min {
            return Err(err("x_max must exceed x_min"));
        }
        if y_max <= y_min {
            return Err(err("y_max must exceed y_min"));
        }
        Ok(Self {
            x_min,
            y_min,
            x_max,
            y_max,
        })
    }

    /// Lower x bound.
    pub fn x_min(&self) -> Real {
        self.x_min
    }
    /// Lower y bound.
    pub fn y_min(&self) -> Real {
        self.y_min
    }
    /// Upper x bound.
    pub fn x_max(&self) -> Real {
        self.x_max
    }
    /// Upper y bound.
    pub fn y_max(&self) -> Real {
        self.y_max
    }
    /// Extent along x.
    pub fn width(&self) -> Real {
        self.x_max - self.x_min
    }
    /// Extent along y.
    pub fn height(&self) -> Real {
        self.y_max - self.y_min
    }
    /// Centre point.
    pub fn center(&self) -> Point2 {
        Point2::new(
            0.5 * (self.x_min + self.x_max),
            0.5 * (self.y_min + self.y_max),
        )
    }
    /// Whether `p` lies in the closed rectangle.
    pub fn contains(&self, p: &Point2) -> bool {
        p.x >= self.x_min && p.x <= self.x_max && p.y >= self.y_min && p.y <= self.y_max
    }
    /// As an array `[x_min, y_min, x_max, y_max]`.
    pub fn to_array(&self) -> [Real; 4] {
        [self.x_min, self.y_min, self.x_max, self.y_max]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validation() {
        let b = Bounds::new(0.0, 0.0, 1.0, 2.0).unwrap();
        assert_eq!(b.width(), 1.0);
        assert_eq!(b.height(), 2.0);
        assert!(b.contains(&Point2::new(0.5, 1.0)));
        assert!(!b.contains(&Point2::new(1.5, 1.0)));
        let e = Bounds::new(1.0, 0.0, 1.0, 1.0).unwrap_err();
        assert!(e.to_string().contains("x_max must exceed x_min"), "{e}");
        assert!(matches!(
            Bounds::new(0.0, f64::NAN, 1.0, 1.0),
            Err(crate::DdafsError::InvalidBounds {
                reason: "every bound must be finite",
                ..
            })
        ));
    }
}
