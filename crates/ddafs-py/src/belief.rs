//! The estimators: `GridBelief` (S1) and `ParticleBelief` (S2).

use ddafs_core::belief::UpdateSummary;
use ddafs_core::models::NoContactModel;
use ddafs_core::{Bounds, ContactModel, GridBelief, ParticleBelief, ResampleConfig};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::convert;
use crate::error::{to_py, PyRes};
use crate::models::depth_model;
use crate::shapes::{PyContact, PyConvexPolygon, PySweep};

pub(crate) fn matrix<'py, const R: usize, const C: usize>(
    py: Python<'py>,
    m: impl Fn(usize, usize) -> f64,
) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = (0..R)
        .flat_map(|i| (0..C).map(move |j| (i, j)))
        .map(|(i, j)| m(i, j))
        .collect();
    PyArray1::from_vec(py, flat)
        .reshape([R, C])
        .expect("R x C reshape")
}

/// An update summary as `{"in_reach", "pruned", "remaining"}`.
fn summary_dict<'py>(py: Python<'py>, u: &UpdateSummary) -> PyRes<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("in_reach", u.in_reach)?;
    d.set_item("pruned", u.pruned)?;
    d.set_item("remaining", u.remaining)?;
    Ok(d)
}

/// S1's estimator: a uniform grid over the table of the bounding circle's centre.
#[pyclass(name = "GridBelief", module = "ddafs")]
pub struct PyGridBelief {
    pub inner: GridBelief,
}

#[pymethods]
impl PyGridBelief {
    #[new]
    #[pyo3(signature = (bounds, spacing, shape, radius, model="linear"))]
    fn new(
        bounds: (f64, f64, f64, f64),
        spacing: f64,
        shape: &PyConvexPolygon,
        radius: f64,
        model: &str,
    ) -> PyRes<Self> {
        let b = Bounds::new(bounds.0, bounds.1, bounds.2, bounds.3).map_err(to_py)?;
        let m = depth_model(model, &shape.inner)?;
        let inner = GridBelief::new(b, spacing, &shape.inner, radius)
            .map_err(to_py)?
            .with_depth_model(m);
        Ok(Self { inner })
    }

    /// Bayes update with one sweep: Eq. 6 over the sweep and, with a contact, Eq. 7 at its end.
    #[pyo3(signature = (sweep, contact=None))]
    fn update(
        &mut self,
        py: Python<'_>,
        sweep: &PySweep,
        contact: Option<&PyContact>,
    ) -> PyRes<()> {
        let s = sweep.inner;
        let c = contact.map(|c| c.inner);
        let inner = &mut self.inner;
        py.detach(|| inner.update(&s, c.as_ref())).map_err(to_py)
    }

