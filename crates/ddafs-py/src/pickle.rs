//! Pickling and copying: every value type's `__reduce__` gives `(_restore, (type name,
//! state bytes))`, the state being the core's or the simulator's serde form in the
//! versioned envelope of `ddafs_core::checkpoint`. `_restore` validates it as the
//! constructors would; `copy.copy` and `copy.deepcopy` go through the same path.

use ddafs_core::checkpoint::{check_contact, check_sweep, decode, encode, Kind};
use ddafs_core::sensing::WrenchContact;
use ddafs_core::{ConvexPolygon, GridBelief, GuardedSweep, ParticleBelief, Point2, TaskSpec};
use ddafs_sim::{EpisodeRecord, Scenario, SweepRecord};
use pyo3::prelude::*;
use pyo3::types::PyBytes;

use crate::belief::{PyGridBelief, PyParticleBelief};
use crate::error::{invalid, to_py, PyRes};
use crate::sensing::PyWrenchContact;
use crate::shapes::{PyContact, PyConvexPolygon, PyRectangle, PySweep};
use crate::sim::{PyEpisode, PyScenario, PySweepRecord};
use crate::task::{PyGuardedSweep, PyLocalizer, PyTaskSpec};

/// What `__reduce__` returns.
pub type Reduced = (Py<PyAny>, (String, Py<PyBytes>));

/// `(_restore, (kind, state))`.
pub fn reduce(py: Python<'_>, kind: &str, state: ddafs_core::Result<Vec<u8>>) -> PyRes<Reduced> {
    let state = state.map_err(to_py)?;
    let f = py.import("ddafs._ddafs")?.getattr("_restore")?.unbind();
    Ok((f, (kind.to_string(), PyBytes::new(py, &state).unbind())))
}

/// A value's serde form in the envelope (kind `Value`).
pub fn value_state<T: serde::Serialize + ?Sized>(v: &T) -> ddafs_core::Result<Vec<u8>> {
    encode(Kind::Value, v)
}

fn polygon(v: &[[f64; 2]]) -> PyRes<ConvexPolygon> {
    ConvexPolygon::new(v.iter().map(|p| Point2::new(p[0], p[1])).collect()).map_err(to_py)
}

fn sweep_record_from(state: &[u8]) -> PyRes<SweepRecord> {
    let r: SweepRecord = decode(Kind::Value, state).map_err(to_py)?;
    check_sweep(&r.planned).map_err(to_py)?;
    check_sweep(&r.executed).map_err(to_py)?;
    if let Some(c) = &r.contact {
        check_contact(c).map_err(to_py)?;
    }
    Ok(r)
}

/// Rebuilds a pickled ddafs value: `kind` is its type's name, `state` what its
/// `__reduce__` gave. Raises DdafsError for an unknown kind or bytes that are not a valid
/// state of that type.
#[pyfunction]
#[pyo3(name = "_restore")]
pub fn restore(py: Python<'_>, kind: &str, state: &[u8]) -> PyRes<Py<PyAny>> {
    Ok(match kind {
        "ConvexPolygon" => {
            let v: Vec<[f64; 2]> = decode(Kind::Value, state).map_err(to_py)?;
            Py::new(
                py,
                PyConvexPolygon {
                    inner: polygon(&v)?,
                },
            )?
            .into_any()
        }
        "Mesh" => crate::mesh::restore(py, decode(Kind::Value, state).map_err(to_py)?)?,
        "Rectangle" => {
            let (length, width): (f64, f64) = decode(Kind::Value, state).map_err(to_py)?;
            let inner = ConvexPolygon::rectangle(length, width).map_err(to_py)?;
            let init = PyClassInitializer::from(PyConvexPolygon { inner })
                .add_subclass(PyRectangle { length, width });
            Py::new(py, init)?.into_any()
        }
        "Sweep" => {
            let s = decode(Kind::Value, state).map_err(to_py)?;
            check_sweep(&s).map_err(to_py)?;
            Py::new(py, PySweep { inner: s })?.into_any()
        }
        "Contact" => {
            let c = decode(Kind::Value, state).map_err(to_py)?;
            check_contact(&c).map_err(to_py)?;
            Py::new(py, PyContact { inner: c })?.into_any()
        }
        "GuardedSweep" => {
            let g: GuardedSweep = decode(Kind::Value, state).map_err(to_py)?;
            check_sweep(&g.sweep).map_err(to_py)?;
            ddafs_core::error::check_positive("speed", g.speed).map_err(to_py)?;
            Py::new(py, PyGuardedSweep { inner: g })?.into_any()
        }
        "WrenchContact" => {
            let w: WrenchContact = decode(Kind::Value, state).map_err(to_py)?;
            check_contact(&w.contact).map_err(to_py)?;
            Py::new(py, PyWrenchContact { inner: w })?.into_any()
        }
        "TaskSpec" => {
            let text: String = decode(Kind::Value, state).map_err(to_py)?;
            let inner = TaskSpec::from_toml_str(&text).map_err(to_py)?;
            Py::new(py, PyTaskSpec { inner })?.into_any()
        }
        "Scenario" => {
            let inner = Scenario::from_bytes(state).map_err(to_py)?;
            Py::new(py, PyScenario::planar_scenario(inner))?.into_any()
        }
        "Scenario3" => {
            let s3 = ddafs_sim::Scenario3::from_bytes(state).map_err(to_py)?;
            Py::new(py, PyScenario::spatial_scenario(s3)?)?.into_any()
        }
        "SweepRecord" => Py::new(
            py,
            PySweepRecord {
                inner: sweep_record_from(state)?,
            },
        )?
        .into_any(),
        "Episode" => {
            let inner = EpisodeRecord::from_bytes(state).map_err(to_py)?;
            Py::new(py, PyEpisode::planar_episode(inner))?.into_any()
        }
        "Episode3" => {
            let r = ddafs_sim::Episode3Record::from_bytes(state).map_err(to_py)?;
            Py::new(
                py,
                PyEpisode {
                    inner: crate::sim::EpisodeKind::Spatial(Box::new(r)),
                },
            )?
            .into_any()
        }
        "GridBelief" => {
            let inner = GridBelief::from_bytes(state).map_err(to_py)?;
            Py::new(py, PyGridBelief { inner })?.into_any()
        }
        "ParticleBelief" => {
            let inner = py
                .detach(|| ParticleBelief::from_bytes(state))
                .map_err(to_py)?;
            Py::new(py, PyParticleBelief { inner })?.into_any()
        }
        "Localizer" => {
            let inner = py
                .detach(|| crate::task::LocalizerKind::restore(state))
                .map_err(to_py)?;
            Py::new(py, PyLocalizer { inner })?.into_any()
        }
        other => {
            return Err(invalid(format!(
                "cannot restore unknown ddafs type {other:?}"
            )))
        }
    })
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(restore, m)?)?;
    Ok(())
}
