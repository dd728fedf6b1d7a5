//! `mcnav`: command-line parsing and dispatch over the `sim`, `bench`, `video` and `agent` crates.

mod ablate_cmd;
mod agents;
mod bench_cmd;
mod bench_navmesh;
mod bench_perception;
mod bench_sim;
mod cli_util;
mod cluster;
mod eval_cmd;
mod scenes_cmd;
mod video_cmd;
mod vlm_cmd;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use cli_util::{finite_f32, parse_vec3, write_frame_pngs};
use glam::Vec3;
use sim::render::Backend;
use sim::scene;
use sim::sensor::SensorSpec;
use sim::simulator::{SimConfig, Simulator};
use std::path::PathBuf;
use std::time::Instant;

#[derive(Parser)]
#[command(name = "mcnav", version, about = "Simulator-in-the-loop evaluation harness for zero-shot goal navigation")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

/// Camera and renderer options shared by the commands that render.
#[derive(clap::Args, Clone)]
struct RenderOpts {
    /// wgpu backend: vulkan (lavapipe on CPU machines), gl (llvmpipe) or auto.
    #[arg(long, default_value = "auto")]
    backend: Backend,
    #[arg(long, default_value_t = 640)]
    width: u32,
    #[arg(long, default_value_t = 480)]
    height: u32,
    /// Horizontal field of view in degrees.
    #[arg(long, default_value_t = 79.0, value_parser = finite_f32, allow_hyphen_values = true)]
    hfov_deg: f32,
    /// Camera height above the body's floor contact point (metres).
    #[arg(long, default_value_t = 0.88, value_parser = finite_f32, allow_hyphen_values = true)]
    camera_height_m: f32,
    /// Robot description: body radius/height from its collision geometry, camera from `--camera-link`.
    #[arg(long)]
    body: Option<PathBuf>,
    /// URDF link holding the camera (with `--body`).
    #[arg(long, default_value = "camera_link")]
    camera_link: String,
}

impl RenderOpts {
    fn sim_config(&self) -> Result<SimConfig> {
        let mut cfg = SimConfig { backend: self.backend, ..Default::default() };
        cfg.sensor =
            SensorSpec { width: self.width, height: self.height, hfov_deg: self.hfov_deg, position: [0.0, self.camera_height_m, 0.0], ..SensorSpec::default() };
        if let Some(urdf) = &self.body {
            let (body, cam_pos, _pitch) = sim::body::BodySpec::from_urdf(urdf, &self.camera_link)?;
            cfg.body = body;
            cfg.sensor.position = cam_pos;
        }
        cfg.sensor.validate().map_err(anyhow::Error::msg)?;
        cfg.navmesh_cache = cli_util::navmesh_cache_dir();
        Ok(cfg)
    }
}

