//! The runtime: the 50 Hz control loop on its own thread (absolute deadlines), the event channel, and
//! the snapshots the console renders from. The loop never waits on rendering, disk, encoding or network.

pub mod record;
pub mod snapshot;
pub use record::*;
pub use snapshot::*;
