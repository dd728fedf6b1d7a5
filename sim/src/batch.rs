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
use crate::render::{render_batch, RenderContext, SceneRenderer};
use crate::scene::Scene;
use crate::sensor::Frame;
use crate::simulator::{anyhow_like, SimConfig, Simulator};
use std::sync::Arc;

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
        Ok(self.envs.iter_mut().zip(actions).map(|(e, a)| a.map(|a| e.step(a))).collect())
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
                    assert_eq!(outcomes[i].map(|o| o.collided), Some(a.step(act).collided), "env {i} step {k}");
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
