//! [`ChatVlm`]: a [`Vlm`] over any text+image chat backend. Per call: render the template, look the answer up in
//! the cache, else send it (the backend retries transport failures), extract and validate the answer, and on a
//! bad answer send a repair turn (`prompts/repair.txt`) up to `parse_retries` times. Only answers that validated
//! are cached; the cached text is the one that validated, so a rerun parses it into the same answer.

use super::cache::{self, ResponseCache};
use super::openai::{data_url, ChatBackend, ChatRequest, ImageFormat, Turn};
use super::stats::{CallRecord, Stats};
use super::{Answer, AnswerFormat, CallContext, Request, StatsSnapshot, Vlm, VlmError, VlmInfo};
use std::time::Instant;

#[derive(Clone, Copy, Debug)]
pub struct ChatOptions {
    pub parse_retries: u32,
    pub max_images: usize,
    pub offline: bool,
    pub image_format: ImageFormat,
}

impl Default for ChatOptions {
    fn default() -> Self {
        ChatOptions { parse_retries: 1, max_images: 4, offline: false, image_format: ImageFormat::Png }
    }
}

pub struct ChatVlm {
    backend: Box<dyn ChatBackend>,
    cache: Option<ResponseCache>,
    opts: ChatOptions,
    stats: Stats,
}

impl ChatVlm {
    pub fn new(backend: Box<dyn ChatBackend>, cache: Option<ResponseCache>, opts: ChatOptions) -> Self {
        ChatVlm { backend, cache, opts, stats: Stats::default() }
    }

    fn call_inner(&self, req: Request<'_>, rec: &mut CallRecord) -> Result<Answer, VlmError> {
        let kind = req.kind();
        let mut rendered = req.render()?;
        if rendered.images.len() > self.opts.max_images {
            log::debug!("{kind}: sending the first {} of {} images", self.opts.max_images, rendered.images.len());
            rendered.images.truncate(self.opts.max_images);
        }
        let key = cache::key(&cache::KeyParts {
            backend: self.backend.backend(),
            model: self.backend.model(),
            kind,
            prompt: &rendered.text,
            max_tokens: self.backend.max_tokens(),
            images: &rendered.images,
        });
        if let Some(c) = &self.cache {
            if let Some(entry) = c.get(&key) {
                match req.parse(&entry.response) {
                    Ok(a) => {
                        rec.cache_hit = true;
                        return Ok(a);
                    }
                    // Only validated answers are written, so this means the validation rules changed.
                    Err(e) => log::warn!("{kind}: cached answer no longer validates ({e}); asking again"),
                }
            }
        }
        if self.opts.offline {
            return Err(VlmError::CacheMiss { kind, key });
        }
        let urls = rendered.images.iter().map(|i| data_url(&i.rgb, self.opts.image_format)).collect::<Result<Vec<_>, _>>()?;
        let json = rendered.format == AnswerFormat::Json;
        let mut history: Vec<(String, String)> = Vec::new(); // (bad answer, repair message)
        loop {
            let mut turns = vec![Turn::User { text: &rendered.text, image_urls: &urls }];
            for (bad, fix) in &history {
                turns.push(Turn::Assistant(bad));
                turns.push(Turn::UserText(fix));
            }
            let t = Instant::now();
            let resp = self.backend.complete(&ChatRequest { turns, json });
            rec.latency += t.elapsed();
            let resp = resp?;
            rec.retries += resp.retries;
            match req.parse(&resp.text) {
                Ok(answer) => {
                    if let Some(c) = &self.cache {
                        let entry = ResponseCache::entry(self.backend.backend(), self.backend.model(), kind, &resp.text);
                        if let Err(e) = c.put(&key, &entry) {
                            log::warn!("cannot write the VLM cache entry in {}: {e}", c.dir().display());
                        }
                    }
                    return Ok(answer);
                }
                Err(error) => {
                    if history.len() as u32 >= self.opts.parse_retries {
                        let snippet = resp.text.chars().take(160).collect();
                        return Err(VlmError::BadAnswer { kind, error, snippet });
                    }
                    log::info!("{kind}: answer rejected ({error}); sending a repair turn");
                    rec.repairs += 1;
                    history.push((resp.text, super::prompts::repair_message(&error)));
                }
            }
        }
    }
}

impl Vlm for ChatVlm {
    fn info(&self) -> VlmInfo {
        VlmInfo {
            backend: self.backend.backend().to_string(),
            model: self.backend.model().to_string(),
            url: self.backend.url(),
            oracle: None,
            cache_dir: self.cache.as_ref().map(|c| c.dir().to_path_buf()),
            offline: self.opts.offline,
        }
    }

    fn call(&self, req: Request<'_>, _ctx: &CallContext) -> Result<Answer, VlmError> {
        let mut rec = CallRecord::default();
        let out = self.call_inner(req, &mut rec);
        rec.error = out.as_ref().err().map(VlmError::code);
        self.stats.record(req.kind(), rec);
        out
    }

    fn stats(&self) -> StatsSnapshot {
        self.stats.snapshot(&self.info().label())
    }
}
