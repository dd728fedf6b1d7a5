//! The evaluation runner end to end: determinism across thread counts, shards + merge, resume after SIGKILL,
//! failing agents, and habitat-lab's step-limit rule.

use api::Action;
use api::{Agent, AgentError, GoalSpec, Observation, OracleView, TaskKind};
use bench::agents::EvalAgent;
use bench::eval::{evaluate, read_records, EvalOptions, RunConfig};
use bench::task::generate::{generate, GenerateOptions, SceneEntry};
use bench::task::Profile;
use sim::render::Backend;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::OnceLock;

mod common;
use common::mcnav;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// A small ObjectNav dataset on the bundled synthetic flat, generated once per test binary.
fn dataset() -> &'static PathBuf {
    static DS: OnceLock<PathBuf> = OnceLock::new();
    DS.get_or_init(|| {
        let dir = std::env::temp_dir().join(format!("mcnav-eval-test-{}", std::process::id()));
        let out = dir.join("on/val");
        let scenes =
            [SceneEntry { path: Path::new(ROOT).join("scenes/synthetic_flat/synthetic_flat.obj"), scene_id: "synthetic_flat/synthetic_flat.obj".into() }];
        let opts = GenerateOptions { task: TaskKind::On, per_scene: 6, seed: 7, ..Default::default() };
        let ds = generate(&scenes, &opts, Backend::Auto, None, &|_| {}).unwrap();
        assert_eq!(ds.episodes.len(), 6);
        ds.save(&out).unwrap();
        out
    })
}

fn eval_args<'a>(ds: &'a str, out: &'a str, agent: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut v = vec![
        "eval",
        "--profile",
        "mcnav-on",
        "--episodes",
        ds,
        "--scenes",
        "scenes",
        "--agent",
        agent,
        "--out",
        out,
        "--quiet",
        "--set",
        "sensor.width=160",
        "--set",
        "sensor.height=120",
    ];
    v.extend_from_slice(extra);
    v
}

