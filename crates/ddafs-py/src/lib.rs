//! Python bindings for ddafs (`import ddafs`): thin pyo3 wrappers over ddafs-core and
//! ddafs-sim.
//!
//! Inputs are extracted and validated first; the heavy work then runs in `py.detach`
//! with the GIL released. Every core error becomes a `ddafs.DdafsError`, a subclass of
//! `ValueError`.

use pyo3::prelude::*;

mod belief;
mod campaign;
mod convert;
mod error;
mod mesh;
mod models;
mod pickle;
mod planning;
mod record;
mod sensing;
mod shapes;
mod sim;
mod spatial;
mod task;

pub use error::DdafsError;

/// The heap meter counts what the extension holds live, for the decoupling campaign's
/// peak memory per row (`ddafs.decoupling`).
#[global_allocator]
static HEAP: ddafs_heap::HeapMeter = ddafs_heap::HeapMeter;

/// The native module `ddafs._ddafs`.
#[pymodule]
fn _ddafs(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("DdafsError", m.py().get_type::<DdafsError>())?;
    shapes::register(m)?;
    mesh::register(m)?;
    models::register(m)?;
    belief::register(m)?;
    planning::register(m)?;
    spatial::register(m)?;
    task::register(m)?;
    sim::register(m)?;
    sensing::register(m)?;
    record::register(m)?;
    pickle::register(m)?;
    campaign::register(m)?;
    Ok(())
}
