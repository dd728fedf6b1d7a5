//! Running one evaluation as many scheduler tasks: `--shard auto` (the task's index and count from Slurm's or
//! Kubernetes' environment) and `mcnav submit slurm` (an array job of `mcnav eval --shard auto` tasks plus a
//! `mcnav merge` job that runs when they all succeed). Kubernetes: `docs/kubernetes/`.

use anyhow::{anyhow, bail, Context, Result};
use clap::Parser;
use std::path::{Path, PathBuf};
use std::process::Command;

/// `--shard`: `I/N`, or `auto` / `auto/N` (index and count from the scheduler, see [`ShardSpec::resolve`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ShardSpec {
    Fixed([usize; 2]),
    Auto(Option<usize>),
}

pub fn parse_shard(s: &str) -> Result<ShardSpec, String> {
    let count = |n: &str| -> Result<usize, String> {
        match n.parse::<usize>() {
            Ok(n) if n > 0 => Ok(n),
            _ => Err(format!("--shard '{s}': N must be a positive number")),
        }
    };
    if s == "auto" {
        return Ok(ShardSpec::Auto(None));
    }
    if let Some(n) = s.strip_prefix("auto/") {
        return Ok(ShardSpec::Auto(Some(count(n)?)));
    }
    let (i, n) = s.split_once('/').ok_or_else(|| format!("--shard '{s}' must be I/N, auto or auto/N"))?;
    let i: usize = i.parse().map_err(|_| format!("--shard '{s}': I is not a number"))?;
    let n = count(n)?;
    if i >= n {
        return Err(format!("--shard '{s}' needs 0 <= I < N"));
    }
    Ok(ShardSpec::Fixed([i, n]))
}

impl ShardSpec {
    /// `[index, count]`. `auto` reads Slurm's array variables (`SLURM_ARRAY_TASK_ID` with
    /// `SLURM_ARRAY_TASK_COUNT`, or with `SLURM_ARRAY_TASK_MIN`/`MAX` for an array that does not start at 0:
    /// index = ID − MIN, count = MAX − MIN + 1), else Kubernetes' `JOB_COMPLETION_INDEX`, whose count Kubernetes
    /// does not export: give it as `auto/N` (the Job's `completions`). With `auto/N` under Slurm, N must equal
    /// the array's size.
    pub fn resolve(self, env: &dyn Fn(&str) -> Option<String>) -> Result<[usize; 2], String> {
        let want = match self {
            ShardSpec::Fixed(s) => return Ok(s),
            ShardSpec::Auto(n) => n,
        };
        let num = |k: &str| -> Result<Option<usize>, String> {
            match env(k) {
                None => Ok(None),
                Some(v) if v.trim().is_empty() => Ok(None),
                Some(v) => v.trim().parse().map(Some).map_err(|_| format!("--shard auto: ${k} = '{v}' is not a number")),
            }
        };
        let (index, count, from) = if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
            let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let count = match (num("SLURM_ARRAY_TASK_MAX")?, num("SLURM_ARRAY_TASK_COUNT")?) {
                (Some(max), _) if max >= min => max - min + 1,
                (_, Some(c)) => c,
                _ => return Err("--shard auto: $SLURM_ARRAY_TASK_ID is set but neither $SLURM_ARRAY_TASK_MAX nor $SLURM_ARRAY_TASK_COUNT".into()),
            };
            if let Some(c) = num("SLURM_ARRAY_TASK_COUNT")? {
                if c != count {
                    return Err(format!(
                        "--shard auto: the array has {c} tasks but spans {min}..={}: an array with a step or gaps cannot be split evenly; use 0-{}",
                        min + count - 1,
                        c - 1
                    ));
                }
            }
            if id < min {
                return Err(format!("--shard auto: $SLURM_ARRAY_TASK_ID {id} is below $SLURM_ARRAY_TASK_MIN {min}"));
            }
            if let Some(n) = want.filter(|&n| n != count) {
                return Err(format!("--shard auto/{n}: the Slurm array has {count} tasks"));
            }
            (id - min, count, "Slurm")
        } else if let Some(i) = num("JOB_COMPLETION_INDEX")? {
            let count = want.ok_or(
                "--shard auto: $JOB_COMPLETION_INDEX is set but Kubernetes does not export the count; use --shard auto/N with N = the Job's completions",
            )?;
            (i, count, "Kubernetes")
        } else {
            return Err(
                "--shard auto: no scheduler task index in the environment ($SLURM_ARRAY_TASK_ID or $JOB_COMPLETION_INDEX); use --shard I/N outside a scheduler"
                    .into(),
            );
        };
        if index >= count {
            return Err(format!("--shard auto: {from} task index {index} is not below the task count {count}"));
        }
        Ok([index, count])
    }
}

