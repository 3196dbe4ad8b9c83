//! Shapes and inputs: `ConvexPolygon`, `Rectangle`, `Sweep`, `Contact`.

use ddafs_core::{Contact, ConvexPolygon, Sweep};
use numpy::{PyArray1, PyArray2, PyArrayMethods};
use pyo3::prelude::*;

use crate::convert;
use crate::error::{to_py, PyRes};

/// A convex polygon in its own frame; its origin is the reference point whose pose is
/// estimated. Vertices may be given in either winding; they are stored counter-clockwise.
#[pyclass(name = "ConvexPolygon", module = "ddafs", subclass, frozen)]
#[derive(Clone)]
pub struct PyConvexPolygon {
    pub inner: ConvexPolygon,
}

#[pymethods]
impl PyConvexPolygon {
    #[new]
    fn new(vertices: &Bound<'_, PyAny>) -> PyRes<Self> {
        let pts = convert::points(vertices, "vertices")?;
        Ok(Self {
            inner: ConvexPolygon::new(pts).map_err(to_py)?,
        })
    }

    /// Vertices, shape (N, 2), counter-clockwise.
    #[getter]
    fn vertices<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let flat: Vec<f64> = self
            .inner
            .vertices()
            .iter()
            .flat_map(|v| [v.x, v.y])
            .collect();
        let n = self.inner.vertices().len();
        PyArray1::from_vec(py, flat)
            .reshape([n, 2])
            .expect("N x 2 reshape")
    }

    /// Bounding-circle radius ρ: the largest distance of a vertex from the origin.
    #[getter]
    fn bounding_radius(&self) -> f64 {
        self.inner.bounding_radius()
    }

    /// Area in square metres.
    #[getter]
    fn area(&self) -> f64 {
        self.inner.area()
    }

    /// Minimum width (a rectangle's short side).
    #[getter]
    fn short_side(&self) -> f64 {
        self.inner.short_side()
    }

    /// Order of rotational symmetry about the origin (rectangle 2, square 4, generic 1).
    #[getter]
    fn symmetry(&self) -> u32 {
        self.inner.symmetry()
    }

    /// Centroid (x, y) in the object frame.
    #[getter]
    fn centroid(&self) -> (f64, f64) {
        let c = self.inner.centroid();
        (c.x, c.y)
    }

    fn __len__(&self) -> usize {
        self.inner.vertices().len()
    }

    fn __reduce__(&self, py: Python<'_>) -> PyRes<crate::pickle::Reduced> {
        let v: Vec<[f64; 2]> = self.inner.vertices().iter().map(|p| [p.x, p.y]).collect();
        crate::pickle::reduce(py, "ConvexPolygon", crate::pickle::value_state(&v))
    }

    fn __repr__(&self) -> String {
        let v: Vec<String> = self
            .inner
            .vertices()
            .iter()
            .map(|p| format!("({}, {})", p.x, p.y))
            .collect();
        format!("ConvexPolygon([{}])", v.join(", "))
    }
}

/// A rectangle centred at the origin: side `length` along local x, `width` along local y.
#[pyclass(name = "Rectangle", module = "ddafs", extends = PyConvexPolygon, frozen)]
pub struct PyRectangle {
    pub(crate) length: f64,
    pub(crate) width: f64,
}

#[pymethods]
impl PyRectangle {
    #[new]
    fn new(length: f64, width: f64) -> PyRes<PyClassInitializer<Self>> {
        let inner = ConvexPolygon::rectangle(length, width).map_err(to_py)?;
        Ok(
            PyClassInitializer::from(PyConvexPolygon { inner })
                .add_subclass(Self { length, width }),
        )
    }

    /// Side along local x.
    #[getter]
    fn length(&self) -> f64 {
        self.length
    }

    /// Side along local y.
    #[getter]
    fn width(&self) -> f64 {
        self.width
    }

    fn __reduce__(&self, py: Python<'_>) -> PyRes<crate::pickle::Reduced> {
        let state = crate::pickle::value_state(&(self.length, self.width));
        crate::pickle::reduce(py, "Rectangle", state)
    }

    fn __repr__(&self) -> String {
        format!("Rectangle({}, {})", self.length, self.width)
    }
}

/// A sweep of the spherical tip from `start` to `end`: the capsule of radius `radius`
/// around that segment (a disc if start == end).
#[pyclass(name = "Sweep", module = "ddafs", frozen)]
#[derive(Clone)]
pub struct PySweep {
    pub inner: Sweep,
}

#[pymethods]
impl PySweep {
    #[new]
    fn new(start: &Bound<'_, PyAny>, end: &Bound<'_, PyAny>, radius: f64) -> PyRes<Self> {
        let s = convert::point(start, "start")?;
        let e = convert::point(end, "end")?;
        Ok(Self {
            inner: Sweep::new(s, e, radius).map_err(to_py)?,
        })
    }

    /// Start point S.
    #[getter]
    fn start(&self) -> (f64, f64) {
        let p = self.inner.start();
        (p.x, p.y)
    }

    /// End point F.
    #[getter]
    fn end(&self) -> (f64, f64) {
        let p = self.inner.end();
        (p.x, p.y)
    }

    /// Tip radius r.
    #[getter]
    fn radius(&self) -> f64 {
        self.inner.radius()
    }

    /// Length |SF|.
    #[getter]
    fn length(&self) -> f64 {
        self.inner.length()
    }

    fn __reduce__(&self, py: Python<'_>) -> PyRes<crate::pickle::Reduced> {
        crate::pickle::reduce(py, "Sweep", crate::pickle::value_state(&self.inner))
    }

    fn __repr__(&self) -> String {
        let (s, e) = (self.inner.start(), self.inner.end());
        format!(
            "Sweep(({}, {}), ({}, {}), radius={})",
            s.x,
            s.y,
            e.x,
            e.y,
            self.inner.radius()
        )
    }
}

/// A measured contact: point and optional normal (normalised; it points out of the
/// object, towards the tip).
#[pyclass(name = "Contact", module = "ddafs", frozen)]
#[derive(Clone)]
pub struct PyContact {
    pub inner: Contact,
}

#[pymethods]
impl PyContact {
    #[new]
    #[pyo3(signature = (point, normal=None))]
    fn new(point: &Bound<'_, PyAny>, normal: Option<&Bound<'_, PyAny>>) -> PyRes<Self> {
        let p = convert::point(point, "point")?;
        let n = normal.map(|n| convert::vector2(n, "normal")).transpose()?;
        Ok(Self {
            inner: Contact::new(p, n).map_err(to_py)?,
        })
    }

    /// Contact point (x, y).
    #[getter]
    fn point(&self) -> (f64, f64) {
        let p = self.inner.point();
        (p.x, p.y)
    }

    /// Unit normal (x, y), or None.
    #[getter]
    fn normal(&self) -> Option<(f64, f64)> {
        self.inner.normal().map(|n| (n.x, n.y))
    }

    fn __reduce__(&self, py: Python<'_>) -> PyRes<crate::pickle::Reduced> {
        crate::pickle::reduce(py, "Contact", crate::pickle::value_state(&self.inner))
    }

    fn __repr__(&self) -> String {
        let p = self.inner.point();
        match self.inner.normal() {
            Some(n) => format!("Contact(({}, {}), normal=({}, {}))", p.x, p.y, n.x, n.y),
            None => format!("Contact(({}, {}))", p.x, p.y),
        }
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyConvexPolygon>()?;
    m.add_class::<PyRectangle>()?;
    m.add_class::<PySweep>()?;
    m.add_class::<PyContact>()?;
    Ok(())
}
