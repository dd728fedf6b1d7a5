//! The video frame: panels laid out around the observation.
//!
//! ```text
//! +------------------------+-------------+
//! | RGB  (W×H)             | top-down    |
//! | goal + agent boxes     | map (H×H)   |
//! +----------+-------------+-------------+
//! | depth    | text: step, action, strategy, distance, outcome
//! | (W/3×H/3)|
//! +----------+---------------------------+
//! ```

use super::canvas::{text_width, turbo_lut, wrap, Canvas, Rgb, GLYPH};
use super::map::{HarnessMap, LEGEND};
use api::{MapFrame, RgbImage};
use bench::runner::{Outcome, StepFrame};

/// Where each panel sits, in pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Rect {
    pub x: i32,
    pub y: i32,
    pub w: u32,
    pub h: u32,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Layout {
    pub width: u32,
    pub height: u32,
    /// Text scale (8-pixel glyphs × scale).
    pub scale: u32,
    pub rgb: Rect,
    pub map: Rect,
    pub depth: Rect,
    pub text: Rect,
}

fn even(x: u32) -> u32 {
    (x + 1) & !1
}

impl Layout {
    /// The layout for observations of `w`×`h`; the frame size is even (4:2:0 video).
    pub fn new(w: u32, h: u32) -> Layout {
        let scale = (h / 240).max(1);
        let (dw, dh) = ((w / 3).max(2) & !1, (h / 3).max(2) & !1);
        // The strip holds at least four text lines.
        let strip = dh.max(4 * (GLYPH + 2) * scale + 4 * scale);
        let (width, height) = (even(w + h), even(h + strip));
        Layout {
            width,
            height,
            scale,
            rgb: Rect { x: 0, y: 0, w, h },
            map: Rect { x: w as i32, y: 0, w: width - w, h },
            depth: Rect { x: 0, y: h as i32, w: dw, h: dh },
            text: Rect { x: dw as i32, y: h as i32, w: width - dw, h: height - h },
        }
    }
}

/// The per-episode facts the text strip shows.
#[derive(Clone, Debug, Default)]
pub struct EpisodeInfo {
    /// `<scene>:<episode>`.
    pub key: String,
    pub agent: String,
    /// ON / IIN / TN.
    pub task: String,
    /// Goal category, or the description (TN).
    pub goal: String,
    pub max_steps: u32,
    pub success_distance: f32,
    pub depth_range: (f32, f32),
    /// Category of each instance id, for goal box labels.
    pub categories: std::collections::HashMap<u32, String>,
    /// IIN: the goal image, drawn at the strip's right end.
    pub goal_image: Option<RgbImage>,
    /// The episode's goal positions in the episode frame (x, z; [`api::AgentPose`]'s frame), on the
    /// start floor: drawn on the agent's map when its overlay gives a [`MapFrame`].
    pub truth_goals: Vec<glam::Vec2>,
    /// The goals' view points, likewise.
    pub truth_view_points: Vec<glam::Vec2>,
}

/// Ground-truth goal instances (from the instance-id buffer).
pub const GOAL_BOX: Rgb = [60, 235, 90];
/// The agent's own detections ([`api::DebugOverlay`]).
pub const DET_BOX: Rgb = [255, 215, 40];
/// The agent's detection of its current target.
pub const TARGET_BOX: Rgb = [255, 60, 220];
/// The RGB panel's legend.
pub const RGB_LEGEND: [(Rgb, &str); 3] = [(GOAL_BOX, "goal (truth)"), (DET_BOX, "detection"), (TARGET_BOX, "target")];
/// The episode's goal positions on the agent's map (a white-outlined cross; the RGB panel's truth green).
pub const TRUTH_GOAL: Rgb = GOAL_BOX;
/// The goals' view points on the agent's map (small dots; habitat's lie on a dense grid around each goal).
pub const TRUTH_VIEW: Rgb = [0, 160, 120];
/// What the compositor adds to the agent's map legend when it draws the truth.
pub const TRUTH_LEGEND: [(Rgb, &str); 2] = [(TRUTH_GOAL, "goal (truth, cross)"), (TRUTH_VIEW, "goal view points")];
/// Far end of the depth colour map (metres), whatever the sensor's range.
pub const DEPTH_DISPLAY_MAX_M: f32 = 10.0;
const WHITE: Rgb = [235, 235, 235];
/// Behind the panels where they leave room.
const PANEL_BG: Rgb = [12, 12, 16];
const GREY: Rgb = [150, 150, 160];

