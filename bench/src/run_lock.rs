//! One process per run folder: `OUT/.mcnav.lock`, an advisory lock (`flock`) held while `evaluate` runs.
//!
//! Two `mcnav eval` on one `--out` would both resume from the same `episodes.jsonl`, run the same episodes and
//! rewrite the file under each other; the second is refused instead, naming the holder (pid and host, written
//! into the lock file). The lock goes with the process: a killed run leaves the file, not the lock, so the next
//! run takes it. On a shared file system the lock is only as good as the file system's `flock` (NFSv4 and Lustre
//! honour it; some FUSE mounts do not).

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, Write};
use std::path::Path;

/// The held lock; released on drop.
#[derive(Debug)]
pub struct RunLock {
    _file: File,
}

pub const LOCK_FILE: &str = ".mcnav.lock";

impl RunLock {
    /// Take `dir`'s lock, or say who holds it.
    pub fn acquire(dir: &Path) -> Result<RunLock, String> {
        let path = dir.join(LOCK_FILE);
        let mut f = OpenOptions::new().read(true).write(true).create(true).truncate(false).open(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        match f.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                let mut holder = String::new();
                let _ = f.read_to_string(&mut holder);
                let holder = holder.trim();
                return Err(format!(
                    "{} is in use by another mcnav run ({}); wait for it to finish, or choose another --out",
                    dir.display(),
                    if holder.is_empty() { "holder unknown" } else { holder }
                ));
            }
            Err(TryLockError::Error(e)) => return Err(format!("{}: cannot lock: {e}", path.display())),
        }
        let host = std::fs::read_to_string("/proc/sys/kernel/hostname").map(|h| h.trim().to_string()).unwrap_or_else(|_| "?".into());
        let me = format!("pid {} on {host}", std::process::id());
        let written = f.set_len(0).and_then(|_| f.rewind()).and_then(|_| f.write_all(me.as_bytes())).and_then(|_| f.flush());
        written.map_err(|e| format!("{}: {e}", path.display()))?;
        Ok(RunLock { _file: f })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_holder_is_refused_with_the_first_ones_pid_until_it_lets_go() {
        let dir = tempfile::tempdir().unwrap();
        let a = RunLock::acquire(dir.path()).unwrap();
        let e = RunLock::acquire(dir.path()).unwrap_err();
        assert!(e.contains("in use by another mcnav run") && e.contains(&format!("pid {}", std::process::id())), "{e}");
        drop(a);
        let _b = RunLock::acquire(dir.path()).expect("free again once the holder is gone");
    }
}
