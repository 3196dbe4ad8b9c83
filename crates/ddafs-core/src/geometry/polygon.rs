//! Convex polygons: the object model of subtask S2 (and, through its bounding circle, of S1).

use std::f64::consts::TAU;

use parry2d_f64::shape as pshape;

use crate::error::{check_positive, DdafsError, Result};
use crate::math::{cross, Point2, Real, Vector2};

/// One face (edge) of a convex polygon, in the object frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Face {
    /// First vertex (counter-clockwise order).
    pub a: Point2,
    /// Second vertex.
    pub b: Point2,
    /// Unit direction from `a` to `b`.
    pub direction: Vector2,
    /// Length of the face.
    pub length: Real,
    /// Unit outward normal.
    pub normal: Vector2,
    /// Angle of the outward normal, `atan2(normal.y, normal.x)`.
    pub normal_angle: Real,
    /// The exterior angle at the face's end vertex `b`: the turn from this face's normal to
    /// the next face's, in `(0, π)`. A sphere touching that vertex sees normals in between.
    pub exterior: Real,
}

/// A simple convex polygon of positive area, given in its own (object) frame.
///
/// The frame's origin is the reference point whose table-frame pose the estimators
/// track; it need not be the centroid. Vertices are stored counter-clockwise.
#[derive(Clone, Debug)]
pub struct ConvexPolygon {
    vertices: Vec<Point2>,
    faces: Vec<Face>,
    bounding_radius: Real,
    area: Real,
    centroid: Point2,
    short_side: Real,
    symmetry: u32,
    centrally_symmetric: bool,
    parry: pshape::ConvexPolygon,
}

impl PartialEq for ConvexPolygon {
    fn eq(&self, other: &Self) -> bool {
        self.vertices == other.vertices
    }
}

impl ConvexPolygon {
    /// Builds a polygon from its vertices, in either winding; they are stored counter-clockwise.
    ///
    /// Collinear middle vertices are dropped. Errors: fewer than three vertices, a
    /// non-finite coordinate, repeated vertices, zero area, a non-convex or self-intersecting
    /// outline.
    pub fn new(vertices: Vec<Point2>) -> Result<Self> {
        if vertices.len() < 3 {
            return Err(DdafsError::DegeneratePolygon {
                reason: format!("needs at least 3 vertices, got {}", vertices.len()),
            });
        }
        for (i, v) in vertices.iter().enumerate() {
            if !v.x.is_finite() || !v.y.is_finite() {
                return Err(DdafsError::DegeneratePolygon {
                    reason: format!("vertex {i} is not finite: ({}, {})", v.x, v.y),
                });
            }
        }
        let scale = vertices
            .iter()
            .map(|v| v.coords.amax())
            .fold(0.0_f64, f64::max)
            .max(f64::MIN_POSITIVE);
        let signed = signed_area(&vertices);
        if signed.abs() <= 1e-14 * scale * scale {
            return Err(DdafsError::DegeneratePolygon {
                reason: format!("zero area ({signed:e}); the vertices are collinear"),
            });
        }
        let mut vs = vertices;
        if signed < 0.0 {
            vs.reverse();
        }
        // Drop repeated and collinear vertices, reject reflex ones.
        let n = vs.len();
        let eps = 1e-12 * scale * scale;
        let mut kept = Vec::with_capacity(n);
        for i in 0..n {
            let p = vs[(i + n - 1) % n];
            let c = vs[i];
            let q = vs[(i + 1) % n];
            if (q - c).norm() <= 1e-12 * scale {
                return Err(DdafsError::DegeneratePolygon {
                    reason: format!("vertices {i} and {} coincide", (i + 1) % n),
                });
            }
            let z = cross(c.x - p.x, c.y - p.y, q.x - c.x, q.y - c.y);
            if z < -eps {
                return Err(DdafsError::DegeneratePolygon {
                    reason: format!("not convex: reflex turn at vertex {i} ({}, {})", c.x, c.y),
                });
            }
            if z > eps {
                kept.push(c);
            }
        }
        if kept.len() < 3 {
            return Err(DdafsError::DegeneratePolygon {
                reason: "fewer than 3 non-collinear vertices".into(),
            });
        }
        // A simple convex outline turns exactly once.
        let m = kept.len();
        let mut turning = 0.0;
        for i in 0..m {
            let p = kept[(i + m - 1) % m];
            let c = kept[i];
            let q = kept[(i + 1) % m];
            let u = c - p;
            let w = q - c;
            turning += cross(u.x, u.y, w.x, w.y).atan2(u.dot(&w));
        }
        if (turning - TAU).abs() > 1e-6 {
            return Err(DdafsError::DegeneratePolygon {
                reason: format!(
                    "self-intersecting outline (total turning {turning:.6} rad, expected 2π)"
                ),
            });
        }
        Ok(Self::from_ccw(kept))
    }

