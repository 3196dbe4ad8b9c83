//! S2's information-driven policy: the greedy choice of Eq. 1 among face-aimed candidates.
//!
//! Each step builds the candidate set ([`CandidateSet`]) around the belief's mean and up to
//! [`InfoPolicy::modes`] distinct modes of it (clusters of a systematic sample of the
//! particles, heaviest first, those at the mean left out; see [`InfoPolicy::anchors`]): a
//! multimodal belief's mean may sit between its modes. For every candidate it computes the expected information gain (Eq. 2), the
//! motion cost from the tip's position and the computation cost, drops candidates likely
//! to start inside the object, and returns the one with the highest reward (Eq. 1). A face
//! whose position the belief already knows yields outcomes every particle agrees on, so its
//! gain is near zero: the policy does not keep touching it, which is the open-loop failure
//! the paper reports.

use serde::Serialize;

use crate::belief::ParticleBelief;
use crate::error::{check_positive, DdafsError, Result};
use crate::geometry::Bounds;
use crate::math::{wrap_to_period, Point2, Pose2, Real};
use crate::planning::candidates::{Candidate, CandidateSet};
use crate::planning::info_gain::{subsample, GainConfig};
use crate::planning::reward::{raw_terms, score, MotionCost, RewardTerms, RewardWeights};

/// The information-driven policy's settings and state.
#[derive(Clone, Debug, PartialEq)]
pub struct InfoPolicy {
    /// How candidates are built.
    pub candidates: CandidateSet,
    /// How the gain is estimated.
    pub gain: GainConfig,
    /// The weights of Eq. 1.
    pub weights: RewardWeights,
    /// How motion is costed.
    pub motion: MotionCost,
    /// Candidates whose probability of starting inside the object exceeds this are dropped.
    pub max_blocked: Real,
    /// Measured update cost per hypothesis in reach, seconds (for `C_c`).
    pub per_element_s: Real,
    /// Candidates are built around the mean and up to this many distinct modes of the
    /// belief (0: the mean alone, the paper's set).
    pub modes: usize,
    back_off: Real,
}

/// What the policy chose, with every candidate it scored.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Choice {
    /// The chosen candidate.
    pub candidate: Candidate,
    /// Its reward terms.
    pub terms: RewardTerms,
    /// Every candidate, in order, with its terms: those kept scored among themselves, those
    /// dropped for their `p_blocked` with a reward of −∞.
    pub scored: Vec<(Candidate, RewardTerms)>,
}

impl InfoPolicy {
    /// A policy with these settings. Errors on invalid ones.
    pub fn new(
        candidates: CandidateSet,
        gain: GainConfig,
        weights: RewardWeights,
        motion: MotionCost,
        max_blocked: Real,
        per_element_s: Real,
    ) -> Result<Self> {
        candidates.validate()?;
        gain.validate()?;
        weights.validate()?;
        motion.validate()?;
        if !(0.0..=1.0).contains(&max_blocked) {
            return Err(DdafsError::InvalidArgument {
                name: "max_blocked",
                reason: format!("must be within [0, 1], got {max_blocked}"),
            });
        }
        check_positive("per_element_s", per_element_s)?;
        Ok(Self {
            candidates,
            gain,
            weights,
            motion,
            max_blocked,
            per_element_s,
            modes: 3,
            back_off: 1.0,
        })
    }

    /// The reward terms of given candidates for `belief`, with the tip at `tip`, scored
    /// (normalised against the costliest of them).
    pub fn evaluate(
        &self,
        belief: &ParticleBelief,
        candidates: &[Candidate],
        tip: Option<Point2>,
    ) -> Result<Vec<RewardTerms>> {
        let mut terms = self.raw(belief, candidates, tip)?;
        score(&mut terms, &self.weights);
        Ok(terms)
    }

    fn raw(
        &self,
        belief: &ParticleBelief,
        candidates: &[Candidate],
        tip: Option<Point2>,
    ) -> Result<Vec<RewardTerms>> {
        let sweeps: Vec<_> = candidates.iter().map(|c| c.sweep).collect();
        raw_terms(
            belief,
            &sweeps,
            tip,
            &self.gain,
            &self.motion,
            self.per_element_s,
        )
    }

    /// The same policy building candidates around the mean and up to `modes` modes.
    pub fn with_modes(mut self, modes: usize) -> Self {
        self.modes = modes;
        self
    }