/// `mcnav submit slurm [OPTIONS] -- EVAL-ARGS`.
#[derive(clap::Args)]
pub struct SlurmArgs {
    /// Array tasks (shards); each runs `mcnav eval … --shard auto` on 1/N of the episodes.
    #[arg(long)]
    pub tasks: usize,
    /// The merged run's folder; shards go to OUT/shards/<i>/, job scripts and logs to OUT/slurm/.
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long)]
    pub partition: Option<String>,
    /// Time limit per task (`sbatch --time`, e.g. 04:00:00).
    #[arg(long)]
    pub time: Option<String>,
    /// CPUs per task; default: the eval's `-j`.
    #[arg(long)]
    pub cpus_per_task: Option<usize>,
    /// Memory per task (`sbatch --mem`, e.g. 8G).
    #[arg(long)]
    pub mem: Option<String>,
    /// Most tasks running at once (`--array=0-N%K`).
    #[arg(long)]
    pub max_running: Option<usize>,
    /// Job name; default mcnav-<out folder name>.
    #[arg(long)]
    pub job_name: Option<String>,
    /// Extra `#SBATCH` line for both jobs, e.g. `--sbatch-arg=--gres=gpu:1` (repeatable).
    #[arg(long = "sbatch-arg", allow_hyphen_values = true)]
    pub sbatch_args: Vec<String>,
    /// Submit with `sbatch` (otherwise only write the scripts and OUT/slurm/submit.sh).
    #[arg(long)]
    pub submit: bool,
    /// With --submit: wait for the merge job and exit with its status.
    #[arg(long, requires = "submit")]
    pub wait: bool,
    /// The `mcnav eval` arguments, after `--` (everything but --out and --shard, which submit sets).
    #[arg(last = true, required = true)]
    pub eval: Vec<String>,
}

/// What the scripts run: the eval arguments checked by the real parser.
#[derive(Parser)]
#[command(no_binary_name = true)]
struct EvalOnly {
    #[command(flatten)]
    a: crate::eval_cmd::EvalArgs,
}

