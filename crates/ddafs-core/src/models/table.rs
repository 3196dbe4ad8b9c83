//! The table's measurement models, for its subtasks (the human subjects' first steps,
//! paper Section III, Table II): a touch of one of its vertical sides ([`EdgeTouch`],
//! observing the table's pose `table_x`, `table_y`, `table_yaw` in the robot frame) and a
//! vertical probe of its top ([`TopProbe`], observing the top's height and tilt, which are
//! the object's `z`, `roll` and `pitch`). Each is one scalar measurement with Gaussian
//! noise, `value = predict(θ) + ε`, for the [`GaussianBelief`](crate::belief::GaussianBelief).

use crate::error::{check_finite, check_positive, Result};
use crate::math::Real;
use crate::task::TableEdge;

/// A scalar measurement of a parameter vector θ: `value = predict(θ) + N(0, sigma²)`.
pub trait ScalarMeasurement {
    /// The noise-free value at `theta`.
    fn predict(&self, theta: &[Real]) -> Real;
    /// What was measured.
    fn value(&self) -> Real;
    /// The noise's standard deviation (positive).
    fn sigma(&self) -> Real;
}

/// A touch of the table's side `edge`: a robot-frame point `(x, y)` that lies on the side
/// (the sensed contact point, `offset = 0`) or at `offset` outside it (the tip's centre at
/// the stop, `offset` its radius). θ = (`table_x`, `table_y`, `table_yaw`): the table frame
/// placed in the robot frame, a point `p` of the robot frame is `q = R(−yaw) (p − t)` in
/// the table's, and the side `y-min` is `q.y = y_min` (the others alike).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EdgeTouch {
    /// Robot-frame x of the point, metres.
    pub x: Real,
    /// Robot-frame y of the point, metres.
    pub y: Real,
    /// The side touched.
    pub edge: TableEdge,
    /// The side's coordinate in the table frame (`x_min` for `x-min`, ...), metres.
    pub coordinate: Real,
    /// How far outside the side the point lies, metres (0: on it).
    pub offset: Real,
    /// The noise of the point across the side, metres.
    pub sigma: Real,
}

impl EdgeTouch {
    /// A touch; errors name a value that is not finite, or a noise that is not positive.
    pub fn new(
        point: [Real; 2],
        edge: TableEdge,
        coordinate: Real,
        offset: Real,
        sigma: Real,
    ) -> Result<Self> {
        check_finite("point", point[0])?;
        check_finite("point", point[1])?;
        check_finite("coordinate", coordinate)?;
        check_finite("offset", offset)?;
        check_positive("sigma", sigma)?;
        Ok(Self {
            x: point[0],
            y: point[1],
            edge,
            coordinate,
            offset,
            sigma,
        })
    }

    /// The side's outward normal in the table frame.
    pub fn outward(&self) -> [Real; 2] {
        edge_outward(self.edge)
    }
}

/// A side's outward normal in the table frame.
pub fn edge_outward(edge: TableEdge) -> [Real; 2] {
    match edge {
        TableEdge::XMin => [-1.0, 0.0],
        TableEdge::XMax => [1.0, 0.0],
        TableEdge::YMin => [0.0, -1.0],
        TableEdge::YMax => [0.0, 1.0],
    }
}

impl ScalarMeasurement for EdgeTouch {
    fn predict(&self, theta: &[Real]) -> Real {
        let (tx, ty, yaw) = (theta[0], theta[1], theta[2]);
        let (s, c) = yaw.sin_cos();
        let (dx, dy) = (self.x - tx, self.y - ty);
        // The point in the table frame, along the side's normal.
        let q = if self.edge.along_x() {
            -s * dx + c * dy
        } else {
            c * dx + s * dy
        };
        let n = self.outward();
        q - (n[0] + n[1]) * self.offset
    }

    fn value(&self) -> Real {
        self.coordinate
    }

    fn sigma(&self) -> Real {
        self.sigma
    }
}

/// A vertical probe of the table top at table-frame `(x, y)` that stopped with the tip's
/// centre at height `z` (`offset` its radius) or touched at height `z` (`offset = 0`).
/// θ = (`z`, `roll`, `pitch`): the top's height at the table's centre `(cx, cy)` and its
/// tilt as the fixed-axis X and Y angles of its normal (REP 103, yaw 0), so that the top is
/// `z(x, y) = z + b (x − cx) + c (y − cy)` with `b = −tan(pitch)`,
/// `c = tan(roll) / cos(pitch)`; a sphere resting on it has its centre `offset √(1 + b² + c²)`
/// above it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TopProbe {
    /// Table-frame x of the probe, metres.
    pub x: Real,
    /// Table-frame y of the probe, metres.
    pub y: Real,
    /// The height measured, metres.
    pub z: Real,
    /// The table's centre, table frame, where θ's height is taken.
    pub centre: [Real; 2],
    /// The tip's radius if `z` is its centre's, else 0.
    pub offset: Real,
    /// The height's noise, metres.
    pub sigma: Real,
}

