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
        file: PathBuf,
        field: String,
        problem: String,
    },
    /// The manifest is not valid TOML / does not match the schema.
    #[error("{file}: cannot parse manifest: {message}")]
    ManifestSyntax { file: PathBuf, message: String },
    /// A frame file is missing, unreadable or has the wrong size.
    #[error("{file}: frame {frame} of pass `{pass}`: {problem}")]
    Frame {
        file: PathBuf,
        pass: String,
        frame: usize,
        problem: String,
    },
    /// An image (not a capture frame) could not be read or decoded.
    #[error("{file}: {problem}")]
    Image { file: PathBuf, problem: String },
    /// A calibration photograph or bracket cannot be used (no board found and why, a bracket
    /// without exposure times, …).
    #[error("{file}: {problem}")]
    Calibration { file: PathBuf, problem: String },
    /// A maps folder is incomplete or inconsistent.
    #[error("{file}: {problem}")]
    Maps { file: PathBuf, problem: String },
    /// The output already exists and `--force` was not given.
    #[error("{path} already exists (use --force to replace what lls wrote there)")]
    OutputExists { path: PathBuf },
    /// The output exists but lls did not write it, so not even `--force` replaces it.
    #[error(
        "{path} exists and was not written by lls (no {marker} marker; it holds {holds}): not even --force replaces it; remove it yourself or choose another output"
    )]
    NotOurs {
        path: PathBuf,
        marker: &'static str,
        holds: String,
    },
    /// An output would be, contain or lie inside one of the command's inputs.
    #[error("output {output} would {relation} the input {input}: choose an output outside the command's inputs")]
    OutputOverlapsInput {
        output: PathBuf,
        input: PathBuf,
        relation: &'static str,
    },
    /// Invalid settings given by the caller (CLI flags or API arguments).
    #[error("invalid setting `{setting}`: {problem}")]
    Setting { setting: String, problem: String },
    /// A device of the rig (stage, camera) failed or was stopped; `lls capture run --resume`
    /// continues where it stopped.
    #[error("{device}: {problem}")]
    Rig { device: String, problem: String },
    /// The work was interrupted (Ctrl-C); nothing was written.
    #[error("interrupted; no output was written")]
    Interrupted,
    /// An I/O error on a path.
    /// (The OS error is part of the message and deliberately not a `source`, so a report of
    /// the error chain does not print it twice.)
    #[error("{path}: {error}")]
    Io { path: PathBuf, error: std::io::Error },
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
