//! The 6-DOF task (`plate-6dof`) through the public API: its spec's validation, the
//! joint-faces contact likelihood against a brute force, the support plate in the 6-DOF
//! likelihoods, `ParticleBelief3::extend_history`, and `Localizer3` end to end with an
//! exact in-test sensor (a sphere cast against the mesh and a closed-form cast against the
//! plate).

mod plate;
use plate::{sense, small_task, small_task_text, table, v_block};

use std::f64::consts::PI;

use ddafs_core::belief::{Evidence3, Models3, ParticleBelief3};
use ddafs_core::geometry::pose3::{rotation_error, translation_error, Isometry3};
use ddafs_core::geometry::{Mesh, Point3, Pose3, Sweep3, Vector3};
use ddafs_core::models::{Contact3, ContactModel3, NoContactModel3};
use ddafs_core::task::{EstimatorSpec, FinishReason, Localizer3, Observation3, PLATE_6DOF_TOML};
use ddafs_core::{DdafsError, Localizer, TaskSpec};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

// ---------------------------------------------------------------------------------------
// Helpers.

/// `text` with `from` replaced by `to`; `from` must occur exactly once.
fn edit(text: &str, from: &str, to: &str) -> String {
    assert_eq!(
        text.matches(from).count(),
        1,
        "{from:?} must occur exactly once in the task text"
    );
    text.replacen(from, to, 1)
}

fn err_of(text: &str) -> String {
    match TaskSpec::from_toml_str(text) {
        Ok(t) => panic!("the task was accepted: {t:?}"),
        Err(e) => e.to_string(),
    }
}

fn assert_names(text: &str, field: &str) {
    let e = err_of(text);
    assert!(e.contains(field), "the error should name {field:?}: {e}");
}

/// The plate task's text cut into its header with S1, S2, S3, and the sections after S3.
fn split_subtasks(text: &str) -> (String, String, String, String) {
    let parts: Vec<&str> = text.split("[[subtasks]]").collect();
    assert_eq!(parts.len(), 4, "three subtasks in the plate task");
    // The [consistency] section follows S3.
    let (s3, tail) = parts[3].split_at(parts[3].find("[consistency]").unwrap());
    (
        format!("{}[[subtasks]]{}", parts[0], parts[1]),
        format!("[[subtasks]]{}", parts[2]),
        format!("[[subtasks]]{s3}"),
        tail.to_string(),
    )
}

const S3_PRIOR: &str =
    "prior = { z = [-0.01, 0.01], roll_deg = [-3.0, 3.0], pitch_deg = [-3.0, 3.0] }\n";
const S3_RESAMPLING: &str = "resampling = { ess_threshold = 0.5, move_steps = 1 }";
const S3_POLICY: &str = "policy = { kind = \"features\", standoff = 0.02, depth = 0.03 }";

fn log_gauss(x: f64, sigma: f64) -> f64 {
    -0.5 * (x / sigma).powi(2) - sigma.ln() - 0.5 * (2.0 * PI).ln()
}

fn angle(a: &Vector3, b: &Vector3) -> f64 {
    a.cross(b).norm().atan2(a.dot(b))
}

/// Closest point of the triangle `a b c` to `p` (Ericson, Real-Time Collision Detection,
/// 5.1.5), by Voronoi regions.
fn closest_on_triangle(p: &Point3, a: &Point3, b: &Point3, c: &Point3) -> Point3 {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(&ap);
    let d2 = ac.dot(&ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return *a;
    }
    let bp = p - b;
    let d3 = ab.dot(&bp);
    let d4 = ac.dot(&bp);
    if d3 >= 0.0 && d4 <= d3 {
        return *b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let d5 = ab.dot(&cp);
    let d6 = ac.dot(&cp);
    if d6 >= 0.0 && d5 <= d6 {
        return *c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}

/// Per triangle: its distance to `p` and its unit outward normal (from the winding).
fn triangle_terms(mesh: &Mesh, p: &Point3) -> Vec<(f64, Vector3)> {
    let vs = mesh.vertices();
    mesh.triangles()
        .iter()
        .map(|&[i, j, k]| {
            let (a, b, c) = (vs[i as usize], vs[j as usize], vs[k as usize]);
            let d = (p - closest_on_triangle(p, &a, &b, &c)).norm();
            (d, (b - a).cross(&(c - a)).normalize())
        })
        .collect()
}

/// The closest feature's score: its signed distance and its normal cone.
fn closest_feature_score(mesh: &Mesh, p: &Point3, n: &Vector3, sp: f64, sn: f64) -> f64 {
    let proj = mesh.project(p);
    log_gauss(proj.signed_distance, sp) + log_gauss(mesh.normal_cone_angle(proj.feature, n), sn)
}

/// Random contacts near the surface of `mesh` at random poses: (pose, object-frame point,
/// object-frame unit normal, the contact in the table frame).
fn near_surface_contacts(
    mesh: &Mesh,
    n: usize,
    seed: u64,
) -> Vec<(Isometry3, Point3, Vector3, Contact3)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let vs = mesh.vertices();
    (0..n)
        .map(|i| {
            let iso = Pose3::new(
                rng.random_range(0.1..0.4),
                rng.random_range(0.1..0.6),
                rng.random_range(-0.01..0.01),
                rng.random_range(-0.1..0.1),
                rng.random_range(-0.1..0.1),
                rng.random_range(-PI..PI),
            )
            .unwrap()
            .to_isometry();
            // On a random triangle (a fifth of them at a vertex), pushed off by up to 6 mm.
            let t = mesh.triangles()[rng.random_range(0..mesh.triangles().len())];
            let s = if i % 5 == 0 {
                vs[t[rng.random_range(0..3)] as usize]
            } else {
                let (mut u, mut v) = (rng.random::<f64>(), rng.random::<f64>());
                if u + v > 1.0 {
                    (u, v) = (1.0 - u, 1.0 - v);
                }
                let (a, b, c) = (vs[t[0] as usize], vs[t[1] as usize], vs[t[2] as usize]);
                a + (b - a) * u + (c - a) * v
            };
            let off = Vector3::new(
                rng.random_range(-0.006..0.006),
                rng.random_range(-0.006..0.006),
                rng.random_range(-0.006..0.006),
            );
            let p = s + off;
            let nrm = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            )
            .normalize();
            let c = Contact3::new(iso * p, Some(iso * nrm)).unwrap();
            // The contact's normal as the model sees it (normalised in Contact3::new).
            let nrm = iso.inverse_transform_vector(&c.normal().unwrap());
            let p = iso.inverse_transform_point(&c.point());
            (iso, p, nrm, c)
        })
        .collect()
}

fn test_meshes() -> Vec<(&'static str, Mesh)> {
    vec![
        (
            "v-block",
            Mesh::v_block(0.16, 0.10, 0.10, 0.05, 0.025, 0.03).unwrap(),
        ),
        (
            "l-bracket",
            Mesh::l_bracket(0.08, 0.05, 0.05, 0.01).unwrap(),
        ),
    ]
}

