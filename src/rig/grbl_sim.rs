//! A faithful GRBL 1.1 simulator, for the tests and for `--stage grbl-sim` (a rig demo without
//! a controller). It speaks the real protocol on the controller's end of a byte stream (one end
//! of a pseudo-terminal pair): the banner on start and after Ctrl-X, `ok` / `error:n` per line,
//! `<Idle|MPos:…|FS:…>` / `<Run|…>` / `<Hold:0|…>` / `<Alarm|…>` for `?`, `!` and `~`, `$H`
//! homing, `$X` unlock, G90/G91/G21, G0/G1 with F (error:22 without a feed rate), M3/M5/M7/M8/M9;
//! in alarm every G-code line is refused with `error:9`. Moves run in simulated time at the feed
//! rate (scaled by `time_scale`). Faults are injected at the n-th move (counting from 1): its
//! `ok` lost, `ALARM:1` half-way through it, or the port closed. With a journal
//! (`GrblSimSettings::journal`; `--stage grbl-sim` takes it from `LLS_GRBL_SIM_JOURNAL`) each
//! real-time command it obeys (`!`, `~`, Ctrl-X) is appended there with the state it met, so a
//! test can see the stage halted while it moved.

use std::io::{Read, Write};
use std::time::{Duration, Instant};

/// A fault to inject.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fault {
    /// The move is made but its `ok` never sent.
    LostOk {
        /// The move (counted from 1) whose `ok` is lost.
        at_move: usize,
    },
    /// A hard limit (`ALARM:1`) half-way through the move.
    Alarm {
        /// The move (counted from 1) that triggers the alarm.
        at_move: usize,
    },
    /// The controller's end of the port closes when the move arrives.
    Vanish {
        /// The move (counted from 1) at which the port closes.
        at_move: usize,
    },
}

impl Fault {
    /// Parses `lost-ok@N`, `alarm@N`, `vanish@N`.
    pub fn parse(s: &str) -> Option<Fault> {
        let (kind, n) = s.split_once('@')?;
        let at_move = n.parse().ok()?;
        match kind {
            "lost-ok" => Some(Fault::LostOk { at_move }),
            "alarm" => Some(Fault::Alarm { at_move }),
            "vanish" => Some(Fault::Vanish { at_move }),
            _ => None,
        }
    }
}

/// How the simulated controller behaves.
#[derive(Clone, Debug)]
pub struct GrblSimSettings {
    /// Simulated time runs this many times faster than real time.
    pub time_scale: f64,
    /// The fault to inject, if any.
    pub fault: Option<Fault>,
    /// A file to append each real-time command to, with the state it met (`! Run Z=3.250`).
    pub journal: Option<std::path::PathBuf>,
}

impl Default for GrblSimSettings {
    fn default() -> Self {
        Self {
            time_scale: 50.0,
            fault: None,
            journal: None,
        }
    }
}

/// Appends `what` and the controller's state to the journal, if any.
fn journal(g: &Grbl, what: &str) {
    if let Some(path) = &g.s.journal {
        let line = format!("{what} {} Z={:.3}\n", g.state(), g.pos[2]);
        let file = std::fs::OpenOptions::new().create(true).append(true).open(path);
        let _ = file.and_then(|mut f| f.write_all(line.as_bytes()));
    }
}

const BANNER: &[u8] = b"\r\nGrbl 1.1h ['$' for help]\r\n";

struct Motion {
    from: [f64; 3],
    to: [f64; 3],
    start: Instant,
    duration: Duration,
    /// Alarm when this fraction of the move is done.
    alarm_at: Option<f64>,
}

struct Grbl {
    pos: [f64; 3],
    motion: Option<Motion>,
    hold: Option<Instant>,
    alarm: bool,
    absolute: bool,
    feed: Option<f64>,
    moves: usize,
    s: GrblSimSettings,
}

