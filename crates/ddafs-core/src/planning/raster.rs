//! S1's raster: a boustrophedon over the search region (paper, V-C.3).

use crate::error::{check_positive, Result};
use crate::geometry::{Bounds, Sweep};
use crate::math::{Point2, Real};

/// The paper's spanning movement: columns along y, stepped along x by `pitch` (the grid's
/// node spacing, below the object's short side), swept up and down in turn, with the short
/// steps between columns swept too. Each leg is one guarded sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct RasterPolicy {
    waypoints: Vec<Point2>,
    next: usize,
    /// Where the current leg resumes, if it was cut short ([`RasterPolicy::resume_from`]).
    resume: Option<Point2>,
}

impl RasterPolicy {
    /// The raster over `region` with column pitch `pitch`; the first column sits half a
    /// pitch inside the region's lower-x edge.
    pub fn new(region: Bounds, pitch: Real) -> Result<Self> {
        check_positive("pitch", pitch)?;
        crate::limits::check_limit(
            &format!("pitch {pitch} (raster columns)"),
            (region.width() / pitch).ceil(),
            "MAX_RASTER_COLUMNS",
            crate::limits::MAX_RASTER_COLUMNS,
        )?;
        let columns = ((region.width() / pitch).ceil() as usize).max(1);
        let step = region.width() / columns as Real;
        let mut waypoints = Vec::with_capacity(2 * columns);
        for k in 0..columns {
            let x = region.x_min() + (k as Real + 0.5) * step;
            let (a, b) = if k % 2 == 0 {
                (region.y_min(), region.y_max())
            } else {
                (region.y_max(), region.y_min())
            };
            waypoints.push(Point2::new(x, a));
            waypoints.push(Point2::new(x, b));
        }
        Ok(Self {
            waypoints,
            next: 0,
            resume: None,
        })
    }

    /// The legs' end points, in order.
    pub fn waypoints(&self) -> &[Point2] {
        &self.waypoints
    }

    /// The next leg, or `None` when the raster is complete. A leg cut short starts where
    /// it resumes ([`resume_from`](Self::resume_from)).
    pub fn peek(&self, radius: Real) -> Option<Sweep> {
        let a = *self.waypoints.get(self.next)?;
        let b = *self.waypoints.get(self.next + 1)?;
        Sweep::new(self.resume.unwrap_or(a), b, radius).ok()
    }

    /// Marks the current leg as executed.
    pub fn advance(&mut self) {
        self.next += 1;
        self.resume = None;
    }

    /// The current leg was swept up to `p` (on the leg, e.g. after a stop found to be a
    /// transient): the next sweep runs from `p` to the leg's end. A `p` at the leg's end (or
    /// past it) completes the leg.
    pub fn resume_from(&mut self, p: Point2) {
        let (Some(&a), Some(&b)) = (
            self.waypoints.get(self.next),
            self.waypoints.get(self.next + 1),
        ) else {
            return;
        };
        let leg = b - a;
        let len = leg.norm();
        if len == 0.0 || (p - a).dot(&leg) / len >= len - 1e-9 {
            self.advance();
        } else {
            self.resume = Some(p);
        }
    }

    /// Number of legs in the whole raster.
    pub fn legs(&self) -> usize {
        self.waypoints.len().saturating_sub(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn covers_the_region_in_columns() {
        let b = Bounds::new(0.0, 0.0, 1.0, 1.0).unwrap();
        let mut p = RasterPolicy::new(b, 0.148).unwrap();
        assert_eq!(p.legs(), 2 * 7 - 1);
        let first = p.peek(0.01).unwrap();
        assert!((first.start().x - 1.0 / 14.0).abs() < 1e-12);
        assert_eq!(first.start().y, 0.0);
        assert_eq!(first.end().y, 1.0);
        p.advance();
        let step = p.peek(0.01).unwrap();
        assert_eq!(step.start().y, 1.0);
        assert!((step.end().x - step.start().x - 1.0 / 7.0).abs() < 1e-12);
        for _ in 0..p.legs() {
            p.advance();
        }
        assert!(p.peek(0.01).is_none());
        // A leg cut short resumes where it was cut, and a resume at its end completes it.
        let mut p = RasterPolicy::new(b, 0.148).unwrap();
        p.resume_from(Point2::new(1.0 / 14.0, 0.4));
        let resumed = p.peek(0.01).unwrap();
        assert_eq!(resumed.start().y, 0.4);
        assert_eq!(resumed.end().y, 1.0);
        p.resume_from(Point2::new(1.0 / 14.0, 1.0));
        assert_eq!(p.peek(0.01).unwrap().start().y, 1.0);
        assert!(matches!(
            RasterPolicy::new(b, 0.0),
            Err(crate::DdafsError::NonPositive { name: "pitch", .. })
        ));
    }
}
