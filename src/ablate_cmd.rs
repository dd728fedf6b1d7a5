//! `mcnav ablate`: the paper's ablations on one dataset — Table 2 (rows a–f: which of CMap, GR, MGR, BL, DC are
//! on) and Table 3 (four (τ_rev, τ_ree) pairs on the Table 2 row c configuration, which is the paper's Table 3
//! row c: both report 60.1 / 22.6) — each an ordinary resumable `mcnav eval --agent mcnav` run in `OUT/<exp>/`,
//! then `OUT/ablation.md` and `OUT/ablation.json` with SR/SPL beside the paper's numbers, and the paper's orderings
//! (b > a, c > b, c > d, e > a, f > c, f > a, the Table 3 pair c above the others) tested on the paired episodes:
//! which hold, which are reversed, and which are resolved at this sample size.

use crate::eval_cmd::{run_eval, EvalArgs, RunArgs};
use anyhow::{anyhow, bail, Context, Result};
use serde::Serialize;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct AblateArgs {
    /// Profile, dataset, scenes, `-j`, `--set` and `--vlm…` options, applied to every experiment (the paper's
    /// ablations are on IIN: `--profile mcnav-iin`).
    #[command(flatten)]
    pub run: RunArgs,
    /// Output folder; each experiment is a run in OUT/<exp>/ (rerun to resume).
    #[arg(long)]
    pub out: PathBuf,
    /// Experiments to run, comma-separated (`t2a…t2f`, `t3a…t3d`); default all.
    #[arg(long, value_delimiter = ',')]
    pub only: Vec<String>,
}

/// One experiment of the paper's Tables 2 and 3.
struct Experiment {
    id: &'static str,
    table: u8,
    row: char,
    /// Switches from `McnavConfig::ablation_row`.
    switches: char,
    tau: (f64, f64),
    /// The paper's SR, SPL (%).
    paper: (f64, f64),
}

const EXPERIMENTS: [Experiment; 10] = [
    Experiment { id: "t2a", table: 2, row: 'a', switches: 'a', tau: (0.7, 0.5), paper: (55.8, 21.0) },
    Experiment { id: "t2b", table: 2, row: 'b', switches: 'b', tau: (0.7, 0.5), paper: (57.4, 21.6) },
    Experiment { id: "t2c", table: 2, row: 'c', switches: 'c', tau: (0.7, 0.5), paper: (60.1, 22.6) },
    Experiment { id: "t2d", table: 2, row: 'd', switches: 'd', tau: (0.7, 0.5), paper: (52.1, 18.5) },
    Experiment { id: "t2e", table: 2, row: 'e', switches: 'e', tau: (0.7, 0.5), paper: (57.8, 22.0) },
    Experiment { id: "t2f", table: 2, row: 'f', switches: 'f', tau: (0.7, 0.5), paper: (61.4, 23.9) },
    Experiment { id: "t3a", table: 3, row: 'a', switches: 'c', tau: (0.5, 0.3), paper: (54.3, 19.6) },
    Experiment { id: "t3b", table: 3, row: 'b', switches: 'c', tau: (0.6, 0.4), paper: (59.1, 21.9) },
    // Same configuration as t2c: its run is reused.
    Experiment { id: "t3c", table: 3, row: 'c', switches: 'c', tau: (0.7, 0.5), paper: (60.1, 22.6) },
    Experiment { id: "t3d", table: 3, row: 'd', switches: 'c', tau: (0.8, 0.6), paper: (58.8, 21.8) },
];

#[derive(Serialize)]
struct Row {
    id: String,
    table: u8,
    row: char,
    cmap: bool,
    gr: bool,
    mgr: bool,
    bl: bool,
    dc: bool,
    tau_rev: f64,
    tau_ree: f64,
    run: String,
    episodes: usize,
    sr: f64,
    spl: f64,
    /// 95 % intervals in percent (Wilson for SR, bootstrap for SPL).
    sr_ci95: [f64; 2],
    spl_ci95: [f64; 2],
    /// Whether the run gave any component ground truth (then an upper bound).
    upper_bound: bool,
    paper_sr: f64,
    paper_spl: f64,
    failure_modes: std::collections::BTreeMap<String, usize>,
}

/// The paper's orderings (§5 and Tables 2–3): (better, worse) by its SR. GR helps (b > a), MGR helps (c > b),
/// removing BL hurts (c > d), CMap with DC beats the base (e > a), DC on top helps (f > c), the full model beats
/// the base (f > a), and τ = (0.7, 0.5) is the best threshold pair (t3c above t3a, t3b, t3d).
const ORDERINGS: &[(&str, &str)] =
    &[("t2b", "t2a"), ("t2c", "t2b"), ("t2c", "t2d"), ("t2e", "t2a"), ("t2f", "t2c"), ("t2f", "t2a"), ("t3c", "t3a"), ("t3c", "t3b"), ("t3c", "t3d")];

