//! Where the console's user files live and how their errors read. Shared by the theme and keymap
//! loaders (and by review, which reuses both). No terminal, no robot: plain files and messages.

use std::path::{Path, PathBuf};

/// A keymap or theme file that could not be used. Every variant names the file; parse errors also
/// carry the line and column and a sentence on what to change.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigFileError {
    #[error("cannot read {path}: {reason}")]
    Io { path: String, reason: String },
    #[error("{path}:{line}:{column}: {message}\n  fix: {fix}")]
    Parse {
        path: String,
        line: usize,
        column: usize,
        message: String,
        fix: String,
    },
    #[error("{path}: {message}\n  fix: {fix}")]
    Invalid {
        path: String,
        message: String,
        fix: String,
    },
}

impl ConfigFileError {
    pub fn path(&self) -> &str {
        match self {
            ConfigFileError::Io { path, .. }
            | ConfigFileError::Parse { path, .. }
            | ConfigFileError::Invalid { path, .. } => path,
        }
    }

    /// Build a parse error from a toml/serde error, locating its span in `text`. `fix` turns the
    /// message into advice (callers know which grammar applies).
    pub fn from_toml(
        path: &str,
        text: &str,
        err: &toml::de::Error,
        fix: &dyn Fn(&str) -> String,
    ) -> Self {
        let message = err.message().trim().to_string();
        let (line, column) = match err.span() {
            Some(span) => line_col(text, span.start),
            None => (1, 1),
        };
        let fix = fix(&message);
        ConfigFileError::Parse {
            path: path.to_string(),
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

/// The 1-based line on which `needle` first occurs at the start of a TOML key or value, for errors
/// found after parsing (e.g. a duplicate binding). Falls back to line 1.
pub fn line_of(text: &str, needle: &str) -> usize {
    text.lines()
        .position(|l| l.contains(needle))
        .map(|i| i + 1)
        .unwrap_or(1)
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

pub fn read_file(path: &Path) -> Result<String, ConfigFileError> {
    std::fs::read_to_string(path).map_err(|e| ConfigFileError::Io {
        path: path.display().to_string(),
        reason: e.to_string(),
    })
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
}
