//! A GRBL controller (the firmware of most hobby linear rails and CNC boards) driving the
//! gantry over a serial port (paper §3's synchronised translation). The protocol of GRBL 1.1:
//! a line (`G90 G1 Z12.000 F600`) is answered `ok` or `error:n`; the real-time byte `?` is
//! answered by a status report `<Idle|MPos:0.000,0.000,12.000|…>`; `!` is a feed hold, `~`
//! resumes, Ctrl-X (0x18) is a soft reset, answered by the banner `Grbl 1.1h ['$' for help]`;
//! `ALARM:n` arrives unasked (a hard limit, …). Each move is sent as an absolute move in mm on
//! the plan's axis, then `?` is polled until the controller reports `Idle`, and the reported
//! position is returned. The laser and tube are switched through the spindle (`M3`/`M5`),
//! coolant (`M8`/`M9`) or mist (`M7`/`M9`) outputs as configured. Every fault — an `error:n` or
//! `ALARM:n` (named with its meaning), a reply that never comes, a port that vanishes — is an
//! error; [`Stage::halt`] sends a feed hold, then a soft reset.

use super::grbl_codes::explain;
use super::plan::RigPlan;
use super::stage::Stage;
use crate::{LlsError, Result};
use std::io::{Read, Write};
use std::time::{Duration, Instant};

/// A byte stream to a controller (a serial port, or one end of a pseudo-terminal pair).
pub trait Link: Read + Write + Send {}
impl<T: Read + Write + Send> Link for T {}

/// A GRBL controller on a serial port.
pub struct GrblStage {
    name: String,
    port: Option<String>,
    link: Option<Box<dyn Link>>,
    buf: Vec<u8>,
    axis: char,
    feed_mm_min: f64,
    homing: bool,
    laser_output: String,
    tube_output: String,
    reply_timeout: Duration,
    /// The simulator behind a `grbl-sim` stage, kept alive with it.
    _sim: Option<std::thread::JoinHandle<()>>,
}

/// A status report `<State|MPos:x,y,z|…>`.
#[derive(Clone, Debug, PartialEq)]
pub struct Status {
    /// The machine state: `Idle`, `Run`, `Hold:0`, `Alarm`, …
    pub state: String,
    /// Machine position (MPos) of the X, Y and Z axes, mm.
    pub position_mm: [f64; 3],
}

/// Parses a status report (machine or work position, GRBL 1.1 and 0.9 forms).
pub fn parse_status(line: &str) -> Option<Status> {
    let inner = line.strip_prefix('<')?.strip_suffix('>')?;
    let mut fields = inner.split(['|', ',']).peekable();
    let state = fields.next()?.to_string();
    let rest: Vec<&str> = fields.collect();
    let at = rest
        .iter()
        .position(|f| f.starts_with("MPos:") || f.starts_with("WPos:"))?;
    let first = rest[at].split_once(':')?.1;
    let mut p = [0.0; 3];
    for (k, s) in std::iter::once(first)
        .chain(rest[at + 1..].iter().copied())
        .take(3)
        .enumerate()
    {
        p[k] = s.parse().ok()?;
    }
    Some(Status { state, position_mm: p })
}

impl GrblStage {
    /// A stage on serial port `port` (opened by [`Stage::prepare`]).
    pub fn new(port: &str, plan: &RigPlan) -> Result<Self> {
        let mut s = Self::on_link(format!("grbl:{port}"), None, plan);
        s.port = Some(port.to_string());
        Ok(s)
    }

    /// A stage on an open link (`grbl-sim`, tests).
    pub fn on_link(name: String, link: Option<Box<dyn Link>>, plan: &RigPlan) -> Self {
        let g = &plan.grbl;
        Self {
            name,
            port: None,
            link,
            buf: Vec::new(),
            axis: g.axis.chars().next().unwrap_or('Z'),
            feed_mm_min: g.feed_mm_min,
            homing: g.homing,
            laser_output: g.laser_output.clone(),
            tube_output: g.tube_output.clone(),
            reply_timeout: Duration::from_millis(g.reply_timeout_ms),
            _sim: None,
        }
    }

    /// Keeps the simulator thread behind this stage.
    pub fn with_sim(mut self, sim: std::thread::JoinHandle<()>) -> Self {
        self._sim = Some(sim);
        self
    }

    fn err(&self, problem: impl Into<String>) -> LlsError {
        LlsError::rig(self.name.clone(), problem)
    }

    fn vanished(&self, e: impl std::fmt::Display) -> LlsError {
        self.err(format!(
            "the serial port disappeared ({e}): check the USB cable and power, then `lls capture run --resume` (add --stage grbl:PORT if its name changed)"
        ))
    }

    fn write(&mut self, bytes: &[u8]) -> Result<()> {
        let r = match self.link.as_mut() {
            Some(l) => l.write_all(bytes).and_then(|_| l.flush()),
            None => return Err(self.err("not connected")),
        };
        r.map_err(|e| self.vanished(e))
    }

    /// The next line from the controller, or `None` once `deadline` passes.
    fn read_line(&mut self, deadline: Instant) -> Result<Option<String>> {
        loop {
            if let Some(at) = self.buf.iter().position(|&b| b == b'\n') {
                let line: Vec<u8> = self.buf.drain(..=at).collect();
                let text = String::from_utf8_lossy(&line).trim().to_string();
                if text.is_empty() {
                    continue;
                }
                return Ok(Some(text));
            }
            if Instant::now() >= deadline {
                return Ok(None);
            }
            let mut chunk = [0u8; 256];
            let link = self
                .link
                .as_mut()
                .ok_or_else(|| LlsError::rig("grbl", "not connected"))?;
            match link.read(&mut chunk) {
                Ok(0) => return Err(self.vanished("end of stream")),
                Ok(n) => self.buf.extend_from_slice(&chunk[..n]),
                Err(e) if matches!(e.kind(), std::io::ErrorKind::TimedOut | std::io::ErrorKind::WouldBlock) => {}
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(self.vanished(e)),
            }
        }
    }

