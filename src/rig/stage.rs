//! The gantry's stage (paper §3: the program that "translate[s] the gantry in a synchronized
//! manner" with the camera): a closed set — `virtual` (moves at once: tests, demos), `manual`
//! (a person moves it by hand when prompted) and `grbl` (a GRBL controller over a serial port,
//! [`super::grbl`]; `grbl-sim[:FAULT]` is the same on the simulator of [`super::grbl_sim`]).
//! Positions are mm from the stage's zero along its axis, within the soft
//! limits 0 to `length_mm`.

use super::grbl::GrblStage;
use super::grbl_sim::{self, Fault, GrblSimSettings};
use super::plan::RigPlan;
use super::prompt::Prompter;
use crate::{LlsError, Result};

/// What a stage can do.
pub trait Stage {
    /// The stage as the user named it (`virtual`, `manual`, `grbl:/dev/ttyUSB0`).
    fn name(&self) -> String;
    /// Connects (and homes, where configured) before the first move.
    fn prepare(&mut self) -> Result<()>;
    /// Moves to `mm`, waits until the stage is still, and returns the position it reports.
    fn move_to(&mut self, mm: f64) -> Result<f64>;
    /// Switches the tube and the laser (where wired).
    fn lights(&mut self, tube: bool, laser: bool) -> Result<()>;
    /// Stops at once (Ctrl-C, a fault): motion halted, outputs off where possible.
    fn halt(&mut self);
}

/// Opens the stage the plan names.
pub fn open_stage(plan: &RigPlan, prompter: Prompter) -> Result<Box<dyn Stage>> {
    match plan.stage.as_str() {
        "virtual" => Ok(Box::new(VirtualStage::default())),
        "manual" => Ok(Box::new(ManualStage { prompter })),
        s if s == "grbl-sim" || s.starts_with("grbl-sim:") => {
            let fault = match s.strip_prefix("grbl-sim:") {
                Some(f) => Some(Fault::parse(f).ok_or_else(|| {
                    LlsError::setting(
                        "stage",
                        format!("grbl-sim: expected lost-ok@N, alarm@N or vanish@N, found `{f}`"),
                    )
                })?),
                None => None,
            };
            let (host, sim) = grbl_sim::spawn(GrblSimSettings {
                fault,
                journal: std::env::var_os("LLS_GRBL_SIM_JOURNAL").map(Into::into),
                ..Default::default()
            })?;
            Ok(Box::new(
                GrblStage::on_link(s.into(), Some(Box::new(host)), plan).with_sim(sim),
            ))
        }
        s => match s.strip_prefix("grbl:") {
            Some(port) => Ok(Box::new(GrblStage::new(port, plan)?)),
            None => Err(LlsError::setting(
                "stage",
                format!("expected virtual, manual, grbl:PORT or grbl-sim[:FAULT], found `{s}`"),
            )),
        },
    }
}

/// Checks `mm` against the soft limits 0 to `length_mm`.
pub fn check_soft_limits(mm: f64, length_mm: f64) -> Result<()> {
    if !(mm >= -1e-9 && mm <= length_mm + 1e-9) {
        return Err(LlsError::rig(
            "stage",
            format!("move to {mm} mm is outside the soft limits 0 to {length_mm} mm (--length-mm)"),
        ));
    }
    Ok(())
}

/// A stage that is wherever it is told, at once.
#[derive(Default)]
pub struct VirtualStage {
    at_mm: f64,
}

impl Stage for VirtualStage {
    fn name(&self) -> String {
        "virtual".into()
    }
    fn prepare(&mut self) -> Result<()> {
        Ok(())
    }
    fn move_to(&mut self, mm: f64) -> Result<f64> {
        self.at_mm = mm;
        Ok(self.at_mm)
    }
    fn lights(&mut self, _tube: bool, _laser: bool) -> Result<()> {
        Ok(())
    }
    fn halt(&mut self) {}
}

/// A stage a person moves by hand to the position asked.
pub struct ManualStage {
    prompter: Prompter,
}

impl Stage for ManualStage {
    fn name(&self) -> String {
        "manual".into()
    }
    fn prepare(&mut self) -> Result<()> {
        self.prompter
            .ask("Move the gantry to its zero (the start of the travel).")
    }
    fn move_to(&mut self, mm: f64) -> Result<f64> {
        self.prompter.ask(&format!("Move the gantry to {mm:.3} mm."))?;
        Ok(mm)
    }
    fn lights(&mut self, tube: bool, laser: bool) -> Result<()> {
        let on = |b: bool| if b { "on" } else { "off" };
        self.prompter
            .ask(&format!("Switch the tube {} and the laser {}.", on(tube), on(laser)))
    }
    fn halt(&mut self) {}
}
