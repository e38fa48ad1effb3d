//! A process-wide memo of rendered tables (§6.1's anchor tables, §7.2's perturbed tables).
//!
//! Rendering is the whole cost of the tables (eq. 1 integrated over the tube at every anchor,
//! τ entry and α entry), and it depends only on its inputs: the camera, the rig, the pass, the
//! heights and the settings. A process that fits the same geometry more than once — a
//! comparison of models sharing a model, the live fit's previews, a fit in bands or tiles next to
//! the whole fit, the test suite's many fits of one capture — renders it once. The key is the
//! inputs' `Debug` text (every field, floats in their shortest round-trip form, so two keys are
//! equal exactly when the inputs are bit for bit equal); a hit returns the stored
//! tables (shared; the small perturbed ones copied), which are deterministic, so the fit is bit
//! for bit what rendering would give.
//!
//! Bounded: at most [`MAX_BYTES`] of tables are kept, the least recently used dropped first.
//! `LLS_TABLE_CACHE=0` in the environment turns the memo off (every table rendered anew: what
//! timing the rendering itself wants).
//! Written by hand: a few lines over a `Mutex<Vec<_>>`; no crate is needed for an LRU this small.

use super::normal::NormalTables;
use super::{TableSet, TableSettings};
use crate::capture::{Camera, LightRig, Pass};
use std::sync::{Arc, Mutex};

/// The most bytes of tables the memo keeps (a two-height 3 × 3 anchor set of the default
/// tables is ≈ 14 MB).
pub const MAX_BYTES: usize = 64 << 20;

/// One kind of stored tables.
struct Memo<T> {
    /// (key, tables, bytes), most recently used last.
    entries: Mutex<Vec<(String, Arc<T>, usize)>>,
}

impl<T> Memo<T> {
    const fn new() -> Self {
        Self {
            entries: Mutex::new(Vec::new()),
        }
    }

    /// The tables stored under `key`, else `render`'s (stored when it gives some).
    fn get_or_render(
        &self,
        key: String,
        bytes: impl Fn(&T) -> usize,
        render: impl FnOnce() -> Option<T>,
    ) -> Option<Arc<T>> {
        if std::env::var_os("LLS_TABLE_CACHE").is_some_and(|v| v == "0") {
            return render().map(Arc::new);
        }
        if let Some(t) = self.find(&key) {
            return Some(t);
        }
        let t = Arc::new(render()?);
        let n = bytes(&t);
        let mut e = self.entries.lock().unwrap_or_else(|p| p.into_inner());
        if !e.iter().any(|(k, _, _)| *k == key) {
            e.push((key, t.clone(), n));
        }
        while e.iter().map(|x| x.2).sum::<usize>() > MAX_BYTES && !e.is_empty() {
            e.remove(0);
        }
        Some(t)
    }

    /// The tables under `key`, marked most recently used.
    fn find(&self, key: &str) -> Option<Arc<T>> {
        let mut e = self.entries.lock().unwrap_or_else(|p| p.into_inner());
        let i = e.iter().position(|(k, _, _)| k == key)?;
        let hit = e.remove(i);
        let t = hit.1.clone();
        e.push(hit);
        Some(t)
    }

    fn len(&self) -> usize {
        self.entries.lock().map(|v| v.len()).unwrap_or(0)
    }

    fn clear(&self) {
        self.entries.lock().unwrap_or_else(|p| p.into_inner()).clear();
    }
}

static TABLE_SETS: Memo<TableSet> = Memo::new();
static NORMAL_TABLES: Memo<NormalTables> = Memo::new();

/// [`TableSet::render`], memoised (shared, not copied: the fit holds the stored tables).
pub fn table_set(
    camera: &Camera,
    rig: &LightRig,
    pass: &Pass,
    heights_mm: &[f64],
    settings: &TableSettings,
) -> Option<Arc<TableSet>> {
    let key = format!("{camera:?}|{rig:?}|{pass:?}|{heights_mm:?}|{settings:?}");
    TABLE_SETS.get_or_render(key, table_set_bytes, || {
        TableSet::render(camera, rig, pass, heights_mm, settings)
    })
}

/// [`NormalTables::render`], memoised (a copy: they are small, ≈ 0.3 MB a pass).
pub fn normal_tables(
    camera: &Camera,
    rig: &LightRig,
    pass: &Pass,
    height_mm: f64,
    delta_deg: f64,
    model: crate::brdf::Model,
) -> Option<NormalTables> {
    let key = format!("{camera:?}|{rig:?}|{pass:?}|{height_mm:?}|{delta_deg:?}|{model:?}");
    NORMAL_TABLES
        .get_or_render(key, normal_tables_bytes, || {
            NormalTables::render(camera, rig, pass, height_mm, delta_deg, model)
        })
        .map(|t| (*t).clone())
}

/// The bytes of an anchor set's curves (what dominates its size).
fn table_set_bytes(t: &TableSet) -> usize {
    let f64s = |v: &[f64]| 8 * v.len();
    t.anchors
        .iter()
        .map(|a| {
            f64s(&a.diffuse)
                + a.diffuse_vec.iter().map(|v| f64s(v)).sum::<usize>()
                + a.specular.iter().map(|v| f64s(v)).sum::<usize>()
                + 4 * a.cumulative.len()
        })
        .sum()
}

/// The bytes of a perturbed set's curves (its running integrals and lobe shapes).
fn normal_tables_bytes(t: &NormalTables) -> usize {
    let shapes: usize = t
        .shapes
        .iter()
        .map(|a| a.len() * std::mem::size_of::<[[f64; 3]; 5]>())
        .sum();
    let cumulative: usize = t
        .cumulative
        .iter()
        .flat_map(|a| a.iter().flat_map(|n| n.iter().map(|c| 4 * c.len())))
        .sum();
    shapes + cumulative
}

/// Drops every stored table (what a fit renders next is rendered anew).
pub fn clear() {
    TABLE_SETS.clear();
    NORMAL_TABLES.clear();
}

/// How many tables of each kind are stored (anchor sets, perturbed sets).
pub fn stored() -> (usize, usize) {
    (TABLE_SETS.len(), NORMAL_TABLES.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_render_of_the_same_inputs_is_the_stored_copy_bit_for_bit() {
        let (cam, pass) = crate::capture::test_rig(-300.0, 200);
        let s = TableSettings {
            alphas: vec![0.05, 0.1, 0.2],
            grid: (2, 2),
            ..TableSettings::default()
        };
        let rig = LightRig::default();
        let a = table_set(&cam, &rig, &pass, &[0.0], &s).unwrap();
        let b = table_set(&cam, &rig, &pass, &[0.0], &s).unwrap();
        let direct = TableSet::render(&cam, &rig, &pass, &[0.0], &s).unwrap();
        for t in [&a, &b] {
            assert_eq!(t.anchors.len(), direct.anchors.len());
            for (x, y) in t.anchors.iter().zip(&direct.anchors) {
                assert!(x.specular == y.specular && x.diffuse == y.diffuse && x.cumulative == y.cumulative);
            }
        }
        // Other inputs are other tables: a different height, a different pass.
        let c = table_set(&cam, &rig, &pass, &[1.0], &s).unwrap();
        assert!(c.anchors[0].diffuse != a.anchors[0].diffuse);
        let other = Pass {
            light_xz_mm: pass.light_xz_mm.iter().map(|p| [p[0] + 1.0, p[1]]).collect(),
            ..pass.clone()
        };
        let d = table_set(&cam, &rig, &other, &[0.0], &s).unwrap();
        assert!(d.anchors[0].diffuse != a.anchors[0].diffuse);
    }
}
