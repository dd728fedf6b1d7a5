//! A blocking client for any OpenAI-compatible `POST /v1/chat/completions` server (vLLM, SGLang, Ollama,
//! llama.cpp server, OpenAI): one user message of text + images as base64 data URLs, temperature 0, bounded
//! `max_tokens`; connect and read timeouts; retries with exponential backoff on timeouts, connection errors, 408,
//! 429 (honouring `Retry-After`) and 5xx; a concurrency limit shared by every episode that holds the client.
//!
//! The API key is read once from `MCNAV_VLM_API_KEY` or else `OPENAI_API_KEY` and sent as a bearer token; it is
//! never logged or serialised (`Debug` prints `***`). Proxy environment variables are ignored (VLM servers are
//! usually local).

use super::VlmError;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// Environment variables consulted for the API key, in order.
pub const API_KEY_VARS: &[&str] = &["MCNAV_VLM_API_KEY", "OPENAI_API_KEY"];

/// How images are encoded in the data URLs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ImageFormat {
    /// Lossless; the default.
    #[default]
    Png,
    /// Quality 90; a third of the bytes for rendered frames.
    Jpeg,
}

impl std::str::FromStr for ImageFormat {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "png" => Ok(ImageFormat::Png),
            "jpeg" | "jpg" => Ok(ImageFormat::Jpeg),
            _ => Err(format!("unknown image format '{s}' (expected png or jpeg)")),
        }
    }
}

/// Client settings. Durations are in seconds in files and on the command line.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default)]
pub struct OpenAiConfig {
    /// Server base URL: `http://host:port`, `http://host:port/v1` or the full `…/chat/completions` URL.
    pub url: String,
    pub model: String,
    pub connect_timeout_s: f64,
    /// Time allowed for the response headers, and again for the body (generation of a long answer on a busy
    /// server takes a while: keep it generous).
    pub read_timeout_s: f64,
    /// Attempts after the first.
    pub max_retries: u32,
    /// Backoff before retry `k` (1-based): `backoff_initial_s · 2^(k−1)`, capped at `backoff_max_s`.
    pub backoff_initial_s: f64,
    pub backoff_max_s: f64,
    /// `Retry-After` values are honoured up to this many seconds.
    pub max_retry_after_s: f64,
    pub max_tokens: u32,
    /// Requests in flight at once, over all episodes sharing the client.
    pub concurrency: usize,
    pub image_format: ImageFormat,
    /// Send `response_format: {"type": "json_object"}` for JSON prompts (vLLM, SGLang, Ollama, llama.cpp and
    /// OpenAI accept it; some older servers reject the field).
    pub json_mode: bool,
    /// Sampling seed sent with each request (`null`: omitted).
    pub seed: Option<u64>,
}

impl Default for OpenAiConfig {
    fn default() -> Self {
        OpenAiConfig {
            url: "http://127.0.0.1:8000".into(),
            model: String::new(),
            connect_timeout_s: 5.0,
            read_timeout_s: 120.0,
            max_retries: 3,
            backoff_initial_s: 0.5,
            backoff_max_s: 8.0,
            max_retry_after_s: 60.0,
            max_tokens: 512,
            concurrency: 4,
            image_format: ImageFormat::Png,
            json_mode: false,
            seed: None,
        }
    }
}

impl OpenAiConfig {
    /// The chat-completions endpoint for `url`.
    pub fn endpoint(&self) -> Result<String, VlmError> {
        let u = self.url.trim().trim_end_matches('/');
        if !(u.starts_with("http://") || u.starts_with("https://")) {
            return Err(VlmError::Config(format!("VLM URL '{u}' must start with http:// or https://")));
        }
        if u.starts_with("https://") && !cfg!(feature = "vlm-https") {
            return Err(VlmError::Config("https VLM URLs need the agent crate's `vlm-https` feature (cargo build --features agent/vlm-https)".into()));
        }
        Ok(if u.ends_with("/chat/completions") {
            u.to_string()
        } else if u.ends_with("/v1") {
            format!("{u}/chat/completions")
        } else {
            format!("{u}/v1/chat/completions")
        })
    }
}

/// A counting semaphore: at most `max` permits out at once. Share one (`Arc`) across everything that must
/// respect the same limit.
pub struct Limiter {
    max: usize,
    state: Mutex<(usize, usize)>, // (in flight, peak)
    cv: Condvar,
}

/// Held while a request is in flight; released on drop.
pub struct Permit<'a>(&'a Limiter);

