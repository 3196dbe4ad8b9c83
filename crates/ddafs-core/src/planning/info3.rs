//! S3's information-driven policy: the greedy choice of Eq. 1 among probes aimed at the
//! mesh's faces along their normals, in 6-DOF.
//!
//! The candidates are [`Feature`]s: the open-loop policy's (the footprint's sides, the
//! plate around it, the top) and, with `faces`, one point on each planar face of the mesh
//! that a probe along the face's normal can reach ([`face_features`]): the groove walls of
//! a V-block, the slopes of a chamfer. Each is probed at the most probable pose, as the
//! open-loop policy probes them.
//!
//! For every candidate the expected information gain (Eq. 2) is that of the sweep's
//! outcome, the distance the tip travels before it stops, over a systematic sub-sample of
//! the particles: for each, the time of impact of the tip's sphere against the mesh at
//! that particle's pose (parry3d's shape cast, [`Sweep3::time_of_impact`]) and, when the
//! scene has it, against the plate (the particle's z = 0 plane). Outcomes are binned and
//! the noise enters as in S2 ([`super::info_gain`]): `I = H(Z) − P(contact) · H(K)`. The
//! motion cost is the path from the tip to the probe's start plus the probe (Eq. 1's
//! `C_m`), the computation cost the particles in the probe's reach times a cost per
//! particle (`C_c`), both normalised by the costliest candidate. Candidates likely to start
//! inside the scene are dropped.
//!
//! The sub-sample makes a decision cost `hypotheses × candidates` casts instead of
//! `particles × candidates`; docs/mesh.md measures how often it changes the decision.

use rayon::prelude::*;

use crate::belief::ParticleBelief3;
use crate::error::{check_positive, DdafsError, Result};
use crate::geometry::pose3::{Isometry3, Point3, Vector3};
use crate::geometry::{Bounds, Mesh, Sweep3};
use crate::math::Real;
use crate::planning::impact::Impact;
use crate::planning::info_gain::{gain_from, subsample, Histogram};
use crate::planning::probes3::{probe_fits_table, Feature};
use crate::planning::reward::{score, RewardTerms, RewardWeights};

/// How far out [`face_features`] checks that a probe reaches its face, metres.
const FACE_STANDOFF: Real = 0.03;

/// The largest number of planar faces [`face_features`] returns (the largest by area).
pub const MAX_FACE_FEATURES: usize = 32;

/// One point on each planar face of `mesh` (triangles sharing an edge and a plane, merged)
/// that a tip of `radius` coming along the face's normal touches there: the centroid of the
/// first of its (up to eight) largest triangles that a cast along the normal from 30 mm
/// outside meets within 1 mm (a face hidden by another, or too small for the tip, is left
/// out).
/// Faces facing down (a normal below −0.5 in z: the base and overhangs the plate hides)
/// are left out. At most [`MAX_FACE_FEATURES`], the largest first.
pub fn face_features(mesh: &Mesh, radius: Real) -> Result<Vec<Feature>> {
    check_positive("radius", radius)?;
    let tris = mesh.triangles();
    let vs = mesh.vertices();
    let n = tris.len();
    // Union-find over triangles sharing an edge and (nearly) a plane.
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    let normal = |t: usize| mesh.face_normal(t as u32).unwrap_or(Vector3::z());
    let mut edges: std::collections::HashMap<(u32, u32), usize> =
        std::collections::HashMap::with_capacity(3 * n);
    for (t, tri) in tris.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            let key = (a.min(b), a.max(b));
            if let Some(&u) = edges.get(&key) {
                let (nu, nt) = (normal(u), normal(t));
                let plane = (vs[tris[u][0] as usize] - vs[tri[0] as usize])
                    .dot(&nt)
                    .abs();
                if nu.dot(&nt) > 1.0 - 1e-9 && plane < 1e-9 {
                    let (ru, rt) = (find(&mut parent, u), find(&mut parent, t));
                    parent[ru] = rt;
                }
            } else {
                edges.insert(key, t);
            }
        }
    }
    // Per face: its area and its triangles, largest first.
    let area = |t: usize| {
        let [a, b, c] = tris[t].map(|i| vs[i as usize]);
        0.5 * (b - a).cross(&(c - a)).norm()
    };
    let mut faces: std::collections::BTreeMap<usize, (Real, Vec<(Real, usize)>)> =
        Default::default();
    for t in 0..n {
        let r = find(&mut parent, t);
        let a = area(t);
        let e = faces.entry(r).or_insert((0.0, Vec::new()));
        e.0 += a;
        e.1.push((a, t));
    }
    let mut list: Vec<(Real, Vec<(Real, usize)>)> = faces.into_values().collect();
    for f in &mut list {
        f.1.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.1.cmp(&y.1)));
    }
    list.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.1[0].1.cmp(&y.1[0].1)));
    let mut out = Vec::new();
    for (_, members) in list {
        let nrm = normal(members[0].1);
        if nrm.z < -0.5 {
            continue;
        }
        // The first of the face's largest triangles whose centroid a probe reaches (a
        // sphere in a groove's corner touches the other wall first).
        for &(_, t) in members.iter().take(8) {
            let [a, b, c] = tris[t].map(|i| vs[i as usize]);
            let p = Point3::from((a.coords + b.coords + c.coords) / 3.0);
            // As a probe comes: from a standoff of 30 mm beyond the tip's touch.
            let from = p + nrm * (radius + FACE_STANDOFF);
            let Ok(s) = Sweep3::new(from, p - nrm * radius, radius) else {
                continue;
            };
            let Some(hit) = s.cast(mesh, &Isometry3::identity()) else {
                continue;
            };
            if hit.travel > 0.0 && (hit.centre - (p + nrm * radius)).norm() < 1e-3 {
                out.push(Feature {
                    point: p,
                    normal: nrm,
                });
                break;
            }
        }
        if out.len() == MAX_FACE_FEATURES {
            break;
        }
    }
    Ok(out)
}

