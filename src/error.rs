//! Typed errors of the library. Each carries the file, frame, field or pixel it is about, so the
//! CLI can tell the user exactly what to fix (brief: "a clear error naming the file, the frame or
//! the field, and what was expected").

use std::path::PathBuf;

/// Result alias for the library.
pub type Result<T, E = LlsError> = std::result::Result<T, E>;

/// What went wrong, split by whose fault it is (caller, input file, output, I/O).
#[derive(Debug, thiserror::Error)]
pub enum LlsError {
    /// A manifest field is missing, malformed, out of range or in the wrong unit.
    #[error("{file}: field `{field}`: {problem}")]
    Manifest {
        /// The manifest file.
        file: PathBuf,
        /// The field, as written in the file (`light.height_mm`, `pass[0].beta_deg`).
        field: String,
        /// What is wrong and what was expected.
        problem: String,
    },
    /// The manifest is not valid TOML / does not match the schema.
    #[error("{file}: cannot parse manifest: {message}")]
    ManifestSyntax {
        /// The manifest file.
        file: PathBuf,
        /// The TOML parser's message (line, column, what it expected).
        message: String,
    },
    /// A frame file is missing, unreadable or has the wrong size.
    #[error("{file}: frame {frame} of pass `{pass}`: {problem}")]
    Frame {
        /// The frame's file.
        file: PathBuf,
        /// The name of the pass the frame belongs to.
        pass: String,
        /// Index of the frame in its pass, from 0.
        frame: usize,
        /// What is wrong and what was expected.
        problem: String,
    },
    /// An image (not a capture frame) could not be read or decoded.
    #[error("{file}: {problem}")]
    Image {
        /// The image file.
        file: PathBuf,
        /// What is wrong (the decoder's message, a size, a format).
        problem: String,
    },
    /// A calibration photograph or bracket cannot be used (no board found and why, a bracket
    /// without exposure times, …).
    #[error("{file}: {problem}")]
    Calibration {
        /// The photograph, bracket or log that cannot be used.
        file: PathBuf,
        /// Why, and what was expected.
        problem: String,
    },
    /// A maps folder is incomplete or inconsistent.
    #[error("{file}: {problem}")]
    Maps {
        /// The file of the maps folder (or the folder itself).
        file: PathBuf,
        /// What is missing or inconsistent.
        problem: String,
    },
    /// The output already exists and `--force` was not given.
    #[error("{path} already exists (use --force to replace what lls wrote there)")]
    OutputExists {
        /// The output that exists.
        path: PathBuf,
    },
    /// The output exists but lls did not write it, so not even `--force` replaces it.
    #[error(
        "{path} exists and was not written by lls (no {marker} marker; it holds {holds}): not even --force replaces it; remove it yourself or choose another output"
    )]
    NotOurs {
        /// The output that exists.
        path: PathBuf,
        /// The name of the marker file lls leaves in what it writes.
        marker: &'static str,
        /// A short description of what the path holds now.
        holds: String,
    },
    /// An output would be, contain or lie inside one of the command's inputs.
    #[error("output {output} would {relation} the input {input}: choose an output outside the command's inputs")]
    OutputOverlapsInput {
        /// The output path.
        output: PathBuf,
        /// The input it overlaps.
        input: PathBuf,
        /// How they overlap: `be`, `contain` or `lie inside` (the verb of the message).
        relation: &'static str,
    },
    /// Invalid settings given by the caller (CLI flags or API arguments).
    #[error("invalid setting `{setting}`: {problem}")]
    Setting {
        /// The setting, named as the user gave it (a flag without its dashes, or a field).
        setting: String,
        /// What is wrong and what was expected.
        problem: String,
    },
    /// A device of the rig (stage, camera) failed or was stopped; `lls capture run --resume`
    /// continues where it stopped.
    #[error("{device}: {problem}")]
    Rig {
        /// The device or step that failed (`grbl`, `gphoto2`, `terminal`, …).
        device: String,
        /// What it reported, or why it was stopped.
        problem: String,
    },
    /// The work was interrupted (Ctrl-C); nothing was written.
    #[error("interrupted; no output was written")]
    Interrupted,
    /// An I/O error on a path.
    /// (The OS error is part of the message and deliberately not a `source`, so a report of
    /// the error chain does not print it twice.)
    #[error("{path}: {error}")]
    Io {
        /// The path the operation was on.
        path: PathBuf,
        /// The operating system's error.
        error: std::io::Error,
    },
}

impl LlsError {
    /// Shorthand for a manifest field error.
    pub fn manifest(file: impl Into<PathBuf>, field: impl Into<String>, problem: impl Into<String>) -> Self {
        LlsError::Manifest {
            file: file.into(),
            field: field.into(),
            problem: problem.into(),
        }
    }
    /// Shorthand for a settings error.
    pub fn setting(setting: impl Into<String>, problem: impl Into<String>) -> Self {
        LlsError::Setting {
            setting: setting.into(),
            problem: problem.into(),
        }
    }
    /// Shorthand for a rig device's error.
    pub fn rig(device: impl Into<String>, problem: impl Into<String>) -> Self {
        LlsError::Rig {
            device: device.into(),
            problem: problem.into(),
        }
    }
    /// Shorthand for an I/O error on a path.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        LlsError::Io {
            path: path.into(),
            error: source,
        }
    }
}
