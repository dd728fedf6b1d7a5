//! The requests: one type per prompt, each rendering its template with its images and parsing its answer,
//! and each with its fallback when no answer parses.

use super::answers::*;
use super::*;

fn vocabulary_line(v: &Option<Vec<String>>) -> String {
    match v {
        Some(list) if !list.is_empty() => fill(tpl::VOCABULARY, &[("names", &list.join(", "))]),
        _ => String::new(),
    }
}

fn check_images<'a>(imgs: impl IntoIterator<Item = &'a VlmImage>) -> Result<Vec<&'a VlmImage>, VlmError> {
    let v: Vec<&VlmImage> = imgs.into_iter().collect();
    for i in &v {
        i.validate()?;
    }
    Ok(v)
}

fn need_nonempty(what: &str, v: &[impl AsRef<str>]) -> Result<(), VlmError> {
    if v.iter().all(|s| s.as_ref().trim().is_empty()) {
        return Err(VlmError::InvalidRequest(format!("{what} is empty")));
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------------------------
// Requests

/// Goal Room Recognition: the rooms the goal is most likely in. The goal is given by its image (IIN), its text
/// (TN) or only its category (ON). **Fallback**: no rooms (no room prior).
#[derive(Clone, Debug)]
pub struct GoalRoomRequest {
    pub category: String,
    pub image: Option<VlmImage>,
    pub text: Option<String>,
    pub rooms: Vec<String>,
}

impl GoalRoomRequest {
    pub(super) fn render_prompt(&self) -> Result<Rendered<'_>, VlmError> {
        need_nonempty("room list", &self.rooms)?;
        let goal = match (&self.image, &self.text) {
            (Some(_), _) => fill(tpl::GOAL_IMAGE, &[("category", &self.category)]),
            (None, Some(t)) => fill(tpl::GOAL_TEXT, &[("category", &self.category), ("text", t)]),
            (None, None) => fill(tpl::GOAL_CATEGORY, &[("category", &self.category)]),
        };
        Ok(Rendered {
            text: fill(tpl::GOAL_ROOM, &[("goal", &goal), ("rooms", &self.rooms.join(", "))]),
            images: check_images(self.image.iter())?,
            format: AnswerFormat::Json,
        })
    }
    pub(super) fn parse_answer(&self, text: &str) -> Result<GoalRoomAnswer, ParseError> {
        if text.trim().is_empty() {
            return Err(ParseError::Empty);
        }
        let items: Vec<Value> = match json::extract(text, Want::Any) {
            Some(Value::Array(a)) => a,
            Some(Value::Object(o)) => match field(&o, &["rooms", "room_types", "answer"]) {
                Some(Value::Array(a)) => a.clone(),
                _ => vec![Value::Object(o)],
            },
            _ => return Err(ParseError::NoJson("list".into())),
        };
        let mut rooms: Vec<RoomProbability> = Vec::new();
        for it in &items {
            let o = it.as_object().ok_or_else(|| ParseError::Field("room".into()))?;
            let name = field(o, &["room", "room_type", "name"]).and_then(|v| v.as_str()).ok_or_else(|| ParseError::Field("room".into()))?;
            let room = match_allowed(name, &self.rooms).ok_or_else(|| ParseError::NotAllowed(name.to_string()))?;
            let p = score(o, &["probability", "prob", "score", "likelihood"])?;
            match rooms.iter_mut().find(|r| &r.room == room) {
                Some(r) => r.probability = r.probability.max(p),
                None => rooms.push(RoomProbability { room: room.clone(), probability: p }),
            }
        }
        if rooms.is_empty() {
            return Err(ParseError::Field("room".into()));
        }
        rooms.sort_by(|a, b| b.probability.total_cmp(&a.probability));
        Ok(GoalRoomAnswer { rooms })
    }
    pub(super) fn fallback_answer(&self) -> GoalRoomAnswer {
        GoalRoomAnswer::default()
    }
}

/// One name from `allowed` in an answer: JSON (`{"<key>": …}` for one of `keys`, `["…"]`, `[{"<key>": …}]`), a
/// bare name (first line, code fences dropped), or prose naming exactly one allowed name (the longest name wins
/// over one it contains, e.g. "living room" over "room"; two different names are ambiguous).
fn parse_one_of(text: &str, allowed: &[String], keys: &[&str]) -> Result<String, ParseError> {
    let t = text.trim();
    if t.is_empty() {
        return Err(ParseError::Empty);
    }
    if let Some(v) = json::extract(t, Want::Any) {
        let name = match &v {
            Value::Object(o) => field(o, keys).and_then(|v| v.as_str()).map(str::to_string),
            Value::Array(a) => a.first().and_then(|x| {
                x.as_str().map(str::to_string).or_else(|| x.as_object().and_then(|o| field(o, keys)).and_then(|v| v.as_str()).map(str::to_string))
            }),
            _ => None,
        };
        if let Some(n) = name {
            return match_allowed(&n, allowed).cloned().ok_or(ParseError::NotAllowed(n));
        }
    }
    let unfenced = t.trim_matches('`').trim();
    let first_line = unfenced.lines().map(str::trim).find(|l| !l.is_empty()).unwrap_or("");
    if let Some(r) = match_allowed(first_line, allowed).or_else(|| match_allowed(unfenced, allowed)) {
        return Ok(r.clone());
    }
    let hay = format!(" {} ", norm_name(&t.replace(|c: char| !c.is_alphanumeric() && c != '_' && c != '-', " ")));
    let mut found: Vec<&String> = allowed.iter().filter(|r| hay.contains(&format!(" {} ", norm_name(r)))).collect();
    found.sort_by_key(|r| std::cmp::Reverse(norm_name(r).len()));
    let longest: Vec<&String> = found.iter().copied().filter(|r| !found.iter().any(|o| o != r && norm_name(o).contains(&norm_name(r)))).collect();
    match longest.as_slice() {
        [one] => Ok((*one).clone()),
        _ => Err(ParseError::NotAllowed(first_line.chars().take(60).collect())),
    }
}

/// The goal's category from its goal image (IIN) or description (TN), one of `categories`. **Fallback**:
/// `category: None` (the agent then runs its detector on the goal image, or reads the description itself).
#[derive(Clone, Debug)]
pub struct TargetCategoryRequest {
    pub image: Option<VlmImage>,
    pub text: Option<String>,
    pub categories: Vec<String>,
}

impl TargetCategoryRequest {
    pub(super) fn render_prompt(&self) -> Result<Rendered<'_>, VlmError> {
        need_nonempty("category list", &self.categories)?;
        let (goal, images) = match (&self.image, &self.text) {
            (Some(img), _) => ("The image shows the navigation target, the object at its centre.".to_string(), check_images([img])?),
            (None, Some(t)) => (format!("The navigation target is described as: \"{t}\""), Vec::new()),
            (None, None) => return Err(VlmError::InvalidRequest("target category needs a goal image or a description".into())),
        };
        Ok(Rendered { text: fill(tpl::TARGET_CATEGORY, &[("goal", &goal), ("categories", &self.categories.join(", "))]), images, format: AnswerFormat::Text })
    }
    pub(super) fn parse_answer(&self, text: &str) -> Result<TargetCategoryAnswer, ParseError> {
        parse_one_of(text, &self.categories, &["category", "object", "answer", "target"]).map(|c| TargetCategoryAnswer { category: Some(c) })
    }
    pub(super) fn fallback_answer(&self) -> TargetCategoryAnswer {
        TargetCategoryAnswer { category: None }
    }
}

