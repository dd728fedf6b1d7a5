//! Writing files that many processes share (caches and run records on a cluster's shared file system).
//!
//! [`write_atomic`] writes the bytes to a temporary file in the target's own folder, flushes it to disk and
//! renames it over the target. A rename within one folder is atomic on POSIX file systems (and on NFS, where
//! the server performs it), so a reader sees the old file or the new one, never a torn mix, and a writer killed
//! half-way leaves only a temporary file, never a truncated target. The temporary name carries the host name,
//! the process id, a per-process counter and the time, so writers on different nodes or threads never share one.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

static COUNTER: AtomicU64 = AtomicU64::new(0);

/// This machine's host name (`/proc/sys/kernel/hostname`, else `$HOSTNAME`, else `host`), for temporary names.
fn host_name() -> String {
    let raw = std::fs::read_to_string("/proc/sys/kernel/hostname").ok().or_else(|| std::env::var("HOSTNAME").ok()).unwrap_or_default();
    let clean: String = raw.trim().chars().filter(|c| c.is_ascii_alphanumeric() || *c == '-' || *c == '_').take(64).collect();
    if clean.is_empty() {
        "host".into()
    } else {
        clean
    }
}

/// A temporary name beside `path`, unique across hosts, processes and threads: `.NAME.HOST.PID.N.NANOS.tmp`.
pub fn temp_path_for(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "file".into());
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.subsec_nanos()).unwrap_or(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    path.with_file_name(format!(".{name}.{}.{}.{n}.{nanos}.tmp", host_name(), std::process::id()))
}

/// Replace `path` with `bytes` atomically (see the module docs). The folder must exist.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = temp_path_for(path);
    let written = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()
    })();
    match written.and_then(|_| std::fs::rename(&tmp, path)) {
        Ok(()) => Ok(()),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn concurrent_writers_never_leave_a_torn_file() {
        let dir = std::env::temp_dir().join(format!("mcnav-fsutil-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("shared.bin");
        // Each writer writes 64 KiB of one repeated byte; any mix of two writers' bytes would be a torn file.
        std::thread::scope(|s| {
            for w in 0..4u8 {
                let path = &path;
                s.spawn(move || {
                    for _ in 0..50 {
                        write_atomic(path, &vec![w; 64 * 1024]).unwrap();
                    }
                });
            }
            let path = &path;
            s.spawn(move || {
                for _ in 0..400 {
                    if let Ok(b) = std::fs::read(path) {
                        assert_eq!(b.len(), 64 * 1024, "a reader saw a truncated file");
                        assert!(b.iter().all(|&x| x == b[0]), "a reader saw two writers' bytes in one file");
                    }
                }
            });
        });
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().filter_map(|e| e.ok()).map(|e| e.file_name()).collect();
        assert_eq!(left, vec![std::ffi::OsString::from("shared.bin")], "no temporary files left behind");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn temporary_names_differ_between_calls() {
        let p = Path::new("/x/cache.bin");
        let (a, b) = (temp_path_for(p), temp_path_for(p));
        assert_ne!(a, b);
        assert_eq!(a.parent(), p.parent(), "temporary files live beside the target, so the rename stays in one file system");
    }

    #[test]
    fn a_failed_write_leaves_no_temporary_file() {
        let dir = std::env::temp_dir().join(format!("mcnav-fsutil-fail-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("target-is-a-dir")).unwrap();
        std::fs::write(dir.join("target-is-a-dir").join("x"), b"x").unwrap();
        assert!(write_atomic(&dir.join("target-is-a-dir"), b"data").is_err(), "a rename over a non-empty folder fails");
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().filter_map(|e| e.ok()).map(|e| e.file_name()).collect();
        assert_eq!(left, vec![std::ffi::OsString::from("target-is-a-dir")]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
