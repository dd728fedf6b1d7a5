//! `mcnav compare RUN_A RUN_B`: two runs on the same episodes, compared episode by episode.
//!
//! Success is compared with McNemar's exact test on the discordant episodes (A failed and B succeeded, or the
//! reverse): under "no difference" each discordant episode is a fair coin, so the two-sided p-value is the
//! binomial tail `2·P(X ≤ min(b, c))`, X ~ Bin(b + c, ½), capped at 1. SPL and SoftSPL are compared by the paired
//! difference (B − A) per episode with a seeded bootstrap 95 % interval over episodes ([`crate::intervals`]).
//! Only episodes both runs recorded count; the others are listed by number.

use crate::eval::{read_records, RunConfig};
use crate::runner::EpisodeRecord;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

#[derive(Clone, Debug, Serialize)]
pub struct PairedDiff {
    /// Mean of B − A over the paired episodes.
    pub mean: f64,
    pub ci95: [f64; 2],
}

#[derive(Clone, Debug, Serialize)]
pub struct Comparison {
    pub a: String,
    pub b: String,
    pub paired_episodes: usize,
    pub only_in_a: usize,
    pub only_in_b: usize,
    pub sr_a: f64,
    pub sr_b: f64,
    /// Episodes A failed and B succeeded.
    pub b_won: usize,
    /// Episodes A succeeded and B failed.
    pub a_won: usize,
    /// McNemar's exact two-sided p-value for the success difference.
    pub mcnemar_p: f64,
    pub spl: PairedDiff,
    pub soft_spl: PairedDiff,
    /// Whether either run had ground truth (`oracle.*`): the comparison is then between upper bounds.
    pub upper_bound: bool,
}

/// McNemar's exact two-sided p-value for `b` and `c` discordant pairs.
pub fn mcnemar_exact(b: usize, c: usize) -> f64 {
    let n = b + c;
    if n == 0 {
        return 1.0;
    }
    let k = b.min(c);
    // Σ_{i ≤ k} C(n, i) / 2^n, in logs so large n does not overflow.
    let ln_fact = |m: usize| (1..=m).map(|x| (x as f64).ln()).sum::<f64>();
    let ln_n = ln_fact(n);
    let tail: f64 = (0..=k).map(|i| (ln_n - ln_fact(i) - ln_fact(n - i) - n as f64 * std::f64::consts::LN_2).exp()).sum();
    (2.0 * tail).min(1.0)
}

fn load(dir: &Path) -> Result<(RunConfig, BTreeMap<String, EpisodeRecord>), String> {
    let cfg = RunConfig::load(&dir.join("config.toml"))?;
    let recs = read_records(&dir.join("episodes.jsonl"))?;
    if recs.is_empty() {
        return Err(format!("{}: no episode records", dir.display()));
    }
    Ok((cfg, recs.into_iter().map(|r| (r.key.clone(), r)).collect()))
}

pub fn compare(a: &Path, b: &Path) -> Result<Comparison, String> {
    let (ca, ra) = load(a)?;
    let (cb, rb) = load(b)?;
    if ca.profile.task != cb.profile.task {
        return Err(format!(
            "{} is a {} run and {} a {} run: compare runs of one task",
            a.display(),
            ca.profile.task.as_str(),
            b.display(),
            cb.profile.task.as_str()
        ));
    }
    let keys: Vec<&String> = ra.keys().filter(|k| rb.contains_key(*k)).collect();
    if keys.is_empty() {
        return Err(format!("{} and {} share no episode", a.display(), b.display()));
    }
    let ok = |r: &EpisodeRecord| r.success > 0.0;
    let (mut a_won, mut b_won, mut sa, mut sb) = (0, 0, 0, 0);
    let (mut spl, mut soft) = (Vec::new(), Vec::new());
    for k in &keys {
        let (x, y) = (&ra[*k], &rb[*k]);
        sa += ok(x) as usize;
        sb += ok(y) as usize;
        match (ok(x), ok(y)) {
            (true, false) => a_won += 1,
            (false, true) => b_won += 1,
            _ => {}
        }
        spl.push(y.spl as f64 - x.spl as f64);
        soft.push(y.soft_spl as f64 - x.soft_spl as f64);
    }
    let n = keys.len();
    let diff = |v: &[f64], seed| PairedDiff { mean: v.iter().sum::<f64>() / v.len() as f64, ci95: crate::intervals::bootstrap_mean(v, seed) };
    Ok(Comparison {
        a: a.display().to_string(),
        b: b.display().to_string(),
        paired_episodes: n,
        only_in_a: ra.len() - n,
        only_in_b: rb.len() - n,
        sr_a: sa as f64 / n as f64,
        sr_b: sb as f64 / n as f64,
        b_won,
        a_won,
        mcnemar_p: mcnemar_exact(a_won, b_won),
        spl: diff(&spl, 0),
        soft_spl: diff(&soft, 1),
        upper_bound: ca.profile.oracle.any() || cb.profile.oracle.any(),
    })
}

/// The comparison as Markdown.
pub fn markdown(c: &Comparison) -> String {
    let pct = |x: f64| format!("{:.1}", 100.0 * x);
    let mut md = format!("# {} vs {}\n\n", c.b, c.a);
    if c.upper_bound {
        md.push_str("**Upper bound:** at least one run gave a component ground truth (`oracle.*`).\n\n");
    }
    md.push_str(&format!(
        "{} paired episodes ({} only in A, {} only in B).\n\n| | A | B | B − A | 95 % / test |\n|---|---|---|---|---|\n",
        c.paired_episodes, c.only_in_a, c.only_in_b
    ));
    md.push_str(&format!(
        "| SR | {} | {} | {:+.1} | McNemar exact p = {:.3} (B won {}, A won {}) |\n",
        pct(c.sr_a),
        pct(c.sr_b),
        100.0 * (c.sr_b - c.sr_a),
        c.mcnemar_p,
        c.b_won,
        c.a_won
    ));
    for (name, d) in [("SPL", &c.spl), ("SoftSPL", &c.soft_spl)] {
        md.push_str(&format!("| {name} | | | {:+.1} | [{:+.1}, {:+.1}] (paired bootstrap) |\n", 100.0 * d.mean, 100.0 * d.ci95[0], 100.0 * d.ci95[1]));
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mcnemar_matches_the_binomial_tail() {
        assert_eq!(mcnemar_exact(0, 0), 1.0);
        // 0 vs 6 discordant: 2 · (1/2)^6 = 0.03125.
        assert!((mcnemar_exact(0, 6) - 0.03125).abs() < 1e-12);
        // 1 vs 5: 2 · (1 + 6)/64 = 0.21875.
        assert!((mcnemar_exact(5, 1) - 0.21875).abs() < 1e-12);
        assert_eq!(mcnemar_exact(3, 3), 1.0);
        // Large counts stay finite: 40 vs 60 → about 0.057.
        let p = mcnemar_exact(40, 60);
        assert!((p - 0.0569).abs() < 1e-3, "{p}");
    }
}
