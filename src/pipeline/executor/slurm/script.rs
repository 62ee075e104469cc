//! Renders the `sbatch` scripts: one job array of simulation chains (each
//! task runs its chain, or a bundle of short chains, through `jamming exec`),
//! and one dependent job for the analysis stages. The script is given to
//! `sbatch` on stdin, so nothing but Slurm's own log files is written for it.
//!
//! Time limits: Slurm sends `USR1` to the batch shell `signal_lead_s` seconds
//! before the limit (`--signal=B:USR1@…`); the script passes it on to
//! `jamming exec`, which either checkpoints and exits with [`EXIT_REQUEUE`]
//! or dies of the signal; either way the script requeues its own job (array
//! task), which resumes from the latest checkpoint in the store, while the
//! dependent analysis job keeps waiting (`afterok` is not satisfied by a
//! requeue). Slurm holds a requeued job for about two minutes before it is
//! eligible again.

use std::fmt::Write as _;

use crate::pipeline::config::slurm::directive_value;
pub use crate::pipeline::config::slurm::{SbatchOptions, ScriptError, validate};

/// `jamming exec`'s exit status for "checkpointed before the time limit,
/// requeue me" (EX_TEMPFAIL in sysexits.h).
pub const EXIT_REQUEUE: i32 = 75;

/// One job to render: a plain job (`tasks.len() == 1` and `!array`) or an
/// array with one task per entry of `tasks`.
#[derive(Debug, Clone)]
pub struct JobScript<'a> {
    /// `jm-<kind>-<hash>`: carries the key, so squeue finds it again.
    pub name: &'a str,
    /// What `squeue %k` shows: the unit ids this job covers.
    pub comment: &'a str,
    /// Existing directory for Slurm's stdout/stderr files.
    pub log_dir: &'a str,
    /// The command up to and including `exec` and its fixed options
    /// (program, `--store DIR`, `exec`, `--config FILE`, …).
    pub exec_argv: &'a [String],
    /// Per task: the `--target` values it runs.
    pub tasks: &'a [Vec<String>],
    pub array: bool,
    /// Job ids this job waits for (`afterok`).
    pub after_ok: &'a [String],
    pub options: &'a SbatchOptions,
}

