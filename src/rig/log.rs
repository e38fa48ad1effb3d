//! The step log `capture.log.csv`: one line per photograph with the time, the step, the stage's
//! commanded and reported position (mm from its zero), the tube centre's world z there (the
//! plan's origin plus the reported mm, to full precision: `lls calibrate light`'s prior), the exposure the camera reported and the
//! file. Appended and flushed to disk line by line, so it survives a power cut; a resumed run
//! appends to it. (`capture.toml` is the record of what is done; the log is the history,
//! retakes included.)

use crate::{LlsError, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::capture::step_log::split_csv;
/// The log's file name inside the capture folder.
pub use crate::capture::step_log::STEP_LOG as LOG_NAME;

const HEADER: &str = "time_unix_s,step,pass,frame,commanded_mm,reported_mm,light_z_mm,exposure,file\n";

/// One line of the log.
#[derive(Clone, Debug, PartialEq)]
pub struct LogLine {
    /// When the photograph was recorded, seconds since the Unix epoch.
    pub time_unix_s: f64,
    /// The plan's step: `Step::kind`: `checkerboard`, `bracket`, `frame`, `backlit` or `lightbox`.
    pub step: String,
    /// The pass of a frame (counted from 0); none for the other steps.
    pub pass: Option<usize>,
    /// The frame's index in its pass; none for the other steps.
    pub frame: Option<usize>,
    /// The stage position commanded for the shot, mm; none without a move.
    pub commanded_mm: Option<f64>,
    /// The stage position the controller reported before the shot, mm.
    pub reported_mm: Option<f64>,
    /// World z of the tube's centre at the reported position (pass frames), mm.
    pub light_z_mm: Option<f64>,
    /// The exposure the camera reported (its own words, e.g. `1/8 s, f/16`).
    pub exposure: String,
    /// The photograph's path relative to the capture folder.
    pub file: String,
}

/// The open log.
pub struct StepLog {
    path: PathBuf,
    file: std::fs::File,
}

impl StepLog {
    /// Opens `dir/capture.log.csv` for appending (writing the header if new).
    pub fn open(dir: &Path) -> Result<Self> {
        let path = dir.join(LOG_NAME);
        let new = !path.exists();
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(|e| LlsError::io(&path, e))?;
        let mut log = Self { path, file };
        if new {
            log.append_raw(HEADER)?;
        }
        Ok(log)
    }

    fn append_raw(&mut self, text: &str) -> Result<()> {
        self.file
            .write_all(text.as_bytes())
            .and_then(|_| self.file.sync_data())
            .map_err(|e| LlsError::io(&self.path, e))
    }

    /// Appends one line and flushes it to disk.
    pub fn append(&mut self, l: &LogLine) -> Result<()> {
        let opt = |v: Option<usize>| v.map(|v| v.to_string()).unwrap_or_default();
        let mm = |v: Option<f64>| v.map(|v| format!("{v:.3}")).unwrap_or_default();
        let line = format!(
            "{:.3},{},{},{},{},{},{},{},{}\n",
            l.time_unix_s,
            l.step,
            opt(l.pass),
            opt(l.frame),
            mm(l.commanded_mm),
            mm(l.reported_mm),
            l.light_z_mm.map(|z| z.to_string()).unwrap_or_default(),
            csv_field(&l.exposure),
            csv_field(&l.file)
        );
        self.append_raw(&line)
    }
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// Seconds since the Unix epoch, now.
pub fn now_unix_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// Reads a log back: its lines (fields unquoted), for tests and `lls calibrate light`'s prior.
pub fn read_log(dir: &Path) -> Result<Vec<LogLine>> {
    let path = dir.join(LOG_NAME);
    let text = std::fs::read_to_string(&path).map_err(|e| LlsError::io(&path, e))?;
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate().skip(1) {
        let mut f = split_csv(line);
        // A line of an earlier build has no `light_z_mm` (8 fields): read it as unknown.
        if f.len() == 8 {
            f.insert(6, String::new());
        }
        if f.len() != 9 {
            return Err(LlsError::rig(
                path.display().to_string(),
                format!("line {}: expected 9 fields ({})", n + 1, HEADER.trim_end()),
            ));
        }
        let num = |s: &str| s.parse::<f64>().ok();
        out.push(LogLine {
            time_unix_s: num(&f[0]).unwrap_or(0.0),
            step: f[1].clone(),
            pass: f[2].parse().ok(),
            frame: f[3].parse().ok(),
            commanded_mm: num(&f[4]),
            reported_mm: num(&f[5]),
            light_z_mm: num(&f[6]),
            exposure: f[7].clone(),
            file: f[8].clone(),
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_round_trip_with_quoted_fields() {
        let dir = tempfile::tempdir().unwrap();
        let line = LogLine {
            time_unix_s: 12.5,
            step: "frame".into(),
            pass: Some(1),
            frame: Some(7),
            commanded_mm: Some(7.0),
            reported_mm: Some(7.001),
            light_z_mm: Some(-92.999_000_000_000_1),
            exposure: "1/8 s, f/16".into(),
            file: "pass1/frame_0007.jpg".into(),
        };
        let mut log = StepLog::open(dir.path()).unwrap();
        log.append(&line).unwrap();
        drop(log);
        StepLog::open(dir.path()).unwrap().append(&line).unwrap();
        assert_eq!(read_log(dir.path()).unwrap(), vec![line.clone(), line.clone()]);
        // A line an earlier build wrote, without light_z_mm, reads with it unknown.
        let old = "1.5,frame,0,3,3,3.000,\"1/8 s, f/16\",pass0/frame_0003.jpg\n";
        let mut text = std::fs::read_to_string(dir.path().join(LOG_NAME)).unwrap();
        text.push_str(old);
        std::fs::write(dir.path().join(LOG_NAME), text).unwrap();
        let back = read_log(dir.path()).unwrap();
        assert_eq!(back[2].light_z_mm, None);
        assert_eq!((back[2].frame, back[2].reported_mm), (Some(3), Some(3.0)));
        assert_eq!(
            (back[2].exposure.as_str(), back[2].file.as_str()),
            ("1/8 s, f/16", "pass0/frame_0003.jpg")
        );
    }
}
