//! The answers: one type per prompt, and the parsing and validation they share (names matched against an
//! allowed list, JSON fields under their usual spellings, scores clamped to [0, 1]).

use super::json::{self, Want};
use super::{ParseError, BACKGROUND};
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

// ---------------------------------------------------------------------------------------------------------------
// Names

/// Lower case, `_`/`-` as spaces, single spaces, surrounding quotes and punctuation removed.
pub fn norm_name(s: &str) -> String {
    let s = s.trim().trim_matches(|c: char| c == '"' || c == '\'' || c == '`' || c == '.' || c == ',' || c == '*' || c == ':' || c == ';');
    let mapped: String = s.chars().map(|c| if c == '_' || c == '-' { ' ' } else { c.to_ascii_lowercase() }).collect();
    mapped.split_whitespace().collect::<Vec<_>>().join(" ")
}

pub(super) fn singular(s: &str) -> &str {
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

pub(super) fn is_background(n: &str) -> bool {
    let n = norm_name(n);
    BACKGROUND.iter().any(|b| n == *b || singular(&n) == *b)
}

/// Validates a list of names: against `allowed` when given (others are dropped into `dropped`), background items
/// dropped when `skip_background`, duplicates removed, at most `max` kept.
pub(super) fn validate_names(raw: Vec<String>, allowed: Option<&[String]>, skip_background: bool, exclude: Option<&str>, max: usize) -> ObjectListAnswer {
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

pub(super) fn field<'v>(o: &'v Map<String, Value>, keys: &[&str]) -> Option<&'v Value> {
    for k in keys {
        if let Some(v) = o.get(*k) {
            return Some(v);
        }
    }
    o.iter().find(|(k, _)| keys.iter().any(|want| norm_name(k) == norm_name(want))).map(|(_, v)| v)
}

pub(super) fn number(v: &Value) -> Option<f64> {
    match v {
        Value::Number(n) => n.as_f64(),
        Value::String(s) => s.trim().parse::<f64>().ok(),
        _ => None,
    }
}

/// A score in [0, 1]; out-of-range values (e.g. percentages) are rejected, not rescaled.
pub(super) fn score(o: &Map<String, Value>, keys: &[&str]) -> Result<f64, ParseError> {
    let v = field(o, keys).ok_or_else(|| ParseError::Field(keys[0].into()))?;
    let x = number(v).filter(|x| x.is_finite()).ok_or_else(|| ParseError::Field(keys[0].into()))?;
    if !(0.0..=1.0).contains(&x) {
        return Err(ParseError::OutOfRange { field: keys[0].into(), value: x });
    }
    Ok(x)
}

pub(super) fn boolean(o: &Map<String, Value>, keys: &[&str]) -> Result<bool, ParseError> {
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
pub(super) fn text_value(v: &Value) -> Option<String> {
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

pub(super) fn reason(o: &Map<String, Value>) -> String {
    field(o, &["reason", "reasoning", "explanation"]).and_then(text_value).unwrap_or_default()
}

/// A list of names: an array of strings (or of objects with a `name`/`object` key), or a comma-separated string.
pub(super) fn name_list(v: &Value) -> Result<Vec<String>, ParseError> {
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

pub(super) fn object(text: &str) -> Result<Map<String, Value>, ParseError> {
    if text.trim().is_empty() {
        return Err(ParseError::Empty);
    }
    match json::extract(text, Want::Object) {
        Some(Value::Object(o)) => Ok(o),
        _ => Err(ParseError::NoJson("object".into())),
    }
}

/// An object list under one of `keys`, or a bare JSON array.
pub(super) fn list_answer(text: &str, keys: &[&str]) -> Result<Vec<String>, ParseError> {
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

pub(super) fn parse_similarity(text: &str) -> Result<SimilarityAnswer, ParseError> {
    let o = object(text)?;
    Ok(SimilarityAnswer {
        s_int: score(&o, &["s_int", "intrinsic_similarity", "intrinsic_score", "intrinsic"])?,
        s_ext: score(&o, &["s_ext", "extrinsic_similarity", "extrinsic_score", "extrinsic"])?,
        reason: reason(&o),
    })
}

pub(super) fn parse_presence(text: &str) -> Result<PresenceAnswer, ParseError> {
    let o = object(text)?;
    Ok(PresenceAnswer { likelihood: score(&o, &["likelihood", "probability", "score"])?, reason: reason(&o) })
}

pub(super) fn parse_match(text: &str, with_confidence: bool) -> Result<MatchAnswer, ParseError> {
    let o = object(text)?;
    let is_match = boolean(&o, &["is_match", "match", "is_present", "present"])?;
    let confidence = if with_confidence { Some(score(&o, &["confidence", "probability", "score"])?) } else { None };
    Ok(MatchAnswer { is_match, confidence })
}
