//! Body specification, state and Habitat's discrete actions.
//!
//! The body is a vertical cylinder standing on its floor contact point ([`BodyState::position`]), turned by
//! `yaw_rad` about +Y; the camera (mounted per [`SensorSpec::position`]) tilts by `pitch_rad` about its local X.

mod urdf;

use crate::physics::{BodyShape, CollisionWorld};
use crate::sensor::{Pose, SensorSpec};
use api::math::wrap_angle;
use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};
use std::f32::consts::FRAC_PI_2;
use std::path::PathBuf;

/// Body dimensions and action amounts (defaults: habitat-lab ObjectNav).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BodySpec {
    pub radius_m: f32,
    pub height_m: f32,
    /// Highest step climbed (and deepest step descended) by one move.
    pub max_climb_m: f32,
    /// `move_forward` distance.
    pub forward_step_m: f32,
    /// `turn_left` / `turn_right` angle.
    pub turn_deg: f32,
    /// `look_up` / `look_down` angle.
    pub tilt_deg: f32,
    /// Slide along walls (Habitat `allow_sliding`; false in habitat-lab ObjectNav).
    pub sliding: bool,
    /// How a move is filtered: habitat-sim's navmesh step filter (the default) or a physical sweep.
    pub motion: Motion,
}

/// `body.motion`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Motion {
    /// habitat-sim's `step_filter`: `try_step` (sliding) or `try_step_no_sliding` on the Detour navmesh; the body
    /// stands on the navmesh surface; `collided` by habitat's 1e-5 rule. Start poses are used as given.
    #[default]
    Navmesh,
    /// A rapier/parry cylinder swept against the scene mesh, stepping up to `max_climb_m` and dropping onto the
    /// floor; start poses are put on the floor below them. For URDF robots and sliding studies.
    Physics,
}

impl Default for BodySpec {
    fn default() -> Self {
        BodySpec {
            radius_m: 0.18,
            height_m: 0.88,
            max_climb_m: 0.2,
            forward_step_m: 0.25,
            turn_deg: 30.0,
            tilt_deg: 30.0,
            sliding: false,
            motion: Motion::Navmesh,
        }
    }
}

impl BodySpec {
    pub fn validate(&self) -> Result<(), String> {
        let pos = |name: &str, v: f32, max: f32| {
            if v.is_finite() && v > 0.0 && v <= max {
                Ok(())
            } else {
                Err(format!("{name} {v} must be in (0, {max}]"))
            }
        };
        pos("radius_m", self.radius_m, 5.0)?;
        pos("height_m", self.height_m, 10.0)?;
        pos("forward_step_m", self.forward_step_m, 10.0)?;
        pos("turn_deg", self.turn_deg, 180.0)?;
        pos("tilt_deg", self.tilt_deg, 90.0)?;
        if !(self.max_climb_m.is_finite() && self.max_climb_m >= 0.0 && self.max_climb_m < self.height_m - 0.04) {
            return Err(format!("max_climb_m {} must be in [0, height_m − 0.04) = [0, {})", self.max_climb_m, self.height_m - 0.04));
        }
        Ok(())
    }

    /// The collision cylinder.
    pub fn shape(&self) -> BodyShape {
        BodyShape { radius_m: self.radius_m, height_m: self.height_m, max_climb_m: self.max_climb_m }
    }

    /// A body from a URDF robot: its collision geometry at zero joint angles gives radius (largest horizontal
    /// distance from the root link's vertical axis) and height (above the lowest point, the floor contact).
    /// Also returns the camera link's position relative to the floor contact point (Habitat body frame, for
    /// [`SensorSpec::position`]) and its pitch (radians, positive up). The camera looks along the link's +X
    /// (ROS convention), or +Z when the link name contains "optical". Meshes: OBJ and STL files are loaded
    /// (with their scale); other formats and missing files are skipped with a `log` warning. Other fields
    /// keep their defaults (max_climb_m is capped at half the height).
    pub fn from_urdf(path: &std::path::Path, camera_link: &str) -> Result<(BodySpec, [f32; 3], f32), BodyError> {
        urdf::from_urdf(path, camera_link)
    }
}