/// Draws frames; keeps the depth colour table.
pub struct Compositor {
    pub layout: Layout,
    lut: [Rgb; 256],
}

/// The strategy an agent reported in this step's events (`"strategy": "…"` in any event object), if any.
pub fn strategy_of(events: &[serde_json::Value]) -> Option<String> {
    events.iter().rev().find_map(|e| e.get("strategy").and_then(|s| s.as_str()).map(str::to_string))
}

fn outcome_text(o: Outcome) -> (&'static str, Rgb) {
    match o {
        Outcome::Success => ("SUCCESS", [70, 230, 100]),
        Outcome::StoppedFar => ("STOPPED FAR", [255, 120, 60]),
        Outcome::Timeout => ("TIMEOUT", [255, 120, 60]),
        Outcome::TimeLimit => ("TIME LIMIT", [255, 120, 60]),
        Outcome::AgentError => ("AGENT ERROR", [255, 60, 60]),
        Outcome::UnreachableGoal => ("UNREACHABLE GOAL", [255, 60, 60]),
        Outcome::HarnessError => ("HARNESS ERROR", [255, 60, 60]),
    }
}

/// Where the agent map's legend goes (its top-left corner): the corner of the panel `m` where it hides the
/// least of the map — the fewest pixels that differ from the map image's commonest colour (its unknown space)
/// and from the panel's background — among bottom right (preferred on a tie), bottom left and top right (the
/// title is top left).
fn legend_corner(c: &Canvas, m: Rect, s: i32, img: &RgbImage, legend: &[(Rgb, &str)]) -> (i32, i32) {
    let lh = legend.len() as i32 * (GLYPH as i32 + 2);
    let lw = legend.iter().map(|(_, n)| text_width(n, 1) as i32).max().unwrap_or(0) + 11;
    let pad = 4 * s;
    let (xr, xl) = (m.x + m.w as i32 - 16 - lw, m.x + pad);
    let (yb, yt) = (m.y + m.h as i32 - pad - lh, m.y + pad);
    let mut counts = std::collections::BTreeMap::<Rgb, u32>::new();
    for p in img.rgb.chunks_exact(3).step_by(7) {
        *counts.entry([p[0], p[1], p[2]]).or_default() += 1;
    }
    let common = counts.iter().max_by_key(|&(col, n)| (*n, std::cmp::Reverse(*col))).map(|(col, _)| *col);
    let busy = |x: i32, y: i32| {
        let mut n = 0;
        for py in (y.max(m.y)..(y + lh).min(m.y + m.h as i32)).step_by(2) {
            for px in (x.max(m.x)..(x + lw).min(m.x + m.w as i32)).step_by(2) {
                let col = c.get(px as u32, py as u32);
                n += (Some(col) != common && col != PANEL_BG) as u32;
            }
        }
        n
    };
    let mut best = ((xr, yb), busy(xr, yb));
    for at in [(xl, yb), (xr, yt)] {
        let b = busy(at.0, at.1);
        if b < best.1 {
            best = (at, b);
        }
    }
    best.0
}

impl Compositor {
    pub fn new(obs_w: u32, obs_h: u32) -> Compositor {
        Compositor { layout: Layout::new(obs_w, obs_h), lut: turbo_lut() }
    }

