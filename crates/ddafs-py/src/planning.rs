//! Where to sense next: the expected information gain (Eq. 2), the reward terms (Eq. 1) and
//! the face-aimed candidates.

use std::collections::HashMap;

use ddafs_core::planning::{
    expected_information_gain_grid, expected_information_gains, raw_terms, score, CandidateSet,
    GainConfig, ImpactMethod, MotionCost, RewardTerms, RewardWeights,
};
use ddafs_core::{Bounds, Pose2, Sweep};
use numpy::IntoPyArray;
use pyo3::prelude::*;

use crate::belief::{PyGridBelief, PyParticleBelief};
use crate::convert;
use crate::error::{invalid, to_py, PyRes};
use crate::shapes::{PyConvexPolygon, PySweep};

fn gain_config(
    sigma_p: f64,
    resolution: Option<f64>,
    noise: Option<f64>,
    method: &str,
    max_hypotheses: Option<usize>,
) -> PyRes<GainConfig> {
    let method = match method {
        "analytic" => ImpactMethod::Analytic,
        "parry" => ImpactMethod::Parry,
        other => {
            return Err(invalid(format!(
                "method must be 'analytic' or 'parry', got {other:?}"
            )))
        }
    };
    let c = GainConfig {
        resolution: resolution.unwrap_or(sigma_p),
        noise: noise.unwrap_or(sigma_p),
        method,
        max_hypotheses,
    };
    c.validate().map_err(to_py)?;
    Ok(c)
}

/// C_m as a length, or as a time with both `speed` and `acceleration`.
fn motion_model(speed: Option<f64>, acceleration: Option<f64>) -> PyRes<MotionCost> {
    let m = match (speed, acceleration) {
        (None, None) => MotionCost::Length,
        (Some(speed), Some(acceleration)) => MotionCost::Time {
            speed,
            acceleration,
        },
        _ => {
            return Err(invalid(
                "give both speed and acceleration for a time cost, or neither",
            ))
        }
    };
    m.validate().map_err(to_py)?;
    Ok(m)
}

fn sweeps_of(list: &Bound<'_, PyAny>) -> PyRes<Vec<Sweep>> {
    if let Ok(s) = list.extract::<PyRef<'_, PySweep>>() {
        return Ok(vec![s.inner]);
    }
    let mut out = Vec::new();
    for item in list
        .try_iter()
        .map_err(|_| invalid("sweeps must be a Sweep or an iterable of Sweep"))?
    {
        let item = item?;
        let s = item
            .extract::<PyRef<'_, PySweep>>()
            .map_err(|_| invalid(format!("sweeps[{}] is not a ddafs.Sweep", out.len())))?;
        out.push(s.inner);
    }
    Ok(out)
}

/// Expected information gain I(b, a) of a guarded sweep, in nats (Eq. 2): the mutual
/// information between the sweep's outcome (where along it the first contact happens, or
/// none, or blocked at the start) and the pose. Outcomes are binned along the sweep at
/// `resolution` with the contact noise `noise` (both σ_P of a ParticleBelief by default;
/// 5 mm for a GridBelief, whose hypotheses are S1's bounding circles at the nodes).
#[pyfunction]
#[pyo3(signature = (belief, sweep, resolution=None, noise=None, method="analytic", max_hypotheses=None))]
fn expected_information_gain(
    py: Python<'_>,
    belief: &Bound<'_, PyAny>,
    sweep: &PySweep,
    resolution: Option<f64>,
    noise: Option<f64>,
    method: &str,
    max_hypotheses: Option<usize>,
) -> PyRes<f64> {
    let s = sweep.inner;
    if let Ok(b) = belief.extract::<PyRef<'_, PyParticleBelief>>() {
        let cfg = gain_config(
            b.inner.contact_model().sigma_p(),
            resolution,
            noise,
            method,
            max_hypotheses,
        )?;
        let inner = &b.inner;
        return py
            .detach(|| expected_information_gains(inner, &[s], &cfg))
            .map(|g| g[0].gain)
            .map_err(to_py);
    }
    if let Ok(g) = belief.extract::<PyRef<'_, PyGridBelief>>() {
        let cfg = gain_config(0.005, resolution, noise, method, max_hypotheses)?;
        let inner = &g.inner;
        return py
            .detach(|| expected_information_gain_grid(inner, &s, &cfg))
            .map(|g| g.gain)
            .map_err(to_py);
    }
    Err(invalid(
        "belief must be a ddafs.ParticleBelief or a ddafs.GridBelief",
    ))
}