    /// The rectangle of the paper: centred at the origin, side `length` along local x and
    /// `width` along local y. Faces in order: −y, +x, +y, −x.
    pub fn rectangle(length: Real, width: Real) -> Result<Self> {
        let l = 0.5 * check_positive("length", length)?;
        let w = 0.5 * check_positive("width", width)?;
        Ok(Self::from_ccw(vec![
            Point2::new(-l, -w),
            Point2::new(l, -w),
            Point2::new(l, w),
            Point2::new(-l, w),
        ]))
    }

    fn from_ccw(vertices: Vec<Point2>) -> Self {
        let n = vertices.len();
        let faces: Vec<Face> = (0..n)
            .map(|i| {
                let a = vertices[i];
                let b = vertices[(i + 1) % n];
                let d = b - a;
                let length = d.norm();
                let direction = d / length;
                let normal = Vector2::new(direction.y, -direction.x);
                Face {
                    a,
                    b,
                    direction,
                    length,
                    normal,
                    normal_angle: normal.y.atan2(normal.x),
                    exterior: 0.0,
                }
            })
            .collect();
        let mut faces = faces;
        for i in 0..n {
            let next = faces[(i + 1) % n].normal_angle;
            faces[i].exterior = crate::math::wrap_positive(next - faces[i].normal_angle, TAU);
        }
        let area = signed_area(&vertices);
        let centroid = centroid(&vertices, area);
        let bounding_radius = vertices.iter().map(|v| v.coords.norm()).fold(0.0, f64::max);
        let short_side = faces
            .iter()
            .map(|f| {
                vertices
                    .iter()
                    .map(|v| (f.a - v).dot(&f.normal))
                    .fold(0.0, f64::max)
            })
            .fold(f64::INFINITY, f64::min);
        let scale = bounding_radius.max(f64::MIN_POSITIVE);
        let symmetry = rotational_symmetry(&vertices, Point2::origin(), scale);
        let centrally_symmetric = n.is_multiple_of(2)
            && rotational_symmetry(&vertices, centroid, scale).is_multiple_of(2);
        let parry = pshape::ConvexPolygon::from_convex_polyline_unmodified(vertices.clone())
            .expect("a validated convex polygon has at least three vertices");
        Self {
            vertices,
            faces,
            bounding_radius,
            area,
            centroid,
            short_side,
            symmetry,
            centrally_symmetric,
            parry,
        }
    }

    /// Vertices in counter-clockwise order, object frame.
    pub fn vertices(&self) -> &[Point2] {
        &self.vertices
    }

    /// Faces in counter-clockwise order, face `i` running from vertex `i` to vertex `i + 1`.
    pub fn faces(&self) -> &[Face] {
        &self.faces
    }

    /// Bounding-circle radius ρ: the largest distance of a vertex from the origin.
    pub fn bounding_radius(&self) -> Real {
        self.bounding_radius
    }

    /// Area, in square metres.
    pub fn area(&self) -> Real {
        self.area
    }

    /// Centroid (centre of area), object frame.
    pub fn centroid(&self) -> Point2 {
        self.centroid
    }

    /// The polygon's minimum width: the smallest distance between a face's line and the
    /// farthest vertex. For a rectangle, its short side.
    pub fn short_side(&self) -> Real {
        self.short_side
    }

    /// Order of rotational symmetry about the origin: the largest `k` such that rotating
    /// by `2π / k` maps the polygon onto itself (rectangle 2, square 4, generic 1).
    /// Yaw estimates are taken modulo `2π / k`.
    pub fn symmetry(&self) -> u32 {
        self.symmetry
    }

