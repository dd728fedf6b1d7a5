//! Stored cameras of a home (and its current observer camera when none is stored), placed inside a room.

use super::geometry;
use super::levels::Level;
use super::xml::Element;
use super::{wrap_angle, Ctx, ImportOptions, Room, StoredCamera, BLOCKED_VIEW_M};
use crate::scene::{Instance, Mesh, SceneError};
use glam::{Vec2, Vec3};

/// The home's stored cameras (or its observer camera when none is stored). With a chosen level, only those whose
/// eye is between its floor and ceiling. A camera that stands outside every room is moved forward into the first
/// room it looks into, and one whose view is blocked close ahead says by what; both with a warning.
pub(super) fn stored_cameras(
    cx: &mut Ctx,
    root: &Element,
    opts: &ImportOptions,
    levels: &[Level],
    rooms: &[(Room, bool)],
    meshes: &[Mesh],
    instances: &[Instance],
) -> Result<Vec<StoredCamera>, SceneError> {
    let multi_level = levels.len() > 1;
    let mut cameras = Vec::new();
    for c in root.children_named("observerCamera") {
        let stored = c.attr("attribute") == Some("storedCamera");
        if !stored && c.attr("attribute") != Some("observerCamera") {
            continue;
        }
        // Cameras name no level: with a chosen level, keep those whose eye is between its floor and ceiling.
        if opts.level.is_some() {
            let z = cx.req(c, "z")? / 100.0;
            if z < levels[0].elevation_m || z > levels[0].ceiling_m() {
                continue;
            }
        }
        let yaw = cx.req(c, "yaw")?;
        let pitch = cx.req(c, "pitch")?;
        cameras.push((
            stored,
            StoredCamera {
                name: c.attr("name").unwrap_or("observer").to_string(),
                // A camera's z is its elevation above the ground, not above its level (Sweet Home 3D's
                // ObserverCamera: z = level elevation + eye height).
                position: [cx.req(c, "x")? / 100.0, cx.req(c, "z")? / 100.0, cx.req(c, "y")? / 100.0],
                // Sweet Home 3D looks along (−sin yaw·cos pitch, −sin pitch, cos yaw·cos pitch).
                yaw_rad: wrap_angle(std::f32::consts::PI - yaw),
                pitch_rad: -pitch,
                hfov_deg: cx.num(c, "fieldOfView")?.unwrap_or(std::f32::consts::FRAC_PI_3).to_degrees(),
                moved_m: None,
                blocked_by: None,
            },
        ));
    }
    let any_stored = cameras.iter().any(|(s, _)| *s);
    let mut cameras: Vec<StoredCamera> = cameras.into_iter().filter(|(s, _)| *s || !any_stored).map(|(_, c)| c).collect();
    for c in &mut cameras {
        // In a multi-level home, the rooms of the level whose storey holds the eye.
        let eye_level = levels.iter().position(|l| c.position[1] >= l.elevation_m && c.position[1] < l.ceiling_m() + 0.12);
        let in_room = |q: Vec2| rooms.iter().position(|(r, _)| (!multi_level || Some(r.level) == eye_level) && geometry::point_in_polygon(q, &r.poly));
        let p = Vec2::new(c.position[0], c.position[2]);
        if rooms.is_empty() || in_room(p).is_some() {
            continue;
        }
        let f = Vec2::new(-c.yaw_rad.sin(), -c.yaw_rad.cos());
        let entry = (1..=40).map(|k| k as f32 * 0.05).find_map(|t| in_room(p + f * t).map(|r| (t, r)));
        if let Some((t, r)) = entry {
            let t = if in_room(p + f * (t + 0.3)) == Some(r) { t + 0.3 } else { t };
            let q = p + f * t;
            c.position[0] = q.x;
            c.position[2] = q.y;
            c.moved_m = Some(t);
            cx.warnings.push(format!("stored camera '{}' stood outside every room; moved {t:.2} m forward", c.name));
        }
    }

    for c in &mut cameras {
        if let Some((d, id)) = crate::scene::first_hit(meshes, Vec3::from(c.position), c.pose().forward()) {
            if d < BLOCKED_VIEW_M {
                let what = instances.iter().find(|i| i.id == id).map(|i| i.name.clone()).unwrap_or_else(|| "structure".into());
                c.blocked_by = Some(format!("{what} at {d:.2} m"));
                cx.warnings.push(format!("stored camera '{}': view blocked by {what} {d:.2} m ahead", c.name));
            }
        }
    }
    Ok(cameras)
}