/// Observation Room Recognition: the single room of the current view (a bare room name, or JSON `{"room": …}`).
/// **Fallback**: `room: None` (unknown).
#[derive(Clone, Debug)]
pub struct ObservationRoomRequest {
    pub image: VlmImage,
    pub rooms: Vec<String>,
}

impl ObservationRoomRequest {
    pub(super) fn render_prompt(&self) -> Result<Rendered<'_>, VlmError> {
        need_nonempty("room list", &self.rooms)?;
        Ok(Rendered {
            text: fill(tpl::OBSERVATION_ROOM, &[("rooms", &self.rooms.join(", "))]),
            images: check_images([&self.image])?,
            format: AnswerFormat::Text,
        })
    }
    pub(super) fn parse_answer(&self, text: &str) -> Result<ObservationRoomAnswer, ParseError> {
        parse_one_of(text, &self.rooms, &["room", "room_type", "answer"]).map(|room| ObservationRoomAnswer { room: Some(room) })
    }
    pub(super) fn fallback_answer(&self) -> ObservationRoomAnswer {
        ObservationRoomAnswer { room: None }
    }
}

/// Instance Verification: is the instance of the goal image the one in the current view? **Fallback**: `false`
/// (an unverified candidate is never committed to).
#[derive(Clone, Debug)]
pub struct InstanceVerificationRequest {
    pub category: String,
    pub goal_image: VlmImage,
    pub observation: VlmImage,
}