/// Quote for a POSIX shell: `'…'` with `'` as `'\''`.
pub fn shell_quote(s: &str) -> String {
    if !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || "-_./=:,+@%".contains(c)) {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// The files `submit slurm` writes, and their text.
pub struct SlurmScripts {
    pub dir: PathBuf,
    pub array: String,
    pub merge: String,
    pub submit: String,
}

fn absolute(p: &Path) -> Result<PathBuf> {
    Ok(if p.is_absolute() { p.to_path_buf() } else { std::env::current_dir()?.join(p) })
}

/// Build the array job, the merge job and `submit.sh` for `a`, run by the binary `exe` from `cwd`.
pub fn slurm_scripts(a: &SlurmArgs, exe: &Path, cwd: &Path) -> Result<SlurmScripts> {
    if a.tasks == 0 {
        bail!("--tasks must be at least 1");
    }
    for flag in ["--out", "--shard"] {
        if a.eval.iter().any(|x| x == flag || x.starts_with(&format!("{flag}="))) {
            bail!("submit sets {flag} itself (OUT/shards/<task>, --shard auto): remove it from the eval arguments");
        }
    }
    // Parse them as `mcnav eval` will, so a typo fails here and not on every node.
    let mut probe = a.eval.clone();
    probe.extend(["--out".into(), "x".into(), "--shard".into(), format!("0/{}", a.tasks)]);
    let parsed = EvalOnly::try_parse_from(&probe).map_err(|e| anyhow!("the eval arguments after `--`: {e}"))?.a;
    let out = absolute(&a.out)?;
    let dir = out.join("slurm");
    let name =
        a.job_name.clone().unwrap_or_else(|| format!("mcnav-{}", out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "eval".into())));
    let cpus = a.cpus_per_task.unwrap_or(parsed.run.jobs.max(1));
    let q = |p: &Path| shell_quote(&p.display().to_string());
    let mut common = vec![format!("--chdir={}", cwd.display())];
    if let Some(p) = &a.partition {
        common.push(format!("--partition={p}"));
    }
    if let Some(m) = &a.mem {
        common.push(format!("--mem={m}"));
    }
    common.extend(a.sbatch_args.iter().cloned());
    let header = |lines: &[String]| lines.iter().chain(&common).map(|l| format!("#SBATCH {l}\n")).collect::<String>();
    let range = match a.max_running {
        Some(k) => format!("0-{}%{k}", a.tasks - 1),
        None => format!("0-{}", a.tasks - 1),
    };
    let mut array_opts = vec![
        format!("--job-name={name}"),
        format!("--array={range}"),
        format!("--output={}/logs/task-%a.log", dir.display()),
        "--open-mode=append".into(),
        "--requeue".into(),
        format!("--cpus-per-task={cpus}"),
    ];
    if let Some(t) = &a.time {
        array_opts.push(format!("--time={t}"));
    }
    let eval_args = a.eval.iter().map(|x| shell_quote(x)).collect::<Vec<_>>().join(" ");
    let array = format!(
        "#!/bin/bash\n# mcnav eval as a Slurm array: task i runs shard i/{n} into OUT/shards/i. A requeued or rerun task resumes its\n\
         # shard (episodes.jsonl), and the log appends. Written by `mcnav submit slurm`.\n{}\
         set -u\n\
         echo \"mcnav-task start=$(date +%s.%N) task=${{SLURM_ARRAY_TASK_ID}}/${{SLURM_ARRAY_TASK_COUNT}} job=${{SLURM_ARRAY_JOB_ID}} host=$(hostname) restart=${{SLURM_RESTART_COUNT:-0}}\"\n\
         {} eval {eval_args} --shard auto --quiet --out {}/shards/\"${{SLURM_ARRAY_TASK_ID}}\"\n\
         rc=$?\n\
         echo \"mcnav-task end=$(date +%s.%N) rc=$rc\"\n\
         exit $rc\n",
        header(&array_opts),
        q(exe),
        q(&out),
        n = a.tasks
    );
    let shards = (0..a.tasks).map(|i| format!("{}/shards/{i}", q(&out))).collect::<Vec<_>>().join(" ");
    let merge_opts =
        vec![format!("--job-name={name}-merge"), format!("--output={}/logs/merge.log", dir.display()), "--open-mode=append".into(), "--cpus-per-task=1".into()];
    let merge = format!(
        "#!/bin/bash\n# Merge the array's shards into OUT once every task succeeded (submitted with --dependency=afterok).\n{}\
         set -u\n\
         echo \"mcnav-merge start=$(date +%s.%N) host=$(hostname)\"\n\
         {} merge {shards} --out {}\n\
         rc=$?\n\
         echo \"mcnav-merge end=$(date +%s.%N) rc=$rc\"\n\
         exit $rc\n",
        header(&merge_opts),
        q(exe),
        q(&out)
    );
    let submit =
        "#!/bin/sh\n# Submit the array, then the merge once every task has succeeded. Written by `mcnav submit slurm`.\nset -e\ncd \"$(dirname \"$0\")\"\n\
         array=$(sbatch --parsable array.sbatch)\n\
         merge=$(sbatch --parsable --dependency=afterok:${array%%;*} --kill-on-invalid-dep=yes merge.sbatch)\n\
         echo \"array job ${array%%;*}, merge job ${merge%%;*}\"\n"
            .to_string();
    Ok(SlurmScripts { dir, array, merge, submit })
}

fn write_script(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o755))?;
    }
    Ok(())
}

/// `sbatch --parsable ARGS SCRIPT` → the job id.
fn sbatch(args: &[String], script: &Path) -> Result<String> {
    let out = Command::new("sbatch")
        .arg("--parsable")
        .args(args)
        .arg(script)
        .output()
        .map_err(|e| anyhow!("cannot run sbatch ({e}): is Slurm installed here? Without --submit the scripts are only written"))?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    if !out.status.success() {
        bail!("sbatch {} failed ({}): {}{}", script.display(), out.status, String::from_utf8_lossy(&out.stderr).trim(), stdout.trim());
    }
    // `--parsable` prints `ID` or `ID;CLUSTER`.
    let id = stdout.lines().find(|l| !l.trim().is_empty()).unwrap_or("").split(';').next().unwrap_or("").trim().to_string();
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
        bail!("sbatch {}: no job id in its output '{}'", script.display(), stdout.trim());
    }
    Ok(id)
}

