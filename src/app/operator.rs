//! Per-operator calibration of the human-fixed tracker mapping (SPEC §6): one TOML file per operator,
//! `$XDG_DATA_HOME/untether/operators/<name>.toml`, read at session start and written (atomically, by a
//! thread of its own: never by the control loop) when the operator accepts a sweep in the console.
//! The operator's foot-tap template (a tested one) sits beside it, `<name>.tap.jsonl`, in the
//! `untether gesture tap --template` format.

use crate::input::gesture::{FootSample, TapConfig, TapTemplate};
use crate::teleop::{ArmCalibration, Effect, Side, StencilPoints};
use anyhow::Context;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OperatorFile {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub left: Option<ArmCalibration>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub right: Option<ArmCalibration>,
    /// The Drive mode stencil's 7 points (robot frame, m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stencil: Option<StencilPoints>,
}

impl OperatorFile {
    pub fn arms(&self) -> [Option<ArmCalibration>; 2] {
        [self.left, self.right]
    }
    /// Takes a save effect into the file; false for effects that are not calibrations.
    fn apply(&mut self, e: &Effect) -> bool {
        match *e {
            Effect::SaveCalibration(Side::Left, cal) => self.left = Some(cal),
            Effect::SaveCalibration(Side::Right, cal) => self.right = Some(cal),
            Effect::SaveStencil(p) => self.stencil = Some(p),
            _ => return false,
        }
        true
    }
}

/// The operator's name: `--operator`, else `$USER`, else "operator". Refused unless it is a plain file
/// name (letters, digits, `_`, `-`, `.`; not starting with `.`).
pub fn operator_name(arg: Option<&str>) -> anyhow::Result<String> {
    let name = match arg {
        Some(n) => n.to_string(),
        None => std::env::var("USER")
            .ok()
            .filter(|u| !u.is_empty())
            .unwrap_or_else(|| "operator".into()),
    };
    let plain = !name.is_empty()
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'));
    if !plain {
        anyhow::bail!(
            "--operator {name:?}: use a plain name of letters, digits, '_', '-' or '.' (it names the \
             calibration file)"
        );
    }
    Ok(name)
}

pub fn operator_path(data_dir: &Path, name: &str) -> PathBuf {
    data_dir.join("operators").join(format!("{name}.toml"))
}

/// The tap template beside the operator file: `<name>.tap.jsonl`.
pub fn tap_path(operator_file: &Path) -> PathBuf {
    operator_file.with_extension("tap.jsonl")
}

/// The operator's saved tap template, or none when there is none yet. A broken file is an error that
/// names it (and its line) and says what to do.
pub fn load_tap(path: &Path, cfg: &TapConfig) -> anyhow::Result<Option<TapTemplate>> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
    };
    TapTemplate::from_json_lines(&text, &path.display().to_string(), cfg)
        .map(Some)
        .map_err(|e| {
            anyhow::anyhow!(
                "{e}; delete the file and record the tap again in the console (p, then P)"
            )
        })
}

/// Writes the tap template atomically.
pub fn save_tap(path: &Path, samples: &[[f64; 3]]) -> anyhow::Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let t = TapTemplate {
        samples: samples
            .iter()
            .map(|&[t, z, o]| FootSample { t, z, o })
            .collect(),
    };
    let tmp = path.with_extension("jsonl.tmp");
    std::fs::write(&tmp, t.to_json_lines())
        .with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot replace {}", path.display()))?;
    Ok(())
}

/// The saved calibration, or none when the file does not exist yet. A broken file is an error that
/// names it and says what to do.
pub fn load(path: &Path) -> anyhow::Result<OperatorFile> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(OperatorFile::default()),
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
    };
    let file: OperatorFile = toml::from_str(&text).map_err(|e| {
        anyhow::anyhow!(
            "{}: {}; fix it or delete it and calibrate again in the console",
            path.display(),
            e.message()
        )
    })?;
    for (side, cal) in [("left", file.left), ("right", file.right)] {
        if let Some(c) = cal {
            let finite = c.center.iter().all(|v| v.is_finite()) && c.rms.is_finite();
            if !(finite && c.radius > 0.0 && c.radius.is_finite()) {
                anyhow::bail!(
                    "{}: [{side}] is not a usable calibration (radius {}); delete it and calibrate again",
                    path.display(),
                    c.radius
                );
            }
        }
    }
    Ok(file)
}