    /// Draw one frame into `c` (sized by the layout). `strategy` is the latest the agent reported.
    pub fn compose(&self, c: &mut Canvas, f: &StepFrame, info: &EpisodeInfo, map: &HarnessMap, strategy: Option<&str>) {
        let l = &self.layout;
        let s = l.scale;
        let bg = PANEL_BG;
        // Backgrounds only where the panels below do not cover every pixel.
        for r in [l.map, l.text] {
            c.fill_rect(r.x, r.y, r.w as i32, r.h as i32, bg);
        }
        c.fill_rect(0, l.depth.y + l.depth.h as i32, l.depth.w as i32, l.height as i32, bg);
        let fr = f.frame;
        // RGB with the goal instances' visible extent boxed.
        if fr.rgb.len() == (fr.width * fr.height * 3) as usize && (fr.width, fr.height) == (l.rgb.w, l.rgb.h) {
            c.blit(&fr.rgb, fr.width, fr.height, l.rgb.x, l.rgb.y);
        } else {
            c.fill_rect(l.rgb.x, l.rgb.y, l.rgb.w as i32, l.rgb.h as i32, bg);
            c.blit_fit(&fr.rgb, fr.width, fr.height, l.rgb.x, l.rgb.y, l.rgb.w, l.rgb.h);
        }
        self.goal_boxes(c, f, info);
        self.agent_boxes(c, f);
        c.label(l.rgb.x + 4 * s as i32, l.rgb.y + 4 * s as i32, "RGB", s, WHITE);
        // Legend of the box colours, bottom left.
        {
            let mut ly = l.rgb.y + l.rgb.h as i32 - 3 - RGB_LEGEND.len() as i32 * (GLYPH as i32 + 2);
            for (col, name) in RGB_LEGEND {
                c.fill_rect(l.rgb.x + 3, ly, 7, 7, col);
                c.label(l.rgb.x + 13, ly, name, 1, WHITE);
                ly += GLYPH as i32 + 2;
            }
        }
        // Depth as a colour map.
        self.depth_panel(c, f, info);
        // Map: the agent's own when it offers one, else the harness's.
        let m = l.map;
        match &f.agent_map {
            Some(img) if img.width > 0 && img.height > 0 => {
                c.blit_fit(&img.rgb, img.width, img.height, m.x, m.y, m.w, m.h);
                c.label(m.x + 4 * s as i32, m.y + 4 * s as i32, "map (agent)", s, WHITE);
                if let Some(o) = &f.agent_overlay {
                    // Labels at blit_fit's scale and offset.
                    let k = (m.w as f32 / img.width as f32).min(m.h as f32 / img.height as f32);
                    let (tw, th) = (((img.width as f32 * k) as u32).max(1), ((img.height as f32 * k) as u32).max(1));
                    let (ox, oy) = (m.x + (m.w - tw.min(m.w)) as i32 / 2, m.y + (m.h - th.min(m.h)) as i32 / 2);
                    for lb in &o.map_labels {
                        let (x, y) = (ox as f32 + lb.xy[0] * k, oy as f32 + lb.xy[1] * k);
                        c.label(x as i32 + 4, y as i32 - 4, &lb.text, 1, lb.colour);
                    }
                    let mut legend: Vec<(Rgb, &str)> = o.map_legend.iter().map(|(c, n)| (*c, n.as_str())).collect();
                    if let Some(mf) = &o.map_frame {
                        self.truth_on_agent_map(c, info, mf, (ox as f32, oy as f32), k);
                        legend.extend(TRUTH_LEGEND);
                    }
                    let (bx, mut ly) = legend_corner(c, m, s as i32, img, &legend);
                    for (col, name) in legend {
                        // A grey rim, so black (obstacles) shows too.
                        c.fill_rect(bx, ly - 1, 9, 9, [120, 120, 130]);
                        c.fill_rect(bx + 1, ly, 7, 7, col);
                        c.label(bx + 11, ly, name, 1, WHITE);
                        ly += GLYPH as i32 + 2;
                    }
                }
            }
            _ => {
                let (ox, oy) = (m.x + (m.w as i32 - map.width as i32) / 2, m.y + (m.h as i32 - map.height as i32) / 2);
                map.draw(c, ox, oy, &f.state);
                c.label(m.x + 4 * s as i32, m.y + 4 * s as i32, "map (harness)", s, WHITE);
                let mut ly = m.y + m.h as i32 - 4 * s as i32 - (LEGEND.len() as i32) * (GLYPH as i32 + 2);
                for (col, name) in LEGEND {
                    let lx = m.x + m.w as i32 - text_width(name, 1) as i32 - 16;
                    c.fill_rect(lx - 10, ly, 7, 7, col);
                    c.label(lx, ly, name, 1, WHITE);
                    ly += GLYPH as i32 + 2;
                }
            }
        }
        // Separators.
        c.fill_rect(m.x, 0, 1, l.rgb.h as i32, [60, 60, 70]);
        c.fill_rect(0, l.rgb.h as i32, l.width as i32, 1, [60, 60, 70]);
        c.fill_rect(l.text.x, l.text.y, 1, l.text.h as i32, [60, 60, 70]);
        self.text_strip(c, f, info, strategy);
    }

