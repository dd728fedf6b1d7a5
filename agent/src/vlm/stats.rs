//! Per-prompt statistics: calls, cache hits, failures, retries, parse repairs and latency p50/p95, shared by
//! all episodes that use one backend. [`StatsSnapshot`] serialises into `summary.json`;
//! [`StatsSnapshot::progress_line`] is the short form for the progress bar.

use super::PromptKind;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::Mutex;
use std::time::Duration;

#[derive(Default)]
struct KindStats {
    calls: u64,
    cache_hits: u64,
    failures: u64,
    retries: u64,
    repairs: u64,
    errors: BTreeMap<&'static str, u64>,
    /// Milliseconds of every call answered by the backend (cache hits excluded).
    latencies_ms: Vec<f64>,
}

/// One prompt kind's figures (or the total over all kinds).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct KindSummary {
    /// Calls made by the agent (cache hits included).
    pub calls: u64,
    pub cache_hits: u64,
    /// Calls that ended in an error (the agent used the fallback).
    pub failures: u64,
    /// HTTP attempts beyond the first (timeouts, 429, 5xx, connection errors).
    pub retries: u64,
    /// Repair turns sent after an answer that did not parse.
    pub repairs: u64,
    /// Failures by [`VlmError::code`](super::VlmError::code).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub errors: BTreeMap<String, u64>,
    /// Latency of the calls the backend answered (cache hits excluded), milliseconds.
    pub latency_ms_p50: Option<f64>,
    pub latency_ms_p95: Option<f64>,
}

/// Everything a run reports about its VLM.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StatsSnapshot {
    /// `VlmInfo::label()` of the backend.
    pub backend: String,
    pub total: KindSummary,
    /// By prompt kind (`goal_room`, …); kinds never called are absent.
    pub per_prompt: BTreeMap<String, KindSummary>,
}

impl StatsSnapshot {
    /// `vlm: 120 calls, 40 cached, 2 failed, p50 310 ms`.
    pub fn progress_line(&self) -> String {
        let t = &self.total;
        let mut s = format!("vlm: {} calls, {} cached, {} failed", t.calls, t.cache_hits, t.failures);
        if let Some(p) = t.latency_ms_p50 {
            s.push_str(&format!(", p50 {p:.0} ms"));
        }
        s
    }
}

/// One finished call, as the backend reports it.
#[derive(Clone, Copy, Debug, Default)]
pub struct CallRecord {
    pub cache_hit: bool,
    /// `Some(code)` if the call failed.
    pub error: Option<&'static str>,
    pub retries: u32,
    pub repairs: u32,
    /// Time spent in the backend (ignored for cache hits).
    pub latency: Duration,
}

/// Thread-safe accumulator.
#[derive(Default)]
pub struct Stats {
    inner: Mutex<BTreeMap<PromptKind, KindStats>>,
}

impl Stats {
    pub fn record(&self, kind: PromptKind, r: CallRecord) {
        let mut m = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        let k = m.entry(kind).or_default();
        k.calls += 1;
        k.retries += r.retries as u64;
        k.repairs += r.repairs as u64;
        if r.cache_hit {
            k.cache_hits += 1;
        } else {
            k.latencies_ms.push(r.latency.as_secs_f64() * 1e3);
        }
        if let Some(code) = r.error {
            k.failures += 1;
            *k.errors.entry(code).or_default() += 1;
        }
    }

    pub fn snapshot(&self, backend: &str) -> StatsSnapshot {
        let m = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        let mut per_prompt = BTreeMap::new();
        let mut all_lat = Vec::new();
        let mut total = KindSummary::default();
        for (kind, k) in m.iter() {
            per_prompt.insert(kind.as_str().to_string(), summarize(k, &k.latencies_ms));
            all_lat.extend_from_slice(&k.latencies_ms);
            total.calls += k.calls;
            total.cache_hits += k.cache_hits;
            total.failures += k.failures;
            total.retries += k.retries;
            total.repairs += k.repairs;
            for (c, n) in &k.errors {
                *total.errors.entry(c.to_string()).or_default() += n;
            }
        }
        total.latency_ms_p50 = percentile(&all_lat, 0.50);
        total.latency_ms_p95 = percentile(&all_lat, 0.95);
        StatsSnapshot { backend: backend.to_string(), total, per_prompt }
    }
}

fn summarize(k: &KindStats, lat: &[f64]) -> KindSummary {
    KindSummary {
        calls: k.calls,
        cache_hits: k.cache_hits,
        failures: k.failures,
        retries: k.retries,
        repairs: k.repairs,
        errors: k.errors.iter().map(|(c, n)| (c.to_string(), *n)).collect(),
        latency_ms_p50: percentile(lat, 0.50),
        latency_ms_p95: percentile(lat, 0.95),
    }
}

/// Nearest-rank percentile (`q` in [0, 1]); `None` for no samples (one definition for the workspace).
pub use api::math::percentile;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vlm_stats_percentiles_and_counts() {
        let s = Stats::default();
        for ms in 1..=100 {
            s.record(PromptKind::GoalRoom, CallRecord { latency: Duration::from_millis(ms), ..Default::default() });
        }
        s.record(PromptKind::GoalRoom, CallRecord { cache_hit: true, ..Default::default() });
        s.record(PromptKind::Revalidation, CallRecord { error: Some("timeout"), retries: 2, latency: Duration::from_millis(7), ..Default::default() });
        let snap = s.snapshot("test");
        let g = &snap.per_prompt["goal_room"];
        assert_eq!((g.calls, g.cache_hits, g.failures), (101, 1, 0));
        assert_eq!(g.latency_ms_p50, Some(50.0));
        assert_eq!(g.latency_ms_p95, Some(95.0));
        assert_eq!(snap.total.calls, 102);
        assert_eq!(snap.total.failures, 1);
        assert_eq!(snap.total.retries, 2);
        assert_eq!(snap.total.errors["timeout"], 1);
        let json = serde_json::to_value(&snap).unwrap();
        assert_eq!(json["per_prompt"]["revalidation"]["failures"], 1);
        assert!(snap.progress_line().starts_with("vlm: 102 calls, 1 cached, 1 failed"));
    }
}
