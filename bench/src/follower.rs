//! The privileged shortest-path follower (`--agent shortest-path`, habitat's `ShortestPathFollower`): greedy on
//! the geodesic with a lookahead over the body's own motion model. It checks the harness: every episode of a
//! split should be solvable by it.

use api::Action;
use glam::Vec3;
use sim::nav::DistanceField;

/// Extra clearance of the privileged shortest-path follower's navmesh over the body radius, so its paths keep
/// the collision cylinder off walls at corners.
pub const FOLLOWER_MARGIN_M: f32 = 0.05;

/// States the follower's escape search visits at most ([`Follower::escape`]).
const ESCAPE_STATES: usize = 50_000;
/// Gain in geodesic distance the escape search looks for (metres).
const ESCAPE_GAIN_M: f32 = 0.05;

/// What the privileged follower needs at one step.
pub(crate) struct Follower<'a> {
    pub(crate) field: &'a DistanceField<'a>,
    pub(crate) fallback: &'a DistanceField<'a>,
    pub(crate) world: &'a sim::physics::CollisionWorld,
    /// The step filter when the body moves on the navmesh (`body.motion = "navmesh"`); physics otherwise.
    pub(crate) step_filter: Option<&'a sim::nav::PathFinder>,
    pub(crate) body: &'a sim::body::BodySpec,
    pub(crate) position: Vec3,
    pub(crate) yaw: f32,
    pub(crate) distance_to_goal: f32,
    pub(crate) success_distance: f32,
}

impl Follower<'_> {
    /// Follower distance at a position (falling back to the body-radius navmesh, penalised, off the margin one).
    fn dist(&self, p: Vec3) -> f32 {
        self.field.distance(p).min(self.fallback.distance(p) + 1.0)
    }

    /// Where `move_forward` from (`pos`, `yaw`) ends, with the body's motion model.
    fn forward(&self, pos: Vec3, yaw: f32) -> Vec3 {
        let dir = Vec3::new(-yaw.sin(), 0.0, -yaw.cos());
        match self.step_filter {
            Some(pf) => pf.try_step(pos, pos + dir * self.body.forward_step_m, self.body.sliding),
            None => self.world.move_body(&self.body.shape(), pos, dir * self.body.forward_step_m, self.body.sliding).end,
        }
    }

    /// Smallest distance reachable within `depth` more actions from (`pos`, `yaw`), moving as the body does; `last` is the
    /// previous turn (a turn straight back is pointless).
    fn search(&self, pos: Vec3, yaw: f32, depth: u32, last: Option<Action>) -> f32 {
        let here = self.dist(pos);
        if depth == 0 {
            return here;
        }
        let turn = self.body.turn_deg.to_radians();
        let mut best = here;
        let end = self.forward(pos, yaw);
        if end.distance(pos) > 0.02 {
            best = best.min(self.search(end, yaw, depth - 1, None));
        }
        if last != Some(Action::TurnRight) {
            best = best.min(self.search(pos, yaw + turn, depth - 1, Some(Action::TurnLeft)));
        }
        if last != Some(Action::TurnLeft) {
            best = best.min(self.search(pos, yaw - turn, depth - 1, Some(Action::TurnRight)));
        }
        best
    }
}