#[test]
fn shortest_path_is_near_perfect_and_threads_do_not_change_results() {
    let ds = dataset().to_str().unwrap().to_string();
    let tmp = tempfile::tempdir().unwrap();
    let (o1, o2) = (tmp.path().join("j1"), tmp.path().join("j2"));
    for (o, j) in [(&o1, "1"), (&o2, "2")] {
        let out = mcnav(&eval_args(&ds, o.to_str().unwrap(), "shortest-path", &["-j", j]));
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    }
    let a = std::fs::read(o1.join("episodes.jsonl")).unwrap();
    assert_eq!(a, std::fs::read(o2.join("episodes.jsonl")).unwrap(), "-j 1 and -j 2 give byte-identical records");
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(o1.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["num_episodes"], 6);
    assert!(s["success"].as_f64().unwrap() >= 0.98, "{s}");
    assert!(s["spl"].as_f64().unwrap() >= 0.85, "{s}");
    for f in ["config.toml", "summary.md"] {
        assert!(o1.join(f).is_file());
    }
    let cfg = std::fs::read_to_string(o1.join("config.toml")).unwrap();
    assert!(cfg.contains("follower = true"), "the privileged follower is recorded:\n{cfg}");
    // The invocation's throughput: its steps, steps/s, and a time split whose shares add up to one.
    let t = &s["throughput"];
    let steps: u64 = std::fs::read_to_string(o1.join("episodes.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["num_steps"].as_u64().unwrap())
        .sum();
    assert_eq!(t["steps"].as_u64(), Some(steps), "{t}");
    assert_eq!(t["episodes"], 6);
    assert!(t["steps_per_s"].as_f64().unwrap() > 0.0 && t["wall_s"].as_f64().unwrap() > 0.0, "{t}");
    let shares: f64 = t["split_share"].as_object().unwrap().values().map(|v| v.as_f64().unwrap()).sum();
    assert!((shares - 1.0).abs() < 1e-6, "{t}");
    for stage in ["render", "physics", "agent", "scene_load"] {
        assert!(t["split_s"][stage].as_f64().is_some(), "no {stage} in {t}");
    }
    let md = std::fs::read_to_string(o1.join("summary.md")).unwrap();
    assert!(md.contains("Throughput (this invocation): ") && md.contains("steps/s"), "{md}");
    // Per category and per scene with both intervals, as summary.json has them.
    for head in ["| category | episodes | SR | SR 95 % | SPL | SPL 95 % | SoftSPL |", "| scene | episodes | SR | SR 95 % | SPL | SPL 95 % | SoftSPL |"] {
        assert!(md.contains(head), "{head} missing:\n{md}");
    }
    let scene_row = md.lines().skip_while(|l| !l.starts_with("| scene |")).nth(2).unwrap_or("");
    assert_eq!(scene_row.matches('[').count(), 2, "a scene row with an SR and an SPL interval: {scene_row}");
    // A rerun with nothing left to run times nothing.
    let out = mcnav(&eval_args(&ds, o1.to_str().unwrap(), "shortest-path", &["-j", "1"]));
    assert!(out.status.success());
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(o1.join("summary.json")).unwrap()).unwrap();
    assert!(s.get("throughput").is_none(), "{s}");
}

/// Bundled `val` episodes whose path turns through a door too tight for a straight 0.25 m step at the headings
/// the start yaw allows (no sliding). In the first two the lookahead's best gain is a few millimetres over several
/// turns, and the follower used to ignore it and turn left and right until the step limit; in the third (a bathroom
/// door) no 4-action sequence gains at all and the body must line up first (the follower's escape search). It must
/// finish them.
#[test]
fn the_follower_works_around_a_tight_door_corner() {
    let tmp = tempfile::tempdir().unwrap();
    for (task, scene, id) in [("on", "2BedroomApartment_v2", "1"), ("iin", "2BedroomApartment_v4", "2"), ("on", "2BedroomApartment_v2", "3")] {
        let mut ds = bench::task::Dataset::load(&Path::new(ROOT).join(format!("episodes/{task}/val"))).unwrap();
        ds.episodes.retain(|e| e.scene_id.starts_with(&format!("{scene}/")) && e.episode_id == id);
        assert_eq!(ds.episodes.len(), 1, "{task} {scene}:{id} is in the bundled val");
        let split = tmp.path().join(format!("{task}-{scene}-{id}")).join("val");
        ds.save(&split).unwrap();
        let out = tmp.path().join(format!("run-{task}-{scene}-{id}"));
        let (s, o) = (split.to_str().unwrap(), out.to_str().unwrap());
        let mut args = eval_args(s, o, "shortest-path", &["--set", "oracle.follower=true"]);
        let profile = format!("mcnav-{task}");
        args[2] = &profile;
        let run = mcnav(&args);
        assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
        let line = std::fs::read_to_string(out.join("episodes.jsonl")).unwrap();
        let r: serde_json::Value = serde_json::from_str(line.trim()).unwrap();
        let actions = r["actions"].as_str().unwrap();
        assert_eq!(r["outcome"], "success", "{task} {scene}:{id}: {actions}");
        assert!(!actions.contains("23232323"), "no left-right thrashing: {actions}");
    }
}

#[test]
fn shards_merge_to_the_unsharded_run() {
    let ds = dataset().to_str().unwrap().to_string();
    let tmp = tempfile::tempdir().unwrap();
    let p = |n: &str| tmp.path().join(n).to_str().unwrap().to_string();
    let (all, s0, s1, merged) = (p("all"), p("s0"), p("s1"), p("merged"));
    assert!(mcnav(&eval_args(&ds, &all, "random", &[])).status.success());
    assert!(mcnav(&eval_args(&ds, &s0, "random", &["--shard", "0/2"])).status.success());
    assert!(mcnav(&eval_args(&ds, &s1, "random", &["--shard", "1/2"])).status.success());
    let m = mcnav(&["merge", &s0, &s1, "--out", &merged]);
    assert!(m.status.success(), "{}", String::from_utf8_lossy(&m.stderr));
    assert_eq!(std::fs::read(Path::new(&all).join("episodes.jsonl")).unwrap(), std::fs::read(Path::new(&merged).join("episodes.jsonl")).unwrap());
    // The same summary, but for the unsharded invocation's own throughput (a merge runs no episode).
    let results = |dir: &str| {
        let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(Path::new(dir).join("summary.json")).unwrap()).unwrap();
        assert_eq!(v.as_object_mut().unwrap().remove("throughput").is_some(), dir == all, "{dir}");
        v
    };
    assert_eq!(results(&all), results(&merged));
    // Mismatched configs are refused.
    let other = p("other");
    assert!(mcnav(&eval_args(&ds, &other, "forward", &["--limit", "2"])).status.success());
    let m = mcnav(&["merge", &s0, &other, "--out", &p("bad")]);
    assert!(!m.status.success());
    assert!(String::from_utf8_lossy(&m.stderr).contains("differs"));
}

