//! The console's live camera preview, off the control loop: the loop drops the newest frames of its
//! cameras into a latest-only slot (`LatestSlot::offer`, a `try_lock`: it never waits, a busy slot
//! skips one offer), and a preview thread of its own takes them at most `PREVIEW_HZ` times a second,
//! shrinks each to the thumbnail size the console asks for (an area average), and leaves the result in
//! a second latest-only slot the console draws from. A slow preview thread (or none reading at all)
//! costs the loop nothing but the offer; nothing queues. The thread runs at a low priority.
//! May not touch: the robot (it only sees frames), the terminal.

use crate::robot::CameraFrame;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// At most this many previews a second.
pub const PREVIEW_HZ: f64 = 5.0;

/// One value, the newest: an offer replaces what is there (or is skipped when someone is reading).
#[derive(Debug, Default)]
pub struct LatestSlot<T> {
    value: Mutex<Option<T>>,
}

impl<T> LatestSlot<T> {
    pub fn new() -> LatestSlot<T> {
        LatestSlot {
            value: Mutex::new(None),
        }
    }

    /// Put `v` in, dropping the older value. Never waits: `false` when the slot was busy (the value
    /// is dropped).
    pub fn offer(&self, v: T) -> bool {
        match self.value.try_lock() {
            Ok(mut g) => {
                *g = Some(v);
                true
            }
            Err(_) => false,
        }
    }

    /// Take the newest value out, if any.
    pub fn take(&self) -> Option<T> {
        match self.value.lock() {
            Ok(mut g) => g.take(),
            Err(p) => p.into_inner().take(),
        }
    }

    /// Hold the slot as a stuck reader would (tests of the producer's side).
    #[cfg(test)]
    pub(crate) fn hold(&self) -> std::sync::MutexGuard<'_, Option<T>> {
        self.value.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// A copy of the newest value, leaving it there.
    pub fn peek(&self) -> Option<T>
    where
        T: Clone,
    {
        match self.value.lock() {
            Ok(g) => g.clone(),
            Err(p) => p.into_inner().clone(),
        }
    }
}

/// A camera image shrunk for the console: `width` x `height` pixels, rgb, row-major (a terminal cell
/// shows two rows: the upper half block's colour and the cell's background).
#[derive(Debug, Clone, PartialEq)]
pub struct Thumbnail {
    pub camera: String,
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<[u8; 3]>,
    /// The camera's frame counter and capture time (s) of the frame it shows.
    pub seq: u64,
    pub stamp: f64,
}

/// `frame` shrunk to `width` x `height` by an area average: each thumbnail pixel is the mean of the
/// source pixels under it (partly covered ones weighted by their share). `None` for an empty size or
/// a frame whose buffer does not hold `width * height * 3` bytes.
pub fn downscale(frame: &CameraFrame, width: u32, height: u32) -> Option<Thumbnail> {
    let (sw, sh) = (frame.width as usize, frame.height as usize);
    let (w, h) = (width as usize, height as usize);
    if w == 0 || h == 0 || sw == 0 || sh == 0 || frame.rgb.len() != sw * sh * 3 {
        return None;
    }
    // Per output column (and row): the source columns it covers and the weight of each.
    fn spans(src: usize, dst: usize) -> Vec<Vec<(usize, f64)>> {
        let scale = src as f64 / dst as f64;
        (0..dst)
            .map(|i| {
                let (a, b) = (i as f64 * scale, (i + 1) as f64 * scale);
                let first = a.floor() as usize;
                let last = (b.ceil() as usize).min(src);
                (first..last)
                    .filter_map(|k| {
                        let cover = (b.min(k as f64 + 1.0) - a.max(k as f64)).max(0.0);
                        (cover > 0.0).then_some((k, cover))
                    })
                    .collect()
            })
            .collect()
    }
    let cols = spans(sw, w);
    let rows = spans(sh, h);
    let px = &frame.rgb;
    let mut out = Vec::with_capacity(w * h);
    for row in &rows {
        for col in &cols {
            let mut acc = [0.0f64; 3];
            let mut total = 0.0;
            for &(y, wy) in row {
                let line = y * sw;
                for &(x, wx) in col {
                    let k = (line + x) * 3;
                    let wgt = wy * wx;
                    for (c, a) in acc.iter_mut().enumerate() {
                        *a += px[k + c] as f64 * wgt;
                    }
                    total += wgt;
                }
            }
            out.push(
                acc.map(|a| (a / total.max(f64::MIN_POSITIVE)).round().clamp(0.0, 255.0) as u8),
            );
        }
    }
    Some(Thumbnail {
        camera: frame.camera.clone(),
        width,
        height,
        rgb: out,
        seq: frame.seq,
        stamp: frame.stamp,
    })
}

/// The newest thumbnails of every camera, in the robot's camera order.
pub type Previews = Arc<Vec<Thumbnail>>;

