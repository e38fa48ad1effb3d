//! `lls capture run scan/ --fit maps/`: the fit while the rig scans (issue 23). The capture runs
//! as without `--fit`; beside it the streaming fit (`fit::fit_capture`) reads each frame as soon
//! as it is recorded (`fit::stream::with_frame_gate`), so that when the last photograph is in,
//! only the per-pixel estimates and the light's verification remain.
//!
//! What the fit needs, and when it has it:
//! - **camera and response** (§4.1, Debevec & Malik): from the checkerboard and bracket
//!   photographs, which the plan takes first — calibrated as `lls calibrate all` does, once the
//!   first pass frame is recorded (its file names the camera's format);
//! - **light positions** (§4.2): the laser calibration needs a pass's frames, so while they
//!   arrive the light is placed where the rig puts it: the plan's origin plus the position the
//!   stage will report there (`RigPlan::expected_report_mm`;
//!   `calibrate::light::prior::from_positions`).
//!
//! The fit works on a manifest of its own beside `capture.toml` (`.lls-fit.capture.toml`, with
//! its curve `.lls-fit.response.txt`; both removed at the end), since the run rewrites
//! `capture.toml` after every photograph. When the capture is complete, `lls calibrate all`
//! runs on the folder (so it ends calibrated, as a user would leave it), the light now placed
//! by the log checked against the laser (`calibrate::light::prior`). When the calibrated
//! capture equals the one the frames were fitted with (camera, response, every pass's light
//! positions: so whenever the stage reached each commanded position and the laser confirmed
//! the log), the streamed maps are the maps `lls calibrate all` + `lls fit` give, bit for bit;
//! otherwise (a slip, an origin the plan did not know, a stage that stopped off its target) the
//! frames are fitted again from disk with the calibrated capture, and the report says why.
//!
//! The preview (`rig::preview`, `maps.preview.png` beside the maps folder): after each pass but
//! the last the fit hands over the estimates of the passes so far (`fit::stream::FitPreview`),
//! written while the next pass is photographed; the maps' own ρ_d, ρ_s, α last, after the maps
//! folder is in place. The preview's estimates are the fit's own (`fit::run`'s
//! `preview_passes`): where the passes so far hold two at distinct β, the normal check's
//! residual rule (`fit::normal_check`, `fit::residual_noise`) applies to them as it does to the
//! maps, its bins' noise from `[camera] noise` or measured on the sample rows of those passes (a
//! preview after one pass has no §7.2 normal, and the rule does not apply, as in a fit of one
//! pass).
//!
//! With a laser, the fit places the pixels by the first pass's laser alone (`fit::laser`), so
//! each later pass streams as its frames arrive; each later pass's laser is read once that pass
//! has streamed (from disk, once, while the next pass is photographed), for the maps'
//! displacement, which combines every pass's. A preview after k passes has those k lasers'
//! displacement: after the first it is `lls fit --pass 0`'s, after two of three the fit of a
//! capture of those two (`tests/capture_fit.rs`).

use super::plan::{RigPlan, Step};
use super::record::{empty_pass, Record};
use super::session::{run_capture_observed, stem, RunOptions, RunReport};
use crate::atomic::OutputDir;
use crate::calibrate::light::prior::from_positions;
use crate::calibrate::session::calibrate_all;
use crate::capture::manifest::RawTranslucency;
use crate::capture::Capture;
use crate::fit::stream::{with_fit_preview, with_frame_gate, FitPreview, FrameGate};
use crate::fit::{fit_capture, FitOutput, FitSettings};
use crate::{LlsError, Result};
use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// The live fit's own manifest and curve file, in the capture folder while it runs.
pub const WORK_MANIFEST: &str = ".lls-fit.capture.toml";
const WORK_CURVE: &str = ".lls-fit.response.txt";

/// What `--fit` did besides the capture.
#[derive(Clone, Debug)]
pub struct LiveFitReport {
    /// The capture's run.
    pub run: RunReport,
    /// The maps folder written.
    pub maps: PathBuf,
    /// Seconds from the last photograph recorded to the maps folder in place.
    pub after_last_frame_s: f64,
    /// Why the frames were fitted again after the capture (None: the streamed fit was kept).
    pub refit: Option<String>,
    /// `lls calibrate all`'s summary.
    pub calibration: String,
    /// Seconds from the last photograph to the streamed fit's end (0 if it ended before).
    pub streamed_fit_s: f64,
    /// The preview PNG (`rig::preview`), written last from the maps.
    pub preview: PathBuf,
    /// Previews written while scanning (one after each pass but the last).
    pub previews_while_scanning: usize,
    /// Seconds the previews took, all together (the last one's after the maps were in place).
    pub preview_s: f64,
    /// Why a preview could not be written (the maps are unaffected), if one could not.
    pub preview_error: Option<String>,
}

