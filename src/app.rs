//! The binary's edge: builds the robot, input devices, recorder and UI for a subcommand and runs them.
//! (Filled in by the runtime, dataset and review work; see docs/ARCHITECTURE.md.)

use crate::cli::{DatasetCommand, ReviewArgs, TeleopArgs};

pub fn run_teleop(_args: TeleopArgs) -> anyhow::Result<i32> {
    anyhow::bail!("the console is not built yet")
}

pub fn run_review(args: ReviewArgs) -> anyhow::Result<i32> {
    crate::review::run::run(args)
}

pub fn run_dataset(cmd: DatasetCommand) -> anyhow::Result<i32> {
    match cmd {
        DatasetCommand::Check { dir, json } => crate::dataset::check::run_cli(&dir, json),
        _ => anyhow::bail!("dataset tools are not built yet"),
    }
}
