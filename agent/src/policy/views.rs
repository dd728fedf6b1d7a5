//! What the base system shows of itself in videos: the map image with its marks and legend, and the frame
//! overlay (detections, the pursued candidate, the map frame).

use super::*;

impl DebugViews for McnavBase {
    fn debug_map(&self) -> Option<api::RgbImage> {
        Some(self.map_image())
    }

    fn debug_overlay(&self) -> Option<DebugOverlay> {
        Some(self.overlay())
    }
}

/// The map image's colours ([`McnavBase::map_image`]).
pub mod map_colours {
    pub const UNKNOWN: [u8; 3] = [150, 150, 150];
    pub const FREE: [u8; 3] = [245, 245, 245];
    pub const OBSTACLE: [u8; 3] = [20, 20, 20];
    pub const COLLISION: [u8; 3] = [140, 90, 40];
    pub const FRONTIER: [u8; 3] = [40, 90, 230];
    /// Frontier cluster centroids (the paper's decision figure: red).
    pub const FRONTIER_CENTROID: [u8; 3] = [235, 20, 20];
    pub const TRAJECTORY: [u8; 3] = [0, 200, 220];
    pub const AGENT: [u8; 3] = [255, 225, 0];
    pub const CANDIDATE: [u8; 3] = [250, 150, 20];
    pub const REJECTED: [u8; 3] = [130, 60, 160];
    pub const LONG_TERM_GOAL: [u8; 3] = [230, 30, 200];
    /// Cognitive-map object nodes (the full agent; the paper's figure: green).
    pub const NODE: [u8; 3] = [20, 200, 40];
    /// Nodes not confirmed yet (fewer observations).
    pub const NODE_CANDIDATE: [u8; 3] = [120, 190, 120];
}

/// A dot on the map image in episode-frame (x, z), drawn as a disc of `radius_cells` (see
/// [`McnavBase::map_image_marked`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MapMark {
    pub xz: Vec2,
    pub colour: [u8; 3],
    pub radius_cells: f32,
}

impl McnavBase {
    /// The cells [`map_image`](Self::map_image) shows: the explored box plus a 10-cell margin.
    pub(super) fn map_box(&self) -> crate::mapping::CellBox {
        if self.map.explored_box.is_empty() { crate::mapping::CellBox { r0: 350, c0: 350, r1: 370, c1: 370 } } else { self.map.explored_box }
            .expand(10, self.map.size)
    }

    /// How [`map_image`](Self::map_image)'s pixels relate to the episode frame: one pixel a cell, +x right, +z
    /// down, the origin at the centre cell's corner (the map's cell (size/2, size/2) starts at frame (0, 0)).
    pub fn map_frame(&self) -> MapFrame {
        let b = self.map_box();
        let (h, k) = ((self.map.size / 2) as f32, 1.0 / self.res());
        MapFrame { origin_px: [h - b.c0 as f32, h - b.r0 as f32], px_per_m_x: [k, 0.0], px_per_m_z: [0.0, k] }
    }

    /// Where episode-frame (x, z) falls in [`map_image`](Self::map_image) (pixel x, y; fractional); `None`
    /// outside the image.
    pub fn map_pixel(&self, xz: Vec2) -> Option<[f32; 2]> {
        let b = self.map_box();
        let [x, y] = self.map_frame().pixel(xz.x, xz.y);
        (x >= 0.0 && y >= 0.0 && x < b.cols() as f32 && y < b.rows() as f32).then_some([x, y])
    }

    /// The map around the explored area, one pixel a cell, north (−z) up. Colours ([`map_colours`]): unknown
    /// grey, free white, obstacles black, collision cells brown, frontier cells blue, frontier cluster centroids
    /// red dots, trajectory cyan, the agent yellow, goal-candidate cells orange (rejected: purple), the long-term
    /// goal a magenta ring.
    pub fn map_image(&self) -> api::RgbImage {
        self.map_image_marked(&[])
    }

