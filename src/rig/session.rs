//! `lls capture init` and `lls capture run`: the rig's own program (paper §3: "a program … to
//! photograph and translate the gantry in a synchronized manner"). The run takes every step of
//! the plan that `capture.toml` does not yet record, in order — the calibration photographs of
//! §4.1, the exposure bracket, each pass (move, wait until still, settle, shoot), the §8
//! photographs — prompting where a person must act, and after every photograph rewrites
//! `capture.toml` atomically and appends to `capture.log.csv`. Any fault (a stage alarm, a lost
//! reply, a vanished port, a busy camera past its retries, a changed exposure, Ctrl-C) halts the
//! stage and stops with a message; the folder is then a valid partial capture and `--resume`
//! continues at the first missing photograph.
//!
//! With two or three pass exposures (issue 20 §2) each frame position is one step of the plan
//! taken as a bracket: one move, then a photograph per exposure (the camera's exposure set per
//! shot, as for the calibration bracket), recorded together once the last is taken. A stop
//! mid-bracket records nothing of that position: `--resume` retakes its bracket in full.

use super::camera::{open_camera, Camera, Shot};
use super::log::{now_unix_s, read_log, LogLine, StepLog};
use super::plan::{RigPlan, Step};
use super::prompt::Prompter;
use super::record::Record;
use super::stage::{check_soft_limits, open_stage, Stage};
use crate::atomic::OutputDir;
use crate::{LlsError, Result};
use std::path::{Path, PathBuf};

/// How `lls capture run` goes.
#[derive(Clone, Copy, Debug, Default)]
pub struct RunOptions {
    /// Continue a capture that already has photographs.
    pub resume: bool,
    /// Answer every prompt by its default.
    pub assume_yes: bool,
}

/// What a run did.
#[derive(Clone, Debug, PartialEq)]
pub struct RunReport {
    /// Photographs taken by this run.
    pub taken: usize,
    /// Photographs already in the folder before this run (`--resume`).
    pub already: usize,
    /// Photographs in the plan.
    pub total: usize,
}

/// Writes a new capture folder at `dir`: the plan (`rig.toml`) and an empty `capture.toml`.
pub fn init_capture(dir: &Path, plan: &RigPlan, force: bool) -> Result<PathBuf> {
    plan.validate()?;
    let out = OutputDir::create(dir, force)?;
    plan.save(out.path())?;
    Record::new(plan).save(out.path())?;
    out.commit()
}

/// Where `step`'s photograph goes, relative to the folder and without its extension (a
/// bracketed pass's frame adds `_e0`, `_e1`, … per exposure: `pass0/frame_0012_e1`).
pub fn stem(step: Step) -> String {
    match step {
        Step::Checkerboard(0) => "calibration/checkerboard".into(),
        Step::Checkerboard(v) => format!("calibration/checkerboard-tilted-{v}"),
        Step::Bracket(k) => format!("calibration/bracket/frame_{k:02}"),
        Step::Frame { pass, frame } => format!("pass{pass}/frame_{frame:04}"),
        Step::Backlit => "backlit".into(),
        Step::Lightbox => "lightbox".into(),
    }
}

/// Takes every photograph of the plan in `dir` that is not yet recorded; `progress(done,
/// total)` after each.
pub fn run_capture(dir: &Path, opts: RunOptions, progress: &dyn Fn(usize, usize)) -> Result<RunReport> {
    run_capture_observed(dir, opts, progress, &|_| {})
}