/// The reward terms of Eq. 1 for candidate sweeps: a dict of float64 arrays
/// `information` (nats), `motion` and `computation` (normalised to [0, 1] by the costliest
/// candidate), `motion_raw` (metres, or seconds with `speed` and `acceleration`),
/// `computation_s` (estimated update seconds), `p_blocked`, `p_contact`, `reward`, and
/// `best`, the index of a* = argmax r (the first on ties). `tip` is the tip's position
/// (the approach leg is left out without it).
#[pyfunction]
#[pyo3(signature = (belief, sweeps, tip=None, weights=(1.0, 0.1, 0.05), speed=None, acceleration=None, per_element_ns=90.0, resolution=None, noise=None, max_hypotheses=None))]
#[allow(clippy::too_many_arguments)]
fn reward_terms<'py>(
    py: Python<'py>,
    belief: &PyParticleBelief,
    sweeps: &Bound<'py, PyAny>,
    tip: Option<&Bound<'py, PyAny>>,
    weights: (f64, f64, f64),
    speed: Option<f64>,
    acceleration: Option<f64>,
    per_element_ns: f64,
    resolution: Option<f64>,
    noise: Option<f64>,
    max_hypotheses: Option<usize>,
) -> PyRes<HashMap<&'static str, Py<PyAny>>> {
    let sw = sweeps_of(sweeps)?;
    if sw.is_empty() {
        return Err(invalid("sweeps is empty"));
    }
    let tip = tip.map(|t| convert::point(t, "tip")).transpose()?;
    let w = RewardWeights {
        information: weights.0,
        motion: weights.1,
        computation: weights.2,
    };
    w.validate().map_err(to_py)?;
    let motion = motion_model(speed, acceleration)?;
    ddafs_core::error::check_positive("per_element_ns", per_element_ns).map_err(to_py)?;
    let cfg = gain_config(
        belief.inner.contact_model().sigma_p(),
        resolution,
        noise,
        "analytic",
        max_hypotheses,
    )?;
    let inner = &belief.inner;
    let (terms, best) = py
        .detach(
            || -> ddafs_core::Result<(Vec<RewardTerms>, Option<usize>)> {
                let mut t = raw_terms(inner, &sw, tip, &cfg, &motion, per_element_ns * 1e-9)?;
                let best = score(&mut t, &w);
                Ok((t, best))
            },
        )
        .map_err(to_py)?;
    let col = |f: fn(&RewardTerms) -> f64| -> Py<PyAny> {
        terms
            .iter()
            .map(f)
            .collect::<Vec<f64>>()
            .into_pyarray(py)
            .into_any()
            .unbind()
    };
    let mut out: HashMap<&'static str, Py<PyAny>> = HashMap::new();
    out.insert("information", col(|t| t.information));
    out.insert("motion", col(|t| t.motion));
    out.insert("computation", col(|t| t.computation));
    out.insert("motion_raw", col(|t| t.motion_raw));
    out.insert("computation_s", col(|t| t.computation_s));
    out.insert("p_blocked", col(|t| t.p_blocked));
    out.insert("p_contact", col(|t| t.p_contact));
    out.insert("reward", col(|t| t.reward));
    out.insert(
        "best",
        best.expect("non-empty")
            .into_pyobject(py)?
            .into_any()
            .unbind(),
    );
    Ok(out)
}

/// The candidate sweeps of Fig. 7 around `estimate` (x, y, yaw): each face approached from
/// `standoff` outside it to `depth` past it, at each offset along the face (fractions of
/// its length from the midpoint) and each approach angle (degrees from the inward normal).
/// With `table` (x_min, y_min, x_max, y_max), a candidate whose aim point on the face is
/// off the table is dropped; a start off the table moves in along the sweep to the table's
/// edge (a shorter standoff), the end is clipped at the edge, and a candidate left no
/// longer than the tip radius is dropped. Returns a list of (Sweep, face index).
#[pyfunction]
#[pyo3(signature = (shape, estimate, radius, standoff, depth, offsets=None, angles_deg=None, table=None))]
#[allow(clippy::too_many_arguments)]
fn face_candidates(
    shape: &PyConvexPolygon,
    estimate: (f64, f64, f64),
    radius: f64,
    standoff: f64,
    depth: f64,
    offsets: Option<&Bound<'_, PyAny>>,
    angles_deg: Option<&Bound<'_, PyAny>>,
    table: Option<(f64, f64, f64, f64)>,
) -> PyRes<Vec<(PySweep, usize)>> {
    // Sequences of numbers, checked like every array argument (dtype, size, finite).
    let offsets = match offsets {
        Some(o) => convert::vector(o, "offsets")?,
        None => vec![0.0],
    };
    let angles_deg = match angles_deg {
        Some(a) => convert::vector(a, "angles_deg")?,
        None => vec![0.0],
    };
    let est = Pose2::new(estimate.0, estimate.1, estimate.2).map_err(to_py)?;
    let table = table
        .map(|t| Bounds::new(t.0, t.1, t.2, t.3))
        .transpose()
        .map_err(to_py)?;
    let set = CandidateSet {
        standoff,
        depth,
        offsets,
        angles: angles_deg.iter().map(|a| a.to_radians()).collect(),
    };
    let c = set
        .generate(&shape.inner, &est, radius, table.as_ref())
        .map_err(to_py)?;
    Ok(c.into_iter()
        .map(|c| (PySweep { inner: c.sweep }, c.face))
        .collect())
}

/// C_m before normalisation: from `tip` (or nowhere, if None) to the sweep's start, then
/// along the sweep; metres, or seconds with `speed` and `acceleration` (a trapezoidal
/// velocity profile per leg).
#[pyfunction]
#[pyo3(signature = (sweep, tip=None, speed=None, acceleration=None))]
fn motion_cost(
    sweep: &PySweep,
    tip: Option<&Bound<'_, PyAny>>,
    speed: Option<f64>,
    acceleration: Option<f64>,
) -> PyRes<f64> {
    let tip = tip.map(|t| convert::point(t, "tip")).transpose()?;
    let m = motion_model(speed, acceleration)?;
    Ok(m.of(tip, &sweep.inner))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(expected_information_gain, m)?)?;
    m.add_function(wrap_pyfunction!(reward_terms, m)?)?;
    m.add_function(wrap_pyfunction!(face_candidates, m)?)?;
    m.add_function(wrap_pyfunction!(motion_cost, m)?)?;
    Ok(())
}