#[test]
fn compare_pairs_two_runs_episode_by_episode() {
    let ds = dataset().to_str().unwrap().to_string();
    let tmp = tempfile::tempdir().unwrap();
    let p = |n: &str| tmp.path().join(n).to_str().unwrap().to_string();
    let (fwd, sp) = (p("forward"), p("follower"));
    assert!(mcnav(&eval_args(&ds, &fwd, "forward", &["--set", "max_episode_steps=20"])).status.success());
    assert!(mcnav(&eval_args(&ds, &sp, "shortest-path", &[])).status.success());
    let o = mcnav(&["compare", &fwd, &sp, "--json"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let c: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(c["paired_episodes"], 6);
    assert_eq!(c["a_won"], 0);
    let won = c["b_won"].as_u64().unwrap();
    assert!(won >= 5, "{c}");
    // Six of six discordant pairs one way: p = 2 / 2^6.
    if won == 6 {
        assert!((c["mcnemar_p"].as_f64().unwrap() - 0.03125).abs() < 1e-9, "{c}");
    }
    assert!(c["spl"]["mean"].as_f64().unwrap() > 0.5 && c["spl"]["ci95"][0].as_f64().unwrap() > 0.0, "{c}");
    assert_eq!(c["upper_bound"], true, "the follower reads the navmesh");
    let md = String::from_utf8_lossy(&mcnav(&["compare", &fwd, &sp]).stdout).into_owned();
    assert!(md.contains("McNemar exact p") && md.contains("paired bootstrap"), "{md}");
}

/// `--batch-render on`: two workers' views rendered in shared submissions on one device, over the five bundled
/// homes, give the records of one unbatched worker, byte for byte.
#[test]
fn batched_rendering_across_workers_changes_no_record() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("alone"), tmp.path().join("batched"));
    let ds = Path::new(ROOT).join("episodes/on/val_mini");
    let ds = ds.to_str().unwrap();
    for (o, extra) in [(&a, ["-j", "1", "--batch-render", "off"]), (&b, ["-j", "2", "--batch-render", "on"])] {
        let mut args = eval_args(ds, o.to_str().unwrap(), "forward", &["--set", "max_episode_steps=25"]);
        args.extend_from_slice(&extra);
        let out = mcnav(&args);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    }
    let recs = std::fs::read_to_string(a.join("episodes.jsonl")).unwrap();
    assert_eq!(recs.lines().count(), 20);
    let scenes: std::collections::BTreeSet<&str> = recs.lines().map(|l| l.split("\"key\":\"").nth(1).unwrap().split(':').next().unwrap()).collect();
    assert_eq!(scenes.len(), 5, "{scenes:?}");
    assert_eq!(recs, std::fs::read_to_string(b.join("episodes.jsonl")).unwrap(), "batched records differ");
}

/// `--no-diagnosis`: the same episodes and measures, no failure modes, recorded in `config.toml`.
#[test]
fn no_diagnosis_changes_no_measure_and_drops_only_the_failure_modes() {
    let ds = dataset().to_str().unwrap().to_string();
    let tmp = tempfile::tempdir().unwrap();
    let p = |n: &str| tmp.path().join(n).to_str().unwrap().to_string();
    let (on, off) = (p("diagnosed"), p("undiagnosed"));
    let short = ["--set", "max_episode_steps=30"];
    assert!(mcnav(&eval_args(&ds, &on, "forward", &short)).status.success());
    let mut extra = short.to_vec();
    extra.push("--no-diagnosis");
    let o = mcnav(&eval_args(&ds, &off, "forward", &extra));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (a, b) = (read_records(&Path::new(&on).join("episodes.jsonl")).unwrap(), read_records(&Path::new(&off).join("episodes.jsonl")).unwrap());
    assert_eq!(a.len(), 6);
    assert!(a.iter().any(|r| r.failure_mode.is_some()), "the forward agent fails some episodes");
    for (x, y) in a.iter().zip(&b) {
        assert_eq!((&x.actions, x.success, x.spl, x.soft_spl, x.distance_to_goal), (&y.actions, y.success, y.spl, y.soft_spl, y.distance_to_goal));
        assert!(y.failure_mode.is_none() && y.diagnosis.is_none());
    }
    let cfg = std::fs::read_to_string(Path::new(&off).join("config.toml")).unwrap();
    assert!(cfg.contains("diagnosis = false"), "{cfg}");
    assert!(std::fs::read_to_string(Path::new(&on).join("config.toml")).unwrap().contains("diagnosis = true"));
}