#[derive(Subcommand)]
enum Cmd {
    /// Render one RGB-D + instance observation to DIR/{rgb.png, depth.png, semantic.png, pose.json}.
    Render {
        #[arg(long)]
        scene: PathBuf,
        /// Body position (floor contact point) X,Y,Z in metres; the camera sits `--camera-height-m` above it.
        #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
        position: Vec3,
        /// Heading in degrees, counter-clockwise from −Z seen from above.
        #[arg(long, default_value_t = 0.0, allow_hyphen_values = true, value_parser = finite_f32)]
        yaw_deg: f32,
        /// Camera tilt in degrees (positive looks up).
        #[arg(long, default_value_t = 0.0, allow_hyphen_values = true, value_parser = finite_f32)]
        pitch_deg: f32,
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        render: RenderOpts,
    },
    /// Scene facts.
    Scene {
        #[command(subcommand)]
        cmd: SceneCmd,
    },
    /// Scene-set tools.
    Scenes {
        #[command(subcommand)]
        cmd: ScenesCmd,
    },
    /// Geodesic distance in metres on the Detour navmesh (as `eval` measures it), or `inf`.
    Geodesic {
        #[arg(long)]
        scene: PathBuf,
        #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
        from: Vec3,
        /// Target X,Y,Z; repeat `--to` for several: the distance to the nearest.
        #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true, required = true)]
        to: Vec<Vec3>,
        #[arg(long, default_value_t = 0.18, value_parser = finite_f32)]
        radius_m: f32,
        #[arg(long, default_value_t = 0.88, value_parser = finite_f32)]
        height_m: f32,
        /// Also print the path's waypoints.
        #[arg(long)]
        path: bool,
        /// Use this habitat-sim `.navmesh` file instead of baking one for the body.
        #[arg(long)]
        navmesh: Option<PathBuf>,
        /// Write the navmesh used to this `.navmesh` file (habitat-sim's layout).
        #[arg(long)]
        save_navmesh: Option<PathBuf>,
    },
    /// Evaluate an agent on a dataset under a profile; writes results/RUN/ (resumable).
    Eval(eval_cmd::EvalArgs),
    /// The paper's ablations (Table 2 rows a–f, Table 3 threshold pairs) with the full agent: one eval run per
    /// experiment in OUT/<exp>/, then OUT/ablation.md beside the paper's numbers.
    Ablate(ablate_cmd::AblateArgs),
    /// Calibrate agent thresholds on a dataset.
    Calibrate {
        #[command(subcommand)]
        cmd: CalibrateCmd,
    },
    /// Combine shard runs (`--shard I/N`) into one run; refuses mismatched configs, and an incomplete set
    /// (a shard or episode missing, named) unless --partial.
    Merge {
        runs: Vec<PathBuf>,
        #[arg(long)]
        out: PathBuf,
        /// Merge even if shards or episodes are missing (the summary says how many).
        #[arg(long)]
        partial: bool,
    },
    /// Compare two runs on the episodes both recorded: SR with McNemar's exact test, SPL and SoftSPL by the
    /// paired difference with a bootstrap 95 % interval.
    Compare {
        a: PathBuf,
        b: PathBuf,
        /// Print JSON instead of Markdown.
        #[arg(long)]
        json: bool,
    },
    /// Run an evaluation as scheduler jobs.
    Submit {
        #[command(subcommand)]
        cmd: SubmitCmd,
    },
    /// List the bundled evaluation profiles.
    Profiles,
    /// Episode datasets.
    Episodes {
        #[command(subcommand)]
        cmd: EpisodesCmd,
    },
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        cmd: BenchCmd,
    },
    /// Regenerate an episode's video from its recorded actions (no agent, no VLM); checks the frames against the run's.
    Replay(video_cmd::ReplayArgs),
    /// PNG plots of a run (SR/SPL per category, success vs start distance, outcomes) into RUN/plots/, linked from summary.md.
    Report { run: PathBuf },
    /// VLM tools (`vlm check`: one call of each prompt type to an OpenAI-compatible server).
    Vlm {
        #[command(subcommand)]
        cmd: vlm_cmd::VlmCmd,
    },
}

#[derive(Subcommand)]
enum SceneCmd {
    /// Triangles, bounds, instances per category, navigable area.
    Info {
        path: PathBuf,
        #[arg(long, default_value_t = 0.18, value_parser = finite_f32)]
        radius_m: f32,
        #[arg(long, default_value_t = 0.88, value_parser = finite_f32)]
        height_m: f32,
    },
}

