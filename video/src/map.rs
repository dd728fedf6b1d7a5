//! The harness's top-down map panel, used when the agent offers no map of its own: the navmesh of the start floor
//! (navigable vs not), the area seen so far (depth back-projected), the trajectory, the start, the goal objects and
//! their view points, and the agent with its heading.

use super::canvas::{Canvas, Rgb};
use glam::Vec3;
use sim::body::BodyState;
use sim::nav::NavMesh;
use sim::sensor::{Frame, SensorSpec};

const BG: Rgb = [38, 40, 48];
const NAV: Rgb = [120, 124, 132];
const NAV_SEEN: Rgb = [196, 214, 232];
const SEEN: Rgb = [70, 80, 100];
const TRAJ: Rgb = [40, 110, 255];
const START: Rgb = [40, 200, 80];
const GOAL: Rgb = [235, 50, 50];
const VIEW: Rgb = [255, 150, 40];
const AGENT: Rgb = [255, 230, 40];

/// Everything static about the map plus the per-episode state (seen mask, trajectory).
#[derive(Clone, Debug)]
pub struct HarnessMap {
    pub width: u32,
    pub height: u32,
    /// World x, z at the panel's top-left corner and pixels per metre (x right, +z down: −Z, "forward", is up).
    x0: f32,
    z0: f32,
    ppm: f32,
    nav: Vec<bool>,
    seen: Vec<bool>,
    /// The navigable / seen colours, kept up to date by `mark`.
    base: Vec<u8>,
    trajectory: Vec<(f32, f32)>,
    start: (f32, f32),
    goals: Vec<(f32, f32)>,
    view_points: Vec<(f32, f32)>,
    floor_y: f32,
    scale: u32,
}

/// Navmesh nodes within this height of the start floor belong to the map.
const FLOOR_BAND_M: f32 = 1.0;

impl HarnessMap {
    /// A `width`×`height` map of the floor at `start`, framing its navigable area, goals and view points.
    pub fn new(nav: &NavMesh, start: Vec3, goals: &[Vec3], view_points: &[Vec3], width: u32, height: u32) -> HarnessMap {
        let floor_y = start.y;
        let cs = nav.settings.cell_size_m;
        let (mut lo, mut hi) = (glam::Vec2::splat(f32::INFINITY), glam::Vec2::splat(f32::NEG_INFINITY));
        for col in 0..nav.dims[0] * nav.dims[1] {
            if nav.col_has_node_near(col, floor_y, FLOOR_BAND_M) {
                let (x, z) = nav.col_xz(col);
                let p = glam::Vec2::new(nav.origin[0] + (x as f32 + 0.5) * cs, nav.origin[1] + (z as f32 + 0.5) * cs);
                lo = lo.min(p);
                hi = hi.max(p);
            }
        }
        let on_floor = |p: &&Vec3| (p.y - floor_y).abs() < 2.0;
        for p in std::iter::once(&start).chain(goals.iter().filter(on_floor)).chain(view_points.iter().filter(on_floor)) {
            lo = lo.min(glam::Vec2::new(p.x, p.z));
            hi = hi.max(glam::Vec2::new(p.x, p.z));
        }
        let margin = 0.6;
        lo -= glam::Vec2::splat(margin);
        hi += glam::Vec2::splat(margin);
        let ext = (hi - lo).max(glam::Vec2::splat(1.0));
        let ppm = (width as f32 / ext.x).min(height as f32 / ext.y);
        // Centre the extent in the panel.
        let x0 = lo.x - (width as f32 / ppm - ext.x) * 0.5;
        let z0 = lo.y - (height as f32 / ppm - ext.y) * 0.5;
        let mut navm = vec![false; (width * height) as usize];
        for py in 0..height {
            for px in 0..width {
                let (wx, wz) = (x0 + (px as f32 + 0.5) / ppm, z0 + (py as f32 + 0.5) / ppm);
                let (cx, cz) = (((wx - nav.origin[0]) / cs).floor() as i32, ((wz - nav.origin[1]) / cs).floor() as i32);
                if let Some(col) = nav.col_of(cx, cz) {
                    navm[(py * width + px) as usize] = nav.col_has_node_near(col, floor_y, FLOOR_BAND_M);
                }
            }
        }
        let xz = |p: &Vec3| (p.x, p.z);
        let base = navm.iter().flat_map(|&n| if n { NAV } else { BG }).collect();
        HarnessMap {
            width,
            height,
            x0,
            z0,
            ppm,
            nav: navm,
            seen: vec![false; (width * height) as usize],
            base,
            trajectory: Vec::new(),
            start: xz(&start),
            goals: goals.iter().filter(on_floor).map(xz).collect(),
            view_points: view_points.iter().filter(on_floor).map(xz).collect(),
            floor_y,
            scale: (height / 240).max(1),
        }
    }

    fn px(&self, x: f32, z: f32) -> (f32, f32) {
        ((x - self.x0) * self.ppm, (z - self.z0) * self.ppm)
    }