#[test]
fn resume_after_sigkill_finishes_every_episode_once() {
    let ds = dataset().to_str().unwrap().to_string();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let o = out.to_str().unwrap();
    // The forward agent runs to the 500-step limit, so episodes take a while: kill after the first record.
    let mut child = common::command().args(eval_args(&ds, o, "forward", &[])).stderr(std::process::Stdio::null()).spawn().unwrap();
    let jsonl = out.join("episodes.jsonl");
    let t0 = std::time::Instant::now();
    while read_records(&jsonl).map(|r| r.len()).unwrap_or(0) < 1 {
        assert!(t0.elapsed().as_secs() < 300, "no episode finished");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let partial = read_records(&jsonl).unwrap().len();
    assert!(partial < 6, "killed mid-way ({partial} done)");
    assert!(mcnav(&eval_args(&ds, o, "forward", &[])).status.success());
    let recs = read_records(&jsonl).unwrap();
    let mut keys: Vec<_> = recs.iter().map(|r| r.key.clone()).collect();
    keys.dedup();
    assert_eq!(keys.len(), 6, "every episode exactly once");
    assert_eq!(recs.len(), 6);
    // Resuming with other options is refused.
    let bad = mcnav(&eval_args(&ds, o, "random", &[]));
    assert!(!bad.status.success() && String::from_utf8_lossy(&bad.stderr).contains("another configuration"));
}

#[test]
fn a_second_eval_on_a_busy_run_folder_is_refused_and_the_first_loses_nothing() {
    let ds = dataset().to_str().unwrap().to_string();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let o = out.to_str().unwrap();
    let mut first = common::command().args(eval_args(&ds, o, "forward", &[])).stderr(std::process::Stdio::null()).spawn().unwrap();
    let t0 = std::time::Instant::now();
    while !out.join("config.toml").is_file() {
        assert!(t0.elapsed().as_secs() < 120, "the first run never started");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let second = mcnav(&eval_args(&ds, o, "forward", &[]));
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(!second.status.success(), "the second run must not share the folder");
    assert!(err.contains("in use by another mcnav run") && err.contains(&format!("pid {}", first.id())), "{err}");
    assert!(first.wait().unwrap().success());
    let recs = read_records(&out.join("episodes.jsonl")).unwrap();
    assert_eq!(recs.len(), 6, "the first run kept every episode");
    // Once the first has finished, the folder is free again (a resume finds nothing left to run).
    assert!(mcnav(&eval_args(&ds, o, "forward", &[])).status.success());
}

/// Fails in three ways on different episodes, and otherwise replays the actions the harness's shortest-path
/// follower took on the same episode (a policy gets no follower: it only sees observations).
struct Flaky {
    n: usize,
    budget: Option<u32>,
    /// The follower's actions per episode, in the order the runner gives the episodes (by key, one worker).
    paths: Vec<Vec<Action>>,
}

impl Agent for Flaky {
    fn name(&self) -> &str {
        "flaky"
    }
    fn reset(&mut self, _g: &GoalSpec, _o: Option<&OracleView>) -> Result<(), AgentError> {
        self.n += 1;
        Ok(())
    }
    fn act(&mut self, obs: &Observation, _o: Option<&OracleView>) -> Result<Action, AgentError> {
        match (self.n, obs.step) {
            (1, 2) => return Err(AgentError("lost my map".into())),
            (2, 3) => panic!("index out of bounds"),
            _ => {}
        }
        let a = self.paths[self.n - 1].get(obs.step as usize).copied().unwrap_or(Action::Stop);
        // With a step budget: STOP exactly on the last allowed step, wherever we are.
        if let Some(b) = self.budget {
            if obs.step + 1 == b {
                return Ok(Action::Stop);
            }
        }
        Ok(a)
    }
}

fn run_config(agent: &str, profile: Profile) -> RunConfig {
    RunConfig {
        profile_name: "mcnav-on".into(),
        agent: agent.into(),
        episodes: dataset().display().to_string(),
        scenes: Path::new(ROOT).join("scenes").display().to_string(),
        scene_dataset: None,
        seed: 0,
        limit: Some(3),
        shard: None,
        renderers: Vec::new(),
        backends: Default::default(),
        diagnosis: true,
        profile,
    }
}

fn run_with(agent_budget: Option<u32>, max_steps: u32, out: &Path) -> Vec<bench::runner::EpisodeRecord> {
    let profile = |extra: &[&str]| {
        let mut o: Vec<String> = vec!["sensor.width=160".into(), "sensor.height=120".into(), format!("max_episode_steps={max_steps}")];
        o.extend(extra.iter().map(|s| s.to_string()));
        Profile::resolve("mcnav-on", &o).unwrap()
    };
    let stop = AtomicBool::new(false);
    // The follower's own run gives the paths to replay.
    let sp = EvalOptions {
        config: run_config("shortest-path", profile(&["oracle.follower=true"])),
        out_dir: out.join("follower"),
        jobs: 1,
        backend: Backend::Auto,
        navmesh_cache: None,
        batch_render: Default::default(),
        backend_stats: None,
    };
    evaluate(&sp, &|| Ok(EvalAgent::ShortestPath), None, &stop, &|_| {}).unwrap();
    let paths: Vec<Vec<Action>> = read_records(&out.join("follower/episodes.jsonl"))
        .unwrap()
        .iter()
        .map(|r| r.actions.bytes().map(|b| Action::from_id(b - b'0').unwrap()).collect())
        .collect();
    let opts = EvalOptions {
        config: run_config("flaky", profile(&[])),
        out_dir: out.to_path_buf(),
        jobs: 1,
        backend: Backend::Auto,
        navmesh_cache: None,
        batch_render: Default::default(),
        backend_stats: None,
    };
    evaluate(&opts, &|| Ok(EvalAgent::Policy(Box::new(Flaky { n: 0, budget: agent_budget, paths: paths.clone() }))), None, &stop, &|_| {}).unwrap();
    read_records(&out.join("episodes.jsonl")).unwrap()
}

#[test]
fn failing_agents_fail_their_episode_only() {
    let tmp = tempfile::tempdir().unwrap();
    let recs = run_with(None, 500, tmp.path());
    assert_eq!(recs.len(), 3);
    let errors: Vec<_> = recs.iter().filter_map(|r| r.error.clone()).collect();
    assert_eq!(errors.len(), 2, "{errors:?}");
    assert!(errors.iter().any(|e| e.contains("lost my map")));
    assert!(errors.iter().any(|e| e.contains("panicked") && e.contains("index out of bounds")));
    assert!(recs.iter().any(|r| r.success == 1.0), "the third episode still runs and succeeds");
}

#[test]
fn stop_on_the_last_allowed_step_counts() {
    // First find how many steps the follower needs on episode 3, then cap the episode at exactly that.
    let tmp = tempfile::tempdir().unwrap();
    let free = run_with(None, 500, &tmp.path().join("free"));
    let ok = free.iter().find(|r| r.success == 1.0).unwrap().clone();
    let n = ok.num_steps;
    let capped = run_with(Some(n), n, &tmp.path().join("capped"));
    let r = capped.iter().find(|r| r.key == ok.key).unwrap();
    assert_eq!(r.num_steps, n);
    assert_eq!(r.success, 1.0, "STOP as the {n}th and last action is scored");
    // One step fewer: the limit ends the episode before STOP → timeout, success 0.
    let short = run_with(None, n - 1, &tmp.path().join("short"));
    let r = short.iter().find(|r| r.key == ok.key).unwrap();
    assert_eq!((r.success, r.stop_called), (0.0, false));
}

/// `--vlm openai` against a server that is not there: every VLM call fails, the agent takes each prompt's
/// documented fallback, the run still finishes, and the records, config and summary say so.
#[test]
fn eval_with_a_dead_vlm_server_records_fallbacks_and_stats() {
    let ds = dataset().to_str().unwrap().to_string();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("dead");
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port(); // closed again
    let url = format!("http://127.0.0.1:{port}");
    let extra = [
        "--limit",
        "2",
        "--set",
        "oracle.perception=true",
        "--set",
        "max_episode_steps=40",
        "--vlm",
        "openai",
        "--vlm-url",
        &url,
        "--vlm-model",
        "qwen",
        "--set",
        "agent.vlm.openai.max_retries=0",
    ];
    let o = mcnav(&eval_args(&ds, out.to_str().unwrap(), "mcnav", &extra));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("| vlm: ") && err.contains(" failed"), "the progress line shows VLM stats:\n{err}");
    let recs = read_records(&out.join("episodes.jsonl")).unwrap();
    assert_eq!(recs.len(), 2);
    for r in &recs {
        let errs: Vec<_> = r.events.iter().filter(|e| e["event"] == "vlm_error").collect();
        assert!(!errs.is_empty(), "{}: the fallback is recorded", r.key);
        assert!(errs.iter().all(|e| e["code"].is_string() && e["prompt"].is_string()), "{errs:?}");
    }
    let cfg = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(cfg.contains("backend = \"openai\"") && cfg.contains(&url) && cfg.contains("model = \"qwen\""), "flags land in the saved profile:\n{cfg}");
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let v = &s["backend_stats"]["vlm"];
    assert!(v["total"]["calls"].as_u64().unwrap() > 0 && v["total"]["failures"] == v["total"]["calls"], "{v}");
    assert!(v["backend"].as_str().unwrap().contains(&url), "{v}");
    assert!(std::fs::read_to_string(out.join("summary.md")).unwrap().contains("vlm — vlm: "));
}

/// `--vlm-offline` with an empty cache: every call is a cache miss (no network), handled the same way.
#[test]
fn eval_offline_with_an_empty_cache_misses_without_network() {
    let ds = dataset().to_str().unwrap().to_string();
    let tmp = tempfile::tempdir().unwrap();
    let (out, cache) = (tmp.path().join("off"), tmp.path().join("cache"));
    let extra = [
        "--limit",
        "1",
        "--set",
        "oracle.perception=true",
        "--set",
        "max_episode_steps=20",
        "--vlm",
        "openai",
        "--vlm-url",
        "http://127.0.0.1:9",
        "--vlm-model",
        "m",
        "--vlm-cache",
        cache.to_str().unwrap(),
        "--vlm-offline",
    ];
    let o = mcnav(&eval_args(&ds, out.to_str().unwrap(), "mcnav", &extra));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let recs = read_records(&out.join("episodes.jsonl")).unwrap();
    let codes: std::collections::BTreeSet<String> =
        recs[0].events.iter().filter(|e| e["event"] == "vlm_error").map(|e| e["code"].as_str().unwrap().to_string()).collect();
    assert_eq!(codes.into_iter().collect::<Vec<_>>(), vec!["cache_miss".to_string()]);
    // The VLM flags are the full agent's: another agent is refused with a message.
    let o = mcnav(&eval_args(&ds, tmp.path().join("x").to_str().unwrap(), "mcnav-base", &["--vlm", "oracle", "--set", "oracle.perception=true"]));
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("need --agent mcnav"), "{}", String::from_utf8_lossy(&o.stderr));
}