impl Follower<'_> {
    /// Breadth-first over the body's own action lattice (forward with its motion model, turns by the body's turn
    /// angle) from (`pos`, `yaw`), at most [`ESCAPE_STATES`] states (position to 1 cm, heading), for the state
    /// fewest actions away that is [`ESCAPE_GAIN_M`] closer to the goal than `now`; its first action. Only run when
    /// the lookahead finds no gain: a door too tight for a straight step at the headings the start yaw allows
    /// (no sliding) needs the body to line up first, several actions back or aside.
    fn escape(&self, pos: Vec3, yaw: f32, now: f32) -> Option<Action> {
        let turn = self.body.turn_deg.to_radians();
        let headings = ((std::f32::consts::TAU / turn).round() as i32).max(1);
        let key = |p: Vec3, h: i32| ((p.x * 100.0).round() as i32, (p.y * 100.0).round() as i32, (p.z * 100.0).round() as i32, h.rem_euclid(headings));
        let mut seen = std::collections::HashSet::from([key(pos, 0)]);
        let mut queue = std::collections::VecDeque::from([(pos, 0i32, None::<Action>)]);
        while let Some((p, h, first)) = queue.pop_front() {
            if first.is_some() && self.dist(p) < now - ESCAPE_GAIN_M {
                return first;
            }
            let end = self.forward(p, yaw + h as f32 * turn);
            let moves =
                [(end.distance(p) > 0.02).then_some((end, h, Action::MoveForward)), Some((p, h + 1, Action::TurnLeft)), Some((p, h - 1, Action::TurnRight))];
            for (q, g, a) in moves.into_iter().flatten() {
                if seen.len() < ESCAPE_STATES && seen.insert(key(q, g)) {
                    queue.push_back((q, g, Some(first.unwrap_or(a))));
                }
            }
        }
        None
    }

    /// Greedy on the geodesic with lookahead, like habitat-sim's `GreedyGeodesicFollower`: simulate every action
    /// sequence of length 4 (forward / left / right, with collisions) and take the first action of the one that
    /// ends closest to the goal, preferring forward on ties. Any progress counts (habitat's follower also takes
    /// a primitive that gains a few millimetres): near a corner the next waypoint may need a detour of several
    /// turns whose gain within the lookahead is small. With no gain at all within the lookahead, the first action
    /// of [`Follower::escape`]'s search; failing that, toward the path's next waypoint. Stops within the success
    /// distance.
    pub(crate) fn next_action(&self) -> Action {
        if self.distance_to_goal < self.success_distance {
            return Action::Stop;
        }
        const DEPTH: u32 = 4;
        let turn = self.body.turn_deg.to_radians();
        let (pos, yaw) = (self.position, self.yaw);
        let end = self.forward(pos, yaw);
        let fwd = if end.distance(pos) > 0.02 { self.search(end, yaw, DEPTH - 1, None) } else { f32::INFINITY };
        let left = self.search(pos, yaw + turn, DEPTH - 1, Some(Action::TurnLeft));
        let right = self.search(pos, yaw - turn, DEPTH - 1, Some(Action::TurnRight));
        let now = self.dist(pos);
        let best = fwd.min(left).min(right);
        if best < now - 0.001 {
            // Ties (within 1 cm) go to forward, then to the turn toward the path.
            if fwd <= best + 0.01 {
                return Action::MoveForward;
            }
            return if left <= right { Action::TurnLeft } else { Action::TurnRight };
        }
        // No progress within the lookahead: search further along the body's own moves.
        if let Some(a) = self.escape(pos, yaw, now) {
            return a;
        }
        // Nothing within the search either (the path leaves the margin navmesh, whose distance the lookahead
        // prefers): follow the path's next waypoint, forward when the heading is within half a turn of it (the
        // nearest heading the turns can reach; turning toward it from there would flip left and right forever),
        // otherwise turning toward it.
        let path = self.field.path(pos).or_else(|| self.fallback.path(pos));
        let flat = |a: Vec3, b: Vec3| glam::Vec2::new(b.x - a.x, b.z - a.z);
        match path.as_ref().and_then(|p| p.iter().find(|w| flat(pos, **w).length() > 0.1)) {
            Some(t) => {
                let d = flat(pos, *t);
                let off = api::math::wrap_angle((-d.x).atan2(-d.y) - yaw);
                if off.abs() <= 0.5 * turn + 1e-4 && end.distance(pos) > 0.02 {
                    Action::MoveForward
                } else if off >= 0.0 {
                    Action::TurnLeft
                } else {
                    Action::TurnRight
                }
            }
            None => Action::Stop,
        }
    }
}
