use super::*;
use api::SensorSpec;

/// Reports one `chair` over the central block of every frame.
struct FixedChair;
impl Detector for FixedChair {
    fn name(&self) -> &str {
        "fixed-chair"
    }
    fn reset(&mut self, _seed: u64) {}
    fn detect(&mut self, obs: &Observation, _oracle: Option<&OracleView>, _vocabulary: &[String]) -> Result<Vec<Detection>, AgentError> {
        let (x0, y0, x1, y1) = (obs.width * 2 / 5, obs.height * 2 / 5, obs.width * 3 / 5, obs.height * 3 / 5);
        let mask = (y0..y1).flat_map(|y| (x0..x1).map(move |x| y * obs.width + x)).collect();
        Ok(vec![Detection { category: "chair".into(), score: 0.8, bbox: [x0, y0, x1, y1], mask }])
    }
}

#[test]
fn stop_distance_follows_the_success_rule() {
    use api::{MeasuredTo, SuccessSpec};
    let mut a = McnavBase::with_detector(AgentConfig::default(), Box::new(FixedChair));
    let mut at = |success: Option<SuccessSpec>| {
        a.reset(&GoalSpec { task: Some(TaskKind::On), category: "chair".into(), success, ..Default::default() }, None).unwrap();
        a.stop_distance_m()
    };
    let views = |d, r| Some(SuccessSpec { distance_m: d, measured_to: MeasuredTo::ViewPoints { radius_m: r } });
    let point = |d| Some(SuccessSpec { distance_m: d, measured_to: MeasuredTo::Point });
    // Reach less the 0.25 m margin; never below half the reach.
    for (s, want) in [(views(0.2, 1.0), 0.95), (views(1.0, 1.0), 1.75), (point(1.0), 0.75), (point(0.2), 0.1), (None, 0.75)] {
        assert!((at(s) - want).abs() < 1e-6, "{s:?}: {}", at(s));
    }
}

/// An agent with no look-around after `steps` turns in front of a flat wall 2 m away.
fn agent_in_front_of_a_wall(steps: u32) -> McnavBase {
    let cfg = AgentConfig { initial_spin_steps: 0, ..AgentConfig::default() };
    let mut a = McnavBase::with_detector(cfg, Box::new(FixedChair));
    a.reset(&GoalSpec { task: Some(TaskKind::On), category: "chair".into(), ..Default::default() }, None).unwrap();
    let sensor = SensorSpec { width: 64, height: 48, ..SensorSpec::default() };
    let (rgb, depth) = (vec![100u8; 64 * 48 * 3], vec![2.0f32; 64 * 48]);
    for step in 0..steps {
        let obs = Observation { step, sensor: &sensor, width: 64, height: 48, rgb: &rgb, depth: &depth, pose: AgentPose::default(), collided: false };
        a.act(&obs, None).unwrap();
    }
    a
}

/// Sees nothing.
struct Blind;
impl Detector for Blind {
    fn name(&self) -> &str {
        "blind"
    }
    fn reset(&mut self, _seed: u64) {}
    fn detect(&mut self, _obs: &Observation, _oracle: Option<&OracleView>, _vocabulary: &[String]) -> Result<Vec<Detection>, AgentError> {
        Ok(Vec::new())
    }
}

/// Issue 20: while the full agent's memory layer drives (a re-validation scan: the body turns in place), the
/// base's frontier must not be blacklisted for lack of progress, or reachable frontiers run out and the
/// episode ends early. The same fixed pose with the base steering does trip its watchdog.
/// A blind agent at a fixed pose for `windows` no-progress windows (turning in place when `yielded`, the
/// memory layer steering): the no-progress blacklistings and every event.
fn watchdog_run(yielded: bool, windows: u32) -> (usize, Vec<Value>) {
    let cfg = AgentConfig { initial_spin_steps: 0, ..AgentConfig::default() };
    let window = cfg.planner.no_progress_steps;
    let mut a = McnavBase::with_detector(cfg, Box::new(Blind));
    a.reset(&GoalSpec { task: Some(TaskKind::On), category: "chair".into(), ..Default::default() }, None).unwrap();
    let sensor = SensorSpec { width: 64, height: 48, ..SensorSpec::default() };
    let (rgb, depth) = (vec![100u8; 64 * 48 * 3], vec![3.0f32; 64 * 48]);
    let mut events = Vec::new();
    for step in 0..windows * window {
        let yaw = if yielded { step as f32 * 30f32.to_radians() } else { 0.0 };
        let pose = AgentPose { yaw_rad: crate::planning::wrap_angle(yaw), ..AgentPose::default() };
        let obs = Observation { step, sensor: &sensor, width: 64, height: 48, rgb: &rgb, depth: &depth, pose, collided: false };
        a.act(&obs, None).unwrap();
        if yielded {
            a.yield_control(Action::TurnLeft);
        }
        events.extend(a.drain_events());
    }
    (events.iter().filter(|e| e["event"] == "frontier_blacklisted" && e["reason"] == "no_progress").count(), events)
}

#[test]
fn steps_the_base_did_not_steer_never_blacklist_its_frontier() {
    let run = |yielded: bool| watchdog_run(yielded, 3);
    assert!(run(false).0 > 0, "the base steering and getting nowhere gives its frontier up");
    assert_eq!(run(true).0, 0, "steps another strategy steered do not count against the base's frontier");
}

