//! The rig's step log, `capture.log.csv` in the capture folder: one line per photograph, written
//! by `lls capture run` (`rig::log`) and read by `lls calibrate light` as the light's prior
//! (`calibrate::light::prior`). Here are what both sides share: its name and how a line splits
//! into fields (RFC 4180 quoting; written by hand: one small function, against a CSV crate for
//! the one file).

/// The step log's file name in the capture folder.
pub const STEP_LOG: &str = "capture.log.csv";

/// The fields of one CSV line, unquoted (a doubled quote inside quotes is one quote).
pub fn split_csv(line: &str) -> Vec<String> {
    let (mut out, mut cur, mut quoted, mut chars) = (Vec::new(), String::new(), false, line.chars().peekable());
    while let Some(c) = chars.next() {
        match (c, quoted) {
            ('"', true) if chars.peek() == Some(&'"') => {
                cur.push('"');
                chars.next();
            }
            ('"', _) => quoted = !quoted,
            (',', false) => out.push(std::mem::take(&mut cur)),
            _ => cur.push(c),
        }
    }
    out.push(cur);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quoted_fields_keep_their_commas_and_quotes() {
        assert_eq!(
            split_csv("a,\"b, c\",\"say \"\"hi\"\"\","),
            vec!["a", "b, c", "say \"hi\"", ""]
        );
        assert_eq!(split_csv(""), vec![""]);
    }
}