    /// The episode's goals (white-outlined crosses) and view points (dots) on the agent's map, drawn at the map
    /// image's panel scale `k` with its top-left at `origin`, through the agent's [`MapFrame`]; clipped to the
    /// map panel.
    fn truth_on_agent_map(&self, c: &mut Canvas, info: &EpisodeInfo, mf: &MapFrame, origin: (f32, f32), k: f32) {
        let m = self.layout.map;
        let s = self.layout.scale as i32;
        let mut fill = |x: i32, y: i32, w: i32, h: i32, col: Rgb| {
            let (x0, y0) = (x.max(m.x), y.max(m.y));
            let (x1, y1) = ((x + w).min(m.x + m.w as i32), (y + h).min(m.y + m.h as i32));
            if x1 > x0 && y1 > y0 {
                c.fill_rect(x0, y0, x1 - x0, y1 - y0, col);
            }
        };
        let at = |p: &glam::Vec2| {
            let [u, v] = mf.pixel(p.x, p.y);
            ((origin.0 + u * k).floor() as i32, (origin.1 + v * k).floor() as i32)
        };
        for p in &info.truth_view_points {
            let (x, y) = at(p);
            fill(x - s / 2, y - s / 2, s + 1, s + 1, TRUTH_VIEW);
        }
        // Crosses: arms 5s long either side, 2s + 1 wide, over a white rim one pixel wider all round.
        let (a, t) = (5 * s, s);
        for p in &info.truth_goals {
            let (x, y) = at(p);
            fill(x - a - 1, y - t - 1, 2 * a + 3, 2 * t + 3, WHITE);
            fill(x - t - 1, y - a - 1, 2 * t + 3, 2 * a + 3, WHITE);
        }
        for p in &info.truth_goals {
            let (x, y) = at(p);
            fill(x - a, y - t, 2 * a + 1, 2 * t + 1, TRUTH_GOAL);
            fill(x - t, y - a, 2 * t + 1, 2 * a + 1, TRUTH_GOAL);
        }
    }

    fn goal_boxes(&self, c: &mut Canvas, f: &StepFrame, info: &EpisodeInfo) {
        let fr = f.frame;
        if f.goal_ids.is_empty() || fr.instance.len() != (fr.width * fr.height) as usize {
            return;
        }
        // Bounding box of each goal instance's visible pixels.
        let mut boxes: Vec<(u32, [u32; 4], u32)> = Vec::new();
        let max_id = f.goal_ids.iter().copied().max().unwrap_or(0);
        let mut is_goal = vec![false; max_id as usize + 1];
        for &g in f.goal_ids {
            is_goal[g as usize] = true;
        }
        for (i, &id) in fr.instance.iter().enumerate() {
            if id == 0 || id > max_id || !is_goal[id as usize] {
                continue;
            }
            let (x, y) = (i as u32 % fr.width, i as u32 / fr.width);
            match boxes.iter_mut().find(|b| b.0 == id) {
                Some(b) => {
                    b.1 = [b.1[0].min(x), b.1[1].min(y), b.1[2].max(x), b.1[3].max(y)];
                    b.2 += 1;
                }
                None => boxes.push((id, [x, y, x, y], 1)),
            }
        }
        let s = self.layout.scale as i32;
        let min_px = (fr.width * fr.height / 4000).max(4);
        let mut placed: Vec<(i32, i32, i32, i32)> = Vec::new();
        for (id, b, n) in boxes {
            if n < min_px {
                continue;
            }
            let (x, y) = (self.layout.rgb.x + b[0] as i32, self.layout.rgb.y + b[1] as i32);
            let (w, h) = ((b[2] - b[0] + 1) as i32, (b[3] - b[1] + 1) as i32);
            c.rect(x - s, y - s, w + 2 * s, h + 2 * s, 2 * s, GOAL_BOX);
            let name = info.categories.get(&id).map(String::as_str).unwrap_or("goal");
            let text = format!("goal: {name} #{id}");
            let tw = text_width(&text, s as u32) as i32;
            let mut ty = if y - s - 10 * s >= 0 { y - s - 10 * s } else { y + s + 2 };
            // Labels of neighbouring boxes stack instead of overlapping.
            while placed.iter().any(|&(px, py, pw, ph)| x < px + pw && px < x + tw && ty < py + ph && py < ty + 10 * s) {
                ty += 10 * s;
            }
            placed.push((x, ty, tw, 10 * s));
            c.label(x, ty, &text, s as u32, GOAL_BOX);
        }
    }