/// The running preview thread: the console tells it the size it wants (0 = hidden: the thread then
/// does nothing) and reads the newest previews.
pub struct Preview {
    out: Arc<LatestSlot<Previews>>,
    size: Arc<AtomicU32>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    /// Previews made (for tests and the exit).
    made: Arc<AtomicU32>,
}

impl Preview {
    /// Starts the thread on `frames`, the slot the loop offers its cameras' newest frames to.
    pub fn spawn(frames: Arc<LatestSlot<Vec<Arc<CameraFrame>>>>) -> std::io::Result<Preview> {
        let out: Arc<LatestSlot<Previews>> = Arc::new(LatestSlot::new());
        let size = Arc::new(AtomicU32::new(0));
        let stop = Arc::new(AtomicBool::new(false));
        let made = Arc::new(AtomicU32::new(0));
        let (o, sz, st, m) = (out.clone(), size.clone(), stop.clone(), made.clone());
        let thread = std::thread::Builder::new()
            .name("untether-preview".into())
            .spawn(move || run(frames, o, sz, st, m))?;
        Ok(Preview {
            out,
            size,
            stop,
            thread: Some(thread),
            made,
        })
    }

    /// The thumbnail size the console has room for (pixels; a cell is 1 x 2), or 0 x 0: hidden.
    pub fn want(&self, width: u32, height: u32) {
        let (w, h) = (width.min(0xffff), height.min(0xffff));
        self.size.store((w << 16) | h, Ordering::Relaxed);
    }

    /// The newest previews (they stay for the next frame until newer ones come).
    pub fn latest(&self) -> Option<Previews> {
        self.out.peek()
    }

    pub fn made(&self) -> u32 {
        self.made.load(Ordering::Relaxed)
    }
}

