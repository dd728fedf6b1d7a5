//! Whether an imported home's rooms can be reached: a probe point on each room's floor and its navmesh island.

use super::RoomRecord;
use crate::nav::NavMesh;
use glam::{Vec2, Vec3};
use serde::Serialize;

/// Whether a room's floor is reachable: `probe` is the navigable floor point nearest the room's centroid
/// (within the room, on its floor), `None` when the room has no navigable floor at all.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RoomReach {
    pub region: u32,
    pub name: String,
    /// The room's level, in a multi-level home.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub level: Option<String>,
    pub probe: Option<[f32; 3]>,
    pub on_main_island: bool,
}

/// For each room with a visible floor: the navigable point nearest its centroid (searched on a 10 cm grid inside
/// the polygon, nearest first) and whether it lies on the navmesh's main island.
pub fn room_reachability(rooms: &[RoomRecord], nm: &NavMesh) -> Vec<RoomReach> {
    let main = nm.main_island();
    rooms
        .iter()
        .filter(|r| r.floor_visible)
        .map(|r| {
            let c = r.centroid();
            let (mut lo, mut hi) = (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY));
            for p in &r.polygon {
                lo = lo.min(Vec2::from(*p));
                hi = hi.max(Vec2::from(*p));
            }
            let step = 0.1;
            let mut grid = Vec::new();
            let (nx, nz) = (((hi.x - lo.x) / step).ceil() as i32, ((hi.y - lo.y) / step).ceil() as i32);
            for i in 0..=nx {
                for k in 0..=nz {
                    let p = Vec2::new(lo.x + i as f32 * step, lo.y + k as f32 * step);
                    if r.contains(p.x, p.y) {
                        grid.push(p);
                    }
                }
            }
            grid.push(c);
            grid.sort_by(|a, b| a.distance_squared(c).total_cmp(&b.distance_squared(c)));
            let probe = grid.iter().find_map(|p| {
                let q = Vec3::new(p.x, r.floor_y, p.y);
                let (_, s) = nm.project(q)?;
                (Vec2::new(s.x - q.x, s.z - q.z).length() <= 0.05 && (s.y - q.y).abs() <= 0.25 && r.contains(s.x, s.z)).then_some(s)
            });
            let on_main_island = probe.is_some_and(|p| main.is_some() && nm.island_of(p) == main);
            RoomReach { region: r.region, name: r.name.clone(), level: r.level.clone(), probe: probe.map(|p| p.to_array()), on_main_island }
        })
        .collect()
}

/// Names of the rooms with a visible floor whose probe is missing or off the main island (`''` for unnamed ones).
pub fn unreachable_rooms(rooms: &[RoomRecord], nm: &NavMesh) -> Vec<String> {
    room_reachability(rooms, nm).into_iter().filter(|r| !r.on_main_island).map(|r| r.name).collect()
}
