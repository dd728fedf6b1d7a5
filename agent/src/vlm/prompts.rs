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
//! The kinds, the goal, the templates and their filling live here; the request types in `requests`, the answer
//! types and their parsing in `answers` (both re-exported).
//!
//! Names are compared after [`norm_name`] (case, `_`/`-`, spacing, a plural `s`); answers use the allowed list's
//! spelling, or the normalised name (lower case, single spaces) where no list is given.

use super::json::{self, Want};
use super::{VlmError, VlmImage};
use serde::{Deserialize, Serialize};
use serde_json::Value;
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

mod answers;
mod requests;
pub use answers::*;
pub use requests::*;
