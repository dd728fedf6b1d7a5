//! What an episode split holds (`mcnav episodes stats`): episodes per scene and category, the start–goal
//! geodesic distance distribution (`info.geodesic_distance`, as the dataset records it) with a histogram, the
//! geodesic/euclidean ratio habitat's generators filter on, and the episodes whose goals all lie on another
//! floor than the start. Meant for putting a split beside HM3D's (`../shared/data/habitat-episodes/`): the
//! bundled episodes are shorter than HM3D's, and this says by how much.

use super::Dataset;
use serde::Serialize;
use std::collections::BTreeMap;

/// Histogram bins of the geodesic distance (m): `[0, 1), [1, 2), …, [MAX_BIN_M − 1, MAX_BIN_M)` and
/// `≥ MAX_BIN_M`.
pub const MAX_BIN_M: usize = 15;

/// An episode crosses floors when none of its goals' view points lies within this height (m) of the start.
pub const FLOOR_GAP_M: f64 = 1.0;

/// Order statistics of one quantity over a split's episodes.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Quantiles {
    pub n: usize,
    pub mean: f64,
    pub min: f64,
    pub p10: f64,
    pub p25: f64,
    pub median: f64,
    pub p75: f64,
    pub p90: f64,
    pub max: f64,
}

impl Quantiles {
    /// Linear-interpolated quantiles (NumPy's default); all zero for no values.
    pub fn of(mut v: Vec<f64>) -> Quantiles {
        v.retain(|x| x.is_finite());
        if v.is_empty() {
            return Quantiles::default();
        }
        v.sort_by(f64::total_cmp);
        let q = |p: f64| api::math::quantile_sorted(&v, p).unwrap_or(0.0);
        Quantiles {
            n: v.len(),
            mean: v.iter().sum::<f64>() / v.len() as f64,
            min: v[0],
            p10: q(0.1),
            p25: q(0.25),
            median: q(0.5),
            p75: q(0.75),
            p90: q(0.9),
            max: v[v.len() - 1],
        }
    }
}

/// The statistics of one split.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct SplitStats {
    pub name: String,
    pub task: Option<String>,
    pub episodes: usize,
    pub per_scene: BTreeMap<String, usize>,
    pub per_category: BTreeMap<String, usize>,
    /// `info.geodesic_distance` (episodes without one are left out).
    pub geodesic_m: Quantiles,
    /// `info.geodesic_distance / info.euclidean_distance` where both are recorded.
    pub geodesic_to_euclid: Quantiles,
    /// Episodes per 1 m bin of geodesic distance; the last bin is `≥ MAX_BIN_M`.
    pub histogram: Vec<usize>,
    /// Episodes whose goals' view points all lie more than [`FLOOR_GAP_M`] above or below the start.
    pub cross_floor: usize,
    /// Episodes whose goals have view points (the cross-floor count is over these).
    pub with_view_points: usize,
}

/// A split's short name: the split folder and its parent (`on/val`, `objectnav_hm3d_v1/val_mini`), for a split
/// file that of the folder holding it.
pub fn split_name(path: &std::path::Path) -> String {
    let dir = if path.is_file() { path.parent().unwrap_or(path) } else { path };
    let parts: Vec<String> = dir.components().rev().take(2).map(|c| c.as_os_str().to_string_lossy().into_owned()).collect();
    parts.into_iter().rev().collect::<Vec<_>>().join("/")
}

/// The statistics of `ds`, named `name`.
pub fn split_stats(name: &str, ds: &Dataset) -> SplitStats {
    let mut s = SplitStats { name: name.to_string(), task: ds.task.map(|t| format!("{t:?}").to_lowercase()), ..Default::default() };
    s.episodes = ds.episodes.len();
    s.histogram = vec![0; MAX_BIN_M + 1];
    let (mut geo, mut ratio) = (Vec::new(), Vec::new());
    for e in &ds.episodes {
        *s.per_scene.entry(e.scene_stem()).or_default() += 1;
        *s.per_category.entry(e.object_category.clone()).or_default() += 1;
        if let Some(g) = e.info.geodesic_distance.filter(|g| g.is_finite()) {
            geo.push(g);
            s.histogram[(g.max(0.0).floor() as usize).min(MAX_BIN_M)] += 1;
            if let Some(d) = e.info.euclidean_distance.filter(|d| *d > 0.0) {
                ratio.push(g / d);
            }
        }
        let heights: Vec<f64> = e.goals.iter().flat_map(|g| g.view_points.iter().map(|v| v.agent_state.position[1])).collect();
        if !heights.is_empty() {
            s.with_view_points += 1;
            if heights.iter().all(|y| (y - e.start_position[1]).abs() > FLOOR_GAP_M) {
                s.cross_floor += 1;
            }
        }
    }
    s.geodesic_m = Quantiles::of(geo);
    s.geodesic_to_euclid = Quantiles::of(ratio);
    s
}

