// TEMPORARY debug helper (to be deleted): which meshes have triangles inside a box.
use glam::Vec3;
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let s = sim::scene::load(std::path::Path::new(&a[1])).unwrap();
    let v: Vec<f32> = a[2..8].iter().map(|x| x.parse().unwrap()).collect();
    let (lo, hi) = (Vec3::new(v[0], v[1], v[2]), Vec3::new(v[3], v[4], v[5]));
    for (k, m) in s.meshes.iter().enumerate() {
        let mut n = 0;
        let mut b = sim::scene::Aabb::EMPTY;
        for t in m.indices.chunks_exact(3) {
            let tlo = t.iter().map(|&i| Vec3::from(m.positions[i as usize])).fold(Vec3::INFINITY, |a, b| a.min(b));
            let thi = t.iter().map(|&i| Vec3::from(m.positions[i as usize])).fold(Vec3::NEG_INFINITY, |a, b| a.max(b));
            if tlo.cmple(hi).all() && thi.cmpge(lo).all() { n += 1; b.extend(tlo); b.extend(thi); }
        }
        if n > 0 {
            let id = m.instance_ids[0];
            let name = s.semantics.instance(id).map(|i| i.name.clone()).unwrap_or("structure".into());
            println!("mesh {k} {name}: {n} tris, bbox {:?} {:?}", b.min, b.max);
        }
    }
}
