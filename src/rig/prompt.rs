//! Prompts for the steps a person must do (place the checkerboard, rotate the tube mount, …).
//! With `--yes`, or when standard input is not a terminal, each prompt is printed and answered
//! by its default (go on), so a virtual capture runs unattended.

use crate::{LlsError, Result};
use std::io::{BufRead, IsTerminal, Write};

/// How prompts are answered.
#[derive(Clone, Copy, Debug)]
pub struct Prompter {
    /// Answer every prompt by its default.
    pub assume_yes: bool,
}

impl Prompter {
    /// Prompts answered by the person at the terminal unless `assume_yes` or stdin is not one.
    pub fn new(assume_yes: bool) -> Self {
        Self {
            assume_yes: assume_yes || !std::io::stdin().is_terminal(),
        }
    }

    /// Shows `what` and waits for Enter (or `q` to stop); returns an error when the person stops.
    pub fn ask(&self, what: &str) -> Result<()> {
        if self.assume_yes {
            println!("» {what} [go on: answered by default]");
            return Ok(());
        }
        print!("» {what}\n  Press Enter when done (q to stop): ");
        let _ = std::io::stdout().flush();
        let mut line = String::new();
        std::io::stdin()
            .lock()
            .read_line(&mut line)
            .map_err(|e| LlsError::rig("terminal", e.to_string()))?;
        if crate::interrupted() || line.trim().eq_ignore_ascii_case("q") || line.is_empty() {
            return Err(LlsError::rig(
                "capture",
                "stopped at the person's request; `lls capture run --resume` continues here",
            ));
        }
        Ok(())
    }
}
