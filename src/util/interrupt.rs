//! SIGINT, SIGTERM and SIGHUP: one flag, set by the handler and polled by the render loop (between
//! image rows), by the long phases before it (an OBJ's parsing and decompression, every ~8 KiB read:
//! [`StopReader`]; the BVH builds, every 50 ms: [`unless_stopped`]) and by the commands before they
//! commit an output. A stopped command removes its own temporary files and exits with code 130;
//! nothing partial is left behind.
//!
//! SIGXFSZ (a write past `ulimit -f`) is ignored ([`ignore_file_size_signal`]), so that the write
//! fails with an ordinary error (EFBIG: exit code 1 and a message, the temporary removed) instead
//! of killing the process.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// Set once a stop signal arrived.
pub static CANCEL: AtomicBool = AtomicBool::new(false);

/// Installs the handler (ctrlc's "termination" feature covers SIGINT, SIGTERM and SIGHUP). Installing
/// twice in one process fails harmlessly: the first handler sets the same flag.
pub fn install() {
    let _ = ctrlc::set_handler(|| CANCEL.store(true, Ordering::SeqCst));
}

/// Whether a stop signal arrived.
pub fn requested() -> bool {
    CANCEL.load(Ordering::SeqCst)
}

/// Ignores SIGXFSZ, whose default action kills the process (exit 153) when a write passes the
/// file-size limit (`ulimit -f`); ignored, the write returns EFBIG, an I/O error like a full disk.
pub fn ignore_file_size_signal() {
    #[cfg(unix)]
    // SAFETY: setting a signal's disposition to SIG_IGN installs no code.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
}

/// How often a waiting thread looks at the flag.
const POLL: Duration = Duration::from_millis(50);

/// Runs `work` (a long step that cannot poll the flag itself, such as a library's BVH build) on a
/// helper thread, looking at the flag every 50 ms meanwhile. `None` when a stop signal arrived
/// first: the helper is left to finish unseen (its result is dropped) while the command winds up and
/// exits.
pub fn unless_stopped<T: Send + 'static>(work: impl FnOnce() -> T + Send + 'static) -> Option<T> {
    if requested() {
        return None;
    }
    // The work waits in a shared slot, so that it can still run here if no thread can be started.
    let slot = std::sync::Arc::new(std::sync::Mutex::new(Some(work)));
    let theirs = slot.clone();
    let (tx, rx) = std::sync::mpsc::channel();
    let spawned = std::thread::Builder::new()
        .name("phongrt-build".into())
        .spawn(move || {
            let work = theirs.lock().ok().and_then(|mut w| w.take());
            if let Some(work) = work {
                let _ = tx.send(work());
            }
        });
    let Ok(helper) = spawned else {
        // No thread to spare: the work runs here, unstoppable but correct.
        let work = slot.lock().ok().and_then(|mut w| w.take())?;
        return Some(work());
    };
    loop {
        match rx.recv_timeout(POLL) {
            Ok(value) => {
                let _ = helper.join();
                return Some(value);
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                if requested() {
                    return None;
                }
            }
            // The work panicked: pass the panic on, as if it had run here.
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => match helper.join() {
                Err(panic) => std::panic::resume_unwind(panic),
                Ok(()) => return None,
            },
        }
    }
}

/// A reader that fails (an I/O error; not `ErrorKind::Interrupted`, which readers retry) once a stop signal arrived, so that a parser
/// reading through it (tobj's, gzip's) stops within one buffer; the caller turns that failure into
/// [`crate::error::Error::Interrupted`] when [`requested`] says so.
pub struct StopReader<R>(pub R);

impl<R: std::io::Read> std::io::Read for StopReader<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        if requested() {
            return Err(std::io::Error::other("stopped by a signal"));
        }
        self.0.read(buf)
    }
}