    /// The yaw period `2π / symmetry()`.
    pub fn yaw_period(&self) -> Real {
        TAU / self.symmetry as Real
    }

    /// Whether the polygon is point-symmetric about its centroid.
    pub fn is_centrally_symmetric(&self) -> bool {
        self.centrally_symmetric
    }

    /// The parry shape of the polygon, for parry's distance, intersection and cast queries.
    pub fn parry(&self) -> &pshape::ConvexPolygon {
        &self.parry
    }

    /// Largest extent of the polygon along the unit direction `(c, s)` (its support value).
    pub fn support(&self, c: Real, s: Real) -> Real {
        self.vertices
            .iter()
            .map(|v| v.x * c + v.y * s)
            .fold(f64::NEG_INFINITY, f64::max)
    }
}

/// Signed distance from the object-frame point `(x, y)` to the convex polygon with these
/// faces: the distance to its boundary outside, minus the depth inside. Outside, the nearest
/// boundary point lies on a face the point sees (h > 0), so only those are measured.
#[inline]
pub(crate) fn signed_distance_to_faces(faces: &[Face], x: Real, y: Real) -> Real {
    let mut max_h = Real::NEG_INFINITY;
    let mut min_d2 = Real::INFINITY;
    for f in faces {
        let wx = x - f.a.x;
        let wy = y - f.a.y;
        let h = wx * f.normal.x + wy * f.normal.y;
        max_h = max_h.max(h);
        if h > 0.0 {
            let t = (wx * f.direction.x + wy * f.direction.y).clamp(0.0, f.length);
            let ex = wx - t * f.direction.x;
            let ey = wy - t * f.direction.y;
            min_d2 = min_d2.min(ex * ex + ey * ey);
        }
    }
    if max_h <= 0.0 {
        max_h
    } else {
        min_d2.sqrt()
    }
}

/// Shoelace signed area (positive for counter-clockwise).
pub(crate) fn signed_area(vs: &[Point2]) -> Real {
    let n = vs.len();
    let mut s = 0.0;
    for i in 0..n {
        let a = vs[i];
        let b = vs[(i + 1) % n];
        s += a.x * b.y - a.y * b.x;
    }
    0.5 * s
}

fn centroid(vs: &[Point2], area: Real) -> Point2 {
    let n = vs.len();
    let (mut cx, mut cy) = (0.0, 0.0);
    for i in 0..n {
        let a = vs[i];
        let b = vs[(i + 1) % n];
        let z = a.x * b.y - a.y * b.x;
        cx += (a.x + b.x) * z;
        cy += (a.y + b.y) * z;
    }
    Point2::new(cx / (6.0 * area), cy / (6.0 * area))
}

