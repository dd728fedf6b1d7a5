//! Body dimensions and camera mount from a URDF robot description (ROS axes: X forward, Y left, Z up).

use super::{BodyError, BodySpec};
use glam::{DQuat, DVec3};
use std::collections::{HashMap, HashSet, VecDeque};
use std::path::{Path, PathBuf};

/// A rigid transform in the robot's base frame (ROS axes).
#[derive(Clone, Copy, Debug)]
struct Xf {
    rot: DQuat,
    pos: DVec3,
}

impl Xf {
    const IDENTITY: Xf = Xf { rot: DQuat::IDENTITY, pos: DVec3::ZERO };

    /// URDF `<origin xyz rpy>`: fixed-axis roll (X), pitch (Y), yaw (Z), i.e. R = Rz·Ry·Rx.
    fn from_origin(o: &urdf_rs::Pose) -> Xf {
        let (r, p, y) = (o.rpy[0], o.rpy[1], o.rpy[2]);
        let rot = DQuat::from_rotation_z(y) * DQuat::from_rotation_y(p) * DQuat::from_rotation_x(r);
        Xf { rot, pos: DVec3::new(o.xyz[0], o.xyz[1], o.xyz[2]) }
    }
    fn then(&self, child: &Xf) -> Xf {
        Xf { rot: (self.rot * child.rot).normalize(), pos: self.pos + self.rot * child.pos }
    }
    fn point(&self, p: DVec3) -> DVec3 {
        self.pos + self.rot * p
    }
}

/// Extent of the collision geometry in the base frame.
struct Extent {
    z_min: f64,
    z_max: f64,
    /// Largest distance from the base's vertical (Z) axis.
    r_max: f64,
    count: usize,
}

impl Extent {
    fn new() -> Self {
        Extent { z_min: f64::INFINITY, z_max: f64::NEG_INFINITY, r_max: 0.0, count: 0 }
    }
    fn point(&mut self, p: DVec3) {
        self.z(p.z, p.z);
        self.r(p.truncate().length());
    }
    fn z(&mut self, lo: f64, hi: f64) {
        self.z_min = self.z_min.min(lo);
        self.z_max = self.z_max.max(hi);
    }
    fn r(&mut self, r: f64) {
        self.r_max = self.r_max.max(r);
    }
}

