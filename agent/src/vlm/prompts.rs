//! One request type and one answer type per prompt of the MCNav paper, the templates (`prompts/*.txt`, filled
//! with `{{name}}` placeholders), answer parsing and validation, and each prompt's fallback.
//!
//! | kind | paper | images | answer |
//! |---|---|---|---|
//! | `goal_room` | Goal Room Recognition | goal image (IIN) or none (TN text / ON category) | rooms + probabilities |
//! | `observation_room` | Observation Room Recognition | current view | one room |
//! | `instance_verification` | Instance Verification | goal image, current view | `is_match` |
//! | `double_check` | §4.5 VLM double check (IIN/TN): current view vs G | current view | `is_match`, confidence |
//! | `object_detection` | Image-to-Object Detection | current view | objects from the candidate list (+ target) |
//! | `key_landmarks` | Key Landmark Object Generation (C_LLM for IIN) | goal image | 3–5 objects |
//! | `attribute_extraction` | Target Attribute Extraction (G for IIN / TN) | goal image, or none (TN text) | a_int, a_ext |
//! | `candidate_similarity` | Candidate Similarity Estimation (text goal) | candidate views | s_int, s_ext, reason |
//! | `revalidation` | §4.4 Prompt_rev (goal re-validation with G) | candidate views I_j* | s_int, s_ext, reason |
//! | `presence_inference` | Target Presence Inference (context objects) | optional views | likelihood, reason |
//! | `reexploration` | §4.4 prompt_ree (missed-goal re-exploration) | node views I_j | likelihood, reason |
//! | `cooccurring_objects` | §4.3 C_LLM for ON (commonsense co-occurrence) | none | objects |
//! | `description_objects` | §4.3 C_LLM for TN (objects named in the text) | none | objects |
//!
//! Names are compared after [`norm_name`] (case, `_`/`-`, spacing, a plural `s`); answers use the allowed list's
//! spelling, or the normalised name (lower case, single spaces) where no list is given.

use super::json::{self, Want};
use super::{VlmError, VlmImage};
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use std::fmt;

/// The rooms offered when the caller has no list of its own (UniGoal's list plus hallway).
pub const DEFAULT_ROOMS: &[&str] = &["bedroom", "living room", "bathroom", "kitchen", "dining room", "office room", "gym", "lounge", "laundry room", "hallway"];

pub fn default_rooms() -> Vec<String> {
    DEFAULT_ROOMS.iter().map(|s| s.to_string()).collect()
}

/// The first of `names` a text mentions (earliest position; `_` read as a space, plural `s`/`es` accepted).
pub fn first_named(text: &str, names: &[String]) -> Option<String> {
    let hay = format!(" {} ", norm_name(&text.replace(|ch: char| !ch.is_alphanumeric() && ch != '_' && ch != '-', " ")));
    names
        .iter()
        .filter_map(|n| {
            let k = norm_name(n);
            let pos = [format!(" {k} "), format!(" {k}s "), format!(" {k}es ")].iter().filter_map(|p| hay.find(p.as_str())).min()?;
            Some((pos, n.clone()))
        })
        .min()
        .map(|(_, n)| n)
}

/// Generic background items that are never landmarks or co-occurring objects.
pub const BACKGROUND: &[&str] = &["wall", "floor", "ceiling", "window", "door", "room", "stairs", "background"];

/// Key landmark objects: at most this many are kept.
pub const MAX_KEY_LANDMARKS: usize = 5;

/// Why an answer was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error, Serialize)]
#[serde(tag = "reason", content = "detail", rename_all = "snake_case")]
pub enum ParseError {
    #[error("the answer is empty")]
    Empty,
    #[error("no JSON {0} found in the answer")]
    NoJson(String),
    #[error("missing or malformed field `{0}`")]
    Field(String),
    #[error("`{field}` = {value} is outside [0, 1]")]
    OutOfRange { field: String, value: f64 },
    #[error("{0:?} is not one of the allowed names")]
    NotAllowed(String),
}

