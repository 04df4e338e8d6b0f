//! Command-line interface: the clap types only. `untether` with no subcommand opens the console on the
//! simulated robot. A leaf: imports std and clap, nothing from the crate (`app::run` dispatches).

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
untether dataset check ~/data/tubes        structural checks, one line per problem\n\n\
Run `untether <COMMAND> --help` for the options of a command."
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    /// Options for the console when no subcommand is given (same as `untether teleop`)
    #[command(flatten)]
    pub teleop: TeleopArgs,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Teleoperate: the console (default), or a headless scripted session
    #[command(
        long_about = "Teleoperate Mobile ALOHA: the console (default), or a headless scripted session.\n\n\
The console drives both arms in Cartesian space and the base under a deadman from a gamepad or the \
keyboard; `?` shows the bindings. With --headless the same 50 Hz control loop runs without the TUI, \
driven by a JSON-lines script, on a simulated clock (deterministic, as fast as possible) unless \
--realtime is given; --trace writes one JSON line per tick (docs/HEADLESS.md).",
        after_help = "Examples:\n  \
untether teleop                                      console on the simulated robot\n  \
untether teleop --dataset ~/data/tubes --task \"pick up the tube\"\n  \
untether teleop --robot ros2 --ros-config aloha.toml console on a real robot\n  \
untether teleop --headless --script s.jsonl --trace t.jsonl\n  \
untether teleop --headless --script s.jsonl --realtime\n\n\
Headless scripts and traces: docs/HEADLESS.md"
    )]
    Teleop(TeleopArgs),
    /// Review and triage a LeRobot v3.0 dataset in the terminal
    Review(ReviewArgs),
    /// Dataset tools: info, check, and edits (delete, trim, split, tasks, remove-feature)
    #[command(subcommand)]
    Dataset(DatasetCommand),
    /// Kinematics debugging over JSON lines (stdin -> stdout)
    #[command(subcommand)]
    Kin(KinCommand),
    /// Tracker calibration fits over JSON lines (stdin -> stdout)
    #[command(subcommand)]
    Calib(CalibCommand),
    /// Tracker gestures over JSON lines (stdin -> stdout)
    #[command(subcommand)]
    Gesture(GestureCommand),
    /// Re-run a recorded take through the core on the simulator from its raw input log
    #[command(
        long_about = "Re-run a recorded take through the same control loop and core on the simulator, \
from the operator's raw input that the recording session logged beside the dataset (.untether/inputs/). \
The session is replayed from its first tick with its logged loop times, so a take recorded on the \
simulator is reproduced bit for bit; with --teleop-config (layered over the session's own config) it \
reports how the commanded joints would have differed.",
        after_help = "Examples:\n  \
untether resim ~/data/tubes --episode 3\n  \
untether resim ~/data/tubes --episode 3 --teleop-config tight.toml --trace t.jsonl\n  \
untether resim ~/data/tubes --episode 3 --script-out take3.jsonl"
    )]
    Resim(ResimArgs),
    /// Replay a recorded episode's joint commands on the simulator or, with --robot ros2, the robot
    #[command(
        long_about = "Replay a recorded episode's joint commands (its `action`) through the same control loop and safety chain as teleop: the arms ease in from where they are to the episode's first frame, play every frame at the dataset's fps, then go to rest (--end). Stop (Space in the console, R3 on the pad, {\"action\":\"stop\"} in a script), stale input or robot state, a stick, a blocked arm or the collision guard ends it where the arms are commanded. An episode whose joints leave the buffered limits is refused before anything moves.",
        after_help = "Examples:
  untether replay ~/data/tubes --episode 3
  untether replay ~/data/tubes --episode 3 --headless --trace replay.jsonl
  untether replay ~/data/tubes --episode 3 --robot ros2 --end home"
    )]
    Replay(ReplayArgs),
    /// Config files: print the shipped ones (every key with its default) or the effective teleop config
    #[command(subcommand)]
    Config(ConfigCommand),
    /// Print a shell completion script
    #[command(after_help = "Examples:\n  \
