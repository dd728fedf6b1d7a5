//! What an agent may show on an episode video: its detections, its decision and its own map.

/// One of the agent's own detections on the frame it just acted on, for the video's RGB panel.
#[derive(Clone, Debug, PartialEq)]
pub struct OverlayBox {
    /// Pixel box `[x0, y0, x1, y1]` in the observation (inclusive-exclusive).
    pub bbox: [u32; 4],
    /// Category (or any short name).
    pub label: String,
    pub score: f32,
    /// Whether this detection belongs to the object the agent is heading for now.
    pub target: bool,
}

/// A labelled point on the agent's map image ([`DebugViews::debug_map`](crate::DebugViews::debug_map)), drawn by the video at panel scale.
#[derive(Clone, Debug, PartialEq)]
pub struct MapLabel {
    /// Pixel position in the map image (x right, y down; fractional).
    pub xy: [f32; 2],
    pub text: String,
    pub colour: [u8; 3],
}

/// What an agent shows on the video besides its map: its detections on this frame, the current target, a line
/// of text about its decision and the legend of its map's colours. Agent-agnostic: any policy can fill it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DebugOverlay {
    /// Detections on the observation the agent just acted on (empty when it did not detect this step).
    pub boxes: Vec<OverlayBox>,
    /// One line about the decision (strategy, target), shown in the text strip.
    pub text: Option<String>,
    /// Labels on the map image (e.g. cognitive-map nodes' categories).
    pub map_labels: Vec<MapLabel>,
    /// The colours of the map image and what they mean.
    pub map_legend: Vec<([u8; 3], String)>,
    /// How the map image's pixels relate to the observation frame ([`AgentPose`]); with it the video draws the
    /// episode's ground-truth goals and view points on the agent's map. `None`: no truth on the agent's map.
    pub map_frame: Option<MapFrame>,
}

/// Where the episode frame ([`AgentPose`]: x right, −z forward of the start) lies on the agent's map image
/// ([`DebugViews::debug_map`](crate::DebugViews::debug_map)): an affine map from frame (x, z) in metres to image pixels (x right, y down,
/// fractional; pixel `i` spans `[i, i + 1)`). Any rotation or flip is expressible; a north-up map with one
/// pixel a cell of `r` metres has `px_per_m_x = [1/r, 0]`, `px_per_m_z = [0, 1/r]`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MapFrame {
    /// Image pixel of the frame's origin (the episode's start position).
    pub origin_px: [f32; 2],
    /// Image pixels moved per metre along the frame's +x.
    pub px_per_m_x: [f32; 2],
    /// Image pixels moved per metre along the frame's +z (backward of the start).
    pub px_per_m_z: [f32; 2],
}

impl MapFrame {
    /// The image pixel of episode-frame `(x, z)`.
    pub fn pixel(&self, x: f32, z: f32) -> [f32; 2] {
        [self.origin_px[0] + x * self.px_per_m_x[0] + z * self.px_per_m_z[0], self.origin_px[1] + x * self.px_per_m_x[1] + z * self.px_per_m_z[1]]
    }
}
