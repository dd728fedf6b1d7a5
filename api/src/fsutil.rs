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

/// Most bytes read from one scene asset (a GLB, an OBJ, a glTF buffer): 4 GiB (HM3D's largest GLBs are a few
/// hundred MB).
pub const MAX_ASSET_BYTES: u64 = 4 << 30;
/// Most bytes read from one texture, material library, annotation, config or dataset file: 512 MiB.
pub const MAX_TEXT_BYTES: u64 = 512 << 20;

/// Check that `path` is a regular file of at most `cap` bytes (a device such as `/dev/zero`, a FIFO or a folder
/// is refused before anything is read).
pub fn check_regular(path: &Path, cap: u64) -> Result<u64, String> {
    let meta = std::fs::metadata(path).map_err(|e| format!("cannot read: {e}"))?;
    if !meta.is_file() {
        return Err("not a regular file (a device, FIFO or folder)".into());
    }
    if meta.len() > cap {
        return Err(format!("{} bytes, more than the {}-byte limit for such a file", meta.len(), cap));
    }
    Ok(meta.len())
}

/// Read a regular file of at most `cap` bytes; a file that grows past the cap while being read is refused too.
pub fn read_capped(path: &Path, cap: u64) -> Result<Vec<u8>, String> {
    use std::io::Read;
    let len = check_regular(path, cap)?;
    let f = std::fs::File::open(path).map_err(|e| format!("cannot read: {e}"))?;
    let mut buf = Vec::with_capacity(len as usize);
    f.take(cap + 1).read_to_end(&mut buf).map_err(|e| format!("cannot read: {e}"))?;
    if buf.len() as u64 > cap {
        return Err(format!("grew past the {cap}-byte limit while being read"));
    }
    Ok(buf)
}

/// [`read_capped`] as UTF-8 text.
pub fn read_text_capped(path: &Path, cap: u64) -> Result<String, String> {
    String::from_utf8(read_capped(path, cap)?).map_err(|_| "not UTF-8 text".to_string())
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
    fn devices_folders_and_oversized_files_are_refused_before_reading() {
        assert!(read_capped(Path::new("/dev/zero"), 1 << 20).unwrap_err().contains("not a regular file"));
        assert!(read_capped(Path::new("/tmp"), 1 << 20).unwrap_err().contains("not a regular file"));
        let dir = std::env::temp_dir().join(format!("mcnav-fsutil-cap-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("big");
        std::fs::write(&p, vec![7u8; 1000]).unwrap();
        assert!(read_capped(&p, 999).unwrap_err().contains("more than the 999-byte limit"));
        assert_eq!(read_capped(&p, 1000).unwrap().len(), 1000);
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
