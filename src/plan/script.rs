//! The job's scripts: `array.sh` (one `sbatch` job array, a task per tile of every capture),
//! `merge-K.sh` (capture K's `lls merge`) and `submit.sh` (submits them, the merges with
//! `--dependency=afterok` on their own tasks). Every path is relative to the job folder's parent
//! (the tasks' working directory) or absolute as given; the binary is the plan's `--lls`.

use super::job::{merge_log, EXIT_LINE, IDS, LOGS};
use super::paths::shell_quote;
use super::resources::Resources;
use super::Plan;
use std::fmt::Write;
use std::path::Path;

/// The job folder's scripts, (file name, text).
pub fn job_files(plan: &Plan, job: &str) -> Vec<(String, String)> {
    let mut files = vec![("array.sh".to_string(), array_script(plan, job))];
    for k in 0..plan.captures.len() {
        files.push((format!("merge-{k}.sh"), merge_script(plan, job, k)));
    }
    files.push(("submit.sh".to_string(), submit_script(plan, job)));
    files
}

fn q(p: &Path) -> String {
    shell_quote(&p.to_string_lossy())
}

/// The `#SBATCH` lines every job of the plan shares, and the request's.
fn header(plan: &Plan, name: &str, r: &Resources, log: &str) -> String {
    let mut s = String::from("#!/bin/bash\n");
    let _ = writeln!(s, "#SBATCH --job-name={name}");
    let _ = writeln!(s, "#SBATCH --mem={}M", r.mem_mb);
    let _ = writeln!(s, "#SBATCH --cpus-per-task={}", r.cpus);
    let _ = writeln!(s, "#SBATCH --time={}", r.time_arg());
    let _ = writeln!(s, "#SBATCH --output={log}");
    if let Some(p) = &plan.settings.partition {
        let _ = writeln!(s, "#SBATCH --partition={p}");
    }
    if let Some(a) = &plan.settings.account {
        let _ = writeln!(s, "#SBATCH --account={a}");
    }
    s
}

/// The lines that run one command and end the log with its exit status.
fn run_and_report(command: &str) -> String {
    format!("{command}\nrc=$?\necho \"{EXIT_LINE}$rc\"\nexit $rc\n")
}

fn lls_line(plan: &Plan) -> String {
    format!("LLS={}\n", shell_quote(&plan.settings.lls))
}

/// `array.sh`: task index → capture and tile; a tile already fitted (its `fit.toml` written) is
/// not fitted again, so `submit.sh` can be run again after a failure.
pub fn array_script(plan: &Plan, job: &str) -> String {
    let log = Path::new(job).join(LOGS).join("task-%a.log");
    let mut s = header(plan, "lls-fit", &plan.task, &log.to_string_lossy());
    let _ = writeln!(s, "#SBATCH --array=0-{}", plan.task_count().saturating_sub(1));
    s += "# Written by `lls plan`: one task per tile of every capture (job.toml lists them).\n";
    s += "# Paths are relative to the job folder's parent, the directory submit.sh submits from.\n";
    s += "set -u\n";
    s += &lls_line(plan);
    let _ = writeln!(
        s,
        "export RAYON_NUM_THREADS=\"${{SLURM_CPUS_PER_TASK:-{}}}\"",
        plan.task.cpus
    );
    s += "case \"${SLURM_ARRAY_TASK_ID:-}\" in\n";
    for (i, c, t) in plan.tasks() {
        let tile = format!("{},{},{},{}", t.x0, t.y0, t.width, t.height);
        let _ = writeln!(
            s,
            "  {i}) SCAN={}; OUT={}; TILE={tile} ;; # {}",
            q(&c.scan),
            q(&c.tile_out(t)),
            c.name.replace('\n', " ")
        );
    }
    let _ = writeln!(
        s,
        "  *) echo \"no task ${{SLURM_ARRAY_TASK_ID:-}} in this array\"; echo \"{EXIT_LINE}2\"; exit 2 ;;"
    );
    s += "esac\n";
    let _ = writeln!(
        s,
        "if [ -f \"$OUT/fit.toml\" ]; then echo \"$OUT: already fitted\"; echo \"{EXIT_LINE}0\"; exit 0; fi"
    );
    s += "mkdir -p \"$(dirname \"$OUT\")\"\n";
    s += &run_and_report("\"$LLS\" fit \"$SCAN\" --out \"$OUT\" --tile \"$TILE\" --quiet");
    s
}

