//! `lls demo`: the built-in targets simulated, fitted and scored against their truth.

use super::progress::StageBars;
use super::values::TargetArg;
use anyhow::Result;
use clap::Args;
use indicatif::MultiProgress;
use std::path::PathBuf;

/// Simulate the built-in targets (the test card clean and noisy, the manuscript), fit them, write
/// maps, renders and a report.
#[derive(Args)]
#[command(after_help = "Examples:\n  lls demo\n  lls demo --only test-card --out /tmp/demo --force")]
pub struct DemoArgs {
    /// Output folder (maps, renders, report.md).
    #[arg(long, short = 'o', default_value = "out/demo")]
    out: PathBuf,
    /// Run only the cases of one target.
    #[arg(long, value_enum)]
    only: Option<TargetArg>,
    /// Replace an output folder that lls wrote before.
    #[arg(long, short = 'f')]
    force: bool,
}

/// Runs the demo and prints its report.
pub fn run(d: DemoArgs, mp: &MultiProgress) -> Result<()> {
    let bars = StageBars::new(mp);
    let log = |s: &str| {
        let _ = mp.println(s);
    };
    let t = std::time::Instant::now();
    let only = d.only.map(TargetArg::name);
    let result = lls::demo::run_demo(&d.out, d.force, only, &log, &|stage, done, total| {
        bars.update(stage, done, total)
    });
    bars.finish();
    let (path, reports) = result?;
    println!("{}", lls::demo::format_report(&reports));
    println!(
        "Wrote {} in {:.1} s (maps, renders, report.md).",
        path.display(),
        t.elapsed().as_secs_f64()
    );
    Ok(())
}
