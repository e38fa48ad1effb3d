//! GRBL 1.1's `error:n` and `ALARM:n` codes and what they mean (from GRBL's own
//! `doc/csv/error_codes_en_US.csv` and `alarm_codes_en_US.csv`), so a stop names the cause.

/// The meaning of `error:n`.
pub fn error_meaning(n: u32) -> &'static str {
    match n {
        1 => "G-code words consist of a letter and a value; the letter was not found",
        2 => "a numeric value is missing or not valid",
        3 => "a `$` system command was not recognised or is not supported",
        4 => "a negative value was given for an expected positive value",
        5 => "the homing cycle is not enabled in the settings ($22)",
        6 => "the minimum step pulse time must be greater than 3 µs",
        7 => "EEPROM read failed; settings reset to their defaults",
        8 => "a `$` command cannot be used unless GRBL is idle",
        9 => "G-code is locked out during an alarm or a jog (home with $H or unlock with $X)",
        10 => "soft limits cannot be enabled without homing",
        11 => "the line is longer than GRBL accepts",
        12 => "a `$` setting exceeds the maximum step rate",
        13 => "the safety door was opened",
        14 => "build info or startup line too long for the EEPROM",
        15 => "the jog target exceeds the machine's travel",
        16 => "a jog command has no `=` or holds prohibited G-code",
        17 => "laser mode needs a PWM output",
        20 => "unsupported or invalid G-code command",
        21 => "more than one G-code command of the same modal group in a block",
        22 => "the feed rate has not been set",
        23 => "a G-code command needs an integer value",
        24 => "two G-code commands in the block both need axis words",
        25 => "a G-code word was repeated in the block",
        26 => "a G-code command needs axis words and none were given",
        27 => "line number out of range",
        28 => "a G-code command is missing a P or L value",
        29 => "unsupported work coordinate system",
        30 => "G53 needs G0 or G1 motion mode",
        31 => "unused axis words with G80 motion mode",
        32 => "an arc has no axis words in the selected plane",
        33 => "the motion command has an invalid target",
        34 => "arc radius error",
        35 => "G41/G42 cutter compensation needs axis words",
        36 => "unused G-code words left in the block",
        37 => "tool length offset not on the configured axis",
        38 => "tool number greater than the maximum",
        _ => "unknown error code",
    }
}

/// The meaning of `ALARM:n`.
pub fn alarm_meaning(n: u32) -> &'static str {
    match n {
        1 => "hard limit triggered; the machine position is likely lost (re-homing is highly recommended)",
        2 => "the motion target exceeds the machine's travel (soft limit); position retained",
        3 => "reset while in motion; position may be lost (re-homing is highly recommended)",
        4 => "probe fail: the probe is not in the expected initial state",
        5 => "probe fail: the probe did not contact the workpiece",
        6 => "homing fail: reset during the homing cycle",
        7 => "homing fail: the safety door was opened during homing",
        8 => "homing fail: could not clear the limit switch when pulling off",
        9 => "homing fail: could not find the limit switch within the search distance",
        10 => "homing fail: could not find the second limit switch (dual axis)",
        _ => "unknown alarm code",
    }
}

/// `error:n` or `ALARM:n` in a reply line, explained; `None` for any other line.
pub fn explain(line: &str) -> Option<String> {
    let code = |s: &str| s.trim().parse::<u32>().ok();
    if let Some(n) = line.strip_prefix("error:").and_then(code) {
        return Some(format!("`{line}`: {}", error_meaning(n)));
    }
    if let Some(n) = line.strip_prefix("ALARM:").and_then(code) {
        return Some(format!("`{line}`: {}", alarm_meaning(n)));
    }
    None
}

#[cfg(test)]
mod tests {
    #[test]
    fn codes_are_explained() {
        assert!(super::explain("ALARM:1").unwrap().contains("hard limit"));
        assert!(super::explain("error:9").unwrap().contains("locked out"));
        assert!(super::explain("ok").is_none());
    }
}