/// One of the paper's orderings, tested on this dataset's paired episodes.
#[derive(Serialize)]
struct Ordering {
    better: String,
    worse: String,
    paper_delta_sr: f64,
    /// Here, better − worse (percentage points).
    delta_sr: f64,
    mcnemar_p: f64,
    delta_spl: f64,
    delta_spl_ci95: [f64; 2],
    /// `holds` (same sign as the paper's), `reversed`, or `equal`.
    verdict: &'static str,
    /// SR difference significant (McNemar p < 0.05) or the SPL interval excluding 0.
    resolved: bool,
}

/// The paper's orderings among the experiments run, each tested by [`bench::compare::compare`].
fn orderings(out: &std::path::Path, rows: &[Row]) -> Result<Vec<Ordering>> {
    let mut v = Vec::new();
    for (better, worse) in ORDERINGS {
        let (Some(b), Some(w)) = (rows.iter().find(|r| r.id == *better), rows.iter().find(|r| r.id == *worse)) else { continue };
        let c = bench::compare::compare(&out.join(&w.run), &out.join(&b.run)).map_err(|e| anyhow!("ordering {better} > {worse}: {e}"))?;
        let d = 100.0 * (c.sr_b - c.sr_a);
        let spl = (100.0 * c.spl.mean, c.spl.ci95.map(|x| 100.0 * x));
        v.push(Ordering {
            better: better.to_string(),
            worse: worse.to_string(),
            paper_delta_sr: b.paper_sr - w.paper_sr,
            delta_sr: d,
            mcnemar_p: c.mcnemar_p,
            delta_spl: spl.0,
            delta_spl_ci95: spl.1,
            verdict: if d.abs() < 1e-9 {
                "equal"
            } else if d > 0.0 {
                "holds"
            } else {
                "reversed"
            },
            resolved: c.mcnemar_p < 0.05 || spl.1[0] > 0.0 || spl.1[1] < 0.0,
        });
    }
    Ok(v)
}

