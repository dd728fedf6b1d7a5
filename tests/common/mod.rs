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