pub(super) fn from_urdf(path: &Path, camera_link: &str) -> Result<(BodySpec, [f32; 3], f32), BodyError> {
    let err = |m: String| BodyError::Urdf { path: path.to_path_buf(), message: m };
    let text = api::fsutil::read_text_capped(path, api::fsutil::MAX_TEXT_BYTES).map_err(|e| err(format!("cannot read the file: {e}")))?;
    let robot = urdf_rs::read_from_string(&text).map_err(|e| err(format!("not a valid URDF: {e}")))?;
    if robot.links.is_empty() {
        return Err(err("the robot has no links".into()));
    }
    // NaN or ∞ in any origin would place the camera or the body nowhere (an all-zero depth image, silently).
    let finite = |o: &urdf_rs::Pose| o.xyz.iter().chain(o.rpy.iter()).all(|v| v.is_finite());
    for j in &robot.joints {
        if !finite(&j.origin) {
            return Err(err(format!("joint '{}': <origin xyz=\"{:?}\" rpy=\"{:?}\"> must be finite numbers", j.name, &j.origin.xyz[..], &j.origin.rpy[..])));
        }
    }
    for l in &robot.links {
        for c in &l.collision {
            if !finite(&c.origin) {
                return Err(err(format!("link '{}': a <collision> <origin> is not finite ({:?} {:?})", l.name, &c.origin.xyz[..], &c.origin.rpy[..])));
            }
        }
    }

    // The kinematic tree: the root link is the one that is nobody's child.
    let link_names: HashSet<&str> = robot.links.iter().map(|l| l.name.as_str()).collect();
    let mut children: HashMap<&str, Vec<&urdf_rs::Joint>> = HashMap::new();
    let mut is_child: HashSet<&str> = HashSet::new();
    for j in &robot.joints {
        for l in [&j.parent.link, &j.child.link] {
            if !link_names.contains(l.as_str()) {
                return Err(err(format!("joint '{}' refers to unknown link '{l}'", j.name)));
            }
        }
        if !is_child.insert(j.child.link.as_str()) {
            return Err(err(format!("link '{}' is the child of more than one joint", j.child.link)));
        }
        children.entry(j.parent.link.as_str()).or_default().push(j);
    }
    let roots: Vec<&str> = robot.links.iter().map(|l| l.name.as_str()).filter(|n| !is_child.contains(n)).collect();
    let root = match roots.as_slice() {
        [r] => *r,
        [] => return Err(err("the joints form a cycle: no root link".into())),
        many => return Err(err(format!("expected one root link, found {}: {}", many.len(), many.join(", ")))),
    };

    // Link poses in the root frame at zero joint positions (joint frames are their origins).
    let mut poses: HashMap<&str, Xf> = HashMap::new();
    poses.insert(root, Xf::IDENTITY);
    let mut queue = VecDeque::from([root]);
    while let Some(l) = queue.pop_front() {
        let parent = poses[l];
        for j in children.get(l).map(Vec::as_slice).unwrap_or(&[]) {
            let c = j.child.link.as_str();
            if poses.insert(c, parent.then(&Xf::from_origin(&j.origin))).is_none() {
                queue.push_back(c);
            }
        }
    }

    let base_dir = path.parent().unwrap_or(Path::new("."));
    let mut ext = Extent::new();
    let mut skipped = Vec::new();
    for link in &robot.links {
        let Some(lp) = poses.get(link.name.as_str()) else { continue };
        for c in &link.collision {
            let xf = lp.then(&Xf::from_origin(&c.origin));
            add_geometry(&mut ext, &xf, &c.geometry, base_dir, &link.name, &mut skipped);
        }
    }
    for s in &skipped {
        log::warn!("{}: {s}", path.display());
    }
    let finite = ext.z_min.is_finite() && ext.z_max.is_finite();
    if ext.count == 0 || !finite || ext.z_max <= ext.z_min {
        let visuals: usize = robot.links.iter().map(|l| l.visual.len()).sum();
        let mut msg = format!("no usable collision geometry ({visuals} visual elements are not used)");
        if !skipped.is_empty() {
            msg += &format!("; skipped: {}", skipped.join("; "));
        }
        return Err(err(msg));
    }

    let Some(cam) = poses.get(camera_link) else {
        let mut names: Vec<&str> = robot.links.iter().map(|l| l.name.as_str()).collect();
        names.sort_unstable();
        return Err(err(format!("no link named '{camera_link}'; links: {}", names.join(", "))));
    };
    let view_axis = if camera_link.to_ascii_lowercase().contains("optical") { DVec3::Z } else { DVec3::X };
    let look = cam.rot * view_axis;
    let pitch = look.z.atan2(look.truncate().length());
    let yaw_off = look.y.atan2(look.x);
    if look.truncate().length() > 1e-6 && yaw_off.abs() > 1e-3 {
        log::warn!("{}: camera link '{camera_link}' looks {:.1}° off the robot's forward axis; only its pitch is used", path.display(), yaw_off.to_degrees());
    }

    let height = ext.z_max - ext.z_min;
    let def = BodySpec::default();
    let spec = BodySpec { radius_m: ext.r_max as f32, height_m: height as f32, max_climb_m: def.max_climb_m.min(0.5 * height as f32), ..def };
    spec.validate().map_err(|m| err(format!("derived body is unusable: {m}")))?;
    // ROS (x fwd, y left, z up) → Habitat (x right, y up, −z fwd): (−y, z, −x), z measured from the floor contact.
    let p = cam.pos;
    let camera = [(-p.y) as f32, (p.z - ext.z_min) as f32, (-p.x) as f32];
    Ok((spec, camera, pitch as f32))
}

