//! Everything the user can hand us as a file: one `ConfigError` (file, line:column, a fix sentence) for
//! every config file (teleop, ROS, arm description, keymap, theme), one `load_toml` for the typed
//! files, one layered loader (explicit / user default / built-in) for the keymap and the theme, and
//! the XDG folders. A leaf: std, serde, toml and thiserror only; nothing from the crate.
//! (The embedded defaults `teleop.toml`, `ros.toml`, `vx300s.toml` sit in this folder.)

use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};

/// A config file that could not be used. Every variant names the file; parse errors also carry the
/// line and column. Parse and Invalid errors end with a sentence on what to change.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read {file}: {reason}")]
    Io { file: String, reason: String },
    #[error("{file}:{line}:{column}: {message}\n  fix: {fix}")]
    Parse {
        file: String,
        line: usize,
        column: usize,
        message: String,
        fix: String,
    },
    #[error("{file}: {message}\n  fix: {fix}")]
    Invalid {
        file: String,
        message: String,
        fix: String,
    },
}

impl ConfigError {
    /// The file (or, for a bad name such as `--theme solarized`, the value) the error is about.
    pub fn file(&self) -> &str {
        match self {
            ConfigError::Io { file, .. }
            | ConfigError::Parse { file, .. }
            | ConfigError::Invalid { file, .. } => file,
        }
    }

    /// A parse error from a toml/serde error, located by its span in `text`. `fix` turns the message
    /// into advice (callers know which grammar applies).
    pub fn from_toml(
        file: &str,
        text: &str,
        err: &toml::de::Error,
        fix: &dyn Fn(&str) -> String,
    ) -> Self {
        let message = err.message().trim().to_string();
        // No span (rare in toml's errors): the top of the file.
        let offset = err.span().map_or(0, |span| span.start);
        let fix = fix(&message);
        ConfigError::at(file, text, offset, message, fix)
    }

    /// A located error at byte `offset` of `text` (for problems found after parsing, with a span).
    pub fn at(file: &str, text: &str, offset: usize, message: String, fix: String) -> Self {
        let (line, column) = line_col(text, offset);
        ConfigError::Parse {
            file: file.to_string(),
            line,
            column,
            message,
            fix,
        }
    }
}

/// 1-based line and column of a byte offset.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = text.get(..offset).unwrap_or(text);
    let line = before.matches('\n').count() + 1;
    let column = before
        .rsplit('\n')
        .next()
        .map(|l| l.chars().count())
        .unwrap_or(0)
        + 1;
    (line, column)
}

pub fn read_file(path: &Path) -> Result<String, ConfigError> {
    std::fs::read_to_string(path).map_err(|e| ConfigError::Io {
        file: path.display().to_string(),
        reason: e.to_string(),
    })
}

/// A typed config file (teleop, ROS, arm description): read as `Raw` by serde, then checked (and
/// converted) by `check`, whose message names the key, quotes the value and says what is allowed.
pub trait TomlFile: Sized {
    /// What the file is, in the operator's words: "teleop config".
    const WHAT: &'static str;
    /// Where the shipped file with every key is: "src/config/teleop.toml".
    const SHIPPED: &'static str;
    type Raw: DeserializeOwned;
    fn check(raw: Self::Raw) -> Result<Self, String>;
}

/// Read and check a typed config file.
pub fn load_toml<T: TomlFile>(path: &Path) -> Result<T, ConfigError> {
    let text = read_file(path)?;
    parse_toml(&text, &path.display().to_string())
}

/// Parse and check a typed config file's `text`; `file` names it in errors.
pub fn parse_toml<T: TomlFile>(text: &str, file: &str) -> Result<T, ConfigError> {
    let raw: T::Raw = toml::from_str(text).map_err(|e| {
        ConfigError::from_toml(file, text, &e, &|_| {
            format!(
                "correct this line of the {}; {} lists every key with its default",
                T::WHAT,
                T::SHIPPED
            )
        })
    })?;
    check_raw(raw, text, file)
}

