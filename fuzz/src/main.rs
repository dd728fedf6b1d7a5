//! `mcnav-fuzz`: `list`, `run` (every target, or those named, each in its own capped process), `replay` (one
//! input once, to reproduce a crash) and the internal `child`.

use anyhow::{anyhow, bail, Result};
use clap::{Args, Parser, Subcommand};
use mcnav_fuzz::driver::{self, Budget};
use mcnav_fuzz::supervise::{self, Options, TargetReport};
use mcnav_fuzz::targets::{self, Env};
use std::path::PathBuf;

#[derive(Parser)]
#[command(name = "mcnav-fuzz", about = "Mutation fuzzing of every mcnav loader over real seed files")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Args, Clone)]
struct Data {
    /// The repository (bundled scenes, episodes, profiles, fuzz/seeds).
    #[arg(long, default_value = ".")]
    repo: PathBuf,
    /// The shared data folder (Habitat episode files).
    #[arg(long, default_value = "../shared")]
    shared: PathBuf,
    /// assimp's test models (Debian's assimp-testmodels).
    #[arg(long, default_value = "/usr/share/assimp/models")]
    assimp: PathBuf,
    /// Sweet Home 3D's jar (Debian's sweethome3d).
    #[arg(long, default_value = sim::authoring::sh3d::DEFAULT_SH3D_JAR)]
    sh3d_jar: PathBuf,
}

impl Data {
    fn env(&self) -> Env {
        let abs = |p: &PathBuf| std::path::absolute(p).unwrap_or_else(|_| p.clone());
        Env { repo: abs(&self.repo), shared: abs(&self.shared), assimp: abs(&self.assimp), sh3d_jar: abs(&self.sh3d_jar) }
    }
}

#[derive(Subcommand)]
enum Cmd {
    /// The targets, one per loader.
    List,
    /// Fuzz the targets named (all when none), each in its own process under a memory cap.
    Run {
        targets: Vec<String>,
        /// Executions per target.
        #[arg(long)]
        execs: Option<u64>,
        /// Seconds per target.
        #[arg(long)]
        seconds: Option<f64>,
        /// Minutes in all, shared evenly by the targets (with --jobs J, J run at a time).
        #[arg(long)]
        minutes: Option<f64>,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Address-space cap of each target process, MiB: an input that needs more aborts and is reported.
        #[arg(long, default_value_t = 2048)]
        rss_cap_mib: u64,
        /// Targets run at a time.
        #[arg(long, short = 'j', default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
        jobs: u32,
        /// Output folder: report.json, report.md, crashes/TARGET/, work/.
        #[arg(long, default_value = "results/fuzz")]
        out: PathBuf,
        #[command(flatten)]
        data: Data,
    },
    /// Run one input file through a target once and print what the loader said.
    Replay {
        target: String,
        input: PathBuf,
        /// Address-space cap (MiB) for this process, as `run` gives each target, so an abort reproduces.
        #[arg(long, default_value_t = 2048)]
        rss_cap_mib: u64,
        #[command(flatten)]
        data: Data,
    },
    #[command(hide = true)]
    Child {
        target: String,
        #[arg(long)]
        work: PathBuf,
        #[arg(long)]
        crashes: PathBuf,
        #[arg(long)]
        progress: Option<PathBuf>,
        #[arg(long)]
        execs: Option<u64>,
        #[arg(long)]
        seconds: Option<f64>,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[command(flatten)]
        data: Data,
    },
}

fn main() {
    let cli = Cli::parse();
    match run(cli.cmd) {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::exit(2);
        }
    }
}