#[derive(Subcommand)]
enum ScenesCmd {
    /// Write the procedurally furnished two-room flat (OBJ + MTL + semantic JSON).
    Synth {
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = 70_000)]
        triangles: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Convert a Sweet Home 3D home to OUT/NAME.glb + NAME.semantic.json + NAME.sh3d.json (provenance, cameras, rooms).
    ///
    /// INPUT: PATH.sh3d, PATH/Home.xml, jar:JAR!/ENTRY (a Home.xml or .sh3d inside a jar), or example:NAME for
    /// an example home of the Sweet Home 3D jar (e.g. example:Studio).
    ImportSh3d {
        input: String,
        #[arg(long)]
        out: PathBuf,
        /// Scene name (file stem); default: OUT's folder name.
        #[arg(long)]
        name: Option<String>,
        /// Sweet Home 3D's jar, for classpath models and default OBJ materials.
        #[arg(long, default_value = sim::authoring::sh3d::DEFAULT_SH3D_JAR)]
        sh3d_jar: PathBuf,
        /// Keep doors closed as modelled (by default doors and floor-level windows are opened).
        #[arg(long)]
        closed_doors: bool,
        /// Import one level (name or id) of a multi-level home, e.g. `--level "2nd floor"`.
        #[arg(long)]
        level: Option<String>,
        /// Replace the scene files already in --out (otherwise an existing scene there is refused).
        #[arg(long)]
        force: bool,
    },
    /// Furnished variants of an example home: its goal furniture (chair, sofa, bed, toilet, tv_monitor, plant)
    /// replaced by seeded picks from Debian's sweethome3d-furniture catalogs, written to OUT/HOME_vK/ with
    /// HOME_vK.variant.json (every model's catalog, creator and licence).
    Variants {
        /// An example home of the Sweet Home 3D jar (e.g. Studio).
        home: String,
        /// Variants K = FIRST … FIRST + COUNT − 1.
        #[arg(long, default_value_t = 1)]
        count: u32,
        #[arg(long, default_value_t = 1)]
        first: u32,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Folder the variants go in (`scenes`).
        #[arg(long)]
        out: PathBuf,
        /// Catalogs to draw from (default: Debian's five).
        #[arg(long)]
        catalog: Vec<PathBuf>,
        #[arg(long, default_value = sim::authoring::sh3d::DEFAULT_SH3D_JAR)]
        sh3d_jar: PathBuf,
        /// Replace variants already in OUT.
        #[arg(long)]
        force: bool,
    },
    /// Check every scene under DIR: loads, renders, has a navmesh with one main island, lists ObjectNav instances.
    Validate {
        dir: PathBuf,
        #[arg(long, default_value = "auto")]
        backend: Backend,
    },
}

#[derive(Subcommand)]
enum SubmitCmd {
    /// A Slurm array job of `mcnav eval --shard auto` tasks (OUT/shards/<i>, resumed on requeue) and a merge job
    /// after them (`--dependency=afterok`): scripts in OUT/slurm/, submitted with --submit.
    /// Example: `mcnav submit slurm --tasks 8 --out results/nightly-on --submit -- --profile mcnav-on --episodes episodes/on/val_mini --agent mcnav -j 2`.
    Slurm(cluster::SlurmArgs),
}

#[derive(Subcommand)]
enum EpisodesCmd {
    /// Generate ON / IIN / TN episodes for a scene set in Habitat's formats.
    Generate(eval_cmd::GenerateArgs),
    /// What episode splits hold, side by side: episodes per scene and category, start–goal geodesic distance
    /// quantiles and 1 m histogram, the geodesic/euclidean ratio, cross-floor episodes (Markdown on stdout).
    Stats {
        /// Split folders or files (`…/val/`, `…/val_mini/val_mini.json.gz`), e.g. `episodes/on/val_mini` and
        /// `../shared/data/habitat-episodes/objectnav_hm3d_v1/val_mini`.
        #[arg(required = true)]
        splits: Vec<PathBuf>,
        /// Also write the statistics as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
    },
}

