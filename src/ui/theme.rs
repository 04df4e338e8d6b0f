//! Themes: semantic style roles (`ok`, `warn`, `halt`, `recording`, `selection`, ...) loaded from TOML.
//! Widgets ask the theme for a role and never name a colour. The shipped themes (themes/*.toml, ANSI
//! named colours so they read right over any SSH terminal) are embedded; a user file
//! (`$XDG_CONFIG_HOME/untether/theme.toml` or `--theme FILE`) may `extends = "dark"|"light"` and
//! override single roles. No terminal I/O here.

use crate::config::{self, ConfigError, Loaded, Source};
use ratatui::style::{Color, Modifier, Style};
use serde::Deserialize;
use std::path::Path;

pub const DARK_TOML: &str = include_str!("../../themes/dark.toml");
pub const LIGHT_TOML: &str = include_str!("../../themes/light.toml");
pub const BUILTIN_THEMES: [&str; 2] = ["dark", "light"];

macro_rules! roles {
    ($( $(#[doc = $doc:expr])* $variant:ident => $field:ident ),* $(,)?) => {
        /// A semantic style slot.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum Role { $( $(#[doc = $doc])* $variant ),* }

        impl Role {
            pub const ALL: &'static [Role] = &[$(Role::$variant),*];
            pub fn name(self) -> &'static str {
                match self { $(Role::$variant => stringify!($field)),* }
            }
        }

        #[derive(Debug, Default, Deserialize)]
        #[serde(deny_unknown_fields)]
        struct RolesFile { $( $field: Option<StyleSpec> ),* }

        impl RolesFile {
            fn get(&self, role: Role) -> Option<&StyleSpec> {
                match role { $(Role::$variant => self.$field.as_ref()),* }
            }
        }
    };
}

roles! {
    /// Ordinary text.
    Text => text,
    /// Secondary text: units, unselected arms, idle devices.
    Dim => dim,
    /// Panel titles.
    Title => title,
    /// Panel borders.
    Border => border,
    /// The border of the focused panel or of an overlay.
    BorderFocus => border_focus,
    /// Emphasis that is neither good nor bad (values, the active mode).
    Accent => accent,
    /// Healthy: IK ok, device connected, rate on target.
    Ok => ok,
    /// Attention: near a wall or limit, IK failing, slow loop.
    Warn => warn,
    /// Stopped or unsafe: at the wall, fallback active, input stale, device lost.
    Halt => halt,
    /// A take is being recorded.
    Recording => recording,
    /// The selected arm / the selected row.
    Selection => selection,
    /// Gauge fill with plenty of margin.
    Gauge => gauge,
    /// Gauge fill near the wall.
    GaugeWarn => gauge_warn,
    /// Gauge fill at the wall.
    GaugeHalt => gauge_halt,
    /// Gauge background (the unfilled part).
    GaugeTrack => gauge_track,
    /// Key names in the footer and the help overlay.
    Key => key,
    /// Column headers in tables.
    Header => header,
}

/// How a role looks, as written in a theme file.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct StyleSpec {
    fg: Option<ColorName>,
    bg: Option<ColorName>,
    #[serde(default)]
    bold: bool,
    #[serde(default)]
    italic: bool,
    #[serde(default)]
    underline: bool,
    #[serde(default)]
    reversed: bool,
    #[serde(default)]
    dim: bool,
}

impl StyleSpec {
    fn style(&self) -> Style {
        let mut s = Style::default();
        if let Some(c) = self.fg {
            s = s.fg(c.0);
        }
        if let Some(c) = self.bg {
            s = s.bg(c.0);
        }
        let mut m = Modifier::empty();
        for (on, bit) in [
            (self.bold, Modifier::BOLD),
            (self.italic, Modifier::ITALIC),
            (self.underline, Modifier::UNDERLINED),
            (self.reversed, Modifier::REVERSED),
            (self.dim, Modifier::DIM),
        ] {
            if on {
                m |= bit;
            }
        }
        s.add_modifier(m)
    }
}

/// The ANSI colour names a theme may use (plus `reset` = the terminal's own colour, and `#rrggbb`).
pub const COLOR_NAMES: [&str; 17] = [
    "reset",
    "black",
    "red",
    "green",
    "yellow",
    "blue",
    "magenta",
    "cyan",
    "gray",
    "dark_gray",
    "light_red",
    "light_green",
    "light_yellow",
    "light_blue",
    "light_magenta",
    "light_cyan",
    "white",
];

