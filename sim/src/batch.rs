//! Batched environments: N simulators on one device, stepped together and rendered in one GPU submission.
//!
//! habitat-sim fills a GPU by rendering many environments per submission (its batch renderer); one environment
//! per process leaves the device idle between small draws and readbacks. A [`BatchSimulator`] holds its
//! environments on one [`RenderContext`]; environments that load the same scene share its GPU upload (one
//! [`SceneRenderer`]) and its CPU copy. [`BatchSimulator::step`] applies one action per environment,
//! [`BatchSimulator::observe`] records every environment's render pass into one command buffer, submits it
//! once, waits once and reads every frame back. Each frame equals what that environment's own
//! [`Simulator::observe`] gives (tested).

use crate::body::{Action, StepOutcome};
use crate::render::{render_batch, BatchJob, RenderContext, RenderError, SceneRenderer, SensorTarget};
use crate::scene::Scene;
use crate::sensor::{Frame, Pose};
use crate::simulator::{anyhow_like, SimConfig, Simulator};
use std::collections::BTreeMap;
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

/// N environments on one device.
pub struct BatchSimulator {
    ctx: Arc<RenderContext>,
    /// The environments, in the order they were given; each keeps its own body, collision world and sensor.
    pub envs: Vec<Simulator>,
}

impl BatchSimulator {
    /// One environment per `(scene, config)` on a device of `backend`. Entries whose scene is the same `Arc`
    /// share one GPU upload of it. Every config's sensor is validated; their `backend` fields are not used.
    pub fn new(backend: crate::render::Backend, envs: &[(Arc<Scene>, SimConfig)]) -> anyhow_like::Result<BatchSimulator> {
        let ctx = Arc::new(RenderContext::new(backend)?);
        BatchSimulator::on_device(ctx, envs)
    }

    /// [`new`](Self::new) on an existing device.
    pub fn on_device(ctx: Arc<RenderContext>, envs: &[(Arc<Scene>, SimConfig)]) -> anyhow_like::Result<BatchSimulator> {
        let mut uploads: Vec<(Arc<Scene>, Arc<SceneRenderer>)> = Vec::new();
        let mut sims = Vec::with_capacity(envs.len());
        for (scene, config) in envs {
            let shared = uploads.iter().find(|(s, _)| Arc::ptr_eq(s, scene)).map(|(_, r)| r.clone());
            let sim = Simulator::on_device(scene.clone(), config.clone(), ctx.clone(), shared.clone())?;
            if shared.is_none() {
                uploads.push((scene.clone(), sim.renderer.clone()));
            }
            sims.push(sim);
        }
        Ok(BatchSimulator { ctx, envs: sims })
    }

    pub fn len(&self) -> usize {
        self.envs.len()
    }
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }
    pub fn context(&self) -> &RenderContext {
        &self.ctx
    }
    /// How many scene uploads the environments share between them (≤ the number of environments).
    pub fn uploads(&self) -> usize {
        let mut seen: Vec<*const SceneRenderer> = self.envs.iter().map(|e| Arc::as_ptr(&e.renderer)).collect();
        seen.sort();
        seen.dedup();
        seen.len()
    }

    /// Apply `actions[i]` to environment `i` (collision as in [`Simulator::step`]); `None` leaves it in place.
    /// Fails when the number of actions is not the number of environments.
    pub fn step(&mut self, actions: &[Option<Action>]) -> Result<Vec<Option<StepOutcome>>, String> {
        if actions.len() != self.envs.len() {
            return Err(format!("{} actions for {} environments", actions.len(), self.envs.len()));
        }
        self.envs.iter_mut().zip(actions).map(|(e, a)| a.map(|a| e.step(a).map_err(|e| e.to_string())).transpose()).collect()
    }

    /// [`Simulator::set_read_ids`] for every environment.
    pub fn set_read_ids_all(&mut self, on: bool) {
        self.envs.iter_mut().for_each(|e| e.set_read_ids(on));
    }

    /// Render every environment's current view in one submission and read them all back.
    pub fn observe(&mut self) -> anyhow_like::Result<Vec<&Frame>> {
        let mut jobs: Vec<_> = self.envs.iter_mut().map(|e| e.batch_job()).collect();
        render_batch(&self.ctx, &mut jobs)?;
        drop(jobs);
        Ok(self.envs.iter().map(|e| e.frame()).collect())
    }
}

// --- Batching across threads -------------------------------------------------------------------------------

/// Gathers the renders of simulators that run on **different threads** (the workers of `eval -j N`) into one
/// submission: each [`Simulator::observe`] of a simulator attached with [`Simulator::attach_batcher`] queues its
/// view and waits; when every member has a view queued (or a member has waited `max_wait`), the waiting thread
/// that completes the batch renders them all with [`render_batch`] and wakes the others. Frames are what each
/// simulator renders alone (tested); only when they are rendered changes. Members join with
/// [`RenderBatcher::join`] and leave with [`RenderBatcher::leave`] (a worker that ran out of work), so a batch
/// never waits for a thread that will not render again.
pub struct RenderBatcher {
    ctx: Arc<RenderContext>,
    max_wait: Duration,
    state: Mutex<BatcherState>,
    done: Condvar,
}

