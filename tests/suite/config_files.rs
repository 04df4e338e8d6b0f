//! User config files as an operator writes them: partial teleop files layered over the defaults (by
//! `--config` and from the XDG folder), `untether config print|paths`, shell completions.

use crate::support::{self, Script};
use std::path::Path;

/// The period of a headless session's ticks (s), from its trace.
fn tick_period(trace: &Path) -> f64 {
    let ts: Vec<f64> = std::fs::read_to_string(trace)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|v| v.get("tick").is_some())
        .map(|v| v["t"].as_f64().unwrap())
        .collect();
    assert!(ts.len() > 10, "{} ticks", ts.len());
    ts[ts.len() - 1] - ts[ts.len() - 2]
}

fn headless(dir: &Path, extra: &[&str], envs: &[(&str, &Path)]) -> std::process::Output {
    let script = Script::new().end(0.5).write(&dir.join("s.jsonl"));
    let mut cmd = support::untether_cmd();
    cmd.args(["teleop", "--headless", "--script"])
        .arg(&script)
        .arg("--trace")
        .arg(dir.join("t.jsonl"))
        .args(extra)
        .env_remove("XDG_CONFIG_HOME");
    for (k, v) in envs {
        cmd.env(k, v);
    }
    cmd.output().unwrap()
}

#[test]
fn a_partial_teleop_file_changes_only_its_keys() {
    let tmp = tempfile::tempdir().unwrap();
    let f = tmp.path().join("mine.toml");
    std::fs::write(&f, "rate_hz = 40.0\n\n[recording]\nepisode_s = 30.0\n").unwrap();
    let out = headless(tmp.path(), &["--config", f.to_str().unwrap()], &[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!((tick_period(&tmp.path().join("t.jsonl")) - 0.025).abs() < 1e-9);
    // What the effective config says: the two keys changed, everything else the defaults.
    let out = support::untether_output(&[
        "config",
        "print",
        "teleop",
        "--effective",
        "--config",
        f.to_str().unwrap(),
    ]);
    assert!(out.status.success());
    let printed = String::from_utf8(out.stdout).unwrap();
    let eff = untether::teleop::TeleopConfig::from_toml(&printed, "printed").unwrap();
    let mut want = untether::teleop::TeleopConfig {
        rate_hz: 40.0,
        ..Default::default()
    };
    want.recording.episode_s = 30.0;
    assert_eq!(eff, want);
    // A key that does not exist is refused, naming the file and the key.
    std::fs::write(&f, "[speed]\nfastest = 2.0\n").unwrap();
    let out = headless(tmp.path(), &["--config", f.to_str().unwrap()], &[]);
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("mine.toml") && e.contains("fastest"), "{e}");
    // So is a bad value, with its line.
    std::fs::write(&f, "# mine\nrate_hz = -5.0\n").unwrap();
    let out = headless(tmp.path(), &["--config", f.to_str().unwrap()], &[]);
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("mine.toml") && e.contains(":2") && e.contains("rate_hz"),
        "{e}"
    );
}

#[test]
fn the_user_teleop_file_in_the_xdg_folder_is_layered_and_a_broken_one_stops_the_start() {
    let tmp = tempfile::tempdir().unwrap();
    let xdg = tmp.path().join("xdg");
    std::fs::create_dir_all(xdg.join("untether")).unwrap();
    let f = xdg.join("untether/teleop.toml");
    std::fs::write(&f, "rate_hz = 25.0\n").unwrap();
    let out = headless(tmp.path(), &[], &[("XDG_CONFIG_HOME", &xdg)]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!((tick_period(&tmp.path().join("t.jsonl")) - 0.04).abs() < 1e-9);
    // --config wins over the user file.
    let mine = tmp.path().join("mine.toml");
    std::fs::write(&mine, "rate_hz = 50.0\n").unwrap();
    let out = headless(
        tmp.path(),
        &["--config", mine.to_str().unwrap()],
        &[("XDG_CONFIG_HOME", &xdg)],
    );
    assert!(out.status.success());
    assert!((tick_period(&tmp.path().join("t.jsonl")) - 0.02).abs() < 1e-9);
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_untether"))
        .args(["config", "paths"])
        .env("XDG_CONFIG_HOME", &xdg)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains(&xdg.join("untether").display().to_string())
            && text.contains("teleop.toml  present"),
        "{text}"
    );
    // A broken user file is not skipped (it may hold tighter limits): the start stops and says where.
    std::fs::write(&f, "rate_hz = \n").unwrap();
    let out = headless(tmp.path(), &[], &[("XDG_CONFIG_HOME", &xdg)]);
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains(&f.display().to_string()), "{e}");
}

#[test]
fn config_print_gives_the_shipped_files_and_completions_cover_the_commands() {
    let out = support::untether_output(&["config", "print", "teleop"]);
    assert!(out.status.success());
    assert_eq!(
        String::from_utf8(out.stdout).unwrap(),
        untether::teleop::config::DEFAULT_TELEOP_TOML
    );
    for (kind, what) in [
        ("keymap", "[teleop]"),
        ("theme", "[roles]"),
        ("theme-light", "[roles]"),
        ("ros", "[joy]"),
        ("arm", "vx300s"),
    ] {
        let out = support::untether_output(&["config", "print", kind]);
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success() && text.contains(what),
            "{kind}: {text}"
        );
    }
    let out = support::untether_output(&["config", "print", "keymap", "--effective"]);
    assert_eq!(out.status.code(), Some(2));
    for (shell, option) in [
        ("bash", "--dataset"),
        ("zsh", "--dataset"),
        ("fish", "-l dataset"),
    ] {
        let out = support::untether_output(&["completions", shell]);
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{shell}");
        for sub in ["teleop", "review", "dataset", "config", "delete", option] {
            assert!(text.contains(sub), "{shell} completions lack {sub}");
        }
    }
}
