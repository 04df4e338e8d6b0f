//! The binary's edge: builds the robot, input devices, recorder and UI for a subcommand and runs them.
//! (Filled in by the runtime, dataset and review work; see docs/ARCHITECTURE.md.)

use crate::cli::{DatasetCommand, ReviewArgs, TeleopArgs};

pub fn run_teleop(_args: TeleopArgs) -> anyhow::Result<i32> {
    anyhow::bail!("the console is not built yet")
}

pub fn run_review(_args: ReviewArgs) -> anyhow::Result<i32> {
    anyhow::bail!("review is not built yet")
}

pub fn run_dataset(cmd: DatasetCommand) -> anyhow::Result<i32> {
    match cmd {
        DatasetCommand::Info { dir, json } => crate::dataset::info::run_info(&dir, json),
        DatasetCommand::Delete { dir, episodes, out } => {
            crate::dataset::delete::run_delete(&dir, &episodes, out.as_deref())
        }
        DatasetCommand::Check { .. } => anyhow::bail!("dataset check is not built yet"),
    }
}