/// What S3's information-driven policy chose.
#[derive(Clone, Debug, PartialEq)]
pub struct Choice3 {
    /// The chosen candidate's index in [`FeatureInfoPolicy::candidates`].
    pub index: usize,
    /// Its probe.
    pub sweep: Sweep3,
    /// Its terms of Eq. 1.
    pub terms: RewardTerms,
    /// Every candidate probed this time (index, terms); those dropped for `p_blocked` have
    /// a reward of −∞.
    pub scored: Vec<(usize, RewardTerms)>,
}

/// S3's information-driven policy (Eq. 1–3).
#[derive(Clone, Debug, PartialEq)]
pub struct FeatureInfoPolicy {
    candidates: Vec<Feature>,
    standoff: Real,
    depth: Real,
    /// Particles the gain is estimated from (systematic sub-sample on the weights).
    pub hypotheses: usize,
    /// Width of the outcome bins along the probe, metres.
    pub resolution: Real,
    /// Standard deviation of the observed stop along the probe, metres.
    pub noise: Real,
    /// The weights of Eq. 1.
    pub weights: RewardWeights,
    /// Candidates whose probability of a blocked start exceeds this are dropped.
    pub max_blocked: Real,
    /// Whether the plate is part of the scene (as S3's models say).
    pub plate: bool,
    /// Update cost per particle in reach, seconds (for `C_c`).
    pub per_element_s: Real,
}

