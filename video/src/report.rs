//! `mcnav report`: PNG plots of a run, drawn with [`Canvas`] and its bitmap font (no plotting dependency):
//! SR and SPL per category, success against the geodesic start distance, and the episode outcomes with the
//! failed episodes' failure reasons.

use super::canvas::{text_width, Canvas, Rgb};
use super::PLOTS;
use bench::eval::aggregate;
use bench::runner::{EpisodeRecord, Outcome};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const BG: Rgb = [255, 255, 255];
const INK: Rgb = [30, 30, 36];
const GRID: Rgb = [225, 225, 232];
const SR: Rgb = [46, 160, 67];
const SPL: Rgb = [49, 110, 200];
const FAIL: Rgb = [210, 60, 50];
const TS: u32 = 2; // text scale: 16-pixel glyphs

fn outcome_name(o: Outcome) -> String {
    serde_json::to_value(o).ok().and_then(|v| v.as_str().map(String::from)).unwrap_or_default()
}

fn outcome_colour(o: Outcome) -> Rgb {
    match o {
        Outcome::Success => SR,
        Outcome::StoppedFar => [230, 140, 30],
        Outcome::Timeout | Outcome::TimeLimit => [200, 90, 40],
        Outcome::AgentError => FAIL,
        Outcome::UnreachableGoal => [140, 90, 170],
        Outcome::HarnessError => [110, 110, 120],
    }
}

/// One row of a bar chart: its label and its bars (value in 0..=max, colour, value text).
type BarRow = (String, Vec<(f64, Rgb, String)>);

/// Horizontal bars.
fn hbars(title: &str, rows: &[BarRow], max: f64, axis: &dyn Fn(f64) -> String, ticks: &[f64], legend: &[(Rgb, &str)]) -> Canvas {
    let bar_h = 20i32;
    let label_w = rows.iter().map(|(l, _)| text_width(l, TS)).max().unwrap_or(0) as i32;
    let (left, plot_w, top) = (label_w + 30, 640i32, 70i32);
    let row_h: i32 = rows.iter().map(|(_, b)| b.len() as i32).max().unwrap_or(1) * bar_h + 16;
    let height = top + rows.len() as i32 * row_h + 60;
    let width = left + plot_w + 110;
    let mut c = Canvas::new(width as u32, height as u32, BG);
    c.text(20, 20, title, TS, INK);
    let bottom = top + rows.len() as i32 * row_h;
    for &t in ticks {
        let x = left + (t / max * plot_w as f64).round() as i32;
        c.fill_rect(x, top - 6, 1, bottom - top + 6, GRID);
        let s = axis(t);
        c.text(x - text_width(&s, 1) as i32 / 2, bottom + 10, &s, 1, INK);
    }
    c.fill_rect(left, top - 6, 1, bottom - top + 6, INK);
    c.fill_rect(left, bottom, plot_w, 1, INK);
    for (k, (label, bars)) in rows.iter().enumerate() {
        let y0 = top + k as i32 * row_h + 8;
        let ly = y0 + (bars.len() as i32 * bar_h - 16) / 2;
        c.text(left - 10 - text_width(label, TS) as i32, ly, label, TS, INK);
        for (j, (v, col, vt)) in bars.iter().enumerate() {
            let y = y0 + j as i32 * bar_h;
            let w = ((v / max).clamp(0.0, 1.0) * plot_w as f64).round() as i32;
            c.fill_rect(left + 1, y + 2, w, bar_h - 4, *col);
            c.text(left + w + 6, y + (bar_h - 8) / 2, vt, 1, INK);
        }
    }
    let mut lx = width - 20;
    for (col, name) in legend.iter().rev() {
        lx -= text_width(name, TS) as i32 + 30;
        c.fill_rect(lx, 48, 16, 16, *col);
        c.text(lx + 22, 48, name, TS, INK);
    }
    c
}

/// SR and SPL (percent) per category, overall first.
pub fn plot_sr_spl(recs: &[EpisodeRecord]) -> Canvas {
    let mut by: BTreeMap<&str, Vec<&EpisodeRecord>> = BTreeMap::new();
    for r in recs {
        by.entry(r.object_category.as_str()).or_default().push(r);
    }
    let row = |name: String, a: bench::eval::Aggregate| {
        let n = a.num_episodes;
        (format!("{name} ({n})"), vec![(100.0 * a.success, SR, format!("{:.1}", 100.0 * a.success)), (100.0 * a.spl, SPL, format!("{:.1}", 100.0 * a.spl))])
    };
    let mut rows = vec![row("overall".into(), aggregate(recs.iter()))];
    rows.extend(by.into_iter().map(|(k, v)| row(k.to_string(), aggregate(v.into_iter()))));
    hbars(
        &format!("SR / SPL per category, % ({} episodes)", recs.len()),
        &rows,
        100.0,
        &|t| format!("{t:.0}%"),
        &[0.0, 25.0, 50.0, 75.0, 100.0],
        &[(SR, "SR"), (SPL, "SPL")],
    )
}