/// The goal representation G = {c, a_int, a_ext} of §4.4 (ON: only the category).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Goal {
    pub category: String,
    /// Intrinsic attributes (appearance, shape, colour, material).
    pub intrinsic: Option<String>,
    /// Extrinsic attributes (surrounding objects and environment).
    pub extrinsic: Option<String>,
}

impl Goal {
    pub fn category(c: impl Into<String>) -> Self {
        Goal { category: c.into(), intrinsic: None, extrinsic: None }
    }
    fn intrinsic_text(&self) -> &str {
        attr_text(&self.intrinsic)
    }
    fn extrinsic_text(&self) -> &str {
        attr_text(&self.extrinsic)
    }
}

fn attr_text(a: &Option<String>) -> &str {
    match a.as_deref().map(str::trim) {
        Some(s) if !s.is_empty() => s,
        _ => "not specified",
    }
}

/// What a template expects back.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AnswerFormat {
    Json,
    /// A bare word or phrase (observation room).
    Text,
}

/// A prompt ready to send: the filled template and the images, in the order the template names them.
#[derive(Clone, Debug)]
pub struct Rendered<'a> {
    pub text: String,
    pub images: Vec<&'a VlmImage>,
    pub format: AnswerFormat,
}

/// A typed prompt: its kind, how it renders, how its answer parses and what the agent uses when it fails.
pub trait Prompt {
    type Answer: Clone + fmt::Debug + Serialize;
    const KIND: PromptKind;
    fn request(&self) -> Request<'_>;
    fn from_answer(a: Answer) -> Option<Self::Answer>;
    fn render(&self) -> Result<Rendered<'_>, VlmError>;
    fn parse(&self, text: &str) -> Result<Self::Answer, ParseError>;
    /// The documented fallback (see each request type).
    fn fallback(&self) -> Self::Answer;
}

macro_rules! prompt_kinds {
    ($( $(#[$doc:meta])* $variant:ident = $name:literal : $req:ident => $ans:ident ),* $(,)?) => {
        /// Every prompt of the VLM layer.
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
        #[serde(rename_all = "snake_case")]
        pub enum PromptKind { $( $(#[$doc])* $variant ),* }

        impl PromptKind {
            pub const ALL: &'static [PromptKind] = &[$(PromptKind::$variant),*];
            pub fn as_str(self) -> &'static str {
                match self { $(PromptKind::$variant => $name),* }
            }
        }

        /// A typed request, borrowed (the object-safe form of [`Prompt`]).
        #[derive(Clone, Copy, Debug)]
        pub enum Request<'a> { $( $variant(&'a $req) ),* }

        /// A validated answer.
        #[derive(Clone, Debug, PartialEq, Serialize)]
        #[serde(untagged)]
        pub enum Answer { $( $variant($ans) ),* }

        impl Request<'_> {
            pub fn kind(&self) -> PromptKind {
                match self { $(Request::$variant(_) => PromptKind::$variant),* }
            }
            pub fn render(&self) -> Result<Rendered<'_>, VlmError> {
                match self { $(Request::$variant(r) => r.render_prompt()),* }
            }
            pub fn parse(&self, text: &str) -> Result<Answer, ParseError> {
                match self { $(Request::$variant(r) => r.parse_answer(text).map(Answer::$variant)),* }
            }
            pub fn fallback(&self) -> Answer {
                match self { $(Request::$variant(r) => Answer::$variant(r.fallback_answer())),* }
            }
        }

        impl Answer {
            pub fn kind(&self) -> PromptKind {
                match self { $(Answer::$variant(_) => PromptKind::$variant),* }
            }
        }

        $(
            impl Prompt for $req {
                type Answer = $ans;
                const KIND: PromptKind = PromptKind::$variant;
                fn request(&self) -> Request<'_> { Request::$variant(self) }
                fn from_answer(a: Answer) -> Option<$ans> {
                    match a { Answer::$variant(x) => Some(x), #[allow(unreachable_patterns)] _ => None }
                }
                fn render(&self) -> Result<Rendered<'_>, VlmError> { self.render_prompt() }
                fn parse(&self, text: &str) -> Result<$ans, ParseError> { self.parse_answer(text) }
                fn fallback(&self) -> $ans { self.fallback_answer() }
            }
        )*
    };
}

