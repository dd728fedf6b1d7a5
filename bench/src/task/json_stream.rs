//! Episode files read as a stream: the gzip'd JSON is parsed straight from the decoder, and each element of
//! `episodes` is handed to a callback as soon as it is parsed, so no file's episodes are ever all in memory
//! (neither its text nor a `Vec` of its episodes). The goal tables are kept, or skipped unread when the caller
//! only needs the episodes' keys.

use super::episode::ObjectGoal;
use serde::de::{DeserializeSeed, Error as _, IgnoredAny, MapAccess, SeqAccess, Visitor};
use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;

/// Everything in an episode file but its episodes.
#[derive(Default)]
pub(crate) struct FileHead {
    pub goals_by_category: Option<BTreeMap<String, Vec<ObjectGoal>>>,
    pub goals: Option<BTreeMap<String, ObjectGoal>>,
    /// Whether the file has a (non-null) `goals_by_category` / `goals` table, also when it was skipped.
    pub has_goals_by_category: bool,
    pub has_goals: bool,
    pub category_to_task_category_id: Option<BTreeMap<String, u32>>,
    pub category_to_scene_annotation_category_id: Option<BTreeMap<String, u32>>,
}

/// What to do with each episode (its index in the file and its JSON).
pub(crate) type EachEpisode<'a> = &'a mut dyn FnMut(usize, serde_json::Value) -> Result<(), String>;

/// Counts the bytes read, so a stream cut at the cap is told apart from a malformed one.
struct Counted<R> {
    inner: R,
    n: u64,
}
impl<R: Read> Read for Counted<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let k = self.inner.read(buf)?;
        self.n += k as u64;
        Ok(k)
    }
}

/// Stream `path` (`.json.gz` or plain `.json`, at most `cap` bytes of JSON after decompression). Errors are
/// plain messages; the caller names the file.
pub(crate) fn stream_file(path: &Path, cap: u64, keep_goals: bool, each: EachEpisode) -> Result<FileHead, String> {
    api::fsutil::check_regular(path, cap)?;
    let f = std::fs::File::open(path).map_err(|e| format!("cannot open: {e}"))?;
    let gz = path.extension().is_some_and(|e| e == "gz");
    let raw: Box<dyn Read> = if gz { Box::new(flate2::read::GzDecoder::new(f)) } else { Box::new(f) };
    let mut counted = Counted { inner: std::io::BufReader::with_capacity(1 << 16, raw).take(cap + 1), n: 0 };
    let mut de = serde_json::Deserializer::from_reader(&mut counted);
    let head = FileSeed { keep_goals, each }.deserialize(&mut de).and_then(|h| de.end().map(|_| h));
    let read = counted.n;
    match head {
        Ok(h) => Ok(h),
        Err(_) if read > cap => Err(format!("more than {cap} bytes of JSON (after decompression); split the dataset into content files")),
        Err(e) if e.is_io() => Err(format!("{}: {e}", if gz { "not a valid gzip'd JSON file" } else { "cannot read" })),
        // A bad episode or field type: the message says what and where.
        Err(e) if e.classify() == serde_json::error::Category::Data => Err(e.to_string()),
        Err(e) => Err(format!("invalid JSON at line {}, column {}: {e}", e.line(), e.column())),
    }
}

struct FileSeed<'a> {
    keep_goals: bool,
    each: EachEpisode<'a>,
}

impl<'de> DeserializeSeed<'de> for FileSeed<'_> {
    type Value = FileHead;
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<FileHead, D::Error> {
        d.deserialize_map(self)
    }
}

impl<'de> Visitor<'de> for FileSeed<'_> {
    type Value = FileHead;
    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a Habitat episode file (a JSON object with `episodes`)")
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<FileHead, A::Error> {
        let mut h = FileHead::default();
        let mut seen = std::collections::BTreeSet::new();
        while let Some(k) = map.next_key::<String>()? {
            if !seen.insert(k.clone()) {
                return Err(A::Error::custom(format!("duplicate field `{k}`")));
            }
            match k.as_str() {
                "episodes" => map.next_value_seed(EpisodesSeed { each: &mut *self.each })?,
                "goals_by_category" if self.keep_goals => {
                    h.goals_by_category = map.next_value()?;
                    h.has_goals_by_category = h.goals_by_category.is_some();
                }
                "goals_by_category" => h.has_goals_by_category = map.next_value::<Option<IgnoredAny>>()?.is_some(),
                "goals" if self.keep_goals => {
                    h.goals = map.next_value()?;
                    h.has_goals = h.goals.is_some();
                }
                "goals" => h.has_goals = map.next_value::<Option<IgnoredAny>>()?.is_some(),
                "category_to_task_category_id" => h.category_to_task_category_id = map.next_value()?,
                "category_to_scene_annotation_category_id" => h.category_to_scene_annotation_category_id = map.next_value()?,
                _ => {
                    map.next_value::<IgnoredAny>()?;
                }
            }
        }
        Ok(h)
    }
}

struct EpisodesSeed<'a> {
    each: EachEpisode<'a>,
}

impl<'de> DeserializeSeed<'de> for EpisodesSeed<'_> {
    type Value = ();
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_seq(self)
    }
}

impl<'de> Visitor<'de> for EpisodesSeed<'_> {
    type Value = ();
    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a list of episodes")
    }
    fn visit_seq<S: SeqAccess<'de>>(self, mut seq: S) -> Result<(), S::Error> {
        let mut i = 0;
        while let Some(v) = seq.next_element::<serde_json::Value>()? {
            (self.each)(i, v).map_err(S::Error::custom)?;
            i += 1;
        }
        Ok(())
    }
}
