//! The candidate sweeps an information-driven policy chooses among (paper, Fig. 7).
//!
//! The paper's set: one sweep aimed at each face of the best estimate, starting from a
//! standoff outside the face and moving along its inward normal. Configurable additions:
//! offsets along the face and other approach angles. On a table, a candidate whose aim
//! point lies off it is discarded, and its start and end are clipped to it (a start off the
//! table moves in along the sweep: a shorter standoff); the policy also discards those
//! likely to start inside the object ([`InfoPolicy`](super::InfoPolicy)).

use serde::{Deserialize, Serialize};

use crate::error::{check_finite, DdafsError, Result};
use crate::geometry::{Bounds, ConvexPolygon, Face, Sweep};
use crate::math::{Point2, Pose2, Real, Vector2};

/// How the candidate set is built around an estimate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CandidateSet {
    /// Distance of a sweep's start outside the aimed face, metres.
    pub standoff: Real,
    /// How far past the face the sweep runs, metres.
    pub depth: Real,
    /// Aim points along each face, as fractions of its length from its midpoint
    /// (0 is the midpoint; ±0.5 the vertices). The paper's set is `[0]`.
    pub offsets: Vec<Real>,
    /// Approach angles, radians, measured from the face's inward normal. The paper's set
    /// is `[0]`.
    pub angles: Vec<Real>,
}

/// One candidate sweep and what it aims at.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Candidate {
    /// The sweep.
    pub sweep: Sweep,
    /// Index of the estimate's face it aims at.
    pub face: usize,
    /// Its aim along the face (fraction of the face length from the midpoint).
    pub offset: Real,
    /// Its approach angle from the inward normal, radians.
    pub angle: Real,
}

impl CandidateSet {
    /// The paper's set (Fig. 7): each face's midpoint along its inward normal.
    pub fn paper(standoff: Real, depth: Real) -> Self {
        Self {
            standoff,
            depth,
            offsets: vec![0.0],
            angles: vec![0.0],
        }
    }

    /// Checks the fields: positive standoff and depth, offsets within ±0.5, angles
    /// within ±80°, and at least one of each.
    pub fn validate(&self) -> Result<()> {
        crate::error::check_positive("standoff", self.standoff)?;
        crate::error::check_positive("depth", self.depth)?;
        let bad = |name: &'static str, reason: String| DdafsError::InvalidArgument { name, reason };
        if self.offsets.is_empty() || self.angles.is_empty() {
            return Err(bad(
                "candidates",
                "need at least one offset and one angle".into(),
            ));
        }
        for (name, n) in [
            ("offsets (length)", self.offsets.len()),
            ("angles (length)", self.angles.len()),
        ] {
            crate::limits::check_limit(
                name,
                n as f64,
                "MAX_CANDIDATE_OFFSETS",
                crate::limits::MAX_CANDIDATE_OFFSETS,
            )?;
        }
        for &o in &self.offsets {
            check_finite("offsets", o)?;
            if o.abs() > 0.5 {
                return Err(bad("offsets", format!("{o} is outside [-0.5, 0.5]")));
            }
        }
        for &a in &self.angles {
            check_finite("angles", a)?;
            if a.abs() > 80f64.to_radians() {
                return Err(bad(
                    "angles",
                    format!("{:.1}° is outside ±80°", a.to_degrees()),
                ));
            }
        }
        Ok(())
    }

    /// The candidates around `estimate` for `shape` and a tip of radius `radius`. With a
    /// `table`, candidates aimed off it are dropped, and starts and ends are clipped to it.
    pub fn generate(
        &self,
        shape: &ConvexPolygon,
        estimate: &Pose2,
        radius: Real,
        table: Option<&Bounds>,
    ) -> Result<Vec<Candidate>> {
        self.validate()?;
        let mut out = Vec::new();
        for (k, f) in shape.faces().iter().enumerate() {
            for &o in &self.offsets {
                for &a in &self.angles {
                    let (aim, mut start, mut end) =
                        face_approach(estimate, f, o, a, self.standoff, self.depth, radius);
                    if let Some(t) = table {
                        if !t.contains(&aim) {
                            continue;
                        }
                        // A start off the table moves in along the sweep to its edge (a
                        // shorter standoff); the end stops at the edge.
                        if !t.contains(&start) {
                            start = clip_to(t, aim, start);
                        }
                        end = clip_to(t, start, end);
                    }
                    if (end - start).norm() <= radius {
                        continue;
                    }
                    out.push(Candidate {
                        sweep: Sweep::new(start, end, radius)?,
                        face: k,
                        offset: o,
                        angle: a,
                    });
                }
            }
        }
        Ok(out)
    }
}

