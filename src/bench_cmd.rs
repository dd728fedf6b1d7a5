//! `mcnav bench agent` and `mcnav calibrate iin-keypoints`: the agent's own measurements, run through the
//! benchmark layer (the one episode runner; the harness's labelled view pairs), so no ground truth reaches the
//! agent's code.

use agent::calibrate::{goal_features, percentiles, score_pair, summarize, Options, Pair};
use agent::policy::{McnavBase, StepTiming};
use anyhow::{anyhow, Result};
use api::{Action, Agent, AgentError, GoalSpec, Observation, OracleNeeds, OracleView};
use bench::agents::EvalAgent;
use bench::runner::{run_episode, EpisodeRun, SceneWorld};
use bench::task::{resolve_scene, Dataset, Profile};
use sim::render::Backend;
use sim::simulator::SimConfig;
use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// `mcnav-base`, passing through, that copies its per-step stage timings out and times its whole `act`.
struct Timed {
    inner: McnavBase,
    out: Arc<Mutex<Vec<(StepTiming, f64)>>>,
}

impl Agent for Timed {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn oracle_needs(&self) -> OracleNeeds {
        self.inner.oracle_needs()
    }
    fn reset(&mut self, goal: &GoalSpec, goal_oracle: Option<&OracleView>) -> Result<(), AgentError> {
        self.inner.reset(goal, goal_oracle)
    }
    fn act(&mut self, obs: &Observation, oracle: Option<&OracleView>) -> Result<Action, AgentError> {
        let t = Instant::now();
        let a = self.inner.act(obs, oracle)?;
        let whole = t.elapsed().as_secs_f64() * 1e3;
        if let Some(s) = self.inner.timings().last() {
            self.out.lock().unwrap_or_else(|e| e.into_inner()).push((*s, whole));
        }
        Ok(a)
    }
    fn drain_events(&mut self) -> Vec<serde_json::Value> {
        self.inner.drain_events()
    }
}

fn median(v: &mut [f64]) -> f64 {
    api::math::percentile(v, 0.5).unwrap_or(0.0)
}

/// Options of [`bench_agent`].
pub struct AgentBench<'a> {
    pub episodes: &'a Path,
    pub scenes: &'a Path,
    pub profile: &'a str,
    pub steps: u32,
    pub perception: agent::config::PerceptionKind,
    pub backend: Backend,
}

/// Run `mcnav-base` through the episode runner over a dataset's episodes until `steps` agent steps are
/// collected; print the per-stage medians; returns the median core step (map + frontier + plan, ms).
pub fn bench_agent(b: AgentBench) -> Result<f64> {
    let mut overrides = vec![format!("agent.perception.kind=\"{}\"", b.perception.as_str())];
    if b.perception == agent::config::PerceptionKind::Oracle {
        overrides.push("oracle.perception=true".into());
    }
    let profile = Profile::resolve(b.profile, &overrides).map_err(|e| anyhow!(e))?;
    let cfg = crate::agents::agent_config(&profile).map_err(|e| anyhow!(e))?;
    let ds = Dataset::load(b.episodes).map_err(|e| anyhow!("{}: {e}", b.episodes.display()))?;
    let out = Arc::new(Mutex::new(Vec::new()));
    let mut agent = EvalAgent::Policy(Box::new(Timed { inner: McnavBase::new(cfg).map_err(|e| anyhow!(e.0))?, out: out.clone() }));
    let interrupt = AtomicBool::new(false);
    let (mut episodes, mut world): (usize, Option<(String, SceneWorld)>) = (0, None);
    let mut eps = ds.episodes.clone();
    eps.sort_by_key(|e| e.key());
    let started = Instant::now();
    for ep in &eps {
        if out.lock().unwrap_or_else(|e| e.into_inner()).len() >= b.steps as usize {
            break;
        }
        if world.as_ref().is_none_or(|(s, _)| *s != ep.scene_id) {
            let path = resolve_scene(b.scenes, &ep.scene_id).map_err(|e| anyhow!(e))?;
            let scene = sim::scene::load(&path).map_err(|e| anyhow!("{}: {e}", path.display()))?;
            let sc = SimConfig { backend: b.backend, navmesh_cache: crate::cli_util::navmesh_cache_dir(), ..Default::default() };
            world = Some((ep.scene_id.clone(), SceneWorld::new(scene, &profile, sc).map_err(|e| anyhow!(e))?));
        }
        let w = &mut world.as_mut().unwrap().1;
        let text = ep.goal_key().and_then(|k| ds.text_goals.get(&k));
        let run = EpisodeRun { episode: ep, profile: &profile, text_goal: text, seed: episodes as u64, interrupt: &interrupt };
        run_episode(w, &mut agent, &run);
        episodes += 1;
    }
    let wall = started.elapsed().as_secs_f64();
    let samples = out.lock().unwrap_or_else(|e| e.into_inner()).clone();
    let col = |f: &dyn Fn(&(StepTiming, f64)) -> f64| samples.iter().map(f).collect::<Vec<f64>>();
    let mut core = col(&|s| s.0.core_ms());
    println!("episodes: {} ({} episodes run, profile {})", b.episodes.display(), episodes, b.profile);
    println!("perception: {}", b.perception.as_str());
    println!("steps: {} in {wall:.1} s (rendering, physics and measures included in the wall time)", samples.len());
    println!(
        "median_ms: map {:.3}  frontier {:.3}  plan {:.3}  (detect {:.3}, match {:.3}, whole act {:.3})",
        median(&mut col(&|s| s.0.map_ms)),
        median(&mut col(&|s| s.0.frontier_ms)),
        median(&mut col(&|s| s.0.plan_ms)),
        median(&mut col(&|s| s.0.detect_ms)),
        median(&mut col(&|s| s.0.match_ms)),
        median(&mut col(&|s| s.1)),
    );
    let p90 = api::math::percentile(&core, 0.9).unwrap_or(0.0);
    let max = api::math::percentile(&core, 1.0).unwrap_or(0.0);
    let med = median(&mut core);
    println!("core_step_ms: median {med:.3}  p90 {p90:.3}  max {max:.3}");
    println!("step_ms_median={med:.3}");
    Ok(med)
}

