//! Log-weight helpers shared by the beliefs: deterministic reductions and normalisation.

use rayon::prelude::*;

use crate::math::Real;

/// Chunk size of every parallel pass; fixed so that reductions do not depend on threads.
pub const CHUNK: usize = 2048;

/// Below this many elements, the cheap passes run on the calling thread: waking the pool
/// costs more than the work.
pub const PARALLEL_MIN: usize = 1 << 16;

/// Sum in a fixed order: partial sums over fixed chunks (in parallel for long slices),
/// then in sequence; the same result whatever the thread count.
pub fn deterministic_sum(values: &[Real]) -> Real {
    let chunk_sum = |c: &[Real]| c.iter().sum::<Real>();
    let partial: Vec<Real> = if values.len() < PARALLEL_MIN {
        values.chunks(CHUNK).map(chunk_sum).collect()
    } else {
        values.par_chunks(CHUNK).map(chunk_sum).collect()
    };
    partial.iter().sum()
}

/// Maximum of a slice (NaN-free input); `-inf` for an empty or all `-inf` slice.
pub fn max_value(values: &[Real]) -> Real {
    let chunk_max = |c: &[Real]| c.iter().copied().fold(Real::NEG_INFINITY, Real::max);
    if values.len() < PARALLEL_MIN {
        return chunk_max(values);
    }
    values
        .par_chunks(CHUNK)
        .map(chunk_max)
        .reduce(|| Real::NEG_INFINITY, Real::max)
}

/// Normalised probabilities `exp(l_i) / Σ exp(l_j)` from log weights whose maximum is finite.
pub fn normalized(log_weights: &[Real]) -> Vec<Real> {
    let m = max_value(log_weights);
    let mut w = vec![0.0; log_weights.len()];
    // The exponentials and their per-chunk sums in one pass, the chunk sums then added in
    // order: the same total as `deterministic_sum` of the exponentials.
    let fill = |(wc, lc): (&mut [Real], &[Real])| {
        wc.iter_mut().zip(lc).for_each(|(v, &l)| *v = (l - m).exp());
        wc.iter().sum::<Real>()
    };
    let partial: Vec<Real> = if w.len() < PARALLEL_MIN {
        w.chunks_mut(CHUNK)
            .zip(log_weights.chunks(CHUNK))
            .map(fill)
            .collect()
    } else {
        w.par_chunks_mut(CHUNK)
            .zip(log_weights.par_chunks(CHUNK))
            .map(fill)
            .collect()
    };
    let total: Real = partial.iter().sum();
    if w.len() < PARALLEL_MIN {
        w.iter_mut().for_each(|v| *v /= total);
    } else {
        w.par_iter_mut().for_each(|v| *v /= total);
    }
    w
}

/// Refuses a sweep whose radius differs from the belief's tip radius (relative 1e-9).
pub fn check_radius(sweep: &crate::geometry::Sweep, radius: Real) -> crate::error::Result<()> {
    let r = sweep.radius();
    if (r - radius).abs() > 1e-9 * radius {
        return Err(crate::error::DdafsError::RadiusMismatch {
            sweep: r,
            belief: radius,
        });
    }
    Ok(())
}

/// Shannon entropy (nats) of normalised probabilities.
pub fn entropy(p: &[Real]) -> Real {
    let term = |&v: &Real| if v > 0.0 { -v * v.ln() } else { 0.0 };
    let terms: Vec<Real> = if p.len() < PARALLEL_MIN {
        p.iter().map(term).collect()
    } else {
        p.par_iter().map(term).collect()
    };
    deterministic_sum(&terms)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalisation_and_entropy() {
        let l = vec![
            0.0,
            0.0,
            Real::NEG_INFINITY,
            0.0f64.ln() - 1000.0,
            2f64.ln(),
        ];
        let p = normalized(&l);
        assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-15);
        assert_eq!(p[2], 0.0);
        assert!((p[4] - 0.5).abs() < 1e-15);
        let h = entropy(&[0.25; 4]);
        assert!((h - 4f64.ln()).abs() < 1e-15);
        assert_eq!(max_value(&[]), Real::NEG_INFINITY);
    }

    #[test]
    fn normalisation_sums_as_deterministic_sum_on_both_paths() {
        for n in [5, 3 * CHUNK + 17, PARALLEL_MIN + 3 * CHUNK + 5] {
            let l: Vec<Real> = (0..n)
                .map(|i| -((i * 7919 % 1000) as Real) * 0.01)
                .collect();
            let e: Vec<Real> = l.iter().map(|&v| v.exp()).collect();
            let total = deterministic_sum(&e);
            let want: Vec<Real> = e.iter().map(|v| v / total).collect();
            assert_eq!(normalized(&l), want, "n = {n}");
        }
    }
}
