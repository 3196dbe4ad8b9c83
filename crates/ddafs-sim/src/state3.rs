//! 6-DOF scenarios and episode records as bytes, and back (for Python's pickle and for
//! shipping campaign batches between processes), in the envelope of
//! [`ddafs_core::checkpoint`] with a CBOR payload, as [`crate::state`] does for the planar
//! ones. Restoring validates as the constructors do and never panics on arbitrary bytes.

use std::sync::Arc;

use ddafs_core::checkpoint::{corrupt, decode, encode, Kind};
use ddafs_core::geometry::pose3::{Point3, Pose3};
use ddafs_core::geometry::Mesh;
use ddafs_core::{Bounds, Pose2, Result};
use serde::{Deserialize, Serialize};

use crate::episode3::{Episode3Record, Scenario3};
use crate::scenario::SensorKind;

#[derive(Serialize, Deserialize)]
enum Tagged3 {
    Scenario3(Box<Scenario3State>),
    Episode3(Box<Episode3Record>),
}

#[derive(Serialize, Deserialize)]
struct Scenario3State {
    vertices: Vec<[f64; 3]>,
    triangles: Vec<[u32; 3]>,
    pose: [f64; 6],
    table: [f64; 4],
    sensor: SensorKind,
    sigma_p: f64,
    sigma_n: f64,
    tip_radius: f64,
    /// The table's pose (x, y, yaw); absent from scenarios saved before it existed, which
    /// restore with the identity.
    #[serde(default)]
    table_pose: [f64; 3],
}

impl Scenario3 {
    /// The scenario as bytes; [`Scenario3::from_bytes`] restores it exactly.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        let st = Tagged3::Scenario3(Box::new(Scenario3State {
            vertices: self
                .mesh
                .vertices()
                .iter()
                .map(|v| [v.x, v.y, v.z])
                .collect(),
            triangles: self.mesh.triangles().to_vec(),
            pose: self.pose.to_array(),
            table: self.table.to_array(),
            sensor: self.sensor,
            sigma_p: self.sigma_p,
            sigma_n: self.sigma_n,
            tip_radius: self.tip_radius,
            table_pose: [self.table_pose.x, self.table_pose.y, self.table_pose.yaw],
        }));
        encode(Kind::Value, &st)
    }

    /// The scenario saved by [`Scenario3::to_bytes`]. Errors: bytes that are not a saved
    /// 6-DOF scenario, an invalid mesh, or a scenario [`Scenario3::validate`] refuses.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        let bad = |r: String| corrupt(Kind::Value, format!("6-DOF scenario: {r}"));
        let Tagged3::Scenario3(st) = decode::<Tagged3>(Kind::Value, bytes)? else {
            return Err(bad("the bytes hold an episode".into()));
        };
        let mesh = Mesh::new(
            st.vertices
                .iter()
                .map(|v| Point3::new(v[0], v[1], v[2]))
                .collect(),
            st.triangles,
        )
        .map_err(|e| bad(e.to_string()))?;
        let s = Scenario3 {
            mesh: Arc::new(mesh),
            pose: Pose3::from_slice(&st.pose).map_err(|e| bad(e.to_string()))?,
            table: Bounds::new(st.table[0], st.table[1], st.table[2], st.table[3])
                .map_err(|e| bad(e.to_string()))?,
            sensor: st.sensor,
            sigma_p: st.sigma_p,
            sigma_n: st.sigma_n,
            tip_radius: st.tip_radius,
            table_pose: Pose2 {
                x: st.table_pose[0],
                y: st.table_pose[1],
                yaw: st.table_pose[2],
            },
        };
        s.validate().map_err(|e| bad(e.to_string()))?;
        Ok(s)
    }
}

impl Episode3Record {
    /// The record as bytes; [`Episode3Record::from_bytes`] restores it exactly.
    pub fn to_bytes(&self) -> Result<Vec<u8>> {
        encode(Kind::Value, &Tagged3::Episode3(Box::new(self.clone())))
    }

