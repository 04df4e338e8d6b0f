//! The runtime: the 50 Hz control loop on its own thread (absolute deadlines), the event channel, and
//! the snapshots the console renders from. The loop never waits on rendering, disk, encoding or network.
//!
//! Start a session with `spawn(RuntimeParts::new(robot, cfg, arm))`; the returned `RuntimeHandle` gives
//! the latest `ConsoleSnapshot`, takes `LoopCommand`s, and stops / joins the loop.

pub mod clock;
pub mod control;
pub mod inputlog;
pub mod preview;
pub mod record;
pub mod snapshot;
pub mod stats;
pub mod trace;
pub use clock::{Clock, LoopPriority, Scheduler, SimClock, WallClock};
pub use control::{
    spawn, ExitReason, LoopCommand, LoopExit, RuntimeError, RuntimeHandle, RuntimeParts,
    TickObserver, TickView,
};
pub use record::*;
pub use snapshot::*;