impl TopProbe {
    /// A probe; errors name a value that is not finite, or a noise that is not positive.
    pub fn new(point: [Real; 3], centre: [Real; 2], offset: Real, sigma: Real) -> Result<Self> {
        for v in point {
            check_finite("point", v)?;
        }
        check_finite("centre", centre[0])?;
        check_finite("centre", centre[1])?;
        check_finite("offset", offset)?;
        check_positive("sigma", sigma)?;
        Ok(Self {
            x: point[0],
            y: point[1],
            z: point[2],
            centre,
            offset,
            sigma,
        })
    }
}

/// The top's slopes `(b, c)` (`z = a + b x + c y`) for its `roll` and `pitch`.
pub fn top_slopes(roll: Real, pitch: Real) -> (Real, Real) {
    (-pitch.tan(), roll.tan() / pitch.cos())
}

impl ScalarMeasurement for TopProbe {
    fn predict(&self, theta: &[Real]) -> Real {
        let (b, c) = top_slopes(theta[1], theta[2]);
        theta[0]
            + b * (self.x - self.centre[0])
            + c * (self.y - self.centre[1])
            + self.offset * (1.0 + b * b + c * c).sqrt()
    }

    fn value(&self) -> Real {
        self.z
    }

    fn sigma(&self) -> Real {
        self.sigma
    }
}

/// A vertical probe of the table top taken in the robot frame, for the joint `table`
/// subtask, whose belief holds θ = (`table_x`, `table_y`, `table_yaw`, `z`, `roll`,
/// `pitch`): the table's pose, then its top. The probe at robot-frame `(x, y)` lands at
/// `q = R(−yaw) ((x, y) − t)` in the table frame (the table frame's heights are the robot
/// frame's), where the top is [`TopProbe`]'s plane. Its prediction therefore depends on the
/// top and, through `q`, on the pose: by the top's slopes, `∂z/∂t = −R(yaw) (b, c)`, which
/// is small on a nearly level top but is carried exactly.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlacedTopProbe {
    /// Robot-frame x of the probe, metres.
    pub x: Real,
    /// Robot-frame y of the probe, metres.
    pub y: Real,
    /// The height measured, metres.
    pub z: Real,
    /// The table's centre, table frame, where θ's height is taken.
    pub centre: [Real; 2],
    /// The tip's radius if `z` is its centre's, else 0.
    pub offset: Real,
    /// The height's noise, metres.
    pub sigma: Real,
}

impl PlacedTopProbe {
    /// A probe at robot-frame `point`; errors name a value that is not finite, or a noise
    /// that is not positive.
    pub fn new(point: [Real; 3], centre: [Real; 2], offset: Real, sigma: Real) -> Result<Self> {
        let p = TopProbe::new(point, centre, offset, sigma)?;
        Ok(Self {
            x: p.x,
            y: p.y,
            z: p.z,
            centre: p.centre,
            offset: p.offset,
            sigma: p.sigma,
        })
    }

    /// The probe in the table frame placed at `pose` (`table_x`, `table_y`, `table_yaw`).
    pub fn in_table_frame(&self, pose: [Real; 3]) -> TopProbe {
        let (s, c) = pose[2].sin_cos();
        let (dx, dy) = (self.x - pose[0], self.y - pose[1]);
        TopProbe {
            x: c * dx + s * dy,
            y: -s * dx + c * dy,
            z: self.z,
            centre: self.centre,
            offset: self.offset,
            sigma: self.sigma,
        }
    }
}

impl ScalarMeasurement for PlacedTopProbe {
    fn predict(&self, theta: &[Real]) -> Real {
        self.in_table_frame([theta[0], theta[1], theta[2]])
            .predict(&theta[3..6])
    }

    fn value(&self) -> Real {
        self.z
    }

    fn sigma(&self) -> Real {
        self.sigma
    }
}

/// One of the table's measurements, as a table subtask holds them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TableMeasurement {
    /// A side's touch.
    Edge(EdgeTouch),
    /// A probe of the top.
    Top(TopProbe),
    /// A probe of the top in the robot frame, for the joint belief over the table's pose
    /// and top (θ of six; [`Edge`](Self::Edge) reads its first three).
    PlacedTop(PlacedTopProbe),
}

impl ScalarMeasurement for TableMeasurement {
    fn predict(&self, theta: &[Real]) -> Real {
        match self {
            TableMeasurement::Edge(m) => m.predict(theta),
            TableMeasurement::Top(m) => m.predict(theta),
            TableMeasurement::PlacedTop(m) => m.predict(theta),
        }
    }

    fn value(&self) -> Real {
        match self {
            TableMeasurement::Edge(m) => m.value(),
            TableMeasurement::Top(m) => m.value(),
            TableMeasurement::PlacedTop(m) => m.value(),
        }
    }