fn truth5() -> Pose3 {
    Pose3::new(
        0.25,
        0.4,
        0.005,
        2f64.to_radians(),
        (-1.5f64).to_radians(),
        0.8,
    )
    .unwrap()
}

/// Runs `loc` with the exact sensor on the V-block at `truth` until it ends or `max`
/// observations were taken; the number taken.
fn drive(loc: &mut Localizer3, truth: &Pose3, max: usize) -> usize {
    let iso = truth.to_isometry();
    let mesh = loc.mesh().clone();
    let table = table();
    let mut k = 0;
    while k < max {
        let Some(a) = loc.next_action() else { break };
        let obs = sense(&mesh, &iso, &table, &a.sweep);
        loc.observe(&obs).unwrap();
        k += 1;
    }
    k
}

// ---------------------------------------------------------------------------------------
// 1. The task spec.

#[test]
fn plate_task_round_trips_and_is_refused_by_the_wrong_localizer() {
    let t = TaskSpec::builtin("plate-6dof").unwrap();
    assert!(t.is_spatial());
    assert_eq!(t.planar_count(), 2);
    assert_eq!(t.planar_height, Some(0.5));
    let back = TaskSpec::from_toml_str(&t.to_toml_string()).unwrap();
    assert_eq!(back, t);
    assert_eq!(TaskSpec::from_toml_str(PLATE_6DOF_TOML).unwrap(), t);

    // The planar part: two subtasks, planar DOFs, no planar_height, and valid on its own.
    let p = t.planar_part();
    assert_eq!(p.subtasks.len(), 2);
    assert!(p.dofs.iter().all(|d| d.is_planar()) && p.dofs.len() == 3);
    assert_eq!(p.planar_height, None);
    assert!(!p.is_spatial());
    p.validate().unwrap();

    let mesh = v_block();
    let e = Localizer::new(&t, mesh.footprint(), table(), 1)
        .err()
        .expect("the planar Localizer must refuse a 6-DOF task")
        .to_string();
    assert!(e.contains("Localizer3"), "{e}");

    let planar = TaskSpec::builtin("paper-rectangle").unwrap();
    assert!(!planar.is_spatial());
    let e = Localizer3::new(&planar, mesh.clone(), table(), 1)
        .err()
        .expect("Localizer3 must refuse a planar task")
        .to_string();
    assert!(e.contains("6-DOF") && e.contains("task"), "{e}");
    assert!(Localizer3::new(&t, mesh, table(), 1).is_ok());
}

#[test]
fn mesh_subtask_prior_rules_name_the_field() {
    // A mesh subtask without a prior.
    assert_names(&edit(PLATE_6DOF_TOML, S3_PRIOR, ""), "subtasks[2].prior");
    // A prior on a planar subtask (S2, then S1).
    let s2_prior = edit(
        PLATE_6DOF_TOML,
        "model = \"polygon\"\n",
        &format!("model = \"polygon\"\n{S3_PRIOR}"),
    );
    assert_names(&s2_prior, "subtasks[1].prior");
    let s1_prior = edit(
        PLATE_6DOF_TOML,
        "model = \"bounding-circle\"\n",
        &format!("model = \"bounding-circle\"\n{S3_PRIOR}"),
    );
    assert_names(&s1_prior, "subtasks[0].prior");
    // A bad prior range names its DOF.
    assert_names(
        &edit(PLATE_6DOF_TOML, "z = [-0.01, 0.01]", "z = [0.01, -0.01]"),
        "subtasks[2].prior.z",
    );
    assert_names(
        &edit(
            PLATE_6DOF_TOML,
            "roll_deg = [-3.0, 3.0]",
            "roll_deg = [-3.0, 95.0]",
        ),
        "subtasks[2].prior.roll_deg",
    );
    assert_names(
        &edit(
            PLATE_6DOF_TOML,
            "pitch_deg = [-3.0, 3.0]",
            "pitch_deg = [-3.0, nan]",
        ),
        "subtasks[2].prior.pitch_deg",
    );
}

#[test]
fn spatial_dofs_in_a_planar_subtask_name_target_dofs() {
    for dof in ["z", "roll", "pitch"] {
        let s2 = edit(
            PLATE_6DOF_TOML,
            "target_dofs = [\"x\", \"y\", \"yaw\"]",
            &format!("target_dofs = [\"x\", \"y\", \"yaw\", \"{dof}\"]"),
        );
        assert_names(&s2, "subtasks[1].target_dofs");
        let s1 = edit(
            PLATE_6DOF_TOML,
            "target_dofs = [\"x\", \"y\"]",
            &format!("target_dofs = [\"x\", \"{dof}\"]"),
        );
        assert_names(&s1, "subtasks[0].target_dofs");
    }
    // The mesh subtask may target them (the shipped task does).
    TaskSpec::from_toml_str(PLATE_6DOF_TOML).unwrap();
}

#[test]
fn planar_height_rules_name_the_field() {
    for bad in ["0.0", "1.0", "-0.2", "1.5", "nan", "inf"] {
        assert_names(
            &edit(
                PLATE_6DOF_TOML,
                "planar_height = 0.5 ",
                &format!("planar_height = {bad} "),
            ),
            "planar_height",
        );
    }
    for good in ["0.01", "0.99", "0.3"] {
        let t = TaskSpec::from_toml_str(&edit(
            PLATE_6DOF_TOML,
            "planar_height = 0.5 ",
            &format!("planar_height = {good} "),
        ))
        .unwrap();
        assert_eq!(t.planar_height, Some(good.parse().unwrap()));
    }
    // Absent on the 6-DOF task: allowed (0.5 is used).
    let none = edit(
        PLATE_6DOF_TOML,
        "planar_height = 0.5   # S1 and S2 sweep at half the mesh's height above the plate\n",
        "",
    );
    assert_eq!(TaskSpec::from_toml_str(&none).unwrap().planar_height, None);
    // On a planar task: refused, even at a valid value.
    let rect = format!(
        "planar_height = 0.5\n{}",
        ddafs_core::task::PAPER_RECTANGLE_TOML
    );
    assert_names(&rect, "planar_height");
    // The plate task without its mesh subtask is planar: planar_height is refused there.
    let (head, s2, _s3, tail) = split_subtasks(PLATE_6DOF_TOML);
    let no_s3 = format!("{head}{s2}{tail}").replace(
        "dofs = [\"x\", \"y\", \"yaw\", \"z\", \"roll\", \"pitch\"]",
        "dofs = [\"x\", \"y\", \"yaw\"]",
    );
    assert_names(&no_s3, "planar_height");
    let no_s3_ok = edit(
        &no_s3,
        "planar_height = 0.5   # S1 and S2 sweep at half the mesh's height above the plate\n",
        "",
    );
    assert!(!TaskSpec::from_toml_str(&no_s3_ok).unwrap().is_spatial());
}