impl FeatureInfoPolicy {
    /// The policy over `candidates` (at least one) probed from `standoff` outside to `depth`
    /// inside, the gain from `hypotheses` particles with bins and noise of `sigma`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        candidates: Vec<Feature>,
        standoff: Real,
        depth: Real,
        hypotheses: usize,
        sigma: Real,
        weights: RewardWeights,
        max_blocked: Real,
        plate: bool,
    ) -> Result<Self> {
        check_positive("standoff", standoff)?;
        check_positive("depth", depth)?;
        check_positive("sigma", sigma)?;
        weights.validate()?;
        if candidates.is_empty() {
            return Err(DdafsError::InvalidArgument {
                name: "features",
                reason: "the information-driven policy needs at least one candidate".into(),
            });
        }
        if hypotheses == 0 {
            return Err(DdafsError::InvalidArgument {
                name: "hypotheses",
                reason: "must be at least 1, got 0".into(),
            });
        }
        if !(0.0..=1.0).contains(&max_blocked) {
            return Err(DdafsError::InvalidArgument {
                name: "max_blocked",
                reason: format!("must be within [0, 1], got {max_blocked}"),
            });
        }
        Ok(Self {
            candidates,
            standoff,
            depth,
            hypotheses,
            resolution: sigma,
            noise: sigma,
            weights,
            max_blocked,
            plate,
            per_element_s: 3e-6,
        })
    }

    /// The candidates.
    pub fn candidates(&self) -> &[Feature] {
        &self.candidates
    }

    /// The outcome of `sweep` against `mesh` (and the plate) at the particle pose `iso`.
    fn outcome(&self, sweep: &Sweep3, mesh: &Mesh, iso: &Isometry3) -> Impact {
        let mut t = sweep.time_of_impact(mesh, iso);
        if self.plate {
            let r = sweep.radius();
            let z0 = iso.inverse_transform_point(&sweep.start()).z;
            let dz = iso.inverse_transform_vector(&sweep.direction()).z;
            let tp = if z0 <= r {
                Some(0.0)
            } else if dz < 0.0 {
                Some((z0 - r) / -dz).filter(|t| *t <= sweep.length())
            } else {
                None
            };
            t = match (t, tp) {
                (Some(a), Some(b)) => Some(a.min(b)),
                (a, b) => a.or(b),
            };
        }
        match t {
            Some(t) if t <= 0.0 => Impact::Blocked,
            Some(t) => Impact::Contact(t),
            None => Impact::Free,
        }
    }

    /// The best probe for `belief` of `mesh`, aimed at the estimate `iso`, for a tip of
    /// `radius` last at `tip`: among the candidates whose probe fits `table` (as the
    /// open-loop policy's), the one of highest reward (Eq. 1) whose chance of a blocked
    /// start is at most `max_blocked` (if none is, the one least likely blocked); `None`
    /// if no candidate fits the table. Deterministic whatever the thread count.
    pub fn plan(
        &self,
        belief: &ParticleBelief3,
        mesh: &Mesh,
        iso: &Isometry3,
        radius: Real,
        table: &Bounds,
        tip: Option<Point3>,
    ) -> Option<Choice3> {
        let probes: Vec<(usize, Sweep3)> = self
            .candidates
            .iter()
            .enumerate()
            .filter_map(|(i, f)| {
                let s = f.probe(iso, self.standoff, self.depth, radius).ok()?;
                probe_fits_table(f, &s, self.standoff, self.depth, radius, table).then_some((i, s))
            })
            .collect();
        if probes.is_empty() {
            return None;
        }
        let weights = belief.weights();
        let idx = subsample(&weights, self.hypotheses.min(belief.len()));
        let m = idx.len() as Real;
        let reach = mesh.bounding_radius() + radius;
        let total = belief.len() as Real;
        let mut terms: Vec<RewardTerms> = probes
            .iter()
            .map(|(_, s)| {
                let outcomes: Vec<(Impact, bool)> = idx
                    .par_iter()
                    .map(|&i| {
                        let p = belief.isometry(i).expect("subsample index in range");
                        let origin = Point3::from(p.translation.vector);
                        let near = segment_distance(&origin, s) <= reach;
                        (self.outcome(s, mesh, p), near)
                    })
                    .collect();
                let bins = ((s.length() / self.resolution).ceil().max(1.0) as usize).min(1 << 20);
                let mut h = Histogram::new(bins);
                let mut near = 0usize;
                for (o, n) in &outcomes {
                    h.record(1.0, *o, self.resolution);
                    near += usize::from(*n);
                }
                let (gain, p_contact, _, p_blocked) = gain_from(&h, m, self.resolution, self.noise);
                RewardTerms {
                    information: gain,
                    motion: 0.0,
                    computation: 0.0,
                    motion_raw: tip.map_or(0.0, |t| (s.start() - t).norm()) + s.length(),
                    computation_s: near as Real / m * total * self.per_element_s,
                    p_blocked,
                    p_contact,
                    reward: 0.0,
                }
            })
            .collect();
        let mut keep: Vec<usize> = (0..terms.len())
            .filter(|&k| terms[k].p_blocked <= self.max_blocked)
            .collect();
        if keep.is_empty() {
            // Every probe is likely to start inside the scene at some particle: the least
            // likely one (the first on ties), rather than none.
            let k = (0..terms.len())
                .min_by(|&a, &b| terms[a].p_blocked.total_cmp(&terms[b].p_blocked))?;
            keep.push(k);
        }
        let mut kept: Vec<RewardTerms> = keep.iter().map(|&k| terms[k]).collect();
        let best = score(&mut kept, &self.weights)?;
        for (j, &k) in keep.iter().enumerate() {
            terms[k] = kept[j];
        }
        for (k, t) in terms.iter_mut().enumerate() {
            if !keep.contains(&k) {
                t.reward = Real::NEG_INFINITY;
            }
        }
        let k = keep[best];
        Some(Choice3 {
            index: probes[k].0,
            sweep: probes[k].1,
            terms: terms[k],
            scored: probes.iter().map(|(i, _)| *i).zip(terms).collect(),
        })
    }
}

