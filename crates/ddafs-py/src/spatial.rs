//! 3-D sweeps and contacts, the values a 6-DOF `Localizer` takes and returns: `Sweep3`,
//! `Contact3` and `GuardedSweep3`.

use ddafs_core::geometry::pose3::{Point3, Vector3};
use ddafs_core::geometry::Sweep3;
use ddafs_core::models::Contact3;
use ddafs_core::task::GuardedSweep3;
use pyo3::prelude::*;
use pyo3::types::PyType;

use crate::convert;
use crate::error::{invalid, to_py, PyRes};

/// A length-3 sequence of finite numbers as a point.
pub(crate) fn point3(obj: &Bound<'_, PyAny>, name: &str) -> PyRes<Point3> {
    let v = convert::vector(obj, name)?;
    if v.len() != 3 {
        return Err(invalid(format!(
            "{name} must have 3 coordinates (x, y, z), got {}",
            v.len()
        )));
    }
    Ok(Point3::new(v[0], v[1], v[2]))
}

fn tuple3(p: &Point3) -> (f64, f64, f64) {
    (p.x, p.y, p.z)
}

/// A guarded 3-D sweep of the tip's centre from `start` to `end` (table frame, metres),
/// with tip radius `radius`.
#[pyclass(name = "Sweep3", module = "ddafs", frozen)]
#[derive(Clone)]
pub struct PySweep3 {
    pub inner: Sweep3,
}

#[pymethods]
impl PySweep3 {
    #[new]
    fn new(start: &Bound<'_, PyAny>, end: &Bound<'_, PyAny>, radius: f64) -> PyRes<Self> {
        let s = point3(start, "start")?;
        let e = point3(end, "end")?;
        Ok(Self {
            inner: Sweep3::new(s, e, radius).map_err(to_py)?,
        })
    }

    /// Start point (x, y, z).
    #[getter]
    fn start(&self) -> (f64, f64, f64) {
        tuple3(&self.inner.start())
    }

    /// End point (x, y, z).
    #[getter]
    fn end(&self) -> (f64, f64, f64) {
        tuple3(&self.inner.end())
    }

    /// Tip radius.
    #[getter]
    fn radius(&self) -> f64 {
        self.inner.radius()
    }

    /// Length of the sweep.
    #[getter]
    fn length(&self) -> f64 {
        self.inner.length()
    }

    /// The sweep cut at `travel` metres from its start (0 < travel ≤ length), as a robot
    /// reports the part it travelled before it stopped.
    fn truncated(&self, travel: f64) -> PyRes<Self> {
        if !(travel > 0.0 && travel <= self.inner.length()) {
            return Err(invalid(format!(
                "travel must be within (0, {}], got {travel}",
                self.inner.length()
            )));
        }
        Ok(Self {
            inner: self.inner.truncated(travel),
        })
    }

    #[allow(clippy::type_complexity)]
    fn __reduce__(
        slf: &Bound<'_, Self>,
    ) -> PyRes<(Py<PyType>, ((f64, f64, f64), (f64, f64, f64), f64))> {
        let s = slf.get();
        Ok((slf.get_type().unbind(), (s.start(), s.end(), s.radius())))
    }

    fn __repr__(&self) -> String {
        let (s, e) = (self.inner.start(), self.inner.end());
        format!(
            "Sweep3(({}, {}, {}), ({}, {}, {}), radius={})",
            s.x,
            s.y,
            s.z,
            e.x,
            e.y,
            e.z,
            self.inner.radius()
        )
    }
}

/// A measured 3-D contact: point and optional normal (normalised; it points out of the
/// object, towards the tip), table frame.
#[pyclass(name = "Contact3", module = "ddafs", frozen)]
#[derive(Clone)]
pub struct PyContact3 {
    pub inner: Contact3,
}

#[pymethods]
impl PyContact3 {
    #[new]
    #[pyo3(signature = (point, normal=None))]
    fn new(point: &Bound<'_, PyAny>, normal: Option<&Bound<'_, PyAny>>) -> PyRes<Self> {
        let p = point3(point, "point")?;
        let n = normal
            .map(|n| point3(n, "normal").map(|q| Vector3::new(q.x, q.y, q.z)))
            .transpose()?;
        Ok(Self {
            inner: Contact3::new(p, n).map_err(to_py)?,
        })
    }

    /// Contact point (x, y, z).
    #[getter]
    fn point(&self) -> (f64, f64, f64) {
        tuple3(&self.inner.point())
    }

    /// Unit normal (x, y, z), or None.
    #[getter]
    fn normal(&self) -> Option<(f64, f64, f64)> {
        self.inner.normal().map(|n| (n.x, n.y, n.z))
    }

    #[allow(clippy::type_complexity)]
    fn __reduce__(
        slf: &Bound<'_, Self>,
    ) -> PyRes<(Py<PyType>, ((f64, f64, f64), Option<(f64, f64, f64)>))> {
        let c = slf.get();
        Ok((slf.get_type().unbind(), (c.point(), c.normal())))
    }

    fn __repr__(&self) -> String {
        let p = self.inner.point();
        match self.inner.normal() {
            Some(n) => format!(
                "Contact3(({}, {}, {}), normal=({}, {}, {}))",
                p.x, p.y, p.z, n.x, n.y, n.z
            ),
            None => format!("Contact3(({}, {}, {}))", p.x, p.y, p.z),
        }
    }
}

/// A guarded 3-D sweep for the robot: move the tip along `sweep` at `speed` (m/s),
/// stopping at the first contact.
#[pyclass(name = "GuardedSweep3", module = "ddafs", frozen)]
#[derive(Clone)]
pub struct PyGuardedSweep3 {
    pub inner: GuardedSweep3,
}

#[pymethods]
impl PyGuardedSweep3 {
    #[new]
    fn new(sweep: &PySweep3, speed: f64) -> PyRes<Self> {
        ddafs_core::error::check_positive("speed", speed).map_err(to_py)?;
        Ok(Self {
            inner: GuardedSweep3 {
                sweep: sweep.inner,
                speed,
            },
        })
    }

    /// The planned sweep.
    #[getter]
    fn sweep(&self) -> PySweep3 {
        PySweep3 {
            inner: self.inner.sweep,
        }
    }

    /// Commanded tip speed, m/s.
    #[getter]
    fn speed(&self) -> f64 {
        self.inner.speed
    }

    fn __reduce__(slf: &Bound<'_, Self>) -> PyRes<(Py<PyType>, (PySweep3, f64))> {
        let g = slf.get();
        Ok((slf.get_type().unbind(), (g.sweep(), g.inner.speed)))
    }

    fn __repr__(&self) -> String {
        let (s, e) = (self.inner.sweep.start(), self.inner.sweep.end());
        format!(
            "GuardedSweep3(({:.4}, {:.4}, {:.4}) -> ({:.4}, {:.4}, {:.4}), speed={})",
            s.x, s.y, s.z, e.x, e.y, e.z, self.inner.speed
        )
    }
}

/// Registers `Sweep3`, `Contact3` and `GuardedSweep3`.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PySweep3>()?;
    m.add_class::<PyContact3>()?;
    m.add_class::<PyGuardedSweep3>()?;
    Ok(())
}
