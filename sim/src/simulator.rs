//! The simulator: one scene with its renderer, collision world, navmesh and one body.

use crate::body::{Action, BodySpec, BodyState, Motion, StepOutcome};
use crate::nav::{NavMesh, NavMeshSettings, NavmeshConfig, NavmeshOrigin, PathFinder, RecastSettings};
use crate::physics::{BodyShape, CollisionWorld};
use crate::render::{Backend, RenderContext, SceneRenderer, SensorTarget};
use crate::scene::Scene;
use crate::sensor::{Frame, Pose, SensorSpec};
use glam::Vec3;
use std::path::PathBuf;
use std::sync::Arc;

/// What a simulator is built from.
#[derive(Clone, Debug, Default)]
pub struct SimConfig {
    pub sensor: SensorSpec,
    pub body: BodySpec,
    pub backend: Backend,
    /// Where baked navmeshes are cached (`None`: no cache).
    pub navmesh_cache: Option<PathBuf>,
    /// Which Detour navmesh the body moves and is measured on.
    pub navmesh: NavmeshConfig,
}

impl SimConfig {
    /// Recast bake settings for this body (habitat-sim's `NavMeshSettings` with the body's agent fields).
    pub fn recast_settings(&self) -> RecastSettings {
        self.navmesh.for_body(self.body.radius_m, self.body.height_m, self.body.max_climb_m)
    }

    /// Settings of the voxel heightfield (the harness map, episode generation and the privileged follower's
    /// distance fields) for this body.
    pub fn navmesh_settings(&self) -> NavMeshSettings {
        NavMeshSettings {
            agent_radius_m: self.body.radius_m,
            agent_height_m: self.body.height_m,
            agent_max_climb_m: self.body.max_climb_m,
            ..NavMeshSettings::default()
        }
    }
}

/// Scene + renderer + collision + navmesh + body state. The scene, the device and the scene's GPU copy are
/// shared (`Arc`) so that the environments of a [`crate::batch::BatchSimulator`] can use one of each.
pub struct Simulator {
    pub scene: Arc<Scene>,
    pub config: SimConfig,
    pub ctx: Arc<RenderContext>,
    pub renderer: Arc<SceneRenderer>,
    pub target: SensorTarget,
    pub world: CollisionWorld,
    pub state: BodyState,
    navmesh: Option<NavMesh>,
    pathfinder: Option<(Arc<PathFinder>, NavmeshOrigin)>,
    frame: Frame,
    /// When set, observations are rendered in batches with other threads' simulators on the same device.
    batcher: Option<Arc<crate::batch::RenderBatcher>>,
}

impl Simulator {
    /// A simulator with its own device (`config.backend`) and its own upload of `scene`.
    pub fn new(scene: Scene, config: SimConfig) -> anyhow_like::Result<Simulator> {
        let ctx = Arc::new(RenderContext::new(config.backend)?);
        Simulator::on_device(Arc::new(scene), config, ctx, None)
    }

    /// A simulator on an existing device, drawing with `renderer` when given (which must be `scene` uploaded
    /// to `ctx`'s device), otherwise uploading `scene` itself. `config.backend` is not used.
    pub fn on_device(scene: Arc<Scene>, config: SimConfig, ctx: Arc<RenderContext>, renderer: Option<Arc<SceneRenderer>>) -> anyhow_like::Result<Simulator> {
        config.sensor.validate().map_err(anyhow_like::msg)?;
        let renderer = match renderer {
            Some(r) => r,
            None => Arc::new(SceneRenderer::new(&ctx, &scene)?),
        };
        let target = SensorTarget::new(&ctx, &config.sensor)?;
        let world = CollisionWorld::new(&scene)?;
        Ok(Simulator {
            scene,
            config,
            ctx,
            renderer,
            target,
            world,
            state: BodyState::default(),
            navmesh: None,
            pathfinder: None,
            frame: Frame::default(),
            batcher: None,
        })
    }

    /// The renderer's settings (culling, shading), when this simulator is the only one drawing with it.
    pub fn renderer_mut(&mut self) -> Option<&mut SceneRenderer> {
        Arc::get_mut(&mut self.renderer)
    }

    /// Read the instance ids back with each observation (the default) or not (see
    /// [`SensorTarget::set_read_ids`]).
    pub fn set_read_ids(&mut self, on: bool) {
        self.target.set_read_ids(on);
    }

    /// The Detour navmesh (habitat-sim's `PathFinder`) for this body, read or baked on first use per
    /// `config.navmesh`: geodesic measures and [`Motion::Navmesh`] use it.
    pub fn pathfinder(&mut self) -> anyhow_like::Result<Arc<PathFinder>> {
        self.ensure_pathfinder()?;
        Ok(self.pathfinder.as_ref().unwrap().0.clone())
    }