/// Distance from `p` to the sweep's axis.
fn segment_distance(p: &Point3, s: &Sweep3) -> Real {
    let (a, b) = (s.start(), s.end());
    let ab = b - a;
    let t = ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
    (p - (a + ab * t)).norm()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::belief::Models3;
    use crate::geometry::pose3::Pose3;
    use crate::models::{ContactModel3, NoContactModel3};
    use crate::planning::auto_features;
    use std::sync::Arc;

    const R: Real = 0.0125;

    fn vblock() -> Mesh {
        Mesh::v_block(0.16, 0.10, 0.10, 0.05, 0.025, 0.03).unwrap()
    }

    fn models() -> Models3 {
        Models3 {
            contact: ContactModel3::new(0.005, 6f64.to_radians()).unwrap(),
            no_contact: NoContactModel3::new(0.005).unwrap(),
            plate: true,
            grid: None,
        }
    }

    #[test]
    fn face_features_reach_every_upward_face_and_the_groove() {
        let m = vblock();
        let f = face_features(&m, R).unwrap();
        for ft in &f {
            // The tip one radius out along the normal touches the mesh there.
            let centre = ft.point + ft.normal * R;
            assert!((m.signed_distance(&centre) - R).abs() < 1e-6, "{ft:?}");
            assert!(ft.normal.z >= -0.5);
        }
        // The groove's slanted walls are among them (neither vertical nor level).
        let slanted = f
            .iter()
            .filter(|ft| ft.normal.z.abs() > 0.1 && ft.normal.z.abs() < 0.99)
            .count();
        assert!(slanted >= 2, "{f:?}");
        // A box: its top and four sides, not its base.
        let b = face_features(&Mesh::cuboid(0.2, 0.1, 0.05).unwrap(), R).unwrap();
        assert_eq!(b.len(), 5, "{b:?}");
        assert!(b.iter().all(|ft| ft.normal.z > -0.5));
        assert!(face_features(&m, 0.0).is_err());
    }

    #[test]
    fn the_gain_goes_where_the_belief_disagrees() {
        let m = Arc::new(vblock());
        let truth = Pose3::new(0.25, 0.4, 0.004, 0.01, -0.02, 0.6).unwrap();
        let table = Bounds::new(0.0, 0.0, 0.5, 0.8).unwrap();
        // Particles spread in z alone: probes from above tell them apart; a side at half
        // height does not (every particle puts the side at the same place).
        let poses: Vec<Pose3> = (0..200)
            .map(|i| {
                let dz = (i as Real / 199.0 - 0.5) * 0.02;
                Pose3::new(
                    truth.x,
                    truth.y,
                    truth.z + dz,
                    truth.roll,
                    truth.pitch,
                    truth.yaw,
                )
                .unwrap()
            })
            .collect();
        let belief = ParticleBelief3::new(m.clone(), &poses, R, models()).unwrap();
        let feats = auto_features(&m, R).unwrap();
        let p = FeatureInfoPolicy::new(
            feats.clone(),
            0.02,
            0.03,
            200,
            0.002,
            RewardWeights::default(),
            0.2,
            true,
        )
        .unwrap();
        let iso = truth.to_isometry();
        let c = p.plan(&belief, &m, &iso, R, &table, None).unwrap();
        let chosen = &p.candidates()[c.index];
        assert!(chosen.normal.z > 0.9, "a probe from above, got {chosen:?}");
        let side = c
            .scored
            .iter()
            .find(|(i, _)| p.candidates()[*i].normal.z.abs() < 1e-9)
            .unwrap()
            .1;
        // (Not zero: outcomes that straddle a bin's edge split in two.)
        assert!(
            side.information < 0.2 * c.terms.information,
            "{side:?} vs {:?}",
            c.terms
        );
        // The same choice on a sub-sample of 50 and every time.
        let q = FeatureInfoPolicy {
            hypotheses: 50,
            ..p.clone()
        };
        let c50 = q.plan(&belief, &m, &iso, R, &table, None).unwrap();
        assert_eq!(c50.index, c.index);
        assert_eq!(q.plan(&belief, &m, &iso, R, &table, None), Some(c50));
        // One pose: every outcome is certain and no candidate has any gain.
        let one = ParticleBelief3::new(m.clone(), &[truth], R, models()).unwrap();
        let c1 = p.plan(&one, &m, &iso, R, &table, None).unwrap();
        assert!(c1.scored.iter().all(|(_, t)| t.information < 1e-12));
    }

    #[test]
    fn bad_settings_are_refused() {
        let f = auto_features(&vblock(), R).unwrap();
        let w = RewardWeights::default();
        assert!(FeatureInfoPolicy::new(Vec::new(), 0.02, 0.03, 10, 0.002, w, 0.2, true).is_err());
        assert!(FeatureInfoPolicy::new(f.clone(), 0.02, 0.03, 0, 0.002, w, 0.2, true).is_err());
        assert!(FeatureInfoPolicy::new(f.clone(), 0.02, 0.03, 10, 0.002, w, 1.5, true).is_err());
        assert!(FeatureInfoPolicy::new(f, 0.0, 0.03, 10, 0.002, w, 0.2, true).is_err());
    }
}
