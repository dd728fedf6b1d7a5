//! One target in its own process, under a memory cap, with its peak memory measured.
//!
//! The supervisor starts `mcnav-fuzz child …` with `RLIMIT_AS` set to the cap, so an unbounded allocation ends
//! in an allocation-failure abort instead of taking the machine down; it reads the child's counts from stdout
//! and its peak resident set from `wait4`'s `rusage`. A child that dies (signal or non-zero exit) is an abort:
//! the input file it was reading is saved under `crashes/`, its last progress counts are kept, and the target
//! starts again (another seed) on the rest of the budget.

use crate::driver::{Budget, Counts, Crash};
use crate::targets::Env;
use serde::{Deserialize, Serialize};
use std::io::Read;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

/// Restarts after aborts before a target is given up.
pub const MAX_RESTARTS: u32 = 20;

/// What one target did over the whole run.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct TargetReport {
    pub target: String,
    pub execs: u64,
    pub accepted: u64,
    pub rejected: u64,
    pub panics: u64,
    pub aborts: u64,
    pub crashes: Vec<Crash>,
    pub seeds: usize,
    pub seeds_accepted: usize,
    pub corpus: usize,
    pub seconds: f64,
    pub execs_per_s: f64,
    /// The largest resident set of the target's processes, MiB (`ru_maxrss`).
    pub peak_rss_mib: f64,
    pub rss_cap_mib: u64,
    pub restarts: u32,
    pub sample_errors: Vec<String>,
    pub seed_refusals: Vec<String>,
    /// Set when the target could not run at all (missing seed data).
    pub error: Option<String>,
}

impl TargetReport {
    pub fn clean(&self) -> bool {
        self.error.is_none() && self.panics == 0 && self.aborts == 0
    }

    fn absorb(&mut self, c: &Counts) {
        self.execs += c.execs;
        self.accepted += c.accepted;
        self.rejected += c.rejected;
        self.panics += c.panics;
        self.seeds = c.seeds;
        self.seeds_accepted = self.seeds_accepted.max(c.seeds_accepted);
        if self.seed_refusals.is_empty() {
            self.seed_refusals = c.seed_refusals.clone();
        }
        self.corpus = self.corpus.max(c.corpus);
        for k in &c.crashes {
            match self.crashes.iter_mut().find(|x| x.location == k.location) {
                Some(x) => x.count += k.count,
                None => self.crashes.push(k.clone()),
            }
        }
        for e in &c.sample_errors {
            if self.sample_errors.len() < 8 && !self.sample_errors.contains(e) {
                self.sample_errors.push(e.clone());
            }
        }
    }
}

/// How the supervisor runs a target.
#[derive(Clone, Debug)]
pub struct Options {
    pub exe: PathBuf,
    pub env: Env,
    pub out: PathBuf,
    pub budget: Budget,
    pub seed: u64,
    pub rss_cap_mib: u64,
}

