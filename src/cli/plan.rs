//! `lls plan`: a capture (or a folder of captures) as a Slurm job, and `lls plan --status`.

use super::values::{count_in, pair};
use super::{outputs_apart, Output};
use anyhow::{bail, Context, Result};
use clap::Args;
use lls::plan::status::{CaptureStatus, State};
use std::path::PathBuf;

/// Plan a capture, or a folder of captures, as a Slurm job.
#[derive(Args)]
#[command(
    after_help = "Examples:\n  lls plan scan/ --tiles 4x2 --out maps/ --slurm job/ && job/submit.sh\n  lls plan archive/ --tiles 2x2 --out maps/ --slurm job/ --partition batch --lls /opt/lls/bin/lls\n  lls plan --status job/\nPaths in the scripts are relative to the job folder's parent (submit.sh submits from there); docs/scale.md."
)]
pub struct PlanArgs {
    /// A capture folder (with capture.toml), or a folder whose subfolders are captures.
    #[arg(required_unless_present = "status")]
    scan: Option<PathBuf>,
    /// Tiles per capture, COLSxROWS (one task each).
    #[arg(long, default_value = "2x2")]
    tiles: String,
    /// The merged maps folder (one capture) or the folder of one maps folder per capture; the
    /// tiles go to OUT.tiles beside it.
    #[arg(long, short = 'o', required_unless_present = "status")]
    out: Option<PathBuf>,
    /// The job folder to write (array.sh, merge-K.sh, submit.sh, job.toml, logs/).
    #[arg(long, value_name = "JOB", required_unless_present = "status")]
    slurm: Option<PathBuf>,
    /// Report the state of the job in this folder instead (exit status 1 when something failed).
    #[arg(long, value_name = "JOB", conflicts_with_all = ["scan", "out", "slurm"])]
    status: Option<PathBuf>,
    /// The lls binary the tasks run.
    #[arg(long, default_value = "lls")]
    lls: String,
    /// Slurm partition (`#SBATCH --partition`).
    #[arg(long)]
    partition: Option<String>,
    /// Slurm account (`#SBATCH --account`).
    #[arg(long)]
    account: Option<String>,
    /// Cores per task.
    #[arg(long, default_value_t = 4)]
    cpus_per_task: usize,
    /// Memory per task in MB, instead of the estimate.
    #[arg(long, value_name = "MB")]
    mem: Option<u64>,
    /// Time limit per task in minutes, instead of the estimate.
    #[arg(long, value_name = "MINUTES")]
    time: Option<u64>,
    /// The merges replace maps folders lls wrote before, and tiles already in OUT.tiles are
    /// taken as fitted.
    #[arg(long, short = 'f')]
    force: bool,
}

/// Writes the job folder, or reports a job's state.
pub fn run(a: PlanArgs) -> Result<()> {
    if let Some(job) = &a.status {
        return report_status(job);
    }
    let settings = settings(a)?;
    let plan = lls::plan::make_plan(&settings)?;
    let path = lls::plan::write_job(&plan).context("--slurm")?;
    let t = &plan.task;
    println!(
        "Wrote {}: array.sh ({} tasks: {} capture(s) × {}x{} tiles; each --mem={}M --cpus-per-task={} --time={}), {} merge script(s) (--mem={}M), submit.sh, job.toml.",
        path.display(),
        plan.task_count(),
        plan.captures.len(),
        settings.tiles.0,
        settings.tiles.1,
        t.mem_mb,
        t.cpus,
        t.time_arg(),
        plan.captures.len(),
        plan.merge.mem_mb
    );
    println!(
        "Submit: {}/submit.sh   then: lls plan --status {}",
        path.display(),
        path.display()
    );
    Ok(())
}

fn settings(a: PlanArgs) -> Result<lls::plan::PlanSettings> {
    let (cols, rows) = pair("tiles", &a.tiles, 'x', 1000)?;
    if cols == 0 || rows == 0 {
        bail!("--tiles: expected at least 1x1, found {}", a.tiles);
    }
    count_in("cpus-per-task", a.cpus_per_task, 1, 1024, "cores")?;
    let (Some(scan), Some(out), Some(job)) = (a.scan, a.out, a.slurm) else {
        bail!("expected a capture folder, --out and --slurm (or --status JOB)");
    };
    let tiles_root = lls::plan::paths::tiles_root(&out);
    let outputs = [
        Output::new("slurm", job.clone(), false),
        Output::new("out", out.clone(), a.force),
        Output::new("out (its tiles)", tiles_root.clone(), false),
    ];
    outputs_apart(&outputs.iter().collect::<Vec<_>>(), &[&scan])?;
    if out.exists() && !a.force {
        bail!(
            "--out: {} already exists (use --force to let the merges replace what lls wrote there)",
            out.display()
        );
    }
    if tiles_root.exists() && !a.force {
        bail!(
            "--out: {} already exists: its tiles would be taken as fitted (use --force to reuse them)",
            tiles_root.display()
        );
    }
    Ok(lls::plan::PlanSettings {
        scan,
        tiles: (cols, rows),
        out,
        job,
        lls: a.lls,
        partition: a.partition,
        account: a.account,
        cpus_per_task: a.cpus_per_task,
        mem_mb: a.mem,
        time_min: a.time,
        force: a.force,
    })
}

/// Prints each capture's tiles and merge; an error (exit status 1) when something failed.
fn report_status(job: &std::path::Path) -> Result<()> {
    let captures = lls::plan::status::job_status(job).context("--status")?;
    let mut failed = 0;
    for c in &captures {
        print_capture(c);
        failed += c.failed() as usize;
    }
    if failed > 0 {
        bail!("{failed} of {} capture(s) failed", captures.len());
    }
    Ok(())
}

fn state_text(s: &State) -> String {
    match s {
        State::Done => "done".into(),
        State::Failed(why) => format!("failed ({why})"),
        State::Pending(what) => format!("pending ({})", what.to_lowercase()),
    }
}

fn print_capture(c: &CaptureStatus) {
    let (done, failed, pending) = c.counts();
    println!(
        "{} ({}): tiles {done} done, {failed} failed, {pending} pending; merge {} → {}",
        c.capture.name,
        c.capture.scan.display(),
        state_text(&c.merge),
        c.capture.out.display()
    );
    for t in c.tasks.iter().filter(|t| matches!(t.state, State::Failed(_))) {
        let [x0, y0, w, h] = t.task.tile;
        println!(
            "  task {} (tile {x0},{y0},{w},{h}) {}; {}:",
            t.task.index,
            state_text(&t.state),
            t.task.log.display()
        );
        for l in &t.log_tail {
            println!("    {l}");
        }
    }
    if !c.merge_tail.is_empty() {
        println!("  merge log {}:", c.capture.merge_log.display());
        for l in &c.merge_tail {
            println!("    {l}");
        }
    }
}
