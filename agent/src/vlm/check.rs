//! `mcnav vlm check`: one call of each prompt kind with one image, reporting which answers parse and the latency.

use super::*;
use std::fmt::Write as _;
use std::time::Instant;

#[derive(Clone, Debug, Serialize)]
pub struct CheckEntry {
    pub kind: PromptKind,
    pub ok: bool,
    pub latency_ms: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub answer: Option<serde_json::Value>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

#[derive(Clone, Debug, Serialize)]
pub struct CheckReport {
    pub backend: String,
    pub entries: Vec<CheckEntry>,
    pub stats: StatsSnapshot,
}

impl CheckReport {
    pub fn passed(&self) -> usize {
        self.entries.iter().filter(|e| e.ok).count()
    }
    /// A table, then `parsed=N/M`.
    pub fn to_text(&self) -> String {
        let mut s = format!("backend: {}\n", self.backend);
        let _ = writeln!(s, "{:<22} {:>6} {:>9}  answer / error", "prompt", "parsed", "ms");
        for e in &self.entries {
            let detail = match (&e.answer, &e.error) {
                (Some(a), _) => a.to_string(),
                (None, Some(err)) => err.clone(),
                _ => String::new(),
            };
            let detail: String = detail.chars().take(110).collect();
            let _ = writeln!(s, "{:<22} {:>6} {:>9.0}  {detail}", e.kind.as_str(), if e.ok { "yes" } else { "NO" }, e.latency_ms);
        }
        let _ = write!(s, "parsed={}/{}", self.passed(), self.entries.len());
        s
    }
}

/// Sends one request of every [`PromptKind`] (the image stands in for every view, goal image included).
pub fn run_check(vlm: &dyn Vlm, image: RgbImage) -> CheckReport {
    run_check_image(vlm, VlmImage::new(image))
}

/// [`run_check`] with a prepared image (e.g. one carrying an oracle view).
pub fn run_check_image(vlm: &dyn Vlm, img: VlmImage) -> CheckReport {
    let rooms = default_rooms();
    let goal = Goal { category: "chair".into(), intrinsic: Some("a brown wooden chair".into()), extrinsic: Some("in the living room, next to a table".into()) };
    let text = "a brown wooden chair next to the dining table, near a plant and a sofa";
    let cands: Vec<String> = ["chair", "sofa", "table", "bed", "plant", "tv_monitor", "toilet"].iter().map(|s| s.to_string()).collect();
    let ctx = CallContext::seeded(0);
    let mut entries = Vec::new();
    let mut run = |kind: PromptKind, f: &mut dyn FnMut() -> Result<serde_json::Value, VlmError>| {
        let t = Instant::now();
        let r = f();
        let latency_ms = t.elapsed().as_secs_f64() * 1e3;
        entries.push(match r {
            Ok(v) => CheckEntry { kind, ok: true, latency_ms, answer: Some(v), error: None },
            Err(e) => CheckEntry { kind, ok: false, latency_ms, answer: None, error: Some(e.to_string()) },
        });
    };
    fn j<T: Serialize>(r: Result<T, VlmError>) -> Result<serde_json::Value, VlmError> {
        r.map(|a| serde_json::to_value(a).unwrap_or_default())
    }
    for &kind in PromptKind::ALL {
        let views = vec![img.clone()];
        match kind {
            PromptKind::GoalRoom => {
                run(kind, &mut || j(vlm.ask(&GoalRoomRequest { category: "chair".into(), image: Some(img.clone()), text: None, rooms: rooms.clone() }, &ctx)))
            }
            PromptKind::ObservationRoom => run(kind, &mut || j(vlm.ask(&ObservationRoomRequest { image: img.clone(), rooms: rooms.clone() }, &ctx))),
            PromptKind::TargetCategory => {
                run(kind, &mut || j(vlm.ask(&TargetCategoryRequest { image: Some(img.clone()), text: None, categories: cands.clone() }, &ctx)))
            }
            PromptKind::InstanceVerification => {
                run(
                    kind,
                    &mut || j(vlm.ask(&InstanceVerificationRequest { category: "chair".into(), goal_image: img.clone(), observation: img.clone() }, &ctx)),
                )
            }
            PromptKind::DoubleCheck => run(kind, &mut || j(vlm.ask(&DoubleCheckRequest { goal: goal.clone(), observation: img.clone() }, &ctx))),
            PromptKind::ObjectDetection => {
                run(kind, &mut || j(vlm.ask(&ObjectDetectionRequest { image: img.clone(), candidates: cands.clone(), target: "chair".into() }, &ctx)))
            }
            PromptKind::KeyLandmarks => {
                run(kind, &mut || j(vlm.ask(&KeyLandmarksRequest { image: img.clone(), target: Some("chair".into()), vocabulary: None }, &ctx)))
            }
            PromptKind::AttributeExtraction => {
                run(kind, &mut || j(vlm.ask(&AttributeExtractionRequest { target: "chair".into(), image: Some(img.clone()), text: None }, &ctx)))
            }
            PromptKind::CandidateSimilarity => {
                run(kind, &mut || j(vlm.ask(&CandidateSimilarityRequest { goal_text: text.into(), category: "chair".into(), views: views.clone() }, &ctx)))
            }
            PromptKind::Revalidation => run(kind, &mut || j(vlm.ask(&RevalidationRequest { goal: goal.clone(), views: views.clone() }, &ctx))),
            PromptKind::PresenceInference => run(kind, &mut || {
                j(vlm.ask(&PresenceInferenceRequest { goal: goal.clone(), context_objects: vec!["table".into(), "plant".into()], views: views.clone() }, &ctx))
            }),
            PromptKind::Reexploration => {
                run(kind, &mut || j(vlm.ask(&ReexplorationRequest { goal: goal.clone(), anchor_category: "table".into(), views: views.clone() }, &ctx)))
            }
            PromptKind::CooccurringObjects => {
                run(kind, &mut || j(vlm.ask(&CooccurringObjectsRequest { category: "bed".into(), max_objects: 5, vocabulary: None }, &ctx)))
            }
            PromptKind::DescriptionObjects => {
                run(kind, &mut || j(vlm.ask(&DescriptionObjectsRequest { category: "chair".into(), text: text.into(), vocabulary: None }, &ctx)))
            }
        }
    }
    CheckReport { backend: vlm.info().label(), entries, stats: vlm.stats() }
}