/// `mcnav ablate` runs each chosen experiment as an eval run with the paper's switches and thresholds, and writes
/// the table beside the paper's numbers.
#[test]
fn ablate_runs_the_chosen_experiments_and_writes_the_table() {
    let ds = dataset().to_str().unwrap().to_string();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("abl");
    let args = [
        "ablate",
        "--profile",
        "mcnav-on",
        "--episodes",
        &ds,
        "--out",
        out.to_str().unwrap(),
        "--only",
        "t2a,t2f,t3a,t3c",
        "--limit",
        "1",
        "--set",
        "oracle.perception=true",
        "--set",
        "oracle.vlm=true",
        "--set",
        "max_episode_steps=30",
        "--set",
        "sensor.width=160",
        "--set",
        "sensor.height=120",
    ];
    let o = mcnav(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out.join("ablation.md")).unwrap();
    for needle in [
        "## Table 2",
        "## Table 3",
        "| a |",
        "| f |",
        "55.8",
        "61.4",
        "τ_rev=0.5, τ_ree=0.3",
        "54.3",
        "60.1",
        "Upper bound (oracle perception/VLM)",
        "settings differ",
        "SR 95 %",
        "## The paper's orderings at this sample size (1 paired episodes)",
        "| t2f > t2a | +5.6 |",
        "| t3c > t3a | +5.8 |",
    ] {
        assert!(md.contains(needle), "{needle} missing:\n{md}");
    }
    // The orderings among the experiments run (t2f > t2a and t3c > t3a here), tested on the paired episodes.
    let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("ablation.json")).unwrap()).unwrap();
    assert_eq!(json["experiments"].as_array().unwrap().len(), 4);
    let ords = json["orderings"].as_array().unwrap();
    assert_eq!(ords.iter().map(|o| format!("{}>{}", o["better"].as_str().unwrap(), o["worse"].as_str().unwrap())).collect::<Vec<_>>(), ["t2f>t2a", "t3c>t3a"]);
    for o in ords {
        assert!(["holds", "reversed", "equal"].contains(&o["verdict"].as_str().unwrap()), "{o}");
        assert_eq!(o["resolved"], false, "one episode resolves nothing: {o}");
    }
    let cfg = |run: &str| std::fs::read_to_string(out.join(run).join("config.toml")).unwrap();
    let (a, f, t3a) = (cfg("t2a"), cfg("t2f"), cfg("t3a"));
    assert!(a.contains("cmap = false") && a.contains("dc = false"), "{a}");
    assert!(f.contains("cmap = true") && f.contains("dc = true"), "{f}");
    assert!(t3a.contains("tau_rev = 0.5") && t3a.contains("tau_ree = 0.3") && t3a.contains("dc = false") && t3a.contains("mgr = true"), "{t3a}");
    assert!(out.join("t2c/episodes.jsonl").is_file(), "Table 3 row c runs as (and reuses) Table 2 row c");
    assert!(!out.join("t3c").exists());
    let rows = &json["experiments"];
    assert!(rows.as_array().unwrap().iter().all(|r| r["episodes"] == 1), "{rows}");
    // Unknown experiment names are refused.
    let o = mcnav(&["ablate", "--profile", "mcnav-iin", "--episodes", &ds, "--out", out.to_str().unwrap(), "--only", "t9z"]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("unknown experiment"));
}

