//! The VLM layer: the MCNav paper's prompts as typed calls (§4.4 and the appendix tables "Prompts used in our
//! Agent" and "Prompt templates used in cognitive map"), backends that answer them, a response cache and
//! per-prompt statistics.
//!
//! * [`prompts`]: one request type and one answer type per prompt ([`PromptKind`] lists them). Templates are the
//!   text files in `prompts/` beside the code; answers are parsed with tolerant JSON extraction ([`json`]) and
//!   then validated strictly (scores in `[0, 1]`, names from the allowed lists).
//! * [`Vlm`]: the object-safe trait the agent calls; [`VlmExt::ask`] is the typed entry point and
//!   [`VlmExt::ask_or_fallback`] applies each prompt's documented fallback ([`Prompt::fallback`]) when a call fails.
//! * Backends: [`oracle::OracleVlm`] (answers from the ground truth of the prompt's own images, each image's
//!   `api::OracleView`, plus [`priors`] learned from other scenes, with seeded noise; the offline default) and
//!   [`chat::ChatVlm`] over [`openai::OpenAiClient`] (any OpenAI-compatible server).
//! * [`cache::ResponseCache`] (`--vlm-cache DIR`) and [`stats`] (calls, cache hits, failures, latency p50/p95).
//!
//! ```no_run
//! use agent::vlm::{self, CallContext, ObservationRoomRequest, VlmExt, VlmImage};
//! let backend = vlm::build(&vlm::VlmConfig::default()).unwrap(); // the oracle
//! # let (rgb, view) = (api::RgbImage::default(), api::OracleImage::default());
//! // The image with its oracle view, as the runner grants it to the oracle VLM (`oracle.vlm = true`).
//! let req = ObservationRoomRequest { image: VlmImage::new(rgb).with_oracle(Some(&view.view())), rooms: vlm::default_rooms() };
//! let asked = backend.ask_or_fallback(&req, &CallContext::seeded(0));
//! println!("{:?} (error: {:?})", asked.answer.room, asked.error);
//! ```

pub mod cache;
pub mod chat;
pub mod check;
pub mod json;
pub mod openai;
pub mod oracle;
pub mod priors;
pub mod prompts;
pub mod stats;

#[cfg(test)]
mod tests;

pub use prompts::*;
pub use stats::{KindSummary, StatsSnapshot};

use api::{OracleImage, OracleView, RgbImage};
use glam::Vec3;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::sync::Arc;

/// An image given to the VLM (shared, so a cognitive-map view can be sent many times without copying), with the
/// ground truth of that image ([`OracleImage`]) only when the run granted the VLM an oracle view. Only the oracle
/// backend reads it; the others never see it.
#[derive(Clone, Debug, PartialEq)]
pub struct VlmImage {
    pub rgb: Arc<RgbImage>,
    pub oracle: Option<Arc<OracleImage>>,
}

impl VlmImage {
    pub fn new(rgb: RgbImage) -> Self {
        VlmImage { rgb: Arc::new(rgb), oracle: None }
    }
    pub fn from_arc(rgb: Arc<RgbImage>) -> Self {
        VlmImage { rgb, oracle: None }
    }
    /// Attach the image's oracle view (for the oracle backend).
    pub fn with_oracle(mut self, view: Option<&OracleView>) -> Self {
        self.oracle = view.map(|v| Arc::new(v.to_owned_image()));
        self
    }
    /// Checks the buffer sizes.
    pub fn validate(&self) -> Result<(), VlmError> {
        let n = self.rgb.width as usize * self.rgb.height as usize;
        if n == 0 || self.rgb.rgb.len() != n * 3 {
            return Err(VlmError::InvalidRequest(format!("image {}×{} has {} bytes, expected {}", self.rgb.width, self.rgb.height, self.rgb.rgb.len(), n * 3)));
        }
        if let Some(o) = &self.oracle {
            if o.instance_ids.len() != n {
                return Err(VlmError::InvalidRequest(format!(
                    "oracle view has {} instance ids for a {}×{} image",
                    o.instance_ids.len(),
                    self.rgb.width,
                    self.rgb.height
                )));
            }
        }
        Ok(())
    }
}

