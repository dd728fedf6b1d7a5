//! `mcnav vlm …` and the `--vlm*` options shared with the commands that run the agent. The logic lives in
//! `agent::vlm`.

use agent::vlm::{self, openai::ImageFormat, BackendKind, VlmConfig};
use anyhow::{bail, Context, Result};
use clap::Subcommand;
use std::path::{Path, PathBuf};

/// `mcnav eval`'s VLM flags. Each one given becomes a profile override of `[agent.vlm]` (so the saved
/// `config.toml` records it, and one validated profile stays the only source of settings); absent flags leave
/// the profile's value (the oracle VLM by default).
#[derive(clap::Args, Clone, Debug, Default)]
pub struct VlmOpts {
    /// `oracle` (answers from the prompt's images' ground truth and priors from other scenes, with seeded noise;
    /// the offline default, needs `--set oracle.vlm=true`) or `openai` (any OpenAI-compatible server: vLLM,
    /// SGLang, Ollama, llama.cpp).
    #[arg(long = "vlm", id = "vlm", value_name = "BACKEND")]
    pub backend: Option<BackendKind>,
    /// OpenAI server base URL (`http://host:port`, `…/v1`, or the full `…/chat/completions`).
    #[arg(long = "vlm-url", id = "vlm-url", value_name = "URL")]
    pub url: Option<String>,
    /// Model name as the server knows it.
    #[arg(long = "vlm-model", id = "vlm-model", value_name = "NAME")]
    pub model: Option<String>,
    /// Requests in flight at once, over all parallel episodes.
    #[arg(long = "vlm-concurrency", id = "vlm-concurrency", value_name = "N")]
    pub concurrency: Option<usize>,
    /// Read timeout per request (seconds).
    #[arg(long = "vlm-timeout-s", id = "vlm-timeout-s", value_name = "SECONDS")]
    pub timeout_s: Option<f64>,
    /// Response cache directory; a rerun answers repeated calls from it (no network call).
    #[arg(long = "vlm-cache", id = "vlm-cache", value_name = "DIR")]
    pub cache: Option<PathBuf>,
    /// Answer from the cache only (a miss is an error, handled by the agent's fallback and recorded).
    #[arg(long = "vlm-offline", id = "vlm-offline")]
    pub offline: bool,
    /// Oracle VLM seed.
    #[arg(long = "vlm-seed", id = "vlm-seed", value_name = "SEED")]
    pub seed: Option<u64>,
}

impl VlmOpts {
    /// The flags as `--set` overrides (TOML values).
    pub fn overrides(&self) -> Vec<String> {
        let s = |v: &str| toml::Value::String(v.to_string()).to_string();
        let mut o = Vec::new();
        if let Some(b) = self.backend {
            o.push(format!(
                "agent.vlm.backend={}",
                s(match b {
                    BackendKind::Oracle => "oracle",
                    BackendKind::Openai => "openai",
                })
            ));
        }
        if let Some(u) = &self.url {
            o.push(format!("agent.vlm.openai.url={}", s(u)));
        }
        if let Some(m) = &self.model {
            o.push(format!("agent.vlm.openai.model={}", s(m)));
        }
        if let Some(c) = self.concurrency {
            o.push(format!("agent.vlm.openai.concurrency={c}"));
        }
        if let Some(t) = self.timeout_s {
            o.push(format!("agent.vlm.openai.read_timeout_s={}", toml::Value::Float(t)));
        }
        if let Some(c) = &self.cache {
            o.push(format!("agent.vlm.cache_dir={}", s(&c.display().to_string())));
        }
        if self.offline {
            o.push("agent.vlm.offline=true".into());
        }
        if let Some(seed) = self.seed {
            o.push(format!("agent.vlm.oracle.seed={seed}"));
        }
        o
    }

    pub fn is_empty(&self) -> bool {
        self.overrides().is_empty()
    }
}

/// OpenAI-compatible client options. The API key, if any, comes from $MCNAV_VLM_API_KEY or $OPENAI_API_KEY.
#[derive(clap::Args, Clone, Debug)]
pub struct OpenAiOpts {
    /// Server base URL (`http://host:port`, `…/v1`, or the full `…/chat/completions`).
    #[arg(long = "vlm-url", default_value = "http://127.0.0.1:8000")]
    pub url: String,
    /// Model name as the server knows it.
    #[arg(long = "vlm-model")]
    pub model: Option<String>,
    /// Requests in flight at once, over all parallel episodes.
    #[arg(long = "vlm-concurrency", default_value_t = 4)]
    pub concurrency: usize,
    /// Read timeout per request (seconds).
    #[arg(long = "vlm-timeout-s", default_value_t = 120.0)]
    pub timeout_s: f64,
    /// Retries after timeouts, connection errors, 429 and 5xx.
    #[arg(long = "vlm-max-retries", default_value_t = 3)]
    pub max_retries: u32,
    #[arg(long = "vlm-max-tokens", default_value_t = 512)]
    pub max_tokens: u32,
    /// png or jpeg.
    #[arg(long = "vlm-image-format", default_value = "png")]
    pub image_format: ImageFormat,
    /// Ask for JSON output (`response_format: json_object`) on JSON prompts.
    #[arg(long = "vlm-json-mode")]
    pub json_mode: bool,
}

