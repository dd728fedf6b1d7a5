//! Tolerant JSON extraction from model output: the whole text, else the contents of ```` ``` ```` code fences,
//! else each balanced `{…}` / `[…]` span in the prose, in order. Each candidate is tried as strict JSON first and
//! then after a light repair of Python-style literals (`'single quotes'`, `True`/`False`/`None`, trailing
//! commas). Strict validation of the extracted value is the caller's job.

use serde_json::Value;

/// Which top-level JSON shape the caller wants.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Want {
    Object,
    Array,
    /// Object or array.
    Any,
}

impl Want {
    fn accepts(self, v: &Value) -> bool {
        match self {
            Want::Object => v.is_object(),
            Want::Array => v.is_array(),
            Want::Any => v.is_object() || v.is_array(),
        }
    }
}

/// At most this many `{`/`[` start positions are tried in a prose answer.
const MAX_CANDIDATES: usize = 64;

/// The first JSON value of the wanted shape found in `text`, or `None`.
pub fn extract(text: &str, want: Want) -> Option<Value> {
    let text = text.trim();
    if let Some(v) = try_parse(text, want) {
        return Some(v);
    }
    for block in fenced_blocks(text) {
        if let Some(v) = try_parse(block.trim(), want) {
            return Some(v);
        }
        if let Some(v) = scan(block, want) {
            return Some(v);
        }
    }
    scan(text, want)
}

fn try_parse(s: &str, want: Want) -> Option<Value> {
    if s.is_empty() {
        return None;
    }
    if let Ok(v) = serde_json::from_str::<Value>(s) {
        if want.accepts(&v) {
            return Some(v);
        }
    }
    let repaired = repair(s);
    match serde_json::from_str::<Value>(&repaired) {
        Ok(v) if want.accepts(&v) => Some(v),
        _ => None,
    }
}

/// Contents of ```` ```lang\n … ``` ```` blocks (an unterminated last fence runs to the end).
fn fenced_blocks(text: &str) -> Vec<&str> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(start) = rest.find("```") {
        let after = &rest[start + 3..];
        // Skip the info string (e.g. `json`) up to the end of the line.
        let body_start = after.find('\n').map(|i| i + 1).unwrap_or(after.len());
        let body = &after[body_start..];
        match body.find("```") {
            Some(end) => {
                out.push(&body[..end]);
                rest = &body[end + 3..];
            }
            None => {
                out.push(body);
                break;
            }
        }
    }
    out
}

/// Tries each balanced span starting at `{` or `[`.
fn scan(text: &str, want: Want) -> Option<Value> {
    let bytes = text.as_bytes();
    let mut tried = 0;
    for (i, &b) in bytes.iter().enumerate() {
        let open = match (b, want) {
            (b'{', Want::Object | Want::Any) | (b'[', Want::Array | Want::Any) => b,
            _ => continue,
        };
        if tried >= MAX_CANDIDATES {
            break;
        }
        tried += 1;
        if let Some(end) = balanced_end(bytes, i, open) {
            if let Some(v) = try_parse(&text[i..=end], want) {
                return Some(v);
            }
        }
    }
    None
}

/// Index of the bracket closing the one at `start`, skipping brackets inside (single- or double-quoted) strings.
fn balanced_end(bytes: &[u8], start: usize, open: u8) -> Option<usize> {
    let close = if open == b'{' { b'}' } else { b']' };
    let mut depth = 0usize;
    let mut quote: Option<u8> = None;
    let mut escaped = false;
    for (k, &c) in bytes.iter().enumerate().skip(start) {
        if let Some(q) = quote {
            if escaped {
                escaped = false;
            } else if c == b'\\' {
                escaped = true;
            } else if c == q {
                quote = None;
            }
            continue;
        }
        match c {
            b'"' => quote = Some(b'"'),
            // A single quote opens a string only where a value can start (not in "don't").
            b'\'' if k > 0 && matches!(prev_non_space(bytes, k), Some(b'{' | b'[' | b',' | b':')) => quote = Some(b'\''),
            c if c == open => depth += 1,
            c if c == close => {
                depth = depth.checked_sub(1)?;
                if depth == 0 {
                    return Some(k);
                }
            }
            _ => {}
        }
    }
    None
}

fn prev_non_space(bytes: &[u8], k: usize) -> Option<u8> {
    bytes[..k].iter().rev().copied().find(|c| !c.is_ascii_whitespace())
}

/// Python-literal repair: `'…'` strings → `"…"`, `True`/`False`/`None` → `true`/`false`/`null` outside strings,
/// and trailing commas before `}` / `]` removed.
pub fn repair(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let chars: Vec<char> = s.chars().collect();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        match c {
            '"' => {
                // Copy a double-quoted string verbatim.
                out.push(c);
                i += 1;
                while i < chars.len() {
                    let d = chars[i];
                    out.push(d);
                    i += 1;
                    if d == '\\' && i < chars.len() {
                        out.push(chars[i]);
                        i += 1;
                    } else if d == '"' {
                        break;
                    }
                }
                continue;
            }
            '\'' => {
                out.push('"');
                i += 1;
                while i < chars.len() {
                    let d = chars[i];
                    i += 1;
                    match d {
                        '\\' if i < chars.len() => {
                            let e = chars[i];
                            i += 1;
                            if e == '\'' {
                                out.push('\'');
                            } else {
                                out.push('\\');
                                out.push(e);
                            }
                        }
                        '\'' => break,
                        '"' => out.push_str("\\\""),
                        _ => out.push(d),
                    }
                }
                out.push('"');
                continue;
            }
            ',' => {
                let next = chars[i + 1..].iter().find(|c| !c.is_whitespace());
                if !matches!(next, Some('}') | Some(']')) {
                    out.push(c);
                }
            }
            c if c.is_ascii_alphabetic() => {
                let start = i;
                while i < chars.len() && (chars[i].is_ascii_alphanumeric() || chars[i] == '_') {
                    i += 1;
                }
                let word: String = chars[start..i].iter().collect();
                out.push_str(match word.as_str() {
                    "True" => "true",
                    "False" => "false",
                    "None" => "null",
                    w => w,
                });
                continue;
            }
            _ => out.push(c),
        }
        i += 1;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn vlm_json_plain_fenced_prose_python() {
        assert_eq!(extract(r#"{"is_match": true}"#, Want::Object), Some(json!({"is_match": true})));
        let fenced = "Sure! Here it is:\n```json\n{\"s_int\": 0.8, \"s_ext\": 0.5, \"reason\": \"ok\"}\n```\nHope this helps.";
        assert_eq!(extract(fenced, Want::Object).unwrap()["s_int"], json!(0.8));
        let prose = "I think the answer is {\"objects\": [\"chair\", \"sofa\"]} because {braces} appear.";
        assert_eq!(extract(prose, Want::Object).unwrap()["objects"][1], json!("sofa"));
        assert_eq!(extract("{'is_match': True, 'note': \"it's\",}", Want::Object), Some(json!({"is_match": true, "note": "it's"})));
        assert_eq!(extract("Rooms: [{\"room\": \"kitchen\", \"probability\": 0.9}].", Want::Array).unwrap()[0]["room"], json!("kitchen"));
        assert_eq!(extract("no json here, don't worry", Want::Any), None);
        assert_eq!(extract("{\"a\": [1, 2}", Want::Object), None);
        // An array is not accepted where an object is wanted, but an object inside it is.
        assert_eq!(extract("[{\"a\": 1}]", Want::Object), Some(json!({"a": 1})));
    }
}