    /// Node centres, shape (N, 2); index = iy * nx + ix.
    #[getter]
    fn centers<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let flat: Vec<f64> = self
            .inner
            .centers()
            .iter()
            .flat_map(|c| [c.x, c.y])
            .collect();
        PyArray1::from_vec(py, flat)
            .reshape([self.inner.len(), 2])
            .expect("N x 2 reshape")
    }

    /// Node probabilities, shape (N,), summing to 1.
    #[getter]
    fn probabilities<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let g = &self.inner;
        py.detach(|| g.probabilities()).into_pyarray(py)
    }

    /// Unnormalised log weights (max 0; -inf for ruled-out nodes).
    #[getter]
    fn log_weights<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.log_weights())
    }

    /// Nodes along x.
    #[getter]
    fn nx(&self) -> usize {
        self.inner.nx()
    }

    /// Nodes along y.
    #[getter]
    fn ny(&self) -> usize {
        self.inner.ny()
    }

    /// Actual node spacing (dx, dy).
    #[getter]
    fn cell_size(&self) -> (f64, f64) {
        self.inner.cell_size()
    }

    /// (x_min, y_min, x_max, y_max).
    #[getter]
    fn bounds(&self) -> (f64, f64, f64, f64) {
        let b = self.inner.bounds().to_array();
        (b[0], b[1], b[2], b[3])
    }

    /// Tip radius r.
    #[getter]
    fn radius(&self) -> f64 {
        self.inner.radius()
    }

    /// Bounding-circle radius ρ.
    #[getter]
    fn rho(&self) -> f64 {
        self.inner.rho()
    }

    /// Posterior mean (x, y).
    fn mean(&self) -> (f64, f64) {
        let m = self.inner.mean();
        (m.x, m.y)
    }

    /// Posterior covariance, shape (2, 2).
    fn covariance<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let c = self.inner.covariance();
        matrix::<2, 2>(py, |i, j| c[(i, j)])
    }

    /// Shannon entropy of the node probabilities, nats.
    fn entropy(&self) -> f64 {
        self.inner.entropy()
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    /// The belief's state as bytes (versioned); `GridBelief.from_bytes` restores it.
    fn to_bytes<'py>(&self, py: Python<'py>) -> PyRes<Bound<'py, pyo3::types::PyBytes>> {
        let b = self.inner.to_bytes().map_err(to_py)?;
        Ok(pyo3::types::PyBytes::new(py, &b))
    }

    /// The belief saved by `to_bytes`, exactly. Raises DdafsError for invalid bytes.
    #[staticmethod]
    fn from_bytes(data: &[u8]) -> PyRes<Self> {
        Ok(Self {
            inner: GridBelief::from_bytes(data).map_err(to_py)?,
        })
    }

    fn __reduce__(&self, py: Python<'_>) -> PyRes<crate::pickle::Reduced> {
        crate::pickle::reduce(py, "GridBelief", self.inner.to_bytes())
    }

    /// An independent copy (the Rust value cloned, without the pickle round trip).
    fn copy(&self) -> Self {
        Self {
            inner: self.inner.clone(),
        }
    }

    fn __copy__(&self) -> Self {
        self.copy()
    }

    fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> Self {
        self.copy()
    }

    fn __repr__(&self) -> String {
        format!("GridBelief(nx={}, ny={})", self.inner.nx(), self.inner.ny())
    }
}

/// S2's estimator: weighted particles over (x, y, yaw).
#[pyclass(name = "ParticleBelief", module = "ddafs")]
pub struct PyParticleBelief {
    pub inner: ParticleBelief,
}

