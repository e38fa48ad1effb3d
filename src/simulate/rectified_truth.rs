//! The truth of a target rendered directly in a rectified frame ([`crate::maps::Rectified`]):
//! what `lls rectify` should recover, without going through the camera. Each texel holds the
//! target at its centre (x, z): the material there (the light box's gel off the object),
//! heights from [`Target::height_mm`], normals from [`height_normal`] and ρ_trans from
//! [`Target::translucency`]; no footprint integration (as the camera-frame truth).

use super::target::{height_normal, Target, GEL};
use crate::capture::Camera;
use crate::maps::{Maps, MaterialMaps, Rectified};

/// The true maps of `target` on the `width`×`height` grid `r` and each texel's material id
/// (`u16::MAX`: off the object). `camera` is recorded as the maps' capture camera; `translucent`
/// adds the ρ_trans map (a capture with the §8 backlight). Heights and normals are present when
/// the target has relief.
pub fn rectified_truth(
    target: &dyn Target,
    r: &Rectified,
    (width, height): (usize, usize),
    camera: &Camera,
    translucent: bool,
) -> (Maps, Vec<u16>) {
    let n = width * height;
    let centre = |k: usize| r.texel_centre_xz_mm(k % width, k / width);
    let mut material = MaterialMaps::new(width, height);
    let mut ids = Vec::with_capacity(n);
    for k in 0..n {
        let (x, z) = centre(k);
        let m = target.material_at(x, z).unwrap_or(GEL);
        material.rho_d[k] = m.rho_d.map(|v| v as f32);
        material.rho_s[k] = m.rho_s.map(|v| v as f32);
        material.alpha[k] = m.alpha as f32;
        ids.push(target.material_id(x, z).map_or(u16::MAX, |i| i as u16));
    }
    let relief = target.max_height_mm() > 0.0;
    let mut maps = Maps::new(
        material,
        camera.clone(),
        format!("ground truth of simulated `{}`, rectified", target.name()),
    );
    maps.displacement_mm = relief.then(|| {
        (0..n)
            .map(|k| {
                let (x, z) = centre(k);
                target.height_mm(x, z) as f32
            })
            .collect()
    });
    maps.normal = relief.then(|| {
        (0..n)
            .map(|k| {
                let (x, z) = centre(k);
                let v = height_normal(target, x, z);
                [v.x as f32, v.y as f32, v.z as f32]
            })
            .collect()
    });
    maps.translucency = translucent.then(|| {
        (0..n)
            .map(|k| {
                let (x, z) = centre(k);
                target.translucency(x, z).map(|v| v as f32)
            })
            .collect()
    });
    maps.rectified = Some(*r);
    (maps, ids)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::Intrinsics;
    use crate::simulate::target::card;
    use crate::simulate::{Manuscript, TestCard};

    #[test]
    fn texels_hold_the_target_at_their_centres() {
        let r = Rectified {
            mm_per_px: 1.0,
            x0_mm: -40.0,
            z0_mm: -64.0,
        };
        let cam = Camera::tilted(Intrinsics::centred(16, 12, 100.0), crate::Vec3::zeros(), 600.0, 55.0);
        let (m, ids) = rectified_truth(&TestCard::default(), &r, (80, 128), &cam, false);
        // Texel (9, 30) is centred at (−30.5, −33.5): the red decal.
        assert_eq!(ids[30 * 80 + 9], card::RED as u16);
        assert_eq!(m.material.rho_d[30 * 80 + 9], [0.55, 0.07, 0.06]);
        assert!(m.displacement_mm.is_none() && m.rectified == Some(r));
        let (ms, _) = rectified_truth(&Manuscript::default(), &r, (80, 128), &cam, true);
        let d = ms.displacement_mm.unwrap();
        assert!(d[64 * 80 + 40] > 2.0, "the page bulges in the middle");
        assert!(ms.normal.is_some() && ms.translucency.is_some());
    }
}
