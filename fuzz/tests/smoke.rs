//! A short fuzz pass of every loader (the long runs are in RELIABILITY.md), and proof that the harness catches
//! what it is for: a panic, a process abort, an allocation past the memory cap.

use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// A finished command's stdout then stderr.
fn both_streams(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr)
}

/// `mcnav-fuzz SUBCOMMAND …` reading this repository's data.
fn fuzz_command(sub: &str) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_mcnav-fuzz"));
    c.arg(sub).arg("--repo").arg(repo()).arg("--shared").arg(repo().join("../shared"));
    c
}

fn fuzz(args: &[&str], out: &Path) -> (i32, serde_json::Value, String) {
    let o = fuzz_command("run").args(args).arg("--out").arg(out).output().unwrap();
    let text = both_streams(&o);
    let report = std::fs::read(out.join("report.json")).map(|b| serde_json::from_slice(&b).unwrap()).unwrap_or(serde_json::Value::Null);
    (o.status.code().unwrap_or(-1), report, text)
}

#[test]
fn every_loader_survives_a_short_fuzz_pass() {
    let dir = tempfile::tempdir().unwrap();
    let (code, report, text) = fuzz(&["--execs", "400", "--seed", "3"], dir.path());
    let targets = report["targets"].as_array().unwrap_or_else(|| panic!("no report: {text}"));
    let names: Vec<&str> = targets.iter().map(|t| t["target"].as_str().unwrap()).collect();
    for want in ["glb", "gltf", "obj", "mtl", "semantic-json", "semantic-txt", "home-xml", "sh3d", "urdf", "episodes", "episodes-text", "navmesh", "profile"] {
        assert!(names.contains(&want), "target {want} missing: {names:?}");
    }
    for t in targets {
        let name = t["target"].as_str().unwrap();
        assert!(t["error"].is_null(), "{name} could not run: {}", t["error"]);
        assert_eq!((t["panics"].as_u64(), t["aborts"].as_u64()), (Some(0), Some(0)), "{name}: {}", t["crashes"]);
        assert!(t["execs"].as_u64().unwrap() >= 400, "{name}: {}", t["execs"]);
        // The seeds are real inputs the loader takes (most of them), and mutants get both answers.
        assert!(t["seeds_accepted"].as_u64().unwrap() >= 1, "{name}: no seed loads: {}", t["seed_refusals"]);
        assert!(t["accepted"].as_u64().unwrap() > t["seeds_accepted"].as_u64().unwrap(), "{name}: no mutant accepted");
        assert!(t["rejected"].as_u64().unwrap() > 0, "{name}: nothing refused");
        assert!(t["peak_rss_mib"].as_f64().unwrap() > 1.0, "{name}: peak RSS not measured");
        // Multi-level homes are fuzzed at a level, zipped or not (their levels read from the archive's Home.xml).
        let refusals = t["seed_refusals"].to_string();
        assert!(!refusals.contains("multi-level"), "{name}: multi-level seeds refused: {refusals}");
    }
    assert_eq!(code, 0, "{text}");
    let md = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    assert!(md.contains("| navmesh |") && md.contains("peak RSS"), "{md}");
}

#[test]
fn the_same_seed_gives_the_same_counts() {
    let counts = |seed: &str| {
        let dir = tempfile::tempdir().unwrap();
        let (code, r, text) = fuzz(&["mtl", "profile", "--execs", "300", "--seed", seed], dir.path());
        assert_eq!(code, 0, "{text}");
        r["targets"].as_array().unwrap().iter().map(|t| (t["accepted"].as_u64(), t["rejected"].as_u64())).collect::<Vec<_>>()
    };
    assert_eq!(counts("11"), counts("11"));
}