#[pymethods]
impl PyParticleBelief {
    #[new]
    #[pyo3(signature = (shape, poses, radius, weights=None, sigma_p=0.005, sigma_n=6.0_f64.to_radians(), no_contact_area=None, vertex_normals=false, stop_sigma=None, friction=None, friction_point="frictionless", spurious=0.0, spurious_area=1.0, friction_grid=0))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        shape: &PyConvexPolygon,
        poses: &Bound<'_, PyAny>,
        radius: f64,
        weights: Option<&Bound<'_, PyAny>>,
        sigma_p: f64,
        sigma_n: f64,
        no_contact_area: Option<f64>,
        vertex_normals: bool,
        stop_sigma: Option<f64>,
        friction: Option<&Bound<'_, PyAny>>,
        friction_point: &str,
        spurious: f64,
        spurious_area: f64,
        friction_grid: usize,
    ) -> PyRes<Self> {
        let q = convert::poses(poses, "poses")?;
        let w = weights.map(|w| convert::vector(w, "weights")).transpose()?;
        let model = ContactModel::new(sigma_p, sigma_n)
            .map_err(to_py)?
            .with_vertex_normals(vertex_normals)
            .with_stop_sigma(stop_sigma)
            .map_err(to_py)?;
        let model = crate::models::robust_model_grid(
            model,
            friction,
            friction_point,
            friction_grid,
            spurious,
            spurious_area,
        )?;
        let nc = match no_contact_area {
            None => NoContactModel::Linear,
            Some(area) => NoContactModel::Exponential { area },
        };
        let inner = ParticleBelief::new(&shape.inner, &q, radius, w.as_deref(), model)
            .and_then(|b| b.with_no_contact_model(nc))
            .map_err(to_py)?;
        Ok(Self { inner })
    }

    /// n particles drawn from a grid posterior: (x, y) by node probability, uniformly within
    /// the cell; yaw uniform over [0, 2π).
    #[staticmethod]
    #[pyo3(signature = (grid, n, seed, sigma_p=0.005, sigma_n=6.0_f64.to_radians()))]
    fn from_grid(
        py: Python<'_>,
        grid: &PyGridBelief,
        n: usize,
        seed: &Bound<'_, PyAny>,
        sigma_p: f64,
        sigma_n: f64,
    ) -> PyRes<Self> {
        let n = convert::count(n, "n", "MAX_PARTICLES", ddafs_core::limits::MAX_PARTICLES)?;
        let seed = convert::seed(seed)?;
        let model = ContactModel::new(sigma_p, sigma_n).map_err(to_py)?;
        let g = &grid.inner;
        let inner = py
            .detach(|| {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                ParticleBelief::from_grid(g, n, model, &mut rng)
            })
            .map_err(to_py)?;
        Ok(Self { inner })
    }

    /// n particles drawn where a contact says the object is, weighted by the grid
    /// posterior (importance sampling; see the Rust docs of `from_grid_and_contact`).
    /// Apply the contact sweep's no-contact part with `update(sweep)` afterwards.
    #[staticmethod]
    #[pyo3(signature = (grid, contact, n, seed, sigma_p=0.005, sigma_n=6.0_f64.to_radians()))]
    fn from_grid_and_contact(
        py: Python<'_>,
        grid: &PyGridBelief,
        contact: &PyContact,
        n: usize,
        seed: &Bound<'_, PyAny>,
        sigma_p: f64,
        sigma_n: f64,
    ) -> PyRes<Self> {
        let n = convert::count(n, "n", "MAX_PARTICLES", ddafs_core::limits::MAX_PARTICLES)?;
        let seed = convert::seed(seed)?;
        let model = ContactModel::new(sigma_p, sigma_n).map_err(to_py)?;
        let g = &grid.inner;
        let c = contact.inner;
        let inner = py
            .detach(|| {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                ParticleBelief::from_grid_and_contact(g, &c, n, model, &mut rng)
            })
            .map_err(to_py)?;
        Ok(Self { inner })
    }

    /// Bayes update with one sweep: Eq. 11–13 over the sweep and, with a contact, Eq. 15.
    /// Prunes zero-probability particles; returns {"in_reach", "pruned", "remaining"}.
    #[pyo3(signature = (sweep, contact=None))]
    fn update<'py>(
        &mut self,
        py: Python<'py>,
        sweep: &PySweep,
        contact: Option<&PyContact>,
    ) -> PyRes<Bound<'py, PyDict>> {
        let s = sweep.inner;
        let c = contact.map(|c| c.inner);
        let inner = &mut self.inner;
        let u = py.detach(|| inner.update(&s, c.as_ref())).map_err(to_py)?;
        summary_dict(py, &u)
    }

    /// Bayes update with a sweep blocked at its start (the tip already touched the object
    /// there): keeps the poses whose object meets the tip's disc at `start`.
    fn update_blocked<'py>(
        &mut self,
        py: Python<'py>,
        start: &Bound<'py, PyAny>,
    ) -> PyRes<Bound<'py, PyDict>> {
        let p = convert::point(start, "start")?;
        let inner = &mut self.inner;
        let u = py.detach(|| inner.update_blocked(p)).map_err(to_py)?;
        summary_dict(py, &u)
    }

    /// Records evidence the particles already reflect (e.g. S1's sweeps) without
    /// reweighting, for later resample-move steps.
    #[pyo3(signature = (sweep, contact=None))]
    fn add_evidence(
        &mut self,
        py: Python<'_>,
        sweep: &PySweep,
        contact: Option<&PyContact>,
    ) -> PyRes<()> {
        let s = sweep.inner;
        let c = contact.map(|c| c.inner);
        let inner = &mut self.inner;
        py.detach(|| inner.add_evidence(&s, c.as_ref()))
            .map_err(to_py)
    }

    /// Number of pieces of evidence incorporated (updates and add_evidence).
    #[getter]
    fn history_len(&self) -> usize {
        self.inner.history().len()
    }

    /// Per particle, the log-likelihood of all evidence so far, shape (N,).
    #[getter]
    fn log_likelihoods<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.log_likelihoods())
    }

    /// Particles, shape (N, 3): x, y, yaw in [0, 2π).
    #[getter]
    fn poses<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let b = &self.inner;
        let flat: Vec<f64> = (0..b.len())
            .flat_map(|i| [b.xs()[i], b.ys()[i], b.yaws()[i]])
            .collect();
        PyArray1::from_vec(py, flat)
            .reshape([b.len(), 3])
            .expect("N x 3 reshape")
    }

    /// Normalised weights, shape (N,).
    #[getter]
    fn weights<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner.weights().into_pyarray(py)
    }

    /// Unnormalised log weights (max 0).
    #[getter]
    fn log_weights<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.log_weights())
    }

    /// Tip radius r.
    #[getter]
    fn radius(&self) -> f64 {
        self.inner.radius()
    }

    /// 1 / Σ w².
    fn effective_sample_size(&self) -> f64 {
        self.inner.effective_sample_size()
    }

    /// Systematic resampling to `particles` particles (default: the current number), then
    /// regularisation: plain jitter (bandwidth × jitter_scale; 0 for none), or with
    /// move_steps > 0, that many Metropolis–Hastings moves against the whole history.
    /// `kld`, a dict of the task file's `resampling.kld` fields (`{}` for the defaults:
    /// epsilon, z, bin_linear, bin_angular_deg, min_count), makes the count adaptive
    /// (KLD-sampling, Fox 2003), at most `particles`. `move_particles` ("all" or "copies":
    /// only the later copies of a particle selected more than once) and
    /// `move_until_accepted` (stop the moves once that many proposals per moving particle
    /// were accepted) schedule the moves, as the task file's fields of the same names.
    #[pyo3(signature = (seed, jitter_scale=1.0, particles=None, move_steps=0, kld=None, move_particles="all", move_until_accepted=None))]
    #[allow(clippy::too_many_arguments)]
    fn resample(
        &mut self,
        py: Python<'_>,
        seed: &Bound<'_, PyAny>,
        jitter_scale: f64,
        particles: Option<usize>,
        move_steps: usize,
        kld: Option<&Bound<'_, pyo3::types::PyDict>>,
        move_particles: &str,
        move_until_accepted: Option<f64>,
    ) -> PyRes<()> {
        use ddafs_core::belief::MoveParticles;
        use ddafs_core::limits::{MAX_MOVE_STEPS, MAX_PARTICLES};
        let move_particles = match move_particles {
            "all" => MoveParticles::All,
            "copies" => MoveParticles::Copies,
            other => {
                return Err(to_py(ddafs_core::DdafsError::InvalidArgument {
                    name: "move_particles",
                    reason: format!("expected \"all\" or \"copies\", got {other:?}"),
                }))
            }
        };
        if let Some(p) = particles {
            convert::count(p, "particles", "MAX_PARTICLES", MAX_PARTICLES)?;
        }
        convert::count(move_steps, "move_steps", "MAX_MOVE_STEPS", MAX_MOVE_STEPS)?;
        let seed = convert::seed(seed)?;
        let kld = match kld {
            None => None,
            Some(d) => {
                let spec = crate::task::replace_section(
                    &ddafs_core::task::KldSpec::default(),
                    Some(d),
                    "kld",
                )?;
                spec.validate("kld").map_err(to_py)?;
                Some(spec.config())
            }
        };
        let cfg = ResampleConfig {
            jitter_scale,
            particles,
            move_steps,
            kld,
            move_particles,
            move_until_accepted,
            ..ResampleConfig::default()
        };
        let inner = &mut self.inner;
        py.detach(|| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            inner.resample_with(&cfg, &mut rng)
        })
        .map_err(to_py)
    }

    /// Weighted mean (x, y, yaw), yaw modulo the shape's symmetry, in [0, 2π/k).
    fn estimate(&self) -> (f64, f64, f64) {
        let m = self.inner.mean();
        (m.x, m.y, m.yaw)
    }

    /// The highest-weight particle (x, y, yaw).
    fn map_estimate(&self) -> (f64, f64, f64) {
        let m = self.inner.map_estimate();
        (m.x, m.y, m.yaw)
    }

    /// Weighted covariance of (x, y, yaw), shape (3, 3).
    fn covariance<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let c = self.inner.covariance();
        matrix::<3, 3>(py, |i, j| c[(i, j)])
    }

    /// Whether the 1-σ spread is within max_linear (m) and max_angular (rad).
    fn is_converged(&self, max_linear: f64, max_angular: f64) -> bool {
        self.inner.is_converged(max_linear, max_angular)
    }

    /// The posterior over the friction coefficient μ on a grid of n values across the
    /// prior, given the contacts so far: an (n, 2) array of (μ, probability) rows (one row
    /// for a known μ). Raises DdafsError when the belief has no friction model or n = 0.
    #[pyo3(signature = (n=11))]
    fn friction_posterior<'py>(
        &self,
        py: Python<'py>,
        n: usize,
    ) -> PyRes<Bound<'py, PyArray2<f64>>> {
        let b = &self.inner;
        let post = py.detach(|| b.friction_posterior(n)).map_err(to_py)?;
        let flat: Vec<f64> = post.iter().flat_map(|&(m, p)| [m, p]).collect();
        Ok(PyArray1::from_vec(py, flat)
            .reshape([post.len(), 2])
            .expect("K x 2 reshape"))
    }

    /// Per piece of evidence in the history, the posterior probability that its contact
    /// was spurious (0 without a contact or without the spurious mixture).
    fn spurious_probabilities<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let b = &self.inner;
        py.detach(|| b.spurious_probabilities()).into_pyarray(py)
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    /// The belief's state as bytes (versioned); `ParticleBelief.from_bytes` restores it.
    fn to_bytes<'py>(&self, py: Python<'py>) -> PyRes<Bound<'py, pyo3::types::PyBytes>> {
        let inner = &self.inner;
        let b = py.detach(|| inner.to_bytes()).map_err(to_py)?;
        Ok(pyo3::types::PyBytes::new(py, &b))
    }

    /// The belief saved by `to_bytes`, exactly (later updates and resamplings with the
    /// same inputs give the same results). Raises DdafsError for invalid bytes.
    #[staticmethod]
    fn from_bytes(py: Python<'_>, data: &[u8]) -> PyRes<Self> {
        let inner = py
            .detach(|| ParticleBelief::from_bytes(data))
            .map_err(to_py)?;
        Ok(Self { inner })
    }

    fn __reduce__(&self, py: Python<'_>) -> PyRes<crate::pickle::Reduced> {
        let inner = &self.inner;
        let state = py.detach(|| inner.to_bytes());
        crate::pickle::reduce(py, "ParticleBelief", state)
    }

    /// An independent copy (the Rust value cloned, without the pickle round trip): it
    /// updates and resamples exactly as the original would.
    fn copy(&self, py: Python<'_>) -> Self {
        let inner = &self.inner;
        Self {
            inner: py.detach(|| inner.clone()),
        }
    }

    fn __copy__(&self, py: Python<'_>) -> Self {
        self.copy(py)
    }

    fn __deepcopy__(&self, py: Python<'_>, _memo: &Bound<'_, PyAny>) -> Self {
        self.copy(py)
    }

    fn __repr__(&self) -> String {
        format!("ParticleBelief(n={})", self.inner.len())
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyGridBelief>()?;
    m.add_class::<PyParticleBelief>()?;
    Ok(())
}