untether completions bash > ~/.local/share/bash-completion/completions/untether\n  \
untether completions zsh > ~/.zfunc/_untether\n  \
untether completions fish > ~/.config/fish/completions/untether.fish")]
    Completions {
        #[arg(value_enum)]
        shell: clap_complete::Shell,
    },
}

#[derive(Debug, Clone, clap::Args)]
pub struct ResimArgs {
    /// The dataset folder (the one holding meta/info.json)
    pub dir: PathBuf,
    /// The episode to re-run
    #[arg(long)]
    pub episode: u64,
    /// A teleop config file layered over the session's own (e.g. tighter [safety] limits)
    #[arg(long, value_name = "FILE")]
    pub teleop_config: Option<PathBuf>,
    /// A keymap whose [gamepad] remap is applied to the logged pad (the pad the core saw)
    #[arg(long, value_name = "FILE")]
    pub keymap: Option<PathBuf>,
    /// Write the re-run's trace (the headless format), one line per recorded frame
    #[arg(long, value_name = "FILE")]
    pub trace: Option<PathBuf>,
    /// Write a headless script that plays the session up to the take's last frame
    #[arg(long, value_name = "FILE")]
    pub script_out: Option<PathBuf>,
    /// The comparison as JSON
    #[arg(long)]
    pub json: bool,
    /// Exit 1 unless every frame is reproduced bit for bit
    #[arg(long)]
    pub expect_exact: bool,
}

#[derive(Debug, Clone, clap::Args)]
pub struct ReplayArgs {
    /// The dataset folder (the one holding meta/info.json)
    pub dir: PathBuf,
    /// The episode to replay
    #[arg(long)]
    pub episode: u64,
    /// Where the arms go after the last frame
    #[arg(long, value_enum, default_value_t = ReplayEndArg::Sleep)]
    pub end: ReplayEndArg,
    /// Which robot to drive
    #[arg(long, value_enum, default_value_t = RobotKind::Sim)]
    pub robot: RobotKind,
    /// Run without the TUI; ends once the arms are at rest (or when --script ends)
    #[arg(long)]
    pub headless: bool,
    /// A headless script played alongside (e.g. a stop at 2 s: {"t":2,"action":"stop"})
    #[arg(long, value_name = "FILE", requires = "headless")]
    pub script: Option<PathBuf>,
    /// Write one JSON line per control tick (the headless trace, with a `replay` field)
    #[arg(long, value_name = "FILE", requires = "headless")]
    pub trace: Option<PathBuf>,
    /// Run on the wall clock instead of the simulated one
    #[arg(long, requires = "headless")]
    pub realtime: bool,
    /// Teleop config TOML (limits, collision clearance, home duration)
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Arm description TOML (default: the embedded vx300s)
    #[arg(long, value_name = "FILE")]
    pub robot_description: Option<PathBuf>,
    /// ROS 2 config TOML for --robot ros2
    #[arg(long, value_name = "FILE")]
    pub ros_config: Option<PathBuf>,
    /// Keymap TOML, layered over the default keymap
    #[arg(long, value_name = "FILE")]
    pub keymap: Option<PathBuf>,
    /// Theme: a name (dark, light) or a TOML file
    #[arg(long, value_name = "NAME|FILE")]
    pub theme: Option<String>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ReplayEndArg {
    /// The arms' rest pose
    Sleep,
    Home,
    /// Stay at the last frame
    Hold,
}

#[derive(Debug, Clone, Subcommand)]
pub enum ConfigCommand {
    /// Print a shipped config file with its comments: a starting point for a user file
    #[command(
        after_help = "A user file needs only the keys it changes (teleop: --config FILE or \
$XDG_CONFIG_HOME/untether/teleop.toml; keymap.toml and theme.toml in the same folder; ros: --ros-config \
FILE).\n\nExamples:\n  \
untether config print teleop > ~/.config/untether/teleop.toml\n  \
untether config print teleop --effective --config my.toml"
    )]
    Print {
        #[arg(value_enum)]
        kind: ConfigKind,
        /// teleop: print the values in use (the defaults with --config FILE or the user file over
        /// them), not the shipped file
        #[arg(long)]
        effective: bool,
        /// With --effective: the teleop config file to layer over the defaults
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
    },
    /// Where untether looks for user config files, and which exist
    Paths,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ConfigKind {
    Teleop,
    Keymap,
    Theme,
    ThemeLight,
    Ros,
    Arm,
}

