//! `untether config print|paths`: the shipped config files (with their comments), the effective teleop
//! config, and where user files are looked for.

use crate::cli::{ConfigCommand, ConfigKind};
use anyhow::Context;

pub fn run(cmd: ConfigCommand) -> anyhow::Result<i32> {
    match cmd {
        ConfigCommand::Print {
            kind,
            effective,
            config,
        } => {
            if effective {
                anyhow::ensure!(
                    kind == ConfigKind::Teleop,
                    "--effective prints the teleop config only (the others are used as shipped, or as \
                     the user file says)"
                );
                let cfg = super::teleop::teleop_config_from(config.as_deref())?;
                let text = toml::to_string(&cfg).context("cannot print the teleop config")?;
                print!("{text}");
            } else {
                anyhow::ensure!(
                    config.is_none(),
                    "--config only goes with --effective (the shipped file is printed as it is)"
                );
                print!("{}", shipped(kind));
            }
            Ok(0)
        }
        ConfigCommand::Paths => {
            match crate::config::config_dir() {
                Some(d) => {
                    println!("user config folder: {}", d.display());
                    for f in ["teleop.toml", "keymap.toml", "theme.toml"] {
                        let p = d.join(f);
                        println!(
                            "  {f:<12} {}",
                            if p.exists() {
                                "present (layered over the defaults)"
                            } else {
                                "absent (the defaults apply)"
                            }
                        );
                    }
                }
                None => println!("no user config folder: neither XDG_CONFIG_HOME nor HOME is set"),
            }
            println!(
                "datasets without --dataset: {}",
                crate::config::data_dir().join("datasets").display()
            );
            Ok(0)
        }
    }
}

/// The embedded text of a shipped file.
pub fn shipped(kind: ConfigKind) -> &'static str {
    match kind {
        ConfigKind::Teleop => crate::teleop::config::DEFAULT_TELEOP_TOML,
        ConfigKind::Keymap => crate::keymap::DEFAULT_KEYMAP_TOML,
        ConfigKind::Theme => crate::ui::theme::DARK_TOML,
        ConfigKind::ThemeLight => crate::ui::theme::LIGHT_TOML,
        ConfigKind::Ros => crate::robot::ros2::config::DEFAULT_ROS_TOML,
        ConfigKind::Arm => crate::kinematics::robot::VX300S_TOML,
    }
}
