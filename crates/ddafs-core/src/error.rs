//! The one error type of ddafs-core.

use thiserror::Error;

/// Every way a ddafs-core call can refuse its input. No call panics on user input.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum DdafsError {
    /// A value that must be finite was NaN or infinite.
    #[error("{name} must be finite, got {value}")]
    NonFinite {
        /// The argument's name.
        name: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A size, radius, spacing or standard deviation that must be positive was not.
    #[error("{name} must be positive, got {value}")]
    NonPositive {
        /// The argument's name.
        name: &'static str,
        /// The offending value.
        value: f64,
    },
    /// The grid spacing is not smaller than the object's short side (paper, Section V-C.1).
    #[error("grid spacing {spacing} must be smaller than the object's short side {short_side}")]
    SpacingTooLarge {
        /// The requested spacing, in metres.
        spacing: f64,
        /// The object's short side (minimum width), in metres.
        short_side: f64,
    },
    /// Table or region bounds that do not describe a rectangle of positive area.
    #[error("invalid bounds ({x_min}, {y_min}, {x_max}, {y_max}): {reason}")]
    InvalidBounds {
        /// Lower x bound.
        x_min: f64,
        /// Lower y bound.
        y_min: f64,
        /// Upper x bound.
        x_max: f64,
        /// Upper y bound.
        y_max: f64,
        /// What is wrong with them.
        reason: &'static str,
    },
    /// A polygon that is not a simple convex polygon of positive area.
    #[error("degenerate polygon: {reason}")]
    DegeneratePolygon {
        /// What is wrong with it.
        reason: String,
    },
    /// A particle belief with no particles.
    #[error("a particle belief needs at least one particle, got 0")]
    NoParticles,
    /// A contact normal of zero length.
    #[error("contact normal must have non-zero length, got ({x}, {y})")]
    ZeroNormal {
        /// x component.
        x: f64,
        /// y component.
        y: f64,
    },
    /// Two inputs whose lengths must agree do not.
    #[error("{name} has {got} entries, expected {expected}")]
    LengthMismatch {
        /// The argument's name.
        name: &'static str,
        /// Its length.
        got: usize,
        /// The expected length.
        expected: usize,
    },
    /// The sweep's radius differs from the tip radius the belief was built for.
    #[error("sweep radius {sweep} differs from the belief's tip radius {belief}")]
    RadiusMismatch {
        /// The sweep's radius.
        sweep: f64,
        /// The belief's radius.
        belief: f64,
    },
    /// An update or construction after which every weight would be zero.
    /// The belief is left exactly as it was.
    #[error("every weight would vanish after {operation}; the belief is unchanged")]
    WeightsVanished {
        /// The operation that was refused.
        operation: &'static str,
    },
    /// An observation that does not fit the sweep the localizer planned (or arrives with
    /// no sweep pending): a mistake of the caller, such as a sweep in the wrong frame, a
    /// force with the wrong sign, or a contact on a sweep that ran to its end. The
    /// localizer is left exactly as it was; see [`ObservationChecks`](crate::task::ObservationChecks).
    #[error("observation rejected by the '{check}' check: {reason}; the localizer is unchanged")]
    ObservationRejected {
        /// The check that failed: `pending`, `blocked`, `start`, `direction`, `length`,
        /// `end`, `reach` or `normal`.
        check: &'static str,
        /// What is wrong, with the values.
        reason: String,
    },
    /// A size that drives allocation is above its cap in [`crate::limits`].
    #[error("{name} = {value} exceeds the limit {limit} = {max}")]
    LimitExceeded {
        /// The field or argument, e.g. `subtasks[1].estimator.count`.
        name: String,
        /// Its value (or the size it implies, e.g. grid nodes).
        value: f64,
        /// The name of the limit, e.g. `MAX_PARTICLES`.
        limit: &'static str,
        /// The limit's value.
        max: usize,
    },
    /// A checkpoint or saved state (`Localizer::restore`, `GridBelief::from_bytes`, ...)
    /// that cannot be restored: not a ddafs checkpoint, truncated, corrupt (its checksum
    /// fails), of another kind, or one that does not replay to the state it recorded.
    #[error("cannot restore {what}: {reason}")]
    CorruptCheckpoint {
        /// What was being restored (`"a Localizer checkpoint"`, ...).
        what: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// A checkpoint written by an incompatible version of the format.
    #[error("cannot restore {what}: it has format version {found}, this build of ddafs reads version {supported}")]
    CheckpointVersion {
        /// What was being restored.
        what: &'static str,
        /// The version in the checkpoint's header.
        found: u16,
        /// The version this build reads.
        supported: u16,
    },
    /// A triangle mesh that is not a valid object model; `defect` names the problem.
    #[error("invalid mesh ({defect}): {detail}")]
    InvalidMesh {
        /// Which check failed.
        defect: crate::geometry::MeshDefect,
        /// What exactly is wrong, with the indices and values.
        detail: String,
    },
    /// Any other invalid argument.
    #[error("invalid {name}: {reason}")]
    InvalidArgument {
        /// The argument's name.
        name: &'static str,
        /// What is wrong with it.
        reason: String,
    },
}

/// `Result` with [`DdafsError`].
pub type Result<T> = std::result::Result<T, DdafsError>;

/// Returns `value` if finite, else [`DdafsError::NonFinite`].
pub fn check_finite(name: &'static str, value: f64) -> Result<f64> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(DdafsError::NonFinite { name, value })
    }
}

/// Returns `value` if finite and strictly positive.
pub fn check_positive(name: &'static str, value: f64) -> Result<f64> {
    check_finite(name, value)?;
    if value > 0.0 {
        Ok(value)
    } else {
        Err(DdafsError::NonPositive { name, value })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checks_name_the_value() {
        let e = check_positive("sigma_p", -1.0).unwrap_err();
        assert_eq!(e.to_string(), "sigma_p must be positive, got -1");
        let e = check_finite("x", f64::NAN).unwrap_err();
        assert!(e.to_string().contains("x must be finite"));
        assert_eq!(check_positive("r", 0.5), Ok(0.5));
        assert!(matches!(
            check_positive("r", 0.0),
            Err(crate::DdafsError::NonPositive { name: "r", .. })
        ));
        assert!(matches!(
            check_positive("r", f64::INFINITY),
            Err(crate::DdafsError::NonFinite { name: "r", .. })
        ));
    }
}
