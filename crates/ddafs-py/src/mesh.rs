//! Triangle meshes: `Mesh`, the object model of the 6-DOF stage.

use std::path::PathBuf;
use std::sync::Arc;

use ddafs_core::geometry::{Mesh, Point3};
use ddafs_sim::{read_mesh, MeshReadOptions};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2};
use pyo3::prelude::*;

use crate::convert;
use crate::error::{invalid, to_py, PyRes};
use crate::shapes::PyConvexPolygon;

/// A closed, outward-oriented triangle mesh in its own frame, resting base on z = 0.
#[pyclass(name = "Mesh", module = "ddafs", frozen)]
#[derive(Clone)]
pub struct PyMesh {
    pub inner: Arc<Mesh>,
}

/// An (M, 3) array of non-negative integers as triangles.
fn triangles(obj: &Bound<'_, PyAny>) -> PyRes<Vec<[u32; 3]>> {
    let np = obj.py().import("numpy")?;
    let arr = np.call_method1("asarray", (obj,)).map_err(|e| {
        invalid(format!(
            "triangles must be an integer array of shape (M, 3): {e}"
        ))
    })?;
    let dtype = arr.getattr("dtype")?;
    let kind: String = dtype.getattr("kind")?.extract()?;
    if !matches!(kind.as_str(), "i" | "u") {
        return Err(invalid(format!(
            "triangles must be an integer array of shape (M, 3), got dtype {}",
            dtype.str()?
        )));
    }
    let size: usize = arr.getattr("size")?.extract()?;
    if size > 3 * ddafs_core::limits::MAX_MESH_TRIANGLES {
        return Err(invalid(format!(
            "triangles has {size} elements, more than 3 × MAX_MESH_TRIANGLES = {}",
            3 * ddafs_core::limits::MAX_MESH_TRIANGLES
        )));
    }
    let ndim: usize = arr.getattr("ndim")?.extract()?;
    let shape: Vec<usize> = arr.getattr("shape")?.extract()?;
    if ndim != 2 || shape[1] != 3 {
        return Err(invalid(format!(
            "triangles must be an integer array of shape (M, 3), got shape {shape:?}"
        )));
    }
    // uint64 above i64::MAX would wrap in a cast to int64: refuse it first.
    if kind == "u" && size > 0 {
        let max: u64 = arr.call_method0("max")?.extract()?;
        if max > u32::MAX as u64 {
            return Err(invalid(format!("triangles: index {max} is out of range")));
        }
    }
    let arr = np.call_method1("ascontiguousarray", (arr, "int64"))?;
    let a: PyReadonlyArray2<'_, i64> = arr.extract()?;
    let a = a.as_array();
    let mut out = Vec::with_capacity(a.nrows());
    for (i, row) in a.rows().into_iter().enumerate() {
        let mut t = [0u32; 3];
        for k in 0..3 {
            let v = row[k];
            t[k] = u32::try_from(v).map_err(|_| {
                invalid(format!(
                    "triangles[{i}][{k}] = {v} is not a vertex index (must be in [0, {}])",
                    u32::MAX
                ))
            })?;
        }
        out.push(t);
    }
    Ok(out)
}

impl PyMesh {
    fn wrap(m: Mesh) -> Self {
        Self { inner: Arc::new(m) }
    }
}

#[pymethods]
impl PyMesh {
    #[new]
    fn new(vertices: &Bound<'_, PyAny>, triangles: &Bound<'_, PyAny>) -> PyRes<Self> {
        let v: Vec<[f64; 3]> = convert::rows::<3>(vertices, "vertices")?;
        let t = self::triangles(triangles)?;
        let pts: Vec<Point3> = v.iter().map(|p| Point3::new(p[0], p[1], p[2])).collect();
        let py = vertices.py();
        let m = py.detach(|| Mesh::new(pts, t)).map_err(to_py)?;
        Ok(Self::wrap(m))
    }

    /// Reads an STL (binary or ASCII) or OBJ file; `scale` multiplies the coordinates
    /// (0.001 for millimetres); `place_on_base` rests the lowest vertex on z = 0.
    #[staticmethod]
    #[pyo3(signature = (path, scale = 1.0, place_on_base = false))]
    fn from_file(py: Python<'_>, path: PathBuf, scale: f64, place_on_base: bool) -> PyRes<Self> {
        let opts = MeshReadOptions {
            scale,
            place_on_base,
        };
        let m = py
            .detach(|| read_mesh(&path, &opts))
            .map_err(|e| invalid(e.to_string()))?;
        Ok(Self::wrap(m))
    }

    /// A box `lx × ly × lz`, centred in x and y, base on z = 0.
    #[staticmethod]
    #[pyo3(name = "box")]
    fn cuboid(lx: f64, ly: f64, lz: f64) -> PyRes<Self> {
        Ok(Self::wrap(Mesh::cuboid(lx, ly, lz).map_err(to_py)?))
    }