#[derive(Subcommand)]
enum CalibrateCmd {
    /// IIN matcher thresholds: match each episode's goal image against views of the goal instance (positives)
    /// and of the other instances of its category (negatives, labelled by look-alike kind); print the inlier
    /// distributions, the AUCs and the accept/reject counts they give (`agent::calibrate`).
    IinMatcher {
        /// The matcher to calibrate (default: the profile's `agent.goal.matcher.kind`).
        #[arg(long)]
        matcher: Option<agent::config::MatcherKind>,
        #[arg(long, default_value = "episodes/iin/val_mini")]
        episodes: PathBuf,
        #[arg(long, default_value = "scenes")]
        scenes: PathBuf,
        #[arg(long, default_value = "mcnav-iin")]
        profile: String,
        /// Views per instance.
        #[arg(long, default_value_t = 3)]
        views: usize,
        /// Largest share of negative views the accept threshold may let through.
        #[arg(long, default_value_t = 0.05)]
        max_fpr: f64,
        /// Largest share of positive views the reject threshold may turn down.
        #[arg(long, default_value_t = 0.2)]
        max_fnr: f64,
        /// Write every pair and the result as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        #[arg(long, default_value = "auto")]
        backend: Backend,
        /// Threads scoring pairs (each loads its own matcher).
        #[arg(short = 'j', long, default_value_t = std::thread::available_parallelism().map_or(1, |n| n.get()))]
        jobs: usize,
    },
}

