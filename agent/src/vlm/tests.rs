//! VLM layer tests: the OpenAI-compatible client against a scripted HTTP server on 127.0.0.1 started by each test,
//! the response cache, the oracle's rates, and every prompt's rendering and validation. Everything is loopback
//! and bounded in time (short client timeouts, servers that stop on drop).

use super::chat::{ChatOptions, ChatVlm};
use super::openai::{Limiter, OpenAiClient, OpenAiConfig};
use super::oracle::{OracleConfig, OracleVlm};
use super::*;
use api::VisibleInstance;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

// -------------------------------------------------------------------------------------------------------------
// A scripted HTTP/1.1 server on loopback

struct Reply {
    status: u16,
    headers: Vec<(String, String)>,
    body: String,
    delay: Duration,
}

impl Reply {
    /// 200 with a chat completion whose content is `text`.
    fn content(text: &str) -> Reply {
        let body = json!({
            "id": "chatcmpl-test", "object": "chat.completion", "model": "test-model",
            "choices": [{"index": 0, "message": {"role": "assistant", "content": text}, "finish_reason": "stop"}],
        });
        Reply { status: 200, headers: vec![], body: body.to_string(), delay: Duration::ZERO }
    }
    fn status(status: u16, body: &str) -> Reply {
        Reply { status, headers: vec![], body: body.to_string(), delay: Duration::ZERO }
    }
    fn header(mut self, k: &str, v: &str) -> Reply {
        self.headers.push((k.into(), v.into()));
        self
    }
    fn delayed(mut self, d: Duration) -> Reply {
        self.delay = d;
        self
    }
}

type Handler = dyn Fn(usize, &Value) -> Reply + Send + Sync;

struct TestServer {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    accept: Option<JoinHandle<()>>,
    /// Request bodies, in arrival order.
    bodies: Arc<Mutex<Vec<Value>>>,
    peak: Arc<AtomicUsize>,
}

impl TestServer {
    fn start(handler: impl Fn(usize, &Value) -> Reply + Send + Sync + 'static) -> TestServer {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        listener.set_nonblocking(true).unwrap();
        let addr = listener.local_addr().unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let bodies = Arc::new(Mutex::new(Vec::new()));
        let peak = Arc::new(AtomicUsize::new(0));
        let in_flight = Arc::new(AtomicUsize::new(0));
        let handler: Arc<Handler> = Arc::new(handler);
        let (stop2, bodies2, peak2) = (stop.clone(), bodies.clone(), peak.clone());
        let accept = std::thread::spawn(move || {
            let deadline = Instant::now() + Duration::from_secs(60);
            while !stop2.load(Ordering::SeqCst) && Instant::now() < deadline {
                match listener.accept() {
                    Ok((s, _)) => {
                        let (h, b, p, f) = (handler.clone(), bodies2.clone(), peak2.clone(), in_flight.clone());
                        std::thread::spawn(move || serve(s, &*h, &b, &p, &f));
                    }
                    Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => std::thread::sleep(Duration::from_millis(2)),
                    Err(_) => break,
                }
            }
        });
        TestServer { addr, stop, accept: Some(accept), bodies, peak }
    }
    fn url(&self) -> String {
        format!("http://{}", self.addr)
    }
    fn requests(&self) -> usize {
        self.bodies.lock().unwrap().len()
    }
}

impl Drop for TestServer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(h) = self.accept.take() {
            let _ = h.join();
        }
    }
}

fn serve(mut s: TcpStream, handler: &Handler, bodies: &Mutex<Vec<Value>>, peak: &AtomicUsize, in_flight: &AtomicUsize) {
    let _ = s.set_nonblocking(false);
    let _ = s.set_read_timeout(Some(Duration::from_secs(5)));
    let mut buf = Vec::new();
    let mut chunk = [0u8; 8192];
    let header_end = loop {
        if let Some(p) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            break p + 4;
        }
        match s.read(&mut chunk) {
            Ok(0) | Err(_) => return,
            Ok(n) => buf.extend_from_slice(&chunk[..n]),
        }
    };
    let head = String::from_utf8_lossy(&buf[..header_end]).to_string();
    let len: usize = head
        .lines()
        .find_map(|l| l.split_once(':').filter(|(k, _)| k.trim().eq_ignore_ascii_case("content-length")).map(|(_, v)| v.trim().parse().unwrap_or(0)))
        .unwrap_or(0);
    while buf.len() < header_end + len {
        match s.read(&mut chunk) {
            Ok(0) | Err(_) => return,
            Ok(n) => buf.extend_from_slice(&chunk[..n]),
        }
    }
    let body: Value = serde_json::from_slice(&buf[header_end..header_end + len]).unwrap_or(Value::Null);
    let now = in_flight.fetch_add(1, Ordering::SeqCst) + 1;
    peak.fetch_max(now, Ordering::SeqCst);
    let idx = {
        let mut b = bodies.lock().unwrap();
        b.push(body.clone());
        b.len() - 1
    };
    let reply = handler(idx, &body);
    std::thread::sleep(reply.delay);
    let mut out = format!("HTTP/1.1 {} X\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n", reply.status, reply.body.len());
    for (k, v) in &reply.headers {
        out.push_str(&format!("{k}: {v}\r\n"));
    }
    out.push_str("\r\n");
    out.push_str(&reply.body);
    in_flight.fetch_sub(1, Ordering::SeqCst);
    let _ = s.write_all(out.as_bytes());
    let _ = s.flush();
}

// -------------------------------------------------------------------------------------------------------------
// Helpers

fn test_cfg(url: &str) -> OpenAiConfig {
    OpenAiConfig {
        url: url.into(),
        model: "test-model".into(),
        connect_timeout_s: 1.0,
        read_timeout_s: 2.0,
        max_retries: 2,
        backoff_initial_s: 0.05,
        backoff_max_s: 0.2,
        max_retry_after_s: 5.0,
        max_tokens: 256,
        concurrency: 4,
        ..Default::default()
    }
}

fn client_vlm(cfg: OpenAiConfig, cache: Option<&std::path::Path>, offline: bool) -> ChatVlm {
    let cache = cache.map(|d| cache::ResponseCache::open(d).unwrap());
    ChatVlm::new(Box::new(OpenAiClient::new(cfg).unwrap()), cache, ChatOptions { offline, ..Default::default() })
}

fn image(w: u32, h: u32, seed: u8) -> RgbImage {
    RgbImage { width: w, height: h, rgb: (0..w * h * 3).map(|i| (i as u8).wrapping_mul(31).wrapping_add(seed)).collect() }
}

fn reval_request() -> RevalidationRequest {
    RevalidationRequest {
        goal: Goal { category: "chair".into(), intrinsic: Some("brown wood".into()), extrinsic: Some("next to a table".into()) },
        views: vec![VlmImage::new(image(32, 24, 1))],
    }
}

const NO_CTX: CallContext = CallContext { anchor: None, seed: 0 };

// -------------------------------------------------------------------------------------------------------------
// Client tests