#[test]
fn mesh_subtask_position_rules_name_the_field() {
    let (head, s2, s3, tail) = split_subtasks(PLATE_6DOF_TOML);
    // Shipped order is valid.
    TaskSpec::from_toml_str(&format!("{head}{s2}{s3}{tail}")).unwrap();
    // A second mesh subtask: the first is then not last.
    assert_names(&format!("{head}{s2}{s3}{s3}{tail}"), "subtasks");
    let e = err_of(&format!("{head}{s2}{s3}{s3}{tail}"));
    assert!(e.contains("last"), "{e}");
    // The mesh subtask between the grid and the particles.
    assert_names(&format!("{head}{s3}{s2}{tail}"), "subtasks");
    // The mesh subtask right after the grid (no particle subtask before it).
    let e = err_of(&format!("{head}{s3}{tail}"));
    assert!(e.contains("subtasks[1]"), "{e}");
    // The mesh subtask alone is a single 6-DOF stage (tests/single_stage.rs): valid.
    let header = head.split("[[subtasks]]").next().unwrap();
    let single = TaskSpec::from_toml_str(&format!("{header}{s3}{tail}")).unwrap();
    assert_eq!((single.subtasks.len(), single.planar_count()), (1, 0));
}

#[test]
fn annealing_is_the_6dof_beliefs_and_its_settings_name_the_field() {
    for (setting, field) in [
        (
            "anneal = { ess = 0.0 }",
            "subtasks[2].estimator.resampling.anneal.ess",
        ),
        (
            "anneal = { ess = 1.5 }",
            "subtasks[2].estimator.resampling.anneal.ess",
        ),
        (
            "anneal = { max_stages = 0 }",
            "subtasks[2].estimator.resampling.anneal.max_stages",
        ),
        (
            "anneal = { max_stages = 100000 }",
            "subtasks[2].estimator.resampling.anneal.max_stages",
        ),
    ] {
        assert_names(
            &edit(
                PLATE_6DOF_TOML,
                S3_RESAMPLING,
                &format!("resampling = {{ ess_threshold = 0.5, move_steps = 1, {setting} }}"),
            ),
            field,
        );
    }
    // The planar particles take no annealing.
    assert_names(
        &edit(
            PLATE_6DOF_TOML,
            "move_steps = 5, kld",
            "move_steps = 5, anneal = { ess = 0.5 }, kld",
        ),
        "subtasks[1].estimator.resampling.anneal",
    );
    // The defaults, and the round trip of a task that sets it.
    let t = TaskSpec::from_toml_str(&edit(
        PLATE_6DOF_TOML,
        S3_RESAMPLING,
        "resampling = { ess_threshold = 0.5, move_steps = 1, anneal = {} }",
    ))
    .unwrap();
    let EstimatorSpec::Particles6 { resampling, .. } = &t.subtasks[2].estimator else {
        panic!("S3 is particles-6dof")
    };
    let a = resampling.anneal.expect("anneal set");
    assert_eq!((a.ess, a.max_stages), (0.5, 8));
    assert_eq!(TaskSpec::from_toml_str(&t.to_toml_string()).unwrap(), t);
    // A task without it serialises without it.
    let plain = TaskSpec::from_toml_str(PLATE_6DOF_TOML).unwrap();
    assert!(!plain.to_toml_string().contains("anneal"));
}

#[test]
fn particles6_estimator_rules_name_the_field() {
    // `kld` is refused by the 6-DOF belief.
    assert_names(
        &edit(
            PLATE_6DOF_TOML,
            S3_RESAMPLING,
            "resampling = { ess_threshold = 0.5, move_steps = 1, kld = { epsilon = 0.05 } }",
        ),
        "subtasks[2].estimator.resampling.kld",
    );
    // Count, scale, floor, stop sigma, ESS threshold.
    assert_names(
        &edit(
            PLATE_6DOF_TOML,
            "count = 4000, no_contact_scale",
            "count = 0, no_contact_scale",
        ),
        "subtasks[2].estimator.count",
    );
    assert_names(
        &edit(
            PLATE_6DOF_TOML,
            "no_contact_scale = 0.005",
            "no_contact_scale = -0.005",
        ),
        "subtasks[2].estimator.no_contact_scale",
    );
    assert_names(
        &edit(
            PLATE_6DOF_TOML,
            "no_contact_floor = 0.001",
            "no_contact_floor = 1.0",
        ),
        "subtasks[2].estimator.no_contact_floor",
    );
    assert_names(
        &edit(
            PLATE_6DOF_TOML,
            "stop_sigma = 0.002, plate = true",
            "stop_sigma = 0.0, plate = true",
        ),
        "subtasks[2].estimator.stop_sigma",
    );
    assert_names(
        &edit(
            PLATE_6DOF_TOML,
            S3_RESAMPLING,
            "resampling = { ess_threshold = 1.5 }",
        ),
        "subtasks[2].estimator.resampling.ess_threshold",
    );
    // A zero feature normal (and a non-finite feature).
    let zero = edit(
        PLATE_6DOF_TOML,
        S3_POLICY,
        "policy = { kind = \"features\", standoff = 0.02, depth = 0.03, features = [{ point = [0.0, 0.0, 0.1], normal = [0.0, 0.0, 1.0] }, { point = [0.0, 0.0, 0.1], normal = [0.0, 0.0, 0.0] }] }",
    );
    assert_names(&zero, "subtasks[2].policy.features[1].normal");
    let nan = edit(
        PLATE_6DOF_TOML,
        S3_POLICY,
        "policy = { kind = \"features\", standoff = 0.02, depth = 0.03, features = [{ point = [0.0, nan, 0.1], normal = [0.0, 0.0, 1.0] }] }",
    );
    assert_names(&nan, "subtasks[2].policy.features[0]");
    let ok = edit(
        PLATE_6DOF_TOML,
        S3_POLICY,
        "policy = { kind = \"features\", standoff = 0.02, depth = 0.03, features = [{ point = [0.0, 0.0, 0.1], normal = [0.0, 0.0, 3.0] }] }",
    );
    TaskSpec::from_toml_str(&ok).unwrap();
    assert_names(
        &edit(
            PLATE_6DOF_TOML,
            S3_POLICY,
            "policy = { kind = \"features\", standoff = 0.0, depth = 0.03 }",
        ),
        "subtasks[2].policy.standoff",
    );
    // The features policy on a planar subtask, and an open-loop policy on the mesh one.
    assert_names(
        &edit(
            PLATE_6DOF_TOML,
            "policy = { kind = \"open-loop\", standoff = { short_side = 0.7 }, depth = { bounding_radius = 2.0 } }",
            "policy = { kind = \"features\", standoff = 0.02, depth = 0.03 }",
        ),
        "subtasks[1].policy",
    );
    assert_names(
        &edit(
            PLATE_6DOF_TOML,
            S3_POLICY,
            "policy = { kind = \"open-loop\", standoff = 0.02, depth = 0.03 }",
        ),
        "subtasks[2].policy",
    );
}