#[derive(Debug, Clone, Copy)]
struct ColorName(Color);

fn color_from_name(s: &str) -> Option<Color> {
    Some(match s {
        "reset" => Color::Reset,
        "black" => Color::Black,
        "red" => Color::Red,
        "green" => Color::Green,
        "yellow" => Color::Yellow,
        "blue" => Color::Blue,
        "magenta" => Color::Magenta,
        "cyan" => Color::Cyan,
        "gray" => Color::Gray,
        "dark_gray" => Color::DarkGray,
        "light_red" => Color::LightRed,
        "light_green" => Color::LightGreen,
        "light_yellow" => Color::LightYellow,
        "light_blue" => Color::LightBlue,
        "light_magenta" => Color::LightMagenta,
        "light_cyan" => Color::LightCyan,
        "white" => Color::White,
        hex if hex.len() == 7 && hex.starts_with('#') => {
            let v = u32::from_str_radix(&hex[1..], 16).ok()?;
            Color::Rgb((v >> 16) as u8, (v >> 8) as u8, v as u8)
        }
        _ => return None,
    })
}

impl<'de> Deserialize<'de> for ColorName {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        color_from_name(&s).map(ColorName).ok_or_else(|| {
            serde::de::Error::custom(format!(
                "unknown colour \"{s}\" (colours are {} or \"#rrggbb\")",
                COLOR_NAMES.join(", ")
            ))
        })
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ThemeFile {
    name: Option<String>,
    extends: Option<String>,
    #[serde(default)]
    roles: RolesFile,
}

/// A resolved theme: one style per role.
#[derive(Debug, Clone, PartialEq)]
pub struct Theme {
    pub name: String,
    styles: Vec<Style>,
}

fn theme_fix(message: &str) -> String {
    if message.contains("unknown field") && message.contains("`text`") {
        format!(
            "use one of the roles: {}",
            Role::ALL
                .iter()
                .map(|r| r.name())
                .collect::<Vec<_>>()
                .join(", ")
        )
    } else if message.contains("unknown field") && message.contains("`fg`") {
        "a role is a table like { fg = \"green\", bg = \"black\", bold = true } (also italic, underline, reversed, dim)".into()
    } else if message.contains("unknown field") {
        "the top level takes only name = \"…\", extends = \"dark\"|\"light\" and a [roles] table"
            .into()
    } else if message.contains("unknown colour") {
        "write one of the ANSI colour names above, e.g. fg = \"yellow\"".into()
    } else if message.contains("invalid type") {
        "check the value's type: colours are quoted strings, bold/italic/... are true or false"
            .into()
    } else {
        "fix the TOML syntax at that spot (see https://toml.io); themes/dark.toml shows every role"
            .into()
    }
}

impl Theme {
    pub fn dark() -> Theme {
        Self::builtin("dark").unwrap_or_else(Self::plain)
    }
    pub fn light() -> Theme {
        Self::builtin("light").unwrap_or_else(Self::plain)
    }
    /// A style-less theme: only reached if a shipped theme were broken (a test forbids that).
    fn plain() -> Theme {
        Theme {
            name: "plain".into(),
            styles: vec![Style::default(); Role::ALL.len()],
        }
    }
    pub fn builtin(name: &str) -> Option<Theme> {
        let text = match name {
            "dark" => DARK_TOML,
            "light" => LIGHT_TOML,
            _ => return None,
        };
        Self::parse(&format!("themes/{name}.toml"), text, None).ok()
    }

    /// Parse a theme file. Roles it leaves out come from `extends` (or `base`, or dark); a file with no
    /// base at all (the shipped themes) must define every role.
    pub fn parse(path: &str, text: &str, base: Option<&Theme>) -> Result<Theme, ConfigError> {
        let file: ThemeFile =
            toml::from_str(text).map_err(|e| ConfigError::from_toml(path, text, &e, &theme_fix))?;
        let inherited = match file.extends.as_deref() {
            Some(n) => Some(Self::builtin(n).ok_or_else(|| ConfigError::Invalid {
                file: path.into(),
                message: format!("extends = \"{n}\" is not a built-in theme"),
                fix: format!(
                    "use extends = \"dark\" or \"light\" ({})",
                    BUILTIN_THEMES.join(", ")
                ),
            })?),
            None => base.cloned(),
        };
        let mut styles = Vec::with_capacity(Role::ALL.len());
        let mut missing = Vec::new();
        for &role in Role::ALL {
            match (file.roles.get(role), &inherited) {
                (Some(spec), _) => styles.push(spec.style()),
                (None, Some(b)) => styles.push(b.style(role)),
                (None, None) => {
                    missing.push(role.name());
                    styles.push(Style::default());
                }
            }
        }
        if !missing.is_empty() {
            return Err(ConfigError::Invalid {
                file: path.into(),
                message: format!("roles missing: {}", missing.join(", ")),
                fix: "define them under [roles], or add extends = \"dark\" to inherit the rest"
                    .into(),
            });
        }
        let name = file.name.unwrap_or_else(|| {
            Path::new(path)
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default()
        });
        Ok(Theme { name, styles })
    }