prompt_kinds! {
    /// Goal Room Recognition.
    GoalRoom = "goal_room": GoalRoomRequest => GoalRoomAnswer,
    /// Observation Room Recognition.
    ObservationRoom = "observation_room": ObservationRoomRequest => ObservationRoomAnswer,
    /// The goal's category from its image (IIN) or description (TN): `c` of G = {c, a_int, a_ext}.
    TargetCategory = "target_category": TargetCategoryRequest => TargetCategoryAnswer,
    /// Instance Verification (goal image vs current view).
    InstanceVerification = "instance_verification": InstanceVerificationRequest => MatchAnswer,
    /// VLM double check of §4.5 (current view vs G).
    DoubleCheck = "double_check": DoubleCheckRequest => MatchAnswer,
    /// Image-to-Object Detection.
    ObjectDetection = "object_detection": ObjectDetectionRequest => ObjectListAnswer,
    /// Key Landmark Object Generation.
    KeyLandmarks = "key_landmarks": KeyLandmarksRequest => ObjectListAnswer,
    /// Target Attribute Extraction.
    AttributeExtraction = "attribute_extraction": AttributeExtractionRequest => AttributesAnswer,
    /// Candidate Similarity Estimation (text goal).
    CandidateSimilarity = "candidate_similarity": CandidateSimilarityRequest => SimilarityAnswer,
    /// Goal re-validation prompt (§4.4, Prompt_rev).
    Revalidation = "revalidation": RevalidationRequest => SimilarityAnswer,
    /// Target Presence Inference (context objects).
    PresenceInference = "presence_inference": PresenceInferenceRequest => PresenceAnswer,
    /// Missed-goal re-exploration prompt (§4.4, prompt_ree).
    Reexploration = "reexploration": ReexplorationRequest => PresenceAnswer,
    /// Co-occurring objects of an ON category (C_LLM).
    CooccurringObjects = "cooccurring_objects": CooccurringObjectsRequest => ObjectListAnswer,
    /// Objects named in a TN description (C_LLM).
    DescriptionObjects = "description_objects": DescriptionObjectsRequest => ObjectListAnswer,
}

impl fmt::Display for PromptKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for PromptKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        PromptKind::ALL.iter().copied().find(|k| k.as_str() == s).ok_or_else(|| format!("unknown prompt kind '{s}'"))
    }
}

// ---------------------------------------------------------------------------------------------------------------
// Templates

mod tpl {
    pub const GOAL_ROOM: &str = include_str!("prompts/goal_room.txt");
    pub const TARGET_CATEGORY: &str = include_str!("prompts/target_category.txt");
    pub const GOAL_IMAGE: &str = include_str!("prompts/goal_image.txt");
    pub const GOAL_TEXT: &str = include_str!("prompts/goal_text.txt");
    pub const GOAL_CATEGORY: &str = include_str!("prompts/goal_category.txt");
    pub const OBSERVATION_ROOM: &str = include_str!("prompts/observation_room.txt");
    pub const INSTANCE_VERIFICATION: &str = include_str!("prompts/instance_verification.txt");
    pub const DOUBLE_CHECK: &str = include_str!("prompts/double_check.txt");
    pub const OBJECT_DETECTION: &str = include_str!("prompts/object_detection.txt");
    pub const KEY_LANDMARKS: &str = include_str!("prompts/key_landmarks.txt");
    pub const ATTRIBUTE_EXTRACTION_IMAGE: &str = include_str!("prompts/attribute_extraction_image.txt");
    pub const ATTRIBUTE_EXTRACTION_TEXT: &str = include_str!("prompts/attribute_extraction_text.txt");
    pub const CANDIDATE_SIMILARITY: &str = include_str!("prompts/candidate_similarity.txt");
    pub const REVALIDATION: &str = include_str!("prompts/revalidation.txt");
    pub const PRESENCE_INFERENCE: &str = include_str!("prompts/presence_inference.txt");
    pub const REEXPLORATION: &str = include_str!("prompts/reexploration.txt");
    pub const COOCCURRING_OBJECTS: &str = include_str!("prompts/cooccurring_objects.txt");
    pub const DESCRIPTION_OBJECTS: &str = include_str!("prompts/description_objects.txt");
    pub const VOCABULARY: &str = include_str!("prompts/vocabulary.txt");
    pub const VIEWS: &str = include_str!("prompts/views.txt");
    pub const REPAIR: &str = include_str!("prompts/repair.txt");
}

