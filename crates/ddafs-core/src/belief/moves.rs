//! Resample-move's schedule: which resampled particles make the Metropolis–Hastings moves,
//! and when the moves stop. Shared by the 2-D belief (S2) and the 6-DOF belief (S3).
//!
//! The paper's filter has no moves; ddafs's resample-move (Gilks & Berzuini, JRSS B 2001)
//! moves every resampled particle `move_steps` times by default. Both options here spend
//! fewer proposals, so they change results, and each is selectable on its own
//! ([`ResampleConfig::move_particles`], [`ResampleConfig::move_until_accepted`]); the default
//! is the previous schedule, bit for bit.

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::belief::resample::ResampleConfig;
use crate::math::Real;

/// Which resampled particles make the moves.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MoveParticles {
    /// Every resampled particle (the default).
    #[default]
    All,
    /// Only the second and later copies of each particle that the systematic resampling
    /// selected more than once. The first copy keeps its pose: it is already a draw from
    /// the weighted particles, and the moves exist to separate the copies (resampling
    /// leaves them on one pose). The kernel still leaves the posterior invariant (it is
    /// the identity for some particles, chosen by the resampling, not by their poses).
    Copies,
}

impl MoveParticles {
    /// Whether this is [`All`](Self::All) (for skipping the field when serialising).
    pub fn is_all(&self) -> bool {
        *self == MoveParticles::All
    }

    /// The particles that move after a systematic resampling that selected the ancestors
    /// `idx` (non-decreasing): `None` when all of them do.
    pub(crate) fn mask(self, idx: &[usize]) -> Option<Vec<bool>> {
        match self {
            MoveParticles::All => None,
            MoveParticles::Copies => Some(
                idx.iter()
                    .enumerate()
                    .map(|(k, &i)| k > 0 && idx[k - 1] == i)
                    .collect(),
            ),
        }
    }
}

/// What [`run_moves`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct MoveSummary {
    /// Move steps made.
    pub(crate) steps: usize,
    /// Particles that made them.
    pub(crate) moving: usize,
    /// Proposals accepted, over every step.
    pub(crate) accepted: usize,
}

/// Makes `config`'s move steps over `n` resampled particles with ancestors `idx`:
/// `step(seed, mask)` makes one step (each particle's draws from `seed` and its index;
/// `mask[i]` false: particle `i` stays) and returns how many proposals it accepted.
///
/// At most `config.move_steps` steps, each with a seed drawn from `rng`; with
/// `move_until_accepted = a`, the steps stop once the accepted proposals reach `a` per
/// moving particle. No step is made when no particle moves.
pub(crate) fn run_moves<R: Rng + ?Sized>(
    config: &ResampleConfig,
    idx: &[usize],
    rng: &mut R,
    mut step: impl FnMut(u64, Option<&[bool]>) -> usize,
) -> MoveSummary {
    let mask = config.move_particles.mask(idx);
    let moving = mask
        .as_ref()
        .map_or(idx.len(), |m| m.iter().filter(|&&b| b).count());
    let mut s = MoveSummary {
        moving,
        ..MoveSummary::default()
    };
    if moving == 0 {
        return s;
    }
    let enough = config.move_until_accepted.map(|a| a * moving as Real);
    for _ in 0..config.move_steps {
        let seed = rng.random::<u64>();
        s.accepted += step(seed, mask.as_deref());
        s.steps += 1;
        if enough.is_some_and(|e| s.accepted as Real >= e) {
            break;
        }
    }
    s
}

/// Checks `move_until_accepted`: positive and finite when given.
pub(crate) fn validate(config: &ResampleConfig) -> crate::error::Result<()> {
    if let Some(a) = config.move_until_accepted {
        crate::error::check_positive("move_until_accepted", a)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn copies_mask_marks_the_later_copies_only() {
        let idx = [0, 0, 0, 2, 3, 3, 7];
        assert_eq!(MoveParticles::All.mask(&idx), None);
        assert_eq!(
            MoveParticles::Copies.mask(&idx).unwrap(),
            vec![false, true, true, false, false, true, false]
        );
    }

    #[test]
    fn moves_stop_once_enough_are_accepted() {
        let cfg = ResampleConfig {
            move_steps: 5,
            move_until_accepted: Some(1.5),
            ..ResampleConfig::default()
        };
        let idx: Vec<usize> = (0..10).collect();
        // 6 of 10 accepted per step: 6, 12, 18 ≥ 15 after the third step.
        let s = run_moves(&cfg, &idx, &mut ChaCha8Rng::seed_from_u64(1), |_, m| {
            assert!(m.is_none());
            6
        });
        assert_eq!((s.steps, s.moving, s.accepted), (3, 10, 18));
        // Without the budget, every step.
        let all = ResampleConfig {
            move_until_accepted: None,
            ..cfg
        };
        let s = run_moves(&all, &idx, &mut ChaCha8Rng::seed_from_u64(1), |_, _| 6);
        assert_eq!(s.steps, 5);
        // Never more than move_steps, however few are accepted.
        let s = run_moves(&cfg, &idx, &mut ChaCha8Rng::seed_from_u64(1), |_, _| 0);
        assert_eq!(s.steps, 5);
    }

    #[test]
    fn the_budget_counts_the_moving_particles_only() {
        let cfg = ResampleConfig {
            move_steps: 5,
            move_particles: MoveParticles::Copies,
            move_until_accepted: Some(2.0),
            ..ResampleConfig::default()
        };
        // Four moving particles (the later copies): 8 accepted proposals are enough.
        let idx = [0, 0, 0, 1, 2, 2, 2];
        let s = run_moves(&cfg, &idx, &mut ChaCha8Rng::seed_from_u64(3), |_, m| {
            assert_eq!(m.unwrap().iter().filter(|&&b| b).count(), 4);
            3
        });
        assert_eq!((s.steps, s.moving, s.accepted), (3, 4, 9));
        // No copies: no step, and no seed drawn.
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let s = run_moves(&cfg, &[0, 1, 2], &mut rng, |_, _| unreachable!());
        assert_eq!(s.steps, 0);
        assert_eq!(rng, ChaCha8Rng::seed_from_u64(3));
    }

    #[test]
    fn the_seeds_are_the_same_draws_as_before() {
        // The default schedule draws one seed per step from the generator, as resample-move
        // always did, so its results are unchanged.
        let cfg = ResampleConfig {
            move_steps: 3,
            ..ResampleConfig::default()
        };
        let mut seeds = Vec::new();
        run_moves(
            &cfg,
            &[0, 0, 1],
            &mut ChaCha8Rng::seed_from_u64(5),
            |s, _| {
                seeds.push(s);
                0
            },
        );
        let mut r = ChaCha8Rng::seed_from_u64(5);
        let want: Vec<u64> = (0..3).map(|_| r.random::<u64>()).collect();
        assert_eq!(seeds, want);
    }

    #[test]
    fn a_bad_budget_is_named() {
        for bad in [0.0, -1.0, Real::NAN, Real::INFINITY] {
            let cfg = ResampleConfig {
                move_until_accepted: Some(bad),
                ..ResampleConfig::default()
            };
            let e = validate(&cfg).unwrap_err().to_string();
            assert!(e.contains("move_until_accepted"), "{e}");
        }
    }
}
