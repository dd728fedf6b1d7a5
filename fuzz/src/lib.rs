//! `mcnav-fuzz`: mutation fuzzing of every loader of mcnav over real seed files (issue 18).
//!
//! [`targets`] names the loaders and their seeds, [`mutate`] edits inputs, [`driver`] runs one target's loop in
//! one process (panics caught and saved), and [`supervise`] runs each target in its own process under a memory
//! cap, measures its peak RSS and survives aborts. The command is `mcnav-fuzz run` (see `--help`); the test suite
//! runs a short smoke pass of every target (`fuzz/tests/smoke.rs`), and `RELIABILITY.md` records long runs.

pub mod driver;
pub mod mutate;
pub mod supervise;
pub mod targets;