impl OpenAiOpts {
    pub fn config(&self) -> agent::vlm::openai::OpenAiConfig {
        agent::vlm::openai::OpenAiConfig {
            url: self.url.clone(),
            model: self.model.clone().unwrap_or_default(),
            concurrency: self.concurrency,
            read_timeout_s: self.timeout_s,
            max_retries: self.max_retries,
            max_tokens: self.max_tokens,
            image_format: self.image_format,
            json_mode: self.json_mode,
            ..Default::default()
        }
    }
}

#[derive(Subcommand)]
pub enum VlmCmd {
    /// Send one call of each prompt type to an OpenAI-compatible server (no cache)
    /// and report which answers parse, with the latency. Exit status 1 if any fails.
    Check {
        #[command(flatten)]
        openai: OpenAiOpts,
        /// Image to send (PNG/JPEG). Default: a frame rendered from the bundled scene.
        #[arg(long)]
        image: Option<PathBuf>,
        /// Scene to render the default frame from (relative to the working directory).
        #[arg(long, default_value = "scenes/synthetic_flat/synthetic_flat.obj")]
        scene: PathBuf,
        /// Print the report as JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Count the oracle VLM's commonsense priors over a scene set: which categories share a room, and which
    /// categories each kind of room holds, for all scenes and for each scene left out (the oracle answers in
    /// scene S from the counts without S). The bundled priors are `mcnav vlm priors --scenes scenes --out
    /// agent/data/priors.json`.
    Priors {
        /// Folder of scenes (`DIR/NAME/NAME.glb` or `.obj`, with their semantic annotations).
        #[arg(long, default_value = "scenes")]
        scenes: PathBuf,
        #[arg(long)]
        out: PathBuf,
    },
}

/// The rooms of a scene with the categories of the instances annotated in them.
fn rooms_of(name: &str, scene: &sim::scene::Scene) -> Vec<vlm::priors::RoomContents> {
    let sem = &scene.semantics;
    let mut rooms: std::collections::BTreeMap<u32, vlm::priors::RoomContents> = std::collections::BTreeMap::new();
    for i in &sem.instances {
        let Some(r) = i.region else { continue };
        let room = sem.region(r).map(|x| x.name.clone()).unwrap_or_default();
        rooms
            .entry(r)
            .or_insert_with(|| vlm::priors::RoomContents { scene: name.to_string(), room, categories: Vec::new() })
            .categories
            .push(i.category.clone());
    }
    rooms.into_values().collect()
}

pub fn run(cmd: VlmCmd) -> Result<()> {
    match cmd {
        VlmCmd::Priors { scenes, out } => {
            let found = bench::task::generate::find_scenes(&scenes).map_err(anyhow::Error::msg)?;
            if found.is_empty() {
                bail!("{}: no scenes (expected NAME/NAME.glb or NAME/NAME.obj folders)", scenes.display());
            }
            let mut rooms = Vec::new();
            for entry in &found {
                let path = &entry.path;
                let name = sim::scene::scene_name(path);
                let scene = sim::scene::load(path).with_context(|| format!("cannot load {}", path.display()))?;
                let r = rooms_of(&name, &scene);
                eprintln!("{name}: {} rooms with annotated instances", r.len());
                rooms.extend(r);
            }
            let set = vlm::priors::PriorSet::from_rooms(&rooms);
            std::fs::write(&out, serde_json::to_string_pretty(&set)? + "\n").with_context(|| out.display().to_string())?;
            println!("wrote {} ({} scenes, {} rooms, {} categories)", out.display(), set.all.scenes.len(), set.all.rooms, set.all.category_rooms.len());
        }
        VlmCmd::Check { openai, image, scene, json } => {
            if openai.model.as_deref().unwrap_or("").is_empty() {
                bail!("--vlm-model NAME is required");
            }
            let cfg = VlmConfig { openai: openai.config(), ..VlmConfig::new_openai(&openai.url, "") };
            let backend = vlm::build(&cfg).map_err(anyhow::Error::msg)?;
            let img = match image {
                Some(p) => load_image(&p)?,
                None => render_default(&scene)?,
            };
            eprintln!("checking {} prompt kinds against {} ({}×{} image)…", vlm::PromptKind::ALL.len(), backend.info().label(), img.width, img.height);
            let report = vlm::check::run_check(backend.as_ref(), img);
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                println!("{}", report.to_text());
            }
            let failed = report.entries.len() - report.passed();
            if failed > 0 {
                bail!("{failed} of {} prompt kinds did not parse", report.entries.len());
            }
        }
    }
    Ok(())
}

fn load_image(p: &Path) -> Result<api::RgbImage> {
    let img = image::open(p).with_context(|| format!("cannot read {}", p.display()))?.to_rgb8();
    Ok(api::RgbImage { width: img.width(), height: img.height(), rgb: img.into_raw() })
}

/// A 640×480 frame of `scene` from the README's render pose.
fn render_default(scene: &Path) -> Result<api::RgbImage> {
    let s = sim::scene::load(scene).with_context(|| format!("cannot load {} (pass --image PATH instead)", scene.display()))?;
    let cfg = sim::simulator::SimConfig { navmesh_cache: crate::cli_util::navmesh_cache_dir(), ..Default::default() };
    let mut sim = sim::simulator::Simulator::new(s, cfg).map_err(|e| anyhow::anyhow!("{e} (pass --image PATH instead)"))?;
    sim.set_state(glam::Vec3::new(2.5, 0.0, 3.5), 90f32.to_radians());
    let f = sim.observe().map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(api::RgbImage { width: f.width, height: f.height, rgb: f.rgb.clone() })
}