/// Fills `{{name}}` placeholders. Unknown placeholders are left as they are (a unit test checks none remain).
pub fn fill(template: &str, vars: &[(&str, &str)]) -> String {
    let mut out = template.trim_end().to_string();
    for (k, v) in vars {
        out = out.replace(&format!("{{{{{k}}}}}"), v);
    }
    // Drop lines left empty by optional fragments.
    let lines: Vec<&str> = out.lines().filter(|l| !l.trim().is_empty()).collect();
    lines.join("\n")
}

/// The follow-up message sent after an answer that did not parse.
pub fn repair_message(err: &ParseError) -> String {
    fill(tpl::REPAIR, &[("error", &err.to_string())])
}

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
// Names

/// Lower case, `_`/`-` as spaces, single spaces, surrounding quotes and punctuation removed.
pub fn norm_name(s: &str) -> String {
    let s = s.trim().trim_matches(|c: char| c == '"' || c == '\'' || c == '`' || c == '.' || c == ',' || c == '*' || c == ':' || c == ';');
    let mapped: String = s.chars().map(|c| if c == '_' || c == '-' { ' ' } else { c.to_ascii_lowercase() }).collect();
    mapped.split_whitespace().collect::<Vec<_>>().join(" ")
}

fn singular(s: &str) -> &str {
    s.strip_suffix("es").filter(|b| b.ends_with('s') || b.ends_with("sh") || b.ends_with("ch")).or_else(|| s.strip_suffix('s')).unwrap_or(s)
}

/// The allowed-list entry `name` denotes, if any (exact after [`norm_name`], else ignoring a plural `s`/`es`).
pub fn match_allowed<'a>(name: &str, allowed: &'a [String]) -> Option<&'a String> {
    let n = norm_name(name);
    if n.is_empty() {
        return None;
    }
    allowed.iter().find(|a| norm_name(a) == n).or_else(|| allowed.iter().find(|a| singular(&norm_name(a)) == singular(&n)))
}

fn is_background(n: &str) -> bool {
    let n = norm_name(n);
    BACKGROUND.iter().any(|b| n == *b || singular(&n) == *b)
}

/// Validates a list of names: against `allowed` when given (others are dropped into `dropped`), background items
/// dropped when `skip_background`, duplicates removed, at most `max` kept.
fn validate_names(raw: Vec<String>, allowed: Option<&[String]>, skip_background: bool, exclude: Option<&str>, max: usize) -> ObjectListAnswer {
    let mut objects: Vec<String> = Vec::new();
    let mut dropped = Vec::new();
    let excl = exclude.map(norm_name);
    for r in raw {
        let n = norm_name(&r);
        if n.is_empty() || n.len() > 60 {
            continue;
        }
        let name = match allowed {
            Some(list) => match match_allowed(&n, list) {
                Some(a) => a.clone(),
                None => {
                    dropped.push(r);
                    continue;
                }
            },
            None => n.clone(),
        };
        if (skip_background && is_background(&name)) || excl.as_deref().is_some_and(|e| singular(e) == singular(&norm_name(&name))) {
            dropped.push(r);
            continue;
        }
        if objects.iter().any(|o| norm_name(o) == norm_name(&name)) {
            continue;
        }
        if objects.len() < max {
            objects.push(name);
        }
    }
    ObjectListAnswer { objects, dropped }
}

