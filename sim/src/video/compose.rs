//! The video frame: panels laid out around the observation.
//!
//! ```text
//! +------------------------+-------------+
//! | RGB  (W×H)             | top-down    |
//! | goal boxes drawn       | map (H×H)   |
//! +----------+-------------+-------------+
//! | depth    | text: step, action, strategy, distance, outcome
//! | (W/3×H/3)|
//! +----------+---------------------------+
//! ```

use super::canvas::{text_width, turbo_lut, wrap, Canvas, Rgb, GLYPH};
use super::map::{HarnessMap, LEGEND};
use crate::harness::runner::{Outcome, StepFrame};
use crate::harness::RgbImage;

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
}

const GOAL_BOX: Rgb = [60, 235, 90];
/// Far end of the depth colour map (metres), whatever the sensor's range.
pub const DEPTH_DISPLAY_MAX_M: f32 = 10.0;
const WHITE: Rgb = [235, 235, 235];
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
        Outcome::AgentError => ("AGENT ERROR", [255, 60, 60]),
        Outcome::UnreachableGoal => ("UNREACHABLE GOAL", [255, 60, 60]),
        Outcome::HarnessError => ("HARNESS ERROR", [255, 60, 60]),
    }
}

impl Compositor {
    pub fn new(obs_w: u32, obs_h: u32) -> Compositor {
        Compositor { layout: Layout::new(obs_w, obs_h), lut: turbo_lut() }
    }

    /// Draw one frame into `c` (sized by the layout). `strategy` is the latest the agent reported.
    pub fn compose(&self, c: &mut Canvas, f: &StepFrame, info: &EpisodeInfo, map: &HarnessMap, strategy: Option<&str>) {
        let l = &self.layout;
        let s = l.scale;
        let bg = [12, 12, 16];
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
        c.label(l.rgb.x + 4 * s as i32, l.rgb.y + 4 * s as i32, "RGB", s, WHITE);
        // Depth as a colour map.
        self.depth_panel(c, f, info);
        // Map: the agent's own when it offers one, else the harness's.
        let m = l.map;
        match &f.agent_map {
            Some(img) if img.width > 0 && img.height > 0 => {
                c.blit_fit(&img.rgb, img.width, img.height, m.x, m.y, m.w, m.h);
                c.label(m.x + 4 * s as i32, m.y + 4 * s as i32, "map (agent)", s, WHITE);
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
        let names: Vec<&str> = f.events.iter().filter_map(|e| e.get("event").and_then(|v| v.as_str())).collect();
        if !names.is_empty() {
            lines.push((format!("events: {}", names.join(", ")), [120, 200, 255]));
        }
        lines.push((format!("collisions {}{}  path {:.2} m", f.collisions, if f.collided { " (bump)" } else { "" }, f.path_length), GREY));
        for g in wrap(&format!("goal ({}): {}", info.task, info.goal), max_chars) {
            lines.push((g, [255, 210, 120]));
        }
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

    #[test]
    fn strategy_is_read_from_any_event() {
        let ev = vec![serde_json::json!({"kind": "vlm"}), serde_json::json!({"strategy": "explore"})];
        assert_eq!(strategy_of(&ev).as_deref(), Some("explore"));
        assert_eq!(strategy_of(&[]), None);
    }
}