#[test]
fn particles6_with_a_planar_model_names_the_model() {
    // Grid, then particles-6dof with model "polygon" (no mesh subtask, so the task is
    // planar: no planar_height, planar DOFs, no prior): the model does not fit.
    let (head, _s2, s3, tail) = split_subtasks(PLATE_6DOF_TOML);
    let s3_polygon = edit(
        &edit(&s3, "model = \"mesh\"", "model = \"polygon\""),
        S3_PRIOR,
        "",
    );
    let s3_polygon = edit(
        &s3_polygon,
        "target_dofs = [\"x\", \"y\", \"z\", \"roll\", \"pitch\", \"yaw\"]",
        "target_dofs = [\"x\", \"y\", \"yaw\"]",
    );
    let text = edit(
        &format!("{head}{s3_polygon}{tail}"),
        "planar_height = 0.5   # S1 and S2 sweep at half the mesh's height above the plate\n",
        "",
    );
    assert_names(&text, "subtasks[1].model");
    // A planar particle estimator on the mesh model (S3 otherwise as shipped).
    let s3_planar = edit(
        PLATE_6DOF_TOML,
        "estimator = { kind = \"particles-6dof\", count = 4000, no_contact_scale = 0.005, no_contact_floor = 0.001, stop_sigma = 0.002, plate = true, resampling = { ess_threshold = 0.5, move_steps = 1 } }",
        "estimator = { kind = \"particles\", count = 4000 }",
    );
    assert_names(&s3_planar, "subtasks[2].model");
    // In the full task, the polygon model makes S3 a third planar subtask: refused.
    assert!(TaskSpec::from_toml_str(&edit(
        PLATE_6DOF_TOML,
        "model = \"mesh\"",
        "model = \"polygon\""
    ))
    .is_err());
}

// ---------------------------------------------------------------------------------------
// 2. The joint-faces contact likelihood.

/// The reference of Eq. 15's joint maximum: every triangle by its distance and face
/// normal, and the closest feature with its normal cone; `bound`, if given, keeps only the
/// triangles within it.
fn joint_reference(
    mesh: &Mesh,
    p: &Point3,
    n: &Vector3,
    sp: f64,
    sn: f64,
    bound: Option<f64>,
) -> f64 {
    let mut best = closest_feature_score(mesh, p, n, sp, sn);
    for (d, fnorm) in triangle_terms(mesh, p) {
        if bound.is_some_and(|b| d > b) {
            continue;
        }
        best = best.max(log_gauss(d, sp) + log_gauss(angle(n, &fnorm), sn));
    }
    best
}

const NOISE: [(f64, f64); 2] = [(0.002, 0.1), (0.005, 0.10471975511965977)];

#[test]
fn joint_faces_likelihood_is_the_max_over_every_triangle() {
    // A concrete case: 1 mm inside the V-block's -y side, with a normal along +y. The
    // closest face's normal is 180° off; a face 39 mm away and 90° off scores better,
    // beyond |d| + 4 σP = 21 mm (a bound that once cut the search short).
    let mesh = Mesh::v_block(0.16, 0.10, 0.10, 0.05, 0.025, 0.03).unwrap();
    let (sp, sn) = (0.005, 6f64.to_radians());
    let iso = Isometry3::identity();
    let (p, n) = (Point3::new(0.0, -0.049, 0.05), Vector3::y());
    let c = Contact3::new(p, Some(n)).unwrap();
    let got = ContactModel3::new(sp, sn)
        .unwrap()
        .with_joint_faces(true)
        .log_likelihood(&mesh, &iso, &c);
    let want = joint_reference(&mesh, &p, &n, sp, sn, None);
    eprintln!("concrete case: got {got}, want {want}");
    assert!((got - want).abs() <= 1e-9, "got {got}, want {want}");
    let mut worst: (f64, String) = (0.0, String::new());
    let mut bad = 0;
    for (name, mesh) in test_meshes() {
        for &(sp, sn) in &NOISE {
            let model = ContactModel3::new(sp, sn).unwrap().with_joint_faces(true);
            for (iso, p, n, c) in near_surface_contacts(&mesh, 150, 11) {
                let got = model.log_likelihood(&mesh, &iso, &c);
                let want = joint_reference(&mesh, &p, &n, sp, sn, None);
                let diff = (got - want).abs();
                if diff > 1e-9 {
                    bad += 1;
                    if diff > worst.0 {
                        worst = (
                            diff,
                            format!(
                                "{name} σP={sp}: p={p:?} n={n:?} got {got} want {want} (sd {})",
                                mesh.signed_distance(&p)
                            ),
                        );
                    }
                }
            }
        }
    }
    assert_eq!(bad, 0, "{bad} contacts differ; worst: {}", worst.1);
}

#[test]
fn joint_faces_likelihood_matches_brute_force_and_never_loses_to_the_closest_feature() {
    // Every triangle and the closest feature, checked triangle by triangle without the
    // BVH; the joint score is never below the closest feature's alone.
    let mut wins = 0;
    for (name, mesh) in test_meshes() {
        for &(sp, sn) in &NOISE {
            let model = ContactModel3::new(sp, sn).unwrap().with_joint_faces(true);
            let plain = ContactModel3::new(sp, sn).unwrap();
            assert!(model.joint_faces() && !plain.joint_faces());
            for (iso, p, n, c) in near_surface_contacts(&mesh, 150, 7) {
                let got = model.log_likelihood(&mesh, &iso, &c);
                let want = joint_reference(&mesh, &p, &n, sp, sn, None);
                assert!(
                    (got - want).abs() <= 1e-9,
                    "{name} σP={sp}: p={p:?} n={n:?}: got {got}, want {want}"
                );
                // The joint score is never below the closest feature's.
                let single = plain.log_likelihood(&mesh, &iso, &c);
                let cf = closest_feature_score(&mesh, &p, &n, sp, sn);
                assert!((single - cf).abs() <= 1e-9, "{single} vs {cf}");
                assert!(got >= single, "{name}: joint {got} < single {single}");
                if got > single + 1e-6 {
                    wins += 1;
                }
                // Without a normal, the point term alone, joint or not.
                let c0 = Contact3::new(c.point(), None).unwrap();
                let g0 = model.log_likelihood(&mesh, &iso, &c0);
                assert!((g0 - log_gauss(mesh.signed_distance(&p), sp)).abs() < 1e-9);
                assert_eq!(g0, plain.log_likelihood(&mesh, &iso, &c0));
            }
        }
    }
    // The joint maximum must matter somewhere (a face other than the closest feature won).
    assert!(wins > 20, "the joint maximum changed only {wins} scores");
}