#[test]
fn vlm_client_good_answer_and_request_shape() {
    let srv = TestServer::start(|_, _| Reply::content(r#"{"s_int": 0.8, "s_ext": 0.6, "reason": "same chair"}"#));
    let vlm = client_vlm(test_cfg(&srv.url()), None, false);
    let a = vlm.ask(&reval_request(), &NO_CTX).unwrap();
    assert_eq!(a, SimilarityAnswer { s_int: 0.8, s_ext: 0.6, reason: "same chair".into() });
    let body = srv.bodies.lock().unwrap()[0].clone();
    assert_eq!(body["model"], "test-model");
    assert_eq!(body["temperature"], 0);
    assert_eq!(body["max_tokens"], 256);
    let content = body["messages"][0]["content"].as_array().unwrap();
    assert_eq!(content[0]["type"], "text");
    assert!(content[0]["text"].as_str().unwrap().contains("Intrinsic attributes: brown wood"));
    assert!(content[1]["image_url"]["url"].as_str().unwrap().starts_with("data:image/png;base64,"));
    let s = vlm.stats();
    assert_eq!(s.per_prompt["revalidation"].calls, 1);
    assert!(s.per_prompt["revalidation"].latency_ms_p50.is_some());
}

#[test]
fn vlm_client_prose_and_code_fences() {
    let srv = TestServer::start(|_, _| {
        Reply::content(
            "Let me look at the candidate.\n```json\n{\"s_int\": 0.35, \"s_ext\": 0.9, \"reason\": \"context matches {mostly}\"}\n```\nI hope this helps!",
        )
    });
    let vlm = client_vlm(test_cfg(&srv.url()), None, false);
    let a = vlm.ask(&reval_request(), &NO_CTX).unwrap();
    assert_eq!((a.s_int, a.s_ext), (0.35, 0.9));
    assert_eq!(srv.requests(), 1);
}

#[test]
fn vlm_client_invalid_json_is_typed_error_after_repair() {
    let srv = TestServer::start(|_, _| Reply::content("I think it is probably the same chair {s_int: high"));
    let vlm = client_vlm(test_cfg(&srv.url()), None, false);
    let e = vlm.ask(&reval_request(), &NO_CTX).unwrap_err();
    assert!(matches!(e, VlmError::BadAnswer { kind: PromptKind::Revalidation, error: ParseError::NoJson(_), .. }), "{e:?}");
    // The original request and one repair turn that carries the bad answer back.
    assert_eq!(srv.requests(), 2);
    let repair = srv.bodies.lock().unwrap()[1].clone();
    assert_eq!(repair["messages"][1]["role"], "assistant");
    assert!(repair["messages"][2]["content"].as_str().unwrap().contains("could not be used"));
    let fb = vlm.ask_or_fallback(&reval_request(), &NO_CTX);
    assert!(fb.is_fallback());
    assert_eq!((fb.answer.s_int, fb.answer.s_ext), (0.0, 0.0));
    assert_eq!(vlm.stats().per_prompt["revalidation"].failures, 2);
}

#[test]
fn vlm_client_out_of_range_scores_rejected_then_repaired() {
    // Always out of range: a typed error.
    let srv = TestServer::start(|_, _| Reply::content(r#"{"s_int": 85, "s_ext": 0.5, "reason": "percent"}"#));
    let vlm = client_vlm(test_cfg(&srv.url()), None, false);
    let e = vlm.ask(&reval_request(), &NO_CTX).unwrap_err();
    match e {
        VlmError::BadAnswer { error: ParseError::OutOfRange { field, value }, .. } => assert_eq!((field.as_str(), value), ("s_int", 85.0)),
        other => panic!("{other:?}"),
    }
    // Out of range once, then corrected after the repair turn.
    let srv =
        TestServer::start(|i, _| if i == 0 { Reply::content(r#"{"likelihood": 1.7}"#) } else { Reply::content(r#"{"likelihood": 0.7, "reason": "ok"}"#) });
    let vlm = client_vlm(test_cfg(&srv.url()), None, false);
    let req = ReexplorationRequest { goal: Goal::category("bed"), anchor_category: "nightstand".into(), views: vec![VlmImage::new(image(8, 8, 2))] };
    assert_eq!(vlm.ask(&req, &NO_CTX).unwrap().likelihood, 0.7);
    assert_eq!(vlm.stats().per_prompt["reexploration"].repairs, 1);
}

#[test]
fn vlm_client_http_500_then_success() {
    let srv =
        TestServer::start(
            |i, _| if i == 0 { Reply::status(500, r#"{"error": {"message": "engine overloaded"}}"#) } else { Reply::content(r#"{"is_match": true}"#) },
        );
    let vlm = client_vlm(test_cfg(&srv.url()), None, false);
    let req = InstanceVerificationRequest { category: "bed".into(), goal_image: VlmImage::new(image(8, 8, 1)), observation: VlmImage::new(image(8, 8, 2)) };
    assert!(vlm.ask(&req, &NO_CTX).unwrap().is_match);
    assert_eq!(srv.requests(), 2);
    assert_eq!(vlm.stats().per_prompt["instance_verification"].retries, 1);
    // 500 on every attempt: typed HTTP error after max_retries.
    let srv = TestServer::start(|_, _| Reply::status(503, "busy"));
    let vlm = client_vlm(test_cfg(&srv.url()), None, false);
    match vlm.ask(&req, &NO_CTX).unwrap_err() {
        VlmError::Http { status: 503, attempts: 3, message } => assert_eq!(message, "busy"),
        other => panic!("{other:?}"),
    }
    // A 4xx is not retried.
    let srv = TestServer::start(|_, _| Reply::status(404, r#"{"error": "model 'test-model' not found"}"#));
    let vlm = client_vlm(test_cfg(&srv.url()), None, false);
    assert!(matches!(vlm.ask(&req, &NO_CTX).unwrap_err(), VlmError::Http { status: 404, attempts: 1, .. }));
    assert_eq!(srv.requests(), 1);
}

#[test]
fn vlm_client_429_honours_retry_after() {
    let srv = TestServer::start(|i, _| if i == 0 { Reply::status(429, "slow down").header("Retry-After", "1") } else { Reply::content("kitchen") });
    let vlm = client_vlm(test_cfg(&srv.url()), None, false);
    let req = ObservationRoomRequest { image: VlmImage::new(image(8, 8, 3)), rooms: default_rooms() };
    let t = Instant::now();
    assert_eq!(vlm.ask(&req, &NO_CTX).unwrap().room.as_deref(), Some("kitchen"));
    let dt = t.elapsed();
    // The backoff alone would be 50 ms; Retry-After asked for 1 s.
    assert!(dt >= Duration::from_millis(950), "retried after {dt:?}");
    assert!(dt < Duration::from_secs(4));
    // Rate-limited on every attempt: a typed error.
    let srv = TestServer::start(|_, _| Reply::status(429, "").header("Retry-After", "0"));
    let vlm = client_vlm(test_cfg(&srv.url()), None, false);
    assert_eq!(vlm.ask(&req, &NO_CTX).unwrap_err(), VlmError::RateLimited { attempts: 3 });
}

#[test]
fn vlm_client_slow_response_times_out() {
    let srv = TestServer::start(|_, _| Reply::content(r#"{"is_match": true}"#).delayed(Duration::from_millis(1500)));
    let cfg = OpenAiConfig { read_timeout_s: 0.25, max_retries: 1, ..test_cfg(&srv.url()) };
    let vlm = client_vlm(cfg, None, false);
    let req = InstanceVerificationRequest { category: "bed".into(), goal_image: VlmImage::new(image(8, 8, 1)), observation: VlmImage::new(image(8, 8, 2)) };
    let t = Instant::now();
    assert_eq!(vlm.ask(&req, &NO_CTX).unwrap_err(), VlmError::Timeout { attempts: 2 });
    assert!(t.elapsed() < Duration::from_millis(1400), "took {:?}", t.elapsed());
    let fb = vlm.ask_or_fallback(&req, &NO_CTX);
    assert!(!fb.answer.is_match && fb.error.unwrap().code() == "timeout");
}

#[test]
fn vlm_client_connection_refused() {
    let port = {
        let l = TcpListener::bind("127.0.0.1:0").unwrap();
        l.local_addr().unwrap().port()
    }; // closed again: nothing listens there now
    let vlm = client_vlm(test_cfg(&format!("http://127.0.0.1:{port}")), None, false);
    let t = Instant::now();
    let e = vlm.ask(&reval_request(), &NO_CTX).unwrap_err();
    assert!(matches!(e, VlmError::Connect { attempts: 3, .. }), "{e:?}");
    assert!(t.elapsed() < Duration::from_secs(3));
    assert_eq!(vlm.stats().per_prompt["revalidation"].errors["connect"], 1);
}

#[test]
fn vlm_client_concurrency_limit_holds_under_16_callers() {
    let srv = TestServer::start(|_, _| Reply::content(r#"{"likelihood": 0.4, "reason": "r"}"#).delayed(Duration::from_millis(80)));
    let vlm: Arc<dyn Vlm> = Arc::new(client_vlm(OpenAiConfig { concurrency: 3, ..test_cfg(&srv.url()) }, None, false));
    let t = Instant::now();
    let handles: Vec<_> = (0..16)
        .map(|k| {
            let vlm = vlm.clone();
            std::thread::spawn(move || {
                let req = PresenceInferenceRequest { goal: Goal::category("bed"), context_objects: vec![format!("lamp{k}")], views: vec![] };
                vlm.ask(&req, &NO_CTX)
            })
        })
        .collect();
    for h in handles {
        assert_eq!(h.join().unwrap().unwrap().likelihood, 0.4);
    }
    let peak = srv.peak.load(Ordering::SeqCst);
    assert!(peak <= 3, "server saw {peak} requests at once");
    assert!(peak >= 2, "requests were not run in parallel (peak {peak})");
    assert_eq!(srv.requests(), 16);
    // 16 requests of 80 ms, 3 at a time: at least 6 rounds.
    assert!(t.elapsed() >= Duration::from_millis(6 * 80 - 20));
    // A limiter can be shared by several clients.
    let shared = Limiter::new(2);
    let a = OpenAiClient::with_limiter(test_cfg(&srv.url()), shared.clone()).unwrap();
    let b = OpenAiClient::with_limiter(test_cfg(&srv.url()), shared.clone()).unwrap();
    assert!(Arc::ptr_eq(a.limiter(), b.limiter()) && shared.max() == 2);
}

// -------------------------------------------------------------------------------------------------------------
// Cache

/// One request of several kinds, answered by a server that picks the answer from the prompt.
fn cache_round(vlm: &dyn Vlm) -> Vec<Value> {
    let img = VlmImage::new(image(16, 12, 9));
    let mut out = Vec::new();
    let room = ObservationRoomRequest { image: img.clone(), rooms: default_rooms() };
    out.push(serde_json::to_value(vlm.ask(&room, &NO_CTX).unwrap()).unwrap());
    out.push(serde_json::to_value(vlm.ask(&reval_request(), &NO_CTX).unwrap()).unwrap());
    let det = ObjectDetectionRequest { image: img.clone(), candidates: vec!["chair".into(), "sofa".into(), "bed".into()], target: "bed".into() };
    out.push(serde_json::to_value(vlm.ask(&det, &NO_CTX).unwrap()).unwrap());
    let co = CooccurringObjectsRequest { category: "bed".into(), max_objects: 4, vocabulary: None };
    out.push(serde_json::to_value(vlm.ask(&co, &NO_CTX).unwrap()).unwrap());
    out
}

fn answer_by_prompt(_: usize, body: &Value) -> Reply {
    let text = body
        .pointer("/messages/0/content/0/text")
        .and_then(|t| t.as_str())
        .or_else(|| body.pointer("/messages/0/content").and_then(|t| t.as_str()))
        .unwrap_or("");
    if text.contains("single most likely room") {
        Reply::content("Bedroom.")
    } else if text.contains("assess a candidate") {
        Reply::content(r#"{"s_int": 0.61, "s_ext": 0.42, "reason": "similar"}"#)
    } else if text.contains("Candidate objects") {
        Reply::content(r#"{"objects": ["chair", "sofa", "unicorn"]}"#)
    } else {
        Reply::content(
            r#"```json
{"objects": ["nightstand", "lamp", "wall", "wardrobe"]}
```"#,
        )
    }
}

#[test]
fn vlm_cache_rerun_without_server_is_identical() {
    let dir = tempfile::tempdir().unwrap();
    let srv = TestServer::start(answer_by_prompt);
    let url = srv.url();
    let first = {
        let vlm = client_vlm(test_cfg(&url), Some(dir.path()), false);
        let a = cache_round(&vlm);
        assert_eq!(vlm.stats().total.cache_hits, 0);
        a
    };
    assert_eq!(srv.requests(), 4);
    assert_eq!(first[2]["objects"], json!(["chair", "sofa", "bed"]));
    assert_eq!(first[2]["dropped"], json!(["unicorn"]));
    assert_eq!(first[3]["objects"], json!(["nightstand", "lamp", "wardrobe"]));
    drop(srv); // the server is gone: any network call would now fail with a connection error
    for offline in [false, true] {
        let vlm = client_vlm(test_cfg(&url), Some(dir.path()), offline);
        assert_eq!(cache_round(&vlm), first);
        let s = vlm.stats();
        assert_eq!((s.total.calls, s.total.cache_hits, s.total.failures), (4, 4, 0));
    }
    // Offline with a miss: a typed error.
    let vlm = client_vlm(test_cfg(&url), Some(dir.path()), true);
    let other = ObservationRoomRequest { image: VlmImage::new(image(16, 12, 10)), rooms: default_rooms() };
    assert!(matches!(vlm.ask(&other, &NO_CTX).unwrap_err(), VlmError::CacheMiss { kind: PromptKind::ObservationRoom, .. }));
    // The key depends on the model.
    let vlm = client_vlm(OpenAiConfig { model: "other-model".into(), ..test_cfg(&url) }, Some(dir.path()), true);
    assert!(matches!(vlm.ask(&reval_request(), &NO_CTX).unwrap_err(), VlmError::CacheMiss { .. }));
    // Offline needs a cache directory.
    let cfg = VlmConfig { offline: true, ..VlmConfig::new_openai(&url, "m") };
    assert!(matches!(build(&cfg).err().unwrap(), VlmError::Config(_)));
}

// -------------------------------------------------------------------------------------------------------------
// Oracle

fn vis(id: u32, category: &str, room: &str, min: [f32; 3], max: [f32; 3], color: &str) -> VisibleInstance {
    let mut attributes = BTreeMap::new();
    attributes.insert("color".to_string(), color.to_string());
    VisibleInstance {
        id,
        category: category.into(),
        room: Some(room.into()),
        attributes,
        aabb_min: Vec3::from_array(min),
        aabb_max: Vec3::from_array(max),
        pixels: 0,
    }
}

/// Brown chair 1 by brown table 3 in the living room; red chair 2; white bed 4 and nightstand 5 in the bedroom.
fn instances() -> Vec<VisibleInstance> {
    vec![
        vis(1, "chair", "living room", [0.0, 0.0, -3.0], [0.5, 0.9, -2.5], "brown"),
        vis(2, "chair", "living room", [3.0, 0.0, -3.0], [3.5, 0.9, -2.5], "red"),
        vis(3, "table", "living room", [0.6, 0.0, -3.2], [1.6, 0.75, -2.4], "brown"),
        vis(4, "bed", "bedroom", [8.0, 0.0, -3.0], [10.0, 0.6, -1.0], "white"),
        vis(5, "nightstand", "bedroom", [7.4, 0.0, -3.0], [7.9, 0.5, -2.5], "white"),
    ]
}

/// A 40×30 view in which the listed instances each fill a band of columns (the first one the centre), with
/// the oracle view the runner would attach: the ids and the visible instances.
fn view(ids: &[u32], seed: u8) -> VlmImage {
    let (w, h) = (40u32, 30u32);
    let mut buf = vec![0u32; (w * h) as usize];
    let bands = [15u32, 0, 30, 8, 23];
    for (k, id) in ids.iter().enumerate() {
        for y in 0..h {
            for x in bands[k]..(bands[k] + 7).min(w) {
                buf[(y * w + x) as usize] = *id;
            }
        }
    }
    let visible: Vec<VisibleInstance> = instances()
        .into_iter()
        .filter(|i| ids.contains(&i.id))
        .map(|mut i| {
            i.pixels = buf.iter().filter(|&&v| v == i.id).count() as u32;
            i
        })
        .collect();
    let o = api::OracleImage { scene: "test".into(), width: w, height: h, instance_ids: buf, visible };
    VlmImage::new(image(w, h, seed)).with_oracle(Some(&o.view()))
}

/// Priors in which chairs share rooms with tables and beds with nightstands.
fn priors() -> priors::PriorSet {
    use priors::RoomContents;
    let r =
        |scene: &str, room: &str, c: &[&str]| RoomContents { scene: scene.into(), room: room.into(), categories: c.iter().map(|x| x.to_string()).collect() };
    priors::PriorSet::from_rooms(&[
        r("a", "living room", &["chair", "table", "sofa"]),
        r("a", "bedroom", &["bed", "nightstand"]),
        r("b", "dining room", &["chair", "table"]),
        r("b", "bedroom", &["bed", "nightstand", "lamp"]),
        r("c", "living room", &["sofa", "tv_monitor", "table", "chair"]),
    ])
}

fn oracle(cfg: OracleConfig) -> OracleVlm {
    OracleVlm::with_priors(cfg, priors())
}

#[test]
fn vlm_oracle_verification_rates() {
    let ctx = CallContext::seeded(0);
    let goal_img = view(&[1, 3], 0);
    let trials = 2000;
    let cfg = OracleConfig::default();
    let (mut tp, mut fp, mut dc_tp, mut dc_fp) = (0, 0, 0, 0);
    let mut conf = [0.0f64; 2]; // summed double-check confidence of (no match, match) answers
    let goal = Goal { category: "chair".into(), intrinsic: Some("color: brown (chair)".into()), extrinsic: Some("in the living room; near table".into()) };
    for seed in 0..trials {
        let vlm = oracle(OracleConfig { seed, ..cfg.clone() });
        let with_goal = InstanceVerificationRequest { category: "chair".into(), goal_image: goal_img.clone(), observation: view(&[1, 3], 1) };
        let with_other = InstanceVerificationRequest { category: "chair".into(), goal_image: goal_img.clone(), observation: view(&[2], 2) };
        tp += vlm.ask(&with_goal, &ctx).unwrap().is_match as u32;
        fp += vlm.ask(&with_other, &ctx).unwrap().is_match as u32;
        let a = vlm.ask(&DoubleCheckRequest { goal: goal.clone(), observation: view(&[1, 3], 1) }, &ctx).unwrap();
        dc_tp += a.is_match as u32;
        conf[a.is_match as usize] += a.confidence.unwrap();
        dc_fp += vlm.ask(&DoubleCheckRequest { goal: goal.clone(), observation: view(&[2], 2) }, &ctx).unwrap().is_match as u32;
    }
    let rate = |n: u32| n as f64 / trials as f64;
    // Binomial σ at n = 2000 and p = 0.9 is 0.0067: allow 4σ. The red chair shares no attribute with the brown
    // goal chair, so it is confused at fp_rate.
    assert!((rate(tp) - cfg.tp_rate).abs() < 0.03, "TP rate {}", rate(tp));
    assert!((rate(fp) - cfg.fp_rate).abs() < 0.03, "FP rate {}", rate(fp));
    // The double check reads G's text against the view: the brown chair by the table fits, the lone red chair not.
    assert!(rate(dc_tp) > 0.95, "double-check TP rate {}", rate(dc_tp));
    assert!(rate(dc_fp) < 0.1, "double-check FP rate {}", rate(dc_fp));
    assert!(conf[1] / dc_tp as f64 > 0.8, "{conf:?}");
    // The episode seed (CallContext::seed) decorrelates draws as the oracle seed does.
    let vlm = oracle(cfg.clone());
    let req = InstanceVerificationRequest { category: "chair".into(), goal_image: goal_img.clone(), observation: view(&[1, 3], 1) };
    let hits = (0..trials).filter(|&s| vlm.ask(&req, &CallContext::seeded(s)).unwrap().is_match).count();
    assert!((hits as f64 / trials as f64 - cfg.tp_rate).abs() < 0.03, "TP rate over episode seeds {hits}/{trials}");
    // No chair in view at all: fp_rate_other.
    let vlm = oracle(OracleConfig { fp_rate_other: 0.0, ..cfg.clone() });
    let none = InstanceVerificationRequest { category: "chair".into(), goal_image: goal_img.clone(), observation: view(&[4, 5], 3) };
    assert!(!vlm.ask(&none, &ctx).unwrap().is_match);
    // Configured rates are the rates: a perfect oracle.
    let perfect = oracle(OracleConfig { tp_rate: 1.0, fp_rate: 0.0, ..cfg });
    for s in 0..50 {
        assert!(
            perfect
                .ask(&InstanceVerificationRequest { category: "chair".into(), goal_image: goal_img.clone(), observation: view(&[1], s) }, &ctx)
                .unwrap()
                .is_match
        );
        assert!(
            !perfect
                .ask(&InstanceVerificationRequest { category: "chair".into(), goal_image: goal_img.clone(), observation: view(&[2], s) }, &ctx)
                .unwrap()
                .is_match
        );
    }
}

#[test]
fn vlm_oracle_presence_comes_from_what_the_views_show_and_the_priors() {
    let goal = Goal { category: "chair".into(), intrinsic: None, extrinsic: Some("next to a table".into()) };
    let (mut table, mut bedroom, mut chair) = (0.0, 0.0, 0.0);
    let n = 300;
    for seed in 0..n {
        let vlm = oracle(OracleConfig { seed, ..Default::default() });
        let ctx = CallContext::seeded(0);
        let r = |ids: &[u32]| ReexplorationRequest { goal: goal.clone(), anchor_category: "table".into(), views: vec![view(ids, 4)] };
        table += vlm.ask(&r(&[3]), &ctx).unwrap().likelihood;
        bedroom += vlm.ask(&r(&[4, 5]), &ctx).unwrap().likelihood;
        chair += vlm.ask(&PresenceInferenceRequest { goal: goal.clone(), context_objects: vec![], views: vec![view(&[2], 4)] }, &ctx).unwrap().likelihood;
    }
    let (table, bedroom, chair) = (table / n as f64, bedroom / n as f64, chair / n as f64);
    // P(chair | table in the room) = (3 + 0.5) / (3 + 1) in the priors; chairs were never in a bedroom.
    assert!(table > 0.7 && bedroom < 0.35, "table {table:.3} bedroom {bedroom:.3}");
    assert!(chair > 0.8, "a chair in view: {chair:.3}");
    // Above and below the paper's τ_ree = 0.5 on average.
    assert!(table > 0.5 && bedroom < 0.5);
    // Without an oracle view the oracle cannot see: a typed error (the agent falls back).
    let blind = ReexplorationRequest { goal, anchor_category: "table".into(), views: vec![VlmImage::new(image(8, 8, 0))] };
    assert!(matches!(oracle(OracleConfig::default()).ask(&blind, &CallContext::default()).unwrap_err(), VlmError::Unanswerable(_)));
}

#[test]
fn vlm_oracle_answers_every_prompt_and_is_deterministic() {
    let ctx = CallContext::seeded(0);
    let vlm = oracle(OracleConfig::default());
    let report = check::run_check(&vlm, image(40, 30, 5));
    // The check image carries no oracle view: prompts about what an image shows are unanswerable; those the
    // priors or the text answer do answer.
    for e in &report.entries {
        let from_priors_or_text = matches!(e.kind, PromptKind::GoalRoom | PromptKind::CooccurringObjects | PromptKind::DescriptionObjects);
        assert_eq!(e.ok, from_priors_or_text, "{:?}", e);
    }
    // With oracle views, every view-based prompt answers from what the view shows.
    let v = view(&[1, 3], 7);
    let room = vlm.ask(&ObservationRoomRequest { image: v.clone(), rooms: default_rooms() }, &ctx).unwrap();
    assert!(room.room.is_some());
    let det = vlm.ask(&ObjectDetectionRequest { image: v.clone(), candidates: vec!["table".into(), "bed".into()], target: "chair".into() }, &ctx).unwrap();
    assert!(det.objects.contains(&"chair".to_string()));
    let perfect =
        oracle(OracleConfig { score_noise: 0.0, attribute_dropout: 0.0, detection_miss: 0.0, fp_rate_other: 0.0, room_error: 0.0, ..Default::default() });
    let det = perfect.ask(&ObjectDetectionRequest { image: v.clone(), candidates: vec!["table".into(), "bed".into()], target: "chair".into() }, &ctx).unwrap();
    assert_eq!(det.objects, vec!["table".to_string(), "chair".to_string()]);
    assert_eq!(perfect.ask(&ObservationRoomRequest { image: v.clone(), rooms: default_rooms() }, &ctx).unwrap().room.as_deref(), Some("living room"));
    // The goal image's target is the instance under its centre (chair 1); its neighbours come from the image.
    let attrs = perfect.ask(&AttributeExtractionRequest { target: "chair".into(), image: Some(v.clone()), text: None }, &ctx).unwrap();
    assert!(attrs.intrinsic.contains("brown") && attrs.extrinsic.contains("living room") && attrs.extrinsic.contains("table"), "{attrs:?}");
    let tc = perfect.ask(&TargetCategoryRequest { image: Some(v.clone()), text: None, categories: vec!["table".into(), "chair".into()] }, &ctx).unwrap();
    assert_eq!(tc.category.as_deref(), Some("chair"), "the instance under the goal image's centre");
    let tc = perfect
        .ask(&TargetCategoryRequest { image: None, text: Some("The table by the brown chair.".into()), categories: vec!["chair".into(), "table".into()] }, &ctx)
        .unwrap();
    assert_eq!(tc.category.as_deref(), Some("table"), "the first category the description names");
    let lm = perfect.ask(&KeyLandmarksRequest { image: v.clone(), target: Some("chair".into()), vocabulary: None }, &ctx).unwrap();
    assert_eq!(lm.objects, vec!["table".to_string()]);
    // Co-occurrence and the goal room come from the priors, not from any scene's layout.
    let co = perfect.ask(&CooccurringObjectsRequest { category: "bed".into(), max_objects: 5, vocabulary: None }, &ctx).unwrap();
    assert_eq!(co.objects, vec!["nightstand".to_string(), "lamp".to_string()]);
    let gr = perfect.ask(&GoalRoomRequest { category: "bed".into(), image: None, text: None, rooms: default_rooms() }, &ctx).unwrap();
    assert_eq!(gr.best(), Some("bedroom"));
    let text = "The brown chair next to the table, near two lamps.";
    let desc = perfect.ask(&DescriptionObjectsRequest { category: "chair".into(), text: text.into(), vocabulary: None }, &ctx).unwrap();
    assert_eq!(desc.objects, vec!["table".to_string(), "lamp".to_string()]);
    let vocab = Some(vec!["lamp".to_string(), "table".to_string(), "bed".to_string()]);
    let desc = perfect.ask(&DescriptionObjectsRequest { category: "chair".into(), text: text.into(), vocabulary: vocab }, &ctx).unwrap();
    assert_eq!(desc.objects, vec!["table".to_string(), "lamp".to_string()]);
    // Re-validation: the view whose chair fits G's attributes and context scores higher.
    let g = Goal { category: "chair".into(), intrinsic: Some("color: brown".into()), extrinsic: Some("near table".into()) };
    let sim_goal = perfect.ask(&RevalidationRequest { goal: g.clone(), views: vec![view(&[1, 3], 1)] }, &ctx).unwrap();
    let sim_other = perfect.ask(&RevalidationRequest { goal: g, views: vec![view(&[2], 1)] }, &ctx).unwrap();
    assert!(sim_goal.s_int > sim_other.s_int && sim_goal.s_ext > sim_other.s_ext, "{sim_goal:?} {sim_other:?}");
    // Same seed and request: the same answer.
    let req = DoubleCheckRequest { goal: Goal::category("chair"), observation: v.clone() };
    assert_eq!(vlm.ask(&req, &ctx).unwrap(), oracle(OracleConfig::default()).ask(&req, &ctx).unwrap());
    let info = build(&VlmConfig::default()).unwrap().info();
    assert_eq!(info.backend, "oracle");
    assert!(info.label().starts_with("oracle (image-grounded, seed 0"), "{}", info.label());
}

/// The oracle sees only what the prompt's images show: two scenes that differ only in where the goal chair
/// stands out of view (behind the camera, or in another room) give the same answers to every prompt, from the
/// same rendered view through the runner's oracle view.
#[test]
fn vlm_oracle_answers_the_same_whatever_the_goal_does_out_of_view() {
    use sim::scene::shapes::{box_mesh, floor_quad, scene_from};
    use sim::scene::{Aabb, Instance, Region, Scene, SemanticScene};
    let scene_with_goal_at = |goal: Aabb| -> Scene {
        let chair = Aabb { min: Vec3::new(-0.3, 0.0, -3.0), max: Vec3::new(0.3, 0.9, -2.4) };
        let table = Aabb { min: Vec3::new(0.5, 0.0, -3.2), max: Vec3::new(1.5, 0.75, -2.4) };
        let meshes = vec![
            floor_quad(-8.0, -8.0, 8.0, 8.0, 0.0, 0),
            box_mesh(chair.min, chair.max, 1, 1),
            box_mesh(table.min, table.max, 2, 3),
            box_mesh(goal.min, goal.max, 1, 2),
        ];
        let mut s = scene_from(meshes, &[[0.6, 0.6, 0.6, 1.0], [0.5, 0.3, 0.2, 1.0], [0.4, 0.25, 0.1, 1.0]]);
        let inst = |id: u32, cat: &str, aabb: Aabb, color: &str| Instance {
            id,
            category: cat.into(),
            raw_category: cat.into(),
            name: format!("{cat}_{id}"),
            region: Some(0),
            aabb,
            attributes: [("color".to_string(), color.to_string())].into_iter().collect(),
        };
        s.semantics = SemanticScene {
            instances: vec![inst(1, "chair", chair, "brown"), inst(2, "chair", goal, "brown"), inst(3, "table", table, "brown")],
            regions: vec![Region { id: 0, name: "living room".into(), aabb: None }],
        };
        s
    };
    let behind = Aabb { min: Vec3::new(-0.3, 0.0, 3.0), max: Vec3::new(0.3, 0.9, 3.6) };
    let far_left = Aabb { min: Vec3::new(-7.0, 0.0, 1.0), max: Vec3::new(-6.4, 0.9, 1.6) };
    let answers = |goal: Aabb| {
        let mut w = crate::testing::TestWorld::new(scene_with_goal_at(goal), 160, 120);
        let (rgb, _, ids) = w.observe(Vec3::ZERO, 0.0);
        assert!(!ids.contains(&2), "the goal chair is out of view");
        let visible = w.oracle_visible(&ids, Vec3::ZERO, 0.0);
        assert!(visible.iter().any(|v| v.id == 1) && visible.iter().all(|v| v.id != 2));
        let o = api::OracleImage { scene: "same".into(), width: 160, height: 120, instance_ids: ids, visible };
        let img = VlmImage::new(RgbImage { width: 160, height: 120, rgb }).with_oracle(Some(&o.view()));
        let r = check::run_check_image(&oracle(OracleConfig::default()), img);
        r.entries.into_iter().map(|e| (e.kind, e.ok, e.answer)).collect::<Vec<_>>()
    };
    let (a, b) = (answers(behind), answers(far_left));
    assert!(a.iter().filter(|e| e.1).count() >= 10, "most prompts answer from the view: {a:?}");
    assert_eq!(a, b);
}

// -------------------------------------------------------------------------------------------------------------
// Templates and validation

#[test]
fn vlm_templates_fill_every_placeholder() {
    let img = VlmImage::new(image(8, 8, 1));
    let g = Goal { category: "bed".into(), intrinsic: Some("white".into()), extrinsic: None };
    let rooms = default_rooms();
    let texts: Vec<(PromptKind, String, usize)> = vec![
        (
            PromptKind::GoalRoom,
            GoalRoomRequest { category: "bed".into(), image: Some(img.clone()), text: None, rooms: rooms.clone() }.render().unwrap().text,
            1,
        ),
        (
            PromptKind::GoalRoom,
            GoalRoomRequest { category: "bed".into(), image: None, text: Some("a white bed".into()), rooms: rooms.clone() }.render().unwrap().text,
            0,
        ),
        (PromptKind::ObservationRoom, ObservationRoomRequest { image: img.clone(), rooms: rooms.clone() }.render().unwrap().text, 1),
        (PromptKind::TargetCategory, TargetCategoryRequest { image: Some(img.clone()), text: None, categories: vec!["bed".into()] }.render().unwrap().text, 1),
        (
            PromptKind::TargetCategory,
            TargetCategoryRequest { image: None, text: Some("a white bed".into()), categories: vec!["bed".into()] }.render().unwrap().text,
            0,
        ),
        (
            PromptKind::InstanceVerification,
            InstanceVerificationRequest { category: "bed".into(), goal_image: img.clone(), observation: img.clone() }.render().unwrap().text,
            2,
        ),
        (PromptKind::DoubleCheck, DoubleCheckRequest { goal: g.clone(), observation: img.clone() }.render().unwrap().text, 1),
        (
            PromptKind::ObjectDetection,
            ObjectDetectionRequest { image: img.clone(), candidates: vec!["bed".into()], target: "bed".into() }.render().unwrap().text,
            1,
        ),
        (PromptKind::KeyLandmarks, KeyLandmarksRequest { image: img.clone(), target: None, vocabulary: Some(vec!["lamp".into()]) }.render().unwrap().text, 1),
        (
            PromptKind::AttributeExtraction,
            AttributeExtractionRequest { target: "bed".into(), image: None, text: Some("a white bed".into()) }.render().unwrap().text,
            0,
        ),
        (
            PromptKind::CandidateSimilarity,
            CandidateSimilarityRequest { goal_text: "a white bed".into(), category: "bed".into(), views: vec![img.clone()] }.render().unwrap().text,
            1,
        ),
        (PromptKind::Revalidation, RevalidationRequest { goal: g.clone(), views: vec![img.clone(), img.clone()] }.render().unwrap().text, 2),
        (PromptKind::PresenceInference, PresenceInferenceRequest { goal: g.clone(), context_objects: vec![], views: vec![] }.render().unwrap().text, 0),
        (
            PromptKind::Reexploration,
            ReexplorationRequest { goal: g.clone(), anchor_category: "lamp".into(), views: vec![img.clone()] }.render().unwrap().text,
            1,
        ),
        (PromptKind::CooccurringObjects, CooccurringObjectsRequest { category: "bed".into(), max_objects: 5, vocabulary: None }.render().unwrap().text, 0),
        (
            PromptKind::DescriptionObjects,
            DescriptionObjectsRequest { category: "bed".into(), text: "a bed by a lamp".into(), vocabulary: None }.render().unwrap().text,
            0,
        ),
    ];
    for (kind, t, _) in &texts {
        assert!(!t.contains("{{") && !t.contains("}}"), "{kind}: unfilled placeholder in\n{t}");
        assert!(t.len() > 80, "{kind}: {t}");
    }
    assert!(texts[11].1.contains("The 2 image(s)") && texts[11].1.contains("Extrinsic attributes: not specified"));
    assert!(texts[0].1.starts_with("You are") && texts[0].1.contains("The first image shows the goal object, a bed"));
    // Every kind is covered.
    for k in PromptKind::ALL {
        assert!(texts.iter().any(|(kind, _, _)| kind == k), "{k} not rendered");
    }
    // Bad requests are typed errors.
    let bad = VlmImage { rgb: Arc::new(RgbImage { width: 4, height: 4, rgb: vec![0; 5] }), oracle: None };
    assert!(matches!(ObservationRoomRequest { image: bad, rooms: rooms.clone() }.render().unwrap_err(), VlmError::InvalidRequest(_)));
    assert!(ObservationRoomRequest { image: img.clone(), rooms: vec![] }.render().is_err());
    assert!(RevalidationRequest { goal: g, views: vec![] }.render().is_err());
}

#[test]
fn vlm_answers_validate() {
    let img = VlmImage::new(image(8, 8, 1));
    let rooms = default_rooms();
    // Goal room: list, sorted, names from the list, probabilities in range.
    let gr = GoalRoomRequest { category: "bed".into(), image: None, text: None, rooms: rooms.clone() };
    let a = gr.parse(r#"[{"room": "Living_Room", "probability": 0.2}, {"room": "bedroom", "probability": 0.95}]"#).unwrap();
    assert_eq!(a.best(), Some("bedroom"));
    assert_eq!(a.rooms[1].room, "living room");
    assert!(matches!(gr.parse(r#"[{"room": "garage", "probability": 0.9}]"#), Err(ParseError::NotAllowed(_))));
    assert!(matches!(gr.parse(r#"[{"room": "bedroom", "probability": 95}]"#), Err(ParseError::OutOfRange { .. })));
    assert!(matches!(gr.parse(""), Err(ParseError::Empty)));
    // Observation room: bare name, quoted, JSON, or one room named in prose.
    let orq = ObservationRoomRequest { image: img.clone(), rooms: rooms.clone() };
    for t in ["kitchen", "Kitchen.", "\"kitchen\"", r#"{"room": "kitchen"}"#, "The robot is most likely in the kitchen.", "```\nkitchen\n```"] {
        assert_eq!(orq.parse(t).unwrap().room.as_deref(), Some("kitchen"), "{t}");
    }
    assert_eq!(orq.parse("This looks like a living room.").unwrap().room.as_deref(), Some("living room"));
    assert!(orq.parse("garage").is_err());
    assert!(orq.parse("either the kitchen or the dining room").is_err());
    // Match: booleans, strings; confidence needed for the double check.
    let iv = InstanceVerificationRequest { category: "bed".into(), goal_image: img.clone(), observation: img.clone() };
    assert!(iv.parse(r#"{"is_match": "yes"}"#).unwrap().is_match);
    assert!(!iv.parse("{'is_match': False}").unwrap().is_match);
    assert!(iv.parse(r#"{"is_match": "maybe"}"#).is_err());
    let dc = DoubleCheckRequest { goal: Goal::category("bed"), observation: img.clone() };
    assert!(matches!(dc.parse(r#"{"is_match": true}"#), Err(ParseError::Field(_))));
    assert_eq!(dc.parse(r#"{"is_match": true, "confidence": "0.8"}"#).unwrap().confidence, Some(0.8));
    // Detection: names from the candidates only, the target always.
    let od = ObjectDetectionRequest { image: img.clone(), candidates: vec!["chair".into(), "tv_monitor".into()], target: "bed".into() };
    let a = od.parse(r#"{"objects": ["chairs", "TV monitor", "dragon"]}"#).unwrap();
    assert_eq!(a.objects, vec!["chair", "tv_monitor", "bed"]);
    assert_eq!(a.dropped, vec!["dragon"]);
    assert_eq!(od.fallback().objects, vec!["chair", "tv_monitor", "bed"]);
    // Landmarks: background filtered, at most 5.
    let kl = KeyLandmarksRequest { image: img.clone(), target: Some("bed".into()), vocabulary: None };
    let a = kl.parse(r#"{"key_objects": ["Wall", "lamp", "bed", "rug", "sofa", "armchair", "desk", "tv"]}"#).unwrap();
    assert_eq!(a.objects, vec!["lamp", "rug", "sofa", "armchair", "desk"]);
    // Attributes: strings or structured values.
    let ae = AttributeExtractionRequest { target: "bed".into(), image: Some(img.clone()), text: None };
    let a = ae.parse(r#"{"intrinsic_attributes": {"color": "white", "material": "wood"}, "extrinsic_attributes": ["in the bedroom", "by a lamp"]}"#).unwrap();
    assert_eq!(a, AttributesAnswer { intrinsic: "color: white; material: wood".into(), extrinsic: "in the bedroom; by a lamp".into() });
    assert!(ae.parse(r#"{"intrinsic_attributes": "white"}"#).is_err());
    // Similarity and presence.
    let cs = CandidateSimilarityRequest { goal_text: "a bed".into(), category: "bed".into(), views: vec![img.clone()] };
    assert!(matches!(cs.parse(r#"{"s_int": -0.1, "s_ext": 0.5}"#), Err(ParseError::OutOfRange { .. })));
    assert!(matches!(cs.parse(r#"{"s_int": 0.5}"#), Err(ParseError::Field(f)) if f == "s_ext"));
    assert_eq!(cs.parse(r#"{"intrinsic_similarity": 0.5, "extrinsic_similarity": 1}"#).unwrap().s_ext, 1.0);
    let pi = PresenceInferenceRequest { goal: Goal::category("bed"), context_objects: vec![], views: vec![] };
    assert!(matches!(pi.parse(r#"{"likelihood": "NaN"}"#), Err(ParseError::Field(_))));
    // C_LLM lists: the category itself and background dropped, vocabulary enforced.
    let co = CooccurringObjectsRequest { category: "bed".into(), max_objects: 2, vocabulary: Some(vec!["nightstand".into(), "lamp".into(), "rug".into()]) };
    let a = co.parse(r#"["beds", "Nightstands", "pillow", "lamp", "rug"]"#).unwrap();
    assert_eq!(a.objects, vec!["nightstand", "lamp"]);
    assert_eq!(a.dropped, vec!["beds", "pillow"]);
}

/// Answers each prompt kind as a well-behaved model would, keyed on a phrase of its template.
fn answer_every_kind(_: usize, body: &Value) -> Reply {
    let text = body.pointer("/messages/0/content/0/text").and_then(|t| t.as_str()).unwrap_or("");
    let table = [
        ("estimate the most likely room types", r#"[{"room": "living room", "probability": 0.8}]"#),
        ("single most likely room", "living room"),
        ("Which kind of object is the navigation target", "The target is a chair."),
        ("same object instance appears in both", "```json\n{\"is_match\": false}\n```"),
        ("truly present", r#"{"is_match": true, "confidence": 0.77}"#),
        ("Candidate objects", r#"{"objects": ["sofa", "table"]}"#),
        ("landmark objects", r#"{"key_objects": ["sofa", "table", "plant", "wall"]}"#),
        ("intrinsic attributes (appearance", r#"{"intrinsic_attributes": "brown wooden chair", "extrinsic_attributes": "by the table"}"#),
        ("Evaluate how well the candidate matches", r#"{"s_int": 0.7, "s_ext": 0.4, "reason": "x"}"#),
        ("assess a candidate object", r#"{"s_int": 0.6, "s_ext": 0.5, "reason": "y"}"#),
        ("exists nearby but is currently unseen", r#"{"likelihood": 0.3, "reason": "z"}"#),
        ("nearby but out of view", r#"{"likelihood": 0.65, "reason": "w"}"#),
        ("commonly found near", r#"{"objects": ["nightstand", "lamp"]}"#),
        ("other objects named in the description", r#"{"objects": ["table", "plant", "sofa"]}"#),
    ];
    Reply::content(table.iter().find(|(k, _)| text.contains(k)).map(|(_, a)| *a).unwrap_or("no idea"))
}

#[test]
fn vlm_check_every_prompt_over_http() {
    let srv = TestServer::start(answer_every_kind);
    let vlm = client_vlm(test_cfg(&srv.url()), None, false);
    let report = check::run_check(&vlm, image(64, 48, 3));
    assert_eq!(report.passed(), PromptKind::ALL.len(), "{}", report.to_text());
    assert_eq!(srv.requests(), PromptKind::ALL.len());
    assert!(report.to_text().ends_with("parsed=14/14"));
    assert_eq!(report.stats.total.calls, 14);
    assert_eq!(report.stats.per_prompt.len(), 14);
}

#[test]
fn vlm_errors_serialize_for_episode_records() {
    let errs = [
        VlmError::Timeout { attempts: 2 },
        VlmError::Connect { attempts: 1, message: "refused".into() },
        VlmError::RateLimited { attempts: 4 },
        VlmError::Http { status: 500, attempts: 4, message: "x".into() },
        VlmError::Protocol("p".into()),
        VlmError::BadAnswer { kind: PromptKind::GoalRoom, error: ParseError::OutOfRange { field: "probability".into(), value: 95.0 }, snippet: "[…]".into() },
        VlmError::CacheMiss { kind: PromptKind::Revalidation, key: "ab".into() },
        VlmError::InvalidRequest("i".into()),
        VlmError::Unanswerable("u".into()),
        VlmError::Config("c".into()),
    ];
    for e in &errs {
        let v = serde_json::to_value(e).unwrap_or_else(|err| panic!("{e:?}: {err}"));
        assert_eq!(v["code"], e.code(), "{v}");
    }
    let v = serde_json::to_value(&errs[5]).unwrap();
    assert_eq!(v["detail"]["error"]["reason"], "out_of_range");
    assert_eq!(VlmConfig::default().parse_retries, 1);
}

/// The double check on the bundled TN episodes' real descriptions and the homes' real annotations (Sweet Home
/// 3D: `catalog_id`, `color`, `size_m`, `type`): a noiseless oracle shown the goal instance alone accepts it at
/// the paper's τ_t = 0.7, and rejects every other instance of its category that has another colour or stands in
/// another type of room. (Before the intrinsic match ignored unmentioned attributes, the goal itself scored ≈ 0.5: its
/// id, size and type are never in the text.)
#[test]
fn oracle_double_check_accepts_the_described_instance_and_rejects_look_alikes() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let ds = bench::task::Dataset::load(&root.join("episodes/tn/val_mini")).unwrap();
    // The bundled priors, as runs use them (they know the homes' room types).
    let perfect = OracleVlm::new(OracleConfig {
        score_noise: 0.0,
        attribute_dropout: 0.0,
        detection_miss: 0.0,
        fp_rate_other: 0.0,
        room_error: 0.0,
        ..Default::default()
    })
    .unwrap();
    let ctx = CallContext::seeded(0);
    let (mut goals, mut others) = (0, 0);
    for ep in &ds.episodes {
        let stem = ep.scene_stem();
        let sem: Value = serde_json::from_str(&std::fs::read_to_string(root.join(format!("scenes/{stem}/{stem}.semantic.json"))).unwrap()).unwrap();
        let rooms: BTreeMap<u64, String> =
            sem["regions"].as_array().unwrap().iter().map(|r| (r["id"].as_u64().unwrap(), r["name"].as_str().unwrap_or("").to_lowercase())).collect();
        let inst = |v: &Value| {
            let p = |k: &str| Vec3::from_array(serde_json::from_value::<[f32; 3]>(v["aabb"][k].clone()).unwrap());
            VisibleInstance {
                id: v["id"].as_u64().unwrap() as u32,
                category: v["category"].as_str().unwrap().into(),
                room: v["region"].as_u64().and_then(|r| rooms.get(&r)).cloned(),
                attributes: serde_json::from_value(v["attributes"].clone()).unwrap(),
                aabb_min: p("min"),
                aabb_max: p("max"),
                pixels: 0,
            }
        };
        let all: Vec<VisibleInstance> = sem["instances"].as_array().unwrap().iter().map(inst).collect();
        let goal_id: u32 = ep.goal_object_id.as_deref().unwrap().parse().unwrap();
        let g = all.iter().find(|i| i.id == goal_id).unwrap();
        let text = &ds.text_goals[&ep.goal_key().unwrap()];
        let full = format!("{} {}", text.intrinsic_attributes, text.extrinsic_attributes);
        let goal = Goal { category: g.category.clone(), intrinsic: Some(full.clone()), extrinsic: Some(full.clone()) };
        let check = |i: &VisibleInstance| {
            let a = perfect.ask(&DoubleCheckRequest { goal: goal.clone(), observation: alone(i) }, &ctx).unwrap();
            a.is_match && a.confidence.unwrap() >= 0.7
        };
        assert!(check(g), "{}: the goal {} ({:?}, {:?}) fails the double check of \"{full}\"", ep.key(), g.id, g.attributes, g.room);
        goals += 1;
        for o in all.iter().filter(|o| o.id != g.id && o.category == g.category) {
            // Another bedroom of the same home is not something a view shows ("bedroom #2" vs "#3"): room types.
            let rt = |i: &VisibleInstance| i.room.as_deref().map(priors::room_type);
            if o.attributes.get("color") != g.attributes.get("color") || rt(o) != rt(g) {
                assert!(!check(o), "{}: {} ({:?}, {:?}) passes for \"{full}\"", ep.key(), o.id, o.attributes, o.room);
                others += 1;
            }
        }
    }
    assert!(goals >= 20 && others > 0, "{goals} goals, {others} look-alikes");
}

/// A 40×30 view filled by one instance, with its oracle view.
fn alone(i: &VisibleInstance) -> VlmImage {
    let (w, h) = (40u32, 30u32);
    let buf = vec![i.id; (w * h) as usize];
    let v = VisibleInstance { pixels: w * h, ..i.clone() };
    let o = api::OracleImage { scene: "test".into(), width: w, height: h, instance_ids: buf, visible: vec![v] };
    VlmImage::new(image(w, h, 0)).with_oracle(Some(&o.view()))
}
