//! The console's terminal edge: raw mode, alternate screen, keyboard enhancement, the event loop that
//! feeds the keyboard device and draws the latest snapshot at ≤ 30 fps, and terminal restoration on
//! every exit path (normal, error, panic). The UI thread only reads snapshots and queues commands: it
//! can never stall the control loop.

use super::console::{Console, Effect};
use super::view;
use crate::input::keyboard::{KeyMode, KeyboardFeeder};
use crate::runtime::preview::Preview;
use crate::runtime::{LoopCommand, RecorderCommand, RuntimeHandle};
use crossterm::event::{
    self, DisableFocusChange, EnableFocusChange, Event, KeyboardEnhancementFlags,
    PopKeyboardEnhancementFlags, PushKeyboardEnhancementFlags,
};
use crossterm::terminal::{self, EnterAlternateScreen, LeaveAlternateScreen};
use crossterm::{cursor, execute};
use ratatui::backend::CrosstermBackend;
use ratatui::layout::Rect;
use ratatui::Terminal;
use std::io::{self, Stdout};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Frame interval: at most 30 frames per second.
pub const FRAME: Duration = Duration::from_millis(33);
/// After a quit, how long the UI waits for the loop to hold the robot and finish.
pub const QUIT_WAIT: Duration = Duration::from_secs(5);

static ENHANCED: AtomicBool = AtomicBool::new(false);
static FOCUS_EVENTS: AtomicBool = AtomicBool::new(false);

/// Put the terminal back as it was. Safe to call more than once and from the panic hook.
pub fn restore_terminal() {
    let mut out = io::stdout();
    if ENHANCED.swap(false, Ordering::SeqCst) {
        let _ = execute!(out, PopKeyboardEnhancementFlags);
    }
    if FOCUS_EVENTS.swap(false, Ordering::SeqCst) {
        let _ = execute!(out, DisableFocusChange);
    }
    let _ = execute!(out, LeaveAlternateScreen, cursor::Show);
    let _ = terminal::disable_raw_mode();
}

/// The terminal in console mode; restores it when dropped.
pub struct TerminalGuard {
    pub terminal: Terminal<CrosstermBackend<Stdout>>,
    pub key_mode: KeyMode,
}

impl TerminalGuard {
    /// Raw mode, alternate screen, key release events where the terminal offers them, focus reports,
    /// a panic hook that restores the terminal before the panic message prints.
    pub fn enter() -> io::Result<TerminalGuard> {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            restore_terminal();
            previous(info);
        }));
        terminal::enable_raw_mode()?;
        let mut out = io::stdout();
        // Ask before switching screens: the answer (or its absence) arrives on the normal screen.
        let enhanced = matches!(terminal::supports_keyboard_enhancement(), Ok(true));
        execute!(out, EnterAlternateScreen, cursor::Hide)?;
        if enhanced {
            execute!(
                out,
                PushKeyboardEnhancementFlags(
                    KeyboardEnhancementFlags::DISAMBIGUATE_ESCAPE_CODES
                        | KeyboardEnhancementFlags::REPORT_EVENT_TYPES
                )
            )?;
            ENHANCED.store(true, Ordering::SeqCst);
        }
        // Focus reports: leaving the terminal (alt-tab, another tmux pane) releases every held key,
        // since a release-event terminal may never send the release (review A11).
        execute!(out, EnableFocusChange)?;
        FOCUS_EVENTS.store(true, Ordering::SeqCst);
        let terminal = Terminal::new(CrosstermBackend::new(out))?;
        Ok(TerminalGuard {
            terminal,
            key_mode: if enhanced {
                KeyMode::ReleaseEvents
            } else {
                KeyMode::AutoRepeat
            },
        })
    }
}

impl Drop for TerminalGuard {
    fn drop(&mut self) {
        restore_terminal();
    }
}

fn apply(effects: Vec<Effect>, feeder: &KeyboardFeeder, handle: &RuntimeHandle) -> bool {
    let mut quit = false;
    for e in effects {
        match e {
            Effect::Press(code, hold) => feeder.press(code, hold),
            Effect::Repeat(code) => feeder.repeat(code),
            Effect::Release(code) => feeder.release(code),
            Effect::ReleaseAll => feeder.release_all(),
            Effect::Core(a) => feeder.action(a),
            Effect::SetTask(t) => handle.send(LoopCommand::Recorder(RecorderCommand::SetTask(t))),
            Effect::Quit => {
                feeder.release_all();
                handle.send(LoopCommand::Quit);
                quit = true;
            }
        }
    }
    quit
}

