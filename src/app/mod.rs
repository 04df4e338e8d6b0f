//! The binary's edge: `run(cli)` dispatches each subcommand to its file here, which builds the robot,
//! input devices, recorder and UI (or the dataset tool) and turns results into output and exit codes.
//! Only this module (and `main`) prints for a subcommand; the modules below return values and errors.

pub mod calib;
pub mod config;
pub mod cues;
pub mod dataset;
pub mod gesture;
pub mod kin;
pub mod operator;
pub mod replay;
pub mod resim;
pub mod review;
pub mod teleop;

use crate::cli::{Cli, Command};

/// Run the parsed command line; the exit code on success (`main` prints errors and exits 2).
pub fn run(cli: Cli) -> anyhow::Result<i32> {
    match cli.command {
        None => teleop::run_teleop(cli.teleop),
        Some(Command::Teleop(args)) => teleop::run_teleop(args),
        Some(Command::Review(args)) => review::run_review(args),
        Some(Command::Dataset(cmd)) => dataset::run_dataset(cmd),
        Some(Command::Kin(cmd)) => kin::run(cmd),
        Some(Command::Calib(cmd)) => calib::run(cmd),
        Some(Command::Gesture(cmd)) => gesture::run(cmd),
        Some(Command::Resim(args)) => resim::run(args),
        Some(Command::Replay(args)) => replay::run(args),
        Some(Command::Config(cmd)) => config::run(cmd),
        Some(Command::Completions { shell }) => {
            use clap::CommandFactory;
            let mut cmd = Cli::command();
            clap_complete::generate(shell, &mut cmd, "untether", &mut std::io::stdout());
            Ok(0)
        }
    }
}