#[derive(Debug, Clone, Subcommand)]
pub enum GestureCommand {
    /// G4's foot tap (a matched filter): foot samples {"t":s,"p":[x,y,z],"q":[x,y,z,w]} on stdin ->
    /// one line {"t":s,"score":c} per detected tap, flushed at once
    #[command(
        after_help = "The template FILE holds the recorded tap in the same line format (blank lines and `#` \
comments allowed); it is trimmed to the motion and refused when flat, too short or too long. A bad stdin \
line is reported on stderr with its line number and skipped (the stream keeps running; a gap of more than \
3 sample periods drops the filter's window). Exit code 0 at the end of input, 2 when the template or the \
threshold is refused.\n\nExample:\n  \
untether gesture tap --template tap.jsonl < foot.jsonl"
    )]
    Tap(GestureTapArgs),
}

#[derive(Debug, Clone, Args)]
pub struct GestureTapArgs {
    /// The recorded tap: JSON lines {"t":s,"p":[x,y,z],"q":[x,y,z,w]}
    #[arg(long, value_name = "FILE")]
    pub template: PathBuf,
    /// Minimum score 0 < x ≤ 1 for a tap (default 0.85)
    #[arg(long, value_name = "X")]
    pub threshold: Option<f64>,
}

#[derive(Debug, Clone, Subcommand)]
pub enum CalibCommand {
    /// Sphere fit (shoulder centre, arm radius) of straight-arm sweeps: lines {"p":[x,y,z]} ->
    /// one line {"center":[3],"radius":r,"rms":m,"planarity":p,"ok":b,"reason":"…"}
    #[command(
        after_help = "Exit code 0 when the fit passes the quality gates (teleop config [calibration]), 1 when \
it is refused (the reason says what to redo), 2 on bad input.\n\nExample:\n  \
untether calib sphere < sweeps.jsonl"
    )]
    Sphere(CalibArgs),
}

