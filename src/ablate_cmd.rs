//! `mcnav ablate`: the paper's ablations on one dataset — Table 2 (rows a–f: which of CMap, GR, MGR, BL, DC are
//! on) and Table 3 (four (τ_rev, τ_ree) pairs on the Table 2 row c configuration, which is the paper's Table 3
//! row c: both report 60.1 / 22.6) — each an ordinary resumable `mcnav eval --agent mcnav` run in `OUT/<exp>/`,
//! then `OUT/ablation.md` and `OUT/ablation.json` with SR/SPL beside the paper's numbers.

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
    let md = markdown(&a, &rows);
    std::fs::create_dir_all(&a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
    for (name, text) in [("ablation.md", md.clone()), ("ablation.json", serde_json::to_string_pretty(&rows)?)] {
        let p = a.out.join(name);
        std::fs::write(&p, text).with_context(|| format!("cannot write {}", p.display()))?;
    }
    print!("{md}");
    Ok(())
}

fn markdown(a: &AblateArgs, rows: &[Row]) -> String {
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