    /// The record saved by [`Episode3Record::to_bytes`]. Errors: bytes that are not a
    /// saved 6-DOF record, or one with non-finite poses.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self> {
        let bad = |r: String| corrupt(Kind::Value, format!("6-DOF episode: {r}"));
        let Tagged3::Episode3(r) = decode::<Tagged3>(Kind::Value, bytes)? else {
            return Err(bad("the bytes hold a scenario".into()));
        };
        for (name, p) in [("truth", r.truth), ("estimate", r.estimate)] {
            Pose3::from_slice(&p).map_err(|e| bad(format!("{name}: {e}")))?;
        }
        Ok(*r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scenarios_and_records_round_trip_and_bad_bytes_are_refused() {
        let t = crate::episode3::PLATE_TABLE;
        let table = Bounds::new(t[0], t[1], t[2], t[3]).unwrap();
        let mesh = Arc::new(crate::episode3::plate_part().unwrap());
        let pose = Pose3::new(0.25, 0.4, 0.004, 0.01, -0.02, 1.0).unwrap();
        let sc = Scenario3::new(mesh, pose, table).unwrap();
        let back = Scenario3::from_bytes(&sc.to_bytes().unwrap()).unwrap();
        assert_eq!(back.pose, sc.pose);
        assert_eq!(back.mesh.triangles(), sc.mesh.triangles());
        assert_eq!(back.sensor, sc.sensor);
        let task = ddafs_core::TaskSpec::builtin("plate-6dof").unwrap();
        let rec = crate::episode3::run_episode3(&task, &sc, 2).unwrap();
        let b = rec.to_bytes().unwrap();
        assert_eq!(Episode3Record::from_bytes(&b).unwrap(), rec);
        assert!(Scenario3::from_bytes(&b).is_err());
        assert!(Episode3Record::from_bytes(&sc.to_bytes().unwrap()).is_err());
        let mut cut = b.clone();
        cut.truncate(b.len() / 2);
        assert!(Episode3Record::from_bytes(&cut).is_err());
        assert!(Scenario3::from_bytes(&[]).is_err());
    }

    /// The payload of a 6-DOF scenario as saved before the table had a pose.
    #[derive(Serialize)]
    struct Scenario3StateV0 {
        vertices: Vec<[f64; 3]>,
        triangles: Vec<[u32; 3]>,
        pose: [f64; 6],
        table: [f64; 4],
        sensor: SensorKind,
        sigma_p: f64,
        sigma_n: f64,
        tip_radius: f64,
    }

    #[derive(Serialize)]
    enum Tagged3V0 {
        Scenario3(Box<Scenario3StateV0>),
    }

    #[test]
    fn scenarios_saved_without_a_table_pose_load_with_the_identity_and_bad_ones_are_refused() {
        let t = crate::episode3::PLATE_TABLE;
        let mesh = crate::episode3::plate_part().unwrap();
        let old = |table_pose: Option<[f64; 3]>| {
            let st = Scenario3StateV0 {
                vertices: mesh.vertices().iter().map(|v| [v.x, v.y, v.z]).collect(),
                triangles: mesh.triangles().to_vec(),
                pose: [0.25, 0.4, 0.004, 0.01, -0.02, 1.0],
                table: t,
                sensor: SensorKind::Ideal(crate::ideal::StopError::default()),
                sigma_p: 0.005,
                sigma_n: 0.1,
                tip_radius: 0.0125,
            };
            match table_pose {
                None => encode(Kind::Value, &Tagged3V0::Scenario3(Box::new(st))).unwrap(),
                Some(tp) => {
                    let mut sc = Scenario3::from_bytes(
                        &encode(Kind::Value, &Tagged3V0::Scenario3(Box::new(st))).unwrap(),
                    )
                    .unwrap();
                    sc.table_pose = Pose2 {
                        x: tp[0],
                        y: tp[1],
                        yaw: tp[2],
                    };
                    // Bypass the constructor's check to save a bad pose.
                    encode(
                        Kind::Value,
                        &Tagged3::Scenario3(Box::new(Scenario3State {
                            vertices: sc.mesh.vertices().iter().map(|v| [v.x, v.y, v.z]).collect(),
                            triangles: sc.mesh.triangles().to_vec(),
                            pose: sc.pose.to_array(),
                            table: sc.table.to_array(),
                            sensor: sc.sensor,
                            sigma_p: sc.sigma_p,
                            sigma_n: sc.sigma_n,
                            tip_radius: sc.tip_radius,
                            table_pose: tp,
                        })),
                    )
                    .unwrap()
                }
            }
        };
        let sc = Scenario3::from_bytes(&old(None)).unwrap();
        assert_eq!(sc.table_pose, Pose2::default());
        assert_eq!(sc.pose.to_array(), [0.25, 0.4, 0.004, 0.01, -0.02, 1.0]);
        let e = Scenario3::from_bytes(&old(Some([0.0, f64::NAN, 0.0])))
            .unwrap_err()
            .to_string();
        assert!(e.contains("table_pose.y"), "{e}");
        let ok = Scenario3::from_bytes(&old(Some([0.01, 0.02, 0.03]))).unwrap();
        assert_eq!(ok.table_pose, Pose2::new(0.01, 0.02, 0.03).unwrap());
    }
}