/// Add one collision element (already placed by `xf`) to the extent. Unloadable meshes are recorded in `skipped`.
fn add_geometry(ext: &mut Extent, xf: &Xf, g: &urdf_rs::Geometry, base_dir: &Path, link: &str, skipped: &mut Vec<String>) {
    use urdf_rs::Geometry as G;
    match g {
        G::Box { size } => {
            let h = DVec3::new(size[0], size[1], size[2]).abs() * 0.5;
            for i in 0..8 {
                let s = DVec3::new(if i & 1 == 0 { -1.0 } else { 1.0 }, if i & 2 == 0 { -1.0 } else { 1.0 }, if i & 4 == 0 { -1.0 } else { 1.0 });
                ext.point(xf.point(h * s));
            }
            ext.count += 1;
        }
        G::Sphere { radius } => {
            let (c, r) = (xf.pos, radius.abs());
            ext.z(c.z - r, c.z + r);
            ext.r(c.truncate().length() + r);
            ext.count += 1;
        }
        G::Cylinder { radius, length } => {
            // Axis along local Z. Vertical extent is exact; the horizontal one samples the two rim circles.
            let (r, half) = (radius.abs(), length.abs() * 0.5);
            let axis = xf.rot * DVec3::Z;
            let hz = axis.z.abs() * half + r * (1.0 - axis.z * axis.z).max(0.0).sqrt();
            ext.z(xf.pos.z - hz, xf.pos.z + hz);
            let (u, w) = (xf.rot * DVec3::X, xf.rot * DVec3::Y);
            const N: usize = 256;
            for end in [-half, half] {
                let c = xf.pos + axis * end;
                for k in 0..N {
                    let a = std::f64::consts::TAU * k as f64 / N as f64;
                    ext.r((c + (u * a.cos() + w * a.sin()) * r).truncate().length());
                }
            }
            ext.count += 1;
        }
        G::Capsule { radius, length } => {
            let (r, half) = (radius.abs(), length.abs() * 0.5);
            let axis = xf.rot * DVec3::Z;
            for e in [xf.pos - axis * half, xf.pos + axis * half] {
                ext.z(e.z - r, e.z + r);
                ext.r(e.truncate().length() + r);
            }
            ext.count += 1;
        }
        G::Mesh { filename, scale } => {
            let scale = scale.map(|s| DVec3::new(s[0], s[1], s[2])).unwrap_or(DVec3::ONE);
            let Some(file) = resolve_mesh(filename, base_dir) else {
                skipped.push(format!("link '{link}': mesh '{filename}' not found"));
                return;
            };
            match load_mesh_vertices(&file) {
                Ok(vs) if !vs.is_empty() => {
                    for v in vs {
                        ext.point(xf.point(v * scale));
                    }
                    ext.count += 1;
                }
                Ok(_) => skipped.push(format!("link '{link}': mesh '{}' has no vertices", file.display())),
                Err(e) => skipped.push(format!("link '{link}': mesh '{}': {e}", file.display())),
            }
        }
    }
}

/// `package://pkg/rest`, `file://path` or a path relative to the URDF's folder. `package://` is looked up in
/// the URDF's folder and its ancestors (as `rest` and as `pkg/rest`), since there is no ROS package index.
fn resolve_mesh(filename: &str, base_dir: &Path) -> Option<PathBuf> {
    if let Some(rest) = filename.strip_prefix("package://") {
        let (pkg, rel) = rest.split_once('/')?;
        for dir in base_dir.ancestors().take(5) {
            for cand in [dir.join(rel), dir.join(pkg).join(rel)] {
                if cand.is_file() {
                    return Some(cand);
                }
            }
        }
        return None;
    }
    let p = Path::new(filename.strip_prefix("file://").unwrap_or(filename));
    let p = if p.is_absolute() { p.to_path_buf() } else { base_dir.join(p) };
    p.is_file().then_some(p)
}

/// Vertex positions of an OBJ or STL (binary or ASCII) file.
fn load_mesh_vertices(file: &Path) -> Result<Vec<DVec3>, String> {
    let ext = file.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    match ext.as_str() {
        "obj" => {
            let (models, _) = tobj::load_obj(file, &tobj::LoadOptions::default()).map_err(|e| e.to_string())?;
            Ok(models.iter().flat_map(|m| m.mesh.positions.chunks_exact(3).map(|p| DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64))).collect())
        }
        "stl" => {
            let bytes = std::fs::read(file).map_err(|e| e.to_string())?;
            parse_stl(&bytes)
        }
        other => Err(format!("unsupported mesh format '.{other}' (OBJ and STL are read)")),
    }
}