    /// The prism of a convex polygon from z = 0 to `height`.
    #[staticmethod]
    fn extrude(polygon: PyRef<'_, PyConvexPolygon>, height: f64) -> PyRes<Self> {
        Ok(Self::wrap(
            Mesh::extrude(&polygon.inner, height).map_err(to_py)?,
        ))
    }

    /// An L-bracket (non-convex, no rotational symmetry): a foot `length` along x and a wall
    /// `height` tall at −x, both `thickness` thick, `width` deep along y.
    #[staticmethod]
    fn l_bracket(length: f64, width: f64, height: f64, thickness: f64) -> PyRes<Self> {
        Ok(Self::wrap(
            Mesh::l_bracket(length, width, height, thickness).map_err(to_py)?,
        ))
    }

    /// A V-block with a V groove along y, `groove_width` wide at the top, `groove_depth`
    /// deep, its axis at x = `groove_offset`.
    #[staticmethod]
    fn v_block(
        length: f64,
        width: f64,
        height: f64,
        groove_width: f64,
        groove_depth: f64,
        groove_offset: f64,
    ) -> PyRes<Self> {
        Ok(Self::wrap(
            Mesh::v_block(
                length,
                width,
                height,
                groove_width,
                groove_depth,
                groove_offset,
            )
            .map_err(to_py)?,
        ))
    }

    /// Vertices, shape (N, 3), float64.
    #[getter]
    fn vertices<'py>(&self, py: Python<'py>) -> PyRes<Bound<'py, PyArray2<f64>>> {
        let flat: Vec<f64> = self
            .inner
            .vertices()
            .iter()
            .flat_map(|v| [v.x, v.y, v.z])
            .collect();
        PyArray1::from_vec(py, flat).reshape([self.inner.vertices().len(), 3])
    }

    /// Triangles, shape (M, 3), int64, counter-clockwise seen from outside.
    #[getter]
    fn triangles<'py>(&self, py: Python<'py>) -> PyRes<Bound<'py, PyArray2<i64>>> {
        let flat: Vec<i64> = self
            .inner
            .triangles()
            .iter()
            .flat_map(|t| t.map(i64::from))
            .collect();
        PyArray1::from_vec(py, flat).reshape([self.inner.triangles().len(), 3])
    }

    /// Enclosed volume, m³.
    #[getter]
    fn volume(&self) -> f64 {
        self.inner.volume()
    }

    /// Largest distance of a vertex from the frame's origin, metres.
    #[getter]
    fn bounding_radius(&self) -> f64 {
        self.inner.bounding_radius()
    }

    /// Convex hull of the projection on z = 0.
    #[getter]
    fn footprint(&self) -> PyConvexPolygon {
        PyConvexPolygon {
            inner: self.inner.footprint().clone(),
        }
    }

    /// Centroid of the enclosed volume (x, y, z).
    #[getter]
    fn centroid(&self) -> (f64, f64, f64) {
        let c = self.inner.centroid();
        (c.x, c.y, c.z)
    }

    /// Order of the detected rotational symmetry (1: none).
    #[getter]
    fn symmetry(&self) -> u32 {
        self.inner.symmetry().order()
    }

    /// Signed distances of points (N, 3), object frame, to the surface: positive outside.
    fn signed_distance<'py>(
        &self,
        py: Python<'py>,
        points: &Bound<'py, PyAny>,
    ) -> PyRes<Bound<'py, PyArray1<f64>>> {
        let p: Vec<[f64; 3]> = convert::rows::<3>(points, "points")?;
        let m = self.inner.clone();
        let d: Vec<f64> = py.detach(|| {
            p.iter()
                .map(|q| m.signed_distance(&Point3::new(q[0], q[1], q[2])))
                .collect()
        });
        Ok(PyArray1::from_vec(py, d))
    }

    fn __reduce__(&self, py: Python<'_>) -> PyRes<crate::pickle::Reduced> {
        let v: Vec<[f64; 3]> = self
            .inner
            .vertices()
            .iter()
            .map(|p| [p.x, p.y, p.z])
            .collect();
        let t = self.inner.triangles().to_vec();
        crate::pickle::reduce(py, "Mesh", crate::pickle::value_state(&(v, t)))
    }

    fn __repr__(&self) -> String {
        format!(
            "Mesh(<{} vertices, {} triangles, volume {:e} m³>)",
            self.inner.vertices().len(),
            self.inner.triangles().len(),
            self.inner.volume()
        )
    }
}

/// Rebuilds a pickled mesh (validated again).
pub fn restore(py: Python<'_>, state: (Vec<[f64; 3]>, Vec<[u32; 3]>)) -> PyRes<Py<PyAny>> {
    let pts = state
        .0
        .iter()
        .map(|p| Point3::new(p[0], p[1], p[2]))
        .collect();
    let m = Mesh::new(pts, state.1).map_err(to_py)?;
    Ok(Py::new(py, PyMesh::wrap(m))?.into_any())
}

/// Registers `Mesh`.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyMesh>()?;
    Ok(())
}