/// [`run_capture`], calling `recorded(file)` (relative to `dir`) once each photograph is in
/// `capture.toml` (the live fit, `super::live_fit`, waits on it).
pub fn run_capture_observed(
    dir: &Path,
    opts: RunOptions,
    progress: &dyn Fn(usize, usize),
    recorded: &dyn Fn(&str),
) -> Result<RunReport> {
    let plan = RigPlan::load(dir)?;
    let mut record = Record::load(dir)?;
    let steps = plan.steps();
    let already = steps.iter().filter(|s| record.has(&plan, **s)).count();
    let total = steps.len();
    if already == total {
        return Err(LlsError::rig(
            "capture",
            format!("{} is complete ({total} photographs)", dir.display()),
        ));
    }
    if already > 0 && !opts.resume {
        return Err(LlsError::rig(
            "capture",
            format!(
                "{} already has {already} of {total} photographs; continue it with --resume",
                dir.display()
            ),
        ));
    }
    let prompter = Prompter::new(opts.assume_yes);
    let mut camera = open_camera(&plan)?;
    let mut stage = open_stage(&plan, prompter)?;
    let mut run = Run {
        dir,
        plan: &plan,
        prompter,
        log: StepLog::open(dir)?,
        locked: locked_exposures(dir, &plan, &record),
        pending_backlit: None,
        first: true,
        lights: None,
        recorded,
    };
    let result = (|| {
        stage.prepare()?;
        let mut taken = 0;
        for &step in &steps {
            if record.has(&plan, step) {
                continue;
            }
            if crate::interrupted() {
                return Err(stopped(dir, "Ctrl-C"));
            }
            run.take(step, stage.as_mut(), camera.as_mut(), &mut record)?;
            taken += 1;
            progress(already + taken, total);
        }
        run.set_lights(stage.as_mut(), false)?;
        Ok(taken)
    })();
    match result {
        Ok(taken) => Ok(RunReport { taken, already, total }),
        Err(e) => {
            stage.halt();
            let done = steps.iter().filter(|s| record.has(&plan, **s)).count();
            Err(with_resume_hint(e, dir, done, total))
        }
    }
}

/// A stop's message with what is kept and how to go on.
fn with_resume_hint(e: LlsError, dir: &Path, done: usize, total: usize) -> LlsError {
    match e {
        LlsError::Rig { device, problem } => LlsError::Rig {
            device,
            problem: format!(
                "{problem}\n  The stage was halted; {} is a valid partial capture ({done} of {total} photographs): `lls capture run {} --resume` continues it.",
                dir.display(),
                dir.display()
            ),
        },
        e => e,
    }
}

fn stopped(_dir: &Path, why: &str) -> LlsError {
    LlsError::rig("capture", format!("stopped by {why}"))
}

/// Per pass exposure, the exposure the passes' frames were locked at, from the log (a resumed
/// run checks against it).
fn locked_exposures(dir: &Path, plan: &RigPlan, record: &Record) -> Vec<Option<String>> {
    let lists = record.passes.first().map(super::record::pass_files).unwrap_or_default();
    let log = read_log(dir).unwrap_or_default();
    (0..plan.exposures_per_frame())
        .map(|e| {
            let first = lists.get(e)?.first()?;
            log.iter().find(|l| &l.file == first).map(|l| l.exposure.clone())
        })
        .collect()
}

/// Where the stage stood for a photograph (pass frames).
#[derive(Clone, Copy, Debug, Default)]
struct At {
    commanded_mm: Option<f64>,
    reported_mm: Option<f64>,
    light_z_mm: Option<f64>,
}

struct Run<'a> {
    dir: &'a Path,
    plan: &'a RigPlan,
    prompter: Prompter,
    log: StepLog,
    /// Per pass exposure, the exposure its frames were locked at.
    locked: Vec<Option<String>>,
    pending_backlit: Option<String>,
    /// No photograph taken yet by this run (a resumed pass prompts to check the scene).
    first: bool,
    lights: Option<bool>,
    recorded: &'a dyn Fn(&str),
}