/// `mcnav calibrate iin-keypoints`: the harness renders labelled pairs, the agent's keypoint matcher scores them.
#[allow(clippy::too_many_arguments)]
pub fn calibrate_iin(
    episodes: &Path,
    scenes: &Path,
    profile: &str,
    views: usize,
    max_fpr: f64,
    max_fnr: f64,
    json: Option<&Path>,
    backend: Backend,
) -> Result<()> {
    let profile = Profile::resolve(profile, &[]).map_err(anyhow::Error::msg)?;
    let cfg = crate::agents::agent_config(&profile).map_err(anyhow::Error::msg)?;
    let kp = cfg.goal.keypoints.clone();
    let sim = SimConfig { backend, navmesh_cache: crate::cli_util::navmesh_cache_dir(), ..Default::default() };
    let po = bench::calibration::PairOptions { profile: &profile, views_per_instance: views.max(1), sim };
    let mut pairs: Vec<Pair> = Vec::new();
    let mut goal: Option<(String, agent::perception::keypoints::Features)> = None;
    let mut visit = |p: &bench::calibration::ViewPair| -> Result<(), String> {
        if goal.as_ref().is_none_or(|(k, _)| k != p.episode) {
            goal = Some((p.episode.to_string(), goal_features(p.goal_image, &kp)));
        }
        let (matches, inliers) = score_pair(&goal.as_ref().unwrap().1, p.view, p.region, &kp);
        pairs.push(Pair {
            episode: p.episode.to_string(),
            goal_instance: p.goal_instance,
            view_instance: p.view_instance,
            positive: p.positive,
            distance_m: p.distance_m,
            coverage: p.coverage,
            matches,
            inliers,
        });
        Ok(())
    };
    bench::calibration::iin_view_pairs(episodes, scenes, &po, &mut visit, &|m| eprintln!("{m}")).map_err(anyhow::Error::msg)?;
    let c = summarize(pairs, &Options { keypoints: kp, max_fpr, max_fnr });
    let qs = [0.1, 0.25, 0.5, 0.75, 0.9, 1.0];
    let pos: Vec<usize> = c.pairs.iter().filter(|p| p.positive).map(|p| p.inliers).collect();
    let neg: Vec<usize> = c.pairs.iter().filter(|p| !p.positive).map(|p| p.inliers).collect();
    println!("inliers            p10 p25 p50 p75 p90 max");
    println!("positives ({:>4})  {:?}", c.positives, percentiles(&pos, &qs));
    println!("negatives ({:>4})  {:?}", c.negatives, percentiles(&neg, &qs));
    println!("AUC {:.3}", c.auc);
    println!("accept_inliers={} (TPR {:.2}, FPR {:.2} at max_fpr {max_fpr})", c.accept_inliers, c.tpr_at_accept, c.fpr_at_accept);
    println!("reject_inliers={} (positives below it: {:.2}, max_fnr {max_fnr})", c.reject_inliers, c.fnr_at_reject);
    println!("current config: accept_inliers={} reject_inliers={}", cfg.goal.keypoints.accept_inliers, cfg.goal.keypoints.reject_inliers);
    if let Some(p) = json {
        std::fs::write(p, serde_json::to_string_pretty(&c)?)?;
    }
    Ok(())
}