/// Runs the simulator on `link` until the other end closes (or a `Vanish` fault).
pub fn serve(mut link: impl Read + Write, s: GrblSimSettings) {
    let mut g = Grbl {
        pos: [0.0; 3],
        motion: None,
        hold: None,
        alarm: false,
        absolute: true,
        feed: None,
        moves: 0,
        s,
    };
    let _ = link.write_all(BANNER);
    let mut line = Vec::new();
    let mut chunk = [0u8; 256];
    loop {
        let mut out = g.advance();
        let n = match link.read(&mut chunk) {
            Ok(0) => return,
            Ok(n) => n,
            Err(e) if matches!(e.kind(), std::io::ErrorKind::TimedOut | std::io::ErrorKind::WouldBlock) => 0,
            Err(_) => return,
        };
        for &b in &chunk[..n] {
            match b {
                b'?' => out.push_str(&g.report()),
                b'!' => {
                    journal(&g, "!");
                    g.feed_hold();
                }
                b'~' => {
                    journal(&g, "~");
                    g.resume();
                }
                0x18 => {
                    journal(&g, "ctrl-x");
                    g.reset();
                    line.clear();
                    out.push_str(std::str::from_utf8(BANNER).unwrap());
                }
                b'\n' => {
                    let text = String::from_utf8_lossy(&line).trim().to_uppercase();
                    line.clear();
                    match g.line(&text) {
                        Reply::Send(r) => out.push_str(&r),
                        Reply::Silent => {}
                        Reply::Vanish => return,
                    }
                }
                b'\r' => {}
                _ => line.push(b),
            }
        }
        if !out.is_empty() && link.write_all(out.as_bytes()).and_then(|_| link.flush()).is_err() {
            return;
        }
    }
}

enum Reply {
    Send(String),
    Silent,
    Vanish,
}

impl Grbl {
    fn elapsed_fraction(&self, m: &Motion) -> f64 {
        let now = self.hold.unwrap_or_else(Instant::now);
        let t = now.saturating_duration_since(m.start).as_secs_f64() * self.s.time_scale;
        (t / m.duration.as_secs_f64().max(1e-9)).min(1.0)
    }

    fn at(&self, m: &Motion, f: f64) -> [f64; 3] {
        std::array::from_fn(|k| m.from[k] + (m.to[k] - m.from[k]) * f)
    }

    /// Moves the simulated time on; returns any unasked message (`ALARM:1`).
    fn advance(&mut self) -> String {
        let Some(m) = &self.motion else { return String::new() };
        let f = self.elapsed_fraction(m);
        if let Some(a) = m.alarm_at.filter(|&a| f >= a) {
            self.pos = self.at(m, a);
            self.motion = None;
            self.alarm = true;
            return "ALARM:1\r\n".into();
        }
        self.pos = self.at(m, f);
        if f >= 1.0 {
            self.motion = None;
        }
        String::new()
    }