/// Run `target` to the end of its budget in child processes.
pub fn supervise(target: &str, o: &Options) -> TargetReport {
    let mut r = TargetReport { target: target.to_string(), rss_cap_mib: o.rss_cap_mib, ..Default::default() };
    let work = o.out.join("work").join(target);
    let crashes = o.out.join("crashes").join(target);
    let progress = o.out.join("work").join(format!("{target}.progress.json"));
    let start = Instant::now();
    loop {
        let left_execs = o.budget.execs.map(|n| n.saturating_sub(r.execs));
        let left_secs = o.budget.seconds.map(|s| s - start.elapsed().as_secs_f64());
        if left_execs == Some(0) || left_secs.is_some_and(|s| s <= 0.0) {
            break;
        }
        let _ = std::fs::remove_file(&progress);
        let mut cmd = Command::new(&o.exe);
        cmd.arg("child").arg(target).arg("--work").arg(&work).arg("--crashes").arg(&crashes).arg("--progress").arg(&progress);
        cmd.arg("--seed").arg((o.seed + u64::from(r.restarts) * 7919).to_string());
        cmd.arg("--repo").arg(&o.env.repo).arg("--shared").arg(&o.env.shared).arg("--assimp").arg(&o.env.assimp).arg("--sh3d-jar").arg(&o.env.sh3d_jar);
        if let Some(n) = left_execs {
            cmd.arg("--execs").arg(n.to_string());
        }
        if let Some(s) = left_secs {
            cmd.arg("--seconds").arg(format!("{s:.3}"));
        }
        cmd.stdout(Stdio::piped()).stderr(Stdio::piped()).stdin(Stdio::null());
        let cap = o.rss_cap_mib.saturating_mul(1 << 20);
        // SAFETY: setrlimit is async-signal-safe; nothing else runs between fork and exec.
        unsafe {
            cmd.pre_exec(move || {
                let lim = libc::rlimit { rlim_cur: cap as libc::rlim_t, rlim_max: cap as libc::rlim_t };
                if libc::setrlimit(libc::RLIMIT_AS, &lim) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let mut child = match cmd.spawn() {
            Ok(c) => c,
            Err(e) => {
                r.error = Some(format!("cannot start {}: {e}", o.exe.display()));
                break;
            }
        };
        let (mut out, mut err) = (String::new(), String::new());
        if let Some(mut s) = child.stderr.take() {
            // stderr is small (only setup errors are printed); read it on a thread so stdout cannot block.
            let h = std::thread::spawn(move || {
                let mut e = String::new();
                let _ = s.read_to_string(&mut e);
                e
            });
            if let Some(mut so) = child.stdout.take() {
                let _ = so.read_to_string(&mut out);
            }
            err = h.join().unwrap_or_default();
        }
        let (status, rss_kib) = wait4(child.id() as libc::pid_t);
        r.peak_rss_mib = r.peak_rss_mib.max(rss_kib as f64 / 1024.0);
        match status {
            Exit::Code(0) => match serde_json::from_str::<Counts>(out.trim()) {
                Ok(c) => {
                    r.absorb(&c);
                    break;
                }
                Err(e) => {
                    r.error = Some(format!("unreadable child report ({e}): {}", out.chars().take(300).collect::<String>()));
                    break;
                }
            },
            Exit::Code(2) => {
                // Setup failed (missing seed data): the child said why.
                r.error = Some(err.trim().to_string());
                break;
            }
            how => {
                if let Some(c) = std::fs::read(&progress).ok().and_then(|b| serde_json::from_slice::<Counts>(&b).ok()) {
                    r.absorb(&c);
                }
                r.execs += 1;
                r.aborts += 1;
                let input = work.join(crate::targets::by_name(target).map(|t| t.input_name()).unwrap_or("input"));
                let saved = crashes.join(format!("abort-{}-{}", r.aborts, input.file_name().and_then(|n| n.to_str()).unwrap_or("input")));
                let _ = std::fs::create_dir_all(&crashes);
                let _ = std::fs::copy(&input, &saved);
                // What the process said as it died: the allocation failure or panic line, else its last line.
                let said = err.lines().find(|l| l.contains("memory allocation of") || l.contains("panicked at") || l.contains("overflowed its stack"));
                let last = said.or_else(|| err.lines().rev().find(|l| !l.trim().is_empty())).unwrap_or("").chars().take(300).collect::<String>();
                r.crashes.push(Crash { kind: "abort".into(), location: how.describe(), message: last, input: saved.display().to_string(), count: 1 });
                if r.restarts >= MAX_RESTARTS {
                    break;
                }
                r.restarts += 1;
            }
        }
    }
    r.seconds = start.elapsed().as_secs_f64();
    r.execs_per_s = if r.seconds > 0.0 { r.execs as f64 / r.seconds } else { 0.0 };
    r
}

#[derive(Clone, Copy, Debug)]
enum Exit {
    Code(i32),
    Signal(i32),
    Unknown,
}

impl Exit {
    fn describe(self) -> String {
        match self {
            Exit::Code(c) => format!("exit status {c}"),
            Exit::Signal(s) => format!("killed by signal {s}"),
            Exit::Unknown => "unknown exit".into(),
        }
    }
}

/// Reap `pid`; its exit and peak RSS (KiB).
fn wait4(pid: libc::pid_t) -> (Exit, i64) {
    let mut status = 0;
    // SAFETY: plain libc call on a child of this process; `ru` is a valid, zeroed rusage.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    let rc = unsafe { libc::wait4(pid, &mut status, 0, &mut ru) };
    if rc != pid {
        return (Exit::Unknown, 0);
    }
    let exit = if libc::WIFEXITED(status) {
        Exit::Code(libc::WEXITSTATUS(status))
    } else if libc::WIFSIGNALED(status) {
        Exit::Signal(libc::WTERMSIG(status))
    } else {
        Exit::Unknown
    };
    (exit, ru.ru_maxrss)
}

/// `report.json` and `report.md` in `out`.
pub fn write_reports(out: &Path, reports: &[TargetReport], header: &serde_json::Value) -> Result<(), String> {
    let json = serde_json::json!({ "run": header, "targets": reports });
    let j = out.join("report.json");
    std::fs::write(&j, serde_json::to_vec_pretty(&json).unwrap_or_default()).map_err(|e| format!("{}: {e}", j.display()))?;
    let md = out.join("report.md");
    std::fs::write(&md, markdown(reports, header)).map_err(|e| format!("{}: {e}", md.display()))
}

pub fn markdown(reports: &[TargetReport], header: &serde_json::Value) -> String {
    let mut s = format!("# mcnav-fuzz report\n\n`{}`\n\n", header["command"].as_str().unwrap_or(""));
    s += "| target | execs | accepted | rejected | panics | aborts | seeds (loaded) | execs/s | peak RSS MiB (cap) |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|\n";
    for r in reports {
        if let Some(e) = &r.error {
            s += &format!("| {} | — | | | | | | | could not run: {} |\n", r.target, e.replace('|', "/").replace('\n', " "));
            continue;
        }
        s += &format!(
            "| {} | {} | {} | {} | {} | {} | {} ({}) | {:.0} | {:.0} ({}) |\n",
            r.target, r.execs, r.accepted, r.rejected, r.panics, r.aborts, r.seeds, r.seeds_accepted, r.execs_per_s, r.peak_rss_mib, r.rss_cap_mib
        );
    }
    for r in reports {
        for c in &r.crashes {
            s += &format!("\n- **{} {}** at `{}` ×{}: {} (input `{}`)", r.target, c.kind, c.location, c.count, c.message, c.input);
        }
    }
    s.push('\n');
    s
}
