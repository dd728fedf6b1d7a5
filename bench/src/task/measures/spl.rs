//! habitat-lab `SPL` (Anderson et al. 2018, "On Evaluation of Embodied Navigation Agents"; `tasks/nav/nav.py`):
//! `success · d₀ / max(d₀, path)`, with d₀ the geodesic distance at the start measured live at reset and the
//! 3-D path length. 0 when d₀ is not finite.

use super::{Measure, StepState, Values};

#[derive(Default)]
pub struct Spl(f64);

/// `d₀ / max(d₀, path)` (1 for d₀ = path = 0); `None` when d₀ is not finite.
pub fn path_ratio(s: &StepState) -> Option<f64> {
    let d0 = s.start_distance as f64;
    if !d0.is_finite() {
        return None;
    }
    let denom = d0.max(s.path_length as f64);
    Some(if denom > 0.0 { d0 / denom } else { 1.0 })
}

impl Measure for Spl {
    fn name(&self) -> &'static str {
        "spl"
    }
    fn requires(&self) -> &'static [&'static str] {
        &["success"]
    }
    fn update(&mut self, s: &StepState, earlier: &Values) {
        self.0 = path_ratio(s).map_or(0.0, |r| earlier.get("success") * r);
    }
    fn value(&self) -> f64 {
        self.0
    }
}