/// Run the console until the operator quits or the loop ends (PS held, Ctrl-C / SIGTERM, a crash).
pub fn run_console(
    guard: &mut TerminalGuard,
    console: &mut Console,
    feeder: &KeyboardFeeder,
    handle: &RuntimeHandle,
    preview: Option<&Preview>,
) -> io::Result<()> {
    let mut last_draw: Option<Instant> = None;
    let mut quit_at: Option<Instant> = None;
    let stop = handle.stop_flag();
    let mut bells_rung = 0u64;
    loop {
        feeder.heartbeat();
        console.key_mode = feeder.mode();
        if handle.is_finished() {
            return Ok(());
        }
        if let Some(t) = quit_at {
            if t.elapsed() > QUIT_WAIT {
                // The loop did not finish by itself: stop it (it holds the robot on the way out).
                handle.stop();
                return Ok(());
            }
        }
        let due = last_draw.is_none_or(|t| t.elapsed() >= FRAME);
        if due {
            let snap = handle.snapshot();
            console.observe(&snap);
            if let Some(p) = preview {
                // The cameras there are, the size there is room for, the newest thumbnails.
                console.camera_sizes = handle
                    .frames()
                    .iter()
                    .map(|f| (f.width, f.height))
                    .collect();
                let area = guard.terminal.size()?;
                let (w, h) = view::preview_size(console, Rect::new(0, 0, area.width, area.height))
                    .unwrap_or((0, 0));
                p.want(w, h);
                console.previews = p.latest();
            }
            guard.terminal.draw(|f| view::draw(f, console, &snap))?;
            last_draw = Some(Instant::now());
            // The cue player's bells, between frames (a BEL inside an escape sequence could end it).
            let bells = console
                .bell
                .as_ref()
                .map_or(0, |b| b.load(std::sync::atomic::Ordering::Relaxed));
            if bells != bells_rung {
                bells_rung = bells;
                use std::io::Write;
                let out = guard.terminal.backend_mut();
                out.write_all(b"\x07")?;
                out.flush()?;
            }
        }
        let wait = last_draw.map_or(Duration::ZERO, |t| FRAME.saturating_sub(t.elapsed()));
        // Wait on the terminal ourselves first: crossterm's reader spins forever on a hung-up tty
        // (its read loop only ends on WouldBlock), so a closed SSH session or terminal would leave the
        // console burning a core instead of exiting. A hang-up ends the console like a quit.
        let ready = match tty_wait(wait) {
            TtyWait::HungUp => {
                feeder.release_all();
                handle.stop();
                return Ok(());
            }
            TtyWait::Timeout => false,
            TtyWait::Input => true,
            TtyWait::NotATty => event::poll(wait)?,
        };
        if ready && event::poll(Duration::ZERO)? {
            // Drain everything that is queued: holds must not lag behind the keys.
            loop {
                match event::read()? {
                    Event::Key(k) => {
                        let snap = handle.snapshot();
                        let effects = console.handle_key(k, &snap);
                        if apply(effects, feeder, handle) && quit_at.is_none() {
                            quit_at = Some(Instant::now());
                        }
                    }
                    Event::FocusLost => feeder.release_all(),
                    Event::Resize(_, _) => last_draw = None,
                    _ => {}
                }
                if !event::poll(Duration::ZERO)? {
                    break;
                }
            }
        }
        if stop.load(Ordering::SeqCst) && quit_at.is_none() {
            quit_at = Some(Instant::now());
        }
    }
}

/// What the terminal did while the console waited.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum TtyWait {
    Input,
    Timeout,
    /// The terminal is gone (a closed SSH session or window): POLLHUP, POLLERR or POLLNVAL.
    HungUp,
    /// Standard input is not a terminal: crossterm reads /dev/tty itself, so wait through it.
    NotATty,
}

/// Wait up to `wait` for input on the terminal (standard input).
fn tty_wait(wait: Duration) -> TtyWait {
    // SAFETY: isatty and poll on fd 0 with one pollfd on the stack; no memory is shared.
    unsafe {
        if libc::isatty(0) != 1 {
            return TtyWait::NotATty;
        }
        let mut fd = libc::pollfd {
            fd: 0,
            events: libc::POLLIN,
            revents: 0,
        };
        let ms = wait.as_millis().min(i32::MAX as u128) as i32;
        let n = libc::poll(&mut fd, 1, ms);
        if n < 0 {
            // EINTR (a signal, e.g. SIGWINCH): the caller's loop comes straight back.
            return TtyWait::Timeout;
        }
        if fd.revents & (libc::POLLHUP | libc::POLLERR | libc::POLLNVAL) != 0 {
            TtyWait::HungUp
        } else if fd.revents & libc::POLLIN != 0 {
            TtyWait::Input
        } else {
            TtyWait::Timeout
        }
    }
}
