//! Triage decisions saved beside the dataset (`<parent>/<name>.review.json`), outside the
//! dataset folder so the loader never sees it and a rewrite of the dataset cannot drop it.
//! Written atomically (temp file + rename) after every change, so a triage resumes where it
//! stopped.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Decision {
    Keep,
    Delete,
    NeedsReview,
}

impl Decision {
    pub fn label(self) -> &'static str {
        match self {
            Decision::Keep => "keep",
            Decision::Delete => "DELETE",
            Decision::NeedsReview => "review?",
        }
    }
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeNotes {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub decision: Option<Decision>,
    /// success / failure (the recorder's labels), free otherwise.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub label: String,
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub note: String,
}

impl EpisodeNotes {
    pub fn is_empty(&self) -> bool {
        self.decision.is_none() && self.label.is_empty() && self.note.is_empty()
    }
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sidecar {
    pub version: u32,
    /// Keyed by episode_index.
    pub episodes: BTreeMap<i64, EpisodeNotes>,
}

#[derive(Debug, thiserror::Error)]
pub enum SidecarError {
    #[error("{path}: {message}; fix or delete the file (it only holds review decisions)")]
    Bad { path: PathBuf, message: String },
}

/// Where the sidecar of `dataset` lives.
pub fn path_for(dataset: &Path) -> PathBuf {
    let name = dataset
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "dataset".into());
    dataset
        .parent()
        .unwrap_or(Path::new("."))
        .join(format!("{name}.review.json"))
}

impl Sidecar {
    pub fn load(path: &Path) -> Result<Sidecar, SidecarError> {
        match std::fs::read_to_string(path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Sidecar {
                version: 1,
                ..Default::default()
            }),
            Err(e) => Err(SidecarError::Bad {
                path: path.into(),
                message: e.to_string(),
            }),
            Ok(t) => serde_json::from_str(&t).map_err(|e| SidecarError::Bad {
                path: path.into(),
                message: e.to_string(),
            }),
        }
    }

    pub fn save(&self, path: &Path) -> Result<(), SidecarError> {
        let bad = |e: std::io::Error| SidecarError::Bad {
            path: path.into(),
            message: e.to_string(),
        };
        let text = serde_json::to_string_pretty(self).map_err(|e| SidecarError::Bad {
            path: path.into(),
            message: e.to_string(),
        })?;
        let tmp = path.with_extension("json.tmp");
        std::fs::write(&tmp, text).map_err(bad)?;
        std::fs::rename(&tmp, path).map_err(bad)
    }

    pub fn get(&self, ep: i64) -> Option<&EpisodeNotes> {
        self.episodes.get(&ep)
    }

    pub fn edit(&mut self, ep: i64, f: impl FnOnce(&mut EpisodeNotes)) {
        let e = self.episodes.entry(ep).or_default();
        f(e);
        if e.is_empty() {
            self.episodes.remove(&ep);
        }
    }

    /// Episodes marked for deletion, ascending.
    pub fn to_delete(&self) -> Vec<u64> {
        self.episodes
            .iter()
            .filter(|(_, n)| n.decision == Some(Decision::Delete))
            .filter_map(|(&e, _)| u64::try_from(e).ok())
            .collect()
    }

    /// After `deleted` episodes were removed and the rest renumbered 0..: move the notes of the
    /// kept episodes to their new indices; drop those of the deleted ones.
    pub fn renumber_after_delete(&mut self, deleted: &[u64]) {
        let mut out = BTreeMap::new();
        for (&e, n) in &self.episodes {
            let Ok(u) = u64::try_from(e) else { continue };
            if deleted.contains(&u) {
                continue;
            }
            let shift = deleted.iter().filter(|&&d| d < u).count() as i64;
            out.insert(e - shift, n.clone());
        }
        self.episodes = out;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renumbering_moves_notes_with_their_episodes() {
        let mut s = Sidecar::default();
        for e in 0..5 {
            s.edit(e, |n| n.note = format!("ep{e}"));
        }
        s.edit(1, |n| n.decision = Some(Decision::Delete));
        s.edit(3, |n| n.decision = Some(Decision::Delete));
        assert_eq!(s.to_delete(), vec![1, 3]);
        s.renumber_after_delete(&[1, 3]);
        let notes: Vec<(i64, String)> = s
            .episodes
            .iter()
            .map(|(k, v)| (*k, v.note.clone()))
            .collect();
        assert_eq!(
            notes,
            vec![(0, "ep0".into()), (1, "ep2".into()), (2, "ep4".into())]
        );
    }

    #[test]
    fn save_load_round_trip_and_bad_file_names_itself() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.review.json");
        let mut s = Sidecar {
            version: 1,
            ..Default::default()
        };
        s.edit(2, |n| {
            n.decision = Some(Decision::NeedsReview);
            n.note = "gripper slipped".into()
        });
        s.save(&p).unwrap();
        assert_eq!(Sidecar::load(&p).unwrap(), s);
        std::fs::write(&p, "{nope").unwrap();
        let e = Sidecar::load(&p).unwrap_err().to_string();
        assert!(e.contains("x.review.json"), "{e}");
    }
}