pub fn submit_slurm(a: &SlurmArgs) -> Result<()> {
    let exe = std::env::current_exe().context("cannot find the mcnav binary's own path")?;
    let s = slurm_scripts(a, &exe, &std::env::current_dir()?)?;
    std::fs::create_dir_all(s.dir.join("logs")).with_context(|| format!("cannot create {}", s.dir.display()))?;
    let (array, merge) = (s.dir.join("array.sbatch"), s.dir.join("merge.sbatch"));
    write_script(&array, &s.array)?;
    write_script(&merge, &s.merge)?;
    write_script(&s.dir.join("submit.sh"), &s.submit)?;
    if !a.submit {
        println!("wrote {} and merge.sbatch; submit with: sh {}", array.display(), s.dir.join("submit.sh").display());
        return Ok(());
    }
    let array_id = sbatch(&[], &array)?;
    println!("array job {array_id}: {} tasks, logs in {}", a.tasks, s.dir.join("logs").display());
    let mut dep = vec![format!("--dependency=afterok:{array_id}"), "--kill-on-invalid-dep=yes".into()];
    if a.wait {
        dep.push("--wait".into());
    }
    let ids = serde_json::json!({"array": array_id, "submitted_unix_s": std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs_f64()).unwrap_or(0.0)});
    std::fs::write(s.dir.join("jobs.json"), serde_json::to_string_pretty(&ids)?)?;
    if a.wait {
        println!("merge job waits for every task (sbatch --wait) …");
    }
    let merge_id = sbatch(&dep, &merge).map_err(|e| {
        if a.wait {
            anyhow!("{e}\nthe merge job did not succeed: see {} (a failed task cancels the merge)", s.dir.join("logs").display())
        } else {
            e
        }
    })?;
    println!("merge job {merge_id} (after every task succeeds) → {}", absolute(&a.out)?.display());
    let mut ids = ids;
    ids["merge"] = serde_json::Value::String(merge_id);
    std::fs::write(s.dir.join("jobs.json"), serde_json::to_string_pretty(&ids)?)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    fn env(pairs: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let m: BTreeMap<String, String> = pairs.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
        move |k| m.get(k).cloned()
    }

    #[test]
    fn shard_specs_parse() {
        assert_eq!(parse_shard("1/4"), Ok(ShardSpec::Fixed([1, 4])));
        assert_eq!(parse_shard("auto"), Ok(ShardSpec::Auto(None)));
        assert_eq!(parse_shard("auto/8"), Ok(ShardSpec::Auto(Some(8))));
        for bad in ["4/4", "1/0", "x/2", "auto/0", "auto/x", "3"] {
            assert!(parse_shard(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn auto_reads_slurm_arrays() {
        let a = ShardSpec::Auto(None);
        assert_eq!(a.resolve(&env(&[("SLURM_ARRAY_TASK_ID", "2"), ("SLURM_ARRAY_TASK_COUNT", "3")])), Ok([2, 3]));
        // An array 5-9: index from MIN, count from MAX.
        assert_eq!(
            a.resolve(&env(&[("SLURM_ARRAY_TASK_ID", "7"), ("SLURM_ARRAY_TASK_MIN", "5"), ("SLURM_ARRAY_TASK_MAX", "9"), ("SLURM_ARRAY_TASK_COUNT", "5")])),
            Ok([2, 5])
        );
        // A stepped array (0-8:4 has tasks 0, 4, 8) cannot be split evenly.
        let e = a.resolve(&env(&[("SLURM_ARRAY_TASK_ID", "4"), ("SLURM_ARRAY_TASK_MIN", "0"), ("SLURM_ARRAY_TASK_MAX", "8"), ("SLURM_ARRAY_TASK_COUNT", "3")]));
        assert!(e.unwrap_err().contains("step or gaps"));
        assert!(ShardSpec::Auto(Some(4)).resolve(&env(&[("SLURM_ARRAY_TASK_ID", "0"), ("SLURM_ARRAY_TASK_COUNT", "3")])).unwrap_err().contains("has 3 tasks"));
        assert!(a.resolve(&env(&[("SLURM_ARRAY_TASK_ID", "x"), ("SLURM_ARRAY_TASK_COUNT", "3")])).unwrap_err().contains("not a number"));
    }

    #[test]
    fn auto_reads_kubernetes_indexed_jobs_with_a_count() {
        assert_eq!(ShardSpec::Auto(Some(4)).resolve(&env(&[("JOB_COMPLETION_INDEX", "3")])), Ok([3, 4]));
        assert!(ShardSpec::Auto(Some(4)).resolve(&env(&[("JOB_COMPLETION_INDEX", "4")])).unwrap_err().contains("not below"));
        assert!(ShardSpec::Auto(None).resolve(&env(&[("JOB_COMPLETION_INDEX", "1")])).unwrap_err().contains("auto/N"));
        assert!(ShardSpec::Auto(None).resolve(&env(&[])).unwrap_err().contains("no scheduler task index"));
        assert_eq!(ShardSpec::Fixed([1, 2]).resolve(&env(&[("SLURM_ARRAY_TASK_ID", "0")])), Ok([1, 2]), "an explicit shard wins");
    }

    fn args(eval: &[&str]) -> SlurmArgs {
        SlurmArgs {
            tasks: 3,
            out: PathBuf::from("/r/nightly on"),
            partition: Some("gpu".into()),
            time: Some("02:00:00".into()),
            cpus_per_task: None,
            mem: None,
            max_running: Some(2),
            job_name: None,
            sbatch_args: vec!["--gres=gpu:1".into()],
            submit: false,
            wait: false,
            eval: eval.iter().map(|s| s.to_string()).collect(),
        }
    }

    #[test]
    fn slurm_scripts_run_every_shard_then_merge_them() {
        let a = args(&["--profile", "mcnav-on", "--episodes", "episodes/on/val_mini", "--agent", "mcnav", "-j", "4", "--set", "oracle.vlm=true"]);
        let s = slurm_scripts(&a, Path::new("/opt/mcnav/bin/mcnav"), Path::new("/home/u/work")).unwrap();
        for l in [
            "#SBATCH --array=0-2%2",
            "#SBATCH --cpus-per-task=4",
            "#SBATCH --requeue",
            "#SBATCH --chdir=/home/u/work",
            "#SBATCH --partition=gpu",
            "#SBATCH --time=02:00:00",
            "#SBATCH --gres=gpu:1",
            "#SBATCH --output=/r/nightly on/slurm/logs/task-%a.log",
        ] {
            assert!(s.array.contains(&format!("{l}\n")), "{l} in:\n{}", s.array);
        }
        assert!(s.array.contains("/opt/mcnav/bin/mcnav eval --profile mcnav-on --episodes episodes/on/val_mini --agent mcnav -j 4 --set oracle.vlm=true --shard auto --quiet --out '/r/nightly on'/shards/\"${SLURM_ARRAY_TASK_ID}\""), "{}", s.array);
        assert!(s.merge.contains("merge '/r/nightly on'/shards/0 '/r/nightly on'/shards/1 '/r/nightly on'/shards/2 --out '/r/nightly on'"), "{}", s.merge);
        assert!(s.submit.contains("--dependency=afterok:${array%%;*} --kill-on-invalid-dep=yes merge.sbatch"));
        assert_eq!(s.dir, PathBuf::from("/r/nightly on/slurm"));
    }

    #[test]
    fn slurm_submit_checks_the_eval_arguments_first() {
        let e = |eval: &[&str]| slurm_scripts(&args(eval), Path::new("/m"), Path::new("/w")).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e(&["--profile", "p", "--episodes", "e", "--agent", "a", "--out", "x"]).contains("sets --out itself"));
        assert!(e(&["--profile", "p", "--episodes", "e", "--agent", "a", "--shard=0/2"]).contains("sets --shard itself"));
        assert!(e(&["--profile", "p", "--episodes", "e", "--agnet", "a"]).contains("the eval arguments"));
        assert!(e(&["--profile", "p", "--episodes", "e"]).contains("--agent"), "a missing required argument is named");
    }

    #[test]
    fn shell_quoting_survives_spaces_and_quotes() {
        assert_eq!(shell_quote("plain/path-1.toml"), "plain/path-1.toml");
        assert_eq!(shell_quote("a b"), "'a b'");
        assert_eq!(shell_quote("it's"), r"'it'\''s'");
        assert_eq!(shell_quote(""), "''");
    }
}
