//! Shared by the integration tests: running the `mcnav` binary.

use std::process::{Command, Output};

/// `mcnav ARGS` from the repository root, with a writable runtime dir (Mesa's WSI wants one) and the navmesh
/// cache in a temp folder shared by the tests.
pub fn mcnav(args: &[&str]) -> Output {
    command().args(args).output().expect("run mcnav")
}

/// The `mcnav` command with that environment, for tests that manage the process themselves.
pub fn command() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_mcnav"));
    c.current_dir(env!("CARGO_MANIFEST_DIR")).env("XDG_RUNTIME_DIR", std::env::temp_dir()).env("MCNAV_CACHE", std::env::temp_dir().join("mcnav-test-cache"));
    c
}

/// Copy the bundled home `scenes/NAME/` (every file of its folder) into `dir/NAME/`, for a test that needs a scene
/// set of its own; returns the copy's folder.
#[allow(dead_code)] // each test binary compiles this module; not all of them copy homes
pub fn copy_bundled_home(name: &str, dir: &std::path::Path) -> std::path::PathBuf {
    let from = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes").join(name);
    let to = dir.join(name);
    std::fs::create_dir_all(&to).unwrap();
    for f in std::fs::read_dir(&from).unwrap_or_else(|e| panic!("{}: {e}", from.display())).flatten() {
        std::fs::copy(f.path(), to.join(f.file_name())).unwrap();
    }
    to
}