    /// Where [`pathfinder`](Self::pathfinder)'s navmesh came from, once it is loaded.
    pub fn pathfinder_origin(&self) -> Option<&NavmeshOrigin> {
        self.pathfinder.as_ref().map(|p| &p.1)
    }

    fn ensure_pathfinder(&mut self) -> anyhow_like::Result<()> {
        if self.pathfinder.is_none() {
            let settings = self.config.recast_settings();
            let pf = PathFinder::for_scene(&self.scene, &self.config.navmesh, &settings, self.config.navmesh_cache.as_deref()).map_err(anyhow_like::msg)?;
            self.pathfinder = Some((Arc::new(pf.0), pf.1));
        }
        Ok(())
    }

    /// The voxel heightfield for this body, baked (or loaded from the cache) on first use.
    pub fn navmesh(&mut self) -> anyhow_like::Result<&NavMesh> {
        if self.navmesh.is_none() {
            let nm = NavMesh::for_scene(&self.scene, &self.config.navmesh_settings(), self.config.navmesh_cache.as_deref()).map_err(anyhow_like::msg)?;
            self.navmesh = Some(nm);
        }
        Ok(self.navmesh.as_ref().unwrap())
    }

    pub fn body_shape(&self) -> BodyShape {
        self.config.body.shape()
    }

    /// Place the body with a heading (pitch resets to level). With [`Motion::Navmesh`] the position is used as
    /// given (habitat-sim's `set_state`); with [`Motion::Physics`] it is put on the floor below it and pushed out
    /// of walls when possible, otherwise used as given.
    pub fn set_state(&mut self, position: Vec3, yaw_rad: f32) {
        let placed = match self.config.body.motion {
            Motion::Navmesh => position,
            Motion::Physics => self.world.place_body(&self.body_shape(), position).unwrap_or(position),
        };
        self.state = BodyState { position: placed, yaw_rad, pitch_rad: 0.0 };
    }

    /// Render a frame from any world camera pose with its own size and field of view (e.g. an IIN goal image),
    /// leaving the body and its sensor untouched.
    pub fn render_view(&self, pose: &Pose, width: u32, height: u32, hfov_deg: f32) -> Result<Frame, String> {
        let spec = SensorSpec { width, height, hfov_deg, ..SensorSpec::default() };
        let mut target = SensorTarget::new(&self.ctx, &spec).map_err(|e| e.to_string())?;
        self.renderer.render(&self.ctx, &mut target, pose).map_err(|e| e.to_string())
    }

    pub fn camera_pose(&self) -> Pose {
        self.state.camera_pose(&self.config.sensor)
    }

    /// Apply one action with collision (`config.body.motion`). With the navmesh, a navmesh that cannot be read
    /// or baked is an error.
    pub fn step(&mut self, action: Action) -> anyhow_like::Result<StepOutcome> {
        match self.config.body.motion {
            Motion::Physics => Ok(self.state.step(action, &self.config.body, &self.world)),
            Motion::Navmesh => {
                self.ensure_pathfinder()?;
                let pf = &self.pathfinder.as_ref().unwrap().0;
                Ok(self.state.step_on_navmesh(action, &self.config.body, pf))
            }
        }
    }

    /// Render the current view (RGB, planar depth, instance ids). The frame is reused between calls.
    pub fn observe(&mut self) -> anyhow_like::Result<&Frame> {
        let pose = self.camera_pose();
        match &self.batcher {
            Some(b) => b.render(&self.renderer, &mut self.target, &pose, &mut self.frame)?,
            None => self.renderer.render_into(&self.ctx, &mut self.target, &pose, &mut self.frame)?,
        }
        Ok(&self.frame)
    }

    /// Render [`observe`](Self::observe)'s views through `batcher` (whose device this simulator must be on:
    /// build it with [`on_device`](Self::on_device) and the batcher's context), or alone again with `None`.
    pub fn attach_batcher(&mut self, batcher: Option<Arc<crate::batch::RenderBatcher>>) -> Result<(), String> {
        if let Some(b) = &batcher {
            if !Arc::ptr_eq(b.context(), &self.ctx) {
                return Err("the batcher renders on another device than this simulator's".into());
            }
        }
        self.batcher = batcher;
        Ok(())
    }

    /// The last frame [`observe`](Self::observe) (or a batch) rendered.
    pub fn frame(&self) -> &Frame {
        &self.frame
    }

    /// This simulator's part of a batched render: its renderer, target, camera and frame.
    pub(crate) fn batch_job(&mut self) -> crate::render::BatchJob<'_> {
        let camera = self.camera_pose();
        crate::render::BatchJob { renderer: &self.renderer, target: &mut self.target, camera, frame: &mut self.frame }
    }
}

/// A minimal boxed error for the simulator's mixed error sources.
pub mod anyhow_like {
    pub type Error = Box<dyn std::error::Error + Send + Sync>;
    pub type Result<T> = std::result::Result<T, Error>;
    pub fn msg(s: String) -> Error {
        s.into()
    }
}