/// `agent::calibrate` on generated IIN episodes in the bundled flat (three chairs), with each matcher: the goal
/// chair's views are positives, the other chairs' views negatives (labelled by look-alike kind), and the
/// thresholds come out ordered. The keypoint matcher at 2 views an instance; DISK + LightGlue at 1 (seconds a
/// view on a CPU).
#[test]
fn iin_matcher_calibration_on_generated_episodes() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("iin/val");
    let scenes = [SceneEntry { path: Path::new(ROOT).join("scenes/synthetic_flat/synthetic_flat.obj"), scene_id: "synthetic_flat/synthetic_flat.obj".into() }];
    let opts = GenerateOptions { task: TaskKind::Iin, per_scene: 3, seed: 5, categories: vec!["chair".into()], ..Default::default() };
    let ds = generate(&scenes, &opts, Backend::Auto, None, &|_| {}).unwrap();
    ds.save(&out).unwrap();
    // `mcnav calibrate iin-matcher`: the harness labels the pairs from ground truth, the agent's matcher only
    // scores them. A profile file at 320×240 keeps the test short.
    let text = std::fs::read_to_string(Path::new(ROOT).join("bench/profiles/mcnav-iin.toml"))
        .unwrap()
        .replace("width = 640", "width = 320")
        .replace("height = 480", "height = 240");
    let profile = tmp.path().join("iin-small.toml");
    std::fs::write(&profile, text).unwrap();
    for (matcher, views) in [("keypoints", "2"), ("lightglue", "1")] {
        let json = tmp.path().join(format!("calibration-{matcher}.json"));
        let args = [
            "calibrate",
            "iin-matcher",
            "--matcher",
            matcher,
            "--episodes",
            out.to_str().unwrap(),
            "--scenes",
            "scenes",
            "--profile",
            profile.to_str().unwrap(),
            "--views",
            views,
            "-j",
            "2",
            "--json",
            json.to_str().unwrap(),
        ];
        let o = mcnav(&args);
        assert!(o.status.success(), "{matcher}: {}", String::from_utf8_lossy(&o.stderr));
        let c: agent::calibrate::Calibration = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        assert!(c.matcher.starts_with(matcher), "{}", c.matcher);
        assert!(c.positives > 0 && c.negatives > 0, "{matcher}: {} positives, {} negatives", c.positives, c.negatives);
        assert!(c.pairs.iter().all(|p| p.positive == (p.view_instance == p.goal_instance) && p.positive == (p.kind == "same_instance")));
        // The synthetic flat records colours but no furniture models: its look-alikes are of unknown kind.
        assert!(c.pairs.iter().filter(|p| !p.positive).all(|p| p.kind == "unknown"), "{:?}", c.negatives_by_kind);
        assert!(c.pairs.iter().all(|p| (0.5..=3.0).contains(&p.distance_m) && p.coverage >= 0.01 && p.inliers <= p.matches && p.inliers_all <= p.matches_all));
        assert!(c.reject_inliers <= c.accept_inliers && c.fpr_at_accept <= 0.05 && (0.0..=1.0).contains(&c.auc));
    }
}

