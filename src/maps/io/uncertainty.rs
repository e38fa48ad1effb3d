//! The uncertainty maps of a maps folder (issue 24 §2, [`crate::maps::Uncertainty`]): 1σ of
//! the fitted values as float EXRs beside the maps, listed in `maps.toml`'s `files` and
//! `units` (`docs/maps-format.md`). NaN where a pixel has no uncertainty (not refined).
//!
//! | file                   | channels      | content                                  |
//! |------------------------|---------------|------------------------------------------|
//! | `sigma_rho_d.exr`      | R, G, B (f32) | 1σ of ρ_d                                |
//! | `sigma_rho_s.exr`      | R, G, B (f32) | 1σ of ρ_s (NaN: diffuse only)            |
//! | `sigma_alpha.exr`      | Y (f32)       | 1σ of α (NaN: diffuse only)              |
//! | `sigma_normal_deg.exr` | Y (f32)       | optional: 1σ of the normal's angle, deg  |

use super::exr::{read_exr_channels, write_gray_exr, write_rgb_exr};
use super::Job;
use crate::maps::{Maps, Uncertainty};
use crate::Result;
use std::collections::BTreeMap;
use std::path::Path;

const RHO_D: &str = "sigma_rho_d.exr";
const RHO_S: &str = "sigma_rho_s.exr";
const ALPHA: &str = "sigma_alpha.exr";
const NORMAL: &str = "sigma_normal_deg.exr";

/// The uncertainty maps' write jobs and names (none without uncertainties).
pub(super) fn jobs<'a>(dir: &'a Path, maps: &'a Maps, files: &mut Vec<String>, jobs: &mut Vec<Job<'a>>) {
    let Some(u) = &maps.uncertainty else {
        return;
    };
    let (w, h) = (maps.width(), maps.height());
    files.extend([RHO_D, RHO_S, ALPHA].map(String::from));
    jobs.push(Box::new(move || write_rgb_exr(&dir.join(RHO_D), w, h, &u.rho_d)));
    jobs.push(Box::new(move || write_rgb_exr(&dir.join(RHO_S), w, h, &u.rho_s)));
    jobs.push(Box::new(move || write_gray_exr(&dir.join(ALPHA), w, h, &u.alpha)));
    if let Some(n) = &u.normal_deg {
        files.push(NORMAL.into());
        jobs.push(Box::new(move || write_gray_exr(&dir.join(NORMAL), w, h, n)));
    }
}

/// `units` with the uncertainty maps' entries when `maps` has them.
pub(super) fn units(mut units: BTreeMap<String, String>, maps: &Maps) -> BTreeMap<String, String> {
    if let Some(u) = &maps.uncertainty {
        let mut add = |k: &str, v: &str| units.insert(k.to_string(), v.to_string());
        add(
            "sigma_rho_d",
            "1-sigma uncertainty of rho_d, unitless (NaN: not estimated)",
        );
        add(
            "sigma_rho_s",
            "1-sigma uncertainty of rho_s, unitless (NaN: not estimated)",
        );
        add(
            "sigma_alpha",
            "1-sigma uncertainty of alpha, the model's roughness units (NaN: not estimated)",
        );
        if u.normal_deg.is_some() {
            add(
                "sigma_normal_deg",
                "1-sigma uncertainty of the normal's direction, degrees",
            );
        }
    }
    units
}

/// The uncertainty maps of the folder `dir` when its manifest lists them (`listed`).
pub(super) fn read(dir: &Path, w: usize, h: usize, listed: &dyn Fn(&str) -> bool) -> Result<Option<Uncertainty>> {
    if !listed(RHO_D) {
        return Ok(None);
    }
    let rgb = |name: &str| -> Result<Vec<[f32; 3]>> {
        let c = read_exr_channels(&dir.join(name), w, h, &["R", "G", "B"])?;
        Ok((0..w * h).map(|k| [c[0][k], c[1][k], c[2][k]]).collect())
    };
    let gray =
        |name: &str| -> Result<Vec<f32>> { Ok(read_exr_channels(&dir.join(name), w, h, &["Y"])?.swap_remove(0)) };
    Ok(Some(Uncertainty {
        rho_d: rgb(RHO_D)?,
        rho_s: rgb(RHO_S)?,
        alpha: gray(ALPHA)?,
        normal_deg: listed(NORMAL).then(|| gray(NORMAL)).transpose()?,
    }))
}