/// The photographs recorded so far, and whether the capture has ended (Some(true): complete).
#[derive(Default)]
struct Progress {
    recorded: HashSet<String>,
    ended: Option<bool>,
}

/// The frame gate of a live fit: the planned photographs by path, waited for until recorded.
struct Gate {
    planned: Mutex<HashMap<PathBuf, String>>,
    state: Mutex<Progress>,
    changed: Condvar,
    preview: Previews,
}

/// The preview file and what writing it has done so far.
struct Previews {
    path: PathBuf,
    /// (previews written, seconds, first error).
    done: Mutex<(usize, f64, Option<String>)>,
}

impl Previews {
    fn write(&self, material: &crate::maps::MaterialMaps, flags: &[u32]) {
        let t = Instant::now();
        let r = super::preview::write_preview(&self.path, material, flags);
        let mut d = self.done.lock().unwrap_or_else(|e| e.into_inner());
        d.1 += t.elapsed().as_secs_f64();
        match r {
            Ok(()) => d.0 += 1,
            Err(e) => {
                d.2.get_or_insert(e.to_string());
            }
        }
    }
}

impl FitPreview for Gate {
    fn passes_fitted(&self, _passes: usize, _of: usize, material: &crate::maps::MaterialMaps, flags: &[u32]) {
        self.preview.write(material, flags);
    }
}

impl Gate {
    fn progress(&self) -> std::sync::MutexGuard<'_, Progress> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn record(&self, file: &str) {
        self.progress().recorded.insert(file.to_string());
        self.changed.notify_all();
    }

    fn end(&self, complete: bool) {
        self.progress().ended = Some(complete);
        self.changed.notify_all();
    }

    /// Waits until `until(progress)` holds; an error if the capture ends first or on Ctrl-C.
    fn wait_until(&self, what: &str, until: impl Fn(&Progress) -> bool) -> Result<()> {
        let mut p = self.progress();
        loop {
            if until(&p) {
                return Ok(());
            }
            if p.ended.is_some() {
                return Err(LlsError::rig("fit", format!("the capture stopped before {what}")));
            }
            if crate::interrupted() {
                return Err(LlsError::Interrupted);
            }
            p = (self.changed.wait_timeout(p, Duration::from_millis(100)))
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
    }
}

impl FrameGate for Gate {
    fn waits_for(&self, path: &Path) -> bool {
        self.planned
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .contains_key(path)
    }

    fn wait(&self, path: &Path) -> Result<()> {
        let rel = self
            .planned
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get(path)
            .cloned();
        match rel {
            Some(rel) => self.wait_until(&format!("{rel} was taken"), |p| p.recorded.contains(&rel)),
            None => Ok(()),
        }
    }
}

/// Runs the capture in `dir` and fits it as it arrives into `out` (started before any
/// photograph: its rules, `--force` only over a folder lls wrote, hold before the rig moves).
pub fn run_capture_with_fit(
    dir: &Path,
    opts: RunOptions,
    out: OutputDir,
    settings: &FitSettings,
    progress: &dyn Fn(usize, usize),
) -> Result<LiveFitReport> {
    // `scan/` and `scan` name one folder, and the fit's paths must read alike.
    let dir: &Path = &dir.components().collect::<PathBuf>();
    let maps = out.final_path().to_path_buf();
    let plan = RigPlan::load(dir)?;
    if plan.bracketed() {
        return Err(LlsError::setting(
            "fit",
            format!(
                "--fit: the fit while scanning takes one exposure per frame position, and {} brackets each at {} exposures (pass_exposures_s): run `lls capture run {}` without --fit, then `lls calibrate all` and `lls fit`",
                dir.display(),
                plan.pass_exposures_s.len(),
                dir.display()
            ),
        ));
    }
    let preview = super::preview::preview_path(&maps);
    super::preview::check_preview_path(&preview, dir)?;
    let gate = Arc::new(Gate {
        planned: Mutex::new(HashMap::new()),
        state: Mutex::new(Progress::default()),
        changed: Condvar::new(),
        preview: Previews {
            path: preview,
            done: Mutex::new((0, 0.0, None)),
        },
    });
    for file in Record::load(dir)?.files() {
        gate.record(&file);
    }
    let result = std::thread::scope(|scope| {
        let fitter = scope.spawn(|| {
            let fitted = with_fit_preview(gate.clone(), || {
                with_frame_gate(gate.clone(), || streamed_fit(dir, &plan, &gate, settings))
            });
            (fitted, Instant::now())
        });
        let run = run_capture_observed(dir, opts, progress, &|f| gate.record(f));
        let last = Instant::now();
        gate.end(run.is_ok());
        // The light's check runs while the streamed fit finishes its last pixels.
        let calibrated = run.and_then(|run| match calibrate_all(dir, false, &|_| {}) {
            Ok(c) => Ok((run, c.summary())),
            Err(e) => Err(LlsError::rig(
                "fit",
                format!(
                    "the capture is complete ({} photographs) but calibrating it failed, so no maps were written: {e}",
                    run.total
                ),
            )),
        });
        let (fitted, fit_done) =
            (fitter.join()).unwrap_or_else(|_| (Err(LlsError::rig("fit", "the fit panicked")), Instant::now()));
        let (run, calibration) = calibrated?;
        let mut report = finish(dir, out, settings, fitted, run, last, &gate.preview)?;
        report.calibration = calibration;
        report.streamed_fit_s = fit_done.saturating_duration_since(last).as_secs_f64();
        Ok(report)
    });
    for f in [WORK_MANIFEST, WORK_CURVE] {
        let _ = std::fs::remove_file(dir.join(f));
    }
    result.map_err(|e| match e {
        LlsError::Rig { device, problem } if problem.contains("--resume") => LlsError::Rig {
            device,
            problem: format!(
                "{problem}\n  No maps were written; `lls capture run {} --resume --fit {}` fits the frames taken and the rest as they come.",
                dir.display(),
                maps.display()
            ),
        },
        e => e,
    })
}