#[test]
fn the_wall_clock_limit_ends_episodes_as_habitat_does() {
    let ds = dataset().to_str().unwrap().to_string();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    // A limit no step can stay under: every episode ends after its first action, scored where the agent stands.
    let o = mcnav(&eval_args(&ds, out.to_str().unwrap(), "forward", &["--set", "max_episode_seconds=0.000001"]));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let recs = read_records(&out.join("episodes.jsonl")).unwrap();
    assert_eq!(recs.len(), 6);
    for r in &recs {
        assert_eq!(r.outcome, bench::runner::Outcome::TimeLimit, "{}", r.key);
        assert_eq!((r.num_steps, r.actions.len()), (1, 1), "{}", r.key);
        assert!(r.distance_to_goal.is_some_and(|d| d.is_finite()));
    }
    let cfg = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(cfg.contains("max_episode_seconds = 1e-6") || cfg.contains("max_episode_seconds = 0.000001"), "{cfg}");
    assert!(cfg.contains("recast/detour 1.6.0 (baked for the body); motion: navmesh step filter"), "the run records its navmesh: {cfg}");
    let e = mcnav(&eval_args(&ds, tmp.path().join("bad").to_str().unwrap(), "forward", &["--set", "max_episode_seconds=0"]));
    assert!(!e.status.success() && String::from_utf8_lossy(&e.stderr).contains("max_episode_seconds"), "{}", String::from_utf8_lossy(&e.stderr));
}

