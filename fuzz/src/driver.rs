//! The fuzz loop of one target, inside one process: seeds first, unmutated, then mutants of the corpus until the
//! budget is spent. A panic is caught, its input saved under `crashes/`, and the loop goes on; a process abort
//! (allocation failure under the memory cap, stack overflow) ends the process, and the supervisor
//! ([`crate::supervise`]) saves the input file that was being read and starts the target again.
//!
//! Feedback is cheap and format-blind: a mutant that the loader accepts joins the corpus (up to
//! [`CORPUS_MAX`] entries), so later mutants start from inputs that get past the early checks.

use crate::mutate::Mutator;
use crate::targets::{Env, Target};
use serde::{Deserialize, Serialize};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Accepted mutants kept for further mutation.
pub const CORPUS_MAX: usize = 256;

/// How long one target runs: whichever comes first.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct Budget {
    pub execs: Option<u64>,
    pub seconds: Option<f64>,
}

/// A panic found: where, what, and the saved input.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Crash {
    pub kind: String,
    pub location: String,
    pub message: String,
    pub input: String,
    pub count: u64,
}

/// Counts of one run of one target (one process).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Counts {
    pub execs: u64,
    pub accepted: u64,
    pub rejected: u64,
    pub panics: u64,
    pub seeds: usize,
    pub seeds_accepted: usize,
    pub corpus: usize,
    pub seconds: f64,
    pub crashes: Vec<Crash>,
    /// Seeds the loader refused, with why (a seed may be refused on purpose, e.g. assimp's model with infinities).
    pub seed_refusals: Vec<String>,
    /// One refusal message per distinct first line, at most 8: what the loader says to bad input.
    pub sample_errors: Vec<String>,
}

static LAST_PANIC: Mutex<Option<(String, String)>> = Mutex::new(None);

/// Silence the default panic hook and remember the last panic's location and message instead.
pub fn install_panic_recorder() {
    std::panic::set_hook(Box::new(|info| {
        let loc = info.location().map(|l| format!("{}:{}", l.file(), l.line())).unwrap_or_else(|| "unknown".into());
        let msg = info
            .payload()
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| info.payload().downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_else(|| "(non-string payload)".into());
        if let Ok(mut g) = LAST_PANIC.lock() {
            *g = Some((loc, msg));
        }
    }));
}

/// Fuzz `target` in `work` (its setup folder) for `budget`; crashing inputs go to `crashes`. `progress` is
/// rewritten every 500 executions so a supervisor can recover the counts if the process dies.
pub fn run(target: &mut dyn Target, env: &Env, work: &Path, crashes: &Path, budget: Budget, seed: u64, progress: Option<&Path>) -> Result<Counts, String> {
    std::fs::create_dir_all(work).map_err(|e| format!("{}: {e}", work.display()))?;
    std::fs::create_dir_all(crashes).map_err(|e| format!("{}: {e}", crashes.display()))?;
    let seeds = target.setup(env, work)?;
    if seeds.is_empty() {
        return Err(format!("{}: no seed files found", target.name()));
    }
    let max_len = seeds.iter().map(|(_, s)| s.len()).max().unwrap_or(0) * 4 + (64 << 10);
    let mut m = Mutator::new(seed, max_len);
    let input = work.join(target.input_name());
    if let Some(d) = input.parent() {
        std::fs::create_dir_all(d).map_err(|e| format!("{}: {e}", d.display()))?;
    }
    let mut corpus: Vec<Vec<u8>> = seeds.iter().map(|(_, s)| s.clone()).collect();
    let mut c = Counts { seeds: seeds.len(), ..Default::default() };
    let start = Instant::now();
    let deadline = budget.seconds.map(|s| start + Duration::from_secs_f64(s));
    for (label, s) in &seeds {
        let bytes = target.encode(&mut m, s.clone());
        let refusals = c.rejected;
        if exec_one(target, &input, crashes, &bytes, &mut c)? {
            c.seeds_accepted += 1;
        } else if c.rejected > refusals {
            let why = target.exec(&input).err().unwrap_or_default();
            c.seed_refusals.push(format!("{label}: {}", why.lines().next().unwrap_or("")));
        }
    }
    let mut last_progress = 0;
    loop {
        if budget.execs.is_some_and(|n| c.execs >= n) || deadline.is_some_and(|d| Instant::now() >= d) {
            break;
        }
        let a = m.below(corpus.len());
        let b = m.below(corpus.len());
        let mutant = m.mutate(&corpus[a], &corpus[b], target.kind());
        let bytes = target.encode(&mut m, mutant.clone());
        if exec_one(target, &input, crashes, &bytes, &mut c)? && mutant != corpus[a] {
            if corpus.len() < CORPUS_MAX + seeds.len() {
                corpus.push(mutant);
            } else {
                // Replace an accepted mutant, never a seed.
                let i = seeds.len() + m.below(CORPUS_MAX);
                corpus[i] = mutant;
            }
        }
        if let Some(p) = progress {
            if c.execs - last_progress >= 500 {
                last_progress = c.execs;
                c.seconds = start.elapsed().as_secs_f64();
                c.corpus = corpus.len();
                let _ = std::fs::write(p, serde_json::to_vec(&c).unwrap_or_default());
            }
        }
    }
    c.seconds = start.elapsed().as_secs_f64();
    c.corpus = corpus.len();
    Ok(c)
}

/// Write `bytes` to `input`, run the loader on it and count the outcome; `Ok(true)`: accepted.
fn exec_one(target: &mut dyn Target, input: &Path, crashes: &Path, bytes: &[u8], c: &mut Counts) -> Result<bool, String> {
    std::fs::write(input, bytes).map_err(|e| format!("{}: {e}", input.display()))?;
    c.execs += 1;
    match catch_unwind(AssertUnwindSafe(|| target.exec(input))) {
        Ok(Ok(())) => {
            c.accepted += 1;
            Ok(true)
        }
        Ok(Err(e)) => {
            c.rejected += 1;
            let first = e.lines().next().unwrap_or("").chars().take(300).collect::<String>();
            if c.sample_errors.len() < 8 && !c.sample_errors.contains(&first) {
                c.sample_errors.push(first);
            }
            Ok(false)
        }
        Err(_) => {
            c.panics += 1;
            let (location, message) = LAST_PANIC.lock().ok().and_then(|mut g| g.take()).unwrap_or_else(|| ("unknown".into(), "unknown".into()));
            if let Some(k) = c.crashes.iter_mut().find(|k| k.location == location) {
                k.count += 1;
            } else {
                let saved = crashes.join(format!("panic-{}-{}", c.crashes.len(), target.input_name().replace('/', "_")));
                std::fs::write(&saved, bytes).map_err(|e| format!("{}: {e}", saved.display()))?;
                c.crashes.push(Crash {
                    kind: "panic".into(),
                    location,
                    message: message.chars().take(500).collect(),
                    input: saved.display().to_string(),
                    count: 1,
                });
            }
            Ok(false)
        }
    }
}
