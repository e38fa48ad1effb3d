//! Limits on the sizes and counts a capture may declare, checked before anything is allocated
//! or written (issue 19: a manifest's numbers decide how much memory and time a fit takes, so
//! they are bounded before they are used). Each limit is documented in `docs/reliability.md`.
//!
//! The limits are far above any real rig (the paper's camera is 3072×2048, a pass a few hundred
//! frames) and far below what would exhaust a workstation before the first frame is compared
//! with the manifest.

/// Largest image side, pixels (the JPEG decoder's own limit is the same).
pub const MAX_CAMERA_SIDE_PX: u32 = 65_536;
/// Largest image, pixels (1 Gpixel; the fit keeps a few hundred bytes per pixel).
pub const MAX_CAMERA_PIXELS: u64 = 1 << 30;
/// Most frames in one pass (the paper's passes have a few hundred).
pub const MAX_FRAMES_PER_PASS: usize = 100_000;
/// Fewest frames in one pass (a lobe needs frames on both sides of its peak).
pub const MIN_FRAMES_PER_PASS: usize = 3;
/// Most passes in one capture.
pub const MAX_PASSES: usize = 64;
/// Most pixel × frame samples over all passes of a capture (4·10¹²: 1 Gpixel × 4000 frames, or
/// the paper's 6 Mpixel × 700 000 frames): more is days of work, almost certainly a typo.
pub const MAX_PIXEL_FRAMES: u64 = 4_000_000_000_000;
/// Longest file name in a manifest (bytes; common file systems allow 255 per component).
pub const MAX_PATH_BYTES: usize = 4096;
/// Largest curve file of `camera.response.kind = "table"`, bytes.
pub const MAX_RESPONSE_FILE_BYTES: u64 = 16 << 20;
/// Largest manifest, bytes.
pub const MAX_MANIFEST_BYTES: u64 = 64 << 20;
/// Most pixel × frame samples `lls simulate` renders (over all passes; the benchmark's
/// 3072×2048 × 2 × 400 is 5·10⁹).
pub const MAX_SIMULATED_PIXEL_FRAMES: u64 = 50_000_000_000;