#[test]
fn joint_faces_near_an_edge_take_the_face_the_normal_agrees_with() {
    // A point just outside the V-block's top, 1 mm in from its +x side, with the side's
    // normal: the closest feature is the top face (normal +z, 90° off), but the side face is
    // 1 mm away with an exact normal.
    let mesh = Mesh::v_block(0.16, 0.10, 0.10, 0.05, 0.025, 0.03).unwrap();
    let iso = Pose3::new(0.2, 0.3, 0.004, 0.01, -0.02, 0.7)
        .unwrap()
        .to_isometry();
    let (sp, sn) = (0.005, 6f64.to_radians());
    let p = Point3::new(0.079, 0.0, 0.1005);
    let n = Vector3::x();
    let c = Contact3::new(iso * p, Some(iso * n)).unwrap();
    let joint = ContactModel3::new(sp, sn)
        .unwrap()
        .with_joint_faces(true)
        .log_likelihood(&mesh, &iso, &c);
    let plain = ContactModel3::new(sp, sn)
        .unwrap()
        .log_likelihood(&mesh, &iso, &c);
    // The side face at x = 0.08: distance to it from p (above the top edge by 0.5 mm).
    let d_side = (0.001f64.powi(2) + 0.0005f64.powi(2)).sqrt();
    let want = log_gauss(d_side, sp) + log_gauss(0.0, sn);
    assert!((joint - want).abs() < 1e-9, "{joint} vs {want}");
    assert!(joint > plain + 10.0, "{joint} vs {plain}");
}

// ---------------------------------------------------------------------------------------
// 3. The support plate in the 6-DOF likelihoods.

fn models(plate: bool) -> Models3 {
    Models3 {
        contact: ContactModel3::new(0.005, 6f64.to_radians())
            .unwrap()
            .with_stop_sigma(Some(0.002))
            .unwrap()
            .with_joint_faces(true),
        no_contact: NoContactModel3::new(0.005)
            .unwrap()
            .with_floor(0.001)
            .unwrap(),
        plate,
        // The exact models (no distance grid).
        grid: None,
    }
}

#[test]
fn a_plate_touch_scores_the_true_plate_highest() {
    let mesh = v_block();
    let r = 0.0125;
    let truth = truth5();
    let iso = truth.to_isometry();
    // A vertical probe onto the plate 4 cm beyond the block's +x end.
    let (x, y) = {
        let q = iso * Point3::new(0.12, 0.0, 0.0);
        (q.x, q.y)
    };
    let planned = Sweep3::new(Point3::new(x, y, 0.2), Point3::new(x, y, -0.05), r).unwrap();
    let obs = sense(&mesh, &iso, &table(), &planned);
    let contact = obs.contact.expect("the plate");
    assert!(iso.inverse_transform_point(&contact.point()).z.abs() < 1e-9);
    let ev = obs.evidence();
    assert!(matches!(ev, Evidence3::Contact { .. }));
    let m = models(true);
    let at = |q: &Pose3, m: &Models3| ev.log_likelihood(&mesh, m, &q.to_isometry(), r);
    let best = at(&truth, &m);
    // At the truth: the travelled capsule clears the scene, the point lies on the plate,
    // its normal is the plate's, and the tip stopped one radius above it.
    let want = log_gauss(0.0, 0.005) + log_gauss(0.0, 6f64.to_radians()) + log_gauss(0.0, 0.002);
    assert!((best - want).abs() < 1e-6, "{best} vs {want}");
    let higher = Pose3 {
        z: truth.z + 0.01,
        ..truth
    };
    let lower = Pose3 {
        z: truth.z - 0.01,
        ..truth
    };
    let tilted = Pose3 {
        pitch: truth.pitch + 5f64.to_radians(),
        ..truth
    };
    for q in [higher, lower, tilted] {
        let v = at(&q, &m);
        assert!(v < best - 5.0, "{q:?}: {v} vs {best}");
    }
    // Without the plate, the touch is scored against the mesh alone, 4 cm away: hardly
    // any better at the truth than 10 mm higher, and far below the plate's score.
    let off = models(false);
    let (t0, t1) = (at(&truth, &off), at(&higher, &off));
    assert!(t0 < best - 20.0, "{t0} vs {best}");
    assert!((t0 - t1).abs() < 0.2 * t0.abs(), "{t0} vs {t1}");
}

#[test]
fn a_free_sweep_into_the_plate_gets_the_depth_it_dipped() {
    let mesh = v_block();
    let r = 0.0125;
    let truth = truth5();
    let iso = truth.to_isometry();
    let m = models(true);
    let nc = m.no_contact;
    // In the object frame, 6 cm beyond the block's +x end: level at 3 mm below r above the
    // plate, then slanted with only its lower end dipping, then clear.
    let cases = [
        ([0.14, -0.1, r - 0.003], [0.14, 0.1, r - 0.003], 0.003),
        ([0.14, -0.1, r - 0.003], [0.2, 0.1, r + 0.02], 0.003),
        ([0.2, 0.1, r + 0.03], [0.14, -0.1, r - 0.001], 0.001),
        ([0.14, -0.1, r + 0.001], [0.14, 0.1, r + 0.001], 0.0),
        // Deeper than λ: clamped.
        ([0.14, -0.1, r - 0.02], [0.14, 0.1, r - 0.02], 0.005),
    ];
    for (a, b, depth) in cases {
        let s = Sweep3::new(
            iso * Point3::new(a[0], a[1], a[2]),
            iso * Point3::new(b[0], b[1], b[2]),
            r,
        )
        .unwrap();
        // Far from the mesh: no mesh depth at the truth.
        assert_eq!(nc.depth(&mesh, &iso, &s), 0.0);
        let ev = Evidence3::Free(s);
        let got = ev.log_likelihood(&mesh, &m, &iso, r);
        let want = nc.log_no_contact(depth);
        assert!((got - want).abs() < 1e-9, "{a:?}→{b:?}: {got} vs {want}");
        // Without the plate: ignored (ln 1).
        assert!(ev.log_likelihood(&mesh, &models(false), &iso, r).abs() < 1e-12);
    }
    // A blocked start inside the plate: evidence of contact of its depth with the plate;
    // without the plate, a blocked start in free space (the floor).
    let start = iso * Point3::new(0.14, 0.0, r - 0.002);
    let ev = Evidence3::Blocked { start };
    let got = ev.log_likelihood(&mesh, &m, &iso, r);
    assert!((got - nc.log_contact(0.002)).abs() < 1e-9, "{got}");
    let got = ev.log_likelihood(&mesh, &models(false), &iso, r);
    assert!((got - nc.log_contact(0.0)).abs() < 1e-12, "{got}");
    assert!((got - 0.001f64.ln()).abs() < 1e-12);
}