    /// The poses candidates are built around: the belief's mean, then up to `modes`
    /// distinct modes, heaviest first. A mode is a cluster of a deterministic systematic
    /// sample of 64 particles (same cluster: within 4 bins in position and 10° in yaw,
    /// modulo the shape's symmetry); clusters that hold less than 5% of the sample or lie
    /// at the mean are left out. The mean of a multimodal belief lies between its modes;
    /// candidates aimed at each mode's faces are those that can tell them apart.
    pub fn anchors(&self, belief: &ParticleBelief) -> Vec<Pose2> {
        let mean = belief.mean();
        let mut out = vec![mean];
        if self.modes == 0 {
            return out;
        }
        let period = belief.shape().yaw_period();
        let near_pos = 4.0 * self.gain.resolution;
        let near_yaw = 10f64.to_radians();
        let close = |a: &Pose2, b: &Pose2| {
            (a.x - b.x).hypot(a.y - b.y) < near_pos
                && wrap_to_period(a.yaw - b.yaw, period).abs() < near_yaw
        };
        let w = belief.weights();
        let sample = subsample(&w, 64);
        let mut clusters: Vec<(Pose2, usize)> = Vec::new();
        for &i in &sample {
            let p = belief.pose(i);
            match clusters.iter_mut().find(|(c, _)| close(c, &p)) {
                Some(c) => c.1 += 1,
                None => clusters.push((p, 1)),
            }
        }
        // Heaviest first; ties keep sample order (deterministic).
        clusters.sort_by_key(|c| std::cmp::Reverse(c.1));
        for (p, n) in clusters {
            if out.len() > self.modes {
                break;
            }
            if n * 20 >= sample.len() && !out.iter().any(|a| close(a, &p)) {
                out.push(p);
            }
        }
        out
    }

    /// The candidate set for `belief`: the faces of each of its [`anchors`](Self::anchors).
    pub fn candidate_set(
        &self,
        belief: &ParticleBelief,
        table: Option<&Bounds>,
    ) -> Result<Vec<Candidate>> {
        let shape = belief.shape();
        let set = CandidateSet {
            standoff: self.candidates.standoff * self.back_off,
            ..self.candidates.clone()
        };
        let mut out = Vec::new();
        for a in self.anchors(belief) {
            out.extend(set.generate(shape, &a, belief.radius(), table)?);
        }
        Ok(out)
    }

    /// Chooses the next sweep (Eq. 1, horizon 1). Candidates likely to start inside the
    /// object are dropped; if every candidate is, the least likely one is taken.
    ///
    /// Errors: no candidate at all (every start off the table).
    pub fn choose(
        &self,
        belief: &ParticleBelief,
        table: Option<&Bounds>,
        tip: Option<Point2>,
    ) -> Result<Choice> {
        let cands = self.candidate_set(belief, table)?;
        if cands.is_empty() {
            return Err(DdafsError::InvalidArgument {
                name: "candidates",
                reason: "every candidate sweep starts off the table".into(),
            });
        }
        let mut all = self.raw(belief, &cands, tip)?;
        let keep: Vec<usize> = (0..cands.len())
            .filter(|&i| all[i].p_blocked <= self.max_blocked)
            .collect();
        let pool = if keep.is_empty() {
            let least = (0..cands.len())
                .min_by(|&a, &b| all[a].p_blocked.total_cmp(&all[b].p_blocked))
                .expect("non-empty");
            vec![least]
        } else {
            keep
        };
        // Eq. 1 among the candidates kept, normalised against the costliest of them; the
        // dropped ones keep their unnormalised terms and no reward.
        let mut t: Vec<RewardTerms> = pool.iter().map(|&i| all[i]).collect();
        let b = score(&mut t, &self.weights).expect("non-empty");
        for r in all.iter_mut() {
            r.reward = Real::NEG_INFINITY;
        }
        for (k, &i) in pool.iter().enumerate() {
            all[i] = t[k];
        }
        let pick = pool[b];
        Ok(Choice {
            candidate: cands[pick],
            terms: all[pick],
            scored: cands.into_iter().zip(all).collect(),
        })
    }

