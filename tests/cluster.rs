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
            "the local Slurm cluster did not start (it needs Debian's slurm-wlm and munge, which .ci/run installs):\n{}{}",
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
    "episodes/on/val_mini",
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

/// Run `cmd` with the cluster's config; its stdout.
fn slurm_cmd(cluster: &LocalSlurm, args: &[&str]) -> (bool, String) {
    let o = Command::new(args[0]).args(&args[1..]).env("SLURM_CONF", &cluster.conf).output().unwrap();
    (o.status.success(), String::from_utf8_lossy(&o.stdout).into_owned() + &String::from_utf8_lossy(&o.stderr))
}

#[test]
fn slurm_array_of_three_tasks_survives_a_requeue_and_merges_to_the_single_process_run() {
    let tmp = tempfile::tempdir().unwrap();
    let cluster = LocalSlurm::start(&tmp.path().join("slurm"));
    let single = tmp.path().join("single");
    let mut args = vec!["eval"];
    args.extend_from_slice(EVAL);
    args.extend(["--quiet", "--out", single.to_str().unwrap()]);
    let out = common::mcnav(&args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));

    // One task at a time (`--max-running 1`), so the merge cannot start before task 0 is requeued and rerun.
    let array = tmp.path().join("array");
    let mut args =
        vec!["submit", "slurm", "--tasks", "3", "--cpus-per-task", "1", "--max-running", "1", "--out", array.to_str().unwrap(), "--submit", "--wait", "--"];
    args.extend_from_slice(EVAL);
    let child = common::command()
        .args(&args)
        .env("SLURM_CONF", &cluster.conf)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();

    // Requeue task 0 once it has finished its first episode (as a preemption would): Slurm sends SIGTERM,
    // mcnav keeps the finished episode, and the rerun resumes the shard.
    let shard0 = array.join("shards/0/episodes.jsonl");
    let t0 = Instant::now();
    while std::fs::read_to_string(&shard0).map(|t| t.lines().count()).unwrap_or(0) == 0 {
        assert!(t0.elapsed().as_secs() < 300, "task 0 wrote no record in 300 s");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let jobs: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(array.join("slurm/jobs.json")).unwrap()).unwrap();
    let task0 = format!("{}_0", jobs["array"].as_str().unwrap());
    let (ok, msg) = slurm_cmd(&cluster, &["scontrol", "requeue", &task0]);
    assert!(ok, "scontrol requeue {task0}: {msg}");
    // Slurm holds a requeued job back for a while (its begin time); let it start again now.
    let t1 = Instant::now();
    loop {
        let (_, state) = slurm_cmd(&cluster, &["squeue", "-h", "-j", &task0, "-o", "%t %r"]);
        if state.trim().starts_with("PD") && state.contains("BeginTime") {
            slurm_cmd(&cluster, &["scontrol", "update", &format!("JobId={task0}"), "StartTime=now"]);
        } else if !state.trim().starts_with("CG") && !state.trim().starts_with("PD") {
            break;
        }
        assert!(t1.elapsed().as_secs() < 120, "the requeued task did not start again: {state}");
        std::thread::sleep(std::time::Duration::from_millis(200));
    }
    let out = child.wait_with_output().unwrap();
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
    // Every shard ran its share and each task logged its exit status; task 0 ran twice, its log appended.
    for i in 0..3 {
        let recs = std::fs::read_to_string(array.join(format!("shards/{i}/episodes.jsonl"))).unwrap();
        assert_eq!(recs.lines().count(), 2, "shard {i}");
        let l = log(&format!("task-{i}.log"));
        assert_eq!(l.lines().rfind(|x| x.starts_with("mcnav-task end=")).and_then(|x| x.split_whitespace().last()), Some("rc=0"), "{l}");
    }
    let l0 = log("task-0.log");
    assert!(l0.contains("restart=0") && l0.contains("restart=1"), "task 0 started twice:\n{l0}");
    assert!(l0.contains("finished episodes are saved"), "the requeue's SIGTERM was handled:\n{l0}");
    let merge_log = log("merge.log");
    assert_eq!(log_field(&merge_log, "mcnav-merge", "rc"), Some(0.0), "{merge_log}");
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(array.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["num_episodes"], 6);
    assert!(summary.get("missing_episodes").is_none(), "{summary}");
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
        .arg(Path::new(ROOT).join("episodes/on/val_mini"))
        .arg("--scenes")
        .arg(Path::new(ROOT).join("scenes"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let cfg = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(cfg.contains("perception = \"nanodet (rten, embedded nanodet-coco-416.onnx ("), "{cfg}");
    assert!(cfg.contains("renderers = ["), "the adapter actually used is recorded:\n{cfg}");
    let recs = std::fs::read_to_string(out.join("episodes.jsonl")).unwrap();
    assert_eq!(recs.lines().count(), 1);
    assert!(!recs.contains("\"error\""), "{recs}");
}
