//! habitat-lab `Collisions` (`tasks/nav/nav.py`): the number of actions whose move collided.

use super::{Measure, StepState, Values};

#[derive(Default)]
pub struct Collisions(u32);

impl Measure for Collisions {
    fn name(&self) -> &'static str {
        "collisions"
    }
    fn reset(&mut self, _: &StepState, _: &Values) {
        self.0 = 0;
    }
    fn update(&mut self, s: &StepState, _: &Values) {
        self.0 += s.collided as u32;
    }
    fn value(&self) -> f64 {
        self.0 as f64
    }
}
