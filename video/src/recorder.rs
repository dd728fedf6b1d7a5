//! The episode video recorder: a [`FrameSink`] that composes each step's panels, encodes them as it goes, and at
//! the end writes `<name>.mp4` and a `<name>.json` sidecar (frame count, hashes of the raw observations and of the
//! encoded stream, timings).

use super::canvas::Canvas;
use super::compose::{strategy_of, Compositor, EpisodeInfo};
use super::encode::{write_mp4, H264Encoder, FPS};
use super::map::HarnessMap;
use api::EpisodeFrame;
use api::TaskKind;
use bench::runner::{EpisodeRecord, FrameSink, SceneWorld, StepFrame};
use bench::task::episode::v3;
use bench::task::{Episode, Profile, TextGoal};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use sim::sensor::SensorSpec;
use std::path::Path;
use std::time::Instant;
use xxhash_rust::xxh3::Xxh3;

/// What `<name>.json` beside a video says.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct VideoSidecar {
    pub key: String,
    pub agent: String,
    pub outcome: String,
    pub num_steps: u32,
    /// `num_steps + 1`: one frame per observation plus the final pose.
    pub frames: u32,
    pub fps: u32,
    pub width: u32,
    pub height: u32,
    pub bytes: u64,
    /// Mean bit rate of the file at 30 fps.
    pub kbit_per_s: f64,
    /// XXH3-128 over every frame's raw observation (size, RGB bytes, depth f32 LE, instance ids u32 LE), in
    /// order (a fast non-cryptographic hash: SHA-256 of 3.3 MB a frame cost 2 ms, this ≈0.2 ms).
    pub raw_frames_xxh3: String,
    /// SHA-256 over the encoded stream (SPS, PPS, every sample). OpenH264 runs single-threaded and is
    /// deterministic, so equal composed frames give an equal stream.
    pub video_stream_sha256: String,
    /// `eval` or `replay`.
    pub source: String,
    pub compose_ms_per_frame: f64,
    pub encode_ms_per_frame: f64,
    pub mux_ms: f64,
}

impl VideoSidecar {
    pub fn read(path: &Path) -> Option<VideoSidecar> {
        serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
    }
}

/// Records one episode.
pub struct EpisodeVideo {
    compositor: Compositor,
    canvas: Canvas,
    map: HarnessMap,
    sensor: SensorSpec,
    info: EpisodeInfo,
    encoder: H264Encoder,
    raw: Xxh3,
    strategy: Option<String>,
    error: Option<String>,
    t_compose: f64,
    t_encode: f64,
    /// Keep composed frames in memory (tests and `replay --frame`).
    pub keep_frames: Option<Vec<u32>>,
    pub kept: Vec<(u32, Canvas)>,
    frames: u32,
}

impl EpisodeVideo {
    /// A recorder for `ep` in `world` (its navmesh frames the harness map).
    pub fn new(world: &mut SceneWorld, ep: &Episode, profile: &Profile, text: Option<&TextGoal>, agent: &str) -> Result<EpisodeVideo, String> {
        let sensor = profile.sensor.clone();
        let compositor = Compositor::new(sensor.width, sensor.height);
        let l = compositor.layout;
        let start = world.sim.world.place_body(&world.sim.body_shape(), ep.start_position()).unwrap_or(ep.start_position());
        let goals: Vec<glam::Vec3> = ep.goals.iter().map(|g| v3(g.position)).collect();
        let views: Vec<glam::Vec3> = ep.goals.iter().flat_map(|g| g.view_points.iter().map(|v| v3(v.agent_state.position))).collect();
        // The truth for the agent's map, in the frame its observations are in (as the runner builds it).
        let frame = EpisodeFrame::new(start, ep.start_yaw());
        let (truth_goals, truth_view_points) = (on_floor_in_frame(&frame, &goals), on_floor_in_frame(&frame, &views));
        let nav = world.sim.navmesh().map_err(|e| e.to_string())?;
        let map = HarnessMap::new(nav, start, &goals, &views, l.map.w.min(l.map.h), l.map.h);
        let categories = world.sim.scene.semantics.instances.iter().map(|i| (i.id, i.category.clone())).collect();
        let goal = match profile.task {
            TaskKind::Tn => text.map(|t| t.description()).unwrap_or_else(|| ep.object_category.clone()),
            TaskKind::Iin => format!("{} (instance {})", ep.object_category, ep.goal_object_id.as_deref().unwrap_or("?")),
            TaskKind::On => ep.object_category.clone(),
        };
        let goal_image = if profile.task == TaskKind::Iin {
            ep.image_goal().and_then(|ig| {
                let [h, w] = ig.image_dimensions;
                world.render_view(&ig.pose(), w, h, ig.hfov as f32).ok()
            })
        } else {
            None
        };
        let info = EpisodeInfo {
            key: ep.key(),
            agent: agent.to_string(),
            task: profile.task.as_str().to_uppercase(),
            goal,
            max_steps: profile.max_episode_steps,
            success_distance: profile.measures.success_distance,
            depth_range: (sensor.min_depth_m, sensor.max_depth_m),
            categories,
            goal_image,
            truth_goals,
            truth_view_points,
        };
        Ok(EpisodeVideo {
            canvas: Canvas::new(l.width, l.height, [0, 0, 0]),
            encoder: H264Encoder::new(l.width, l.height)?,
            compositor,
            map,
            sensor,
            info,
            raw: Xxh3::new(),
            strategy: None,
            error: None,
            t_compose: 0.0,
            t_encode: 0.0,
            keep_frames: None,
            kept: Vec::new(),
            frames: 0,
        })
    }