#[test]
fn map_image_draws_frontier_centroids_red_and_the_agent_yellow() {
    let a = agent_in_front_of_a_wall(1);
    let clusters: Vec<(f32, f32)> = a.frontiers.clusters().map(|c| c.centroid).collect();
    assert!(!clusters.is_empty(), "the view cone's edges are frontiers");
    let img = a.map_image();
    let px = |x: u32, y: u32| -> [u8; 3] {
        let i = ((y * img.width + x) * 3) as usize;
        [img.rgb[i], img.rgb[i + 1], img.rgb[i + 2]]
    };
    let b = a.map_box();
    for (r, c) in &clusters {
        let (x, y) = ((c.round() as i32 - b.c0) as u32, (r.round() as i32 - b.r0) as u32);
        assert_eq!(px(x, y), map_colours::FRONTIER_CENTROID, "centroid ({r}, {c}) at pixel ({x}, {y})");
    }
    // Red only in small dots around centroids (within 5 × 5 cells each; the agent is yellow, not red).
    let red = (0..img.height).flat_map(|y| (0..img.width).map(move |x| (x, y))).filter(|&(x, y)| px(x, y) == map_colours::FRONTIER_CENTROID).count();
    assert!(red >= clusters.len() && red <= 25 * clusters.len(), "{red} red pixels for {} clusters", clusters.len());
    // The agent's cell is yellow, at the map pixel of its position.
    let [ax, ay] = a.map_pixel(Vec2::ZERO).unwrap();
    assert_eq!(px(ax as u32, ay as u32), map_colours::AGENT);
    assert!(!img.rgb.chunks(3).any(|p| p == [40, 170, 60]), "the old green trajectory is gone (green means nodes)");
    // A mark lands where map_pixel says.
    let p = Vec2::new(0.4, -1.0);
    let img = a.map_image_marked(&[MapMark { xz: p, colour: map_colours::NODE, radius_cells: 2.0 }]);
    let [mx, my] = a.map_pixel(p).unwrap();
    let i = ((my as u32 * img.width + mx as u32) * 3) as usize;
    assert_eq!(&img.rgb[i..i + 3], &map_colours::NODE);
    assert_eq!(a.map_pixel(Vec2::new(100.0, 0.0)), None);
}

#[test]
fn overlay_map_frame_puts_episode_frame_points_on_their_map_cells() {
    let a = agent_in_front_of_a_wall(1);
    let mf = a.overlay().map_frame.expect("the base gives its map's frame");
    let img = a.map_image();
    let (b, res) = (a.map_box(), a.res());
    assert_eq!((mf.px_per_m_x, mf.px_per_m_z), ([1.0 / res, 0.0], [0.0, 1.0 / res]), "north up, one pixel a cell");
    // The start (the frame's origin) is the agent's cell, yellow.
    let [x, y] = mf.pixel(0.0, 0.0);
    let i = ((y as u32 * img.width + x as u32) * 3) as usize;
    assert_eq!(&img.rgb[i..i + 3], &map_colours::AGENT);
    // A point lands in the pixel of the map cell that holds it, where a mark drawn there is.
    for p in [Vec2::new(0.4, -1.0), Vec2::new(-0.73, 0.31), Vec2::new(0.12, -0.58)] {
        let (r, c) = a.map.cell_of(p.x, p.y);
        let [x, y] = mf.pixel(p.x, p.y);
        assert_eq!((x.floor() as i32, y.floor() as i32), (c - b.c0, r - b.r0), "{p}");
        let img = a.map_image_marked(&[MapMark { xz: p, colour: map_colours::NODE, radius_cells: 0.5 }]);
        let i = ((y as u32 * img.width + x as u32) * 3) as usize;
        assert_eq!(&img.rgb[i..i + 3], &map_colours::NODE, "{p}");
    }
    // The frame follows the image as the explored box grows: after more steps the origin moves with it.
    let a2 = agent_in_front_of_a_wall(6);
    let b2 = a2.map_box();
    let mf2 = a2.overlay().map_frame.unwrap();
    assert_eq!([mf2.origin_px[0] - mf.origin_px[0], mf2.origin_px[1] - mf.origin_px[1]], [(b.c0 - b2.c0) as f32, (b.r0 - b2.r0) as f32]);
}

#[test]
fn overlay_reports_this_steps_detections_and_marks_the_pursued_one() {
    // First step: one detection, a fresh candidate (one detection: not yet eligible), so no target.
    let a = agent_in_front_of_a_wall(1);
    let o = a.overlay();
    assert_eq!(o.boxes.len(), 1);
    assert_eq!((o.boxes[0].bbox, o.boxes[0].label.as_str(), o.boxes[0].target), ([25, 19, 38, 28], "chair", false));
    assert!(o.text.as_deref().is_some_and(|t| !t.starts_with("target")), "{:?}", o.text);
    assert!(o.map_legend.iter().any(|(c, n)| *c == map_colours::FRONTIER_CENTROID && n == "frontier centroid"));
    // Second step: two detections of the same chair: the agent goes for it and the box is its target.
    let a = agent_in_front_of_a_wall(2);
    let o = a.overlay();
    assert_eq!(o.boxes.len(), 1);
    assert!(o.boxes[0].target, "{o:?}");
    assert!(o.text.as_deref().is_some_and(|t| t.starts_with("target: chair candidate 0")), "{:?}", o.text);
}