pub fn ablate(a: AblateArgs) -> Result<()> {
    for o in &a.only {
        if !EXPERIMENTS.iter().any(|e| e.id == o) {
            bail!("--only {o}: unknown experiment (known: {})", EXPERIMENTS.iter().map(|e| e.id).collect::<Vec<_>>().join(", "));
        }
    }
    let wanted = |id: &str| a.only.is_empty() || a.only.iter().any(|o| o == id);
    let base = agent::mcnav::McnavConfig::default();
    let mut rows = Vec::new();
    for e in EXPERIMENTS.iter().filter(|e| wanted(e.id)) {
        let c = base.ablation_row(e.switches).ok_or_else(|| anyhow!("no ablation row {}", e.switches))?;
        // Table 3 row c is Table 2 row c.
        let dir = if e.id == "t3c" { "t2c" } else { e.id };
        let mut run = a.run.clone();
        run.overrides.extend([
            format!("agent.cmap={}", c.cmap),
            format!("agent.gr={}", c.gr),
            format!("agent.mgr={}", c.mgr),
            format!("agent.bl={}", c.bl),
            format!("agent.dc={}", c.dc),
            format!("agent.tau_rev={}", toml::Value::Float(e.tau.0)),
            format!("agent.tau_ree={}", toml::Value::Float(e.tau.1)),
        ]);
        let args = EvalArgs {
            run,
            agent: "mcnav".into(),
            out: a.out.join(dir),
            shard: None,
            quiet: true,
            no_diagnosis: false,
            batch_render: "auto".into(),
            video: video::VideoMode::None,
            scene_dataset: None,
        };
        eprintln!(
            "== ablation {} (Table {} row {}): cmap={} gr={} mgr={} bl={} dc={} tau_rev={} tau_ree={} → {}",
            e.id,
            e.table,
            e.row,
            c.cmap,
            c.gr,
            c.mgr,
            c.bl,
            c.dc,
            e.tau.0,
            e.tau.1,
            args.out.display()
        );
        let s = run_eval(&args)?;
        if crate::eval_cmd::interrupted() {
            bail!("interrupted during {}: rerun the same command to resume", e.id);
        }
        rows.push(Row {
            id: e.id.into(),
            table: e.table,
            row: e.row,
            cmap: c.cmap,
            gr: c.gr,
            mgr: c.mgr,
            bl: c.bl,
            dc: c.dc,
            tau_rev: e.tau.0,
            tau_ree: e.tau.1,
            run: dir.into(),
            episodes: s.overall.num_episodes,
            sr: 100.0 * s.overall.success,
            spl: 100.0 * s.overall.spl,
            sr_ci95: s.overall.success_ci95.map(|x| 100.0 * x),
            spl_ci95: s.overall.spl_ci95.map(|x| 100.0 * x),
            upper_bound: s.upper_bound,
            paper_sr: e.paper.0,
            paper_spl: e.paper.1,
            failure_modes: s.failure_modes.clone(),
        });
    }
    let ords = orderings(&a.out, &rows)?;
    let md = markdown(&a, &rows, &ords);
    std::fs::create_dir_all(&a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
    let json = serde_json::json!({"experiments": rows, "orderings": ords});
    for (name, text) in [("ablation.md", md.clone()), ("ablation.json", serde_json::to_string_pretty(&json)?)] {
        let p = a.out.join(name);
        std::fs::write(&p, text).with_context(|| format!("cannot write {}", p.display()))?;
    }
    print!("{md}");
    Ok(())
}

fn markdown(a: &AblateArgs, rows: &[Row], ords: &[Ordering]) -> String {
    let tick = |b: bool| if b { "✓" } else { "" };
    let ci = |c: [f64; 2]| format!("[{:.1}, {:.1}]", c[0], c[1]);
    let mut md = format!(
        "# MCNav ablations on {} ({})\n\nSR / SPL (%) with 95 % intervals on this dataset. Each row is a run in `{}/<run>/`.\n",
        a.run.profile,
        a.run.episodes.display(),
        a.out.display()
    );
    if rows.iter().any(|r| r.upper_bound) {
        md.push_str("\n**Upper bound (oracle perception/VLM):** components of these runs were given ground truth (`[oracle]` in each run's `config.toml`).\n");
    }
    if rows.iter().any(|r| r.table == 2) {
        md.push_str("\n## Table 2: modules\n\n| Exp | CMap | GR | MGR | BL | DC | SR | SR 95 % | SPL | SPL 95 % | episodes | run |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n");
        for r in rows.iter().filter(|r| r.table == 2) {
            md.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {:.1} | {} | {:.1} | {} | {} | {} |\n",
                r.row,
                tick(r.cmap),
                tick(r.gr),
                tick(r.mgr),
                tick(r.bl),
                tick(r.dc),
                r.sr,
                ci(r.sr_ci95),
                r.spl,
                ci(r.spl_ci95),
                r.episodes,
                r.run
            ));
        }
    }
    if rows.iter().any(|r| r.table == 3) {
        md.push_str("\n## Table 3: thresholds (Table 2 row c modules: CMap, GR, MGR, BL)\n\n| Exp | Threshold | SR | SR 95 % | SPL | SPL 95 % | episodes | run |\n|---|---|---|---|---|---|---|---|\n");
        for r in rows.iter().filter(|r| r.table == 3) {
            md.push_str(&format!(
                "| {} | τ_rev={}, τ_ree={} | {:.1} | {} | {:.1} | {} | {} | {} |\n",
                r.row,
                r.tau_rev,
                r.tau_ree,
                r.sr,
                ci(r.sr_ci95),
                r.spl,
                ci(r.spl_ci95),
                r.episodes,
                r.run
            ));
        }
    }
    md.push_str(
        "\n## The paper's figures (settings differ)\n\nHM3D Instance-Image Nav, 1,000 episodes, Qwen2.5-VL-7B and LightGlue, photographic scenes; not this \
         dataset, detector, matcher or VLM, so these are for orientation, not comparison.\n\n| Exp | paper SR | paper SPL |\n|---|---|---|\n",
    );
    for r in rows {
        md.push_str(&format!(
            "| {} ({}) | {:.1} | {:.1} |\n",
            r.id,
            if r.table == 2 { format!("row {}", r.row) } else { format!("τ_rev={}, τ_ree={}", r.tau_rev, r.tau_ree) },
            r.paper_sr,
            r.paper_spl
        ));
    }
    if !ords.is_empty() {
        let n = rows.iter().map(|r| r.episodes).min().unwrap_or(0);
        md.push_str(&format!(
            "\n## The paper's orderings at this sample size ({n} paired episodes)\n\nHere = better − worse on the same episodes: ΔSR with McNemar's exact \
             test, ΔSPL with a paired bootstrap 95 % interval (`mcnav compare`). *Resolved*: p < 0.05 or the ΔSPL interval excludes 0.\n\n\
             | ordering (paper) | paper ΔSR | ΔSR here | McNemar p | ΔSPL here [95 %] | direction | resolved |\n|---|---|---|---|---|---|---|\n"
        ));
        for o in ords {
            md.push_str(&format!(
                "| {} > {} | {:+.1} | {:+.1} | {:.3} | {:+.1} [{:+.1}, {:+.1}] | {} | {} |\n",
                o.better,
                o.worse,
                o.paper_delta_sr,
                o.delta_sr,
                o.mcnemar_p,
                o.delta_spl,
                o.delta_spl_ci95[0],
                o.delta_spl_ci95[1],
                o.verdict,
                if o.resolved { "yes" } else { "no" }
            ));
        }
    }
    let mut reasons: std::collections::BTreeSet<&str> = Default::default();
    for r in rows {
        reasons.extend(r.failure_modes.keys().map(String::as_str));
    }
    if !reasons.is_empty() {
        md.push_str("\n## Failure modes (ground truth; episodes)\n\n| Exp |");
        for k in &reasons {
            md.push_str(&format!(" {k} |"));
        }
        md.push_str(&format!("\n|---|{}\n", "---|".repeat(reasons.len())));
        for r in rows {
            md.push_str(&format!("| {} |", r.id));
            for k in &reasons {
                md.push_str(&format!(" {} |", r.failure_modes.get(*k).copied().unwrap_or(0)));
            }
            md.push('\n');
        }
    }
    md
}