impl InstanceVerificationRequest {
    pub(super) fn render_prompt(&self) -> Result<Rendered<'_>, VlmError> {
        Ok(Rendered {
            text: fill(tpl::INSTANCE_VERIFICATION, &[("category", &self.category)]),
            images: check_images([&self.goal_image, &self.observation])?,
            format: AnswerFormat::Json,
        })
    }
    pub(super) fn parse_answer(&self, text: &str) -> Result<MatchAnswer, ParseError> {
        parse_match(text, false)
    }
    pub(super) fn fallback_answer(&self) -> MatchAnswer {
        MatchAnswer { is_match: false, confidence: None }
    }
}

/// The IIN/TN double check of §4.5: is the goal G truly present in the current view? **Fallback**: `false`,
/// confidence 0.
#[derive(Clone, Debug)]
pub struct DoubleCheckRequest {
    pub goal: Goal,
    pub observation: VlmImage,
}

impl DoubleCheckRequest {
    pub(super) fn render_prompt(&self) -> Result<Rendered<'_>, VlmError> {
        Ok(Rendered {
            text: fill(
                tpl::DOUBLE_CHECK,
                &[("category", &self.goal.category), ("intrinsic", self.goal.intrinsic_text()), ("extrinsic", self.goal.extrinsic_text())],
            ),
            images: check_images([&self.observation])?,
            format: AnswerFormat::Json,
        })
    }
    pub(super) fn parse_answer(&self, text: &str) -> Result<MatchAnswer, ParseError> {
        parse_match(text, true)
    }
    pub(super) fn fallback_answer(&self) -> MatchAnswer {
        MatchAnswer { is_match: false, confidence: Some(0.0) }
    }
}

/// Image-to-Object Detection: the candidates visible in the view; the target is always in the answer (the
/// paper's contract: the list drives the open-vocabulary detector, which must always look for the target).
/// Names outside the candidate list are dropped (listed in `dropped`). **Fallback**: every candidate plus the
/// target (the detector then looks for all of them).
#[derive(Clone, Debug)]
pub struct ObjectDetectionRequest {
    pub image: VlmImage,
    pub candidates: Vec<String>,
    pub target: String,
}

impl ObjectDetectionRequest {
    pub(super) fn allowed(&self) -> Vec<String> {
        let mut a = self.candidates.clone();
        if match_allowed(&self.target, &a).is_none() {
            a.push(self.target.clone());
        }
        a
    }
    pub(super) fn render_prompt(&self) -> Result<Rendered<'_>, VlmError> {
        need_nonempty("candidate list", &self.candidates)?;
        Ok(Rendered {
            text: fill(tpl::OBJECT_DETECTION, &[("candidates", &self.allowed().join(", ")), ("target", &self.target)]),
            images: check_images([&self.image])?,
            format: AnswerFormat::Json,
        })
    }
    pub(super) fn parse_answer(&self, text: &str) -> Result<ObjectListAnswer, ParseError> {
        let raw = list_answer(text, &["objects", "visible_objects", "detected_objects"])?;
        let allowed = self.allowed();
        let mut ans = validate_names(raw, Some(&allowed), false, None, usize::MAX);
        let target = match_allowed(&self.target, &allowed).cloned().unwrap_or_else(|| self.target.clone());
        if !ans.objects.contains(&target) {
            ans.objects.push(target);
        }
        Ok(ans)
    }
    pub(super) fn fallback_answer(&self) -> ObjectListAnswer {
        ObjectListAnswer { objects: self.allowed(), dropped: vec![] }
    }
}