    /// The agent's detections ([`api::DebugOverlay::boxes`]): yellow boxes with `category score`,
    /// the current target's magenta and thicker, labelled `TARGET`. Drawn when the frame is shown unscaled.
    fn agent_boxes(&self, c: &mut Canvas, f: &StepFrame) {
        let (Some(o), fr, r) = (&f.agent_overlay, f.frame, self.layout.rgb) else { return };
        if (fr.width, fr.height) != (r.w, r.h) {
            return;
        }
        let s = self.layout.scale as i32;
        // Targets last, so they are on top.
        let mut boxes: Vec<_> = o.boxes.iter().collect();
        boxes.sort_by_key(|b| b.target);
        for b in boxes {
            let [x0, y0, x1, y1] = b.bbox;
            let (x0, y0, x1, y1) = (x0.min(r.w) as i32, y0.min(r.h) as i32, x1.min(r.w) as i32, y1.min(r.h) as i32);
            if x1 <= x0 || y1 <= y0 {
                continue;
            }
            let (col, t) = if b.target { (TARGET_BOX, 2 * s) } else { (DET_BOX, s) };
            c.rect(r.x + x0, r.y + y0, x1 - x0, y1 - y0, t, col);
            let text = if b.target { format!("TARGET {} {:.2}", b.label, b.score) } else { format!("{} {:.2}", b.label, b.score) };
            // Inside the box's bottom edge (the truth label sits above the box).
            let ty = (r.y + y1 - t - (GLYPH as i32 + 1) * s).max(r.y + y0 + t);
            // Kept inside the panel (a box at the right edge would clip its label).
            let tx = (r.x + x0 + t + s).min(r.x + r.w as i32 - text_width(&text, s as u32) as i32 - s).max(r.x + s);
            c.label(tx, ty, &text, s as u32, col);
        }
    }

    fn depth_panel(&self, c: &mut Canvas, f: &StepFrame, info: &EpisodeInfo) {
        let r = self.layout.depth;
        let fr = f.frame;
        if fr.depth.len() != (fr.width * fr.height) as usize || fr.width == 0 {
            return;
        }
        // Colours span the sensor's range, capped at 10 m: indoors, a 30 m range would leave every wall blue.
        let (lo, hi) = (info.depth_range.0, info.depth_range.1.min(DEPTH_DISPLAY_MAX_M).max(info.depth_range.0 + 0.5));
        let span = (hi - lo).max(1e-3);
        for ty in 0..r.h {
            let sy = ((ty as f32 + 0.5) * fr.height as f32 / r.h as f32) as u32;
            for tx in 0..r.w {
                let sx = ((tx as f32 + 0.5) * fr.width as f32 / r.w as f32) as u32;
                let d = fr.depth[(sy.min(fr.height - 1) * fr.width + sx.min(fr.width - 1)) as usize];
                let col = if d <= 0.0 { [0, 0, 0] } else { self.lut[(((d - lo) / span).clamp(0.0, 1.0) * 255.0) as usize] };
                c.put(r.x + tx as i32, r.y + ty as i32, col);
            }
        }
        c.label(r.x + 3, r.y + 3, &format!("depth {lo:.1}-{hi:.0} m"), 1, WHITE);
    }

