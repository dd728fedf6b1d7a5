//! VLM layer tests: the OpenAI-compatible client against a scripted HTTP server on 127.0.0.1 started by each test,
//! the response cache, and every prompt's rendering and validation (the oracle VLM's tests: `tests/oracle.rs`). Everything is loopback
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

mod oracle;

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