/// The splits side by side: size, distance quantiles, the histogram as shares of each split, and the counts
/// per category and per scene.
pub fn markdown(splits: &[SplitStats]) -> String {
    let mut md = String::from("# Episode splits\n\n");
    let head = |md: &mut String, first: &str| {
        md.push_str(&format!("| {first} |"));
        for s in splits {
            md.push_str(&format!(" {} |", s.name));
        }
        md.push_str(&format!("\n|---|{}\n", "---|".repeat(splits.len())));
    };
    let row = |md: &mut String, label: &str, f: &dyn Fn(&SplitStats) -> String| {
        md.push_str(&format!("| {label} |"));
        for s in splits {
            md.push_str(&format!(" {} |", f(s)));
        }
        md.push('\n');
    };
    head(&mut md, "");
    row(&mut md, "task", &|s| s.task.clone().unwrap_or_else(|| "?".into()));
    row(&mut md, "episodes", &|s| s.episodes.to_string());
    row(&mut md, "scenes", &|s| s.per_scene.len().to_string());
    row(&mut md, "categories", &|s| s.per_category.len().to_string());
    let q = |f: fn(&Quantiles) -> f64| move |s: &SplitStats| if s.geodesic_m.n == 0 { "–".to_string() } else { format!("{:.2}", f(&s.geodesic_m)) };
    row(&mut md, "geodesic m: min", &q(|q| q.min));
    row(&mut md, "geodesic m: p10", &q(|q| q.p10));
    row(&mut md, "geodesic m: p25", &q(|q| q.p25));
    row(&mut md, "geodesic m: median", &q(|q| q.median));
    row(&mut md, "geodesic m: p75", &q(|q| q.p75));
    row(&mut md, "geodesic m: p90", &q(|q| q.p90));
    row(&mut md, "geodesic m: max", &q(|q| q.max));
    row(&mut md, "geodesic m: mean", &q(|q| q.mean));
    let r = |f: fn(&Quantiles) -> f64| {
        move |s: &SplitStats| if s.geodesic_to_euclid.n == 0 { "–".to_string() } else { format!("{:.3}", f(&s.geodesic_to_euclid)) }
    };
    row(&mut md, "geodesic / euclidean: median", &r(|q| q.median));
    row(&mut md, "geodesic / euclidean: p90", &r(|q| q.p90));
    row(&mut md, "cross-floor episodes", &|s| format!("{} of {}", s.cross_floor, s.with_view_points));
    md.push_str("\n## Geodesic start distance (share of each split's episodes, %)\n\n");
    head(&mut md, "m");
    for b in 0..=MAX_BIN_M {
        let label = if b == MAX_BIN_M { format!("≥ {MAX_BIN_M}") } else { format!("{b}–{}", b + 1) };
        row(&mut md, &label, &|s| {
            let n: usize = s.histogram.iter().sum();
            if n == 0 {
                "–".into()
            } else {
                format!("{:.1}", 100.0 * s.histogram[b] as f64 / n as f64)
            }
        });
    }
    for (title, get) in [
        ("Episodes per category", (|s: &SplitStats| &s.per_category) as fn(&SplitStats) -> &BTreeMap<String, usize>),
        ("Episodes per scene", |s: &SplitStats| &s.per_scene),
    ] {
        md.push_str(&format!("\n## {title}\n\n"));
        let keys: std::collections::BTreeSet<&String> = splits.iter().flat_map(|s| get(s).keys()).collect();
        head(&mut md, "");
        for k in keys {
            row(&mut md, k, &|s| get(s).get(k).copied().unwrap_or(0).to_string());
        }
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate_as_numpy_does() {
        let q = Quantiles::of(vec![4.0, 1.0, 3.0, 2.0, f64::NAN]);
        assert_eq!((q.n, q.min, q.max, q.mean), (4, 1.0, 4.0, 2.5));
        assert!((q.median - 2.5).abs() < 1e-12 && (q.p25 - 1.75).abs() < 1e-12 && (q.p90 - 3.7).abs() < 1e-12, "{q:?}");
        assert_eq!(Quantiles::of(vec![]), Quantiles::default());
    }
}
