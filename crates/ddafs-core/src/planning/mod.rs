//! Where to sweep next: the paper's pre-programmed policies.
//!
//! - [`raster`]: S1's spanning movement over the table (paper V-C.3).
//! - [`open_loop`]: S2's face sequence relative to the current estimate (paper V-D.3).

pub mod open_loop;
pub mod raster;

pub use open_loop::OpenLoopPolicy;
pub use raster::RasterPolicy;
