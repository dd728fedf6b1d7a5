//! `mcnav bench agent` and `mcnav calibrate iin-matcher`: the agent's own measurements, run through the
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
        let run = EpisodeRun { episode: ep, profile: &profile, text_goal: text, seed: episodes as u64, interrupt: &interrupt, diagnose: true };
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

/// One rendered, labelled pair kept for scoring.
struct OwnedPair {
    episode: usize,
    view: api::RgbImage,
    region: [u32; 4],
    label: Pair,
}

/// `mcnav calibrate iin-matcher`: the harness renders labelled pairs, the agent's matcher (the profile's, or
/// `matcher`) scores them on `jobs` threads (each its own matcher; one episode's pairs on one thread, so its
/// goal image's features are extracted once).
#[allow(clippy::too_many_arguments)]
pub fn calibrate_iin(
    episodes: &Path,
    scenes: &Path,
    profile: &str,
    matcher: Option<agent::config::MatcherKind>,
    views: usize,
    max_fpr: f64,
    max_fnr: f64,
    json: Option<&Path>,
    backend: Backend,
    jobs: usize,
) -> Result<()> {
    let profile = Profile::resolve(profile, &[]).map_err(anyhow::Error::msg)?;
    let mut cfg = crate::agents::agent_config(&profile).map_err(anyhow::Error::msg)?;
    if let Some(k) = matcher {
        cfg.goal.matcher.kind = k;
    }
    let mcfg = cfg.goal.matcher.clone();
    let sim = SimConfig { backend, navmesh_cache: crate::cli_util::navmesh_cache_dir(), ..Default::default() };
    let po = bench::calibration::PairOptions { profile: &profile, views_per_instance: views.max(1), sim };
    let mut goals: Vec<(String, api::RgbImage)> = Vec::new();
    let mut owned: Vec<OwnedPair> = Vec::new();
    let mut visit = |p: &bench::calibration::ViewPair| -> Result<(), String> {
        if goals.last().is_none_or(|(k, _)| k != p.episode) {
            goals.push((p.episode.to_string(), p.goal_image.clone()));
        }
        owned.push(OwnedPair {
            episode: goals.len() - 1,
            view: p.view.clone(),
            region: p.region,
            label: Pair {
                episode: p.episode.to_string(),
                goal_instance: p.goal_instance,
                view_instance: p.view_instance,
                positive: p.positive,
                kind: p.kind.to_string(),
                distance_m: p.distance_m,
                coverage: p.coverage,
                matches: 0,
                inliers: 0,
                matches_all: 0,
                inliers_all: 0,
                colour: 0.0,
                evidence: 0,
            },
        });
        Ok(())
    };
    bench::calibration::iin_view_pairs(episodes, scenes, &po, &mut visit, &|m| eprintln!("{m}")).map_err(anyhow::Error::msg)?;
    let jobs = jobs.max(1).min(goals.len().max(1));
    eprintln!("scoring {} pairs of {} goal images with {} on {jobs} thread(s)", owned.len(), goals.len(), mcfg.kind.as_str());
    let t0 = Instant::now();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let results: Vec<Result<(String, Vec<(usize, Pair)>), String>> = std::thread::scope(|sc| {
        let handles: Vec<_> = (0..jobs)
            .map(|w| {
                let (goals, owned, mcfg, done) = (&goals, &owned, &mcfg, &done);
                sc.spawn(move || -> Result<(String, Vec<(usize, Pair)>), String> {
                    let mut m = agent::perception::matcher::build_matcher(mcfg).map_err(|e| e.0)?;
                    let mut out = Vec::new();
                    for (e, (_, goal)) in goals.iter().enumerate().filter(|(e, _)| e % jobs == w) {
                        let gf = goal_features(m.as_mut(), goal).map_err(|e| e.0)?;
                        for (i, p) in owned.iter().enumerate().filter(|(_, p)| p.episode == e) {
                            let s = score_pair(m.as_mut(), &gf, &p.view, p.region).map_err(|e| e.0)?;
                            let mut label = p.label.clone();
                            (label.matches, label.inliers, label.matches_all, label.inliers_all) = (s.matches, s.inliers, s.matches_all, s.inliers_all);
                            (label.colour, label.evidence) = (s.colour, s.evidence);
                            out.push((i, label));
                            let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                            if n % 20 == 0 {
                                eprintln!("{n}/{} pairs scored ({:.0} s)", owned.len(), t0.elapsed().as_secs_f64());
                            }
                        }
                    }
                    Ok((m.describe(), out))
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap_or_else(|_| Err("a scoring thread panicked".into()))).collect()
    });
    let mut scored: Vec<(usize, Pair)> = Vec::new();
    let mut described = String::new();
    for r in results {
        let (d, mut v) = r.map_err(anyhow::Error::msg)?;
        described = d;
        scored.append(&mut v);
    }
    scored.sort_by_key(|(i, _)| *i);
    let wall = t0.elapsed().as_secs_f64();
    let mut c = summarize(scored.into_iter().map(|(_, p)| p).collect(), &Options { max_fpr, max_fnr });
    c.matcher = described;
    let qs = [0.1, 0.25, 0.5, 0.75, 0.9, 1.0];
    let col = |pos: bool, kind: Option<&str>| -> Vec<usize> {
        c.pairs.iter().filter(|p| p.positive == pos && kind.is_none_or(|k| p.kind == k)).map(|p| p.evidence).collect()
    };
    println!("matcher: {}", c.matcher);
    println!("scoring: {} pairs in {wall:.1} s on {jobs} thread(s) ({:.2} s a pair)", c.pairs.len(), wall * jobs as f64 / c.pairs.len().max(1) as f64);
    println!("evidence                        p10 p25 p50 p75 p90 max");
    println!("positives ({:>4})                {:?}", c.positives, percentiles(&col(true, None), &qs));
    for (k, n) in &c.negatives_by_kind {
        println!("negatives {k:<23} ({n:>4}) {:?}", percentiles(&col(false, Some(k)), &qs));
    }
    println!("evidence AUC {:.3} (distinct {:.3}, identical {:.3})", c.auc, c.auc_distinct, c.auc_identical);
    println!(
        "  in-box inliers alone: AUC {:.3} (distinct {:.3}, identical {:.3}); whole view {:.3}",
        c.auc_inliers, c.auc_inliers_distinct, c.auc_inliers_identical, c.auc_whole_view
    );
    println!("  colour alone: AUC {:.3} (distinct {:.3}, identical {:.3})", c.auc_colour, c.auc_colour_distinct, c.auc_colour_identical);
    for (k, a) in &c.auc_by_kind {
        println!("  AUC vs {k}: {a:.3}");
    }
    println!("accept_inliers={} (evidence; TPR {:.2}, FPR {:.2} at max_fpr {max_fpr})", c.accept_inliers, c.tpr_at_accept, c.fpr_at_accept);
    println!("reject_inliers={} (positives below it: {:.2}, max_fnr {max_fnr})", c.reject_inliers, c.fnr_at_reject);
    let th = cfg.goal.matcher.thresholds();
    println!("current config: accept_inliers={} reject_inliers={}", th.accept_inliers, th.reject_inliers);
    if let Some(p) = json {
        std::fs::write(p, serde_json::to_string_pretty(&c)?).map_err(|e| anyhow!("{}: {e}", p.display()))?;
    }
    Ok(())
}