#[test]
fn without_the_plate_the_old_formula_holds() {
    // plate = false: a contact's log-likelihood is the travelled capsule's no-contact term
    // plus the contact model's and the stop term, against the mesh alone; a free sweep's is
    // the no-contact model's; a blocked start's the sphere's.
    let mesh = v_block();
    let r = 0.0125;
    let m = models(false);
    let truth = truth5();
    let iso_t = truth.to_isometry();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    // Probes from the sides and the top of the block at the truth, with the exact sensor.
    let mut evidence = Vec::new();
    for k in 0..8 {
        let a = k as f64 * PI / 4.0;
        let from = iso_t * Point3::new(0.2 * a.cos(), 0.2 * a.sin(), 0.05);
        let to = iso_t * Point3::new(0.0, 0.0, 0.05);
        evidence.push(sense(
            &mesh,
            &iso_t,
            &table(),
            &Sweep3::new(from, to, r).unwrap(),
        ));
        let top = iso_t * Point3::new(-0.06 + 0.017 * k as f64, 0.01, 0.2);
        let down = iso_t * Point3::new(-0.06 + 0.017 * k as f64, 0.01, 0.03);
        evidence.push(sense(
            &mesh,
            &iso_t,
            &table(),
            &Sweep3::new(top, down, r).unwrap(),
        ));
    }
    // And a touch of the plate beyond the block's +x end.
    let beyond = iso_t * Point3::new(0.12, 0.0, 0.0);
    let plate_probe = Sweep3::new(
        Point3::new(beyond.x, beyond.y, 0.2),
        Point3::new(beyond.x, beyond.y, -0.05),
        r,
    )
    .unwrap();
    evidence.push(sense(&mesh, &iso_t, &table(), &plate_probe));
    assert!(evidence.iter().filter(|o| o.contact.is_some()).count() >= 10);
    for _ in 0..20 {
        let q = Pose3 {
            x: truth.x + rng.random_range(-0.01..0.01),
            y: truth.y + rng.random_range(-0.01..0.01),
            z: truth.z + rng.random_range(-0.01..0.01),
            roll: truth.roll + rng.random_range(-0.05..0.05),
            pitch: truth.pitch + rng.random_range(-0.05..0.05),
            yaw: truth.yaw + rng.random_range(-0.1..0.1),
        };
        let iso = q.to_isometry();
        for o in &evidence {
            let got = o.evidence().log_likelihood(&mesh, &m, &iso, r);
            let want = match (o.contact, o.blocked) {
                (Some(c), false) => {
                    m.no_contact.log_likelihood(&mesh, &iso, &o.travelled)
                        + m.contact.log_likelihood(&mesh, &iso, &c)
                        + m.contact
                            .stop_log_likelihood(&mesh, &iso, &o.travelled.end(), r)
                }
                (None, false) => m.no_contact.log_likelihood(&mesh, &iso, &o.travelled),
                (_, true) => {
                    m.no_contact
                        .blocked_log_likelihood(&mesh, &iso, &o.travelled.start(), r)
                }
            };
            if want == f64::NEG_INFINITY {
                assert_eq!(got, want);
            } else {
                assert!((got - want).abs() < 1e-9, "{q:?} {o:?}: {got} vs {want}");
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// 4. ParticleBelief3::extend_history.

#[test]
fn extend_history_keeps_weights_and_adds_likelihoods() {
    let mesh = v_block();
    let r = 0.0125;
    let truth = truth5();
    let iso_t = truth.to_isometry();
    let m = models(true);
    let mut b = ParticleBelief3::uniform(
        mesh.clone(),
        &truth,
        [0.01, 0.01, 0.01, 0.05, 0.05, 0.1],
        300,
        r,
        m.clone(),
        &mut ChaCha8Rng::seed_from_u64(2),
    )
    .unwrap();
    // A side touch first, so that the weights are not uniform.
    let side = sense(
        &mesh,
        &iso_t,
        &table(),
        &Sweep3::new(
            iso_t * Point3::new(0.2, 0.0, 0.05),
            iso_t * Point3::new(0.0, 0.0, 0.05),
            r,
        )
        .unwrap(),
    );
    assert!(side.contact.is_some());
    b.update(side.evidence()).unwrap();
    assert!(b.log_weights().iter().any(|&w| w < -1.0));
    // A top touch and a free sweep join the history only.
    let top = sense(
        &mesh,
        &iso_t,
        &table(),
        &Sweep3::new(
            iso_t * Point3::new(-0.05, 0.0, 0.2),
            iso_t * Point3::new(-0.05, 0.0, 0.05),
            r,
        )
        .unwrap(),
    );
    assert!(top.contact.is_some());
    // Along the block's +y side, 1.5 mm clear of it at the truth.
    let free = Evidence3::Free(
        Sweep3::new(
            iso_t * Point3::new(-0.3, 0.064, 0.05),
            iso_t * Point3::new(0.3, 0.064, 0.05),
            r,
        )
        .unwrap(),
    );
    assert!(free.log_likelihood(&mesh, &m, &iso_t, r).abs() < 1e-12);
    for e in [top.evidence(), free] {
        let (w0, ll0, h0, p0) = (
            b.log_weights().to_vec(),
            b.log_likelihoods().to_vec(),
            b.history().len(),
            b.poses(),
        );
        b.extend_history(e).unwrap();
        assert_eq!(b.log_weights(), &w0[..], "the weights must not change");
        assert_eq!(b.poses(), p0);
        assert_eq!(b.len(), w0.len(), "no particle is pruned");
        assert_eq!(b.history().len(), h0 + 1);
        assert_eq!(b.history().last(), Some(&e));
        let mut changed = 0;
        for i in 0..b.len() {
            let add = e.log_likelihood(&mesh, &m, b.isometry(i).unwrap(), r);
            let want = ll0[i] + add;
            let got = b.log_likelihoods()[i];
            assert!(
                got == want || (got - want).abs() <= 1e-9 * want.abs().max(1.0),
                "{i}: {got} vs {ll0:?} + {add}"
            );
            if add != 0.0 {
                changed += 1;
            }
        }
        assert!(changed > 0, "the evidence must weigh some particle");
    }
    // A radius mismatch: refused, the belief unchanged.
    let before = (
        b.log_weights().to_vec(),
        b.log_likelihoods().to_vec(),
        b.history().len(),
        b.poses(),
    );
    let wrong = Evidence3::Free(
        Sweep3::new(
            iso_t * Point3::new(-0.3, 0.2, 0.05),
            iso_t * Point3::new(0.3, 0.2, 0.05),
            0.01,
        )
        .unwrap(),
    );
    assert!(matches!(
        b.extend_history(wrong),
        Err(DdafsError::RadiusMismatch { .. })
    ));
    assert_eq!(
        (
            b.log_weights().to_vec(),
            b.log_likelihoods().to_vec(),
            b.history().len(),
            b.poses()
        ),
        before
    );
}

// ---------------------------------------------------------------------------------------
// 5. Localizer3 end to end.

#[test]
fn localizer3_converges_on_the_v_block_with_the_exact_sensor() {
    let task = small_task(1000, 600);
    let truth = truth5();
    let mut loc = Localizer3::new(&task, v_block(), table(), 7).unwrap();
    assert!(loc.particles3().is_none());
    let n = drive(&mut loc, &truth, 200);
    assert!(loc.is_done() && n < 200);
    assert_eq!(
        loc.finish_reason(),
        Some(FinishReason::Converged),
        "{:?}",
        loc.events()
    );
    let b = loc.particles3().expect("S3 ran");
    assert_eq!(b.len(), 600);
    assert_eq!(loc.subtask_index(), 2);
    assert_eq!(loc.total_sweeps(), n);
    let est = loc.estimate();
    let et = translation_error(&est, &truth);
    let er = rotation_error(&est, &truth, &loc.mesh().symmetry());
    assert!(et < 0.005, "{et} m: {est:?}");
    assert!(er < 5f64.to_radians(), "{}°: {est:?}", er.to_degrees());
    assert!(loc.covariance().is_some());
    assert!(loc.next_action().is_none());
}

#[test]
fn localizer3_clones_run_bit_identically_and_bad_observations_change_nothing() {
    let task = small_task(1000, 500);
    let truth = truth5();
    let mesh = v_block();
    let iso = truth.to_isometry();
    let r = task.tip_radius;

    let mut loc = Localizer3::new(&task, mesh.clone(), table(), 3).unwrap();
    // No sweep pending before the first next_action.
    let e = loc
        .observe(&Observation3::free(
            Sweep3::new(Point3::new(0.0, 0.0, 0.05), Point3::new(0.1, 0.0, 0.05), r).unwrap(),
        ))
        .unwrap_err();
    assert!(e.to_string().contains("pending"), "{e}");
    assert_eq!(loc.total_sweeps(), 0);

    // Bad observations against the pending sweep, in the planar subtasks and in S3.
    let check_refusals = |loc: &mut Localizer3| {
        let a = loc.next_action().unwrap();
        let est = loc.estimate().to_array();
        let (sweeps, events) = (loc.total_sweeps(), loc.events().len());
        let s = a.sweep;
        let wrong_r = Observation3::free(Sweep3::new(s.start(), s.end(), 2.0 * r).unwrap());
        assert!(matches!(
            loc.observe(&wrong_r),
            Err(DdafsError::RadiusMismatch { .. })
        ));
        let shifted = Vector3::new(0.01, 0.0, 0.0);
        let wrong_start = Observation3::free(Sweep3::new(s.start() + shifted, s.end(), r).unwrap());
        let e = loc.observe(&wrong_start).unwrap_err().to_string();
        assert!(e.contains("start"), "{e}");
        assert_eq!(loc.next_action(), Some(a));
        assert_eq!(loc.pending(), Some(a));
        assert_eq!(loc.estimate().to_array(), est);
        assert_eq!(loc.total_sweeps(), sweeps);
        assert_eq!(loc.events().len(), events);
    };
    check_refusals(&mut loc);
    // Run into S3, a few sweeps in.
    let mut k = 0;
    while loc.particles3().is_none() {
        assert!(drive(&mut loc, &truth, 1) == 1, "ended before S3");
        k += 1;
        assert!(k < 100);
    }
    drive(&mut loc, &truth, 2);
    assert!(!loc.is_done(), "S3 should not converge in two sweeps");
    check_refusals(&mut loc);
    // After an observation and before next_action: no sweep pending.
    let a = loc.next_action().unwrap();
    loc.observe(&sense(&mesh, &iso, &table(), &a.sweep))
        .unwrap();
    assert!(!loc.is_done());
    assert!(loc.pending().is_none());
    let est = loc.estimate().to_array();
    let sweeps = loc.total_sweeps();
    let e = loc.observe(&Observation3::free(a.sweep)).unwrap_err();
    assert!(e.to_string().contains("pending"), "{e}");
    assert_eq!(loc.estimate().to_array(), est);
    assert_eq!(loc.total_sweeps(), sweeps);

    // A clone taken here runs exactly as the original.
    let mut twin = loc.clone();
    drive(&mut loc, &truth, 200);
    drive(&mut twin, &truth, 200);
    assert!(loc.is_done() && twin.is_done());
    assert_eq!(loc.finish_reason(), twin.finish_reason());
    assert_eq!(loc.total_sweeps(), twin.total_sweeps());
    let (a, b) = (loc.estimate().to_array(), twin.estimate().to_array());
    assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits));
    assert_eq!(
        loc.particles3().unwrap().log_weights(),
        twin.particles3().unwrap().log_weights()
    );

    // After the end: refused, nothing changes.
    let est = loc.estimate().to_array();
    let e = loc
        .observe(&Observation3::free(a_sweep(r)))
        .unwrap_err()
        .to_string();
    assert!(e.contains("ended"), "{e}");
    assert!(loc.next_action().is_none());
    assert_eq!(loc.estimate().to_array(), est);
    assert_eq!(loc.total_sweeps(), twin.total_sweeps());
}

#[test]
fn localizer3_refuses_an_s3_observation_no_particle_survives() {
    // Without the no-contact floor, a probe reported free although it runs 30 mm into the
    // probed feature at every particle leaves no particle: refused, nothing changes, and the
    // run goes on exactly as a clone that never saw it.
    let task = TaskSpec::from_toml_str(&edit(
        &small_task_text(800, 300),
        "no_contact_floor = 0.001",
        "no_contact_floor = 0.0",
    ))
    .unwrap();
    let truth = truth5();
    let mut loc = Localizer3::new(&task, v_block(), table(), 9).unwrap();
    let mut k = 0;
    while loc.particles3().is_none() {
        assert_eq!(drive(&mut loc, &truth, 1), 1, "ended before S3");
        k += 1;
        assert!(k < 100);
    }
    drive(&mut loc, &truth, 1);
    let a = loc.next_action().unwrap();
    let twin = loc.clone();
    let (est, sweeps, events) = (
        loc.estimate().to_array(),
        loc.total_sweeps(),
        loc.events().len(),
    );
    let weights = loc.particles3().unwrap().log_weights().to_vec();
    let e = loc.observe(&Observation3::free(a.sweep)).unwrap_err();
    assert!(matches!(e, DdafsError::WeightsVanished { .. }), "{e}");
    assert_eq!(loc.pending(), Some(a));
    assert_eq!(loc.next_action(), Some(a));
    assert_eq!(loc.estimate().to_array(), est);
    assert_eq!(loc.total_sweeps(), sweeps);
    assert_eq!(loc.events().len(), events);
    assert_eq!(loc.particles3().unwrap().log_weights(), &weights[..]);
    let mut twin = twin;
    drive(&mut loc, &truth, 4);
    drive(&mut twin, &truth, 4);
    assert_eq!(
        loc.estimate().to_array().map(f64::to_bits),
        twin.estimate().to_array().map(f64::to_bits)
    );
    assert_eq!(loc.total_sweeps(), twin.total_sweeps());
}

fn a_sweep(r: f64) -> Sweep3 {
    Sweep3::new(Point3::new(0.0, 0.0, 0.05), Point3::new(0.1, 0.0, 0.05), r).unwrap()
}

#[test]
fn localizer3_plate_touches_refit_the_plate_and_rerun_the_sweep() {
    // Planar sweeps at 20 % of the mesh's height (20 mm over the plate as first estimated,
    // level at z = 0): S1's first column runs into the plate, raised 5 mm and tilted.
    let task = TaskSpec::from_toml_str(&edit(
        &small_task_text(2000, 1000),
        "planar_height = 0.5 ",
        "planar_height = 0.2 ",
    ))
    .unwrap();
    let truth = truth5();
    let mesh = v_block();
    let iso = truth.to_isometry();
    let mut loc = Localizer3::new(&task, mesh.clone(), table(), 5).unwrap();
    let mut touches = 0;
    for _ in 0..60 {
        let Some(a) = loc.next_action() else { break };
        let obs = sense(&mesh, &iso, &table(), &a.sweep);
        let before = loc.plate().points().len();
        let on_plate = obs
            .contact
            .filter(|c| iso.inverse_transform_point(&c.point()).z.abs() < 1e-9);
        let planar_events = loc.planar().unwrap().events().len();
        loc.observe(&obs).unwrap();
        let Some(c) = on_plate else {
            if loc.particles3().is_some() {
                break;
            }
            continue;
        };
        assert!(loc.particles3().is_none(), "the plate was touched in S1");
        touches += 1;
        assert_eq!(loc.plate().points().len(), before + 1);
        assert_eq!(loc.plate().points()[before], c.point());
        // The planar subtask did not see it.
        assert_eq!(loc.planar().unwrap().events().len(), planar_events);
        // The same planar sweep (the same ends in x, y), planned again higher where the
        // plate was touched.
        let again = loc.next_action().unwrap();
        let (s0, e0, s1, e1) = (
            a.sweep.start(),
            a.sweep.end(),
            again.sweep.start(),
            again.sweep.end(),
        );
        for (p, q) in [(s0, s1), (e0, e1)] {
            assert!((p.x - q.x).abs() < 1e-12 && (p.y - q.y).abs() < 1e-12);
        }
        let t = ((c.point().xy() - s0.xy()).norm() / (e0.xy() - s0.xy()).norm()).clamp(0.0, 1.0);
        let (z0, z1) = (s0.z + t * (e0.z - s0.z), s1.z + t * (e1.z - s1.z));
        assert!(z1 > z0 + 0.002, "{z0} → {z1}");
    }
    assert!(
        touches > 0,
        "no planar sweep touched the plate: {:?}",
        loc.events()
    );
    assert!(loc.particles3().is_some(), "{:?}", loc.events());
    let switch = loc
        .events()
        .iter()
        .find(|e| e.message.starts_with("start S3"))
        .unwrap()
        .message
        .clone();
    assert!(
        switch.contains(&format!("{touches} plate touches")),
        "{switch}"
    );
    // The plate estimate is near the truth's under the object.
    let h = loc.plate().height(truth.x, truth.y);
    assert!((h - truth.z).abs() < 0.005, "{h}");
}

// ---------------------------------------------------------------------------------------
// 6. Thread-count independence.

/// The episode of `task` on one and on two threads: the final estimates, sweep counts,
/// finish reasons and S3 particles are identical.
fn assert_thread_count_independent(task: &TaskSpec, max_sweeps: usize) {
    let truth = truth5();
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut loc = Localizer3::new(task, v_block(), table(), 11).unwrap();
            drive(&mut loc, &truth, max_sweeps);
            (
                loc.estimate().to_array().map(f64::to_bits),
                loc.total_sweeps(),
                loc.finish_reason(),
                loc.particles3().map(|b| b.log_weights().to_vec()),
                loc.particles3().map(|b| b.poses()),
            )
        })
    };
    let (a, b) = (run(1), run(2));
    assert!(a.3.is_some(), "S3 must have run");
    assert_eq!(a.0, b.0);
    assert_eq!((a.1, a.2), (b.1, b.2));
    assert!(a.3 == b.3 && a.4 == b.4, "S3's particles differ");
}

