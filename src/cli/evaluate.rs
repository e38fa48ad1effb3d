//! `lls evaluate`: a maps folder scored against a simulated ground truth — per material, the
//! median errors of ρ_d, ρ_s and α (the table `lls demo` prints), geometry for non-flat truths,
//! relit PSNR (`lls::evaluate`).

use super::Output;
use anyhow::{bail, Result};
use clap::Args;
use std::path::PathBuf;

/// Score maps against a simulated truth: per material, the median errors of ρ_d, ρ_s and α (the table `lls demo` prints), geometry, relit PSNR.
#[derive(Args)]
#[command(
    after_help = "Examples:\n  lls simulate --out scan/ --truth truth/ && lls fit scan/ -o maps/\n  lls evaluate maps/ --truth truth/\n  lls evaluate maps/ --truth truth/ -o report.toml     # the figures as TOML too\n  lls evaluate maps/ --truth truth/ --json > report.json"
)]
pub struct EvaluateArgs {
    /// Maps folder (from `lls fit`, `lls merge` or `lls rectify`: rectified maps are scored against the camera-frame truth carried onto their grid) to score.
    maps: PathBuf,
    /// Ground-truth folder of the same capture, as `lls simulate` writes it (true maps, material_id.png, truth.toml).
    #[arg(long)]
    truth: PathBuf,
    /// Also write the figures to this TOML file.
    #[arg(long, short = 'o')]
    out: Option<PathBuf>,
    /// Print the figures as JSON instead of tables.
    #[arg(long)]
    json: bool,
    /// Replace an --out file that lls wrote before.
    #[arg(long, short = 'f')]
    force: bool,
}

/// A validated `lls evaluate`.
pub struct Evaluate {
    maps: PathBuf,
    truth: PathBuf,
    out: Option<Output>,
    json: bool,
}

impl EvaluateArgs {
    /// The flags checked: the report apart from both folders, a `.toml` name.
    pub fn settings(self) -> Result<Evaluate> {
        let out = self.out.map(|p| Output::new("out", p, self.force));
        if let Some(o) = &out {
            if o.path.extension().is_none_or(|e| e != "toml") {
                bail!("--out: expected a .toml file, found {}", o.path.display());
            }
            o.apart_from(&[&self.maps, &self.truth])?;
            o.check_file()?;
        }
        Ok(Evaluate {
            maps: self.maps,
            truth: self.truth,
            out,
            json: self.json,
        })
    }
}

/// Scores the maps, prints the tables (or JSON) and writes the TOML report.
pub fn run(e: Evaluate) -> Result<()> {
    let report = e.out.as_ref().map(Output::pending_file).transpose()?;
    let ev = lls::evaluate::evaluate_folders(&e.maps, &e.truth)?;
    if e.json {
        println!("{}", serde_json::to_string_pretty(&ev)?);
    } else {
        print!("{}", lls::evaluate::format_evaluation(&ev));
    }
    if let Some(f) = report {
        f.write(toml::to_string(&ev)?.as_bytes())?;
        let path = f.commit()?;
        if !e.json {
            println!("Wrote {}.", path.display());
        }
    }
    Ok(())
}