impl Drop for Preview {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn run(
    frames: Arc<LatestSlot<Vec<Arc<CameraFrame>>>>,
    out: Arc<LatestSlot<Previews>>,
    size: Arc<AtomicU32>,
    stop: Arc<AtomicBool>,
    made: Arc<AtomicU32>,
) {
    lower_priority();
    let period = Duration::from_secs_f64(1.0 / PREVIEW_HZ);
    let mut worker = Worker::default();
    let mut next = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        // Wake often enough to stop quickly; work at most PREVIEW_HZ times a second.
        let now = Instant::now();
        if now < next {
            std::thread::sleep((next - now).min(Duration::from_millis(50)));
            continue;
        }
        next = now + period;
        let s = size.load(Ordering::Relaxed);
        if let Some(p) = worker.step(frames.peek(), s >> 16, s & 0xffff) {
            out.offer(p);
            made.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// One round of the preview thread: new previews when there are new frames (or a new size) and the
/// console shows them.
#[derive(Debug, Default)]
struct Worker {
    /// The frames and size of the last previews made.
    last: Vec<u64>,
    last_size: (u32, u32),
}

impl Worker {
    fn step(&mut self, frames: Option<Vec<Arc<CameraFrame>>>, w: u32, h: u32) -> Option<Previews> {
        // Hidden, or no cameras: no work at all.
        if w == 0 || h == 0 {
            return None;
        }
        let frames = frames.filter(|f| !f.is_empty())?;
        let seqs: Vec<u64> = frames.iter().map(|f| f.seq).collect();
        if seqs == self.last && (w, h) == self.last_size {
            return None;
        }
        self.last = seqs;
        self.last_size = (w, h);
        Some(Arc::new(
            frames.iter().filter_map(|f| downscale(f, w, h)).collect(),
        ))
    }
}

/// The preview is the least urgent work of the session: nice +10 for this thread (Linux threads
/// have their own nice value), so it yields to the loop, the recorder and the UI on a busy machine.
fn lower_priority() {
    // SAFETY: gettid and setpriority on the calling thread only; no memory is shared.
    unsafe {
        let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
        let _ = libc::setpriority(libc::PRIO_PROCESS, tid, 10);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(w: u32, h: u32, f: impl Fn(u32, u32) -> [u8; 3]) -> CameraFrame {
        let mut rgb = Vec::new();
        for y in 0..h {
            for x in 0..w {
                rgb.extend_from_slice(&f(x, y));
            }
        }
        CameraFrame {
            camera: "cam_high".into(),
            width: w,
            height: h,
            rgb: Arc::new(rgb),
            stamp: 1.5,
            seq: 7,
        }
    }

    #[test]
    fn downscale_averages_the_area_under_each_pixel() {
        // Four solid quadrants: each thumbnail pixel of a 2x2 is exactly its quadrant's colour.
        let q = frame(8, 6, |x, y| match (x < 4, y < 3) {
            (true, true) => [255, 0, 0],
            (false, true) => [0, 255, 0],
            (true, false) => [0, 0, 255],
            (false, false) => [10, 20, 30],
        });
        let t = downscale(&q, 2, 2).unwrap();
        assert_eq!((t.width, t.height, t.seq, t.stamp), (2, 2, 7, 1.5));
        assert_eq!(
            t.rgb,
            vec![[255, 0, 0], [0, 255, 0], [0, 0, 255], [10, 20, 30]]
        );
        // A 1x1 is the mean of the whole image.
        let t = downscale(&q, 1, 1).unwrap();
        assert_eq!(t.rgb, vec![[66, 69, 71]]);
        // A non-integer ratio weighs the partly covered source pixels by their share: 3 → 2 over
        // [0, 100, 200] gives (0 + 0.5·100)/1.5 and (0.5·100 + 200)/1.5.
        let g = frame(3, 1, |x, _| [(x * 100) as u8, 0, 0]);
        let t = downscale(&g, 2, 1).unwrap();
        assert_eq!(t.rgb, vec![[33, 0, 0], [167, 0, 0]]);
        // Upscaling repeats pixels; nothing is read outside the frame.
        let t = downscale(&g, 6, 2).unwrap();
        assert_eq!(
            t.rgb[..6].iter().map(|p| p[0]).collect::<Vec<_>>(),
            [0, 0, 100, 100, 200, 200]
        );
    }

    #[test]
    fn downscale_refuses_empty_sizes_and_short_buffers() {
        let f = frame(4, 4, |_, _| [1, 2, 3]);
        assert!(downscale(&f, 0, 3).is_none());
        assert!(downscale(&f, 3, 0).is_none());
        let mut short = f.clone();
        short.rgb = Arc::new(vec![0; 4 * 4 * 3 - 1]);
        assert!(downscale(&short, 2, 2).is_none());
        let t = downscale(&f, 640, 480).unwrap();
        assert_eq!(t.rgb.len(), 640 * 480);
        assert!(t.rgb.iter().all(|p| *p == [1, 2, 3]));
    }

    #[test]
    fn an_offer_never_waits_for_a_reader_and_the_slot_keeps_only_the_newest() {
        let slot: Arc<LatestSlot<u64>> = Arc::new(LatestSlot::new());
        // A reader that holds the slot and never lets go (a stuck preview thread).
        let guard = slot.value.lock().unwrap();
        let t0 = Instant::now();
        let mut accepted = 0;
        for k in 0..10_000u64 {
            if slot.offer(k) {
                accepted += 1;
            }
        }
        // The producer went on: every offer returned at once, none was taken.
        assert_eq!(accepted, 0);
        assert!(t0.elapsed() < Duration::from_secs(2), "{:?}", t0.elapsed());
        drop(guard);
        // A reader that never reads: the slot holds one value, the newest.
        for k in 0..10_000u64 {
            assert!(slot.offer(k));
        }
        assert_eq!(slot.take(), Some(9_999));
        assert_eq!(slot.take(), None);
    }

    #[test]
    fn a_round_makes_previews_only_when_shown_and_something_changed() {
        let f = Arc::new(frame(64, 48, |x, _| [(x * 4) as u8, 0, 0]));
        let mut w = Worker::default();
        // Hidden (size 0) or no cameras: nothing.
        assert!(w.step(Some(vec![f.clone()]), 0, 0).is_none());
        assert!(w.step(Some(Vec::new()), 16, 12).is_none());
        assert!(w.step(None, 16, 12).is_none());
        let p = w.step(Some(vec![f.clone(), f.clone()]), 16, 12).unwrap();
        assert_eq!(p.len(), 2);
        assert_eq!((p[0].width, p[0].height), (16, 12));
        // The same frames at the same size: nothing new to make.
        assert!(w.step(Some(vec![f.clone(), f.clone()]), 16, 12).is_none());
        // A new size, or a newer frame, makes new ones.
        assert!(w.step(Some(vec![f.clone(), f.clone()]), 20, 15).is_some());
        let mut newer = (*f).clone();
        newer.seq += 1;
        assert!(w.step(Some(vec![Arc::new(newer), f]), 20, 15).is_some());
    }

    #[test]
    fn the_preview_thread_shrinks_the_newest_frames_once_asked() {
        let frames: Arc<LatestSlot<Vec<Arc<CameraFrame>>>> = Arc::new(LatestSlot::new());
        let p = Preview::spawn(frames.clone()).unwrap();
        let f = Arc::new(frame(64, 48, |x, _| [(x * 4) as u8, 0, 0]));
        assert!(frames.offer(vec![f.clone(), f]));
        p.want(16, 12);
        let deadline = Instant::now() + Duration::from_secs(10);
        while p.latest().is_none() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(10));
        }
        let got = p.latest().expect("a preview within 10 s");
        assert_eq!(got.len(), 2);
        assert_eq!((got[0].width, got[0].height), (16, 12));
        assert!(p.made() >= 1);
    }
}