/// Why a body could not be built.
#[derive(Debug, thiserror::Error)]
pub enum BodyError {
    /// A URDF problem; names the file.
    #[error("{path}: {message}")]
    Urdf { path: PathBuf, message: String },
    #[error("invalid body spec: {0}")]
    Invalid(String),
}

pub use api::Action;

/// What one action did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StepOutcome {
    /// Habitat's `collided` flag (only `move_forward` can collide).
    pub collided: bool,
    /// 3-D distance the body moved.
    pub moved_m: f32,
}

/// Where the body is and where its camera points.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BodyState {
    /// Floor contact point, world frame.
    pub position: Vec3,
    /// Heading about +Y, counter-clockwise seen from above; 0 faces −Z. Kept in (−π, π].
    pub yaw_rad: f32,
    /// Camera tilt about its local X, positive up, within ±π/2.
    pub pitch_rad: f32,
}

impl BodyState {
    pub fn new(position: Vec3, yaw_rad: f32) -> Self {
        BodyState { position, yaw_rad: wrap_angle(yaw_rad), pitch_rad: 0.0 }
    }

    /// From a Habitat body rotation (e.g. an episode's `start_rotation`): the heading of its forward vector.
    pub fn from_rotation(position: Vec3, rotation: Quat) -> Self {
        let f = rotation * Vec3::NEG_Z;
        let yaw = if f.x.abs() + f.z.abs() > 1e-9 { (-f.x).atan2(-f.z) } else { 0.0 };
        BodyState::new(position, yaw)
    }

    /// Body rotation (about +Y by `yaw_rad`).
    pub fn rotation(&self) -> Quat {
        Quat::from_rotation_y(self.yaw_rad)
    }

    /// Horizontal unit forward vector: (−sin yaw, 0, −cos yaw).
    pub fn forward(&self) -> Vec3 {
        Vec3::new(-self.yaw_rad.sin(), 0.0, -self.yaw_rad.cos())
    }

    /// Camera world pose: body pose ∘ sensor offset, then the pitch about the camera's local X.
    pub fn camera_pose(&self, sensor: &SensorSpec) -> Pose {
        let rot = self.rotation();
        Pose::new(self.position + rot * Vec3::from(sensor.position), rot * Quat::from_rotation_x(self.pitch_rad))
    }

    /// Apply one action with the physical sweep ([`Motion::Physics`]). Turns and tilts never collide; `stop`
    /// does nothing (the task ends the episode).
    pub fn step(&mut self, action: Action, spec: &BodySpec, world: &CollisionWorld) -> StepOutcome {
        match action {
            Action::MoveForward => {
                let start = self.position;
                let r = world.move_body(&spec.shape(), start, self.forward() * spec.forward_step_m, spec.sliding);
                if r.end.is_finite() {
                    self.position = r.end;
                }
                StepOutcome { collided: r.collided, moved_m: (self.position - start).length() }
            }
            _ => self.turn_or_look(action, spec),
        }
    }

    /// Apply one action with habitat-sim's navmesh step filter ([`Motion::Navmesh`]): `move_forward` goes to
    /// `try_step(start, start + forward · step, sliding)`, and collides when
    /// `‖filtered − start‖² + 1e-5 < ‖end − start‖²` (`ObjectControls.action`).
    pub fn step_on_navmesh(&mut self, action: Action, spec: &BodySpec, nav: &crate::nav::PathFinder) -> StepOutcome {
        match action {
            Action::MoveForward => {
                let start = self.position;
                let end = start + self.forward() * spec.forward_step_m;
                let filtered = nav.try_step(start, end, spec.sliding);
                if filtered.is_finite() {
                    self.position = filtered;
                }
                let collided = (self.position - start).length_squared() + 1e-5 < (end - start).length_squared();
                StepOutcome { collided, moved_m: (self.position - start).length() }
            }
            _ => self.turn_or_look(action, spec),
        }
    }

