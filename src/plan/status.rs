//! `lls plan --status job/`: a job's state per capture, from what the tasks left (each tile's
//! maps folder, each log's last line `lls-plan: exit N`) and, where Slurm's commands exist and
//! `submit.sh` recorded the ids, from `squeue` / `sacct` (pending, running, cancelled).

use super::job::{self, EXIT_LINE, IDS};
use crate::Result;
use std::collections::BTreeMap;
use std::path::Path;

/// Lines of a failed task's log that the status shows.
pub const LOG_TAIL_LINES: usize = 8;

/// Where a task or a merge stands.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum State {
    /// Finished: its maps folder is written.
    Done,
    /// It failed (its exit status, or Slurm's state when it did not get to report one).
    Failed(String),
    /// Running or waiting (Slurm's state when known).
    Pending(String),
}

/// A task's state and, when it failed, its log's last lines.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskStatus {
    /// The task in the job's manifest.
    pub task: job::JobTask,
    /// Where it stands.
    pub state: State,
    /// The last lines of its log when it failed.
    pub log_tail: Vec<String>,
}

/// One capture's state.
#[derive(Clone, Debug, PartialEq)]
pub struct CaptureStatus {
    /// The capture in the job's manifest (its tasks included).
    pub capture: job::JobCapture,
    /// Its tasks.
    pub tasks: Vec<TaskStatus>,
    /// Its merge.
    pub merge: State,
    /// The last lines of the merge's log when it failed.
    pub merge_tail: Vec<String>,
}

impl CaptureStatus {
    /// Tiles (done, failed, pending).
    pub fn counts(&self) -> (usize, usize, usize) {
        let n = |f: fn(&State) -> bool| self.tasks.iter().filter(|t| f(&t.state)).count();
        (
            n(|s| *s == State::Done),
            n(|s| matches!(s, State::Failed(_))),
            n(|s| matches!(s, State::Pending(_))),
        )
    }

    /// Whether a task or the merge failed.
    pub fn failed(&self) -> bool {
        matches!(self.merge, State::Failed(_)) || self.counts().1 > 0
    }
}

/// The job in the folder `job_dir`, read from its files and Slurm.
pub fn job_status(job_dir: &Path) -> Result<Vec<CaptureStatus>> {
    let m = job::read(job_dir)?;
    let base = super::paths::job_base(job_dir);
    let slurm = slurm_states(job_dir);
    Ok(m.capture
        .iter()
        .enumerate()
        .map(|(k, c)| capture_status(&base, &slurm, k, c))
        .collect())
}

fn capture_status(base: &Path, slurm: &SlurmStates, k: usize, c: &job::JobCapture) -> CaptureStatus {
    let tasks: Vec<TaskStatus> = c
        .task
        .iter()
        .map(|t| {
            let key = slurm.array.as_ref().map(|a| format!("{a}_{}", t.index));
            let state = state_of(base, &t.out, &t.log, key.and_then(|k| slurm.states.get(&k)));
            let log_tail = match state {
                State::Failed(_) => tail(&base.join(&t.log), LOG_TAIL_LINES),
                _ => Vec::new(),
            };
            TaskStatus {
                task: t.clone(),
                state,
                log_tail,
            }
        })
        .collect();
    let mid = slurm.merges.get(&k);
    let mut merge = state_of(base, &c.out, &c.merge_log, mid.and_then(|id| slurm.states.get(id)));
    let any_failed = tasks.iter().any(|t| matches!(t.state, State::Failed(_)));
    if any_failed && matches!(merge, State::Pending(_)) {
        merge = State::Failed("not run: a tile failed".into());
    }
    let merge_tail = match (&merge, base.join(&c.merge_log).is_file()) {
        (State::Failed(_), true) => tail(&base.join(&c.merge_log), LOG_TAIL_LINES),
        _ => Vec::new(),
    };
    CaptureStatus {
        capture: c.clone(),
        tasks,
        merge,
        merge_tail,
    }
}

/// A job's state from its exit line, its output folder and Slurm's word.
fn state_of(base: &Path, out: &Path, log: &Path, slurm: Option<&String>) -> State {
    let exit = exit_status(&base.join(log));
    let written = base.join(out).join(crate::maps::io::MANIFEST).is_file();
    match (exit, slurm.map(String::as_str)) {
        (Some(0), _) if written => State::Done,
        (Some(0), _) => State::Failed("exit 0 but its maps folder is missing".into()),
        (Some(rc), _) => State::Failed(format!("exit {rc}")),
        (None, Some(s)) if is_final(s) => State::Failed(format!("Slurm: {s}")),
        (None, Some(s)) => State::Pending(s.to_string()),
        (None, None) if base.join(log).is_file() => State::Pending("running".into()),
        (None, None) => State::Pending("pending".into()),
    }
}

/// Slurm's states of a job that has ended (without the script's exit line, a failure).
fn is_final(s: &str) -> bool {
    let s = s.split_whitespace().next().unwrap_or("");
    matches!(
        s,
        "COMPLETED"
            | "FAILED"
            | "CANCELLED"
            | "TIMEOUT"
            | "OUT_OF_MEMORY"
            | "NODE_FAIL"
            | "BOOT_FAIL"
            | "DEADLINE"
            | "PREEMPTED"
    )
}