    /// [`map_image`](Self::map_image) with extra dots (e.g. the full agent's cognitive-map nodes, green), drawn
    /// last.
    pub fn map_image_marked(&self, marks: &[MapMark]) -> api::RgbImage {
        use map_colours as k;
        let b = self.map_box();
        let (h, w) = (b.rows(), b.cols());
        let mut rgb = vec![0u8; w * h * 3];
        let mut put = |r: i32, c: i32, col: [u8; 3]| {
            if b.contains(r, c) {
                let i = ((r - b.r0) as usize * w + (c - b.c0) as usize) * 3;
                rgb[i..i + 3].copy_from_slice(&col);
            }
        };
        for r in b.r0..=b.r1 {
            for c in b.c0..=b.c1 {
                let i = self.map.index(r, c);
                let col = if self.map.current[i] != 0 {
                    k::AGENT
                } else if self.map.visited[i] != 0 {
                    k::TRAJECTORY
                } else if self.planner.collision[i] != 0 {
                    k::COLLISION
                } else if self.map.obstacle[i] != 0 {
                    k::OBSTACLE
                } else if self.frontiers.flag[i] != 0 {
                    k::FRONTIER
                } else if self.map.explored[i] != 0 {
                    k::FREE
                } else {
                    k::UNKNOWN
                };
                put(r, c, col);
            }
        }
        let s = self.map.size as i32;
        for cand in &self.candidates {
            let col = if cand.status == Status::Rejected { k::REJECTED } else { k::CANDIDATE };
            for &i in &cand.cells {
                put(i as i32 / s, i as i32 % s, col);
            }
        }
        // The long-term goal: a magenta ring (7 × 7 cells) around its cell and the cell itself, under the dots
        // (it sits next to its frontier's centroid).
        if let Some(g) = self.ltg {
            let (r, c) = (g.cell as i32 / s, g.cell as i32 % s);
            put(r, c, k::LONG_TERM_GOAL);
            for d in -3..=3 {
                for (dr, dc) in [(d, -3), (d, 3), (-3, d), (3, d)] {
                    put(r + dr, c + dc, k::LONG_TERM_GOAL);
                }
            }
        }
        let mut disc = |rc: (f32, f32), radius: f32, col: [u8; 3]| {
            let rr = radius.ceil() as i32;
            let (r0, c0) = (rc.0.floor() as i32, rc.1.floor() as i32);
            for dr in -rr..=rr {
                for dc in -rr..=rr {
                    let (cy, cx) = ((r0 + dr) as f32 + 0.5 - rc.0, (c0 + dc) as f32 + 0.5 - rc.1);
                    if cy * cy + cx * cx <= radius * radius + 0.5 {
                        put(r0 + dr, c0 + dc, col);
                    }
                }
            }
        };
        // Frontier cluster centroids: red dots.
        for cl in self.frontiers.clusters() {
            disc((cl.centroid.0 + 0.5, cl.centroid.1 + 0.5), 2.0, k::FRONTIER_CENTROID);
        }
        let h2 = (self.map.size / 2) as f32;
        for m in marks {
            disc((m.xz.y / self.res() + h2, m.xz.x / self.res() + h2), m.radius_cells, m.colour);
        }
        // Rows are +z downward already (row = z), so −z (the start's forward) is up.
        api::RgbImage { width: w as u32, height: h as u32, rgb }
    }

    /// The legend of [`map_image`](Self::map_image)'s colours, for the video.
    pub fn map_legend() -> Vec<([u8; 3], String)> {
        use map_colours as k;
        [
            (k::FRONTIER, "frontier"),
            (k::FRONTIER_CENTROID, "frontier centroid"),
            (k::TRAJECTORY, "trajectory"),
            (k::AGENT, "agent"),
            (k::CANDIDATE, "goal candidate"),
            (k::REJECTED, "rejected candidate"),
            (k::LONG_TERM_GOAL, "long-term goal"),
            (k::OBSTACLE, "obstacle"),
            (k::COLLISION, "collision"),
        ]
        .into_iter()
        .map(|(c, n)| (c, n.to_string()))
        .collect()
    }

    /// This step's detections (the pursued candidate's marked as the target), a line on what the policy is
    /// doing and the map image's [`map_frame`](Self::map_frame) (so the video draws the episode's goals and view
    /// points on it), for the video ([`Agent::debug_overlay`]).
    pub fn overlay(&self) -> DebugOverlay {
        let boxes = self
            .frame_dets
            .iter()
            .map(|(bbox, label, score, cand)| OverlayBox { bbox: *bbox, label: label.clone(), score: *score, target: cand.is_some() && *cand == self.pursued })
            .collect();
        let agent = self.last_pose.map(|p| Vec2::new(p.position.x, p.position.z));
        let text = if let Some(c) = self.pursued.and_then(|k| self.candidates.get(k)) {
            let d = agent.map(|a| format!(", {:.1} m", self.nearest_cell_distance(c, a))).unwrap_or_default();
            let st = match c.status {
                Status::Confirmed => ", confirmed",
                Status::Rejected => ", rejected",
                Status::Pending => "",
            };
            format!("target: {} candidate {} ({} detections{st}{d})", self.category, c.id, c.detections)
        } else if self.recovery.is_some() {
            "stuck: recovering to an earlier pose".to_string()
        } else if let Some(g) = self.ltg {
            let p = self.cell_xz(g.cell);
            format!("exploring: frontier at ({:.1}, {:.1}) m, {} frontiers", p.x, p.y, self.frontiers.len())
        } else if self.step < self.cfg.initial_spin_steps {
            "looking around".to_string()
        } else {
            format!("no target ({} candidates)", self.candidates.len())
        };
        DebugOverlay { boxes, text: Some(text), map_labels: Vec::new(), map_legend: Self::map_legend(), map_frame: Some(self.map_frame()) }
    }
}