// ---------------------------------------------------------------------------------------------------------------
// Field helpers

fn field<'v>(o: &'v Map<String, Value>, keys: &[&str]) -> Option<&'v Value> {
    for k in keys {
        if let Some(v) = o.get(*k) {
            return Some(v);
        }
    }
    o.iter().find(|(k, _)| keys.iter().any(|want| norm_name(k) == norm_name(want))).map(|(_, v)| v)
}

fn number(v: &Value) -> Option<f64> {
    match v {
        Value::Number(n) => n.as_f64(),
        Value::String(s) => s.trim().parse::<f64>().ok(),
        _ => None,
    }
}

/// A score in [0, 1]; out-of-range values (e.g. percentages) are rejected, not rescaled.
fn score(o: &Map<String, Value>, keys: &[&str]) -> Result<f64, ParseError> {
    let v = field(o, keys).ok_or_else(|| ParseError::Field(keys[0].into()))?;
    let x = number(v).filter(|x| x.is_finite()).ok_or_else(|| ParseError::Field(keys[0].into()))?;
    if !(0.0..=1.0).contains(&x) {
        return Err(ParseError::OutOfRange { field: keys[0].into(), value: x });
    }
    Ok(x)
}

fn boolean(o: &Map<String, Value>, keys: &[&str]) -> Result<bool, ParseError> {
    let v = field(o, keys).ok_or_else(|| ParseError::Field(keys[0].into()))?;
    match v {
        Value::Bool(b) => Ok(*b),
        Value::String(s) => match norm_name(s).as_str() {
            "true" | "yes" => Ok(true),
            "false" | "no" => Ok(false),
            _ => Err(ParseError::Field(keys[0].into())),
        },
        Value::Number(n) if n.as_f64() == Some(1.0) => Ok(true),
        Value::Number(n) if n.as_f64() == Some(0.0) => Ok(false),
        _ => Err(ParseError::Field(keys[0].into())),
    }
}

/// Free text: a string, a list of strings (joined with `; `) or an object (`key: value; …`).
fn text_value(v: &Value) -> Option<String> {
    match v {
        Value::String(s) => Some(s.trim().to_string()),
        Value::Array(a) => Some(a.iter().filter_map(text_value).filter(|s| !s.is_empty()).collect::<Vec<_>>().join("; ")),
        Value::Object(o) => {
            Some(o.iter().filter_map(|(k, v)| text_value(v).filter(|s| !s.is_empty()).map(|s| format!("{k}: {s}"))).collect::<Vec<_>>().join("; "))
        }
        Value::Number(n) => Some(n.to_string()),
        Value::Bool(b) => Some(b.to_string()),
        Value::Null => None,
    }
}

fn reason(o: &Map<String, Value>) -> String {
    field(o, &["reason", "reasoning", "explanation"]).and_then(text_value).unwrap_or_default()
}

/// A list of names: an array of strings (or of objects with a `name`/`object` key), or a comma-separated string.
fn name_list(v: &Value) -> Result<Vec<String>, ParseError> {
    match v {
        Value::Array(a) => Ok(a
            .iter()
            .filter_map(|x| match x {
                Value::String(s) => Some(s.clone()),
                Value::Object(o) => field(o, &["name", "object", "label"]).and_then(|v| v.as_str()).map(str::to_string),
                _ => None,
            })
            .collect()),
        Value::String(s) => Ok(s.split(',').map(str::to_string).collect()),
        _ => Err(ParseError::Field("objects".into())),
    }
}

fn object(text: &str) -> Result<Map<String, Value>, ParseError> {
    if text.trim().is_empty() {
        return Err(ParseError::Empty);
    }
    match json::extract(text, Want::Object) {
        Some(Value::Object(o)) => Ok(o),
        _ => Err(ParseError::NoJson("object".into())),
    }
}