#[derive(Default)]
struct BatcherState {
    members: usize,
    next_ticket: u64,
    pending: Vec<QueuedJob>,
    finished: BTreeMap<u64, Result<(), String>>,
    /// Submissions and the views they held, for reports and tests.
    batches: u64,
    views: u64,
}

/// A queued view: pointers to the caller's renderer, target and frame, which the caller keeps borrowed (it waits
/// in [`RenderBatcher::render`]) until the job is finished.
struct QueuedJob {
    ticket: u64,
    renderer: *const SceneRenderer,
    target: *mut SensorTarget,
    frame: *mut Frame,
    camera: Pose,
}

// SAFETY: the pointers come from references that the submitting thread holds, blocked in `render`, until the
// job's result is in `finished`; only the one thread rendering the batch dereferences them meanwhile. The
// pointees are wgpu handles and plain vectors, which are Send and Sync.
unsafe impl Send for QueuedJob {}

impl RenderBatcher {
    pub fn new(ctx: Arc<RenderContext>, max_wait: Duration) -> Arc<RenderBatcher> {
        Arc::new(RenderBatcher { ctx, max_wait, state: Mutex::new(BatcherState::default()), done: Condvar::new() })
    }
    pub fn context(&self) -> &Arc<RenderContext> {
        &self.ctx
    }
    pub fn join(&self) {
        self.lock().members += 1;
    }
    /// A member stops rendering: batches no longer wait for it.
    pub fn leave(&self) {
        let mut s = self.lock();
        s.members = s.members.saturating_sub(1);
        drop(s);
        self.done.notify_all();
    }
    /// `(submissions, views)` rendered so far.
    pub fn counts(&self) -> (u64, u64) {
        let s = self.lock();
        (s.batches, s.views)
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, BatcherState> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Queue one view and wait until it is rendered into `frame` (in a batch with the other members' views).
    pub fn render(&self, renderer: &SceneRenderer, target: &mut SensorTarget, camera: &Pose, frame: &mut Frame) -> Result<(), RenderError> {
        let mut s = self.lock();
        let ticket = s.next_ticket;
        s.next_ticket += 1;
        s.pending.push(QueuedJob { ticket, renderer, target, frame, camera: *camera });
        let mut waited = false;
        loop {
            if let Some(r) = s.finished.remove(&ticket) {
                return r.map_err(RenderError::Readback);
            }
            let mine_pending = s.pending.iter().any(|j| j.ticket == ticket);
            if mine_pending && (waited || s.pending.len() >= s.members.max(1)) {
                let jobs = std::mem::take(&mut s.pending);
                drop(s);
                let result = self.render_jobs(&jobs);
                s = self.lock();
                s.batches += 1;
                s.views += jobs.len() as u64;
                for j in &jobs {
                    s.finished.insert(j.ticket, result.clone());
                }
                self.done.notify_all();
                continue;
            }
            let (g, timeout) = self.done.wait_timeout(s, self.max_wait).unwrap_or_else(|e| e.into_inner());
            s = g;
            waited = timeout.timed_out();
        }
    }

    fn render_jobs(&self, jobs: &[QueuedJob]) -> Result<(), String> {
        // SAFETY: see `QueuedJob`; every job's owner is blocked in `render` until its result is published.
        let mut batch: Vec<BatchJob<'_>> =
            jobs.iter().map(|j| unsafe { BatchJob { renderer: &*j.renderer, target: &mut *j.target, camera: j.camera, frame: &mut *j.frame } }).collect();
        match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| render_batch(&self.ctx, &mut batch))) {
            Ok(r) => r.map_err(|e| e.to_string()),
            Err(_) => Err("the batched render panicked".into()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::Backend;
    use crate::sensor::SensorSpec;
    use glam::Vec3;

    fn home(name: &str) -> Arc<Scene> {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../scenes/{name}/{name}.glb"));
        Arc::new(crate::scene::load(&p).expect("bundled home"))
    }

    fn config() -> SimConfig {
        SimConfig { sensor: SensorSpec { width: 160, height: 120, hfov_deg: 79.0, ..Default::default() }, ..Default::default() }
    }

    /// A point a third of the way into the scene's bounds, shifted per environment.
    fn start(scene: &Scene, i: usize) -> Vec3 {
        let b = scene.bounds();
        let t = 0.3 + 0.15 * i as f32;
        Vec3::new(b.min.x + (b.max.x - b.min.x) * t, b.min.y + 0.1, b.min.z + (b.max.z - b.min.z) * (1.0 - t))
    }

    /// Three environments (two in one home, sharing its upload, one in another) rendered in one submission give
    /// every environment the frame its own simulator renders, ids on or off.
    #[test]
    fn batched_frames_equal_separate_frames() {
        let (studio, flat) = (home("Studio"), home("2BedroomApartment"));
        let envs = vec![(studio.clone(), config()), (flat.clone(), config()), (studio.clone(), config())];
        let mut batch = BatchSimulator::new(Backend::Auto, &envs).expect("batch");
        assert_eq!((batch.len(), batch.uploads()), (3, 2));
        let mut alone: Vec<Simulator> = envs.iter().map(|(s, c)| Simulator::new((**s).clone(), c.clone()).expect("simulator")).collect();
        for (i, (b, a)) in batch.envs.iter_mut().zip(&mut alone).enumerate() {
            let p = start(&b.scene, i);
            b.set_state(p, 0.4 * i as f32);
            a.set_state(p, 0.4 * i as f32);
        }
        let actions = [Action::MoveForward, Action::TurnLeft, Action::MoveForward, Action::TurnRight];
        for (k, ids) in [(0usize, true), (1, true), (2, false), (3, false)] {
            batch.set_read_ids_all(ids);
            let step: Vec<Option<Action>> = (0..3).map(|i| (i != 1 || k != 0).then_some(actions[(k + i) % 4])).collect();
            let outcomes = batch.step(&step).expect("one action per environment");
            for (i, a) in alone.iter_mut().enumerate() {
                if let Some(act) = step[i] {
                    assert_eq!(outcomes[i].map(|o| o.collided), Some(a.step(act).unwrap().collided), "env {i} step {k}");
                } else {
                    assert!(outcomes[i].is_none());
                }
                a.set_read_ids(ids);
            }
            let frames: Vec<Frame> = batch.observe().expect("batch render").into_iter().cloned().collect();
            assert_ne!(frames[0].rgb, frames[2].rgb, "two poses in one home see different things");
            assert!(frames.iter().all(|f| f.depth.iter().filter(|&&d| d > 0.0).count() * 2 > f.depth.len()), "views inside the homes");
            for (i, a) in alone.iter_mut().enumerate() {
                let f = a.observe().expect("render");
                assert_eq!(&frames[i], f, "env {i} step {k} (ids {ids})");
                assert_eq!(f.instance.is_empty(), !ids);
                assert_eq!(f.rgb.len(), 160 * 120 * 3);
            }
        }
        assert!(batch.step(&[None]).is_err(), "one action for three environments");
    }
}

#[cfg(test)]
mod batcher_tests {
    use super::*;
    use crate::render::Backend;
    use crate::sensor::SensorSpec;

    /// Two threads' simulators (two homes) on one device, their views gathered into shared submissions: every
    /// frame equals the one an unbatched simulator renders, and the views went two to a submission.
    #[test]
    fn threads_share_submissions_and_frames_are_unchanged() {
        let ctx = Arc::new(RenderContext::new(Backend::Auto).expect("renderer"));
        let batcher = RenderBatcher::new(ctx.clone(), Duration::from_secs(2));
        let config = SimConfig { sensor: SensorSpec { width: 128, height: 96, ..Default::default() }, ..Default::default() };
        let homes = ["Studio", "3BedroomApartment"];
        let steps = 6;
        let frames: Vec<Vec<Frame>> = std::thread::scope(|s| {
            let handles: Vec<_> = homes
                .iter()
                .map(|name| {
                    let (ctx, batcher, config) = (ctx.clone(), batcher.clone(), config.clone());
                    batcher.join();
                    s.spawn(move || {
                        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../scenes/{name}/{name}.glb"));
                        let scene = Arc::new(crate::scene::load(&p).expect("bundled home"));
                        let mut sim = Simulator::on_device(scene, config, ctx, None).expect("simulator");
                        sim.attach_batcher(Some(batcher.clone())).expect("same device");
                        let b = sim.scene.bounds();
                        sim.set_state((b.min + b.max) * 0.5, 0.0);
                        let mut out = Vec::new();
                        for k in 0..steps {
                            sim.step(if k % 2 == 0 { Action::TurnLeft } else { Action::MoveForward }).unwrap();
                            out.push(sim.observe().expect("batched render").clone());
                        }
                        batcher.leave();
                        // The same walk, unbatched.
                        sim.attach_batcher(None).unwrap();
                        sim.set_state((b.min + b.max) * 0.5, 0.0);
                        for (k, f) in out.iter().enumerate() {
                            sim.step(if k % 2 == 0 { Action::TurnLeft } else { Action::MoveForward }).unwrap();
                            assert_eq!(sim.observe().expect("render"), f, "{name} step {k}");
                        }
                        out
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().expect("worker")).collect()
        });
        assert_eq!(frames.len(), 2);
        let (batches, views) = batcher.counts();
        assert_eq!(views, 2 * steps as u64);
        assert!(batches <= steps as u64 + 1, "{views} views in {batches} submissions");
        let other = Arc::new(RenderContext::new(Backend::Auto).expect("renderer"));
        let scene = Arc::new(crate::scene::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/Studio/Studio.glb")).unwrap());
        let mut sim = Simulator::on_device(scene, config, other, None).unwrap();
        assert!(sim.attach_batcher(Some(batcher)).is_err(), "a batcher on another device is refused");
    }
}