fn parse_stl(bytes: &[u8]) -> Result<Vec<DVec3>, String> {
    let binary_len = |n: usize| 84 + 50 * n;
    if bytes.len() >= 84 {
        let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
        if bytes.len() == binary_len(n) {
            let f = |o: usize| f32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]) as f64;
            let mut out = Vec::with_capacity(3 * n);
            for t in 0..n {
                let base = 84 + 50 * t + 12;
                for v in 0..3 {
                    let o = base + 12 * v;
                    out.push(DVec3::new(f(o), f(o + 4), f(o + 8)));
                }
            }
            return Ok(out);
        }
    }
    let text = std::str::from_utf8(bytes).map_err(|_| "not a valid binary or ASCII STL".to_string())?;
    let mut out = Vec::new();
    for line in text.lines() {
        let mut it = line.split_whitespace();
        if it.next() == Some("vertex") {
            let c: Vec<f64> = it.filter_map(|s| s.parse().ok()).collect();
            if c.len() != 3 {
                return Err(format!("bad STL vertex line '{}'", line.trim()));
            }
            out.push(DVec3::new(c[0], c[1], c[2]));
        }
    }
    if out.is_empty() {
        return Err("not a valid binary or ASCII STL".into());
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const LEGS: [(&str, f64, f64); 4] = [("fl", 0.25, 0.12), ("fr", 0.25, -0.12), ("rl", -0.25, 0.12), ("rr", -0.25, -0.12)];

    /// A quadruped: a 0.6 × 0.3 × 0.15 box body with its centre 0.35 m above the feet, two-segment legs
    /// (cylinders r 0.03, 0.175 long each, revolute hips and knees), a capsule tail lying along −X and a head
    /// camera link at the front pitched 0.2 rad down with a 0.05 m sphere on it.
    fn quadruped() -> String {
        let mut s = String::from(
            r#"<?xml version="1.0"?>
<robot name="quad">
  <link name="base_link">
    <visual><geometry><box size="0.6 0.3 0.15"/></geometry></visual>
    <collision><geometry><box size="0.6 0.3 0.15"/></geometry></collision>
  </link>
  <link name="head_camera">
    <collision><geometry><sphere radius="0.05"/></geometry></collision>
  </link>
  <joint name="head_joint" type="fixed">
    <parent link="base_link"/><child link="head_camera"/>
    <origin xyz="0.3 0 0.05" rpy="0 0.2 0"/>
  </joint>
  <link name="tail">
    <collision><origin xyz="-0.05 0 0" rpy="0 1.5707963267948966 0"/><geometry><capsule radius="0.02" length="0.1"/></geometry></collision>
  </link>
  <joint name="tail_joint" type="fixed">
    <parent link="base_link"/><child link="tail"/><origin xyz="-0.3 0 0.05"/>
  </joint>
"#,
        );
        for (n, x, y) in LEGS {
            s += &format!(
                r#"  <link name="{n}_thigh"><collision><origin xyz="0 0 -0.0875"/><geometry><cylinder radius="0.03" length="0.175"/></geometry></collision></link>
  <link name="{n}_shin"><collision><origin xyz="0 0 -0.0875"/><geometry><cylinder radius="0.03" length="0.175"/></geometry></collision></link>
  <joint name="{n}_hip" type="revolute"><parent link="base_link"/><child link="{n}_thigh"/><origin xyz="{x} {y} 0"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
  <joint name="{n}_knee" type="revolute"><parent link="{n}_thigh"/><child link="{n}_shin"/><origin xyz="0 0 -0.175"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
"#
            );
        }
        s + "</robot>\n"
    }

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn quadruped_dimensions_by_hand() {
        let dir = tempfile::tempdir().unwrap();
        let path = write(dir.path(), "quad.urdf", &quadruped());
        let (spec, cam, pitch) = BodySpec::from_urdf(&path, "head_camera").unwrap();
        // Lowest point: feet at 0 − 0.175 − 0.175 = −0.35 m. Highest: the head sphere, 0.05 + 0.05 = 0.10 m.
        assert!((spec.height_m - 0.45).abs() < 1e-5, "{spec:?}");
        // Widest: the tail capsule's far end, x = −0.3 − 0.1 − 0.02 = −0.42 m (box corners: √(0.3² + 0.15²) = 0.335;
        // head sphere 0.35; legs √(0.25² + 0.12²) + 0.03 = 0.307).
        assert!((spec.radius_m - 0.42).abs() < 1e-5, "{spec:?}");
        assert_eq!(spec.max_climb_m, 0.2);
        assert_eq!(spec.forward_step_m, 0.25);
        // Camera: ROS (0.3, 0, 0.05) → z above the feet 0.40 → Habitat (−y, z, −x) = (0, 0.40, −0.30).
        assert!(max_diff(cam, [0.0, 0.40, -0.30]) < 1e-5, "{cam:?}");
        // Positive ROS pitch tilts +X down: Habitat pitch −0.2 (looking down).
        assert!((pitch + 0.2).abs() < 1e-5, "{pitch}");
    }

    fn max_diff(a: [f32; 3], b: [f32; 3]) -> f32 {
        (0..3).map(|k| (a[k] - b[k]).abs()).fold(0.0, f32::max)
    }

    #[test]
    fn rotated_cylinder_and_meshes() {
        let dir = tempfile::tempdir().unwrap();
        // A unit cube OBJ scaled by (0.2, 0.4, 1.0), and an ASCII STL triangle, plus a missing .dae (skipped).
        write(dir.path(), "cube.obj", "v -0.5 -0.5 -0.5\nv 0.5 -0.5 -0.5\nv 0.5 0.5 -0.5\nv -0.5 0.5 -0.5\nv -0.5 -0.5 0.5\nv 0.5 -0.5 0.5\nv 0.5 0.5 0.5\nv -0.5 0.5 0.5\nf 1 2 3\nf 5 6 7\n");
        std::fs::create_dir_all(dir.path().join("meshes")).unwrap();
        write(
            &dir.path().join("meshes"),
            "fin.stl",
            "solid fin\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 0 0.7 0\nvertex 0 0 0.3\nendloop\nendfacet\nendsolid fin\n",
        );
        let urdf = r#"<robot name="r">
  <link name="base">
    <collision><origin xyz="0 0 0.5"/><geometry><mesh filename="cube.obj" scale="0.2 0.4 1.0"/></geometry></collision>
    <collision><geometry><mesh filename="package://mybot/meshes/fin.stl"/></geometry></collision>
    <collision><geometry><mesh filename="package://mybot/meshes/missing.dae"/></geometry></collision>
    <collision><origin xyz="0.1 0 1.2" rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.1" length="0.4"/></geometry></collision>
  </link>
  <link name="cam_optical"/>
  <joint name="j" type="fixed"><parent link="base"/><child link="cam_optical"/><origin xyz="0 0 1.0" rpy="0 0 0"/></joint>
</robot>"#;
        let path = write(dir.path(), "r.urdf", urdf);
        let (spec, cam, pitch) = BodySpec::from_urdf(&path, "cam_optical").unwrap();
        // Cube: z ∈ [0, 1], corners at √(0.1² + 0.2²). Fin: y up to 0.7 → radius 0.7. Cylinder lying along Y
        // (roll 90°) at z 1.2: z ∈ [1.1, 1.3]; its rim reaches √(0.2² + 0.2²) = 0.283 (< 0.7).
        assert!((spec.height_m - 1.3).abs() < 1e-5, "{spec:?}");
        assert!((spec.radius_m - 0.7).abs() < 1e-5, "{spec:?}");
        // Optical frame: looks along +Z, straight up.
        assert!((pitch - std::f32::consts::FRAC_PI_2).abs() < 1e-5, "{pitch}");
        assert!((cam[1] - 1.0).abs() < 1e-5, "{cam:?}");
    }

    #[test]
    fn errors_name_the_file_and_the_problem() {
        let dir = tempfile::tempdir().unwrap();
        let path = write(dir.path(), "quad.urdf", &quadruped());
        let e = BodySpec::from_urdf(&path, "camera").unwrap_err().to_string();
        assert!(e.contains("quad.urdf") && e.contains("no link named 'camera'") && e.contains("head_camera") && e.contains("fl_shin"), "{e}");

        let p = write(dir.path(), "novis.urdf", r#"<robot name="x"><link name="a"><visual><geometry><box size="1 1 1"/></geometry></visual></link></robot>"#);
        let e = BodySpec::from_urdf(&p, "a").unwrap_err().to_string();
        assert!(e.contains("novis.urdf") && e.contains("no usable collision geometry"), "{e}");

        let p = write(dir.path(), "bad.urdf", "<robot><link name=");
        let e = BodySpec::from_urdf(&p, "a").unwrap_err().to_string();
        assert!(e.contains("bad.urdf") && e.contains("not a valid URDF"), "{e}");

        let e = BodySpec::from_urdf(&dir.path().join("nope.urdf"), "a").unwrap_err().to_string();
        assert!(e.contains("nope.urdf") && e.contains("cannot read"), "{e}");

        let p = write(
            dir.path(),
            "two.urdf",
            r#"<robot name="x"><link name="a"><collision><geometry><sphere radius="0.1"/></geometry></collision></link><link name="b"/></robot>"#,
        );
        let e = BodySpec::from_urdf(&p, "a").unwrap_err().to_string();
        assert!(e.contains("two.urdf") && e.contains("root link"), "{e}");

        let p = write(
            dir.path(),
            "mesh.urdf",
            r#"<robot name="x"><link name="a"><collision><geometry><mesh filename="gone.stl"/></geometry></collision></link></robot>"#,
        );
        let e = BodySpec::from_urdf(&p, "a").unwrap_err().to_string();
        assert!(e.contains("gone.stl") && e.contains("not found"), "{e}");
    }

    #[test]
    fn binary_stl() {
        let mut b = vec![0u8; 80];
        b.extend(1u32.to_le_bytes());
        b.extend([0u8; 12]);
        for v in [[0.0f32, 0.0, 0.0], [1.0, 2.0, 3.0], [-1.0, 0.5, 0.0]] {
            for c in v {
                b.extend(c.to_le_bytes());
            }
        }
        b.extend([0u8; 2]);
        let vs = parse_stl(&b).unwrap();
        assert_eq!(vs.len(), 3);
        assert_eq!(vs[1], DVec3::new(1.0, 2.0, 3.0));
        assert!(parse_stl(b"garbage").is_err());
    }
}