/// An object list under one of `keys`, or a bare JSON array.
fn list_answer(text: &str, keys: &[&str]) -> Result<Vec<String>, ParseError> {
    if text.trim().is_empty() {
        return Err(ParseError::Empty);
    }
    match json::extract(text, Want::Any) {
        Some(Value::Object(o)) => name_list(field(&o, keys).ok_or_else(|| ParseError::Field(keys[0].into()))?),
        Some(v @ Value::Array(_)) => name_list(&v),
        _ => Err(ParseError::NoJson("object".into())),
    }
}

// ---------------------------------------------------------------------------------------------------------------
// Answers

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RoomProbability {
    pub room: String,
    pub probability: f64,
}

/// Rooms from the allowed list with probabilities in [0, 1], most likely first, each room once.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GoalRoomAnswer {
    pub rooms: Vec<RoomProbability>,
}

impl GoalRoomAnswer {
    pub fn best(&self) -> Option<&str> {
        self.rooms.first().map(|r| r.room.as_str())
    }
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ObservationRoomAnswer {
    /// A room from the allowed list; `None` only in the fallback (unknown room).
    pub room: Option<String>,
}

/// The goal's category.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TargetCategoryAnswer {
    /// A name from the allowed list; `None` only in the fallback (the agent then uses its detector).
    pub category: Option<String>,
}

/// Instance verification and double check.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MatchAnswer {
    pub is_match: bool,
    /// Double check only: the model's confidence in [0, 1] (compared with τ_t).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub confidence: Option<f64>,
}

/// Object names (detection, landmarks, C_LLM).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ObjectListAnswer {
    pub objects: Vec<String>,
    /// Names the model gave that were rejected (not in the allowed list, background, the target itself).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub dropped: Vec<String>,
}

