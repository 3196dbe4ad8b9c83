//! The world: a table and an object standing on it at a pose.

use ddafs_core::{Bounds, ConvexPolygon, DdafsError, Pose2, Result};

/// A rectangular table and a convex object at a pose on it.
#[derive(Clone, Debug)]
pub struct World {
    table: Bounds,
    shape: ConvexPolygon,
    pose: Pose2,
}

impl World {
    /// Builds the world; the object's reference point must lie on the table.
    pub fn new(table: Bounds, shape: ConvexPolygon, pose: Pose2) -> Result<Self> {
        let pose = Pose2::new(pose.x, pose.y, pose.yaw)?;
        if !table.contains(&pose.position()) {
            return Err(DdafsError::InvalidArgument {
                name: "pose",
                reason: format!(
                    "object at ({}, {}) is off the table {:?}",
                    pose.x,
                    pose.y,
                    table.to_array()
                ),
            });
        }
        Ok(Self { table, shape, pose })
    }

    /// The table.
    pub fn table(&self) -> Bounds {
        self.table
    }

    /// The object's shape.
    pub fn shape(&self) -> &ConvexPolygon {
        &self.shape
    }

    /// The object's true pose.
    pub fn pose(&self) -> Pose2 {
        self.pose
    }
}
