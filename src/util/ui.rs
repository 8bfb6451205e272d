//! What the commands print: stdout and stderr written without panicking ([`print_out`],
//! [`print_err`]), and progress on stderr (the only user of indicatif): the render's row bar, the
//! batch's two bars and the report's bar. Each draws bars only where asked to (a terminal);
//! otherwise the batch and the report print plain lines and the render prints nothing.
//!
//! `print!`/`eprint!` panic when the write fails (a closed pipe, `> /dev/full`): exit code 101 and a
//! backtrace. Every command writes through these two functions instead: a failed stdout is an error
//! (exit code 1, naming standard output), a failed stderr is remembered ([`stderr_failed`]) and
//! turns a success into exit code 1 at the end (there is nowhere to say more).

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::{IsTerminal, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use crate::error::{Error, Result};

/// Writes `text` to stdout and flushes it. A failure (a closed pipe, a full disk) is an
/// [`Error::Io`] on "standard output" (exit code 1).
pub fn print_out(text: &str) -> Result<()> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .map_err(|e| Error::io("standard output", e))
}

/// [`print_out`] of `line` and a line break.
pub fn print_out_line(line: &str) -> Result<()> {
    print_out(&format!("{line}\n"))
}

static STDERR_FAILED: AtomicBool = AtomicBool::new(false);

/// Writes `line` and a line break to stderr. A failure is remembered for [`stderr_failed`].
pub fn print_err(line: &str) {
    let mut err = std::io::stderr().lock();
    let ok = err
        .write_all(line.as_bytes())
        .and_then(|()| err.write_all(b"\n"))
        .and_then(|()| err.flush());
    if ok.is_err() {
        STDERR_FAILED.store(true, Ordering::Relaxed);
    }
}

/// Whether a write to stderr has failed in this process.
pub fn stderr_failed() -> bool {
    STDERR_FAILED.load(Ordering::Relaxed)
}

/// `bar` with the style `template` (a template indicatif rejects leaves its default style).
fn styled(bar: ProgressBar, template: &str) -> ProgressBar {
    if let Ok(style) = ProgressStyle::with_template(template) {
        bar.set_style(style);
    }
    bar
}

/// The render's bar over the rows of the image; it appears only once the render has run for a
/// second, so short renders draw nothing.
pub struct RowProgress {
    bar: Option<ProgressBar>,
    shown: AtomicBool,
    start: Instant,
}

impl RowProgress {
    pub fn new(enabled: bool, rows: u64, start: Instant) -> RowProgress {
        let bar = enabled.then(|| {
            styled(
                ProgressBar::with_draw_target(Some(rows), ProgressDrawTarget::hidden()),
                "{bar:40} {percent:>3}% rows, ETA {eta}",
            )
        });
        RowProgress {
            bar,
            shown: AtomicBool::new(false),
            start,
        }
    }

    /// One more row finished (from any worker thread).
    pub fn row_done(&self) {
        if let Some(bar) = &self.bar {
            bar.inc(1);
            if self.start.elapsed() > Duration::from_secs(1)
                && !self.shown.swap(true, Ordering::Relaxed)
            {
                bar.set_draw_target(ProgressDrawTarget::stderr());
            }
        }
    }

    pub fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

/// The batch's progress: two bars (the batch, the current scene's rows) on a terminal, plain lines
/// otherwise.
pub struct BatchProgress {
    bars: Option<(MultiProgress, ProgressBar, ProgressBar)>,
}

impl BatchProgress {
    pub fn new(terminal: bool, items: u64) -> BatchProgress {
        let bars = terminal.then(|| {
            let multi = MultiProgress::new();
            let batch = multi.add(styled(
                ProgressBar::new(items),
                "batch {bar:30} {pos}/{len} scenes, ETA {eta} {msg}",
            ));
            let scene = multi.add(styled(
                ProgressBar::new(1),
                "scene {bar:30} {percent:>3}% rows, ETA {eta} {msg}",
            ));
            (multi, batch, scene)
        });
        BatchProgress { bars }
    }

    /// A message line `phongrt: msg`, above the bars when they are drawn.
    pub fn line(&self, msg: &str) {
        match &self.bars {
            Some((multi, _, _)) => {
                let _ = multi.println(format!("phongrt: {msg}"));
            }
            None => print_err(&format!("phongrt: {msg}")),
        }
    }

    /// A new scene begins: its name on the scene bar.
    pub fn start(&self, name: &str) {
        if let Some((_, _, scene)) = &self.bars {
            scene.set_message(name.to_string());
            scene.set_length(1);
            scene.reset();
        }
    }

    /// The current scene renders `rows` rows.
    pub fn scene_rows(&self, rows: u64) {
        if let Some((_, _, scene)) = &self.bars {
            scene.set_length(rows);
            scene.reset();
        }
    }

    pub fn row_done(&self) {
        if let Some((_, _, scene)) = &self.bars {
            scene.inc(1);
        }
    }

    /// A scene is done; `mrays` its speed, when it was rendered.
    pub fn done(&self, mrays: Option<f64>) {
        if let Some((_, batch, _)) = &self.bars {
            batch.inc(1);
            if let Some(m) = mrays {
                batch.set_message(format!("(last {m:.2} Mrays/s)"));
            }
        }
    }

    pub fn finish(&self) {
        if let Some((multi, batch, scene)) = &self.bars {
            scene.finish_and_clear();
            batch.finish_and_clear();
            let _ = multi.clear();
        }
    }
}

/// The report's progress: one bar (work = samples × rows) when stderr is a terminal, plain lines
/// (one per finished run) otherwise.
pub struct ReportProgress {
    bar: Option<ProgressBar>,
}

impl ReportProgress {
    pub fn new(total: u64) -> ReportProgress {
        let bar = std::io::stderr().is_terminal().then(|| {
            styled(
                ProgressBar::new(total),
                "{bar:40} {percent:>3}% {msg} (ETA {eta})",
            )
        });
        ReportProgress { bar }
    }

    /// A run begins: `msg` beside the bar.
    pub fn start(&self, msg: String) {
        if let Some(b) = &self.bar {
            b.set_message(msg);
        }
    }

    pub fn inc(&self, n: u64) {
        if let Some(b) = &self.bar {
            b.inc(n);
        }
    }

    /// A line `s`, above the bar when it is drawn.
    pub fn line(&self, s: String) {
        match &self.bar {
            Some(b) => b.println(s),
            None => print_err(&s),
        }
    }

    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}