/// a_int and a_ext of G.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AttributesAnswer {
    pub intrinsic: String,
    pub extrinsic: String,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SimilarityAnswer {
    pub s_int: f64,
    pub s_ext: f64,
    pub reason: String,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PresenceAnswer {
    pub likelihood: f64,
    pub reason: String,
}

fn parse_similarity(text: &str) -> Result<SimilarityAnswer, ParseError> {
    let o = object(text)?;
    Ok(SimilarityAnswer {
        s_int: score(&o, &["s_int", "intrinsic_similarity", "intrinsic_score", "intrinsic"])?,
        s_ext: score(&o, &["s_ext", "extrinsic_similarity", "extrinsic_score", "extrinsic"])?,
        reason: reason(&o),
    })
}

fn parse_presence(text: &str) -> Result<PresenceAnswer, ParseError> {
    let o = object(text)?;
    Ok(PresenceAnswer { likelihood: score(&o, &["likelihood", "probability", "score"])?, reason: reason(&o) })
}

fn parse_match(text: &str, with_confidence: bool) -> Result<MatchAnswer, ParseError> {
    let o = object(text)?;
    let is_match = boolean(&o, &["is_match", "match", "is_present", "present"])?;
    let confidence = if with_confidence { Some(score(&o, &["confidence", "probability", "score"])?) } else { None };
    Ok(MatchAnswer { is_match, confidence })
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
    fn render_prompt(&self) -> Result<Rendered<'_>, VlmError> {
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
    fn parse_answer(&self, text: &str) -> Result<GoalRoomAnswer, ParseError> {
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
    fn fallback_answer(&self) -> GoalRoomAnswer {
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
    fn render_prompt(&self) -> Result<Rendered<'_>, VlmError> {
        need_nonempty("category list", &self.categories)?;
        let (goal, images) = match (&self.image, &self.text) {
            (Some(img), _) => ("The image shows the navigation target, the object at its centre.".to_string(), check_images([img])?),
            (None, Some(t)) => (format!("The navigation target is described as: \"{t}\""), Vec::new()),
            (None, None) => return Err(VlmError::InvalidRequest("target category needs a goal image or a description".into())),
        };
        Ok(Rendered { text: fill(tpl::TARGET_CATEGORY, &[("goal", &goal), ("categories", &self.categories.join(", "))]), images, format: AnswerFormat::Text })
    }
    fn parse_answer(&self, text: &str) -> Result<TargetCategoryAnswer, ParseError> {
        parse_one_of(text, &self.categories, &["category", "object", "answer", "target"]).map(|c| TargetCategoryAnswer { category: Some(c) })
    }
    fn fallback_answer(&self) -> TargetCategoryAnswer {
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
    fn render_prompt(&self) -> Result<Rendered<'_>, VlmError> {
        need_nonempty("room list", &self.rooms)?;
        Ok(Rendered {
            text: fill(tpl::OBSERVATION_ROOM, &[("rooms", &self.rooms.join(", "))]),
            images: check_images([&self.image])?,
            format: AnswerFormat::Text,
        })
    }
    fn parse_answer(&self, text: &str) -> Result<ObservationRoomAnswer, ParseError> {
        parse_one_of(text, &self.rooms, &["room", "room_type", "answer"]).map(|room| ObservationRoomAnswer { room: Some(room) })
    }
    fn fallback_answer(&self) -> ObservationRoomAnswer {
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
    fn render_prompt(&self) -> Result<Rendered<'_>, VlmError> {
        Ok(Rendered {
            text: fill(tpl::INSTANCE_VERIFICATION, &[("category", &self.category)]),
            images: check_images([&self.goal_image, &self.observation])?,
            format: AnswerFormat::Json,
        })
    }
    fn parse_answer(&self, text: &str) -> Result<MatchAnswer, ParseError> {
        parse_match(text, false)
    }
    fn fallback_answer(&self) -> MatchAnswer {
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
    fn render_prompt(&self) -> Result<Rendered<'_>, VlmError> {
        Ok(Rendered {
            text: fill(
                tpl::DOUBLE_CHECK,
                &[("category", &self.goal.category), ("intrinsic", self.goal.intrinsic_text()), ("extrinsic", self.goal.extrinsic_text())],
            ),
            images: check_images([&self.observation])?,
            format: AnswerFormat::Json,
        })
    }
    fn parse_answer(&self, text: &str) -> Result<MatchAnswer, ParseError> {
        parse_match(text, true)
    }
    fn fallback_answer(&self) -> MatchAnswer {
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
    fn allowed(&self) -> Vec<String> {
        let mut a = self.candidates.clone();
        if match_allowed(&self.target, &a).is_none() {
            a.push(self.target.clone());
        }
        a
    }
    fn render_prompt(&self) -> Result<Rendered<'_>, VlmError> {
        need_nonempty("candidate list", &self.candidates)?;
        Ok(Rendered {
            text: fill(tpl::OBJECT_DETECTION, &[("candidates", &self.allowed().join(", ")), ("target", &self.target)]),
            images: check_images([&self.image])?,
            format: AnswerFormat::Json,
        })
    }
    fn parse_answer(&self, text: &str) -> Result<ObjectListAnswer, ParseError> {
        let raw = list_answer(text, &["objects", "visible_objects", "detected_objects"])?;
        let allowed = self.allowed();
        let mut ans = validate_names(raw, Some(&allowed), false, None, usize::MAX);
        let target = match_allowed(&self.target, &allowed).cloned().unwrap_or_else(|| self.target.clone());
        if !ans.objects.contains(&target) {
            ans.objects.push(target);
        }
        Ok(ans)
    }
    fn fallback_answer(&self) -> ObjectListAnswer {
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
    fn render_prompt(&self) -> Result<Rendered<'_>, VlmError> {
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
    fn parse_answer(&self, text: &str) -> Result<ObjectListAnswer, ParseError> {
        let raw = list_answer(text, &["key_objects", "objects", "landmarks"])?;
        Ok(validate_names(raw, self.vocabulary.as_deref(), true, self.target.as_deref(), MAX_KEY_LANDMARKS))
    }
    fn fallback_answer(&self) -> ObjectListAnswer {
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
    fn render_prompt(&self) -> Result<Rendered<'_>, VlmError> {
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
    fn parse_answer(&self, text: &str) -> Result<AttributesAnswer, ParseError> {
        let o = object(text)?;
        let get = |keys: &[&str]| field(&o, keys).and_then(text_value).ok_or_else(|| ParseError::Field(keys[0].into()));
        let intrinsic = get(&["intrinsic_attributes", "intrinsic", "a_int"])?;
        let extrinsic = get(&["extrinsic_attributes", "extrinsic", "a_ext"])?;
        let cap = |s: String| s.chars().take(400).collect::<String>();
        Ok(AttributesAnswer { intrinsic: cap(intrinsic), extrinsic: cap(extrinsic) })
    }
    fn fallback_answer(&self) -> AttributesAnswer {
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
    fn render_prompt(&self) -> Result<Rendered<'_>, VlmError> {
        if self.views.is_empty() {
            return Err(VlmError::InvalidRequest("candidate similarity needs at least one view".into()));
        }
        Ok(Rendered {
            text: fill(tpl::CANDIDATE_SIMILARITY, &[("goal_text", &self.goal_text), ("category", &self.category), ("n_views", &self.views.len().to_string())]),
            images: check_images(&self.views)?,
            format: AnswerFormat::Json,
        })
    }
    fn parse_answer(&self, text: &str) -> Result<SimilarityAnswer, ParseError> {
        parse_similarity(text)
    }
    fn fallback_answer(&self) -> SimilarityAnswer {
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
    fn render_prompt(&self) -> Result<Rendered<'_>, VlmError> {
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
    fn parse_answer(&self, text: &str) -> Result<SimilarityAnswer, ParseError> {
        parse_similarity(text)
    }
    fn fallback_answer(&self) -> SimilarityAnswer {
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
    fn render_prompt(&self) -> Result<Rendered<'_>, VlmError> {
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
    fn parse_answer(&self, text: &str) -> Result<PresenceAnswer, ParseError> {
        parse_presence(text)
    }
    fn fallback_answer(&self) -> PresenceAnswer {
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
    fn render_prompt(&self) -> Result<Rendered<'_>, VlmError> {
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
    fn parse_answer(&self, text: &str) -> Result<PresenceAnswer, ParseError> {
        parse_presence(text)
    }
    fn fallback_answer(&self) -> PresenceAnswer {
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
    fn render_prompt(&self) -> Result<Rendered<'_>, VlmError> {
        Ok(Rendered {
            text: fill(
                tpl::COOCCURRING_OBJECTS,
                &[("category", &self.category), ("max_objects", &self.max_objects.max(1).to_string()), ("vocabulary", &vocabulary_line(&self.vocabulary))],
            ),
            images: vec![],
            format: AnswerFormat::Json,
        })
    }
    fn parse_answer(&self, text: &str) -> Result<ObjectListAnswer, ParseError> {
        let raw = list_answer(text, &["objects", "cooccurring_objects", "key_objects"])?;
        Ok(validate_names(raw, self.vocabulary.as_deref(), true, Some(&self.category), self.max_objects.max(1)))
    }
    fn fallback_answer(&self) -> ObjectListAnswer {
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
    fn render_prompt(&self) -> Result<Rendered<'_>, VlmError> {
        need_nonempty("description", std::slice::from_ref(&self.text))?;
        Ok(Rendered {
            text: fill(tpl::DESCRIPTION_OBJECTS, &[("category", &self.category), ("text", &self.text), ("vocabulary", &vocabulary_line(&self.vocabulary))]),
            images: vec![],
            format: AnswerFormat::Json,
        })
    }
    fn parse_answer(&self, text: &str) -> Result<ObjectListAnswer, ParseError> {
        let raw = list_answer(text, &["objects", "mentioned_objects", "key_objects"])?;
        Ok(validate_names(raw, self.vocabulary.as_deref(), true, Some(&self.category), 16))
    }
    fn fallback_answer(&self) -> ObjectListAnswer {
        ObjectListAnswer::default()
    }
}