/// Key Landmark Object Generation: 3–5 landmark objects in the image (background items filtered out; at most
/// [`MAX_KEY_LANDMARKS`] kept; restricted to `vocabulary` when given). For IIN this is C_LLM from the goal image.
/// **Fallback**: no objects (C_cog = C_base).
#[derive(Clone, Debug)]
pub struct KeyLandmarksRequest {
    pub image: VlmImage,
    /// The goal category, when the image is a goal image (the target itself is not a landmark).
    pub target: Option<String>,
    pub vocabulary: Option<Vec<String>>,
}

impl KeyLandmarksRequest {
    pub(super) fn render_prompt(&self) -> Result<Rendered<'_>, VlmError> {
        let subject = match &self.target {
            Some(t) => format!("the goal object, a {t}"),
            None => "the robot's current position".to_string(),
        };
        Ok(Rendered {
            text: fill(tpl::KEY_LANDMARKS, &[("subject", &subject), ("vocabulary", &vocabulary_line(&self.vocabulary))]),
            images: check_images([&self.image])?,
            format: AnswerFormat::Json,
        })
    }
    pub(super) fn parse_answer(&self, text: &str) -> Result<ObjectListAnswer, ParseError> {
        let raw = list_answer(text, &["key_objects", "objects", "landmarks"])?;
        Ok(validate_names(raw, self.vocabulary.as_deref(), true, self.target.as_deref(), MAX_KEY_LANDMARKS))
    }
    pub(super) fn fallback_answer(&self) -> ObjectListAnswer {
        ObjectListAnswer::default()
    }
}

/// Target Attribute Extraction: a_int and a_ext of the target, from the goal image (IIN) or from the description
/// (TN). Exactly one of `image` / `text` is used (the image when both are set). **Fallback**: empty attributes (G
/// reduces to the category, as for ON).
#[derive(Clone, Debug)]
pub struct AttributeExtractionRequest {
    pub target: String,
    pub image: Option<VlmImage>,
    pub text: Option<String>,
}

impl AttributeExtractionRequest {
    pub(super) fn render_prompt(&self) -> Result<Rendered<'_>, VlmError> {
        match (&self.image, &self.text) {
            (Some(img), _) => Ok(Rendered {
                text: fill(tpl::ATTRIBUTE_EXTRACTION_IMAGE, &[("target", &self.target)]),
                images: check_images([img])?,
                format: AnswerFormat::Json,
            }),
            (None, Some(t)) => Ok(Rendered {
                text: fill(tpl::ATTRIBUTE_EXTRACTION_TEXT, &[("target", &self.target), ("text", t)]),
                images: vec![],
                format: AnswerFormat::Json,
            }),
            (None, None) => Err(VlmError::InvalidRequest("attribute extraction needs a goal image or a description".into())),
        }
    }
    pub(super) fn parse_answer(&self, text: &str) -> Result<AttributesAnswer, ParseError> {
        let o = object(text)?;
        let get = |keys: &[&str]| field(&o, keys).and_then(text_value).ok_or_else(|| ParseError::Field(keys[0].into()));
        let intrinsic = get(&["intrinsic_attributes", "intrinsic", "a_int"])?;
        let extrinsic = get(&["extrinsic_attributes", "extrinsic", "a_ext"])?;
        let cap = |s: String| s.chars().take(400).collect::<String>();
        Ok(AttributesAnswer { intrinsic: cap(intrinsic), extrinsic: cap(extrinsic) })
    }
    pub(super) fn fallback_answer(&self) -> AttributesAnswer {
        AttributesAnswer::default()
    }
}