/// Per-call context. Backends other than the oracle ignore it entirely (it is not part of the prompt or the
/// cache key).
#[derive(Clone, Copy, Debug, Default)]
pub struct CallContext {
    /// The episode-frame position the question is about (e.g. the cognitive-map node's centre for re-validation
    /// and re-exploration). The oracle uses it to pick the candidate among the instances its images show.
    pub anchor: Option<Vec3>,
    /// Mixed into the oracle's noise draws; set it to the episode's `GoalSpec::seed` so that episodes (and runs
    /// with different `--seed`) draw independently. Ignored by other backends.
    pub seed: u64,
}

impl CallContext {
    pub fn seeded(seed: u64) -> Self {
        CallContext { anchor: None, seed }
    }
    pub fn at(mut self, anchor: Vec3) -> Self {
        self.anchor = Some(anchor);
        self
    }
}

/// Why a VLM call produced no answer. After retries are exhausted every failure ends here; the agent then uses
/// the prompt's [`Prompt::fallback`] and records the error (see [`VlmExt::ask_or_fallback`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error, Serialize)]
#[serde(tag = "code", content = "detail", rename_all = "snake_case")]
pub enum VlmError {
    /// No response within the read timeout, on every attempt.
    #[error("VLM request timed out ({attempts} attempts)")]
    Timeout { attempts: u32 },
    /// Could not connect (refused, reset, unreachable), on every attempt.
    #[error("cannot reach the VLM server ({attempts} attempts): {message}")]
    Connect { attempts: u32, message: String },
    /// HTTP 429 on every attempt.
    #[error("VLM server kept rate-limiting (HTTP 429, {attempts} attempts)")]
    RateLimited { attempts: u32 },
    /// A non-success HTTP status that is not retried (4xx), or a 5xx on the last attempt.
    #[error("VLM server answered HTTP {status} ({attempts} attempts): {message}")]
    Http { status: u16, attempts: u32, message: String },
    /// The HTTP exchange succeeded but the body is not an OpenAI chat completion.
    #[error("VLM server sent a malformed response: {0}")]
    Protocol(String),
    /// The model's answer did not parse or validate, also after the repair turn(s).
    #[error("{kind} answer rejected: {error} (answer began: {snippet:?})")]
    BadAnswer { kind: PromptKind, error: ParseError, snippet: String },
    /// `--vlm-offline` and the response is not in the cache.
    #[error("{kind}: not in the VLM cache (offline mode), key {key}")]
    CacheMiss { kind: PromptKind, key: String },
    /// The request itself is malformed (image buffer sizes, empty allowed list, …).
    #[error("invalid VLM request: {0}")]
    InvalidRequest(String),
    /// The oracle cannot answer from the ground truth it was given (no oracle context, room not in the list, …).
    #[error("oracle VLM cannot answer: {0}")]
    Unanswerable(String),
    /// Bad configuration (URL, missing model, cache directory).
    #[error("VLM configuration: {0}")]
    Config(String),
}

impl VlmError {
    /// Short machine-readable name, for episode records and stats.
    pub fn code(&self) -> &'static str {
        match self {
            VlmError::Timeout { .. } => "timeout",
            VlmError::Connect { .. } => "connect",
            VlmError::RateLimited { .. } => "rate_limited",
            VlmError::Http { .. } => "http",
            VlmError::Protocol(_) => "protocol",
            VlmError::BadAnswer { .. } => "bad_answer",
            VlmError::CacheMiss { .. } => "cache_miss",
            VlmError::InvalidRequest(_) => "invalid_request",
            VlmError::Unanswerable(_) => "unanswerable",
            VlmError::Config(_) => "config",
        }
    }
}