fn run(cmd: Cmd) -> Result<i32> {
    match cmd {
        Cmd::List => {
            for t in targets::all() {
                println!("{}", t.name());
            }
            Ok(0)
        }
        Cmd::Child { target, work, crashes, progress, execs, seconds, seed, data } => {
            let mut t = targets::by_name(&target).ok_or_else(|| anyhow!("unknown target '{target}'"))?;
            driver::install_panic_recorder();
            let c = driver::run(t.as_mut(), &data.env(), &work, &crashes, Budget { execs, seconds }, seed, progress.as_deref()).map_err(|e| anyhow!(e))?;
            println!("{}", serde_json::to_string(&c)?);
            Ok(0)
        }
        Cmd::Replay { target, input, rss_cap_mib, data } => {
            let mut t = targets::by_name(&target).ok_or_else(|| anyhow!("unknown target '{target}'"))?;
            let cap = rss_cap_mib.saturating_mul(1 << 20);
            let lim = libc::rlimit { rlim_cur: cap as libc::rlim_t, rlim_max: cap as libc::rlim_t };
            // SAFETY: setrlimit only reads `lim`; lowering this process's own limit is always allowed.
            if unsafe { libc::setrlimit(libc::RLIMIT_AS, &lim) } != 0 {
                bail!("cannot set the address-space cap: {}", std::io::Error::last_os_error());
            }
            let dir = tempfile::tempdir()?;
            t.setup(&data.env(), dir.path()).map_err(|e| anyhow!(e))?;
            let path = dir.path().join(t.input_name());
            if let Some(d) = path.parent() {
                std::fs::create_dir_all(d)?;
            }
            std::fs::copy(&input, &path).map_err(|e| anyhow!("{}: {e}", input.display()))?;
            match t.exec(&path) {
                Ok(()) => println!("accepted"),
                Err(e) => println!("refused: {e}"),
            }
            Ok(0)
        }
        Cmd::Run { targets: names, execs, seconds, minutes, seed, rss_cap_mib, jobs, out, data } => {
            let names: Vec<String> = if names.is_empty() { targets::all().iter().map(|t| t.name().to_string()).collect() } else { names };
            for n in &names {
                if targets::by_name(n).is_none() {
                    bail!("unknown target '{n}' (mcnav-fuzz list names them)");
                }
            }
            let seconds = match (seconds, minutes) {
                (Some(_), Some(_)) => bail!("give --seconds (per target) or --minutes (in all), not both"),
                (s, None) => s,
                (None, Some(m)) => Some(m * 60.0 * f64::from(jobs) / names.len() as f64),
            };
            if execs.is_none() && seconds.is_none() {
                bail!("give a budget: --execs N and/or --seconds S per target, or --minutes M in all");
            }
            std::fs::create_dir_all(&out).map_err(|e| anyhow!("{}: {e}", out.display()))?;
            let o = Options { exe: std::env::current_exe()?, env: data.env(), out: out.clone(), budget: Budget { execs, seconds }, seed, rss_cap_mib };
            let queue = std::sync::Mutex::new(names.iter().cloned().enumerate().collect::<Vec<_>>());
            let done = std::sync::Mutex::new(Vec::<(usize, TargetReport)>::new());
            std::thread::scope(|s| {
                for _ in 0..jobs {
                    s.spawn(|| loop {
                        let Some((i, t)) = queue.lock().unwrap().pop() else { break };
                        let r = supervise::supervise(&t, &o);
                        eprintln!(
                            "{:<14} {:>9} execs  {:>7.0}/s  panics {}  aborts {}  peak RSS {:.0} MiB{}",
                            r.target,
                            r.execs,
                            r.execs_per_s,
                            r.panics,
                            r.aborts,
                            r.peak_rss_mib,
                            r.error.as_ref().map(|e| format!("  ERROR: {e}")).unwrap_or_default()
                        );
                        done.lock().unwrap().push((i, r));
                    });
                }
            });
            let mut reports = done.into_inner().unwrap();
            reports.sort_by_key(|(i, _)| *i);
            let reports: Vec<TargetReport> = reports.into_iter().map(|(_, r)| r).collect();
            let header = serde_json::json!({
                "command": std::env::args().collect::<Vec<_>>().join(" "),
                "seed": seed,
                "rss_cap_mib": rss_cap_mib,
                "jobs": jobs,
                "budget": { "execs": execs, "seconds_per_target": seconds },
            });
            supervise::write_reports(&out, &reports, &header).map_err(|e| anyhow!(e))?;
            print!("{}", supervise::markdown(&reports, &header));
            Ok(if reports.iter().all(TargetReport::clean) { 0 } else { 1 })
        }
    }
}