    fn sigma(&self) -> Real {
        match self {
            TableMeasurement::Edge(m) => m.sigma(),
            TableMeasurement::Top(m) => m.sigma(),
            TableMeasurement::PlacedTop(m) => m.sigma(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edge_touch_predicts_the_side_of_a_placed_table() {
        // A table rotated by 2° and shifted by (0.01, -0.02): the side y = 0 (table frame)
        // passes through the robot-frame point t + R(yaw) (0.5, 0).
        let (tx, ty, yaw) = (0.01, -0.02, 2f64.to_radians());
        let p = [tx + 0.5 * yaw.cos(), ty + 0.5 * yaw.sin()];
        let m = EdgeTouch::new(p, TableEdge::YMin, 0.0, 0.0, 0.001).unwrap();
        assert!((m.predict(&[tx, ty, yaw]) - 0.0).abs() < 1e-12);
        // At the nominal pose the point reads 0.5 sin(2°) - 0.02 off the side.
        let expected = ty + 0.5 * yaw.sin();
        assert!((m.predict(&[0.0, 0.0, 0.0]) - expected).abs() < 1e-12);
        // A centre 12.5 mm outside y-min reads the side's coordinate once offset.
        let c = EdgeTouch::new([0.3, -0.0125], TableEdge::YMin, 0.0, 0.0125, 0.001).unwrap();
        assert!(c.predict(&[0.0, 0.0, 0.0]).abs() < 1e-15);
        let x = EdgeTouch::new([1.0125, 0.3], TableEdge::XMax, 1.0, 0.0125, 0.001).unwrap();
        assert!((x.predict(&[0.0, 0.0, 0.0]) - 1.0).abs() < 1e-15);
        assert!(EdgeTouch::new([Real::NAN, 0.0], TableEdge::XMin, 0.0, 0.0, 0.001).is_err());
        assert!(EdgeTouch::new([0.0, 0.0], TableEdge::XMin, 0.0, 0.0, 0.0).is_err());
    }

    #[test]
    fn a_placed_probe_is_the_top_probe_in_the_table_frame() {
        // A table shifted by (0.02, −0.01) and turned 2°; its top 3 mm up with roll 1° and
        // pitch −1.5° about its centre (0.25, 0.4).
        let pose = [0.02, -0.01, 2f64.to_radians()];
        let top = [0.003, 1f64.to_radians(), -1.5f64.to_radians()];
        let centre = [0.25, 0.4];
        let q = [0.1, 0.7];
        let (s, c) = pose[2].sin_cos();
        let p = [pose[0] + c * q[0] - s * q[1], pose[1] + s * q[0] + c * q[1]];
        let placed = PlacedTopProbe::new([p[0], p[1], 0.0], centre, 0.0125, 0.002).unwrap();
        let local = TopProbe::new([q[0], q[1], 0.0], centre, 0.0125, 0.002).unwrap();
        let theta = [pose[0], pose[1], pose[2], top[0], top[1], top[2]];
        assert!((placed.predict(&theta) - local.predict(&top)).abs() < 1e-12);
        let t = placed.in_table_frame(pose);
        assert!((t.x - q[0]).abs() < 1e-12 && (t.y - q[1]).abs() < 1e-12);
        // Moving the table by dx under a fixed probe moves the probe by −dx on the top:
        // the height changes by −b dx.
        let (b, _) = top_slopes(top[1], top[2]);
        let mut moved = theta;
        moved[0] += 1e-3;
        let dz = placed.predict(&moved) - placed.predict(&theta);
        let want = -1e-3 * (b * c - top_slopes(top[1], top[2]).1 * s);
        assert!((dz - want).abs() < 1e-9, "{dz} vs {want}");
        assert!(PlacedTopProbe::new([Real::NAN, 0.0, 0.0], centre, 0.0, 0.002).is_err());
    }

    #[test]
    fn top_probe_predicts_a_tilted_top() {
        // Roll 1° raises the top towards +y by tan(1°) per metre; pitch 1° lowers it
        // towards +x.
        let centre = [0.5, 0.5];
        let p = TopProbe::new([0.9, 0.5, 0.0], centre, 0.0, 0.001).unwrap();
        let pitch = 1f64.to_radians();
        assert!((p.predict(&[0.002, 0.0, pitch]) - (0.002 - 0.4 * pitch.tan())).abs() < 1e-12);
        let q = TopProbe::new([0.5, 0.9, 0.0], centre, 0.0, 0.001).unwrap();
        let roll = 1f64.to_radians();
        assert!((q.predict(&[0.0, roll, 0.0]) - 0.4 * roll.tan()).abs() < 1e-12);
        // The normal of z = b x + c y is (−b, −c, 1) normalised: with the fixed-axis angles
        // it is (sin p cos r, −sin r, cos p cos r).
        let (r, pi) = (0.03, -0.02);
        let (b, c) = top_slopes(r, pi);
        let n = nalgebra::Vector3::new(-b, -c, 1.0).normalize();
        let want = nalgebra::Vector3::new(pi.sin() * r.cos(), -r.sin(), pi.cos() * r.cos());
        assert!((n - want).norm() < 1e-12);
        // A sphere's centre rides offset / cos(tilt) above the top.
        let s = TopProbe::new([0.5, 0.5, 0.0], centre, 0.0125, 0.001).unwrap();
        let tilt = n.z.acos();
        assert!((s.predict(&[0.0, r, pi]) - 0.0125 / tilt.cos()).abs() < 1e-12);
    }
}
