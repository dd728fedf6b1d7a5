//! Decoder panics turned into errors without the panic message and backtrace on stderr.
//!
//! The glTF and OBJ decoders can panic on malformed input (out-of-range accessors); the loaders catch that and
//! report a clean error naming the file. The default panic hook would first print the panic and a backtrace, which
//! reads like a crash. [`catch_quietly`] silences the hook for panics raised on this thread inside it; every other
//! panic (other threads, the agent, the harness) still goes to the previous hook.

use std::cell::Cell;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::Once;

thread_local! {
    static QUIET: Cell<u32> = const { Cell::new(0) };
}

static HOOK: Once = Once::new();

/// Run `f`, turning a panic into `Err(message)` without printing it.
pub fn catch_quietly<T>(f: impl FnOnce() -> T) -> Result<T, String> {
    HOOK.call_once(|| {
        let prev = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if QUIET.with(|q| q.get()) == 0 {
                prev(info);
            }
        }));
    });
    QUIET.with(|q| q.set(q.get() + 1));
    let r = catch_unwind(AssertUnwindSafe(f));
    QUIET.with(|q| q.set(q.get() - 1));
    r.map_err(|p| p.downcast_ref::<String>().cloned().or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string())).unwrap_or_else(|| "unknown".into()))
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_caught_panic_becomes_its_message() {
        assert_eq!(super::catch_quietly(|| -> u32 { panic!("index 7 out of range") }), Err("index 7 out of range".to_string()));
        assert_eq!(super::catch_quietly(|| 3), Ok(3));
    }
}