    fn text_strip(&self, c: &mut Canvas, f: &StepFrame, info: &EpisodeInfo, strategy: Option<&str>) {
        let r = self.layout.text;
        let s = self.layout.scale;
        let line_h = ((GLYPH + 2) * s) as i32;
        let pad = 4 * s as i32;
        // IIN goal image at the right end.
        let mut text_w = r.w as i32 - 2 * pad;
        if let Some(img) = &info.goal_image {
            let ih = r.h - 2 * pad as u32 - line_h as u32;
            let iw = (ih as f32 * img.width as f32 / img.height.max(1) as f32) as u32;
            if iw > 0 && (iw as i32) < text_w / 2 {
                let ix = r.x + r.w as i32 - pad - iw as i32;
                c.blit_fit(&img.rgb, img.width, img.height, ix, r.y + pad + line_h, iw, ih);
                c.text(ix, r.y + pad, "goal image", 1, GREY);
                text_w -= iw as i32 + pad;
            }
        }
        let max_chars = (text_w / (GLYPH * s) as i32).max(8) as usize;
        let dist = if f.distance_to_goal.is_finite() { format!("{:.2} m", f.distance_to_goal) } else { "inf".into() };
        let (status, status_col) = match f.outcome {
            Some(o) => outcome_text(o),
            None => ("running", WHITE),
        };
        let action = f.action.map(|a| a.name()).unwrap_or("(end)");
        let mut lines: Vec<(String, Rgb)> = vec![
            (format!("step {}/{}  action: {action}", f.step, info.max_steps), WHITE),
            (format!("distance to goal: {dist}  (success < {:.1} m)", info.success_distance), WHITE),
            (format!("outcome: {status}"), status_col),
        ];
        if let Some(st) = strategy {
            lines.push((format!("strategy: {st}"), [120, 200, 255]));
        }
        if let Some(t) = f.agent_overlay.as_ref().and_then(|o| o.text.as_deref()) {
            lines.push((t.to_string(), TARGET_BOX));
        }
        // The goal before the events and counters: lines that do not fit are dropped from the end.
        for g in wrap(&format!("goal ({}): {}", info.task, info.goal), max_chars) {
            lines.push((g, [255, 210, 120]));
        }
        let names: Vec<&str> = f.events.iter().filter_map(|e| e.get("event").and_then(|v| v.as_str())).collect();
        if !names.is_empty() {
            lines.push((format!("events: {}", names.join(", ")), [120, 200, 255]));
        }
        lines.push((format!("collisions {}{}  path {:.2} m", f.collisions, if f.collided { " (bump)" } else { "" }, f.path_length), GREY));
        lines.push((format!("{}  agent {}", info.key, info.agent), GREY));
        let fit = ((r.h as i32 - 2 * pad) / line_h).max(1) as usize;
        for (k, (t, col)) in lines.iter().take(fit).enumerate() {
            let t: String = t.chars().take(max_chars).collect();
            c.text(r.x + pad, r.y + pad + k as i32 * line_h, &t, s, *col);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layouts_are_even_and_panels_fit() {
        for (w, h) in [(640, 480), (160, 120), (256, 256), (321, 241)] {
            let l = Layout::new(w, h);
            assert_eq!((l.width % 2, l.height % 2), (0, 0), "{w}x{h}: {l:?}");
            for r in [l.rgb, l.map, l.depth, l.text] {
                assert!(r.x >= 0 && r.y >= 0 && r.x as u32 + r.w <= l.width && r.y as u32 + r.h <= l.height, "{w}x{h}: {r:?}");
            }
            assert!(l.map.w >= h, "the map is at least H wide");
        }
        assert_eq!((Layout::new(640, 480).width, Layout::new(640, 480).height), (1120, 640));
    }

    fn step_frame<'a>(fr: &'a sim::sensor::Frame, goal_ids: &'a [u32], overlay: Option<api::DebugOverlay>) -> StepFrame<'a> {
        StepFrame {
            step: 3,
            frame: fr,
            state: Default::default(),
            action: None,
            distance_to_goal: 1.0,
            collided: false,
            collisions: 0,
            path_length: 0.0,
            goal_ids,
            events: &[],
            agent_map: None,
            agent_overlay: overlay,
            outcome: None,
        }
    }

    #[test]
    fn overlay_boxes_are_drawn_in_their_colours_at_their_pixels() {
        use api::{DebugOverlay, OverlayBox};
        let (w, h) = (160u32, 120u32);
        let comp = Compositor::new(w, h);
        let l = comp.layout;
        // A grey frame; instance 7 (the goal) covers x 100..130, y 20..50.
        let mut fr = sim::sensor::Frame {
            width: w,
            height: h,
            rgb: vec![90; (w * h * 3) as usize],
            depth: vec![2.0; (w * h) as usize],
            instance: vec![0; (w * h) as usize],
        };
        for y in 20..50 {
            for x in 100..130 {
                fr.instance[(y * w + x) as usize] = 7;
            }
        }
        let ov = DebugOverlay {
            boxes: vec![
                OverlayBox { bbox: [10, 30, 50, 90], label: "chair".into(), score: 0.9, target: true },
                OverlayBox { bbox: [60, 10, 80, 40], label: "sofa".into(), score: 0.5, target: false },
            ],
            text: Some("target: chair".into()),
            ..Default::default()
        };
        let goal_ids = [7u32];
        let f = step_frame(&fr, &goal_ids, Some(ov));
        let mut c = Canvas::new(l.width, l.height, [0, 0, 0]);
        c.blit(&fr.rgb, w, h, 0, 0);
        let info = EpisodeInfo { categories: [(7, "chair".to_string())].into_iter().collect(), ..Default::default() };
        comp.goal_boxes(&mut c, &f, &info);
        comp.agent_boxes(&mut c, &f);
        // Target: magenta outline 2 px thick on every edge (scale 1 at 120 rows), the inside untouched.
        for (x, y) in [(10, 30), (11, 31), (49, 60), (30, 89), (30, 30), (48, 88)] {
            assert_eq!(c.get(x, y), TARGET_BOX, "target outline at ({x}, {y})");
        }
        assert_eq!(c.get(30, 60), [90, 90, 90], "inside the target box");
        assert_ne!(c.get(9, 60), TARGET_BOX, "just left of the target box");
        assert_ne!(c.get(51, 60), TARGET_BOX, "just right of the target box");
        // Other detection: yellow, 1 px.
        for (x, y) in [(60, 10), (79, 25), (70, 39)] {
            assert_eq!(c.get(x, y), DET_BOX, "detection outline at ({x}, {y})");
        }
        assert_eq!(c.get(61, 25), [90, 90, 90], "a 1-pixel outline");
        // Ground truth: green, around the instance's pixels (one pixel out, 2 px thick).
        for (x, y) in [(99, 45), (130, 45), (115, 19), (115, 50)] {
            assert_eq!(c.get(x, y), GOAL_BOX, "truth box at ({x}, {y})");
        }
        // No overlay, no agent boxes.
        let f = step_frame(&fr, &goal_ids, None);
        let mut c2 = Canvas::new(l.width, l.height, [0, 0, 0]);
        c2.blit(&fr.rgb, w, h, 0, 0);
        comp.agent_boxes(&mut c2, &f);
        assert_eq!(c2.get(10, 30), [90, 90, 90]);
        // A box past the frame's edge is clipped, not a panic, and its label is moved inside the RGB panel.
        let f = step_frame(
            &fr,
            &goal_ids,
            Some(DebugOverlay { boxes: vec![OverlayBox { bbox: [150, 100, 400, 400], label: "x".into(), score: 1.0, target: false }], ..Default::default() }),
        );
        comp.agent_boxes(&mut c2, &f);
        assert_eq!((c2.get(150, 100), c2.get(159, 105)), (DET_BOX, DET_BOX));
        assert!((160..l.width).all(|x| (100..120).all(|y| c2.get(x, y) == [0, 0, 0])), "nothing drawn right of the RGB panel");
        assert!((100..150).any(|x| c2.get(x, 112) == DET_BOX), "the label moved left, into the panel");
    }

    #[test]
    fn truth_goals_land_on_the_agent_map_through_its_frame() {
        use crate::recorder::on_floor_in_frame;
        use api::EpisodeFrame;
        use api::{DebugOverlay, MapFrame};
        use glam::Vec3;
        let (w, h) = (160u32, 120u32);
        let comp = Compositor::new(w, h);
        let l = comp.layout;
        assert_eq!((l.map.x, l.map.y, l.map.w, l.map.h, l.scale), (160, 0, 120, 120, 1));
        // The start at world (2, 0, 3) yawed 90° (facing −X): the frame's forward (−z) is world −X and its +x
        // (right) world −Z.
        let frame = EpisodeFrame::new(Vec3::new(2.0, 0.0, 3.0), std::f32::consts::FRAC_PI_2);
        // A goal 2 m ahead, one 3.2 m to the left of the start (it falls just left of the map panel), one on
        // another floor; a view point 1 m ahead and 1 m to the left.
        let goals = [Vec3::new(0.0, 0.5, 3.0), Vec3::new(2.0, 0.0, 6.2), Vec3::new(0.0, 3.0, 3.0)];
        let views = [Vec3::new(1.0, 0.0, 4.0)];
        let (tg, tv) = (on_floor_in_frame(&frame, &goals), on_floor_in_frame(&frame, &views));
        assert_eq!(tg.len(), 2, "the goal 3 m up is not on the start floor");
        for (got, want) in [(tg[0], [0.0, -2.0]), (tg[1], [-3.2, 0.0]), (tv[0], [-1.0, -1.0])] {
            assert!((got - glam::Vec2::from(want)).length() < 1e-5, "{got} vs {want:?}");
        }
        // A 60×60 agent map (k = 2 on the 120-pixel panel), 0.1 m a pixel, the start at pixel (30, 40).
        let img = RgbImage { width: 60, height: 60, rgb: vec![150; 60 * 60 * 3] };
        let mf = MapFrame { origin_px: [30.0, 40.0], px_per_m_x: [10.0, 0.0], px_per_m_z: [0.0, 10.0] };
        let fr = sim::sensor::Frame {
            width: w,
            height: h,
            rgb: vec![90; (w * h * 3) as usize],
            depth: vec![2.0; (w * h) as usize],
            instance: vec![0; (w * h) as usize],
        };
        let floor = [
            [Vec3::new(-5.0, 0.0, -5.0), Vec3::new(5.0, 0.0, 5.0), Vec3::new(5.0, 0.0, -5.0)],
            [Vec3::new(-5.0, 0.0, -5.0), Vec3::new(-5.0, 0.0, 5.0), Vec3::new(5.0, 0.0, 5.0)],
        ];
        let nav = sim::nav::NavMesh::build(&floor, &Default::default()).unwrap();
        let hmap = HarnessMap::new(&nav, Vec3::ZERO, &[], &[], 120, 120);
        let info = EpisodeInfo { truth_goals: tg, truth_view_points: tv, ..Default::default() };
        let draw = |map_frame: Option<MapFrame>| {
            let mut f = step_frame(&fr, &[], Some(DebugOverlay { map_frame, ..Default::default() }));
            f.agent_map = Some(img.clone());
            let mut c = Canvas::new(l.width, l.height, [0, 0, 0]);
            comp.compose(&mut c, &f, &info, &hmap, None);
            c
        };
        let c = draw(Some(mf));
        // Goal 1: map pixel (30, 20) → panel (160 + 60, 40): a green cross 5 px each way, white-rimmed.
        for (x, y) in [(220, 40), (215, 40), (225, 40), (220, 35), (220, 45), (221, 41)] {
            assert_eq!(c.get(x, y), TRUTH_GOAL, "goal cross at ({x}, {y})");
        }
        for (x, y) in [(226, 40), (214, 40), (220, 46), (222, 42)] {
            assert_eq!(c.get(x, y), WHITE, "cross rim at ({x}, {y})");
        }
        assert_eq!(c.get(230, 40), [150, 150, 150], "the map beside the cross");
        // View point: map pixel (20, 30) → panel (200, 60), a 2×2 dot at scale 1.
        assert_eq!((c.get(200, 60), c.get(201, 61)), (TRUTH_VIEW, TRUTH_VIEW));
        assert_eq!((c.get(199, 60), c.get(202, 60)), ([150, 150, 150], [150, 150, 150]));
        // Goal 2: map pixel (−2, 40) → panel (156, 80): clipped at the panel's left edge (x 160, under the
        // separator), the RGB untouched.
        assert_eq!((c.get(161, 80), c.get(162, 80)), (TRUTH_GOAL, WHITE));
        assert!((150..160).all(|x| c.get(x, 80) == [90, 90, 90]), "nothing drawn on the RGB panel");
        // The legend names them (its swatches are the only view-point colour outside the dot).
        let view_px = (0..l.height).flat_map(|y| (0..l.width).map(move |x| (x, y))).filter(|&(x, y)| c.get(x, y) == TRUTH_VIEW).count();
        assert_eq!(view_px, 4 + 49, "a 2×2 dot and a 7×7 legend swatch");
        // Without a map frame the agent's map shows no truth.
        let c = draw(None);
        assert_eq!((c.get(220, 40), c.get(200, 60)), ([150, 150, 150], [150, 150, 150]));
        assert!(!(0..l.height).any(|y| (0..l.width).any(|x| c.get(x, y) == TRUTH_VIEW)));
    }

    #[test]
    fn agent_map_legend_goes_to_the_corner_that_hides_the_least() {
        let m = Rect { x: 100, y: 0, w: 300, h: 300 };
        let img = RgbImage { width: 10, height: 10, rgb: vec![150; 300] };
        let legend = [([1, 2, 3], "frontier"), ([4, 5, 6], "goal (truth)")];
        let mut c = Canvas::new(400, 300, [150, 150, 150]);
        // All unknown: bottom right, right-aligned 16 px from the edge.
        let lw = text_width("goal (truth)", 1) as i32 + 11;
        assert_eq!(legend_corner(&c, m, 1, &img, &legend), (400 - 16 - lw, 300 - 4 - 20));
        // Map drawn at the bottom right: bottom left; there too: top right.
        c.fill_rect(250, 200, 150, 100, [245, 245, 245]);
        assert_eq!(legend_corner(&c, m, 1, &img, &legend), (104, 276));
        c.fill_rect(100, 200, 150, 100, [245, 245, 245]);
        assert_eq!(legend_corner(&c, m, 1, &img, &legend), (400 - 16 - lw, 4));
    }

    #[test]
    fn strategy_is_read_from_any_event() {
        let ev = vec![serde_json::json!({"kind": "vlm"}), serde_json::json!({"strategy": "explore"})];
        assert_eq!(strategy_of(&ev).as_deref(), Some("explore"));
        assert_eq!(strategy_of(&[]), None);
    }
}