/// After the capture and `calibrate all`: the streamed fit kept or done again, the maps written.
fn finish(
    dir: &Path,
    out: OutputDir,
    settings: &FitSettings,
    fitted: Result<(FitOutput, Capture)>,
    run: RunReport,
    last: Instant,
    preview: &Previews,
) -> Result<LiveFitReport> {
    let calibrated = Capture::load(dir)?;
    let (fit, refit) = match fitted {
        Ok((fit, used)) => match differs(&used, &calibrated) {
            None => (fit, None),
            Some(why) => (fit_capture(&calibrated, settings, &|_, _| {})?, Some(why)),
        },
        Err(e) => (
            fit_capture(&calibrated, settings, &|_, _| {})?,
            Some(format!("the streamed fit failed: {e}")),
        ),
    };
    let material = fit.maps.material.clone();
    let flags = fit.maps.mask.clone();
    crate::fit::output::write_fit(out.path(), fit)?;
    let maps = out.commit()?;
    let after_last_frame_s = last.elapsed().as_secs_f64();
    // The preview last: the maps do not wait for it.
    let written = preview.done.lock().unwrap_or_else(|e| e.into_inner()).0;
    let t = Instant::now();
    preview.write(&material, &flags);
    crate::fit::trace::trace_time("preview of the maps written", &t);
    let (_, preview_s, preview_error) = preview.done.lock().unwrap_or_else(|e| e.into_inner()).clone();
    Ok(LiveFitReport {
        run,
        maps,
        after_last_frame_s,
        refit,
        calibration: String::new(),
        streamed_fit_s: 0.0,
        preview: preview.path.clone(),
        previews_while_scanning: written,
        preview_s,
        preview_error,
    })
}

/// What of the calibrated capture differs from the one the frames were fitted with.
fn differs(used: &Capture, calibrated: &Capture) -> Option<String> {
    let same = |a: &dyn std::fmt::Debug, b: &dyn std::fmt::Debug| format!("{a:?}") == format!("{b:?}");
    if !same(&used.camera, &calibrated.camera) || !same(&used.response, &calibrated.response) {
        return Some("the camera or response calibration differs from the one fitted with".into());
    }
    for (a, b) in used.passes.iter().zip(&calibrated.passes) {
        if !same(a, b) {
            return Some(format!(
                "pass `{}`: the light's positions checked against the laser differ from the plan's (see the calibration above)",
                b.name
            ));
        }
    }
    let rest = |c: &Capture| {
        format!(
            "{:?} {:?} {:?} {:?} {:?}",
            c.rig, c.diffuse_strip, c.laser, c.translucency, c.clip_linear
        )
    };
    (used.passes.len() != calibrated.passes.len() || rest(used) != rest(calibrated))
        .then(|| "the calibrated capture differs from the one fitted with".into())
}