/// The approach to face `f` of the object at `estimate`: the aim point at `offset` of the
/// face's length from its midpoint, and a sweep through it along the inward normal turned by
/// `angle`, from `standoff` (plus the tip `radius`) outside the face to `depth` past it.
/// Returns (aim, start, end).
pub(crate) fn face_approach(
    estimate: &Pose2,
    f: &Face,
    offset: Real,
    angle: Real,
    standoff: Real,
    depth: Real,
    radius: Real,
) -> (Point2, Point2, Point2) {
    let (s, c) = estimate.yaw.sin_cos();
    let rot = |v: Vector2| Vector2::new(c * v.x - s * v.y, s * v.x + c * v.y);
    let n = rot(f.normal);
    let dir = rot(f.direction);
    let mid = estimate.transform_point(&nalgebra::center(&f.a, &f.b));
    let aim = mid + dir * (offset * f.length);
    let (sa, ca) = angle.sin_cos();
    let inward = -n * ca + dir * sa;
    let start = aim - inward * ((standoff + radius) / ca);
    let end = aim + inward * depth;
    (aim, start, end)
}

/// The segment from `a` (inside `t`) towards `b`, cut where it leaves `t`.
fn clip_to(t: &Bounds, a: Point2, b: Point2) -> Point2 {
    let d = b - a;
    let mut s: Real = 1.0;
    let lim = |p: Real, dp: Real, lo: Real, hi: Real| -> Real {
        if dp > 0.0 {
            (hi - p) / dp
        } else if dp < 0.0 {
            (lo - p) / dp
        } else {
            Real::INFINITY
        }
    };
    s = s.min(lim(a.x, d.x, t.x_min(), t.x_max()));
    s = s.min(lim(a.y, d.y, t.y_min(), t.y_max()));
    a + d * s.max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_set_matches_the_open_loop_faces() {
        let shape = ConvexPolygon::rectangle(0.2, 0.1).unwrap();
        let est = Pose2::new(0.5, 0.5, 0.0).unwrap();
        let set = CandidateSet::paper(0.1, 0.2);
        let c = set.generate(&shape, &est, 0.01, None).unwrap();
        assert_eq!(c.len(), 4);
        let ol = crate::planning::OpenLoopPolicy::new(0.1, 0.2);
        let first = ol.plan(&shape, &est, 0.01).unwrap();
        assert!((c[0].sweep.start() - first.start()).norm() < 1e-12);
        assert!((c[0].sweep.end() - first.end()).norm() < 1e-12);
    }

    #[test]
    fn offsets_angles_and_the_table() {
        let shape = ConvexPolygon::rectangle(0.2, 0.1).unwrap();
        let est = Pose2::new(0.5, 0.5, 0.0).unwrap();
        let set = CandidateSet {
            standoff: 0.1,
            depth: 0.2,
            offsets: vec![-0.25, 0.0, 0.25],
            angles: vec![-0.5, 0.0, 0.5],
        };
        let all = set.generate(&shape, &est, 0.01, None).unwrap();
        assert_eq!(all.len(), 36);
        // Every candidate aims at its face: the aim point lies on the estimate's face.
        for c in &all {
            let d = c.sweep.direction();
            let f = shape.faces()[c.face];
            // The sweep crosses the face line at the aimed offset.
            let a = f.a + (f.b - f.a) * (0.5 + c.offset) - Point2::new(0.0, 0.0);
            let aim = Point2::new(0.5 + a.x, 0.5 + a.y);
            let w = aim - c.sweep.start();
            let cross = w.x * d.y - w.y * d.x;
            assert!(cross.abs() < 1e-12, "{c:?}");
        }
        // On a table that ends just right of the object, the +x face's starts move in to
        // the edge; ends are clipped.
        let t = Bounds::new(0.0, 0.0, 0.65, 1.0).unwrap();
        let on = set.generate(&shape, &est, 0.01, Some(&t)).unwrap();
        assert_eq!(on.len(), all.len());
        assert!(on
            .iter()
            .all(|c| t.contains(&c.sweep.start()) && c.sweep.end().x <= 0.65 + 1e-12));
        for c in on.iter().filter(|c| c.face == 1 && c.angle == 0.0) {
            assert!((c.sweep.start().x - 0.65).abs() < 1e-12, "{c:?}");
        }
        // A table that ends at the object's +x face: aims off it are dropped.
        let t = Bounds::new(0.0, 0.0, 0.59, 1.0).unwrap();
        let on = set.generate(&shape, &est, 0.01, Some(&t)).unwrap();
        assert!(on.iter().all(|c| c.face != 1));
        assert!(on.len() < all.len());
        let bad = CandidateSet {
            offsets: vec![0.7],
            ..set.clone()
        };
        assert!(matches!(
            bad.generate(&shape, &est, 0.01, None),
            Err(crate::DdafsError::InvalidArgument {
                name: "offsets",
                ..
            })
        ));
        let bad = CandidateSet {
            angles: vec![],
            ..set
        };
        assert!(matches!(
            bad.validate(),
            Err(crate::DdafsError::InvalidArgument {
                name: "candidates",
                ..
            })
        ));
    }
}