#[test]
fn a_panic_is_caught_counted_and_its_input_saved() {
    let dir = tempfile::tempdir().unwrap();
    let (code, r, text) = fuzz(&["selftest-panic", "--execs", "3000"], dir.path());
    assert_eq!(code, 1, "a run with a crash fails: {text}");
    let t = &r["targets"][0];
    assert!(t["panics"].as_u64().unwrap() > 0 && t["aborts"] == 0, "{t}");
    let c = &t["crashes"][0];
    assert!(c["location"].as_str().unwrap().contains("targets/mod.rs") && c["message"].as_str().unwrap().contains("nan in the input"), "{c}");
    let saved = std::fs::read(c["input"].as_str().unwrap()).unwrap();
    assert!(saved.windows(3).any(|w| w == b"nan"), "the saved input is the one that panicked");
    // The run went on after the panic.
    assert!(t["execs"].as_u64().unwrap() >= 3000 && t["accepted"].as_u64().unwrap() > 0, "{t}");
}

#[test]
fn an_abort_is_survived_and_its_input_kept() {
    let dir = tempfile::tempdir().unwrap();
    let (code, r, text) = fuzz(&["selftest-abort", "--execs", "3000"], dir.path());
    assert_eq!(code, 1, "{text}");
    let t = &r["targets"][0];
    assert!(t["aborts"].as_u64().unwrap() >= 1 && t["restarts"].as_u64().unwrap() >= 1, "{t}");
    let c = &t["crashes"][0];
    assert_eq!(c["kind"], "abort");
    assert!(c["location"].as_str().unwrap().contains("signal 6"), "{c}");
    let saved = std::fs::read(c["input"].as_str().unwrap()).unwrap();
    assert!(saved.windows(3).any(|w| w == b"nan"), "the input being read when the process died");
}

#[test]
fn an_allocation_past_the_cap_aborts_instead_of_taking_the_machine() {
    let dir = tempfile::tempdir().unwrap();
    let (code, r, text) = fuzz(&["selftest-alloc", "--execs", "2000", "--rss-cap-mib", "512"], dir.path());
    assert_eq!(code, 1, "{text}");
    let t = &r["targets"][0];
    assert!(t["aborts"].as_u64().unwrap() >= 1, "{t}");
    assert!(t["crashes"][0]["message"].as_str().unwrap().contains("memory allocation"), "{t}");
    assert!(t["peak_rss_mib"].as_f64().unwrap() < 512.0, "{t}");
}

#[test]
fn bad_arguments_are_refused_clearly() {
    let dir = tempfile::tempdir().unwrap();
    let (code, _, text) = fuzz(&["no-such-loader", "--execs", "5"], dir.path());
    assert!(code == 2 && text.contains("unknown target 'no-such-loader'"), "{text}");
    let (code, _, text) = fuzz(&["mtl"], dir.path());
    assert!(code == 2 && text.contains("give a budget"), "{text}");
    // Missing seed data names what is missing.
    let o = Command::new(env!("CARGO_BIN_EXE_mcnav-fuzz"))
        .args(["run", "glb", "--execs", "5", "--assimp", "/nonexistent/assimp", "--out"])
        .arg(dir.path().join("m"))
        .output()
        .unwrap();
    let text = both_streams(&o);
    assert!(o.status.code() == Some(1) && text.contains("/nonexistent/assimp") && text.contains("could not run"), "{text}");
}

/// Found by the 1 M-execution campaign (RELIABILITY.md): a `.sh3d` whose Home.xml entry header declares 2.2 GB
/// made the importer allocate that much up front, aborting under the memory cap. Replayed under the same cap it
/// must be refused cleanly.
#[test]
fn an_archive_entry_declaring_gigabytes_is_refused_under_the_cap() {
    let input = repo().join("fuzz/seeds/regressions/sh3d-entry-declares-2GB.sh3d");
    let o = fuzz_command("replay").arg("sh3d").arg(&input).args(["--rss-cap-mib", "2048"]).output().unwrap();
    let text = both_streams(&o);
    assert!(o.status.success(), "the replay died: {:?} {text}", o.status);
    assert!(text.contains("refused:"), "{text}");
}