#[derive(Debug, Clone, Args)]
pub struct CalibArgs {
    /// Teleop config whose [calibration] gates apply (default: the shipped defaults)
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RobotKind {
    /// The built-in simulated Mobile ALOHA: two arms, base and cameras, no hardware
    Sim,
    /// A real robot over ROS 2 (Interbotix / Trossen ALOHA driver topics)
    Ros2,
}

#[derive(Debug, Clone, Args)]
pub struct TeleopArgs {
    /// Which robot to drive
    #[arg(long, value_enum, default_value_t = RobotKind::Sim, help_heading = "Robot")]
    pub robot: RobotKind,
    /// Run without the TUI, driven by --script
    #[arg(long, requires = "script", help_heading = "Headless sessions")]
    pub headless: bool,
    /// JSON-lines script of timed gamepad events, e.g. {"t":0.5,"press":"r1"} (docs/HEADLESS.md)
    #[arg(long, value_name = "FILE", help_heading = "Headless sessions")]
    pub script: Option<PathBuf>,
    /// Write one JSON line per control tick, and one per operator message, to FILE
    #[arg(
        long,
        value_name = "FILE",
        requires = "headless",
        help_heading = "Headless sessions"
    )]
    pub trace: Option<PathBuf>,
    /// The longest session a script may ask for: a script with an event later than this (s) is
    /// refused before the session starts
    #[arg(
        long,
        value_name = "S",
        default_value_t = 86_400.0,
        requires = "headless",
        help_heading = "Headless sessions"
    )]
    pub max_session_s: f64,
    /// Run on the wall clock instead of the simulated one (prints the measured loop period)
    #[arg(long, requires = "headless", help_heading = "Headless sessions")]
    pub realtime: bool,
    /// Record into this LeRobot v3.0 dataset (created, or resumed if it exists)
    #[arg(long, value_name = "DIR", help_heading = "Recording")]
    pub dataset: Option<PathBuf>,
    /// Language task for the episodes of this session, e.g. "pick up the tube"
    #[arg(long, value_name = "TEXT", help_heading = "Recording")]
    pub task: Option<String>,
    /// Teleop config TOML: speeds, workspace box, IK, deadman (defaults: src/config/teleop.toml)
    #[arg(long, value_name = "FILE", help_heading = "Robot")]
    pub config: Option<PathBuf>,
    /// Arm description TOML: screw axes, limits, named poses (default: the embedded vx300s)
    #[arg(long, value_name = "FILE", help_heading = "Robot")]
    pub robot_description: Option<PathBuf>,
    /// ROS 2 config TOML for --robot ros2: topics, QoS, domain id
    #[arg(long, value_name = "FILE", help_heading = "Robot")]
    pub ros_config: Option<PathBuf>,
    /// Keymap TOML, layered over the default keymap
    #[arg(long, value_name = "FILE", help_heading = "Console")]
    pub keymap: Option<PathBuf>,
    /// Theme: a name (dark, light) or a TOML file
    #[arg(long, value_name = "NAME|FILE", help_heading = "Console")]
    pub theme: Option<String>,
    /// What drives the arms: the pad and keys (rate control), or 6-DoF trackers (pose control: L1 / R1
    /// are clutches; sensors from the script's sensor lines, else ROS 2 PoseStamped topics)
    #[arg(long, value_enum, default_value_t = InputKind::Pad, help_heading = "Input")]
    pub input: InputKind,
    /// Tracker mapping (with --input tracker; default: the config's tracker.mapping)
    #[arg(long, value_enum, help_heading = "Input")]
    pub mapping: Option<MappingKind>,
    /// Whose calibration the human-fixed mapping uses and saves (default: $USER)
    #[arg(long, value_name = "NAME", help_heading = "Input")]
    pub operator: Option<String>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum InputKind {
    /// Gamepad sticks and keyboard keys
    Pad,
    /// 6-DoF trackers on the hands (SPEC §6)
    Tracker,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum MappingKind {
    /// Clutch per arm: the EE follows the hand's motion since the clutch engaged
    Reference,
    /// The hand's place on the calibrated shoulder sphere maps onto the arm's reach
    Human,
}

#[derive(Debug, Clone, Args)]
pub struct ReviewArgs {
    /// The dataset folder (the one holding meta/info.json)
    pub dir: PathBuf,
    /// Theme: a name (dark, light) or a TOML file
    #[arg(long, value_name = "NAME|FILE")]
    pub theme: Option<String>,
    /// Keymap TOML, layered over the default keymap
    #[arg(long, value_name = "FILE")]
    pub keymap: Option<PathBuf>,
    /// Write the dataset without the deleted episodes here and leave DIR untouched.
    #[arg(long, value_name = "NEW_DIR")]
    pub out: Option<PathBuf>,
}

#[derive(Debug, Subcommand)]
pub enum DatasetCommand {
    /// Summary of a dataset: episodes, frames, features, tasks
    Info {
        /// The dataset folder (the one holding meta/info.json)
        dir: PathBuf,
        /// Machine-readable JSON instead of text
        #[arg(long)]
        json: bool,
    },
    /// Structural and consistency checks: exit 0 when clean, 1 with one line per problem. Errors are
    /// what the real lerobot loader fails on or reads wrongly; warnings what it reads correctly but
    /// lerobot would not write (a codec label, an integer width, float32 timestamps, extra keys)
    Check {
        /// The dataset folder (the one holding meta/info.json)
        dir: PathBuf,
        /// One JSON object per problem instead of text
        #[arg(long)]
        json: bool,
        /// Warnings fail too (exit 1): for datasets that must be exactly what lerobot writes
        #[arg(long)]
        strict: bool,
        /// Skip decoding every video and PNG frame (the slow part): videos are only probed and PNG
        /// headers read, so a damaged frame can pass; the summary says so
        #[arg(long)]
        quick: bool,
    },
    /// Delete episodes, rewriting the dataset (built beside it, swapped in only on success); prints
    /// the old → new index map
    Delete {
        /// The dataset folder (the one holding meta/info.json)
        dir: PathBuf,
        /// Episode indices to delete, e.g. 1,3,7 or 0,5-9
        #[arg(
            long,
            value_name = "LIST",
            required_unless_present = "from_review",
            conflicts_with = "from_review"
        )]
        episodes: Option<String>,
        /// Delete the episodes `untether review` marked delete and apply its trim marks (the
        /// notes file DIR/.untether/episodes.json), as review's apply does
        #[arg(long)]
        from_review: bool,
        /// Write the result here and leave DIR untouched
        #[arg(long, value_name = "NEW_DIR")]
        out: Option<PathBuf>,
    },
    /// Trim one episode: keep --start..--end (seconds), or cut its idle head and tail (--auto)
    Trim {
        /// The dataset folder (the one holding meta/info.json)
        dir: PathBuf,
        /// The episode to trim
        #[arg(long)]
        episode: u64,
        /// Keep from this time (seconds from the episode's start; default: its start)
        #[arg(long, value_name = "S", conflicts_with = "auto")]
        start: Option<f64>,
        /// Keep up to this time (seconds from the episode's start; default: its end)
        #[arg(long, value_name = "S", conflicts_with = "auto")]
        end: Option<f64>,
        /// Cut the idle head and tail: the frames before the state first moves and after it last
        /// moves (faster than --idle-speed for at least 0.2 s), keeping --margin on each side
        #[arg(long)]
        auto: bool,
        /// Stillness threshold for --auto (state units per second, e.g. rad/s)
        #[arg(long, default_value_t = 0.05, value_name = "X")]
        idle_speed: f64,
        /// Seconds kept before the first and after the last motion with --auto
        #[arg(long, default_value_t = 0.2, value_name = "S")]
        margin: f64,
        /// Only print what would be cut
        #[arg(long)]
        dry_run: bool,
        /// Write the result here and leave DIR untouched
        #[arg(long, value_name = "NEW_DIR")]
        out: Option<PathBuf>,
    },
    /// Split into datasets of chosen episodes: --parts train=0,2,3 val=1,4 writes OUT/train, OUT/val
    Split {
        /// The dataset folder (the one holding meta/info.json); left untouched
        dir: PathBuf,
        /// NAME=EPISODES pairs; episodes as a list and ranges, e.g. train=0-39,45 val=40-44
        #[arg(long, num_args = 1.., required = true, value_name = "NAME=LIST")]
        parts: Vec<String>,
        /// The folder the parts are written into (OUT/NAME each; created if missing)
        #[arg(long, value_name = "OUT")]
        out_root: PathBuf,
    },
    /// Merge datasets into a new one: merge OUT SRC1 SRC2 ... (same robot, fps, features and video format)
    Merge {
        /// The new dataset folder (must not exist, or be empty)
        out: PathBuf,
        /// The datasets to merge, in order (their episodes follow each other); left untouched
        #[arg(required = true, num_args = 2..)]
        sources: Vec<PathBuf>,
    },
    /// Recompute every statistic from the data and the decoded frames (per episode and pooled)
    Stats {
        /// The dataset folder (the one holding meta/info.json)
        dir: PathBuf,
        /// Write the result here and leave DIR untouched
        #[arg(long, value_name = "NEW_DIR")]
        out: Option<PathBuf>,
    },
    /// Repair a dataset another writer left broken: keep the longest prefix of whole episodes, say what was dropped
    Repair {
        /// The dataset folder (the one holding meta/info.json)
        dir: PathBuf,
        /// Only say what would be kept and dropped
        #[arg(long)]
        dry_run: bool,
        /// Write the result here and leave DIR untouched
        #[arg(long, value_name = "NEW_DIR")]
        out: Option<PathBuf>,
    },
    /// Change task texts: --set TEXT [--episodes LIST], or --replace OLD=NEW
    Tasks {
        /// The dataset folder (the one holding meta/info.json)
        dir: PathBuf,
        /// The new task of every frame of the chosen episodes
        #[arg(
            long,
            value_name = "TEXT",
            required_unless_present = "replace",
            conflicts_with = "replace"
        )]
        set: Option<String>,
        /// The episodes --set applies to (default: all), e.g. 0,3-5
        #[arg(long, value_name = "LIST", requires = "set")]
        episodes: Option<String>,
        /// Rename one task everywhere it appears: OLD=NEW (exact text)
        #[arg(long, value_name = "OLD=NEW")]
        replace: Option<String>,
        /// Write the result here and leave DIR untouched
        #[arg(long, value_name = "NEW_DIR")]
        out: Option<PathBuf>,
    },
    /// Remove a feature (a camera or a signal) from every episode
    RemoveFeature {
        /// The dataset folder (the one holding meta/info.json)
        dir: PathBuf,
        /// The feature's key, e.g. observation.images.cam_low (repeat for several)
        #[arg(long = "feature", required = true, value_name = "KEY")]
        features: Vec<String>,
        /// Write the result here and leave DIR untouched
        #[arg(long, value_name = "NEW_DIR")]
        out: Option<PathBuf>,
    },
    /// The episodes to train on, from review's decisions: JSON {"episodes": [...], "keep", "delete",
    /// "needs_review", "undecided", "trims"} (or one index a line with --text). Needs-review
    /// episodes are never in the list
    KeepList {
        /// The dataset folder (the one holding meta/info.json)
        dir: PathBuf,
        /// Write here instead of standard output
        #[arg(long, short, value_name = "FILE")]
        out: Option<PathBuf>,
        /// One episode index a line instead of JSON
        #[arg(long)]
        text: bool,
        /// Only the episodes marked keep (default: every episode not marked delete or needs review)
        #[arg(long)]
        only_keep: bool,
    },
    /// Re-encode the videos to lerobot's AV1 settings (after a session; live recording uses H.264)
    Transcode {
        /// The dataset folder (the one holding meta/info.json)
        dir: PathBuf,
    },
}

#[derive(Debug, Subcommand)]
pub enum KinCommand {
    /// Forward kinematics: lines {"q":[6]} -> {"T":[[4x4]]}
    Fk(KinArgs),
    /// Inverse kinematics: lines {"T":[[4x4]],"q0":[6],"solver":"newton"|"dls"|"g4"} -> {"q":[6],"ok":b,"iterations":n}
    Ik(KinArgs),
}

#[derive(Debug, Clone, Args)]
pub struct KinArgs {
    /// Arm description TOML (default: the embedded vx300s)
    #[arg(long, value_name = "FILE")]
    pub robot_description: Option<PathBuf>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn the_cli_definition_is_consistent() {
        Cli::command().debug_assert();
        // Headless-only flags need --headless; --headless needs a script.
        assert!(Cli::try_parse_from(["untether", "teleop", "--realtime"]).is_err());
        assert!(Cli::try_parse_from(["untether", "teleop", "--headless"]).is_err());
        let ok = Cli::try_parse_from([
            "untether",
            "teleop",
            "--headless",
            "--script",
            "s",
            "--trace",
            "t",
            "--realtime",
        ]);
        assert!(ok.is_ok());
    }
}
