//! Beyond one machine: a real Slurm cluster on this machine runs a 3-task array through `mcnav submit slurm`
//! and its merge equals a single-process run byte for byte; the Kubernetes manifest's arguments are accepted by
//! mcnav; and a copy of the binary runs from another folder with its embedded detector.

use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

mod common;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// A free loopback port (bound, then released for the daemon).
fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// The local cluster of `tests/slurm/local-cluster.sh`, stopped on drop (also when the test fails).
struct LocalSlurm {
    dir: PathBuf,
    conf: PathBuf,
}

impl LocalSlurm {
    fn start(dir: &Path) -> LocalSlurm {
        let script = Path::new(ROOT).join("tests/slurm/local-cluster.sh");
        let (a, b) = (free_port(), free_port());
        let out = Command::new(&script).arg("start").arg(dir).arg(a.to_string()).arg(b.to_string()).output().expect("run local-cluster.sh");
        let cluster = LocalSlurm { dir: dir.to_path_buf(), conf: dir.join("slurm.conf") };
        assert!(
            out.status.success(),
            "the local Slurm cluster did not start (it needs root and Debian's slurm-wlm and munge, which .ci/run installs):\n{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        cluster
    }
}

impl Drop for LocalSlurm {
    fn drop(&mut self) {
        let _ = Command::new(Path::new(ROOT).join("tests/slurm/local-cluster.sh")).arg("stop").arg(&self.dir).status();
    }
}

/// The run both sides make: six bundled ObjectNav episodes with the base agent (oracle perception keeps it fast).
const EVAL: &[&str] = &[
    "--profile",
    "mcnav-on",
    "--episodes",
    "episodes/on/val",
    "--limit",
    "6",
    "--agent",
    "mcnav-base",
    "--set",
    "oracle.perception=true",
    "--set",
    "max_episode_steps=120",
    "-j",
    "1",
];

/// `name=value` fields of the first log line starting with `tag`.
fn log_field(log: &str, tag: &str, name: &str) -> Option<f64> {
    log.lines().filter(|l| l.starts_with(tag)).flat_map(|l| l.split_whitespace()).find_map(|w| w.strip_prefix(&format!("{name}=")).and_then(|v| v.parse().ok()))
}

#[test]
fn slurm_array_of_three_tasks_merges_to_the_single_process_run() {
    let tmp = tempfile::tempdir().unwrap();
    let cluster = LocalSlurm::start(&tmp.path().join("slurm"));
    let single = tmp.path().join("single");
    let t0 = Instant::now();
    let mut args = vec!["eval"];
    args.extend_from_slice(EVAL);
    args.extend(["--quiet", "--out", single.to_str().unwrap()]);
    let out = common::mcnav(&args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let single_s = t0.elapsed().as_secs_f64();

    let array = tmp.path().join("array");
    let t1 = Instant::now();
    let mut args = vec!["submit", "slurm", "--tasks", "3", "--cpus-per-task", "1", "--out", array.to_str().unwrap(), "--submit", "--wait", "--"];
    args.extend_from_slice(EVAL);
    let out = common::command().args(&args).env("SLURM_CONF", &cluster.conf).output().unwrap();
    let array_s = t1.elapsed().as_secs_f64();
    let logs = array.join("slurm/logs");
    let log = |name: &str| std::fs::read_to_string(logs.join(name)).unwrap_or_else(|e| format!("({name}: {e})"));
    assert!(
        out.status.success(),
        "submit --wait failed:\n{}{}\n--- task 0:\n{}\n--- merge:\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
        log("task-0.log"),
        log("merge.log")
    );
    assert_eq!(
        std::fs::read(array.join("episodes.jsonl")).unwrap(),
        std::fs::read(single.join("episodes.jsonl")).unwrap(),
        "the merged array run has byte-identical records to the single-process run"
    );
    // Every shard ran its share, each task logged its start and exit status, and the merge ran after them.
    let mut starts = Vec::new();
    for i in 0..3 {
        let recs = std::fs::read_to_string(array.join(format!("shards/{i}/episodes.jsonl"))).unwrap();
        assert_eq!(recs.lines().count(), 2, "shard {i}");
        let l = log(&format!("task-{i}.log"));
        assert_eq!(log_field(&l, "mcnav-task", "rc"), Some(0.0), "{l}");
        starts.push(log_field(&l, "mcnav-task", "start").unwrap());
    }
    let merge_log = log("merge.log");
    assert_eq!(log_field(&merge_log, "mcnav-merge", "rc"), Some(0.0), "{merge_log}");
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(array.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["num_episodes"], 6);
    assert!(summary.get("missing_episodes").is_none(), "{summary}");
    let jobs: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(array.join("slurm/jobs.json")).unwrap()).unwrap();
    let submitted = jobs["submitted_unix_s"].as_f64().unwrap();
    let first_start = starts.iter().cloned().fold(f64::INFINITY, f64::min) - submitted;
    let merge_start = log_field(&merge_log, "mcnav-merge", "start").unwrap();
    let last_end = (0..3).filter_map(|i| log_field(&log(&format!("task-{i}.log")), "mcnav-task", "end")).fold(0.0, f64::max);
    eprintln!(
        "slurm: single process {single_s:.1} s; 3-task array (submit → merged) {array_s:.1} s; first task started {first_start:.1} s after submit; \
         merge started {:.1} s after the last task ended",
        merge_start - last_end
    );
}

#[test]
fn kubernetes_manifest_arguments_are_mcnavs() {
    let text = std::fs::read_to_string(Path::new(ROOT).join("docs/kubernetes/mcnav-eval-job.yaml")).unwrap();
    let completions: usize = text.lines().find_map(|l| l.trim().strip_prefix("completions:")).unwrap().trim().parse().unwrap();
    let args: Vec<String> = serde_json::from_str(text.lines().find_map(|l| l.trim().strip_prefix("args:")).unwrap().trim()).unwrap();
    let shard = &args[args.iter().position(|a| a == "--shard").unwrap() + 1];
    assert_eq!(shard, &format!("auto/{completions}"), "the shard count in the arguments is the Job's completions");
    // The last pod index + 1 is past the count: mcnav parses every argument, then refuses the index, which
    // shows the arguments are its own and the count is read from them.
    let out = common::command().args(&args).env("JOB_COMPLETION_INDEX", completions.to_string()).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains(&format!("Kubernetes task index {completions} is not below the task count {completions}")), "{err}");
    let merge = std::fs::read_to_string(Path::new(ROOT).join("docs/kubernetes/mcnav-merge-job.yaml")).unwrap();
    let margs: Vec<String> = serde_json::from_str(merge.lines().find_map(|l| l.trim().strip_prefix("args:")).unwrap().trim()).unwrap();
    assert_eq!(margs.iter().filter(|a| a.contains("/shards/")).count(), completions, "the merge lists every shard");
}