impl Limiter {
    pub fn new(max: usize) -> Arc<Self> {
        Arc::new(Limiter { max: max.max(1), state: Mutex::new((0, 0)), cv: Condvar::new() })
    }
    pub fn acquire(&self) -> Permit<'_> {
        let mut s = self.state.lock().unwrap_or_else(|e| e.into_inner());
        while s.0 >= self.max {
            s = self.cv.wait(s).unwrap_or_else(|e| e.into_inner());
        }
        s.0 += 1;
        s.1 = s.1.max(s.0);
        Permit(self)
    }
    pub fn max(&self) -> usize {
        self.max
    }
    /// The most permits ever out at once.
    pub fn peak(&self) -> usize {
        self.state.lock().unwrap_or_else(|e| e.into_inner()).1
    }
}

impl Drop for Permit<'_> {
    fn drop(&mut self) {
        let mut s = self.0.state.lock().unwrap_or_else(|e| e.into_inner());
        s.0 -= 1;
        self.0.cv.notify_one();
    }
}

/// One message of a conversation sent to the server.
#[derive(Clone, Debug)]
pub enum Turn<'a> {
    /// The prompt: text, then the images (data URLs) in order.
    User {
        text: &'a str,
        image_urls: &'a [String],
    },
    Assistant(&'a str),
    /// A follow-up (the repair message).
    UserText(&'a str),
}

/// A chat request as a backend sees it.
#[derive(Clone, Debug)]
pub struct ChatRequest<'a> {
    pub turns: Vec<Turn<'a>>,
    /// Ask for a JSON object (`response_format`), when the client has `json_mode` on.
    pub json: bool,
}

/// The model's text and what it took to get it.
#[derive(Clone, Debug)]
pub struct ChatResponse {
    pub text: String,
    /// HTTP attempts beyond the first.
    pub retries: u32,
}

/// A text+image chat backend. [`OpenAiClient`] is the real one; tests may supply others.
pub trait ChatBackend: Send + Sync {
    /// `openai`.
    fn backend(&self) -> &str;
    fn model(&self) -> &str;
    fn url(&self) -> Option<String>;
    fn max_tokens(&self) -> u32;
    /// Sends the request (with retries); the error is final.
    fn complete(&self, req: &ChatRequest) -> Result<ChatResponse, VlmError>;
}

/// The API key; never printed.
#[derive(Clone)]
struct Secret(String);

impl std::fmt::Debug for Secret {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("***")
    }
}

pub struct OpenAiClient {
    cfg: OpenAiConfig,
    endpoint: String,
    agent: ureq::Agent,
    api_key: Option<Secret>,
    limiter: Arc<Limiter>,
}

impl std::fmt::Debug for OpenAiClient {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OpenAiClient")
            .field("endpoint", &self.endpoint)
            .field("model", &self.cfg.model)
            .field("api_key", &self.api_key.as_ref().map(|_| "***"))
            .finish()
    }
}

/// How one attempt ended.
enum Attempt {
    Done(String),
    /// Retry after this long (or the backoff when `None`), remembering the error in case it is the last.
    Retry(Option<Duration>, VlmError),
    Fatal(VlmError),
}

impl OpenAiClient {
    /// A client with its own concurrency limit of `cfg.concurrency`.
    pub fn new(cfg: OpenAiConfig) -> Result<Self, VlmError> {
        let limiter = Limiter::new(cfg.concurrency);
        Self::with_limiter(cfg, limiter)
    }

    /// A client that shares `limiter` with others.
    pub fn with_limiter(cfg: OpenAiConfig, limiter: Arc<Limiter>) -> Result<Self, VlmError> {
        if cfg.model.trim().is_empty() {
            return Err(VlmError::Config("no VLM model name (--vlm-model)".into()));
        }
        let endpoint = cfg.endpoint()?;
        let secs = |s: f64| Duration::from_secs_f64(s.max(0.001));
        let agent: ureq::Agent = ureq::Agent::config_builder()
            .http_status_as_error(false)
            .proxy(None)
            .timeout_connect(Some(secs(cfg.connect_timeout_s)))
            .timeout_recv_response(Some(secs(cfg.read_timeout_s)))
            .timeout_recv_body(Some(secs(cfg.read_timeout_s)))
            .timeout_send_body(Some(secs(cfg.read_timeout_s)))
            .user_agent(concat!("mcnav/", env!("CARGO_PKG_VERSION")))
            .build()
            .into();
        let api_key = API_KEY_VARS.iter().find_map(|v| std::env::var(v).ok()).filter(|k| !k.trim().is_empty()).map(Secret);
        Ok(OpenAiClient { cfg, endpoint, agent, api_key, limiter })
    }

    pub fn config(&self) -> &OpenAiConfig {
        &self.cfg
    }

    pub fn limiter(&self) -> &Arc<Limiter> {
        &self.limiter
    }