/// Quotes `s` for bash: single quotes, with `'` written as `'\''`.
#[must_use]
pub fn shell_quote(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=:,%@+".contains(c))
    {
        return s.to_string();
    }
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// Renders the batch script.
///
/// # Errors
/// When an option, the name, the comment or the log directory would break a
/// script line, or there are no tasks.
pub fn render(job: &JobScript<'_>) -> Result<String, ScriptError> {
    let o = job.options;
    validate(o)?;
    directive_value("job name", job.name)?;
    directive_value("comment", job.comment)?;
    directive_value("log dir", job.log_dir)?;
    if job.tasks.is_empty() || (!job.array && job.tasks.len() != 1) {
        return Err(ScriptError {
            field: "tasks".into(),
            value: job.tasks.len().to_string(),
            reason: "a plain job has exactly one task, an array at least one",
        });
    }
    let mut s = String::from("#!/bin/bash\n");
    let mut d = |line: String| {
        s.push_str("#SBATCH ");
        s.push_str(&line);
        s.push('\n');
    };
    d(format!("--job-name={}", job.name));
    d(format!("--comment={}", job.comment));
    let pattern = if job.array {
        "%x-%A_%a.out"
    } else {
        "%x-%j.out"
    };
    d(format!(
        "--output={}/{pattern}",
        job.log_dir.trim_end_matches('/')
    ));
    // A requeued job appends to its log, so the first attempt stays readable.
    d("--open-mode=append".into());
    d("--requeue".into());
    // Dependents of a failed job are cancelled even where the cluster is not
    // configured with DependencyParameters=kill_invalid_depend.
    d("--kill-on-invalid-dep=yes".into());
    d(format!("--signal=B:USR1@{}", o.signal_lead_s));
    if job.array {
        let mut a = format!("--array=0-{}", job.tasks.len() - 1);
        if let Some(t) = o.array_throttle {
            let _ = write!(a, "%{t}");
        }
        d(a);
    }
    if !job.after_ok.is_empty() {
        d(format!("--dependency=afterok:{}", job.after_ok.join(":")));
    }
    if let Some(v) = &o.partition {
        d(format!("--partition={v}"));
    }
    if let Some(v) = &o.account {
        d(format!("--account={v}"));
    }
    if let Some(v) = &o.time {
        d(format!("--time={v}"));
    }
    if let Some(v) = o.cpus_per_task {
        d(format!("--cpus-per-task={v}"));
    }
    if let Some(v) = &o.mem {
        d(format!("--mem={v}"));
    }
    for e in &o.extra {
        d(e.clone());
    }
    s.push_str("# Written by `jamming run --executor slurm`: runs `jamming exec` on this task's targets.\n");
    s.push_str("set -u\n");
    // The trap comes first: a USR1 that arrived before it would kill this
    // shell (bash's default) and the task would fail instead of being
    // requeued. A signal that comes before exec exists is passed on as
    // soon as it does.
    let _ = write!(
        s,
        "# USR1 comes {lead} s before the time limit: pass it on; `jamming exec`\n\
         # checkpoints and exits {req}, and this job is requeued to resume.\n\
         # An exec that dies of USR1 (before its handler is set) is requeued\n\
         # all the same and resumes from the last periodic checkpoint.\n\
         got_usr1=0; child=\n\
         trap 'got_usr1=1; [ -n \"$child\" ] && kill -USR1 \"$child\" 2>/dev/null' USR1\n",
        lead = o.signal_lead_s,
        req = EXIT_REQUEUE
    );
    s.push_str("case \"${SLURM_ARRAY_TASK_ID:-0}\" in\n");
    for (i, targets) in job.tasks.iter().enumerate() {
        let args: Vec<String> = targets
            .iter()
            .map(|t| format!("--target {}", shell_quote(t)))
            .collect();
        let _ = writeln!(s, "  {i}) targets=({}) ;;", args.join(" "));
    }
    s.push_str("  *) echo \"jamming: no targets for array task ${SLURM_ARRAY_TASK_ID:-0}\" >&2; exit 2 ;;\nesac\n");
    s.push_str(
        "echo \"jamming: job ${SLURM_JOB_ID:-?} task ${SLURM_ARRAY_TASK_ID:-none} on $(hostname) \
         restart ${SLURM_RESTART_COUNT:-0} at $(date -u +%FT%TZ): ${targets[*]}\"\n",
    );
    let argv: Vec<String> = job.exec_argv.iter().map(|a| shell_quote(a)).collect();
    let _ = writeln!(s, "{} \"${{targets[@]}}\" &", argv.join(" "));
    let _ = write!(
        s,
        "child=$!\n\
         [ \"$got_usr1\" = 1 ] && kill -USR1 \"$child\" 2>/dev/null\n\
         while :; do\n  wait \"$child\"; rc=$?\n  kill -0 \"$child\" 2>/dev/null || break\ndone\n\
         if [ \"$rc\" -eq {req} ] || {{ [ \"$got_usr1\" = 1 ] && [ \"$rc\" -ne 0 ]; }}; then\n\
         \x20 ref=${{SLURM_ARRAY_JOB_ID:+${{SLURM_ARRAY_JOB_ID}}_${{SLURM_ARRAY_TASK_ID:-}}}}\n\
         \x20 echo \"jamming: checkpointed; requeueing ${{ref:-$SLURM_JOB_ID}}\"\n\
         \x20 scontrol requeue \"${{ref:-$SLURM_JOB_ID}}\" && exit 0\n\
         \x20 echo \"jamming: requeue failed; run \\`jamming run --executor slurm\\` again to resubmit the rest\" >&2\n\
         fi\n\
         echo \"jamming: exit $rc at $(date -u +%FT%TZ)\"\n\
         exit \"$rc\"\n",
        req = EXIT_REQUEUE
    );
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn argv() -> Vec<String> {
        [
            "/opt/jam ming/jamming",
            "--store",
            "/shared/data",
            "exec",
            "--config",
            "pipeline.toml",
        ]
        .map(String::from)
        .to_vec()
    }

    fn opts() -> SbatchOptions {
        SbatchOptions {
            partition: Some("long".into()),
            account: Some("phys".into()),
            time: Some("2:00:00".into()),
            cpus_per_task: Some(4),
            mem: Some("4G".into()),
            array_throttle: Some(8),
            extra: vec!["--qos=low".into(), "--constraint=avx2".into()],
            signal_lead_s: 300,
        }
    }

    #[test]
    fn shell_quote_round_trips_through_bash_words() {
        assert_eq!(shell_quote("plain/path-1.toml"), "plain/path-1.toml");
        assert_eq!(shell_quote("a b"), "'a b'");
        assert_eq!(shell_quote("it's"), r"'it'\''s'");
        assert_eq!(shell_quote(""), "''");
        assert_eq!(shell_quote("$HOME"), "'$HOME'");
    }

    #[test]
    fn array_script_has_every_directive_and_task() {
        let tasks = vec![
            vec!["chain:a".to_string()],
            vec!["chain:b".to_string(), "chain:c".to_string()],
        ];
        let o = opts();
        let after = ["11".to_string(), "12".to_string()];
        let a = argv();
        let s = render(&JobScript {
            name: "jm-sim-0123456789ab",
            comment: "jamming:v1:sim:a,b,c",
            log_dir: "/shared/data/slurm/logs/",
            exec_argv: &a,
            tasks: &tasks,
            array: true,
            after_ok: &after,
            options: &o,
        })
        .expect("renders");
        for line in [
            "#!/bin/bash\n",
            "#SBATCH --job-name=jm-sim-0123456789ab\n",
            "#SBATCH --comment=jamming:v1:sim:a,b,c\n",
            "#SBATCH --output=/shared/data/slurm/logs/%x-%A_%a.out\n",
            "#SBATCH --array=0-1%8\n",
            "#SBATCH --dependency=afterok:11:12\n",
            "#SBATCH --signal=B:USR1@300\n",
            "#SBATCH --kill-on-invalid-dep=yes\n",
            "#SBATCH --partition=long\n",
            "#SBATCH --account=phys\n",
            "#SBATCH --time=2:00:00\n",
            "#SBATCH --cpus-per-task=4\n",
            "#SBATCH --mem=4G\n",
            "#SBATCH --qos=low\n",
            "#SBATCH --constraint=avx2\n",
            "  0) targets=(--target chain:a) ;;\n",
            "  1) targets=(--target chain:b --target chain:c) ;;\n",
            "'/opt/jam ming/jamming' --store /shared/data exec --config pipeline.toml \"${targets[@]}\" &\n",
            "if [ \"$rc\" -eq 75 ] || { [ \"$got_usr1\" = 1 ] && [ \"$rc\" -ne 0 ]; }; then\n",
        ] {
            assert!(s.contains(line), "missing {line:?} in\n{s}");
        }
        // Every directive precedes the first command: sbatch stops reading
        // #SBATCH lines at the first non-comment line.
        let first_cmd = s.find("\nset -u").expect("set -u");
        assert!(s.rfind("#SBATCH").expect("directives") < first_cmd);
    }

    #[test]
    fn plain_job_has_no_array_and_uses_job_id_in_log() {
        let tasks = vec![vec!["all".to_string()]];
        let o = SbatchOptions {
            signal_lead_s: 60,
            ..SbatchOptions::default()
        };
        let a = argv();
        let s = render(&JobScript {
            name: "jm-ana-x",
            comment: "jamming:v1:analysis:x",
            log_dir: "/l",
            exec_argv: &a,
            tasks: &tasks,
            array: false,
            after_ok: &[],
            options: &o,
        })
        .expect("renders");
        assert!(!s.contains("--array"), "{s}");
        assert!(!s.contains("--dependency"), "{s}");
        assert!(!s.contains("--partition"), "{s}");
        assert!(s.contains("#SBATCH --output=/l/%x-%j.out\n"), "{s}");
    }

    #[test]
    fn newline_in_an_option_is_refused_with_its_field() {
        let o = SbatchOptions {
            partition: Some("long\nrm -rf /".into()),
            ..SbatchOptions::default()
        };
        let err = validate(&o).expect_err("must be refused");
        assert_eq!(err.field, "partition");
        assert!(err.to_string().contains("control character"), "{err}");
        let o = SbatchOptions {
            extra: vec!["qos=low".into()],
            ..SbatchOptions::default()
        };
        assert_eq!(validate(&o).expect_err("must be refused").field, "extra");
        let o = SbatchOptions {
            array_throttle: Some(0),
            ..SbatchOptions::default()
        };
        assert_eq!(
            validate(&o).expect_err("must be refused").field,
            "array_throttle"
        );
        assert_eq!(validate(&opts()), Ok(()));
    }

    #[test]
    fn plain_job_with_two_tasks_is_refused() {
        let tasks = vec![vec!["a".to_string()], vec!["b".to_string()]];
        let o = SbatchOptions::default();
        let err = render(&JobScript {
            name: "n",
            comment: "c",
            log_dir: "/l",
            exec_argv: &[],
            tasks: &tasks,
            array: false,
            after_ok: &[],
            options: &o,
        })
        .expect_err("must be refused");
        assert_eq!(err.field, "tasks");
    }
    /// Runs the rendered script under bash with a stand-in for `jamming exec`
    /// (a shell that records its arguments and exits with a chosen status)
    /// and a stand-in `scontrol` on PATH: the task picks its own targets, the
    /// exit status passes through, and status 75 requeues the array task.
    #[test]
    fn rendered_script_runs_its_task_and_requeues_on_75() {
        use std::process::Command;
        let dir = std::env::temp_dir().join(format!("jamming-script-test-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("temp dir");
        let d = dir.to_string_lossy().to_string();
        std::fs::write(
            dir.join("scontrol"),
            format!("#!/bin/sh\necho \"$@\" > {d}/scontrol.args\n"),
        )
        .expect("fake scontrol");
        Command::new("chmod")
            .arg("+x")
            .arg(dir.join("scontrol"))
            .status()
            .expect("chmod");
        let fake = vec![
            "bash".to_string(),
            "-c".to_string(),
            format!(
                "echo \"$@\" > {d}/args.tmp; mv {d}/args.tmp {d}/args; [ $FAKE_RC = sleep ] && exec sleep 20; exit $FAKE_RC"
            ),
            "jamming".to_string(),
        ];
        let tasks = vec![
            vec!["chain:a".to_string()],
            vec!["chain:b".to_string(), "c d".to_string()],
        ];
        let o = SbatchOptions {
            signal_lead_s: 60,
            ..SbatchOptions::default()
        };
        let s = render(&JobScript {
            name: "jm-sim-t",
            comment: "c",
            log_dir: &d,
            exec_argv: &fake,
            tasks: &tasks,
            array: true,
            after_ok: &[],
            options: &o,
        })
        .expect("renders");
        std::fs::write(dir.join("job.sh"), s).expect("script");
        let path = format!("{d}:{}", std::env::var("PATH").unwrap_or_default());
        let run = |rc: i32| {
            Command::new("bash")
                .arg(dir.join("job.sh"))
                .env("PATH", &path)
                .env("FAKE_RC", rc.to_string())
                .env("SLURM_JOB_ID", "8")
                .env("SLURM_ARRAY_JOB_ID", "7")
                .env("SLURM_ARRAY_TASK_ID", "1")
                .output()
                .expect("bash runs")
        };
        let out = run(3);
        assert_eq!(out.status.code(), Some(3), "{out:?}");
        let args = std::fs::read_to_string(dir.join("args")).expect("args written");
        assert_eq!(args.trim(), "--target chain:b --target c d");
        assert!(
            !dir.join("scontrol.args").exists(),
            "no requeue on a plain failure"
        );
        let out = run(EXIT_REQUEUE);
        assert_eq!(out.status.code(), Some(0), "{out:?}");
        let sc = std::fs::read_to_string(dir.join("scontrol.args")).expect("requeued");
        assert_eq!(sc.trim(), "requeue 7_1");
        // USR1 (Slurm's --signal) to the batch shell while exec runs: an exec
        // that dies of it still gets its job requeued.
        std::fs::remove_file(dir.join("scontrol.args")).expect("reset");
        std::fs::remove_file(dir.join("args")).expect("reset");
        let child = Command::new("bash")
            .arg(dir.join("job.sh"))
            .env("PATH", &path)
            .env("FAKE_RC", "sleep")
            .env("SLURM_JOB_ID", "9")
            .stdout(std::process::Stdio::null())
            .spawn()
            .expect("bash runs");
        // Bounded wait (10 s) for the fake exec to start.
        for _ in 0..200 {
            if dir.join("args").exists() {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        Command::new("kill")
            .args(["-USR1", &child.id().to_string()])
            .status()
            .expect("kill");
        let out = child.wait_with_output().expect("waits");
        assert_eq!(out.status.code(), Some(0), "{out:?}");
        let sc = std::fs::read_to_string(dir.join("scontrol.args")).expect("requeued after USR1");
        assert_eq!(sc.trim(), "requeue 9");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