/// Parse `text` as overrides of the embedded `defaults` (a user file may give only the keys it
/// changes): tables merge key by key, every other value replaces the default's. Syntax errors point
/// into `text`; unknown keys and wrong types are refused as in a full file.
pub fn parse_toml_over<T: TomlFile>(
    defaults: &str,
    text: &str,
    file: &str,
) -> Result<T, ConfigError> {
    let fix = || {
        format!(
            "correct this key of the {}; {} lists every key with its default",
            T::WHAT,
            T::SHIPPED
        )
    };
    let user: toml::Table =
        toml::from_str(text).map_err(|e| ConfigError::from_toml(file, text, &e, &|_| fix()))?;
    let mut merged: toml::Table = toml::from_str(defaults).map_err(|e| ConfigError::Invalid {
        file: format!("<embedded {}>", T::WHAT),
        message: e.to_string(),
        fix: "this is a build defect: report it".into(),
    })?;
    merge_tables(&mut merged, user);
    let raw: T::Raw = toml::Value::Table(merged)
        .try_into()
        .map_err(|e: toml::de::Error| located(text, file, e.message().trim().to_string(), fix()))?;
    check_raw(raw, text, file)
}

/// `T::check` of a parsed file, its message placed at the key it names.
fn check_raw<T: TomlFile>(raw: T::Raw, text: &str, file: &str) -> Result<T, ConfigError> {
    T::check(raw).map_err(|message| {
        let fix = format!(
            "change that value in the {}; {} has working values",
            T::WHAT,
            T::SHIPPED
        );
        located(text, file, message, fix)
    })
}

/// An error about the key `message` starts with: at its value in `text` when it is written there.
fn located(text: &str, file: &str, message: String, fix: String) -> ConfigError {
    match locate_key(text, &message) {
        Some(offset) => ConfigError::at(file, text, offset, message, fix),
        None => ConfigError::Invalid {
            file: file.to_string(),
            message,
            fix,
        },
    }
}

