//! The single 6-DOF stage (issue 12's baseline for the decoupling study): a 6-DOF task
//! whose object part is one mesh subtask, with no planar subtask before it. Its prior spans
//! the whole search region (x and y uniform over it, yaw over the full turn, z, roll and
//! pitch from the subtask's prior or the table top's posterior), and with
//! `explore = "raster"` it sweeps S1's raster until its first contact with the object
//! ([`ExploreRaster`]). [`Localizer3`](crate::task::Localizer3) runs it.

use rand::Rng;

use crate::error::Result;
use crate::geometry::{Bounds, ConvexPolygon, Sweep};
use crate::math::{Pose2, Real};
use crate::planning::RasterPolicy;

/// `n` planar poses drawn uniformly over `region` and the full turn of yaw: three uniforms
/// per pose (x, y, then yaw in `[−π, π)`), pose by pose.
pub(crate) fn region_poses<R: Rng + ?Sized>(region: &Bounds, n: usize, rng: &mut R) -> Vec<Pose2> {
    use std::f64::consts::PI;
    (0..n)
        .map(|_| {
            let x = region.x_min() + region.width() * rng.random::<Real>();
            let y = region.y_min() + region.height() * rng.random::<Real>();
            let yaw = -PI + 2.0 * PI * rng.random::<Real>();
            Pose2 { x, y, yaw }
        })
        .collect()
}

/// The single stage's exploration before its first contact with the object: S1's
/// boustrophedon raster over the search region, its columns the footprint's short side
/// apart (wherever the object lies in the region, a column's swept strip meets it), leg by
/// leg. A leg that touches the plate runs again (lifted by the caller's refit of it).
#[derive(Clone, Debug)]
pub(crate) struct ExploreRaster {
    raster: RasterPolicy,
    /// The plate touches of the current leg.
    plate_touches: usize,
}

impl ExploreRaster {
    /// The raster over `region` for an object of `footprint`. Errors: more columns than
    /// [`MAX_RASTER_COLUMNS`](crate::limits::MAX_RASTER_COLUMNS).
    pub(crate) fn new(region: Bounds, footprint: &ConvexPolygon) -> Result<Self> {
        Ok(Self {
            raster: RasterPolicy::new(region, footprint.short_side())?,
            plate_touches: 0,
        })
    }

    /// The current leg, planar, for a tip of `radius`; `None` once the raster is complete.
    pub(crate) fn leg(&self, radius: Real) -> Option<Sweep> {
        self.raster.peek(radius)
    }

    /// The current leg was swept (free, or blocked at its start): the next one follows.
    pub(crate) fn swept(&mut self) {
        self.raster.advance();
        self.plate_touches = 0;
    }

    /// The current leg touched the plate: it runs again. The leg's plate touches so far.
    pub(crate) fn touched_plate(&mut self) -> usize {
        self.plate_touches += 1;
        self.plate_touches
    }

    /// The raster's legs, all told.
    pub(crate) fn legs(&self) -> usize {
        self.raster.legs()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn region_poses_cover_the_region_and_the_turn() {
        let region = Bounds::new(-0.2, 0.1, 0.3, 0.9).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let p = region_poses(&region, 4000, &mut rng);
        assert_eq!(p.len(), 4000);
        let span = |f: &dyn Fn(&Pose2) -> Real| {
            let lo = p.iter().map(f).fold(Real::INFINITY, Real::min);
            let hi = p.iter().map(f).fold(Real::NEG_INFINITY, Real::max);
            (lo, hi)
        };
        let (x0, x1) = span(&|q| q.x);
        let (y0, y1) = span(&|q| q.y);
        let (a0, a1) = span(&|q| q.yaw);
        assert!(
            (-0.2..-0.19).contains(&x0) && (0.29..=0.3).contains(&x1),
            "{x0} {x1}"
        );
        assert!(
            (0.1..0.11).contains(&y0) && (0.89..=0.9).contains(&y1),
            "{y0} {y1}"
        );
        let pi = std::f64::consts::PI;
        assert!((-pi..-pi + 0.01).contains(&a0) && (pi - 0.01..pi).contains(&a1));
        // Reproducible from the stream.
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        assert_eq!(region_poses(&region, 4000, &mut rng), p);
    }

    #[test]
    fn the_raster_steps_by_the_short_side_and_retries_a_plate_touch() {
        let region = Bounds::new(0.0, 0.0, 0.5, 0.8).unwrap();
        let fp = ConvexPolygon::rectangle(0.16, 0.1).unwrap();
        let mut e = ExploreRaster::new(region, &fp).unwrap();
        // 5 columns 0.1 m apart, 9 legs.
        assert_eq!(e.legs(), 9);
        let first = e.leg(0.01).unwrap();
        assert!((first.start().x - 0.05).abs() < 1e-12 && first.start().y == 0.0);
        assert_eq!(e.touched_plate(), 1);
        assert_eq!(e.touched_plate(), 2);
        assert_eq!(e.leg(0.01).unwrap(), first);
        e.swept();
        let step = e.leg(0.01).unwrap();
        assert_eq!(step.start(), first.end());
        assert_eq!(e.touched_plate(), 1);
        for _ in 0..8 {
            e.swept();
        }
        assert!(e.leg(0.01).is_none());
    }
}