/// Episode counts per outcome and, for failed episodes, failure mode (the record's ground-truth `failure_mode`), as
/// `(label, outcome, count)` rows: `success`, `stopped_far: matched_wrong_instance`, `timeout`, …
pub fn outcome_rows(recs: &[EpisodeRecord]) -> Vec<(String, Outcome, usize)> {
    let mut by: BTreeMap<(Outcome, Option<&str>), usize> = BTreeMap::new();
    for r in recs {
        let reason = if r.outcome == Outcome::Success { None } else { r.failure_mode.map(|m| m.as_str()) };
        *by.entry((r.outcome, reason)).or_default() += 1;
    }
    by.into_iter().map(|((o, reason), n)| (reason.map_or_else(|| outcome_name(o), |why| format!("{}: {why}", outcome_name(o))), o, n)).collect()
}

/// Episode counts per outcome and failure reason ([`outcome_rows`]), bars coloured by outcome.
pub fn plot_outcomes(recs: &[EpisodeRecord]) -> Canvas {
    let by = outcome_rows(recs);
    let most = by.iter().map(|r| r.2).max().unwrap_or(1).max(1) as f64;
    let step = nice_step(most / 4.0);
    let max = (most / step).ceil() * step;
    let ticks: Vec<f64> = (0..).map(|k| k as f64 * step).take_while(|t| *t <= max + 1e-9).collect();
    let total = recs.len().max(1) as f64;
    let rows: Vec<_> =
        by.iter().map(|(label, o, n)| (label.clone(), vec![(*n as f64, outcome_colour(*o), format!("{n} ({:.0}%)", 100.0 * *n as f64 / total))])).collect();
    hbars(&format!("Episode outcomes / failure reasons ({} episodes)", recs.len()), &rows, max, &|t| format!("{t:.0}"), &ticks, &[])
}

fn nice_step(x: f64) -> f64 {
    let x = x.max(1e-9);
    let p = 10f64.powf(x.log10().floor());
    [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * p).find(|s| *s >= x).unwrap_or(10.0 * p).max(1.0)
}

/// Success rate per start-distance bin (bars, with the episode count) and every episode as a dot at 0 % (failed)
/// or 100 % (succeeded) over its geodesic start distance.
pub fn plot_success_vs_distance(recs: &[EpisodeRecord]) -> Canvas {
    let pts: Vec<(f64, bool, &str)> = recs.iter().filter_map(|r| r.start_distance.map(|d| (d as f64, r.success > 0.0, r.key.as_str()))).collect();
    let unreachable = recs.len() - pts.len();
    let dmax = pts.iter().map(|p| p.0).fold(0.0f64, f64::max).max(1.0);
    let bin = nice_step(dmax / 8.0);
    let nbins = (dmax / bin).floor() as usize + 1;
    let xmax = nbins as f64 * bin;
    let (left, top, pw, ph) = (90i32, 80i32, 760i32, 400i32);
    let mut c = Canvas::new((left + pw + 40) as u32, (top + ph + 80) as u32, BG);
    let title = format!(
        "Success vs geodesic start distance ({} episodes{})",
        pts.len(),
        if unreachable > 0 { format!(", {unreachable} unreachable left out") } else { String::new() }
    );
    c.text(20, 20, &title, TS, INK);
    let xp = |d: f64| left + (d / xmax * pw as f64).round() as i32;
    let yp = |v: f64| top + ph - (v * ph as f64).round() as i32;
    for t in [0.0, 0.25, 0.5, 0.75, 1.0] {
        c.fill_rect(left, yp(t), pw, 1, GRID);
        let s = format!("{:.0}%", t * 100.0);
        c.text(left - 10 - text_width(&s, 1) as i32, yp(t) - 4, &s, 1, INK);
    }
    for k in 0..=nbins {
        let d = k as f64 * bin;
        let s = format!("{d:.0}");
        c.fill_rect(xp(d), top + ph, 1, 6, INK);
        c.text(xp(d) - text_width(&s, 1) as i32 / 2, top + ph + 10, &s, 1, INK);
    }
    let xl = "geodesic distance from start to goal (m)";
    c.text(left + pw / 2 - text_width(xl, TS) as i32 / 2, top + ph + 30, xl, TS, INK);
    c.text(20, top - 24, "success rate", 1, INK);
    for b in 0..nbins {
        let (lo, hi) = (b as f64 * bin, (b + 1) as f64 * bin);
        let inb: Vec<_> = pts.iter().filter(|p| p.0 >= lo && p.0 < hi).collect();
        if inb.is_empty() {
            continue;
        }
        let sr = inb.iter().filter(|p| p.1).count() as f64 / inb.len() as f64;
        let (x0, x1) = (xp(lo) + 3, xp(hi) - 3);
        c.fill_rect(x0, yp(sr), x1 - x0, yp(0.0) - yp(sr), [170, 215, 180]);
        let s = format!("n={}", inb.len());
        c.text((x0 + x1) / 2 - text_width(&s, 1) as i32 / 2, yp(sr) - 12, &s, 1, INK);
    }
    for (d, ok, key) in &pts {
        // Deterministic vertical jitter from the key, so coincident dots separate.
        let j = key.bytes().fold(7u32, |h, b| h.wrapping_mul(31).wrapping_add(b as u32)) % 17;
        let v = if *ok { 1.0 - j as f64 * 0.003 } else { j as f64 * 0.003 };
        c.disc(xp(*d) as f32, yp(v) as f32, 4.0, if *ok { SR } else { FAIL });
    }
    c.fill_rect(left, top, 1, ph + 1, INK);
    c.fill_rect(left, top + ph, pw, 1, INK);
    c.fill_rect(left + pw - 250, 50, 12, 12, SR);
    c.text(left + pw - 232, 52, "succeeded", 1, INK);
    c.fill_rect(left + pw - 140, 50, 12, 12, FAIL);
    c.text(left + pw - 122, 52, "failed", 1, INK);
    c
}

