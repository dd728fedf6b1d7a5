//! Habitat tasks: episode datasets (ObjectNav, InstanceImageNav, text goals), measures and profiles.

pub mod dataset;
pub mod episode;
pub mod generate;
mod json_stream;
pub mod measures;
pub mod profile;
pub mod sampling;
pub mod stats;

pub use dataset::{resolve_scene, Dataset, DatasetError};
pub use episode::{DistanceTo, Episode, ObjectGoal, TextGoal};
pub use measures::{Measure, MeasureConfig, Measures};
pub use profile::Profile;