#[derive(Subcommand)]
enum BenchCmd {
    /// Median per-step time of the cognitive-map update + strategy selection on a synthetic room (640×480
    /// ray-cast boxes; rendering excluded); last line `memory_step_ms_median=<n>`.
    Memory {
        #[arg(long, default_value_t = 300)]
        steps: usize,
    },
    /// Steps/s of (physics step + render + readback of RGB, depth and ids) for a random-walk body.
    /// `--cull both` runs the same walk without frustum culling and front-to-back order first (the baseline),
    /// then with them, and prints their ratio; last line `steps_per_s=<n>` (with both unless `--cull off`).
    Sim {
        #[arg(long)]
        scene: PathBuf,
        #[arg(long, default_value_t = 300)]
        steps: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Frustum culling and front-to-back order of draws: on (the default everywhere), off (the renderer
        /// without either), or both (off then on, same walk).
        #[arg(long, default_value = "on", value_parser = ["on", "off", "both"])]
        cull: String,
        /// Read the instance ids back each frame: on (as `eval` does when an oracle, a video or the failure
        /// diagnosis needs them), off, or both (on then off, same walk).
        #[arg(long, default_value = "on", value_parser = ["on", "off", "both"])]
        ids: String,
        /// Environments stepped together (each its own body and random walk, all in the one scene): N separate
        /// simulators, each rendered in its own submission (the baseline), then one `BatchSimulator` that
        /// renders all N in one submission; reports aggregate steps/s and per-environment step latency.
        #[arg(long, default_value_t = 1)]
        envs: usize,
        #[command(flatten)]
        render: RenderOpts,
    },
    /// The NanoDet path (pre-processing, inference, decoding, NMS) per ONNX runtime, one thread, on seeded views
    /// of the bundled homes; `--dump DIR` writes the inputs and raw outputs for `agent/scripts/nanodet_vs_ort.py`
    /// (ONNX Runtime on the same inputs). Last line `detect_ms_per_frame=<n>` (the first runtime).
    Perception {
        #[arg(long, default_value = "scenes")]
        scenes: PathBuf,
        /// Views per home.
        #[arg(long, default_value_t = 8)]
        views: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// rten (the default runtime), tract, or both (rten first, then tract, with their ratio).
        #[arg(long, default_value = "both", value_parser = ["rten", "tract", "both"])]
        runtime: String,
        /// Times each frame is detected.
        #[arg(long, default_value_t = 1)]
        repeats: usize,
        #[arg(long)]
        dump: Option<PathBuf>,
        #[arg(long, default_value = "auto")]
        backend: Backend,
    },
    /// Per home: Detour bake time vs the voxel heightfield's, heightfield vs Detour geodesics on seeded point pairs
    /// (median and p99 relative difference), and the per-move cost of `try_step` vs the physics sweep; last lines
    /// `geodesic_rel_diff_median=<x>` and `physics_over_try_step_median=<ratio>`.
    Navmesh {
        #[arg(long, default_value = "scenes")]
        scenes: PathBuf,
        #[arg(long, default_value_t = 1000)]
        pairs: usize,
        #[arg(long, default_value_t = 2000)]
        moves: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Per-frame cost of composing + H.264-encoding the episode video frame vs rendering the observation; last line
    /// `video_over_render=<ratio>`.
    Video {
        #[arg(long)]
        scene: PathBuf,
        #[arg(long, default_value_t = 300)]
        steps: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Where to write the benchmark video.
        #[arg(long, default_value = "/tmp/mcnav-bench-video.mp4")]
        out: PathBuf,
        #[command(flatten)]
        render: RenderOpts,
    },
    /// Median time of a full-grid fast-marching solve on the 720×720 benchmark grid; last line `fmm_ms_median=<n>`.
    Fmm {
        /// Read the grid from this binary PGM (0 obstacle, 255 free, 128 goal) instead of generating it.
        #[arg(long)]
        grid: Option<PathBuf>,
        /// Write the grid used as binary PGM (for `agent/scripts/fmm_vs_skfmm.py`).
        #[arg(long)]
        write_grid: Option<PathBuf>,
        /// Write the last distance field (little-endian f32, row-major, inf = unreached).
        #[arg(long)]
        write_field: Option<PathBuf>,
        #[arg(long, default_value_t = 20)]
        runs: usize,
        /// 1 = first-order, 2 = second-order upwind scheme.
        #[arg(long, default_value_t = 2)]
        order: u8,
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Per-step time of mcnav-base's map update + frontier update + plan while the episode runner runs it on a
    /// dataset's episodes (rendering and detection timed apart); last line `step_ms_median=<n>`.
    Agent {
        #[arg(long, default_value = "episodes/on/val_mini")]
        episodes: PathBuf,
        #[arg(long, default_value = "scenes")]
        scenes: PathBuf,
        #[arg(long, default_value = "mcnav-on")]
        profile: String,
        #[arg(long, default_value_t = 300)]
        steps: u32,
        /// Detector backend: oracle or nanodet.
        #[arg(long, default_value = "oracle")]
        perception: agent::config::PerceptionKind,
        #[arg(long, default_value = "auto")]
        backend: Backend,
    },
}

fn main() {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn")).init();
    if let Err(e) = run(Cli::parse()) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

pub(crate) fn load_scene(path: &std::path::Path) -> Result<scene::Scene> {
    let s = scene::load(path)?;
    for w in &s.warnings {
        eprintln!("warning: {}: {w}", path.display());
    }
    Ok(s)
}

fn run(cli: Cli) -> Result<()> {
    match cli.cmd {
        Cmd::Render { scene, position, yaw_deg, pitch_deg, out, render } => {
            let s = load_scene(&scene)?;
            let mut sim = Simulator::new(s, render.sim_config()?).map_err(|e| anyhow::anyhow!("{e}"))?;
            sim.set_state(position, yaw_deg.to_radians());
            sim.state.pitch_rad = pitch_deg.to_radians();
            let pose = sim.camera_pose();
            let backend = sim.ctx.describe();
            let frame = sim.observe().map_err(|e| anyhow::anyhow!("{e}"))?.clone();
            write_frame_pngs(&frame, &out)?;
            let pose_json = serde_json::json!({
                "scene": scene.display().to_string(),
                "agent": { "position": position.to_array(), "yaw_deg": yaw_deg },
                "sensor": {
                    "position": pose.position.to_array(),
                    "rotation_xyzw": pose.rotation.to_array(),
                    "pitch_deg": pitch_deg,
                    "width": frame.width, "height": frame.height, "hfov_deg": render.hfov_deg,
                    "intrinsics": sim.config.sensor.intrinsics(),
                },
                "depth_png": "planar depth in millimetres, 0 = no hit",
                "semantic_png": "instance id per pixel, 0 = none",
                "renderer": backend,
            });
            std::fs::write(out.join("pose.json"), serde_json::to_string_pretty(&pose_json)?)?;
            println!("wrote {}/{{rgb,depth,semantic}}.png and pose.json ({backend})", out.display());
        }
        Cmd::Scene { cmd: SceneCmd::Info { path, radius_m, height_m } } => {
            let s = load_scene(&path)?;
            let b = s.bounds();
            println!("scene: {}", s.name);
            println!("triangles: {}", s.triangle_count());
            println!("bounds_m: min {:?} max {:?}", b.min.to_array(), b.max.to_array());
            println!("materials: {}  textures: {}", s.materials.len(), s.textures.len());
            println!("instances: {}", s.semantics.instances.len());
            for (cat, n) in s.semantics.counts_by_category() {
                println!("  {cat}: {n}");
            }
            let settings = sim::nav::NavMeshSettings { agent_radius_m: radius_m, agent_height_m: height_m, ..Default::default() };
            let t = Instant::now();
            let nm = sim::nav::NavMesh::for_scene(&s, &settings, cli_util::navmesh_cache_dir().as_deref()).map_err(anyhow::Error::msg)?;
            println!(
                "navigable_area_m2: {:.2} (main island {:.2}, {} islands; navmesh {:.2} s)",
                nm.area_m2(None),
                nm.area_m2(nm.main_island()),
                nm.island_count(),
                t.elapsed().as_secs_f32()
            );
        }
        Cmd::Scenes { cmd: ScenesCmd::Synth { out, triangles, seed } } => {
            let s = sim::authoring::synth::furnished_flat(triangles, seed);
            sim::authoring::export::write_obj(&s, &out)?;
            println!("wrote {} ({} triangles, {} instances)", out.display(), s.triangle_count(), s.semantics.instances.len());
        }
        Cmd::Scenes { cmd: ScenesCmd::ImportSh3d { input, out, name, sh3d_jar, closed_doors, level, force } } => {
            scenes_cmd::import_sh3d(&input, &out, name.as_deref(), &sh3d_jar, closed_doors, level, force)?
        }
        Cmd::Scenes { cmd: ScenesCmd::Variants { home, count, first, seed, out, catalog, sh3d_jar, force } } => {
            scenes_cmd::variants(&home, first, count, seed, &out, &catalog, &sh3d_jar, force)?
        }
        Cmd::Scenes { cmd: ScenesCmd::Validate { dir, backend } } => scenes_cmd::validate_dir(&dir, backend, cli_util::navmesh_cache_dir())?,
        Cmd::Geodesic { scene, from, to, radius_m, height_m, path, navmesh, save_navmesh } => {
            if to.is_empty() {
                bail!("--to needs at least one X,Y,Z");
            }
            let pf = match navmesh {
                Some(file) => sim::nav::read_navmesh_file(&file).map_err(anyhow::Error::msg)?,
                None => {
                    let s = load_scene(&scene)?;
                    let cfg = sim::nav::NavmeshConfig::default();
                    let settings = cfg.for_body(radius_m, height_m, sim::body::BodySpec::default().max_climb_m);
                    sim::nav::PathFinder::for_scene(&s, &cfg, &settings, cli_util::navmesh_cache_dir().as_deref()).map_err(anyhow::Error::msg)?.0
                }
            };
            if let Some(out) = save_navmesh {
                sim::nav::write_navmesh_file(&pf, &out).map_err(anyhow::Error::msg)?;
            }
            let found = pf.find_path(&mut sim::nav::MultiGoal::new(&to), from);
            match &found {
                Some(p) => println!("{:.4}", p.length_m),
                None => println!("inf"),
            }
            if path {
                for p in found.map(|f| f.points).unwrap_or_default() {
                    println!("  {:.3},{:.3},{:.3}", p.x, p.y, p.z);
                }
            }
        }
        Cmd::Eval(a) => eval_cmd::eval(a)?,
        Cmd::Ablate(a) => ablate_cmd::ablate(a)?,
        Cmd::Calibrate { cmd: CalibrateCmd::IinMatcher { matcher, episodes, scenes, profile, views, max_fpr, max_fnr, json, backend, jobs } } => {
            bench_cmd::calibrate_iin(&episodes, &scenes, &profile, matcher, views, max_fpr, max_fnr, json.as_deref(), backend, jobs)?
        }
        Cmd::Merge { runs, out, partial } => eval_cmd::merge_cmd(&runs, &out, partial)?,
        Cmd::Submit { cmd: SubmitCmd::Slurm(a) } => cluster::submit_slurm(&a)?,
        Cmd::Compare { a, b, json } => {
            let c = bench::compare::compare(&a, &b).map_err(anyhow::Error::msg)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&c)?);
            } else {
                print!("{}", bench::compare::markdown(&c));
            }
        }
        Cmd::Profiles => eval_cmd::profiles(),
        Cmd::Episodes { cmd: EpisodesCmd::Generate(a) } => eval_cmd::generate_cmd(a)?,
        Cmd::Episodes { cmd: EpisodesCmd::Stats { splits, json } } => {
            let mut all = Vec::new();
            for p in &splits {
                let ds = bench::task::Dataset::load(p).map_err(|e| anyhow::anyhow!("{e}"))?;
                all.push(bench::task::stats::split_stats(&bench::task::stats::split_name(p), &ds));
            }
            print!("{}", bench::task::stats::markdown(&all));
            if let Some(j) = json {
                std::fs::write(&j, serde_json::to_string_pretty(&all)?).with_context(|| format!("cannot write {}", j.display()))?;
            }
        }
        Cmd::Bench { cmd: BenchCmd::Sim { scene, steps, seed, cull, ids, envs, render } } => {
            let cfg = render.sim_config()?;
            bench_sim::run(&bench_sim::SimBench { scene: &scene, steps, seed, cull: &cull, ids: &ids, envs, backend: render.backend, config: cfg })?
        }
        Cmd::Bench { cmd: BenchCmd::Fmm { grid, write_grid, write_field, runs, order, seed } } => {
            let g = match grid {
                Some(p) => agent::bench::BenchGrid::read_pgm(&p).map_err(anyhow::Error::msg)?,
                None => agent::bench::fmm_grid(seed),
            };
            if let Some(p) = write_grid {
                g.write_pgm(&p).with_context(|| p.display().to_string())?;
            }
            if order != 1 && order != 2 {
                bail!("--order must be 1 or 2");
            }
            agent::bench::bench_fmm(&g, runs, order, write_field.as_deref()).map_err(anyhow::Error::msg)?;
        }
        Cmd::Bench { cmd: BenchCmd::Agent { episodes, scenes, profile, steps, perception, backend } } => {
            bench_cmd::bench_agent(bench_cmd::AgentBench { episodes: &episodes, scenes: &scenes, profile: &profile, steps, perception, backend })?;
        }
        Cmd::Bench { cmd: BenchCmd::Perception { scenes, views, seed, runtime, repeats, dump, backend } } => {
            bench_perception::run(&bench_perception::PerceptionBench {
                scenes: &scenes,
                views_per_home: views,
                seed,
                runtime: &runtime,
                repeats,
                dump,
                backend,
            })?
        }
        Cmd::Bench { cmd: BenchCmd::Navmesh { scenes, pairs, moves, seed } } => {
            bench_navmesh::run(&bench_navmesh::NavmeshBench { scenes: &scenes, pairs, moves, seed })?;
        }
        Cmd::Bench { cmd: BenchCmd::Memory { steps } } => {
            let r = agent::memory::bench::bench_memory(steps);
            println!("steps={} nodes={} candidates={} p95_ms={:.3}", r.steps, r.nodes, r.candidates, r.p95_ms);
            println!("memory_step_ms_median={:.3}", r.median_ms);
        }
        Cmd::Replay(a) => video_cmd::replay(a)?,
        Cmd::Report { run } => video_cmd::report(&run)?,
        Cmd::Bench { cmd: BenchCmd::Video { scene, steps, seed, out, render } } => {
            video_cmd::bench(load_scene(&scene)?, render.sim_config()?, steps, seed, &out)?
        }
        Cmd::Vlm { cmd } => vlm_cmd::run(cmd)?,
    }
    Ok(())
}