    /// The last sweep was blocked at its start: plan from twice the standoff. Returns
    /// false once it has grown past 64 times its base.
    pub fn back_off(&mut self) -> bool {
        self.back_off *= 2.0;
        self.back_off <= 64.0
    }

    /// A sweep ran: back to the base standoff.
    pub fn reset(&mut self) {
        self.back_off = 1.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::ConvexPolygon;
    use crate::math::Pose2;
    use crate::models::ContactModel;

    fn policy(weights: RewardWeights) -> InfoPolicy {
        InfoPolicy::new(
            CandidateSet::paper(0.1, 0.3),
            GainConfig::new(0.005).unwrap(),
            weights,
            MotionCost::Length,
            0.05,
            90e-9,
        )
        .unwrap()
    }

    #[test]
    fn aims_at_the_faces_whose_position_is_unknown() {
        // x uncertain by ±3 cm, y and yaw known: only the ±x faces are informative.
        let shape = ConvexPolygon::rectangle(0.2, 0.1).unwrap();
        let poses: Vec<Pose2> = (0..2000)
            .map(|i| Pose2::new(0.47 + 0.06 * (i as Real / 2000.0), 0.5, 0.0).unwrap())
            .collect();
        let b = ParticleBelief::new(&shape, &poses, 0.01, None, ContactModel::PAPER).unwrap();
        let p = policy(RewardWeights {
            information: 1.0,
            motion: 0.0,
            computation: 0.0,
        });
        let c = p.choose(&b, None, None).unwrap();
        // Faces 1 and 3 of the rectangle are its ±x faces.
        assert!(c.candidate.face == 1 || c.candidate.face == 3, "{c:?}");
        assert!(c.terms.information > 1.0);
        for (cand, t) in &c.scored {
            if cand.face == 0 || cand.face == 2 {
                assert!(t.information < 1e-9, "{cand:?} {t:?}");
            }
        }
        // With the tip beside the -x face and motion weighed in, it takes the near one.
        let near_minus_x = Some(Point2::new(0.2, 0.5));
        let p = policy(RewardWeights {
            information: 1.0,
            motion: 1.0,
            computation: 0.0,
        });
        let c = p.choose(&b, None, near_minus_x).unwrap();
        assert_eq!(c.candidate.face, 3, "{c:?}");
        let near_plus_x = Some(Point2::new(0.8, 0.5));
        let c = p.choose(&b, None, near_plus_x).unwrap();
        assert_eq!(c.candidate.face, 1, "{c:?}");
    }

    #[test]
    fn candidates_aim_at_each_mode_of_a_bimodal_belief() {
        // Two modes a quarter turn apart at the same place: the mean's yaw lies between
        // them and aims at neither.
        let shape = ConvexPolygon::rectangle(0.2, 0.1).unwrap();
        let mut poses = vec![Pose2::new(0.5, 0.5, 0.0).unwrap(); 500];
        poses.extend(vec![Pose2::new(0.5, 0.5, 1.2).unwrap(); 500]);
        let b = ParticleBelief::new(&shape, &poses, 0.01, None, ContactModel::PAPER).unwrap();
        let p = policy(RewardWeights::default());
        let a = p.anchors(&b);
        assert_eq!(a.len(), 3, "{a:?}");
        assert!((a[0].yaw - 0.6).abs() < 1e-9, "{a:?}");
        assert!(
            a[1].yaw.abs() < 1e-12 && (a[2].yaw - 1.2).abs() < 1e-12,
            "{a:?}"
        );
        assert_eq!(p.candidate_set(&b, None).unwrap().len(), 12);
        let paper = policy(RewardWeights::default()).with_modes(0);
        assert_eq!(paper.anchors(&b).len(), 1);
        assert_eq!(paper.candidate_set(&b, None).unwrap().len(), 4);
        // A belief with one mode adds nothing beside its mean.
        let one =
            ParticleBelief::new(&shape, &poses[..500], 0.01, None, ContactModel::PAPER).unwrap();
        assert_eq!(p.anchors(&one).len(), 1);
    }

    #[test]
    fn rejects_bad_settings() {
        let bad = InfoPolicy::new(
            CandidateSet::paper(0.1, 0.3),
            GainConfig::new(0.005).unwrap(),
            RewardWeights::default(),
            MotionCost::Length,
            1.5,
            90e-9,
        );
        assert!(bad.unwrap_err().to_string().contains("max_blocked"));
    }
}