impl Run<'_> {
    fn set_lights(&mut self, stage: &mut dyn Stage, on: bool) -> Result<()> {
        if self.lights != Some(on) {
            stage.lights(on, on)?;
            self.lights = Some(on);
        }
        Ok(())
    }

    fn take(&mut self, step: Step, stage: &mut dyn Stage, camera: &mut dyn Camera, record: &mut Record) -> Result<()> {
        match (self.plan.prompt(step), step) {
            (Some(p), _) => self.prompter.ask(&p)?,
            (None, Step::Frame { pass, frame }) if self.first => self.prompter.ask(&format!(
                "Resuming pass {pass} at frame {frame}: check that nothing moved (object, camera, tube mount at β = {:+} °).",
                self.plan.passes_deg[pass]
            ))?,
            _ => {}
        }
        self.first = false;
        let mut at = At::default();
        match step {
            Step::Frame { frame, .. } => {
                self.set_lights(stage, true)?;
                let mm = self.plan.position_mm(frame);
                check_soft_limits(mm, self.plan.length_mm)?;
                let reported = stage.move_to(mm)?;
                std::thread::sleep(std::time::Duration::from_millis(self.plan.settle_ms));
                at = At {
                    commanded_mm: Some(mm),
                    reported_mm: Some(reported),
                    light_z_mm: Some(self.plan.origin_mm + reported),
                };
            }
            Step::Backlit | Step::Lightbox => self.set_lights(stage, false)?,
            _ => {}
        }
        if let Step::Frame { pass, .. } = step {
            // The whole bracket at this position, then one record of it (an interrupted
            // bracket is not recorded: `--resume` retakes the position in full).
            let files = (0..self.plan.exposures_per_frame())
                .map(|e| self.shoot(step, e, at, camera))
                .collect::<Result<Vec<_>>>()?;
            record.add_frame(self.plan, pass, files.clone());
            record.save(self.dir)?;
            files.iter().for_each(|f| (self.recorded)(f));
            return Ok(());
        }
        let file = self.shoot(step, 0, at, camera)?;
        record.add(self.plan, step, file.clone(), &mut self.pending_backlit);
        record.save(self.dir)?;
        (self.recorded)(&file);
        Ok(())
    }

    /// Takes `step`'s photograph at pass exposure `e` (the bracket's time for a bracket
    /// photograph; the first pass exposure for the §8 photographs), logs it, and checks its
    /// exposure; returns its file.
    fn shoot(&mut self, step: Step, e: usize, at: At, camera: &mut dyn Camera) -> Result<String> {
        let stem = match (step, self.plan.bracketed()) {
            (Step::Frame { .. }, true) => format!("{}_e{e}", stem(step)),
            _ => stem(step),
        };
        if let Some(parent) = self.dir.join(&stem).parent() {
            std::fs::create_dir_all(parent).map_err(|e| LlsError::io(parent, e))?;
        }
        let shot = Shot {
            step,
            stem,
            light_z_mm: at.light_z_mm,
            exposure_s: match step {
                Step::Bracket(k) => Some(self.plan.bracket_s[k]),
                Step::Checkerboard(_) => None,
                _ => self.plan.pass_exposure_s(e),
            },
        };
        let taken = camera.shoot(self.dir, &shot)?;
        let frame = match step {
            Step::Frame { pass, frame } => Some((pass, frame)),
            _ => None,
        };
        self.log.append(&LogLine {
            time_unix_s: now_unix_s(),
            step: step.kind().into(),
            pass: frame.map(|f| f.0),
            frame: frame.map(|f| f.1),
            commanded_mm: at.commanded_mm,
            reported_mm: at.reported_mm,
            light_z_mm: at.light_z_mm,
            exposure: taken.exposure.clone(),
            file: taken.file.clone(),
        })?;
        // Logged (the history holds the rejected shot too), recorded only if its exposure holds.
        self.check_exposure(step, e, &taken.exposure)?;
        Ok(taken.file)
    }

    /// Pass frames of one pass exposure `e` and the §8 photographs (exposure 0) must share one
    /// exposure (locked at the first frame).
    fn check_exposure(&mut self, step: Step, e: usize, exposure: &str) -> Result<()> {
        if matches!(step, Step::Checkerboard(_) | Step::Bracket(_)) {
            return Ok(());
        }
        match &self.locked[e] {
            None => self.locked[e] = Some(exposure.to_string()),
            Some(l) if l != exposure => {
                return Err(LlsError::rig(
                    "camera",
                    format!(
                        "the exposure changed from `{l}` to `{exposure}` at {:?}: set the camera to manual exposure (and fixed white balance) as for the first frame, then `lls capture run {} --resume` (this photograph is not recorded)",
                        step,
                        self.dir.display()
                    ),
                ))
            }
            _ => {}
        }
        Ok(())
    }
}