    fn mark(&mut self, x: f32, z: f32) {
        let (px, py) = self.px(x, z);
        if px >= 0.0 && py >= 0.0 && (px as u32) < self.width && (py as u32) < self.height {
            let i = (py as u32 * self.width + px as u32) as usize;
            if !self.seen[i] {
                self.seen[i] = true;
                self.base[3 * i..3 * i + 3].copy_from_slice(if self.nav[i] { &NAV_SEEN } else { &SEEN });
            }
        }
    }

    /// Add one observation: the body's position to the trajectory and what the depth image saw to the seen area
    /// (hit points sampled on a 4-pixel grid, plus free space along the middle row's rays).
    pub fn observe(&mut self, state: &BodyState, frame: &Frame, sensor: &SensorSpec) {
        self.trajectory.push((state.position.x, state.position.z));
        let pose = state.camera_pose(sensor);
        let k = sensor.intrinsics();
        let (w, h) = (frame.width, frame.height);
        if frame.depth.len() != (w * h) as usize {
            return;
        }
        let max_d = sensor.max_depth_m;
        for v in (0..h).step_by(4) {
            for u in (0..w).step_by(4) {
                let d = frame.depth[(v * w + u) as usize];
                if d > 0.0 && d <= max_d {
                    let p = pose.position + pose.rotation * k.unproject(u as f32 + 0.5, v as f32 + 0.5, d);
                    if (p.y - self.floor_y).abs() < 2.5 {
                        self.mark(p.x, p.z);
                    }
                }
            }
        }
        let v = h / 2;
        let step_m = 0.5 / self.ppm;
        for u in (0..w).step_by(4) {
            let d = frame.depth[(v * w + u) as usize];
            let d = if d <= 0.0 { max_d } else { d.min(max_d) };
            let end = pose.position + pose.rotation * k.unproject(u as f32 + 0.5, v as f32 + 0.5, d);
            let n = ((end - pose.position).length() / step_m).ceil() as usize;
            for i in 0..=n {
                let p = pose.position.lerp(end, i as f32 / n.max(1) as f32);
                self.mark(p.x, p.z);
            }
        }
    }

    /// Draw the map at `(x, y)` with the agent at `state`.
    pub fn draw(&self, c: &mut Canvas, x: i32, y: i32, state: &BodyState) {
        let s = self.scale as f32;
        c.blit(&self.base, self.width, self.height, x, y);
        let at = |p: (f32, f32)| {
            let (a, b) = self.px(p.0, p.1);
            (a + x as f32, b + y as f32)
        };
        for vp in &self.view_points {
            let (a, b) = at(*vp);
            c.fill_rect(a as i32, b as i32, self.scale as i32, self.scale as i32, VIEW);
        }
        for g in &self.goals {
            let (a, b) = at(*g);
            let r = (3.0 * s) as i32;
            c.fill_rect(a as i32 - r, b as i32 - r, 2 * r + 1, 2 * r + 1, GOAL);
            c.rect(a as i32 - r - 1, b as i32 - r - 1, 2 * r + 3, 2 * r + 3, 1, [255, 255, 255]);
        }
        for w in self.trajectory.windows(2) {
            let (a, b) = (at(w[0]), at(w[1]));
            c.line(a.0, a.1, b.0, b.1, self.scale as i32 + 1, TRAJ);
        }
        let (sx, sy) = at(self.start);
        c.disc(sx, sy, 4.0 * s, START);
        // The agent: a triangle pointing along its heading (−Z forward is up on the map).
        let (ax, ay) = at((state.position.x, state.position.z));
        let yaw = state.yaw_rad;
        let (fx, fy) = (-yaw.sin(), -yaw.cos());
        let (rx, ry) = (-fy, fx);
        // A dart: long nose, swept-back wings and a notch, so the heading reads at a glance.
        let len = 11.0 * s;
        let tip = (ax + fx * len * 0.7, ay + fy * len * 0.7);
        let back = |w: f32| (ax - fx * len * 0.45 + rx * len * w, ay - fy * len * 0.45 + ry * len * w);
        let (l, r) = (back(0.42), back(-0.42));
        let notch = (ax - fx * len * 0.15, ay - fy * len * 0.15);
        c.triangle([tip, l, notch], AGENT);
        c.triangle([tip, notch, r], AGENT);
        for (p, q) in [(tip, l), (l, notch), (notch, r), (r, tip)] {
            c.line(p.0, p.1, q.0, q.1, 1, [0, 0, 0]);
        }
        // Scale bar: 1 m.
        let bar = self.ppm;
        let (bx, by) = (x as f32 + 6.0 * s, y as f32 + self.height as f32 - 8.0 * s);
        if bar < self.width as f32 * 0.5 {
            c.line(bx, by, bx + bar, by, self.scale as i32 + 1, [255, 255, 255]);
            c.text((bx + bar) as i32 + 4, by as i32 - 4 * self.scale as i32, "1 m", self.scale, [255, 255, 255]);
        }
    }
}

/// Legend entries for the harness map (colour, text).
pub const LEGEND: [(Rgb, &str); 5] = [(START, "start"), (TRAJ, "path"), (GOAL, "goal"), (VIEW, "view pts"), (NAV_SEEN, "seen")];