    fn turn_or_look(&mut self, action: Action, spec: &BodySpec) -> StepOutcome {
        match action {
            Action::Stop | Action::MoveForward => StepOutcome::default(),
            Action::TurnLeft | Action::TurnRight => {
                let sign = if action == Action::TurnLeft { 1.0 } else { -1.0 };
                let turn = spec.turn_deg.to_radians();
                if turn.is_finite() {
                    self.yaw_rad = wrap_angle(self.yaw_rad + sign * turn);
                }
                StepOutcome::default()
            }
            Action::LookUp | Action::LookDown => {
                let sign = if action == Action::LookUp { 1.0 } else { -1.0 };
                let tilt = spec.tilt_deg.to_radians();
                if tilt.is_finite() {
                    self.pitch_rad = (self.pitch_rad + sign * tilt).clamp(-FRAC_PI_2, FRAC_PI_2);
                }
                StepOutcome::default()
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::test_scenes::floor_with;
    use std::f32::consts::PI;

    fn world() -> CollisionWorld {
        // A wall whose face is the plane z = -2.
        CollisionWorld::new(&floor_with(&[(Vec3::new(-9.0, 0.0, -2.2), Vec3::new(9.0, 2.5, -2.0))])).unwrap()
    }

    fn angle_diff(a: f32, b: f32) -> f32 {
        wrap_angle(a - b)
    }

    #[test]
    fn action_names_ids_and_parsing() {
        for (i, a) in Action::ALL.iter().enumerate() {
            assert_eq!(a.id() as usize, i);
            assert_eq!(Action::from_id(i as u8), Some(*a));
            assert_eq!(a.to_string().parse::<Action>().unwrap(), *a);
            assert_eq!(serde_json::to_string(a).unwrap(), format!("\"{}\"", a.name()));
            assert_eq!(serde_json::from_str::<Action>(&format!("\"{a}\"")).unwrap(), *a);
        }
        assert_eq!(Action::TurnLeft.to_string(), "turn_left");
        assert_eq!("MOVE_FORWARD".parse::<Action>().unwrap(), Action::MoveForward);
        assert_eq!("5".parse::<Action>().unwrap(), Action::LookDown);
        assert!("jump".parse::<Action>().unwrap_err().contains("look_down"));
        assert!(Action::from_id(6).is_none());
        assert!(Action::try_from(9u8).is_err());
    }

    #[test]
    fn spec_defaults_serde_and_validation() {
        let s = BodySpec::default();
        assert_eq!((s.radius_m, s.height_m, s.max_climb_m), (0.18, 0.88, 0.2));
        assert_eq!((s.forward_step_m, s.turn_deg, s.tilt_deg, s.sliding), (0.25, 30.0, 30.0, false));
        s.validate().unwrap();
        let t: BodySpec = serde_json::from_str(r#"{"sliding": true, "turn_deg": 15}"#).unwrap();
        assert!(t.sliding && t.turn_deg == 15.0 && t.radius_m == 0.18);
        assert!(serde_json::from_str::<BodySpec>(r#"{"radius": 0.1}"#).is_err());
        assert!(BodySpec { max_climb_m: 0.9, ..s.clone() }.validate().is_err());
        assert!(BodySpec { radius_m: f32::NAN, ..s.clone() }.validate().is_err());
        assert!(BodySpec { turn_deg: 0.0, ..s }.validate().is_err());
    }

    #[test]
    fn turning_and_forward_vector() {
        let w = world();
        let spec = BodySpec::default();
        let mut st = BodyState::default();
        assert!((st.forward() - Vec3::NEG_Z).length() < 1e-6);
        assert!((st.rotation() * Vec3::NEG_Z - st.forward()).length() < 1e-6);
        let o = st.step(Action::TurnLeft, &spec, &w);
        assert!(!o.collided && o.moved_m == 0.0);
        assert!((st.yaw_rad - 30f32.to_radians()).abs() < 1e-6);
        let t = 30f32.to_radians();
        assert!((st.forward() - Vec3::new(-t.sin(), 0.0, -t.cos())).length() < 1e-6);
        // Habitat: rotate_y_local(+θ) takes (0,0,−1) to (−sinθ, 0, −cosθ).
        assert!((Quat::from_rotation_y(t) * Vec3::NEG_Z - st.forward()).length() < 1e-6);
        assert!((st.rotation() * Vec3::NEG_Z - st.forward()).length() < 1e-6);
        // Every turn changes yaw by exactly 30°, also across the ±π wrap.
        for k in 0..30 {
            let before = st.yaw_rad;
            let a = if k % 7 < 4 { Action::TurnLeft } else { Action::TurnRight };
            st.step(a, &spec, &w);
            let want = if a == Action::TurnLeft { t } else { -t };
            assert!((angle_diff(st.yaw_rad, before) - want).abs() < 1e-5, "{k}");
            assert!(st.yaw_rad > -PI && st.yaw_rad <= PI);
        }
        let mut st = BodyState::default();
        for _ in 0..12 {
            st.step(Action::TurnRight, &spec, &w);
        }
        assert!(angle_diff(st.yaw_rad, 0.0).abs() < 1e-5);
        // From a Habitat quaternion.
        let h = std::f32::consts::FRAC_1_SQRT_2;
        let q = Quat::from_xyzw(0.0, h, 0.0, h); // 90° about +Y, Habitat [x, y, z, w]
        let b = BodyState::from_rotation(Vec3::ZERO, q);
        assert!((b.yaw_rad - FRAC_PI_2).abs() < 1e-5 && (b.forward() - Vec3::NEG_X).length() < 1e-5);
    }

    #[test]
    fn look_up_down_clamp() {
        let w = world();
        let spec = BodySpec::default();
        let mut st = BodyState::default();
        for k in 1..=5 {
            st.step(Action::LookUp, &spec, &w);
            assert!((st.pitch_rad - (30.0 * k as f32).min(90.0).to_radians()).abs() < 1e-6);
        }
        for _ in 0..10 {
            st.step(Action::LookDown, &spec, &w);
        }
        assert!((st.pitch_rad + FRAC_PI_2).abs() < 1e-6);
        assert_eq!(st.position, Vec3::ZERO);
    }

    #[test]
    fn camera_pose_composes_body_and_sensor() {
        let sensor = SensorSpec { position: [0.1, 0.88, -0.05], ..SensorSpec::default() };
        let st = BodyState { position: Vec3::new(1.0, 0.5, 2.0), yaw_rad: FRAC_PI_2, pitch_rad: 30f32.to_radians() };
        let pose = st.camera_pose(&sensor);
        // Yaw 90°: body forward is −X, body right (+X local) is −Z.
        assert!((pose.position - Vec3::new(1.0 - 0.05, 1.38, 2.0 - 0.1)).length() < 1e-5, "{:?}", pose.position);
        let fwd = pose.rotation * Vec3::NEG_Z;
        let p = 30f32.to_radians();
        assert!((fwd - Vec3::new(-p.cos(), p.sin(), 0.0)).length() < 1e-5, "{fwd:?}");
        let same = Pose::from_yaw_pitch(pose.position, st.yaw_rad, st.pitch_rad);
        assert!(same.rotation.dot(pose.rotation).abs() > 1.0 - 1e-6);
    }

    #[test]
    fn move_forward_collides_with_wall() {
        let w = world();
        let spec = BodySpec::default();
        let mut st = BodyState::default();
        let mut outs = Vec::new();
        for _ in 0..12 {
            outs.push(st.step(Action::MoveForward, &spec, &w));
            assert!(st.position.z - 0.18 >= -2.0);
        }
        assert!(outs[..7].iter().all(|o| !o.collided && (o.moved_m - 0.25).abs() < 1e-4), "{outs:?}");
        assert!(outs[7..].iter().all(|o| o.collided), "{outs:?}");
        assert!(outs[9..].iter().all(|o| o.moved_m < 1e-3), "{outs:?}");
        // Stop does nothing.
        let before = st;
        assert_eq!(st.step(Action::Stop, &spec, &w), StepOutcome::default());
        assert_eq!(st, before);
        // With sliding at 45° it keeps moving along the wall.
        let spec = BodySpec { sliding: true, ..BodySpec::default() };
        let mut st = BodyState::new(Vec3::ZERO, 45f32.to_radians());
        let outs: Vec<_> = (0..14).map(|_| st.step(Action::MoveForward, &spec, &w)).collect();
        let last = outs.last().unwrap();
        assert!(last.collided && last.moved_m > 0.15, "{outs:?}");
    }
}
