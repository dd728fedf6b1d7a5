// TEMPORARY debug helper (to be deleted): top-down PNG, 2 cm per px: obstacles (triangles within body height)
// grey / doors yellow / windows cyan, navmesh nodes over them (main island green, others blue, raised red).
use glam::{Vec2, Vec3};
use sim::nav::{NavMesh, NavMeshSettings};
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let s = sim::scene::load(std::path::Path::new(&a[1])).unwrap();
    let st = NavMeshSettings::default();
    let nm = NavMesh::for_scene(&s, &st, None).unwrap();
    let px = 0.02f32;
    let b = s.bounds();
    let (w, h) = (((b.max.x - b.min.x) / px) as u32 + 2, ((b.max.z - b.min.z) / px) as u32 + 2);
    let mut img = image::RgbImage::new(w, h);
    let to = |p: Vec3| Vec2::new((p.x - b.min.x) / px, (p.z - b.min.z) / px);
    for m in &s.meshes {
        let inst = s.semantics.instance(m.instance_ids[0]);
        let col = match inst.map(|i| i.category.as_str()) { Some("door") => [200, 200, 0], Some("window") => [0, 200, 200], Some(_) => [110, 110, 110], None => [230, 230, 230] };
        for t in m.indices.chunks_exact(3) {
            let v = [0, 1, 2].map(|k| Vec3::from(m.positions[t[k] as usize]));
            let ylo = v.iter().map(|p| p.y).fold(f32::INFINITY, f32::min);
            let yhi = v.iter().map(|p| p.y).fold(f32::NEG_INFINITY, f32::max);
            if yhi < 0.03 || ylo > 0.88 { continue; }
            let q = v.map(to);
            let (lo, hi) = (q[0].min(q[1]).min(q[2]), q[0].max(q[1]).max(q[2]));
            let area = (q[1] - q[0]).perp_dot(q[2] - q[0]);
            if area.abs() < 2.0 {
                for k in 0..3 {
                    let (a0, a1) = (q[k], q[(k + 1) % 3]);
                    let n = ((a1 - a0).length().ceil() as i32).max(1);
                    for i in 0..=n {
                        let p = a0 + (a1 - a0) * (i as f32 / n as f32);
                        let (x, y) = (p.x as i32, p.y as i32);
                        if x >= 0 && y >= 0 && (x as u32) < w && (y as u32) < h { img.put_pixel(x as u32, y as u32, image::Rgb(col)); }
                    }
                }
                continue;
            }
            for y in lo.y.floor() as i32..=hi.y.ceil() as i32 {
                for x in lo.x.floor() as i32..=hi.x.ceil() as i32 {
                    let p = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                    let e = |a: Vec2, b: Vec2| (b - a).perp_dot(p - a);
                    let (e0, e1, e2) = (e(q[0], q[1]), e(q[1], q[2]), e(q[2], q[0]));
                    let inside = if area.abs() < 1e-6 { (p - q[0]).length() < 0.8 } else { (e0 >= 0.0 && e1 >= 0.0 && e2 >= 0.0) || (e0 <= 0.0 && e1 <= 0.0 && e2 <= 0.0) };
                    if inside && x >= 0 && y >= 0 && (x as u32) < w && (y as u32) < h { img.put_pixel(x as u32, y as u32, image::Rgb(col)); }
                }
            }
        }
    }
    let main = nm.main_island();
    let cs = nm.settings.cell_size_m;
    for n in 0..nm.node_count() {
        let p = nm.node_pos(n as _);
        let c = if nm.island_of(p) == main { [0, 180, 0] } else if p.y > 0.1 { [200, 0, 0] } else { [0, 0, 220] };
        let q = to(p);
        let r = (cs / px / 2.0 * 0.6) as i32;
        for dy in -r..=r { for dx in -r..=r {
            let (x, y) = (q.x as i32 + dx, q.y as i32 + dy);
            if x >= 0 && y >= 0 && (x as u32) < w && (y as u32) < h { img.put_pixel(x as u32, y as u32, image::Rgb(c)); }
        }}
    }
    img.save(&a[2]).unwrap();
    println!("min {:?} px {px} islands {} area {}", b.min, nm.island_count(), nm.area_m2(None));
}
