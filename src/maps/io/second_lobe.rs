//! The second-lobe maps of a maps folder (issue 24 §2, [`crate::maps::SecondLobe`], written by
//! `lls fit --lobes 2`): the second specular lobe's ρ_s and α as float EXRs beside the maps,
//! listed in `maps.toml`'s `files` and `units` (`docs/maps-format.md`). ρ_s2 = 0 (and α2 = 0)
//! where one lobe explains the pixel; the pixel's reflectance is then the material maps' alone.
//!
//! | file         | channels      | content                                             |
//! |--------------|---------------|-----------------------------------------------------|
//! | `rho_s2.exr` | R, G, B (f32) | ρ_s of the second lobe, linear (0: one lobe)        |
//! | `alpha2.exr` | Y (f32)       | α of the second lobe, the model's roughness units   |

use super::exr::{read_exr_channels, write_gray_exr, write_rgb_exr};
use super::Job;
use crate::maps::{Maps, SecondLobe};
use crate::Result;
use std::collections::BTreeMap;
use std::path::Path;

const RHO_S2: &str = "rho_s2.exr";
const ALPHA2: &str = "alpha2.exr";

/// The second-lobe maps' write jobs and names (none without a second lobe).
pub(super) fn jobs<'a>(dir: &'a Path, maps: &'a Maps, files: &mut Vec<String>, jobs: &mut Vec<Job<'a>>) {
    let Some(s) = &maps.second_lobe else {
        return;
    };
    let (w, h) = (maps.width(), maps.height());
    files.extend([RHO_S2, ALPHA2].map(String::from));
    jobs.push(Box::new(move || write_rgb_exr(&dir.join(RHO_S2), w, h, &s.rho_s)));
    jobs.push(Box::new(move || write_gray_exr(&dir.join(ALPHA2), w, h, &s.alpha)));
}

/// `units` with the second-lobe maps' entries when `maps` has them.
pub(super) fn units(mut units: BTreeMap<String, String>, maps: &Maps) -> BTreeMap<String, String> {
    if maps.second_lobe.is_some() {
        units.insert(
            "rho_s2".into(),
            "rho_s of the second specular lobe, linear (0: one lobe explains the pixel)".into(),
        );
        units.insert(
            "alpha2".into(),
            "roughness of the second specular lobe, the model's units (0: one lobe)".into(),
        );
    }
    units
}

/// The second lobe's maps checked with `check` (file name, pixels) when `maps` has them.
pub(super) fn check(maps: &Maps, check: &dyn Fn(&str, usize) -> Result<()>) -> Result<()> {
    if let Some(s) = &maps.second_lobe {
        check(RHO_S2, s.rho_s.len())?;
        check(ALPHA2, s.alpha.len())?;
    }
    Ok(())
}

/// The second-lobe maps of the folder `dir` when its manifest lists them (`listed`).
pub(super) fn read(dir: &Path, w: usize, h: usize, listed: &dyn Fn(&str) -> bool) -> Result<Option<SecondLobe>> {
    if !listed(RHO_S2) {
        return Ok(None);
    }
    let c = read_exr_channels(&dir.join(RHO_S2), w, h, &["R", "G", "B"])?;
    Ok(Some(SecondLobe {
        rho_s: (0..w * h).map(|k| [c[0][k], c[1][k], c[2][k]]).collect(),
        alpha: read_exr_channels(&dir.join(ALPHA2), w, h, &["Y"])?.swap_remove(0),
    }))
}
