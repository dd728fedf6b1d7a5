//! Ground truth for an agent's oracle components (oracle detector, oracle VLM), and nothing more.
//!
//! An [`OracleView`] describes **one image**: the instance id of each of its pixels and the attributes of the
//! instances that appear in it. It never holds the episode's goal, the scene's instance table, or anything about
//! instances out of view. The harness builds one per observation (and one for an IIN goal image) only for the
//! components an agent declares in [`Agent::oracle_needs`](crate::Agent::oracle_needs) and only when the profile's
//! `oracle.*` key for that component is on; the run records which components received it.

use glam::Vec3;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Which of an agent's components want ground truth.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct OracleNeeds {
    /// An oracle detector (instance ids turned into detections).
    pub perception: bool,
    /// An oracle VLM (answers from the instance ids of the images in each prompt).
    pub vlm: bool,
}

impl OracleNeeds {
    pub fn any(&self) -> bool {
        self.perception || self.vlm
    }
    /// The component names, for the run's record (`["perception", "vlm"]`).
    pub fn names(&self) -> Vec<&'static str> {
        let mut v = Vec::new();
        if self.perception {
            v.push("perception");
        }
        if self.vlm {
            v.push("vlm");
        }
        v
    }
}

/// One instance that appears in an image: its annotated attributes and box (episode frame), no more.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VisibleInstance {
    pub id: u32,
    pub category: String,
    /// The annotated region (room) it stands in, when the scene names one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub room: Option<String>,
    /// Annotated attributes (`color`, `material`, …).
    #[serde(default)]
    pub attributes: BTreeMap<String, String>,
    /// Axis-aligned box in the episode frame.
    pub aabb_min: Vec3,
    pub aabb_max: Vec3,
    /// How many pixels of the image show it.
    pub pixels: u32,
}

/// Ground truth of one image, borrowed from the harness for one call.
#[derive(Clone, Copy, Debug)]
pub struct OracleView<'a> {
    /// The scene's name (its file stem). The oracle VLM uses it only to leave that scene out of its priors.
    pub scene: &'a str,
    pub width: u32,
    pub height: u32,
    /// Instance id per pixel (0 = none), row-major from the top-left, as the image.
    pub instance_ids: &'a [u32],
    /// The instances that appear in the image, sorted by id.
    pub visible: &'a [VisibleInstance],
}

impl<'a> OracleView<'a> {
    pub fn instance(&self, id: u32) -> Option<&'a VisibleInstance> {
        self.visible.binary_search_by_key(&id, |i| i.id).ok().map(|k| &self.visible[k])
    }
    pub fn to_owned_image(&self) -> OracleImage {
        OracleImage {
            scene: self.scene.to_string(),
            width: self.width,
            height: self.height,
            instance_ids: self.instance_ids.to_vec(),
            visible: self.visible.to_vec(),
        }
    }
}

/// An owned [`OracleView`], kept with an image an oracle component holds on to (e.g. a VLM prompt image).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct OracleImage {
    pub scene: String,
    pub width: u32,
    pub height: u32,
    pub instance_ids: Vec<u32>,
    pub visible: Vec<VisibleInstance>,
}

impl OracleImage {
    pub fn view(&self) -> OracleView<'_> {
        OracleView { scene: &self.scene, width: self.width, height: self.height, instance_ids: &self.instance_ids, visible: &self.visible }
    }
}