/// The exit status a script wrote as its log's last `lls-plan: exit N` line.
fn exit_status(log: &Path) -> Option<i32> {
    let text = std::fs::read_to_string(log).ok()?;
    text.lines()
        .rev()
        .find_map(|l| l.strip_prefix(EXIT_LINE)?.trim().parse().ok())
}

/// The last `n` lines of a file (none when it cannot be read).
fn tail(path: &Path, n: usize) -> Vec<String> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    lines[lines.len().saturating_sub(n)..]
        .iter()
        .map(|l| l.to_string())
        .collect()
}

/// What Slurm says of the job's ids (`job/ids` as `submit.sh` wrote it).
#[derive(Default)]
struct SlurmStates {
    array: Option<String>,
    merges: BTreeMap<usize, String>,
    /// Job id (`ARRAY_TASK` for a task) → state.
    states: BTreeMap<String, String>,
}

fn slurm_states(job_dir: &Path) -> SlurmStates {
    let mut s = SlurmStates::default();
    let Ok(text) = std::fs::read_to_string(job_dir.join(IDS)) else {
        return s;
    };
    for line in text.lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w[..] {
            ["array", id] => s.array = Some(id.to_string()),
            ["merge", k, id] => {
                if let Ok(k) = k.parse() {
                    s.merges.insert(k, id.to_string());
                }
            }
            _ => {}
        }
    }
    let mut ids: Vec<String> = s.merges.values().cloned().collect();
    ids.extend(s.array.clone());
    if ids.is_empty() {
        return s;
    }
    let list = ids.join(",");
    // sacct first (ended jobs too, where accounting is on), then squeue (jobs still queued).
    let queries: [(&str, Vec<&str>); 2] = [
        ("sacct", vec!["-n", "-P", "-X", "-o", "JobID,State", "-j", &list]),
        ("squeue", vec!["-h", "-r", "-t", "all", "-o", "%i|%T", "-j", &list]),
    ];
    for (cmd, args) in queries {
        let Ok(out) = std::process::Command::new(cmd).args(&args).output() else {
            continue;
        };
        if !out.status.success() {
            continue;
        }
        for line in String::from_utf8_lossy(&out.stdout).lines() {
            if let Some((id, state)) = line.split_once('|') {
                s.states.insert(id.trim().to_string(), state.trim().to_string());
            }
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::job::{JobCapture, JobManifest, JobTask};

    fn task(index: usize) -> JobTask {
        JobTask {
            index,
            tile: [0, 0, 8, 8],
            out: format!("tiles/{index}").into(),
            log: job::task_log("job", index),
        }
    }

    #[test]
    fn states_come_from_exit_lines_folders_and_slurm() {
        let d = tempfile::tempdir().unwrap();
        let base = d.path();
        let m = JobManifest {
            job: "job".into(),
            capture: vec![JobCapture {
                name: "a".into(),
                scan: "scan".into(),
                out: "maps".into(),
                merge_log: job::merge_log("job", 0),
                task: (0..4).map(task).collect(),
            }],
        };
        std::fs::create_dir_all(base.join("job/logs")).unwrap();
        job::write(&base.join("job"), &m).unwrap();
        let log = |i: usize, text: &str| std::fs::write(base.join(job::task_log("job", i)), text).unwrap();
        // 0 done (its maps written), 1 failed, 2 running, 3 not started.
        std::fs::create_dir_all(base.join("tiles/0")).unwrap();
        std::fs::write(base.join("tiles/0").join(crate::maps::io::MANIFEST), "").unwrap();
        log(0, "lls-plan: exit 0\n");
        log(1, "error: frame 3: truncated\nlls-plan: exit 1\n");
        log(2, "started\n");
        let s = job_status(&base.join("job")).unwrap();
        let states: Vec<&State> = s[0].tasks.iter().map(|t| &t.state).collect();
        assert_eq!(states[0], &State::Done);
        assert_eq!(states[1], &State::Failed("exit 1".into()));
        assert_eq!(states[2], &State::Pending("running".into()));
        assert_eq!(states[3], &State::Pending("pending".into()));
        assert_eq!(
            s[0].tasks[1].log_tail,
            ["error: frame 3: truncated", "lls-plan: exit 1"]
        );
        assert_eq!(s[0].counts(), (1, 1, 2));
        assert_eq!(s[0].merge, State::Failed("not run: a tile failed".into()));
        assert!(s[0].failed());
        // What Slurm says of a task that left no exit line.
        let none = Path::new("none");
        assert_eq!(
            state_of(base, none, none, Some(&"CANCELLED by 0".to_string())),
            State::Failed("Slurm: CANCELLED by 0".into())
        );
        assert_eq!(
            state_of(base, none, none, Some(&"PENDING".to_string())),
            State::Pending("PENDING".into())
        );
    }
}
