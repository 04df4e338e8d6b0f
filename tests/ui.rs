//! The console's integration tests: the config corpus (valid / invalid keymaps and themes) and the
//! screen snapshots. One test binary on purpose (each binary links the whole crate).

use std::path::{Path, PathBuf};
use untether::ui::config_file::ConfigFileError;
use untether::ui::keymap::{load_keymap, Context, Keymap};
use untether::ui::theme::{load_theme, Theme};
use untether::ui::Key;

fn fixtures(kind: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(kind);
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    v.sort();
    v
}

fn load(path: &Path) -> Result<(), ConfigFileError> {
    let name = path.file_name().unwrap().to_str().unwrap();
    if name.starts_with("keymap-") {
        load_keymap(Some(path), None).map(|_| ())
    } else if name.starts_with("theme-") {
        load_theme(Some(path.to_str().unwrap()), None).map(|_| ())
    } else {
        panic!("fixture {name} must start with keymap- or theme-")
    }
}

#[test]
fn corpus_valid_files_load() {
    let files = fixtures("valid");
    assert!(files.len() >= 4);
    for f in files {
        load(&f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
    }
}

#[test]
fn corpus_valid_files_do_what_they_say() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/valid");
    let km = load_keymap(Some(&dir.join("keymap-vim-arms.toml")), None)
        .unwrap()
        .value;
    let k = |s: &str| Key::parse(s).unwrap();
    assert_eq!(
        km.lookup(Context::Teleop, &k("k")).unwrap().run.to_string(),
        "axis left_y +1"
    );
    assert!(km.lookup(Context::Teleop, &k("w")).is_none());
    assert!(
        km.lookup(Context::Teleop, &k("r")).is_some(),
        "other defaults kept"
    );
    let km = load_keymap(Some(&dir.join("keymap-empty.toml")), None)
        .unwrap()
        .value;
    assert_eq!(km, Keymap::default_keymap());
    let t = load_theme(
        Some(dir.join("theme-high-contrast.toml").to_str().unwrap()),
        None,
    )
    .unwrap()
    .value;
    assert_eq!(t.name, "high-contrast");
    assert_ne!(t, Theme::dark());
}

/// (file, line, what the message says, what the fix says)
const INVALID: &[(&str, usize, &str, &str)] = &[
    (
        "keymap-axis-value.toml",
        3,
        "axis value \"2\" must be a number in [-1, 1]",
        "use +1 or -1",
    ),
    (
        "keymap-bad-button.toml",
        3,
        "unknown pad button \"l4\"",
        "use one of the buttons listed",
    ),
    (
        "keymap-duplicate.toml",
        4,
        "\"w\" is bound twice (first on line 3)",
        "keep one binding per key",
    ),
    (
        "keymap-gamepad-control.toml",
        3,
        "[gamepad] unknown pad control \"w\"",
        "use a button",
    ),
    (
        "keymap-gamepad-mismatch.toml",
        3,
        "[gamepad] \"left_y\" cannot run \"hold l2\"",
        "a pad axis runs",
    ),
    (
        "keymap-hold-outside-teleop.toml",
        3,
        "[record] \"hold l2\" is a hold-type action",
        "move this binding to [teleop]",
    ),
    ("keymap-syntax.toml", 3, "", "fix the TOML syntax"),
    (
        "keymap-typo-field.toml",
        3,
        "unknown field `key`",
        "each entry is { on =",
    ),
    (
        "keymap-unknown-action.toml",
        3,
        "unknown action \"fly forward\"",
        "write one of",
    ),
    (
        "keymap-unknown-key.toml",
        3,
        "unknown key \"<Hyper-w>\"",
        "write a single character",
    ),
    (
        "keymap-unknown-section.toml",
        1,
        "unknown field `drive`",
        "sections are [teleop], [record]",
    ),
    (
        "theme-bad-extends.toml",
        0,
        "extends = \"solarized\" is not a built-in theme",
        "use extends = \"dark\" or \"light\"",
    ),
    (
        "theme-bold-type.toml",
        3,
        "invalid type",
        "bold/italic/... are true or false",
    ),
    (
        "theme-style-field.toml",
        2,
        "unknown field `colour`",
        "a role is a table like",
    ),
    (
        "theme-unknown-colour.toml",
        3,
        "unknown colour \"orange\"",
        "ANSI colour names",
    ),
    (
        "theme-unknown-role.toml",
        2,
        "unknown field `okay`",
        "use one of the roles",
    ),
];

#[test]
fn corpus_invalid_files_fail_with_their_message() {
    let files = fixtures("invalid");
    let names: Vec<String> = files
        .iter()
        .map(|f| f.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    let listed: Vec<&str> = INVALID.iter().map(|r| r.0).collect();
    assert_eq!(
        names, listed,
        "every invalid fixture has exactly one row in INVALID"
    );
    for (f, (name, line, message, fix)) in files.iter().zip(INVALID) {
        let err = load(f).expect_err(name);
        let text = err.to_string();
        assert!(
            text.starts_with(&f.display().to_string()),
            "{name}: names the file: {text}"
        );
        assert!(
            text.contains(message),
            "{name}: message {message:?} in {text}"
        );
        assert!(
            text.contains(&format!("fix: {fix}")) || text.contains(fix),
            "{name}: fix {fix:?} in {text}"
        );
        match &err {
            ConfigFileError::Parse { line: l, .. } => {
                assert_eq!(*l, *line, "{name}: line in {text}")
            }
            ConfigFileError::Invalid { .. } => {
                assert_eq!(*line, 0, "{name}: expected a located error: {text}")
            }
            ConfigFileError::Io { .. } => panic!("{name}: io error {text}"),
        }
    }
}

#[test]
fn broken_default_location_file_warns_and_runs_on_defaults() {
    let dir = tempfile::tempdir().unwrap();
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/invalid");
    std::fs::copy(
        src.join("keymap-unknown-action.toml"),
        dir.path().join("keymap.toml"),
    )
    .unwrap();
    std::fs::copy(
        src.join("theme-unknown-colour.toml"),
        dir.path().join("theme.toml"),
    )
    .unwrap();
    let km = load_keymap(None, Some(dir.path())).unwrap();
    assert_eq!(km.value, Keymap::default_keymap());
    let w = km.warning.unwrap().to_string();
    assert!(
        w.contains("keymap.toml:3:") && w.contains("unknown action"),
        "{w}"
    );
    let th = load_theme(None, Some(dir.path())).unwrap();
    assert_eq!(th.value, Theme::dark());
    assert!(th.warning.unwrap().to_string().contains("theme.toml:3:"));
}

#[test]
fn shipped_keymap_and_themes_parse() {
    Keymap::parse(
        "keymaps/default.toml",
        untether::ui::keymap::DEFAULT_KEYMAP_TOML,
        None,
    )
    .unwrap();
    Theme::parse("themes/dark.toml", untether::ui::theme::DARK_TOML, None).unwrap();
    Theme::parse("themes/light.toml", untether::ui::theme::LIGHT_TOML, None).unwrap();
}