/// The fit of the frames as they arrive: waits for the calibration photographs and the first
/// frame, calibrates the camera and response, places the light by the plan, then fits.
fn streamed_fit(dir: &Path, plan: &RigPlan, gate: &Gate, settings: &FitSettings) -> Result<(FitOutput, Capture)> {
    let first = Step::Frame { pass: 0, frame: 0 };
    let first_stem = stem(first);
    gate.wait_until("the first frame", |p| {
        p.recorded.iter().any(|f| is_stem(f, &first_stem))
    })?;
    let record = Record::load(dir)?;
    let ext = (record.passes.first())
        .and_then(|p| p.frames.as_ref()?.first().cloned())
        .and_then(|f| Path::new(&f).extension().map(|e| e.to_string_lossy().into_owned()))
        .unwrap_or_else(|| "png".into());
    let work = dir.join(WORK_MANIFEST);
    let planned = work_manifest(plan, record, &ext, &work)?;
    calibrate_camera_and_response(dir, &work)?;
    for (pass, beta) in plan.passes_deg.iter().enumerate() {
        let z: Vec<f64> = (0..plan.frames_per_pass())
            .map(|k| plan.origin_mm + plan.expected_report_mm(k))
            .collect();
        let motion = from_positions(&plan.pass_name(pass), beta.to_radians(), &z);
        crate::calibrate::manifest::write_light_into_manifest(&work, pass, &motion, true)?;
    }
    let capture = Capture::load(&work)?;
    {
        let mut map = gate.planned.lock().unwrap_or_else(|e| e.into_inner());
        for (p, pass) in capture.passes.iter().enumerate() {
            for (k, f) in pass.frames.iter().enumerate() {
                map.insert(f.clone(), planned[p][k].clone());
            }
        }
        if let (Some(t), Some(raw)) = (&capture.translucency, &planned_translucency(plan, &ext)) {
            map.insert(t.backlit.clone(), raw.backlit.clone());
            map.insert(t.lightbox.clone(), raw.lightbox.clone());
        }
    }
    let fit = fit_capture(&capture, settings, &|_, _| {})?;
    Ok((fit, capture))
}

fn is_stem(file: &str, stem: &str) -> bool {
    Path::new(file).with_extension("") == Path::new(stem)
}

fn planned_translucency(plan: &RigPlan, ext: &str) -> Option<RawTranslucency> {
    plan.translucency.then(|| RawTranslucency {
        backlit: format!("{}.{ext}", stem(Step::Backlit)),
        lightbox: format!("{}.{ext}", stem(Step::Lightbox)),
    })
}

/// Writes the live fit's manifest to `work`: the record so far with every planned frame (and
/// §8 photograph) listed; returns the planned frame files per pass.
fn work_manifest(plan: &RigPlan, mut record: Record, ext: &str, work: &Path) -> Result<Vec<Vec<String>>> {
    let planned: Vec<Vec<String>> = (0..plan.passes_deg.len())
        .map(|pass| {
            (0..plan.frames_per_pass())
                .map(|frame| format!("{}.{ext}", stem(Step::Frame { pass, frame })))
                .collect()
        })
        .collect();
    record.passes = (planned.iter().enumerate())
        .map(|(p, frames)| {
            let mut raw = empty_pass(plan.pass_name(p), plan.passes_deg[p]);
            raw.frames = Some(frames.clone());
            raw
        })
        .collect();
    record.translucency = planned_translucency(plan, ext);
    record.save_as(work)?;
    Ok(planned)
}

/// `lls calibrate all`'s first two steps on the live fit's manifest: the camera from the
/// checkerboard photographs, the response from the bracket (the same functions, the same
/// settings, so the same results as after the capture).
fn calibrate_camera_and_response(dir: &Path, work: &Path) -> Result<()> {
    use crate::calibrate::response::{bracket_times, read_bracket, recover_response, ResponseSettings};
    let photos = Record::load_from(work)?.photographs;
    let board = crate::calibrate::BoardSpec {
        inner_cols: photos.inner_corners[0],
        inner_rows: photos.inner_corners[1],
        square_mm: photos.square_mm,
    };
    let paths = |list: &[String]| -> Vec<PathBuf> { list.iter().map(|p| dir.join(p)).collect() };
    let camera = crate::calibrate::session::calibrate_photos(&paths(&photos.checkerboard), &board)?;
    crate::calibrate::manifest::write_camera_into_manifest(work, &camera.camera, true)?;
    if let Some(list) = &photos.bracket {
        let bracket = paths(list);
        let (times, _) = bracket_times(&bracket, photos.bracket_times.as_deref())?;
        let r = recover_response(&read_bracket(&bracket, &times)?, &ResponseSettings::default())?;
        let curve = dir.join(WORK_CURVE);
        crate::atomic::write_file(&curve, r.curve_file_text("the live fit's").as_bytes())?;
        crate::calibrate::manifest::write_response_into_manifest(work, &curve, true)?;
    }
    Ok(())
}
