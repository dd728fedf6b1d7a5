//! habitat-lab `SoftSPL` (`tasks/nav/nav.py`): `max(0, 1 − dtg/d₀) · d₀ / max(d₀, path)`: progress toward the goal
//! in place of success. 0 when d₀ or the final distance is not finite.

use super::spl::path_ratio;
use super::{Measure, StepState, Values};

#[derive(Default)]
pub struct SoftSpl(f64);

impl Measure for SoftSpl {
    fn name(&self) -> &'static str {
        "soft_spl"
    }
    fn requires(&self) -> &'static [&'static str] {
        &["distance_to_goal"]
    }
    fn update(&mut self, s: &StepState, earlier: &Values) {
        let dtg = earlier.get("distance_to_goal");
        let d0 = s.start_distance as f64;
        self.0 = match path_ratio(s) {
            Some(r) if dtg.is_finite() => {
                let soft = if d0 > 0.0 { (1.0 - dtg / d0).max(0.0) } else { 1.0 };
                soft * r
            }
            _ => 0.0,
        };
    }
    fn value(&self) -> f64 {
        self.0
    }
}