#[test]
fn a_copied_binary_runs_from_any_folder_with_its_embedded_detector() {
    let tmp = tempfile::tempdir().unwrap();
    let bin = tmp.path().join("bin/mcnav");
    std::fs::create_dir_all(bin.parent().unwrap()).unwrap();
    std::fs::copy(env!("CARGO_BIN_EXE_mcnav"), &bin).unwrap();
    let work = tmp.path().join("elsewhere");
    std::fs::create_dir_all(&work).unwrap();
    let out = work.join("run");
    let o = Command::new(&bin)
        .current_dir(&work)
        .env_remove("MCNAV_NANODET")
        .env("XDG_RUNTIME_DIR", std::env::temp_dir())
        .env("MCNAV_CACHE", tmp.path().join("cache"))
        .args(["eval", "--profile", "mcnav-on", "--agent", "mcnav-base", "--limit", "1", "--quiet"])
        .args(["--set", "agent.perception.kind=nanodet", "--set", "max_episode_steps=3"])
        .arg("--episodes")
        .arg(Path::new(ROOT).join("episodes/on/val"))
        .arg("--scenes")
        .arg(Path::new(ROOT).join("scenes"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let cfg = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(cfg.contains("perception = \"nanodet (embedded nanodet-coco-416.onnx ("), "{cfg}");
    assert!(cfg.contains("renderers = ["), "the adapter actually used is recorded:\n{cfg}");
    let recs = std::fs::read_to_string(out.join("episodes.jsonl")).unwrap();
    assert_eq!(recs.lines().count(), 1);
    assert!(!recs.contains("\"error\""), "{recs}");
}