    /// The JSON body for a request.
    pub fn body(&self, req: &ChatRequest) -> Value {
        let messages: Vec<Value> = req
            .turns
            .iter()
            .map(|t| match t {
                Turn::User { text, image_urls } => {
                    let mut content = vec![json!({"type": "text", "text": text})];
                    content.extend(image_urls.iter().map(|u| json!({"type": "image_url", "image_url": {"url": u}})));
                    json!({"role": "user", "content": content})
                }
                Turn::Assistant(text) => json!({"role": "assistant", "content": text}),
                Turn::UserText(text) => json!({"role": "user", "content": text}),
            })
            .collect();
        let mut body = json!({
            "model": self.cfg.model,
            "messages": messages,
            "temperature": 0,
            "max_tokens": self.cfg.max_tokens,
            "stream": false,
        });
        if req.json && self.cfg.json_mode {
            body["response_format"] = json!({"type": "json_object"});
        }
        if let Some(s) = self.cfg.seed {
            body["seed"] = json!(s);
        }
        body
    }

    fn backoff(&self, retry: u32) -> Duration {
        let s = self.cfg.backoff_initial_s * 2f64.powi(retry.saturating_sub(1).min(30) as i32);
        Duration::from_secs_f64(s.min(self.cfg.backoff_max_s).max(0.0))
    }

    fn attempt(&self, body: &str, attempts: u32) -> Attempt {
        let _permit = self.limiter.acquire();
        let mut rq = self.agent.post(&self.endpoint).header("Content-Type", "application/json").header("Accept", "application/json");
        if let Some(k) = &self.api_key {
            rq = rq.header("Authorization", &format!("Bearer {}", k.0));
        }
        let mut resp = match rq.send(body) {
            Ok(r) => r,
            Err(e) => return classify_transport(e, attempts),
        };
        let status = resp.status().as_u16();
        let retry_after = resp.headers().get("retry-after").and_then(|v| v.to_str().ok()).and_then(parse_retry_after);
        let text = match resp.body_mut().with_config().limit(16 << 20).read_to_string() {
            Ok(t) => t,
            Err(e) => return classify_transport(e, attempts),
        };
        if (200..300).contains(&status) {
            return match completion_text(&text) {
                Ok(t) => Attempt::Done(t),
                Err(e) => Attempt::Fatal(e),
            };
        }
        let message = server_message(&text);
        let cap = Duration::from_secs_f64(self.cfg.max_retry_after_s.max(0.0));
        match status {
            429 => Attempt::Retry(retry_after.map(|d| d.min(cap)), VlmError::RateLimited { attempts }),
            408 | 500..=599 => Attempt::Retry(retry_after.map(|d| d.min(cap)), VlmError::Http { status, attempts, message }),
            _ => Attempt::Fatal(VlmError::Http { status, attempts, message }),
        }
    }
}

impl ChatBackend for OpenAiClient {
    fn backend(&self) -> &str {
        "openai"
    }
    fn model(&self) -> &str {
        &self.cfg.model
    }
    fn url(&self) -> Option<String> {
        Some(self.cfg.url.clone())
    }
    fn max_tokens(&self) -> u32 {
        self.cfg.max_tokens
    }

    fn complete(&self, req: &ChatRequest) -> Result<ChatResponse, VlmError> {
        let body = self.body(req).to_string();
        let mut retries = 0;
        loop {
            let t = Instant::now();
            match self.attempt(&body, retries + 1) {
                Attempt::Done(text) => {
                    log::debug!("VLM answered in {:.0} ms after {retries} retries", t.elapsed().as_secs_f64() * 1e3);
                    return Ok(ChatResponse { text, retries });
                }
                Attempt::Fatal(e) => return Err(e),
                Attempt::Retry(after, e) => {
                    if retries >= self.cfg.max_retries {
                        return Err(e);
                    }
                    retries += 1;
                    let wait = after.unwrap_or_else(|| self.backoff(retries));
                    log::info!("VLM attempt {retries} failed ({e}); retrying in {:.1} s", wait.as_secs_f64());
                    std::thread::sleep(wait);
                }
            }
        }
    }
}

fn classify_transport(e: ureq::Error, attempts: u32) -> Attempt {
    use std::io::ErrorKind as K;
    match e {
        ureq::Error::Timeout(_) => Attempt::Retry(None, VlmError::Timeout { attempts }),
        ureq::Error::Io(io) if matches!(io.kind(), K::TimedOut | K::WouldBlock) => Attempt::Retry(None, VlmError::Timeout { attempts }),
        ureq::Error::Io(io) => Attempt::Retry(None, VlmError::Connect { attempts, message: io.to_string() }),
        ureq::Error::ConnectionFailed | ureq::Error::HostNotFound => Attempt::Retry(None, VlmError::Connect { attempts, message: e.to_string() }),
        ureq::Error::Protocol(p) => Attempt::Retry(None, VlmError::Protocol(p.to_string())),
        ureq::Error::BadUri(u) => Attempt::Fatal(VlmError::Config(format!("bad VLM URL: {u}"))),
        other => Attempt::Fatal(VlmError::Protocol(other.to_string())),
    }
}

