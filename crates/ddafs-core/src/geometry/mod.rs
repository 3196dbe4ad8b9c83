//! Object shapes, the tip's sweep, and the exact capsule–polygon intersection area; and
//! their spatial twins: triangle meshes, 6-DOF poses and the 3-D sweep.

pub mod area;
pub mod area_lanes;
pub mod bounds;
pub mod distance_grid;
pub mod mesh;
pub mod polygon;
pub mod pose3;
pub mod sweep;
pub mod sweep3;

pub use area::{capsule_area_posed, capsule_polygon_area, AreaScratch};
pub use bounds::Bounds;
pub use distance_grid::DistanceGrid;
pub use mesh::{Mesh, MeshDefect, MeshFeature, SurfacePoint};
pub use polygon::{ConvexPolygon, Face};
pub use pose3::{Point3, Pose3, Symmetry, Vector3};
pub use sweep::Sweep;
pub use sweep3::{Sweep3, SweepHit};