/// What a backend is, as recorded in every result (`config.toml`, `summary.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VlmInfo {
    /// `oracle` or `openai`.
    pub backend: String,
    /// The model name sent to the server; `ground-truth` for the oracle.
    pub model: String,
    /// Server URL (OpenAI backend).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub url: Option<String>,
    /// Oracle noise parameters (oracle backend).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub oracle: Option<oracle::OracleConfig>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cache_dir: Option<PathBuf>,
    pub offline: bool,
}

impl VlmInfo {
    /// `oracle (ground truth, seed 0)` / `openai qwen2.5-vl-7b @ http://…`.
    pub fn label(&self) -> String {
        match (&self.oracle, &self.url) {
            (Some(o), _) => o.describe(),
            (None, Some(u)) => format!("{} {} @ {u}", self.backend, self.model),
            (None, None) => format!("{} {}", self.backend, self.model),
        }
    }
}

/// A VLM backend. Shared by all parallel episodes (`Arc<dyn Vlm>`), so every method takes `&self`.
///
/// Call it through [`VlmExt::ask`] with a typed request; `call` is the object-safe form.
pub trait Vlm: Send + Sync {
    fn info(&self) -> VlmInfo;
    fn call(&self, req: Request<'_>, ctx: &CallContext) -> Result<Answer, VlmError>;
    fn stats(&self) -> StatsSnapshot;
}

/// The outcome of [`VlmExt::ask_or_fallback`]: the answer, or the prompt's fallback plus the error that caused it
/// (to be recorded in the episode record).
#[derive(Clone, Debug)]
pub struct Asked<T> {
    pub answer: T,
    pub error: Option<VlmError>,
}

impl<T> Asked<T> {
    pub fn is_fallback(&self) -> bool {
        self.error.is_some()
    }
}

/// Typed calls on any [`Vlm`].
pub trait VlmExt: Vlm {
    /// Sends one typed prompt and returns its validated answer.
    fn ask<P: Prompt>(&self, req: &P, ctx: &CallContext) -> Result<P::Answer, VlmError> {
        let ans = self.call(req.request(), ctx)?;
        Ok(P::from_answer(ans).expect("a backend answered with the wrong answer type"))
    }
    /// As [`ask`](VlmExt::ask), but on failure returns the prompt's documented fallback with the error.
    fn ask_or_fallback<P: Prompt>(&self, req: &P, ctx: &CallContext) -> Asked<P::Answer> {
        match self.ask(req, ctx) {
            Ok(answer) => Asked { answer, error: None },
            Err(e) => {
                log::warn!("{}: {e}; using the fallback answer", P::KIND);
                Asked { answer: req.fallback(), error: Some(e) }
            }
        }
    }
}

impl<T: Vlm + ?Sized> VlmExt for T {}

/// A [`Vlm`] that adds up the wall time of its calls (an agent's `vlm` stage in the run's time split); one per
/// agent, around the backend the agents share.
pub struct TimedVlm {
    inner: Arc<dyn Vlm>,
    nanos: std::sync::atomic::AtomicU64,
}

impl TimedVlm {
    pub fn new(inner: Arc<dyn Vlm>) -> Arc<TimedVlm> {
        Arc::new(TimedVlm { inner, nanos: Default::default() })
    }
    /// Seconds spent in calls since the last take.
    pub fn take_seconds(&self) -> f64 {
        self.nanos.swap(0, std::sync::atomic::Ordering::Relaxed) as f64 * 1e-9
    }
}

impl Vlm for TimedVlm {
    fn info(&self) -> VlmInfo {
        self.inner.info()
    }
    fn call(&self, req: Request<'_>, ctx: &CallContext) -> Result<Answer, VlmError> {
        let t = std::time::Instant::now();
        let r = self.inner.call(req, ctx);
        self.nanos.fetch_add(t.elapsed().as_nanos() as u64, std::sync::atomic::Ordering::Relaxed);
        r
    }
    fn stats(&self) -> StatsSnapshot {
        self.inner.stats()
    }
}

/// Which backend `--vlm` selects.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BackendKind {
    /// Ground truth with seeded noise: the offline default.
    #[default]
    Oracle,
    /// Any OpenAI-compatible `/v1/chat/completions` server.
    Openai,
}