    pub fn style(&self, role: Role) -> Style {
        self.styles
            .get(Role::ALL.iter().position(|r| *r == role).unwrap_or(0))
            .copied()
            .unwrap_or_default()
    }

    /// The other built-in theme (the console's toggle-theme action).
    pub fn toggled(&self) -> Theme {
        if self.name == "light" {
            Theme::dark()
        } else {
            Theme::light()
        }
    }
}

/// Resolve `--theme NAME|FILE` and the user file in `user_dir` (normally `config::config_dir()`).
/// An explicit argument that does not work is an error; a broken default-location file is a warning.
pub fn load_theme(
    arg: Option<&str>,
    user_dir: Option<&Path>,
) -> Result<Loaded<Theme>, ConfigError> {
    let mut explicit = None;
    if let Some(arg) = arg {
        if let Some(t) = Theme::builtin(arg) {
            return Ok(Loaded {
                value: t,
                source: Source::Builtin(if arg == "light" { "light" } else { "dark" }),
                warning: None,
            });
        }
        let path = Path::new(arg);
        if !path.exists() {
            return Err(ConfigError::Invalid {
                file: arg.into(),
                message: "no such theme or file".into(),
                fix: format!(
                    "pass --theme {} or the path of a theme TOML file",
                    BUILTIN_THEMES.join("|")
                ),
            });
        }
        explicit = Some(path);
    }
    config::load_layered(
        explicit,
        user_dir,
        "theme.toml",
        "dark",
        Theme::dark(),
        &|file, text, default| Theme::parse(file, text, Some(default)),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_themes_define_every_role() {
        for (name, text) in [("dark", DARK_TOML), ("light", LIGHT_TOML)] {
            let t = Theme::parse(name, text, None).unwrap();
            assert_eq!(t.name, name);
        }
        assert_ne!(Theme::dark(), Theme::light());
    }

    #[test]
    fn roles_have_distinct_looks_where_it_matters() {
        for t in [Theme::dark(), Theme::light()] {
            let ok = t.style(Role::Ok);
            assert_ne!(ok, t.style(Role::Warn), "{}", t.name);
            assert_ne!(t.style(Role::Warn), t.style(Role::Halt), "{}", t.name);
            assert_ne!(t.style(Role::Gauge), t.style(Role::GaugeHalt), "{}", t.name);
        }
    }

    #[test]
    fn user_file_extends_and_overrides_one_role() {
        let t = Theme::parse(
            "u.toml",
            "extends = \"light\"\n[roles]\nok = { fg = \"blue\" }\n",
            None,
        )
        .unwrap();
        assert_eq!(t.style(Role::Ok).fg, Some(Color::Blue));
        assert_eq!(t.style(Role::Halt), Theme::light().style(Role::Halt));
    }

    #[test]
    fn unknown_colour_names_line_and_fix() {
        let e = Theme::parse(
            "u.toml",
            "[roles]\n\nok = { fg = \"orange\" }\n",
            Some(&Theme::dark()),
        )
        .unwrap_err();
        let s = e.to_string();
        assert!(s.starts_with("u.toml:3:"), "{s}");
        assert!(s.contains("unknown colour \"orange\""), "{s}");
        assert!(s.contains("fix:"), "{s}");
    }

    #[test]
    fn explicit_theme_errors_default_location_warns() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("theme.toml"), "[roles\n").unwrap();
        let l = load_theme(None, Some(dir.path())).unwrap();
        assert_eq!(l.value, Theme::dark());
        assert!(l.warning.is_some());
        let f = dir.path().join("theme.toml");
        assert!(load_theme(Some(f.to_str().unwrap()), None).is_err());
        assert!(load_theme(Some("solarized"), None).is_err());
        assert_eq!(
            load_theme(Some("light"), Some(dir.path())).unwrap().value,
            Theme::light()
        );
    }
}