    fn state(&self) -> &'static str {
        match (self.alarm, self.hold.is_some(), self.motion.is_some()) {
            (true, _, _) => "Alarm",
            (_, true, _) => "Hold:0",
            (_, _, true) => "Run",
            _ => "Idle",
        }
    }

    fn report(&self) -> String {
        let p = self.pos;
        let feed = if self.motion.is_some() {
            self.feed.unwrap_or(0.0)
        } else {
            0.0
        };
        format!(
            "<{}|MPos:{:.3},{:.3},{:.3}|FS:{feed:.0},0>\r\n",
            self.state(),
            p[0],
            p[1],
            p[2]
        )
    }

    fn feed_hold(&mut self) {
        if self.motion.is_some() && self.hold.is_none() {
            self.hold = Some(Instant::now());
        }
    }

    fn resume(&mut self) {
        if let (Some(h), Some(m)) = (self.hold.take(), self.motion.as_mut()) {
            m.start += h.elapsed();
        }
    }

    fn reset(&mut self) {
        if self.motion.take().is_some() && self.hold.is_none() {
            self.alarm = true; // ALARM:3, reset while in motion
        }
        self.hold = None;
        self.feed = None;
        self.absolute = true;
    }

    fn line(&mut self, text: &str) -> Reply {
        let ok = |r: &str| Reply::Send(format!("{r}\r\n"));
        match text {
            "" => return ok("ok"),
            "$H" => {
                self.pos = [0.0; 3];
                self.alarm = false;
                self.motion = None;
                return ok("ok");
            }
            "$X" => {
                self.alarm = false;
                return Reply::Send("[MSG:Caution: Unlocked]\r\nok\r\n".into());
            }
            t if t.starts_with('$') => return ok("ok"),
            _ => {}
        }
        if self.alarm {
            return ok("error:9");
        }
        match self.gcode(text) {
            Ok(None) => ok("ok"),
            Ok(Some(r)) => r,
            Err(code) => ok(&format!("error:{code}")),
        }
    }

    /// Runs one block; `Ok(Some(reply))` where a fault changes the reply.
    fn gcode(&mut self, text: &str) -> Result<Option<Reply>, u32> {
        let mut target: [Option<f64>; 3] = [None; 3];
        for (letter, value) in text.split_whitespace().flat_map(split_words) {
            let v: f64 = value.parse().map_err(|_| 2u32)?;
            match letter {
                'G' if v == 90.0 => self.absolute = true,
                'G' if v == 91.0 => self.absolute = false,
                'G' if [0.0, 1.0, 21.0].contains(&v) => {}
                'M' if [3.0, 5.0, 7.0, 8.0, 9.0].contains(&v) => {}
                'F' => self.feed = Some(v),
                'S' => {}
                'X' => target[0] = Some(v),
                'Y' => target[1] = Some(v),
                'Z' => target[2] = Some(v),
                'G' | 'M' => return Err(20),
                _ => return Err(1),
            }
        }
        if target.iter().all(Option::is_none) {
            return Ok(None);
        }
        let feed = self.feed.ok_or(22u32)?;
        self.advance();
        let from = self.pos;
        let to: [f64; 3] = std::array::from_fn(|k| match target[k] {
            Some(v) if self.absolute => v,
            Some(v) => from[k] + v,
            None => from[k],
        });
        let dist = (0..3).map(|k| (to[k] - from[k]).powi(2)).sum::<f64>().sqrt();
        self.moves += 1;
        let fault = self.s.fault.filter(|f| {
            matches!(*f, Fault::LostOk { at_move } | Fault::Alarm { at_move } | Fault::Vanish { at_move } if at_move == self.moves)
        });
        if let Some(Fault::Vanish { .. }) = fault {
            return Ok(Some(Reply::Vanish));
        }
        self.motion = Some(Motion {
            from,
            to,
            start: Instant::now(),
            duration: Duration::from_secs_f64(dist / (feed / 60.0)),
            alarm_at: matches!(fault, Some(Fault::Alarm { .. })).then_some(0.5),
        });
        Ok(matches!(fault, Some(Fault::LostOk { .. })).then_some(Reply::Silent))
    }
}

/// `G90G1Z5` → (G, 90), (G, 1), (Z, 5).
fn split_words(token: &str) -> Vec<(char, String)> {
    let mut out: Vec<(char, String)> = Vec::new();
    for c in token.chars() {
        if c.is_ascii_alphabetic() {
            out.push((c, String::new()));
        } else if let Some(last) = out.last_mut() {
            last.1.push(c);
        }
    }
    out
}

/// Starts a simulator on a new pseudo-terminal pair; returns the host's end (raw mode) and
/// the simulator's thread.
pub fn spawn(s: GrblSimSettings) -> crate::Result<(serialport::TTYPort, std::thread::JoinHandle<()>)> {
    use serialport::SerialPort;
    let err =
        |e: serialport::Error| crate::LlsError::rig("grbl-sim", format!("cannot open a pseudo-terminal pair: {e}"));
    let (mut controller, mut host) = serialport::TTYPort::pair().map_err(err)?;
    controller.set_timeout(Duration::from_millis(5)).map_err(err)?;
    host.set_timeout(Duration::from_millis(50)).map_err(err)?;
    let thread = std::thread::spawn(move || serve(controller, s));
    Ok((host, thread))
}
