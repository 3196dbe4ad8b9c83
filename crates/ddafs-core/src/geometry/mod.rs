//! Object shapes, the tip's sweep, and the exact capsule–polygon intersection area.

pub mod area;
pub mod bounds;
pub mod polygon;
pub mod sweep;

pub use area::{capsule_area_posed, capsule_polygon_area, AreaScratch};
pub use bounds::Bounds;
pub use polygon::{ConvexPolygon, Face};
pub use sweep::Sweep;
