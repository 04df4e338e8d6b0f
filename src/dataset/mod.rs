//! The LeRobot v3.0 file-format library: paths (`layout`), the one error (`error`), arrow/parquet
//! access (`columns`), the typed model (`meta`), the bytes of each file (`encode`), the writer's
//! chunk/file placement (`write`), the durable commit (`commit`), lock and crash repair (`repair`),
//! per-episode notes (`sidecar`), the journaled in-place swap of an edit and its recovery (`swap`), strict reads for resume/delete (`load`), the lenient reader for
//! review (`read`), ffmpeg/ffprobe (`video`), MP4 sample tables (`mp4`), statistics, metrics, checks, `dataset info`'s summary
//! and the safe delete; `timing` prints an edit's phases when `UNTETHER_TIMING` is set.
//! This file holds module declarations and re-exports only. Files point down to layout, error,
//! columns, meta and commit; nothing here imports `runtime`, `robot` or the recorder
//! (`crate::recorder` sits above and implements the runtime's port).
//! Formats follow SPEC §4 and the datasets the real lerobot 0.6.1 wrote (`../shared/lerobot/golden*`).

pub mod check;
pub mod columns;
pub mod commit;
pub mod edit;
pub mod encode;
pub mod error;
pub mod info;
pub mod layout;
pub mod live;
pub mod load;
pub mod meta;
pub mod metrics;
pub mod mp4;
pub mod read;
pub mod repair;
pub mod salvage;
pub mod sidecar;
pub mod stats;
pub mod stream;
pub mod swap;
pub mod timing;
pub mod video;
pub mod write;

pub use edit::{delete_episodes, DeleteOptions, DeleteReport, EditOptions, EditReport};
pub use error::DatasetError;
pub use layout::{Layout, STATE_DIR};
pub use meta::{EpisodeMeta, Feature, Info};
pub use repair::RepairReport;
pub use video::{VideoCodec, VideoConfig};
