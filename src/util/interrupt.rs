//! SIGINT, SIGTERM and SIGHUP: one flag, set by the handler and polled by the render loop (between
//! image rows) and by the commands before they commit an output. A stopped command removes its own
//! temporary files and exits with code 130; nothing partial is left behind.

use std::sync::atomic::{AtomicBool, Ordering};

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