#[test]
fn the_agents_stop_distance_follows_the_profiles_success_rule() {
    let ds = dataset().to_str().unwrap().to_string();
    let tmp = tempfile::tempdir().unwrap();
    let stop_distance = |name: &str, extra: &[&str]| -> f64 {
        let out = tmp.path().join(name);
        let mut args = vec!["--set", "oracle.perception=true", "--set", "max_episode_steps=2", "--limit", "1"];
        args.extend_from_slice(extra);
        let o = mcnav(&eval_args(&ds, out.to_str().unwrap(), "mcnav-base", &args));
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let recs = read_records(&out.join("episodes.jsonl")).unwrap();
        let reset = recs[0].events.iter().find(|e| e["event"] == "reset").expect("a reset event");
        reset["stop_distance_m"].as_f64().unwrap()
    };
    // mcnav-on: 0.2 m to view points, which lie within 1 m of the object; less the 0.25 m margin.
    assert!((stop_distance("default", &[]) - 0.95).abs() < 1e-6);
    assert!((stop_distance("wider", &["--set", "measures.success_distance=0.5"]) - 1.25).abs() < 1e-6);
    assert!((stop_distance("radius", &["--set", "measures.view_point_radius_m=0.5"]) - 0.45).abs() < 1e-6);
    // (Success measured to the object's position: agent::policy's `stop_distance_follows_the_success_rule`.)
}