fn rotational_symmetry(vs: &[Point2], center: Point2, scale: Real) -> u32 {
    let n = vs.len();
    for k in (2..=n).rev() {
        if !n.is_multiple_of(k) {
            continue;
        }
        let (s, c) = (TAU / k as Real).sin_cos();
        let shift = n / k;
        let ok = (0..n).all(|i| {
            let v = vs[i] - center;
            let r = Vector2::new(c * v.x - s * v.y, s * v.x + c * v.y);
            (center + r - vs[(i + shift) % n]).norm() <= 1e-9 * scale
        });
        if ok {
            return k as u32;
        }
    }
    1
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(x: f64, y: f64) -> Point2 {
        Point2::new(x, y)
    }

    #[test]
    fn signed_distance_outside_inside_and_beyond_a_corner() {
        let sd = |r: &ConvexPolygon, q: Point2| signed_distance_to_faces(r.faces(), q.x, q.y);
        let r = ConvexPolygon::rectangle(0.2, 0.1).unwrap();
        assert!((sd(&r, Point2::new(0.13, 0.0)) - 0.03).abs() < 1e-12);
        assert!((sd(&r, Point2::new(0.0, 0.01)) + 0.04).abs() < 1e-12);
        assert!((sd(&r, Point2::new(0.13, 0.09)) - 0.05).abs() < 1e-12);
        assert_eq!(sd(&r, Point2::new(0.1, 0.0)), 0.0);
    }

    #[test]
    fn rectangle_properties() {
        let r = ConvexPolygon::rectangle(0.25, 0.15).unwrap();
        assert!((r.area() - 0.0375).abs() < 1e-15);
        assert!((r.bounding_radius() - 0.125f64.hypot(0.075)).abs() < 1e-15);
        assert!((r.short_side() - 0.15).abs() < 1e-15);
        assert_eq!(r.symmetry(), 2);
        assert!(r.is_centrally_symmetric());
        assert_eq!(r.faces().len(), 4);
        assert!((r.faces()[0].normal - Vector2::new(0.0, -1.0)).norm() < 1e-15);
        assert!((r.faces()[1].normal - Vector2::new(1.0, 0.0)).norm() < 1e-15);
        let sq = ConvexPolygon::rectangle(0.1, 0.1).unwrap();
        assert_eq!(sq.symmetry(), 4);
    }

    #[test]
    fn winding_and_collinear_vertices() {
        let cw = vec![p(0.0, 0.0), p(0.0, 1.0), p(1.0, 1.0), p(1.0, 0.0)];
        let poly = ConvexPolygon::new(cw).unwrap();
        assert!(poly.area() > 0.0);
        let with_mid = vec![p(0.0, 0.0), p(0.5, 0.0), p(1.0, 0.0), p(0.0, 1.0)];
        let tri = ConvexPolygon::new(with_mid).unwrap();
        assert_eq!(tri.vertices().len(), 3);
        assert_eq!(tri.symmetry(), 1);
        assert!(!tri.is_centrally_symmetric());
    }

    #[test]
    fn rejects_bad_polygons() {
        assert!(matches!(
            ConvexPolygon::new(vec![p(0.0, 0.0), p(1.0, 0.0)]),
            Err(crate::DdafsError::DegeneratePolygon { reason, .. })
                if reason.contains("at least 3 vertices")
        ));
        assert!(matches!(
            ConvexPolygon::new(vec![p(0.0, 0.0), p(1.0, 0.0), p(2.0, 0.0)]),
            Err(crate::DdafsError::DegeneratePolygon { reason, .. })
                if reason.contains("collinear")
        ));
        let reflex = vec![
            p(0.0, 0.0),
            p(2.0, 0.0),
            p(1.0, 0.5),
            p(2.0, 2.0),
            p(0.0, 2.0),
        ];
        let e = ConvexPolygon::new(reflex).unwrap_err();
        assert!(e.to_string().contains("not convex"), "{e}");
        let star: Vec<Point2> = (0..5)
            .map(|i| {
                let a = i as f64 * 2.0 * TAU / 5.0;
                p(a.cos(), a.sin())
            })
            .collect();
        assert!(matches!(
            ConvexPolygon::new(star),
            Err(crate::DdafsError::DegeneratePolygon { reason, .. })
                if reason.contains("self-intersecting")
        ));
        assert!(matches!(
            ConvexPolygon::new(vec![p(0.0, 0.0), p(f64::NAN, 0.0), p(0.0, 1.0)]),
            Err(crate::DdafsError::DegeneratePolygon { reason, .. })
                if reason.contains("vertex 1 is not finite")
        ));
        assert!(matches!(
            ConvexPolygon::rectangle(0.0, 1.0),
            Err(crate::DdafsError::NonPositive { name: "length", .. })
        ));
        assert!(matches!(
            ConvexPolygon::rectangle(1.0, -1.0),
            Err(crate::DdafsError::NonPositive { name: "width", .. })
        ));
    }

    #[test]
    fn off_centre_reference_and_support() {
        let tri = ConvexPolygon::new(vec![p(0.0, 0.0), p(0.3, 0.0), p(0.0, 0.2)]).unwrap();
        assert!((tri.bounding_radius() - 0.3).abs() < 1e-15);
        assert!((tri.centroid() - p(0.1, 0.2 / 3.0)).norm() < 1e-15);
        assert!((tri.support(1.0, 0.0) - 0.3).abs() < 1e-15);
        // Minimum width of a right triangle with legs 0.3, 0.2 is its altitude to the hypotenuse.
        let alt = 0.3 * 0.2 / 0.3f64.hypot(0.2);
        assert!((tri.short_side() - alt).abs() < 1e-12);
        assert_eq!(tri.parry().points().len(), 3);
    }
}
