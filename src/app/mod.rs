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

/// An error as `main` prints it: the message, then each cause the text does not already say (most
/// of our messages quote their cause; anyhow's `{:#}` would print it twice).
pub fn error_text(e: &anyhow::Error) -> String {
    let mut text = e.to_string();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !text.contains(&c) {
            text.push_str(": ");
            text.push_str(&c);
        }
    }
    text
}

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

#[cfg(test)]
mod tests {
    use super::error_text;
    use anyhow::Context;

    #[test]
    fn an_error_names_each_cause_once() {
        let io = std::io::Error::new(std::io::ErrorKind::PermissionDenied, "denied");
        let quoted = crate::dataset::DatasetError::io("read", std::path::Path::new("a/b.json"), io);
        let e = anyhow::Error::new(quoted);
        assert_eq!(error_text(&e), "cannot read a/b.json: denied");
        // A context that does not quote its cause still shows it.
        let e = Err::<(), _>(std::io::Error::other("disk on fire"))
            .context("cannot save")
            .unwrap_err();
        assert_eq!(error_text(&e), "cannot save: disk on fire");
    }

    #[test]
    fn a_missing_info_json_says_where_to_point() {
        let e =
            crate::dataset::Info::load(std::path::Path::new("/nonexistent-dataset")).unwrap_err();
        let text = error_text(&anyhow::Error::new(e));
        assert_eq!(
            text,
            "/nonexistent-dataset/meta/info.json: does not exist; point at the dataset folder (the one holding meta/info.json)"
        );
    }
}
