//! Plays the control loop's cues (`teleop::cues`) off the loop, on a thread of its own: the rumble
//! pattern to the gamepad's thread (which owns gilrs and its force feedback), the bell to the console
//! (it owns the terminal: a BEL written between its frames), the spoken prompt through the speech
//! command (a child in its own process group, never waited on by the loop). Each channel is switched
//! in `[cues]`; a speech command that is not installed is said once, at start (`speech_problem`).

use crate::teleop::cues::{Cue, CueConfig, CueEvent, Pulse};
use crossbeam_channel::{Receiver, Sender};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

/// Where the cues go. `rumble` gets each pattern (the gamepad thread's channel, or a fake device in
/// tests); `bell` counts bells for the console to ring.
pub struct CueSinks {
    pub rumble: Option<Box<dyn FnMut(&'static [Pulse]) + Send>>,
    pub bell: Option<Arc<AtomicU64>>,
}

/// The player thread and the sender the loop's `RuntimeParts::cues` takes.
pub fn spawn_player(
    cfg: CueConfig,
    sinks: CueSinks,
) -> std::io::Result<(Sender<CueEvent>, JoinHandle<()>)> {
    let (tx, rx) = crossbeam_channel::bounded(64);
    let h = std::thread::Builder::new()
        .name("untether-cues".into())
        .spawn(move || play(cfg, sinks, rx))?;
    Ok((tx, h))
}

fn play(cfg: CueConfig, mut sinks: CueSinks, rx: Receiver<CueEvent>) {
    let mut speaking: Vec<(Child, Cue)> = Vec::new();
    let mut speech_failed = false;
    for ev in rx {
        if cfg.rumble {
            if let Some(r) = &mut sinks.rumble {
                r(ev.cue.pattern());
            }
        }
        if cfg.bell && cfg.bell_on.contains(&ev.cue) {
            if let Some(b) = &sinks.bell {
                b.fetch_add(1, Ordering::Relaxed);
            }
        }
        // Walking the task list: the newest choice is the one to hear, not the first of the presses.
        if ev.cue == Cue::TaskChosen {
            for (c, _) in speaking
                .iter_mut()
                .filter(|(_, cue)| *cue == Cue::TaskChosen)
            {
                let _ = c.kill();
                let _ = c.wait();
            }
        }
        speaking.retain_mut(|(c, _)| matches!(c.try_wait(), Ok(None)));
        // One prompt at a time is enough: a newer event does not queue behind an old sentence.
        if cfg.speech && !speech_failed && speaking.is_empty() {
            let mut cmd = Command::new(&cfg.speech_command);
            cmd.arg(ev.spoken())
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(Stdio::null());
            {
                use std::os::unix::process::CommandExt;
                cmd.process_group(0);
            }
            match cmd.spawn() {
                Ok(c) => speaking.push((c, ev.cue)),
                // The console said so at start (`speech_problem`); nothing more to say here.
                Err(_) => speech_failed = true,
            }
        }
    }
    for (mut c, _) in speaking {
        let _ = c.wait();
    }
}

/// Why spoken cues cannot work (the command is not on PATH), when `[cues] speech` asks for them.
pub fn speech_problem(cfg: &CueConfig) -> Option<String> {
    if !cfg.speech {
        return None;
    }
    let cmd = std::path::Path::new(&cfg.speech_command);
    let found = if cmd.components().count() > 1 {
        cmd.is_file()
    } else {
        std::env::var_os("PATH")
            .map(|p| std::env::split_paths(&p).any(|d| d.join(cmd).is_file()))
            .unwrap_or(false)
    };
    (!found).then(|| {
        format!(
            "[cues] speech: {:?} is not installed: spoken cues are off (apt install espeak-ng, or set speech_command)",
            cfg.speech_command
        )
    })
}