/// `merge-K.sh`: capture K's tiles merged into its maps folder; cancelled by Slurm when one of
/// its tasks fails (`--kill-on-invalid-dep=yes`).
pub fn merge_script(plan: &Plan, job: &str, k: usize) -> String {
    let c = &plan.captures[k];
    let mut s = header(
        plan,
        &format!("lls-merge-{k}"),
        &plan.merge,
        &merge_log(job, k).to_string_lossy(),
    );
    s += "#SBATCH --kill-on-invalid-dep=yes\n";
    let _ = writeln!(s, "# Written by `lls plan`: the merge of capture {:?}'s tiles.", c.name);
    s += "set -u\n";
    s += &lls_line(plan);
    let _ = writeln!(s, "mkdir -p \"$(dirname {})\"", q(&c.out));
    let tiles: Vec<String> = c.tiles.iter().map(|t| q(&c.tile_out(t))).collect();
    let force = if plan.settings.force { " --force" } else { "" };
    let command = format!("\"$LLS\" merge {} --out {}{force}", tiles.join(" "), q(&c.out));
    s += &run_and_report(&command);
    s
}

/// `submit.sh [--wait]`: submits the array, then each merge depending on its own tasks, records
/// the ids in `job/ids`; with `--wait`, returns once every merge has ended (`sbatch --wait` of an
/// empty job depending on them all).
pub fn submit_script(plan: &Plan, job: &str) -> String {
    let mut s =
        String::from("#!/bin/sh\n# Written by `lls plan`: submits the job from the job folder's parent.\nset -eu\n");
    s += "cd \"$(dirname \"$0\")/..\"\n";
    let _ = writeln!(s, "JOB={}", shell_quote(job));
    let mut flags = String::new();
    if let Some(p) = &plan.settings.partition {
        let _ = write!(flags, " --partition={}", shell_quote(p));
    }
    if let Some(a) = &plan.settings.account {
        let _ = write!(flags, " --account={}", shell_quote(a));
    }
    s += "array=$(sbatch --parsable \"$JOB/array.sh\")\narray=${array%%;*}\n";
    let single = plan.captures.len() == 1;
    let mut merges = Vec::new();
    for (k, c) in plan.captures.iter().enumerate() {
        let deps = match single {
            true => "${array}".to_string(),
            false => c
                .task_range()
                .map(|i| format!("${{array}}_{i}"))
                .collect::<Vec<_>>()
                .join(":"),
        };
        let _ = writeln!(
            s,
            "m{k}=$(sbatch --parsable --dependency=afterok:{deps} \"$JOB/merge-{k}.sh\")\nm{k}=${{m{k}%%;*}}"
        );
        merges.push(format!("m{k}"));
    }
    let lines: Vec<String> = (0..merges.len()).map(|k| format!("merge {k} $m{k}")).collect();
    let _ = writeln!(
        s,
        "printf '%s\\n' \"array $array\" {} > \"$JOB/.{IDS}.tmp\"\nmv \"$JOB/.{IDS}.tmp\" \"$JOB/{IDS}\"",
        lines.iter().map(|l| format!("\"{l}\"")).collect::<Vec<_>>().join(" ")
    );
    let all: Vec<String> = merges.iter().map(|m| format!("${m}")).collect();
    let _ = writeln!(s, "echo \"submitted: array $array, merges {}\"", all.join(" "));
    let _ = writeln!(
        s,
        "if [ \"${{1:-}}\" = --wait ]; then\n  sbatch --wait --quiet{flags} --job-name=lls-wait --mem=16M --time=5 --output=/dev/null --dependency=afterany:{} --wrap=true || true\nfi",
        all.join(":")
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::PixelRect;
    use crate::plan::{PlanSettings, PlannedCapture};
    use std::path::PathBuf;

    fn plan(names: &[&str], partition: Option<&str>) -> Plan {
        let settings = PlanSettings {
            scan: "archive".into(),
            tiles: (2, 1),
            out: "maps".into(),
            job: "job".into(),
            lls: "/opt/lls it's/lls".into(),
            partition: partition.map(String::from),
            account: None,
            cpus_per_task: 4,
            mem_mb: None,
            time_min: None,
            force: false,
        };
        let captures: Vec<PlannedCapture> = names
            .iter()
            .enumerate()
            .map(|(k, n)| PlannedCapture {
                name: n.to_string(),
                scan: PathBuf::from("archive").join(n),
                out: PathBuf::from("/data/maps").join(n),
                tiles_dir: PathBuf::from("maps.tiles").join(n),
                size: (100, 50),
                frames: vec![200, 200],
                sample_bytes: 1,
                tiles: crate::maps::merge::grid_tiles(100, 50, 2, 1),
                first_task: 2 * k,
            })
            .collect();
        let task = crate::plan::resources::task_resources(&captures, &settings);
        let merge = crate::plan::resources::merge_resources(&captures, &settings);
        Plan {
            settings,
            captures,
            task,
            merge,
        }
    }

    #[test]
    fn one_array_for_every_capture_and_a_merge_on_its_own_tasks() {
        let p = plan(&["a", "b c"], Some("batch"));
        let files = job_files(&p, "job");
        let names: Vec<&str> = files.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["array.sh", "merge-0.sh", "merge-1.sh", "submit.sh"]);
        let array = &files[0].1;
        assert!(
            array.starts_with("#!/bin/bash\n#SBATCH --job-name=lls-fit\n"),
            "{array}"
        );
        assert!(array.contains("#SBATCH --array=0-3\n#"), "{array}");
        assert!(array.contains("#SBATCH --cpus-per-task=4\n"), "{array}");
        assert!(array.contains("#SBATCH --output=job/logs/task-%a.log\n"), "{array}");
        assert!(array.contains("#SBATCH --partition=batch\n"), "{array}");
        assert!(array.contains("LLS='/opt/lls it'\\''s/lls'\n"), "{array}");
        assert!(
            array.contains("  3) SCAN='archive/b c'; OUT='maps.tiles/b c/50_0_50_50'; TILE=50,0,50,50 ;; # b c\n"),
            "{array}"
        );
        let merge = &files[2].1;
        assert!(merge.contains("#SBATCH --kill-on-invalid-dep=yes\n"), "{merge}");
        assert!(
            merge.contains("merge 'maps.tiles/b c/0_0_50_50' 'maps.tiles/b c/50_0_50_50' --out '/data/maps/b c'\n"),
            "{merge}"
        );
        let submit = &files[3].1;
        assert!(
            submit.contains("--dependency=afterok:${array}_0:${array}_1 \"$JOB/merge-0.sh\""),
            "{submit}"
        );
        assert!(
            submit.contains("--dependency=afterok:${array}_2:${array}_3 \"$JOB/merge-1.sh\""),
            "{submit}"
        );
        assert!(
            submit.contains("--partition='batch'") && submit.contains("--dependency=afterany:$m0:$m1"),
            "{submit}"
        );
    }

    #[test]
    fn a_single_capture_depends_on_the_whole_array() {
        let p = plan(&["a"], None);
        let submit = submit_script(&p, "job");
        assert!(
            submit.contains("--dependency=afterok:${array} \"$JOB/merge-0.sh\""),
            "{submit}"
        );
        assert!(!array_script(&p, "job").contains("--partition"));
        let tile = PixelRect {
            x0: 50,
            y0: 0,
            width: 50,
            height: 50,
        };
        assert_eq!(p.captures[0].tile_out(&tile), PathBuf::from("maps.tiles/a/50_0_50_50"));
    }
}
