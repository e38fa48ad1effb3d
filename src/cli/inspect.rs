//! `lls trace` (one pixel's trace with its fitted lobes, Fig. 4/7), `lls table` (the reflectance
//! table, Fig. 6) and `lls view` (the maps relit in a browser, §9).

use super::values::pair;
use super::Output;
use anyhow::Result;
use clap::Args;
use lls::capture::Capture;
use std::path::PathBuf;

/// Plot one pixel's reflectance trace with the fitted lobes (SVG).
#[derive(Args)]
#[command(after_help = "Example:\n  lls trace scan/ --maps maps/ --pixel 60,30 --out trace.svg")]
pub struct TraceArgs {
    /// Capture folder the maps were fitted from.
    scan: PathBuf,
    /// Maps folder (with fit.toml).
    #[arg(long)]
    maps: PathBuf,
    /// Pixel column,row.
    #[arg(long)]
    pixel: String,
    /// SVG file to write.
    #[arg(long, short = 'o')]
    out: PathBuf,
    /// Index of the pass whose trace to plot.
    #[arg(long, default_value_t = 0)]
    pass: usize,
    /// Replace an existing file.
    #[arg(long, short = 'f')]
    force: bool,
}

/// A validated `lls trace`.
pub struct Trace {
    scan: PathBuf,
    maps: PathBuf,
    pixel: (usize, usize),
    pass: usize,
    out: Output,
}

impl TraceArgs {
    /// The flags checked.
    pub fn settings(self) -> Result<Trace> {
        let pixel = pair("pixel", &self.pixel, ',', 1 << 20)?;
        let out = Output::new("out", self.out, self.force);
        out.apart_from(&[&self.scan, &self.maps])?;
        out.check_file()?;
        Ok(Trace {
            scan: self.scan,
            maps: self.maps,
            pixel,
            pass: self.pass,
            out,
        })
    }
}

/// Reads the capture, the maps and their fit report, and plots the pixel's trace.
pub fn run_trace(t: Trace) -> Result<()> {
    let capture = Capture::load(&t.scan)?;
    let maps = lls::maps::io::read_maps(&t.maps)?;
    let scale = lls::maps::report::read(&t.maps)?.scale;
    let data = lls::inspect::trace_data(&capture, &maps, scale, t.pass, t.pixel)?;
    lls::plot::trace::write_trace_svg(&t.out.path, &data)?;
    println!("Wrote {}.", t.out.path.display());
    Ok(())
}

/// Draw the reflectance table with μ and σ (PNG).
#[derive(Args)]
#[command(after_help = "Example:\n  lls table scan/ --out table.png --pixel 80,60")]
pub struct TableArgs {
    /// Capture folder.
    scan: PathBuf,
    /// PNG file to write.
    #[arg(long, short = 'o')]
    out: PathBuf,
    /// Pixel column,row whose geometry the table is for (default: image centre).
    #[arg(long)]
    pixel: Option<String>,
    /// Index of the pass.
    #[arg(long, default_value_t = 0)]
    pass: usize,
    /// Largest α shown.
    #[arg(long, default_value_t = 0.35)]
    alpha_max: f64,
    /// Replace an existing file.
    #[arg(long, short = 'f')]
    force: bool,
}

/// A validated `lls table`.
pub struct Table {
    scan: PathBuf,
    pixel: Option<(usize, usize)>,
    pass: usize,
    alpha_max: f64,
    out: Output,
}

impl TableArgs {
    /// The flags checked.
    pub fn settings(self) -> Result<Table> {
        let pixel = self.pixel.map(|p| pair("pixel", &p, ',', 1 << 20)).transpose()?;
        super::values::in_range("alpha-max", self.alpha_max, 0.01, 1.0, "")?;
        let out = Output::new("out", self.out, self.force);
        out.apart_from(&[&self.scan])?;
        out.check_file()?;
        Ok(Table {
            scan: self.scan,
            pixel,
            pass: self.pass,
            alpha_max: self.alpha_max,
            out,
        })
    }
}

/// Reads the capture and draws the table.
pub fn run_table(t: Table) -> Result<()> {
    let capture = Capture::load(&t.scan)?;
    let data = lls::inspect::table_data(&capture, t.pass, t.pixel, t.alpha_max)?;
    lls::plot::table::write_table_png(&t.out.path, &data)?;
    println!("Wrote {}.", t.out.path.display());
    Ok(())
}

/// Serve an interactive WebGL2 viewer of a maps folder on 127.0.0.1 (Ctrl-C stops it).
#[derive(Args)]
#[command(after_help = "Example:\n  lls view maps/ --port 8080")]
pub struct ViewArgs {
    /// Maps folder.
    maps: PathBuf,
    /// Port on 127.0.0.1 (default: a free port chosen by the OS).
    #[arg(long)]
    port: Option<u16>,
}

/// Serves the viewer until interrupted.
pub fn run_view(v: ViewArgs) -> Result<()> {
    lls::view::serve(&v.maps, v.port, |addr| {
        println!("Viewing {} at http://{addr}/ (Ctrl-C to stop).", v.maps.display());
    })?;
    println!("Stopped.");
    Ok(())
}