impl std::str::FromStr for BackendKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "oracle" => Ok(BackendKind::Oracle),
            "openai" | "http" => Ok(BackendKind::Openai),
            _ => Err(format!("unknown VLM backend '{s}' (expected oracle or openai)")),
        }
    }
}

/// Everything needed to build a backend (`--vlm`, `--vlm-url`, `--vlm-model`, `--vlm-cache`, `--vlm-offline`, …).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default)]
pub struct VlmConfig {
    pub backend: BackendKind,
    /// OpenAI backend: client settings (URL, model, timeouts, retries, concurrency).
    pub openai: openai::OpenAiConfig,
    /// Oracle backend: seed and noise.
    pub oracle: oracle::OracleConfig,
    /// Response cache directory (OpenAI backend; the oracle is a pure function of its seed and needs none).
    pub cache_dir: Option<PathBuf>,
    /// Answer from the cache only; a miss is [`VlmError::CacheMiss`]. Needs `cache_dir`.
    pub offline: bool,
    /// Repair turns after an answer that does not parse ("your answer could not be parsed: …").
    pub parse_retries: u32,
    /// At most this many images per request (views are given best first; the rest are dropped).
    pub max_images: usize,
}

impl VlmConfig {
    pub fn new_oracle(seed: u64) -> Self {
        VlmConfig { backend: BackendKind::Oracle, oracle: oracle::OracleConfig { seed, ..Default::default() }, ..Self::defaults() }
    }
    pub fn new_openai(url: &str, model: &str) -> Self {
        VlmConfig {
            backend: BackendKind::Openai,
            openai: openai::OpenAiConfig { url: url.to_string(), model: model.to_string(), ..Default::default() },
            ..Self::defaults()
        }
    }
    fn defaults() -> Self {
        VlmConfig::default()
    }
    /// What runs record as the VLM: the oracle's seed, noise and priors, or the server's model and URL.
    pub fn describe(&self) -> String {
        match self.backend {
            BackendKind::Oracle => self.oracle.describe(),
            BackendKind::Openai => format!("openai {} @ {}", self.openai.model, self.openai.url),
        }
    }
}

impl Default for VlmConfig {
    /// The oracle with seed 0; one repair turn; at most 4 images a request.
    fn default() -> Self {
        VlmConfig {
            backend: BackendKind::Oracle,
            openai: openai::OpenAiConfig::default(),
            oracle: oracle::OracleConfig::default(),
            cache_dir: None,
            offline: false,
            parse_retries: 1,
            max_images: 4,
        }
    }
}

/// Builds the configured backend.
pub fn build(cfg: &VlmConfig) -> Result<Arc<dyn Vlm>, VlmError> {
    let max_images = if cfg.max_images == 0 { 4 } else { cfg.max_images };
    match cfg.backend {
        BackendKind::Oracle => Ok(Arc::new(oracle::OracleVlm::new(cfg.oracle.clone())?)),
        BackendKind::Openai => {
            let cache = match &cfg.cache_dir {
                Some(d) => Some(cache::ResponseCache::open(d)?),
                None if cfg.offline => return Err(VlmError::Config("--vlm-offline needs --vlm-cache DIR".into())),
                None => None,
            };
            let client = openai::OpenAiClient::new(cfg.openai.clone())?;
            let opts = chat::ChatOptions { parse_retries: cfg.parse_retries, max_images, offline: cfg.offline, image_format: cfg.openai.image_format };
            Ok(Arc::new(chat::ChatVlm::new(Box::new(client), cache, opts)))
        }
    }
}