/// Write the three plots to `run_dir/plots/`; returns their paths.
pub fn write_plots(run_dir: &Path, recs: &[EpisodeRecord]) -> Result<Vec<PathBuf>, String> {
    let dir = run_dir.join("plots");
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut out = Vec::new();
    for ((file, _), canvas) in PLOTS.iter().zip([plot_sr_spl(recs), plot_success_vs_distance(recs), plot_outcomes(recs)]) {
        let p = dir.join(file);
        canvas.save_png(&p)?;
        out.push(p);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(key: &str, cat: &str, outcome: Outcome, d0: f32) -> EpisodeRecord {
        let ok = outcome == Outcome::Success;
        EpisodeRecord {
            key: key.into(),
            episode_id: key.into(),
            scene_id: "s".into(),
            task: api::TaskKind::On,
            object_category: cat.into(),
            goal_object_id: None,
            agent: "a".into(),
            seed: 0,
            outcome,
            success: ok as u8 as f32,
            spl: if ok { 0.7 } else { 0.0 },
            soft_spl: 0.5,
            distance_to_goal: Some(0.0),
            start_distance: Some(d0),
            path_length: 1.0,
            num_steps: 3,
            collisions: 0,
            stop_called: true,
            actions: "110".into(),
            error: None,
            measures: Default::default(),
            failure_mode: None,
            diagnosis: None,
            agent_reason: None,
            timing: Default::default(),
            events: vec![],
        }
    }

    #[test]
    fn plots_draw_bars_for_the_data() {
        let recs = vec![rec("s:1", "chair", Outcome::Success, 2.0), rec("s:2", "chair", Outcome::Timeout, 6.5), rec("s:3", "bed", Outcome::StoppedFar, 3.2)];
        let c = plot_sr_spl(&recs);
        let count = |c: &Canvas, col: Rgb| c.rgb.chunks(3).filter(|p| *p == col).count();
        assert!(count(&c, SR) > 500 && count(&c, SPL) > 500, "SR and SPL bars drawn");
        let o = plot_outcomes(&recs);
        assert!(count(&o, outcome_colour(Outcome::Timeout)) > 200);
        let d = plot_success_vs_distance(&recs);
        assert!(count(&d, FAIL) > 20 && count(&d, SR) > 10, "dots for both");
        // Failure reasons split an outcome's bar.
        let mut why = recs.clone();
        why.push(rec("s:4", "bed", Outcome::StoppedFar, 2.0));
        why[2].failure_mode = Some(bench::diagnosis::FailureMode::StoppedAtWrongObject);
        why[3].failure_mode = Some(bench::diagnosis::FailureMode::NeverSawGoal);
        let rows: Vec<(String, usize)> = outcome_rows(&why).into_iter().map(|(l, _, n)| (l, n)).collect();
        assert_eq!(
            rows,
            vec![("success".into(), 1), ("stopped_far: never_saw_goal".into(), 1), ("stopped_far: stopped_at_wrong_object".into(), 1), ("timeout".into(), 1)]
        );
        assert_eq!(nice_step(0.8), 1.0);
        assert_eq!(nice_step(3.0), 5.0);
    }
}