    /// Reads lines until `pick` accepts one; `error:n` and `ALARM:n` stop with their meaning.
    fn wait_for<T>(&mut self, what: &str, timeout: Duration, mut pick: impl FnMut(&str) -> Option<T>) -> Result<T> {
        let deadline = Instant::now() + timeout;
        loop {
            let Some(line) = self.read_line(deadline)? else {
                return Err(self.err(format!(
                    "no reply to {what} within {:.1} s: the reply was lost or the controller hung (it was halted)",
                    timeout.as_secs_f64()
                )));
            };
            if let Some(t) = pick(&line) {
                return Ok(t);
            }
            if line.starts_with("error:") || line.starts_with("ALARM:") {
                let why = explain(&line).unwrap_or(line);
                return Err(self.err(format!("{why} (after {what})")));
            }
        }
    }

    /// Sends one line and waits for its `ok`.
    fn command(&mut self, line: &str) -> Result<()> {
        self.write(format!("{line}\n").as_bytes())?;
        let what = format!("`{line}`");
        self.wait_for(&what, self.reply_timeout, |l| (l == "ok").then_some(()))
    }

    /// Asks `?` and returns the status report.
    pub fn status(&mut self) -> Result<Status> {
        self.write(b"?")?;
        let s = self.wait_for("the status request `?`", self.reply_timeout, parse_status)?;
        if s.state.starts_with("Alarm") {
            return Err(self.err(
                "the controller is in alarm: home it (--homing, `$H`) or, after checking the gantry, unlock it (`$X`)",
            ));
        }
        Ok(s)
    }

    fn axis_index(&self) -> usize {
        match self.axis {
            'X' => 0,
            'Y' => 1,
            _ => 2,
        }
    }

    fn output(&self, which: &str, on: bool) -> Option<&'static str> {
        match (which, on) {
            ("spindle", true) => Some("M3 S1000"),
            ("spindle", false) => Some("M5"),
            ("coolant", true) => Some("M8"),
            ("mist", true) => Some("M7"),
            ("coolant" | "mist", false) => Some("M9"),
            _ => None,
        }
    }
}

impl Stage for GrblStage {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn prepare(&mut self) -> Result<()> {
        if let (None, Some(port)) = (&self.link, &self.port) {
            let p = serialport::new(port.as_str(), 115_200)
                .timeout(Duration::from_millis(50))
                .open()
                .map_err(|e| self.err(format!("cannot open the serial port: {e}")))?;
            self.link = Some(Box::new(p));
        }
        // Opening the port resets most boards: wait for the banner, else ask for one.
        let banner = |l: &str| l.starts_with("Grbl").then_some(());
        if self
            .wait_for("connecting", Duration::from_millis(2500), banner)
            .is_err()
        {
            self.write(&[0x18])?;
            self.wait_for("a soft reset (Ctrl-X)", self.reply_timeout, banner)
                .map_err(|_| {
                    self.err("no GRBL banner (`Grbl 1.1… ['$' for help]`): is this a GRBL controller at 115200 baud?")
                })?;
        }
        if self.homing {
            self.write(b"$H\n")?;
            self.wait_for("homing `$H`", Duration::from_secs(120), |l| (l == "ok").then_some(()))?;
        }
        self.status()?;
        self.command("G21 G90")
    }

    fn move_to(&mut self, mm: f64) -> Result<f64> {
        let line = format!("G90 G1 {}{mm:.3} F{:.0}", self.axis, self.feed_mm_min);
        self.command(&line)?;
        let deadline = Instant::now() + Duration::from_secs(600);
        loop {
            if crate::interrupted() {
                return Err(self.err("stopped by Ctrl-C during a move"));
            }
            let s = self.status()?;
            if s.state == "Idle" {
                return Ok(s.position_mm[self.axis_index()]);
            }
            if Instant::now() > deadline {
                return Err(self.err(format!("still `{}` 10 minutes after `{line}`", s.state)));
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn lights(&mut self, tube: bool, laser: bool) -> Result<()> {
        if self.tube_output == self.laser_output && tube != laser {
            return Err(self.err("the tube and the laser share one output and cannot be switched apart"));
        }
        let mut lines: Vec<&str> = Vec::new();
        lines.extend(self.output(&self.laser_output.clone(), laser));
        if self.tube_output != self.laser_output {
            lines.extend(self.output(&self.tube_output.clone(), tube));
        }
        // M9 turns coolant and mist off together: send it once.
        lines.dedup();
        for l in lines {
            self.command(l)?;
        }
        Ok(())
    }

    fn halt(&mut self) {
        if self.link.is_some() {
            let _ = self.write(b"!");
            std::thread::sleep(Duration::from_millis(100));
            // The reset's banner says the controller took it (a vanished port answers nothing).
            if self.write(&[0x18]).is_ok() {
                let banner = |l: &str| l.starts_with("Grbl").then_some(());
                let _ = self.wait_for("a soft reset (Ctrl-X)", Duration::from_millis(1000), banner);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn status_reports_parse() {
        let s = parse_status("<Idle|MPos:1.000,2.500,-3.250|FS:0,0>").unwrap();
        assert_eq!((s.state.as_str(), s.position_mm), ("Idle", [1.0, 2.5, -3.25]));
        let s = parse_status("<Run,MPos:0.000,0.000,7.125,WPos:0.000,0.000,7.125>").unwrap();
        assert_eq!(s.position_mm[2], 7.125);
        assert!(parse_status("ok").is_none());
    }
}
