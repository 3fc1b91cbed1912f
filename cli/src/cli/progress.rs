//! A one-line progress bar on stderr (frames done, fps, time left), drawn
//! only when stderr is a terminal.

use std::io::{IsTerminal, Write};
use std::time::{Duration, Instant};

/// Progress of a run over a known number of frames.
pub struct Progress {
    enabled: bool,
    total: usize,
    start: Instant,
    last_draw: Option<Instant>,
    drawn: bool,
}

const WIDTH: usize = 30;

/// `m:ss` (or `h:mm:ss`).
pub fn clock(secs: f64) -> String {
    let s = secs.max(0.0).round() as u64;
    if s >= 3600 {
        format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
    } else {
        format!("{}:{:02}", s / 60, s % 60)
    }
}

/// The bar's text after `done` of `total` frames in `elapsed` seconds.
pub fn line(done: usize, total: usize, elapsed: f64) -> String {
    let frac = if total == 0 {
        1.0
    } else {
        done as f64 / total as f64
    };
    let filled = ((frac * WIDTH as f64) as usize).min(WIDTH);
    let mut bar = "=".repeat(filled);
    if filled < WIDTH {
        bar.push('>');
        bar.push_str(&" ".repeat(WIDTH - filled - 1));
    }
    let fps = if elapsed > 0.0 {
        done as f64 / elapsed
    } else {
        0.0
    };
    let eta = if fps > 0.0 {
        clock((total - done.min(total)) as f64 / fps)
    } else {
        "?".to_string()
    };
    format!("[{bar}] {done}/{total} frames  {fps:.1} fps  ETA {eta}")
}

impl Progress {
    /// A bar for `total` frames; silent when `quiet` or stderr is not a
    /// terminal.
    pub fn new(total: usize, quiet: bool) -> Self {
        Progress {
            enabled: !quiet && std::io::stderr().is_terminal(),
            total,
            start: Instant::now(),
            last_draw: None,
            drawn: false,
        }
    }

    /// Restarts the clock (after engine start-up).
    pub fn restart(&mut self) {
        self.start = Instant::now();
    }

    /// Redraws after `done` frames, at most ten times a second.
    pub fn update(&mut self, done: usize) {
        if !self.enabled {
            return;
        }
        let now = Instant::now();
        if done < self.total
            && self
                .last_draw
                .is_some_and(|t| now - t < Duration::from_millis(100))
        {
            return;
        }
        self.last_draw = Some(now);
        self.drawn = true;
        let text = line(done, self.total, (now - self.start).as_secs_f64());
        let mut err = std::io::stderr().lock();
        let _ = write!(err, "\r{text}\x1b[K");
        let _ = err.flush();
    }

    /// Ends the bar's line, so that what follows starts on a fresh one.
    pub fn finish(&mut self) {
        if self.enabled && self.drawn {
            let _ = writeln!(std::io::stderr());
            self.drawn = false;
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.finish();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bar_text() {
        assert_eq!(
            line(50, 100, 2.0),
            format!(
                "[{}>{}] 50/100 frames  25.0 fps  ETA 0:02",
                "=".repeat(15),
                " ".repeat(14)
            )
        );
        assert!(line(100, 100, 4.0).starts_with(&format!("[{}]", "=".repeat(30))));
        assert!(line(0, 10, 0.0).ends_with("ETA ?"));
        assert_eq!(clock(3725.0), "1:02:05");
    }
}
