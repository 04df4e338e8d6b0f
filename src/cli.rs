//! Command-line interface (clap). `untether` with no subcommand opens the console on the simulated
//! robot. Each subcommand's work lives in its module; this file only parses and dispatches.

use clap::{Args, Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

#[derive(Debug, Parser)]
#[command(
    name = "untether",
    version,
    about = "Leader-free teleoperation console for Mobile ALOHA",
    long_about = "Leader-free teleoperation console for a bimanual mobile manipulator (Mobile ALOHA).\n\n\
One operator with one gamepad, or a keyboard over SSH, drives both ViperX 300s arms in Cartesian space \
through inverse kinematics at 50 Hz and the base under a deadman; records LeRobot v3.0 datasets; reviews, \
keeps or deletes episodes in place.\n\nWith no subcommand, opens the console on the built-in simulated robot \
(no robot, ROS or gamepad needed).",
    after_help = "Examples:\n  untether                                   console on the simulated robot\n  \
untether teleop --dataset ~/data/tubes --task \"pick up the tube\"\n  \
untether teleop --robot ros2               console on a real Mobile ALOHA over ROS 2\n  \
untether teleop --headless --script s.jsonl --trace t.jsonl\n  \
untether review ~/data/tubes               triage a LeRobot v3.0 dataset\n  \
untether dataset check ~/data/tubes        structural checks, one line per problem"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    /// Options for the console when no subcommand is given (same as `untether teleop`).
    #[command(flatten)]
    pub teleop: TeleopArgs,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Teleoperate: the console (default), or a headless scripted session.
    Teleop(TeleopArgs),
    /// Review and triage a LeRobot v3.0 dataset in the terminal.
    Review(ReviewArgs),
    /// Dataset tools: info, check, delete episodes.
    #[command(subcommand)]
    Dataset(DatasetCommand),
    /// Kinematics debugging over JSON lines (stdin -> stdout).
    #[command(subcommand)]
    Kin(KinCommand),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RobotKind {
    /// The built-in simulated Mobile ALOHA (default).
    Sim,
    /// A real robot over ROS 2 (Interbotix / Trossen ALOHA topics).
    Ros2,
}

#[derive(Debug, Clone, Args)]
pub struct TeleopArgs {
    /// Which robot to drive.
    #[arg(long, value_enum, default_value_t = RobotKind::Sim)]
    pub robot: RobotKind,
    /// Run without the TUI (requires --script).
    #[arg(long, requires = "script")]
    pub headless: bool,
    /// JSON-lines script of timed gamepad events (see docs/HEADLESS.md).
    #[arg(long, value_name = "FILE")]
    pub script: Option<PathBuf>,
    /// Write one JSON line per control tick (and per operator message) to FILE.
    #[arg(long, value_name = "FILE")]
    pub trace: Option<PathBuf>,
    /// Headless: run on the wall clock instead of a simulated clock.
    #[arg(long)]
    pub realtime: bool,
    /// Record into this LeRobot v3.0 dataset (created, or resumed if it exists).
    #[arg(long, value_name = "DIR")]
    pub dataset: Option<PathBuf>,
    /// Language task for the episodes of this session.
    #[arg(long, value_name = "TEXT")]
    pub task: Option<String>,
    /// Teleop config TOML (overrides the defaults; see src/config/teleop.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Robot description TOML (default: the embedded vx300s).
    #[arg(long, value_name = "FILE")]
    pub robot_description: Option<PathBuf>,
    /// ROS 2 config TOML (topics, QoS, domain id) for --robot ros2.
    #[arg(long, value_name = "FILE")]
    pub ros_config: Option<PathBuf>,
    /// Keymap TOML (layered over the default keymap).
    #[arg(long, value_name = "FILE")]
    pub keymap: Option<PathBuf>,
    /// Theme: a name (dark, light) or a TOML file.
    #[arg(long, value_name = "NAME|FILE")]
    pub theme: Option<String>,
}

#[derive(Debug, Clone, Args)]
pub struct ReviewArgs {
    /// The dataset folder (holds meta/info.json).
    pub dir: PathBuf,
    /// Theme: a name (dark, light) or a TOML file.
    #[arg(long, value_name = "NAME|FILE")]
    pub theme: Option<String>,
    /// Keymap TOML (layered over the default keymap).
    #[arg(long, value_name = "FILE")]
    pub keymap: Option<PathBuf>,
    /// Write the dataset without the deleted episodes here and leave DIR untouched.
    #[arg(long, value_name = "NEW_DIR")]
    pub out: Option<PathBuf>,
}

#[derive(Debug, Subcommand)]
pub enum DatasetCommand {
    /// Summary of a dataset: episodes, frames, features, tasks.
    Info {
        dir: PathBuf,
        /// Machine-readable JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Structural and consistency checks; exit 0 when clean, 1 with one line per problem otherwise.
    Check {
        dir: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Delete episodes, rewriting the dataset (built beside it, swapped only on success).
    Delete {
        dir: PathBuf,
        /// Episode indices to delete, e.g. 1,3,7.
        #[arg(long, value_delimiter = ',', required = true)]
        episodes: Vec<u64>,
        /// Write the result here and leave DIR untouched.
        #[arg(long, value_name = "NEW_DIR")]
        out: Option<PathBuf>,
    },
}

#[derive(Debug, Subcommand)]
pub enum KinCommand {
    /// Forward kinematics: lines {"q":[6]} -> {"T":[[4x4]]}.
    Fk(KinArgs),
    /// Inverse kinematics: lines {"T":[[4x4]],"q0":[6],"solver":"newton"|"dls"} -> {"q":[6],"ok":b,"iterations":n}.
    Ik(KinArgs),
}

#[derive(Debug, Clone, Args)]
pub struct KinArgs {
    /// Robot description TOML (default: the embedded vx300s).
    #[arg(long, value_name = "FILE")]
    pub robot_description: Option<PathBuf>,
}

pub fn run(cli: Cli) -> anyhow::Result<i32> {
    match cli.command {
        None => crate::app::run_teleop(cli.teleop),
        Some(Command::Teleop(args)) => crate::app::run_teleop(args),
        Some(Command::Review(args)) => crate::app::run_review(args),
        Some(Command::Dataset(cmd)) => crate::app::run_dataset(cmd),
        Some(Command::Kin(cmd)) => crate::kinematics::jsonl::run(cmd),
    }
}