/// `Retry-After` as delta-seconds (HTTP dates are not honoured: the backoff applies).
fn parse_retry_after(v: &str) -> Option<Duration> {
    v.trim().parse::<f64>().ok().filter(|s| s.is_finite() && *s >= 0.0).map(Duration::from_secs_f64)
}

/// The server's error message (`{"error": {"message": …}}`, `{"error": "…"}`, `{"detail": …}`) or the start of
/// the body.
fn server_message(body: &str) -> String {
    let from_json = serde_json::from_str::<Value>(body).ok().and_then(|v| {
        let e = v.get("error").or_else(|| v.get("detail")).or_else(|| v.get("message"))?;
        Some(match e {
            Value::String(s) => s.clone(),
            Value::Object(o) => o.get("message").and_then(|m| m.as_str()).map(str::to_string).unwrap_or_else(|| e.to_string()),
            other => other.to_string(),
        })
    });
    from_json.unwrap_or_else(|| body.chars().take(200).collect()).chars().take(300).collect()
}

/// `choices[0].message.content` (a string, or a list of `{"type": "text", "text": …}` parts).
fn completion_text(body: &str) -> Result<String, VlmError> {
    let v: Value =
        serde_json::from_str(body).map_err(|e| VlmError::Protocol(format!("response is not JSON ({e}): {}", body.chars().take(120).collect::<String>())))?;
    let msg = v
        .pointer("/choices/0/message")
        .ok_or_else(|| VlmError::Protocol(format!("no choices[0].message in {}", body.chars().take(160).collect::<String>())))?;
    match msg.get("content") {
        Some(Value::String(s)) => Ok(s.clone()),
        Some(Value::Array(parts)) => Ok(parts.iter().filter_map(|p| p.get("text").and_then(|t| t.as_str())).collect::<Vec<_>>().join("")),
        // Reasoning servers may put everything in `reasoning_content` and leave `content` null.
        _ => msg
            .get("reasoning_content")
            .and_then(|c| c.as_str())
            .map(str::to_string)
            .ok_or_else(|| VlmError::Protocol("choices[0].message.content is missing".into())),
    }
}

/// `data:image/png;base64,…` for an RGB image.
pub fn data_url(img: &api::RgbImage, format: ImageFormat) -> Result<String, VlmError> {
    use base64::Engine;
    use image::ImageEncoder;
    let mut buf = Vec::new();
    let (mime, res) = match format {
        ImageFormat::Png => {
            ("image/png", image::codecs::png::PngEncoder::new(&mut buf).write_image(&img.rgb, img.width, img.height, image::ExtendedColorType::Rgb8))
        }
        ImageFormat::Jpeg => (
            "image/jpeg",
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut buf, 90).write_image(&img.rgb, img.width, img.height, image::ExtendedColorType::Rgb8),
        ),
    };
    res.map_err(|e| VlmError::InvalidRequest(format!("cannot encode a {}×{} image: {e}", img.width, img.height)))?;
    Ok(format!("data:{mime};base64,{}", base64::engine::general_purpose::STANDARD.encode(&buf)))
}

#[cfg(test)]
mod unit {
    use super::*;

    #[test]
    fn vlm_endpoint_forms_and_retry_after() {
        let mk = |u: &str| OpenAiConfig { url: u.into(), ..Default::default() }.endpoint();
        assert_eq!(mk("http://127.0.0.1:8000").unwrap(), "http://127.0.0.1:8000/v1/chat/completions");
        assert_eq!(mk("http://127.0.0.1:11434/v1/").unwrap(), "http://127.0.0.1:11434/v1/chat/completions");
        assert_eq!(mk("http://h/v1/chat/completions").unwrap(), "http://h/v1/chat/completions");
        assert!(mk("127.0.0.1:8000").is_err());
        assert_eq!(parse_retry_after(" 2 "), Some(Duration::from_secs(2)));
        assert_eq!(parse_retry_after("Wed, 21 Oct 2015 07:28:00 GMT"), None);
        assert_eq!(completion_text(r#"{"choices":[{"message":{"content":[{"type":"text","text":"a"},{"type":"text","text":"b"}]}}]}"#).unwrap(), "ab");
        assert_eq!(server_message(r#"{"error":{"message":"model not found","type":"x"}}"#), "model not found");
    }

    #[test]
    fn vlm_api_key_never_in_debug() {
        let c = OpenAiClient {
            api_key: Some(Secret("sk-very-secret".into())),
            ..OpenAiClient::new(OpenAiConfig { model: "m".into(), ..Default::default() }).unwrap()
        };
        assert!(!format!("{c:?}").contains("sk-very-secret"));
    }
}