/// `over` into `base`: a table into a table key by key, anything else replaces.
fn merge_tables(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge_tables(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// Where the key a check message starts with is written in `text` (`ik.eomg = 0: …`, `workspace: …`,
/// `poses.home: …`, `limits.buffer for elbow …`): the byte offset of its value, found through toml's
/// spanned document. None when the message names no key of the file (then the error has no position).
fn locate_key(text: &str, message: &str) -> Option<usize> {
    let end = message
        .find(|c: char| !(c.is_alphanumeric() || c == '_' || c == '.'))
        .unwrap_or(message.len());
    let path = message[..end].trim_end_matches('.');
    if path.is_empty() {
        return None;
    }
    let doc = toml::de::DeTable::parse(text).ok()?;
    let mut table = doc.get_ref();
    let parts: Vec<&str> = path.split('.').collect();
    for (i, part) in parts.iter().enumerate() {
        let (_, value) = table.iter().find(|(k, _)| k.get_ref() == part)?;
        if i + 1 == parts.len() {
            return Some(value.span().start);
        }
        match value.get_ref() {
            toml::de::DeValue::Table(t) => table = t,
            _ => return Some(value.span().start),
        }
    }
    None
}

/// Where a user file came from: that decides whether its errors are fatal.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Source {
    /// Embedded default.
    Builtin(&'static str),
    /// The user file in the default location (errors: shown in the console, defaults used).
    UserDefault(PathBuf),
    /// Named on the command line (errors: startup fails).
    Explicit(PathBuf),
}

impl Source {
    pub fn describe(&self) -> String {
        match self {
            Source::Builtin(name) => format!("built-in {name}"),
            Source::UserDefault(p) | Source::Explicit(p) => p.display().to_string(),
        }
    }
}

/// A loaded user-facing config value, with where it came from and a non-fatal problem to show.
#[derive(Debug, Clone)]
pub struct Loaded<T> {
    pub value: T,
    pub source: Source,
    /// A broken file in the default location: shown to the operator, defaults used.
    pub warning: Option<ConfigError>,
}

/// The layered policy (bottom, yazi): an `explicit` file (from the command line) must work; else the
/// user's `file_name` in `user_dir` is used when it parses, and is returned as a warning with the
/// built-in `default` when it does not; else the built-in `default` (`builtin` names it).
/// `parse(file, text, base)` reads a file layered over `base`.
pub fn load_layered<T>(
    explicit: Option<&Path>,
    user_dir: Option<&Path>,
    file_name: &str,
    builtin: &'static str,
    default: T,
    parse: &dyn Fn(&str, &str, &T) -> Result<T, ConfigError>,
) -> Result<Loaded<T>, ConfigError> {
    if let Some(path) = explicit {
        let text = read_file(path)?;
        let value = parse(&path.display().to_string(), &text, &default)?;
        return Ok(Loaded {
            value,
            source: Source::Explicit(path.to_path_buf()),
            warning: None,
        });
    }
    if let Some(dir) = user_dir {
        let path = dir.join(file_name);
        if path.exists() {
            let parsed = read_file(&path)
                .and_then(|text| parse(&path.display().to_string(), &text, &default));
            return Ok(match parsed {
                Ok(value) => Loaded {
                    value,
                    source: Source::UserDefault(path),
                    warning: None,
                },
                Err(e) => Loaded {
                    value: default,
                    source: Source::Builtin(builtin),
                    warning: Some(e),
                },
            });
        }
    }
    Ok(Loaded {
        value: default,
        source: Source::Builtin(builtin),
        warning: None,
    })
}

/// `$XDG_CONFIG_HOME/untether`, else `$HOME/.config/untether`.
pub fn config_dir() -> Option<PathBuf> {
    config_dir_from(
        std::env::var_os("XDG_CONFIG_HOME").map(PathBuf::from),
        std::env::var_os("HOME").map(PathBuf::from),
    )
}

pub fn config_dir_from(xdg: Option<PathBuf>, home: Option<PathBuf>) -> Option<PathBuf> {
    match xdg {
        Some(x) if x.is_absolute() => Some(x.join("untether")),
        _ => home.map(|h| h.join(".config").join("untether")),
    }
}

/// `$XDG_DATA_HOME/untether`, else `$HOME/.local/share/untether`, else `./untether`.
pub fn data_dir() -> PathBuf {
    data_dir_from(
        std::env::var_os("XDG_DATA_HOME").map(PathBuf::from),
        std::env::var_os("HOME").map(PathBuf::from),
    )
}

pub fn data_dir_from(xdg: Option<PathBuf>, home: Option<PathBuf>) -> PathBuf {
    xdg.filter(|p| p.is_absolute())
        .or_else(|| home.map(|h| h.join(".local/share")))
        .unwrap_or_else(|| PathBuf::from("."))
        .join("untether")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_col_counts_from_one() {
        let t = "a = 1\nbb = 2\n";
        assert_eq!(line_col(t, 0), (1, 1));
        assert_eq!(line_col(t, 6), (2, 1));
        assert_eq!(line_col(t, 9), (2, 4));
        assert_eq!(line_col(t, 999), (3, 1));
    }

    #[test]
    fn xdg_wins_over_home_and_must_be_absolute() {
        let d = config_dir_from(Some("/x".into()), Some("/h".into()));
        assert_eq!(d, Some(PathBuf::from("/x/untether")));
        let d = config_dir_from(Some("rel".into()), Some("/h".into()));
        assert_eq!(d, Some(PathBuf::from("/h/.config/untether")));
        assert_eq!(config_dir_from(None, None), None);
    }

    #[test]
    fn data_dir_follows_the_same_rule_with_a_last_resort() {
        let d = data_dir_from(Some("/x".into()), Some("/h".into()));
        assert_eq!(d, PathBuf::from("/x/untether"));
        let d = data_dir_from(Some("rel".into()), Some("/h".into()));
        assert_eq!(d, PathBuf::from("/h/.local/share/untether"));
        assert_eq!(data_dir_from(None, None), PathBuf::from("./untether"));
    }

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Demo {
        rate_hz: f64,
    }

    impl TomlFile for Demo {
        const WHAT: &'static str = "demo config";
        const SHIPPED: &'static str = "demo.toml";
        type Raw = Demo;
        fn check(raw: Demo) -> Result<Demo, String> {
            if raw.rate_hz > 0.0 {
                Ok(raw)
            } else {
                Err(format!(
                    "rate_hz = {}: must be a positive number",
                    raw.rate_hz
                ))
            }
        }
    }

    #[test]
    fn typed_files_get_line_column_and_a_fix() {
        let e = parse_toml::<Demo>("\nrate = 1\n", "d.toml").unwrap_err();
        let s = e.to_string();
        assert!(s.starts_with("d.toml:2:1: unknown field `rate`"), "{s}");
        assert!(
            s.contains("fix: correct this line of the demo config"),
            "{s}"
        );
        // A check error is located at the key it names.
        let e = parse_toml::<Demo>("rate_hz = 0.0\n", "d.toml").unwrap_err();
        assert!(
            e.to_string()
                .starts_with("d.toml:1:11: rate_hz = 0: must be a positive number"),
            "{e}"
        );
        assert!(
            e.to_string()
                .contains("fix: change that value in the demo config"),
            "{e}"
        );
        let e = load_toml::<Demo>(Path::new("/nonexistent/d.toml")).unwrap_err();
        assert!(
            e.to_string().starts_with("cannot read /nonexistent/d.toml"),
            "{e}"
        );
    }

    #[test]
    fn layered_explicit_fails_default_location_warns() {
        let parse = |_: &str, text: &str, _: &u32| {
            text.trim()
                .parse::<u32>()
                .map_err(|e| ConfigError::Invalid {
                    file: "n".into(),
                    message: e.to_string(),
                    fix: "write a number".into(),
                })
        };
        let dir = tempfile::tempdir().unwrap();
        let l = load_layered(None, Some(dir.path()), "n.toml", "n", 7, &parse).unwrap();
        assert_eq!((l.value, l.source), (7, Source::Builtin("n")));
        std::fs::write(dir.path().join("n.toml"), "x").unwrap();
        let l = load_layered(None, Some(dir.path()), "n.toml", "n", 7, &parse).unwrap();
        assert_eq!(l.value, 7);
        assert!(l.warning.is_some());
        let f = dir.path().join("n.toml");
        assert!(load_layered(Some(&f), None, "n.toml", "n", 7, &parse).is_err());
        std::fs::write(&f, "3").unwrap();
        let l = load_layered(None, Some(dir.path()), "n.toml", "n", 7, &parse).unwrap();
        assert_eq!((l.value, l.source), (3, Source::UserDefault(f)));
    }

    #[test]
    fn check_errors_point_at_the_key_they_name() {
        let text = "rate_hz = 50.0\n\n[ik]\neomg = 0.01\nev = -1.0\n";
        assert_eq!(
            locate_key(text, "rate_hz = -3: must be a positive number"),
            Some(10)
        );
        let at = locate_key(text, "ik.ev = -1: must be a positive number").unwrap();
        assert_eq!(line_col(text, at), (5, 6));
        // A section named alone points at its table; an unknown key or prose has no position.
        assert!(locate_key(text, "ik: need eomg < 1").is_some());
        assert_eq!(locate_key(text, "workspace: need x_min < x_max"), None);
        assert_eq!(locate_key(text, "screw axes are not unit vectors"), None);
    }
}