/// Candidate Similarity Estimation: a text goal description vs a candidate's views → s_int, s_ext ∈ [0, 1] and a
/// reason. **Fallback**: 0, 0 (ℓ_rev then stays below τ_rev: no re-validation trip).
#[derive(Clone, Debug)]
pub struct CandidateSimilarityRequest {
    pub goal_text: String,
    pub category: String,
    /// Candidate views, best first.
    pub views: Vec<VlmImage>,
}

impl CandidateSimilarityRequest {
    pub(super) fn render_prompt(&self) -> Result<Rendered<'_>, VlmError> {
        if self.views.is_empty() {
            return Err(VlmError::InvalidRequest("candidate similarity needs at least one view".into()));
        }
        Ok(Rendered {
            text: fill(tpl::CANDIDATE_SIMILARITY, &[("goal_text", &self.goal_text), ("category", &self.category), ("n_views", &self.views.len().to_string())]),
            images: check_images(&self.views)?,
            format: AnswerFormat::Json,
        })
    }
    pub(super) fn parse_answer(&self, text: &str) -> Result<SimilarityAnswer, ParseError> {
        parse_similarity(text)
    }
    pub(super) fn fallback_answer(&self) -> SimilarityAnswer {
        SimilarityAnswer { s_int: 0.0, s_ext: 0.0, reason: "fallback".into() }
    }
}

/// Goal re-validation (§4.4, Prompt_rev): G vs a candidate node's best view(s) → s_int, s_ext, reason.
/// **Fallback**: 0, 0.
#[derive(Clone, Debug)]
pub struct RevalidationRequest {
    pub goal: Goal,
    pub views: Vec<VlmImage>,
}

impl RevalidationRequest {
    pub(super) fn render_prompt(&self) -> Result<Rendered<'_>, VlmError> {
        if self.views.is_empty() {
            return Err(VlmError::InvalidRequest("re-validation needs at least one view".into()));
        }
        Ok(Rendered {
            text: fill(
                tpl::REVALIDATION,
                &[
                    ("category", &self.goal.category),
                    ("intrinsic", self.goal.intrinsic_text()),
                    ("extrinsic", self.goal.extrinsic_text()),
                    ("n_views", &self.views.len().to_string()),
                ],
            ),
            images: check_images(&self.views)?,
            format: AnswerFormat::Json,
        })
    }
    pub(super) fn parse_answer(&self, text: &str) -> Result<SimilarityAnswer, ParseError> {
        parse_similarity(text)
    }
    pub(super) fn fallback_answer(&self) -> SimilarityAnswer {
        SimilarityAnswer { s_int: 0.0, s_ext: 0.0, reason: "fallback".into() }
    }
}

/// Target Presence Inference: from the objects observed in a part of the scene (and optional views), the
/// likelihood that the target is nearby but unseen. **Fallback**: 0 (default frontier exploration).
#[derive(Clone, Debug)]
pub struct PresenceInferenceRequest {
    pub goal: Goal,
    pub context_objects: Vec<String>,
    pub views: Vec<VlmImage>,
}

impl PresenceInferenceRequest {
    pub(super) fn render_prompt(&self) -> Result<Rendered<'_>, VlmError> {
        let views = if self.views.is_empty() { String::new() } else { fill(tpl::VIEWS, &[("n_views", &self.views.len().to_string())]) };
        let ctx = if self.context_objects.is_empty() { "none".to_string() } else { self.context_objects.join(", ") };
        Ok(Rendered {
            text: fill(
                tpl::PRESENCE_INFERENCE,
                &[("category", &self.goal.category), ("extrinsic", self.goal.extrinsic_text()), ("context_objects", &ctx), ("views", &views)],
            ),
            images: check_images(&self.views)?,
            format: AnswerFormat::Json,
        })
    }
    pub(super) fn parse_answer(&self, text: &str) -> Result<PresenceAnswer, ParseError> {
        parse_presence(text)
    }
    pub(super) fn fallback_answer(&self) -> PresenceAnswer {
        PresenceAnswer { likelihood: 0.0, reason: "fallback".into() }
    }
}