#[test]
fn localizer3_is_identical_on_one_and_two_threads() {
    // S3's resample-move steps split 400 particles into parallel chunks.
    assert_thread_count_independent(&small_task(800, 400), 24);
}

#[test]
#[cfg_attr(debug_assertions, ignore = "release only")]
fn localizer3_is_identical_on_one_and_two_threads_at_full_counts() {
    // The shipped counts: S2's 16 000 and S3's 4 000 particles, more than one chunk, so
    // that every update runs in parallel too.
    assert_thread_count_independent(&TaskSpec::builtin("plate-6dof").unwrap(), 200);
}

#[test]
fn the_move_schedule_parses_round_trips_and_names_its_fields() {
    use ddafs_core::belief::MoveParticles;
    // The paper task sets it; the round trip keeps it.
    let t = TaskSpec::from_toml_str(ddafs_core::task::PAPER_RECTANGLE_TOML).unwrap();
    let EstimatorSpec::Particles { resampling, .. } = &t.subtasks[1].estimator else {
        panic!("S2 is particles")
    };
    assert_eq!(resampling.move_particles, MoveParticles::Copies);
    assert_eq!(resampling.move_until_accepted, Some(1.5));
    assert_eq!(TaskSpec::from_toml_str(&t.to_toml_string()).unwrap(), t);
    // A task without it is the previous schedule and serialises without it.
    let plain = TaskSpec::from_toml_str(PLATE_6DOF_TOML).unwrap();
    let EstimatorSpec::Particles { resampling, .. } = &plain.subtasks[1].estimator else {
        panic!("S2 is particles")
    };
    assert!(resampling.default_move_schedule());
    let text = plain.to_toml_string();
    assert!(!text.contains("move_particles") && !text.contains("move_until_accepted"));
    // Bad values name the field, for the planar and the 6-DOF particles.
    for (setting, field) in [
        (
            "move_until_accepted = 0.0",
            "subtasks[1].estimator.resampling.move_until_accepted",
        ),
        (
            "move_until_accepted = -2.0",
            "subtasks[1].estimator.resampling.move_until_accepted",
        ),
        ("move_particles = \"some\"", "move_particles"),
    ] {
        assert_names(
            &edit(
                PLATE_6DOF_TOML,
                "move_steps = 5, kld",
                &format!("move_steps = 5, {setting}, kld"),
            ),
            field,
        );
    }
    assert_names(
        &edit(
            PLATE_6DOF_TOML,
            S3_RESAMPLING,
            "resampling = { ess_threshold = 0.5, move_steps = 1, move_until_accepted = inf }",
        ),
        "subtasks[2].estimator.resampling.move_until_accepted",
    );
    // The 6-DOF particles take it, but not with annealing, whose stages move every particle.
    let s3 = TaskSpec::from_toml_str(&edit(
        PLATE_6DOF_TOML,
        S3_RESAMPLING,
        "resampling = { ess_threshold = 0.5, move_steps = 2, move_particles = \"copies\" }",
    ))
    .unwrap();
    assert_eq!(TaskSpec::from_toml_str(&s3.to_toml_string()).unwrap(), s3);
    assert_names(
        &edit(
            PLATE_6DOF_TOML,
            S3_RESAMPLING,
            "resampling = { ess_threshold = 0.5, move_steps = 1, move_particles = \"copies\", anneal = {} }",
        ),
        "subtasks[2].estimator.resampling.anneal",
    );
}