/// Writes the file atomically (a temporary beside it, then a rename).
pub fn save(path: &Path, file: &OperatorFile) -> anyhow::Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let text = format!(
        "# untether operator calibration: the human-fixed tracker mapping's shoulder sphere per arm\n\
         # (centre m and radius m in the body frame, RMS residual m) and the Drive mode stencil's 7\n\
         # points (robot frame, m). Written by the console.\n{}",
        toml::to_string(file).context("cannot format the calibration")?
    );
    let tmp = path.with_extension("toml.tmp");
    std::fs::write(&tmp, text).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot replace {}", path.display()))?;
    Ok(())
}

/// The saver's inbox and thread (the thread's result is the first failure, if any).
pub type Saver = (
    crossbeam_channel::Sender<Effect>,
    std::thread::JoinHandle<Result<(), String>>,
);

/// A thread that saves every accepted calibration into `path` (merged with what is there). Returns the
/// sender for the runtime and the thread, which ends when the sender is dropped and reports the first
/// failure.
pub fn spawn_saver(path: PathBuf, mut file: OperatorFile) -> anyhow::Result<Saver> {
    let (tx, rx) = crossbeam_channel::bounded::<Effect>(8);
    let thread = std::thread::Builder::new()
        .name("calibration-saver".into())
        .spawn(move || {
            let mut first_error = None;
            for e in rx {
                if let Effect::SaveTapTemplate(samples) = &e {
                    if let Err(e) = save_tap(&tap_path(&path), samples) {
                        first_error.get_or_insert(format!("{e:#}"));
                    }
                    continue;
                }
                if !file.apply(&e) {
                    continue;
                }
                if let Err(e) = save(&path, &file) {
                    first_error.get_or_insert(format!("{e:#}"));
                }
            }
            first_error.map_or(Ok(()), Err)
        })
        .context("cannot start the calibration saver")?;
    Ok((tx, thread))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_saved_calibration_loads_back_and_bad_files_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = operator_path(dir.path(), "ada");
        assert_eq!(load(&path).unwrap(), OperatorFile::default());
        let cal = ArmCalibration {
            center: [0.01, -0.2, 1.4],
            radius: 0.62,
            rms: 0.004,
        };
        let (tx, th) = spawn_saver(path.clone(), OperatorFile::default()).unwrap();
        tx.send(Effect::SaveCalibration(Side::Right, cal)).unwrap();
        let stencil = StencilPoints {
            points: [[0.5, 0.0, 0.8]; 7],
        };
        tx.send(Effect::SaveStencil(stencil)).unwrap();
        drop(tx);
        th.join().unwrap().unwrap();
        let back = load(&path).unwrap();
        assert_eq!(back.arms(), [None, Some(cal)]);
        assert_eq!(back.stencil, Some(stencil));
        std::fs::write(&path, "[right]\ncenter = [0, 0]\nradius = 0.6\nrms = 0.0\n").unwrap();
        let e = format!("{:#}", load(&path).unwrap_err());
        assert!(
            e.contains("ada.toml") && e.contains("calibrate again"),
            "{e}"
        );
        std::fs::write(
            &path,
            "[left]\ncenter = [0, 0, 0]\nradius = -1\nrms = 0.0\n",
        )
        .unwrap();
        let e = format!("{:#}", load(&path).unwrap_err());
        assert!(e.contains("[left]"), "{e}");
        assert!(operator_name(Some("../x")).is_err());
        assert_eq!(operator_name(Some("ada.l")).unwrap(), "ada.l");
    }
}
