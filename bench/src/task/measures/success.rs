//! habitat-lab `Success` (`tasks/nav/nav.py`): 1 when STOP was called and `distance_to_goal < success_distance`
//! (strict), else 0.

use super::{Measure, StepState, Values};

pub struct Success {
    success_distance: f64,
    value: f64,
}

impl Success {
    pub fn new(success_distance: f32) -> Self {
        Success { success_distance: success_distance as f64, value: 0.0 }
    }
}

impl Measure for Success {
    fn name(&self) -> &'static str {
        "success"
    }
    fn requires(&self) -> &'static [&'static str] {
        &["distance_to_goal"]
    }
    fn update(&mut self, s: &StepState, earlier: &Values) {
        self.value = if s.stop_called && earlier.get("distance_to_goal") < self.success_distance { 1.0 } else { 0.0 };
    }
    fn value(&self) -> f64 {
        self.value
    }
}