    pub fn frames(&self) -> u32 {
        self.frames
    }

    /// Write the MP4 and its sidecar (`path` with `.json`). Fails if any frame failed to encode.
    pub fn finish(self, rec: &EpisodeRecord, path: &Path, source: &str) -> Result<VideoSidecar, String> {
        if let Some(e) = self.error {
            return Err(e);
        }
        let n = self.frames.max(1) as f64;
        let stream = self.encoder.finish();
        let t = Instant::now();
        let bytes = write_mp4(path, &stream)?;
        let mux_ms = t.elapsed().as_secs_f64() * 1e3;
        let side = VideoSidecar {
            key: rec.key.clone(),
            agent: rec.agent.clone(),
            outcome: serde_json::to_value(rec.outcome).ok().and_then(|v| v.as_str().map(String::from)).unwrap_or_default(),
            num_steps: rec.num_steps,
            frames: self.frames,
            fps: FPS,
            width: stream.width,
            height: stream.height,
            bytes,
            kbit_per_s: bytes as f64 * 8.0 / 1e3 / (self.frames.max(1) as f64 / FPS as f64),
            raw_frames_xxh3: format!("{:032x}", self.raw.digest128()),
            video_stream_sha256: stream_sha256(&stream),
            source: source.into(),
            compose_ms_per_frame: self.t_compose * 1e3 / n,
            encode_ms_per_frame: self.t_encode * 1e3 / n,
            mux_ms,
        };
        let json = path.with_extension("json");
        std::fs::write(&json, serde_json::to_string_pretty(&side).map_err(|e| e.to_string())?).map_err(|e| format!("{}: {e}", json.display()))?;
        Ok(side)
    }

    /// The raw-frame hash so far, without finishing.
    pub fn raw_hash(&self) -> String {
        format!("{:032x}", self.raw.digest128())
    }
}

/// World points in the episode frame as (x, z), keeping those within 2 m of the start floor's height (the band
/// the harness map keeps): the goals and view points drawn on the agent's map.
pub fn on_floor_in_frame(frame: &EpisodeFrame, world: &[glam::Vec3]) -> Vec<glam::Vec2> {
    world.iter().map(|&p| frame.point(p)).filter(|p| p.y.abs() < 2.0).map(|p| glam::Vec2::new(p.x, p.z)).collect()
}

/// Hash one raw observation (size, RGB, depth f32 LE, instance u32 LE), as the sidecar chains them.
pub fn hash_raw(h: &mut Xxh3, f: &sim::sensor::Frame) {
    h.update(&f.width.to_le_bytes());
    h.update(&f.height.to_le_bytes());
    h.update(&f.rgb);
    h.update(bytemuck::cast_slice::<f32, u8>(&f.depth));
    h.update(bytemuck::cast_slice::<u32, u8>(&f.instance));
}

/// SHA-256 of an encoded stream: SPS, PPS, then each sample.
pub fn stream_sha256(s: &super::encode::EncodedStream) -> String {
    let mut h = Sha256::new();
    h.update(&s.sps);
    h.update(&s.pps);
    for smp in &s.samples {
        h.update(&smp.data);
    }
    hex(h.finalize().as_slice())
}

pub fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

impl FrameSink for EpisodeVideo {
    fn frame(&mut self, f: &StepFrame) {
        if self.error.is_some() {
            return;
        }
        let t = Instant::now();
        hash_raw(&mut self.raw, f.frame);
        if let Some(s) = strategy_of(f.events) {
            self.strategy = Some(s);
        }
        self.map.observe(&f.state, f.frame, &self.sensor);
        self.compositor.compose(&mut self.canvas, f, &self.info, &self.map, self.strategy.as_deref());
        if self.keep_frames.as_ref().is_some_and(|k| k.contains(&self.frames)) {
            self.kept.push((self.frames, self.canvas.clone()));
        }
        let t1 = Instant::now();
        self.t_compose += (t1 - t).as_secs_f64();
        if let Err(e) = self.encoder.encode_rgb(&self.canvas.rgb) {
            self.error = Some(format!("frame {}: {e}", self.frames));
        }
        self.t_encode += t1.elapsed().as_secs_f64();
        self.frames += 1;
    }
}