/// Missed-goal re-exploration (§4.4, prompt_ree): a node's views I_j and G → ℓ_ree. **Fallback**: 0.
#[derive(Clone, Debug)]
pub struct ReexplorationRequest {
    pub goal: Goal,
    /// Category of the node whose views these are (a C_LLM category).
    pub anchor_category: String,
    pub views: Vec<VlmImage>,
}

impl ReexplorationRequest {
    pub(super) fn render_prompt(&self) -> Result<Rendered<'_>, VlmError> {
        if self.views.is_empty() {
            return Err(VlmError::InvalidRequest("re-exploration needs at least one view".into()));
        }
        Ok(Rendered {
            text: fill(
                tpl::REEXPLORATION,
                &[
                    ("category", &self.goal.category),
                    ("extrinsic", self.goal.extrinsic_text()),
                    ("anchor_category", &self.anchor_category),
                    ("n_views", &self.views.len().to_string()),
                ],
            ),
            images: check_images(&self.views)?,
            format: AnswerFormat::Json,
        })
    }
    pub(super) fn parse_answer(&self, text: &str) -> Result<PresenceAnswer, ParseError> {
        parse_presence(text)
    }
    pub(super) fn fallback_answer(&self) -> PresenceAnswer {
        PresenceAnswer { likelihood: 0.0, reason: "fallback".into() }
    }
}

/// Co-occurring objects of an ON category (C_LLM), from commonsense. At most `max_objects` kept (background and the
/// category itself dropped; restricted to `vocabulary` when given). **Fallback**: none (C_cog = C_base).
#[derive(Clone, Debug)]
pub struct CooccurringObjectsRequest {
    pub category: String,
    pub max_objects: usize,
    pub vocabulary: Option<Vec<String>>,
}

impl CooccurringObjectsRequest {
    pub(super) fn render_prompt(&self) -> Result<Rendered<'_>, VlmError> {
        Ok(Rendered {
            text: fill(
                tpl::COOCCURRING_OBJECTS,
                &[("category", &self.category), ("max_objects", &self.max_objects.max(1).to_string()), ("vocabulary", &vocabulary_line(&self.vocabulary))],
            ),
            images: vec![],
            format: AnswerFormat::Json,
        })
    }
    pub(super) fn parse_answer(&self, text: &str) -> Result<ObjectListAnswer, ParseError> {
        let raw = list_answer(text, &["objects", "cooccurring_objects", "key_objects"])?;
        Ok(validate_names(raw, self.vocabulary.as_deref(), true, Some(&self.category), self.max_objects.max(1)))
    }
    pub(super) fn fallback_answer(&self) -> ObjectListAnswer {
        ObjectListAnswer::default()
    }
}

/// Objects named in a TN description (C_LLM for TN), not the target itself. **Fallback**: none.
#[derive(Clone, Debug)]
pub struct DescriptionObjectsRequest {
    pub category: String,
    pub text: String,
    pub vocabulary: Option<Vec<String>>,
}

impl DescriptionObjectsRequest {
    pub(super) fn render_prompt(&self) -> Result<Rendered<'_>, VlmError> {
        need_nonempty("description", std::slice::from_ref(&self.text))?;
        Ok(Rendered {
            text: fill(tpl::DESCRIPTION_OBJECTS, &[("category", &self.category), ("text", &self.text), ("vocabulary", &vocabulary_line(&self.vocabulary))]),
            images: vec![],
            format: AnswerFormat::Json,
        })
    }
    pub(super) fn parse_answer(&self, text: &str) -> Result<ObjectListAnswer, ParseError> {
        let raw = list_answer(text, &["objects", "mentioned_objects", "key_objects"])?;
        Ok(validate_names(raw, self.vocabulary.as_deref(), true, Some(&self.category), 16))
    }
    pub(super) fn fallback_answer(&self) -> ObjectListAnswer {
        ObjectListAnswer::default()
    }
}
