//! The bundled Sweet Home 3D scenes and the scene formats: re-import from Debian's `sweethome3d` (installed by
//! `.ci/run`), renders from the homes' stored cameras, instance ids on the right furniture, room reachability,
//! malformed homes, the GLB writer's round trip, and an HM3D-layout fixture.
//!
//! `MCNAV_TEST_RENDERS=DIR` also writes the stored-camera renders as PNGs to DIR for a look.

use glam::{Vec2, Vec3};
use sim::authoring::sh3d;
use sim::nav::{NavMesh, NavMeshSettings};
use sim::render::{Backend, RenderContext, SceneRenderer, SensorTarget};
use sim::scene::{self, Material, Mesh, Scene, Texture};
use sim::sensor::{Frame, Pose, SensorSpec};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

mod common;
use common::mcnav;

fn jar() -> PathBuf {
    let p = PathBuf::from(sh3d::DEFAULT_SH3D_JAR);
    assert!(p.is_file(), "{} missing: install Debian's sweethome3d (.ci/run does)", p.display());
    p
}

fn opts() -> sh3d::ImportOptions {
    sh3d::ImportOptions { sh3d_jar: jar(), ..Default::default() }
}

fn bundled(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes").join(name).join(format!("{name}.glb"))
}

fn ctx() -> &'static RenderContext {
    static C: OnceLock<RenderContext> = OnceLock::new();
    C.get_or_init(|| RenderContext::new(Backend::Auto).expect("a software renderer (lavapipe or llvmpipe) is installed"))
}

fn render(scene: &Scene, pose: &Pose, w: u32, h: u32, hfov: f32) -> Frame {
    let spec = SensorSpec { width: w, height: h, hfov_deg: hfov, ..Default::default() };
    let r = SceneRenderer::new(ctx(), scene).unwrap();
    let mut t = SensorTarget::new(ctx(), &spec).unwrap();
    r.render(ctx(), &mut t, pose).unwrap()
}

fn save_rgb(f: &Frame, path: &Path) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    image::RgbImage::from_raw(f.width, f.height, f.rgb.clone()).unwrap().save(path).unwrap();
}

#[test]
fn bundled_homes_are_reproduced_by_reimporting_the_debian_package() {
    for name in sh3d::EXAMPLE_HOMES {
        let imp = sh3d::import(&format!("example:{name}"), &opts()).unwrap_or_else(|e| panic!("{name}: {e}"));
        let path = bundled(name);
        let committed = scene::load(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(committed.triangle_count(), imp.scene.triangle_count(), "{name}: triangles");
        assert_eq!(committed.semantics, imp.scene.semantics, "{name}: instance list and regions");
        assert_eq!(
            committed.geometry_hash(),
            imp.scene.geometry_hash(),
            "{name}: geometry hash (re-run `mcnav scenes import-sh3d example:{name} --out scenes/{name} --force`)"
        );
        let rec = sh3d::read_record(&path).expect("NAME.sh3d.json beside the scene").unwrap();
        assert_eq!(rec.geometry_hash, imp.record.geometry_hash, "{name}");
        assert_eq!(rec.cameras, imp.record.cameras, "{name}");
        assert_eq!(rec.rooms, imp.record.rooms, "{name}");
        assert!(rec.properties["License"].contains("CC-BY") && rec.properties["License"].contains("GNU General Public License"), "{name}: licence recorded");
        // Every piece of the home is an instance with a project category, room and box.
        for i in &committed.semantics.instances {
            assert!(!i.aabb.is_empty() && !i.category.is_empty() && i.name == format!("{}_{}", i.category, i.id), "{name}: {i:?}");
            assert!(i.attributes.contains_key("color") && i.attributes.contains_key("type"), "{name}: {i:?}");
        }
        let counts = committed.semantics.counts_by_category();
        for cat in ["chair", "plant", "bed", "toilet", "table", "door", "window"] {
            assert!(counts.get(cat).copied().unwrap_or(0) > 0, "{name}: no {cat} in {counts:?}");
        }
    }
}

/// Stored cameras whose view is blocked in the imported home, as their `blocked_by` says: the home's designer saw
/// these doors closed (or half open), but doors are imported open and the leaf stands right in front of the camera.
const BLOCKED_CAMERAS: &[(&str, &str)] = &[("2BedroomApartment", "Bedroom #1"), ("2BedroomApartment", "Kitchen")];

#[test]
fn stored_cameras_show_the_furnished_rooms() {
    let dump = std::env::var_os("MCNAV_TEST_RENDERS").map(PathBuf::from);
    let mut bad = Vec::new();
    for name in sh3d::EXAMPLE_HOMES {
        let path = bundled(name);
        let s = scene::load(&path).unwrap();
        let rec = sh3d::read_record(&path).unwrap().unwrap();
        assert!(!rec.cameras.is_empty(), "{name}: stored cameras");
        let r = SceneRenderer::new(ctx(), &s).unwrap();
        for cam in &rec.cameras {
            let spec = SensorSpec { width: 320, height: 240, hfov_deg: cam.hfov_deg, ..Default::default() };
            let mut t = SensorTarget::new(ctx(), &spec).unwrap();
            let f = r.render(ctx(), &mut t, &cam.pose()).unwrap();
            let n = f.instance.len() as f32;
            let furniture = f.instance.iter().filter(|&&i| i != 0).count() as f32 / n;
            let mut ids: Vec<u32> = f.instance.iter().copied().filter(|&i| i != 0).collect();
            ids.sort();
            ids.dedup();
            let hit = f.depth.iter().filter(|&&d| d > 0.0).count() as f32 / n;
            if let Some(d) = &dump {
                save_rgb(&f, &d.join(format!("{name}_{}.png", cam.name.replace([' ', '#'], "_"))));
            }
            // A camera outside every room (the multi-level houses' 'Exterior' views) sees the house and the sky.
            let outside = !rec.rooms.iter().any(|r| r.contains(cam.position[0], cam.position[2]));
            if outside {
                if hit <= 0.2 || ids.len() < 3 {
                    bad.push(format!("{name} '{}' (outside): {:.0} % of pixels hit geometry, {} instances", cam.name, hit * 100.0, ids.len()));
                }
                continue;
            }
            if hit <= 0.9 {
                bad.push(format!("{name} '{}': only {:.0} % of pixels hit geometry (camera outside?)", cam.name, hit * 100.0));
            }
            let listed = BLOCKED_CAMERAS.contains(&(name, cam.name.as_str()));
            if listed != cam.blocked_by.is_some() {
                bad.push(format!("{name} '{}': blocked_by {:?} but listed as blocked: {listed}", cam.name, cam.blocked_by));
            }
            // The largest single instance in view (a door leaf in the blocked views).
            let mut per: std::collections::HashMap<u32, usize> = std::collections::HashMap::new();
            for &i in f.instance.iter().filter(|&&i| i != 0) {
                *per.entry(i).or_default() += 1;
            }
            let largest = per.values().copied().max().unwrap_or(0) as f32 / n;
            if !(listed || (furniture > 0.05 && ids.len() >= 3 && largest < 0.5)) {
                bad.push(format!(
                    "{name} '{}': furniture covers {:.1} %, {} instances, the largest {:.0} %",
                    cam.name,
                    furniture * 100.0,
                    ids.len(),
                    largest * 100.0
                ));
            }
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

#[test]
fn instance_ids_land_on_the_right_furniture() {
    let (mut checked, mut wrong) = (0, Vec::new());
    for name in sh3d::EXAMPLE_HOMES {
        check_centre_pixels(name, &mut checked, &mut wrong);
    }
    eprintln!("{checked} unoccluded furniture centres checked, {} wrong", wrong.len());
    assert!(checked >= 60, "only {checked} unoccluded furniture centres in the stored views");
    assert!(wrong.is_empty(), "{} of {checked} centre pixels disagree:\n{}", wrong.len(), wrong.join("\n"));
}

/// For every stored camera of a home and every instance whose box centre projects into the view: when the first
/// surface along that pixel's ray (CPU ray cast) belongs to the instance, the rendered id and depth must match.
fn check_centre_pixels(name: &str, checked: &mut usize, wrong: &mut Vec<String>) {
    let path = bundled(name);
    let s = scene::load(&path).unwrap();
    let rec = sh3d::read_record(&path).unwrap().unwrap();
    let (w, h) = (640u32, 480u32);
    for cam in &rec.cameras {
        let spec = SensorSpec { width: w, height: h, hfov_deg: cam.hfov_deg, ..Default::default() };
        let k = spec.intrinsics();
        let pose = cam.pose();
        let f = render(&s, &pose, w, h, cam.hfov_deg);
        let view = pose.view();
        for inst in &s.semantics.instances {
            // The centre pixel of the projected box.
            let c = view.transform_point3(inst.aabb.center());
            if c.z > -0.3 {
                continue;
            }
            let (u, v) = (k.cx + k.fx * c.x / -c.z, k.cy - k.fy * c.y / -c.z);
            if !(u >= 1.0 && v >= 1.0 && u < (w - 1) as f32 && v < (h - 1) as f32) {
                continue;
            }
            let (px, py) = (u.floor() as u32, v.floor() as u32);
            let dir_cam = k.unproject(px as f32 + 0.5, py as f32 + 0.5, 1.0);
            let dir = (pose.rotation * dir_cam).normalize();
            // Unoccluded: the first surface along that pixel's ray belongs to the instance.
            let Some((dist, hit)) = scene::first_hit(&s.meshes, pose.position, dir) else { continue };
            if hit != inst.id {
                continue;
            }
            *checked += 1;
            let i = f.index(px, py);
            let planar = dist * dir.dot(pose.forward());
            if f.instance[i] != inst.id || (f.depth[i] - planar).abs() > 0.02 * planar {
                wrong.push(format!(
                    "{name} '{}' {} at ({px},{py}): rendered id {} depth {:.3}, ray hit at {:.3}",
                    cam.name, inst.name, f.instance[i], f.depth[i], planar
                ));
            }
        }
    }
}

/// Rooms whose floor centre may be off the main island. Doors are imported open and thresholds join the floors;
/// these three rooms of 3BedroomHouseWithMezzanine's 2nd floor lie behind French windows whose frame stands 25 cm
/// above the floor (more than the 20 cm climb), and the flat 'Roof' has no door at all. The importer records them
/// (`unreachable_rooms`), and `scenes validate` reports them.
const UNREACHABLE_ROOMS: &[(&str, &str)] =
    &[("3BedroomHouseWithMezzanine", "Terrace"), ("3BedroomHouseWithMezzanine", "Roof"), ("3BedroomHouseWithMezzanine", "Balcony")];

#[test]
fn every_room_floor_is_on_the_main_island() {
    for name in sh3d::EXAMPLE_HOMES {
        let path = bundled(name);
        let s = scene::load(&path).unwrap();
        let rec = sh3d::read_record(&path).unwrap().unwrap();
        let nm = NavMesh::for_scene(&s, &NavMeshSettings::default(), None).unwrap();
        let main = nm.main_island().expect("a navmesh");
        assert!(nm.area_m2(Some(main)) > 0.5 * nm.area_m2(None), "{name}: one main island");
        let reach = sim::authoring::sh3d::reach::room_reachability(&rec.rooms, &nm);
        assert_eq!(reach.len(), rec.rooms.iter().filter(|r| r.floor_visible).count());
        for r in reach {
            let excepted = UNREACHABLE_ROOMS.contains(&(name, r.name.as_str()));
            assert!(r.on_main_island || excepted, "{name}: room '{}' (region {}) not on the main island (probe {:?})", r.name, r.region, r.probe);
        }
    }
}

#[test]
fn validate_lists_objectnav_instances_and_fails_with_reasons() {
    let o = mcnav(&["scenes", "validate", "scenes"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{out}\n{}", String::from_utf8_lossy(&o.stderr));
    for name in sh3d::EXAMPLE_HOMES {
        let line = out.lines().find(|l| l.contains(&format!("{name}.glb: ok"))).unwrap_or_else(|| panic!("{name} not ok:\n{out}"));
        assert!(line.contains("main island"), "{line}");
    }
    assert!(out.contains("objectnav chair") && out.contains("objectnav bed") && out.contains("objectnav toilet"), "{out}");
    assert!(out.contains("synthetic_flat.obj: ok"), "{out}");

    // A scene without instances and a broken file: both fail, each with its reason.
    let dir = tempfile::tempdir().unwrap();
    let bare = scene::shapes::scene_from(vec![scene::shapes::floor_quad(0.0, 0.0, 4.0, 4.0, 0.0, 0)], &[[0.7, 0.7, 0.7, 1.0]]);
    sim::authoring::export::write_glb(&bare, &dir.path().join("bare/bare.glb")).unwrap();
    std::fs::create_dir_all(dir.path().join("broken")).unwrap();
    std::fs::write(dir.path().join("broken/broken.glb"), b"glTF not really").unwrap();
    let o = mcnav(&["scenes", "validate", dir.path().to_str().unwrap()]);
    let out = String::from_utf8_lossy(&o.stdout);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{out}");
    assert!(out.contains("bare.glb: FAIL") && out.contains("no ObjectNav goal instances"), "{out}");
    assert!(out.contains("broken.glb: FAIL") && out.contains("does not load"), "{out}");
    assert!(err.contains("2 of 2 scenes failed"), "{err}");
}

fn home(body: &str) -> String {
    format!("<?xml version='1.0'?>\n<home version='5500' wallHeight='250.0'>\n{body}</home>\n")
}

#[test]
fn malformed_homes_fail_with_a_clear_error_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let chair = "<pieceOfFurniture catalogId='eTeks#chair' name='Chair' model='com/eteks/sweethome3d/io/resources/chair.obj' x='100' y='100' width='40' depth='40' height='90'/>\n";
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        ("broken", home("<room name='Kitchen'>\n<point x='0' y='0'/>\n"), vec!["broken.xml", "line", "XML"]),
        (
            "missing_model",
            home(&chair.replace("chair.obj", "no_such_chair.obj")),
            vec!["missing_model.xml", "<pieceOfFurniture> 'Chair' (line 3)", "no_such_chair.obj", "not found"],
        ),
        ("zero_size", home(&chair.replace("depth='40'", "depth='0'")), vec!["zero_size.xml", "<pieceOfFurniture> 'Chair' (line 3)", "zero-size piece"]),
        (
            "bad_stairs",
            home(&chair.replace("height='90'", "height='90' staircaseCutOutShape='M0,0 C 1 1 2 2 3 3 z'")),
            vec!["bad_stairs.xml", "<pieceOfFurniture> 'Chair' (line 3)", "staircaseCutOutShape", "'C' is not supported"],
        ),
        ("not_a_home", "<?xml version='1.0'?>\n<furnitureCatalog/>\n".to_string(), vec!["not_a_home.xml", "expected <home>"]),
        ("bad_number", home(&chair.replace("x='100'", "x='left'")), vec!["<pieceOfFurniture> 'Chair' (line 3)", "x='left' is not a number"]),
        ("huge_number", home(&chair.replace("x='100'", "x='1e38'")), vec!["<pieceOfFurniture> 'Chair' (line 3)", "x='1e38' is out of range"]),
        // A room polygon over the stated maximum (ear clipping is quadratic), refused naming the room's line.
        (
            "huge_room",
            home(&format!("<room name='Hall'>\n{}</room>\n", "<point x='0' y='0'/>\n".repeat(20_001))),
            vec!["huge_room.xml", "line 3", "at most 20000 points, has 20001"],
        ),
        // 100,000 nested furniture groups: refused at once (every walk of the tree would recurse that deep).
        (
            "nested",
            home(&("<furnitureGroup name='g'>".repeat(100_000) + chair + &"</furnitureGroup>".repeat(100_000))),
            vec!["nested.xml", "line 3", "nested deeper than 256 levels"],
        ),
    ];
    for (name, xml, expect) in &cases {
        let input = dir.path().join(format!("{name}.xml"));
        std::fs::write(&input, xml).unwrap();
        let out = dir.path().join(format!("out_{name}"));
        let o = mcnav(&["scenes", "import-sh3d", input.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{name}: import should fail");
        for e in expect {
            assert!(err.contains(e), "{name}: error should mention '{e}': {err}");
        }
        assert!(!out.exists(), "{name}: nothing may be written");
    }
    // A .sh3d without Home.xml (saved by Sweet Home 3D before 5.3).
    let old = dir.path().join("old.sh3d");
    let mut z = zip::ZipWriter::new(std::fs::File::create(&old).unwrap());
    z.start_file("Home", zip::write::SimpleFileOptions::default()).unwrap();
    std::io::Write::write_all(&mut z, b"java serialised").unwrap();
    z.finish().unwrap();
    let e = sh3d::import(old.to_str().unwrap(), &opts()).err().unwrap().to_string();
    assert!(e.contains("old.sh3d") && e.contains("no readable Home.xml") && e.matches("old.sh3d").count() == 1, "{e}");
    let e = sh3d::import("jar:/nonexistent.jar!/x.xml", &opts()).err().unwrap().to_string();
    assert!(e.contains("/nonexistent.jar") && e.contains("cannot read"), "{e}");
}

fn png(w: u32, h: u32, rgba: [u8; 4]) -> Vec<u8> {
    let img = image::RgbaImage::from_pixel(w, h, image::Rgba(rgba));
    let mut out = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png).unwrap();
    out
}

#[test]
fn sh3d_zip_with_textures_own_models_sloped_walls_and_openings() {
    let xml = home(
        "<property name='License' value='CC0'/>\n\
         <wall id='w0' wallAtEnd='w1' xStart='0' yStart='0' xEnd='400' yEnd='0' thickness='20' height='250' heightAtEnd='150'/>\n\
         <wall id='w1' wallAtStart='w0' xStart='400' yStart='0' xEnd='400' yEnd='300' thickness='20'>\n\
           <texture attribute='leftSideTexture' name='Bricks' image='tex/bricks.png' width='50' height='50'/>\n\
         </wall>\n\
         <room name='Room'>\n<texture attribute='floorTexture' name='Tiles' image='tex/floor.png' width='40' height='40'/>\n\
           <point x='0' y='0'/><point x='400' y='0'/><point x='400' y='300'/><point x='0' y='300'/>\n</room>\n\
         <doorOrWindow catalogId='x#door' name='Door' model='models/box.obj' x='200' y='0' width='80' depth='20' height='200'/>\n\
         <pieceOfFurniture catalogId='x#crate' name='Wooden crate' model='models/box.obj' x='100' y='150' angle='1.5707964' width='60' depth='40' height='50' modelMirrored='true' modelRotation='1 0 0 0 0 -1 0 1 0'>\n\
           <material name='boxmat' color='FF0000FF'/>\n</pieceOfFurniture>\n\
         <pieceOfFurniture catalogId='x#tv' name='Flat TV' model='models/box.obj' x='300' y='200' elevation='80' width='100' depth='10' height='60'/>\n\
         <observerCamera attribute='storedCamera' name='View' x='50' y='250' z='160' yaw='2.4' pitch='0.2' fieldOfView='1.2'/>\n",
    );
    let obj = "mtllib box.mtl\ng body\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 2\nv 1 0 2\nv 1 1 2\nv 0 1 2\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n\
               usemtl boxmat\nf 1/1 4/4 3/3 2/2\nf 5/1 6/2 7/3 8/4\nf 1/1 2/2 6/3 5/4\nf 2/1 3/2 7/3 6/4\nf 3/1 4/2 8/3 7/4\nf 4/1 1/2 5/3 8/4\n";
    let mtl = "newmtl boxmat\nKd 0.2 0.6 0.2\nmap_Kd box.png\n";
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("custom.sh3d");
    let mut z = zip::ZipWriter::new(std::fs::File::create(&path).unwrap());
    let o = zip::write::SimpleFileOptions::default();
    for (name, bytes) in [
        ("Home.xml", xml.into_bytes()),
        ("models/box.obj", obj.as_bytes().to_vec()),
        ("models/box.mtl", mtl.as_bytes().to_vec()),
        ("models/box.png", png(2, 2, [200, 100, 50, 255])),
        ("tex/bricks.png", png(4, 4, [150, 40, 30, 255])),
        ("tex/floor.png", png(4, 4, [220, 220, 200, 255])),
    ] {
        z.start_file(name, o).unwrap();
        std::io::Write::write_all(&mut z, &bytes).unwrap();
    }
    z.finish().unwrap();

    let imp = sh3d::import(path.to_str().unwrap(), &opts()).unwrap();
    let s = &imp.scene;
    assert_eq!(s.textures.len(), 3, "bricks, floor and the model's map_Kd");
    assert_eq!(imp.record.properties["License"], "CC0");
    let sem = &s.semantics;
    assert_eq!(sem.instances.len(), 3);
    let (door, crate_, tv) = (&sem.instances[0], &sem.instances[1], &sem.instances[2]);
    assert_eq!((door.category.as_str(), crate_.category.as_str(), tv.category.as_str()), ("door", "wooden_crate", "tv_monitor"));
    assert_eq!(crate_.attributes["material"], "wood");
    assert_eq!(crate_.attributes["color"], "blue", "the home's material override colours the piece");
    assert_eq!(crate_.region, Some(0));
    assert_eq!(sem.regions[0].name, "Room");
    // Size after modelRotation, sizing and a quarter turn: width along z, depth along x.
    let size = crate_.aabb.size();
    assert!((size - Vec3::new(0.4, 0.5, 0.6)).length() < 1e-4, "crate size {size}");
    assert!((crate_.aabb.center() - Vec3::new(1.0, 0.25, 1.5)).length() < 1e-4, "{:?}", crate_.aabb);
    assert!((tv.aabb.min.y - 0.8).abs() < 1e-5 && (tv.aabb.max.y - 1.4).abs() < 1e-5);
    // The override has no texture, so the crate is untextured blue; the TV keeps the model's textured material.
    let mat_of = |id: u32| -> Vec<&Material> { s.meshes.iter().filter(|m| m.instance_ids[0] == id).map(|m| &s.materials[m.material]).collect() };
    assert!(mat_of(crate_.id).iter().all(|m| m.base_color_texture.is_none() && m.base_color[2] == 1.0));
    assert!(mat_of(tv.id).iter().all(|m| m.base_color_texture.is_some()));
    // Structure: the sloped wall falls from 2.5 m to 1.5 m; the door cuts wall 0 at x ∈ [1.6, 2.4] below 2 m.
    let structure: Vec<&Mesh> = s.meshes.iter().filter(|m| m.instance_ids[0] == 0).collect();
    let wall_top_near = |x: f32| {
        structure.iter().flat_map(|m| m.positions.iter()).filter(|p| (p[0] - x).abs() < 0.02 && p[2] < 0.11).map(|p| p[1]).fold(f32::NEG_INFINITY, f32::max)
    };
    assert!((wall_top_near(0.0) - 2.5).abs() < 1e-4 && (wall_top_near(1.6) - 2.1).abs() < 1e-4, "{} {}", wall_top_near(0.0), wall_top_near(1.6));
    for m in &structure {
        for t in m.indices.chunks_exact(3) {
            let c = t.iter().map(|&i| Vec3::from(m.positions[i as usize])).sum::<Vec3>() / 3.0;
            assert!(!(c.x > 1.61 && c.x < 2.39 && c.z.abs() < 0.1 && c.y > 0.01 && c.y < 1.99), "wall triangle at {c} inside the door opening");
        }
    }
    assert!(structure.iter().any(|m| s.materials[m.material].base_color_texture.is_some()), "textured wall side and floor");
    let cam = &imp.record.cameras[0];
    assert_eq!(cam.name, "View");
    assert!((Vec3::from(cam.position) - Vec3::new(0.5, 1.6, 2.5)).length() < 1e-5);
    // Sweet Home 3D's forward (−sin yaw·cos pitch, −sin pitch, cos yaw·cos pitch) is the pose's forward.
    let (yaw, pitch) = (2.4f32, 0.2f32);
    let expect = Vec3::new(-yaw.sin() * pitch.cos(), -pitch.sin(), yaw.cos() * pitch.cos());
    assert!((cam.pose().forward() - expect).length() < 1e-5, "{} vs {expect}", cam.pose().forward());

    // Written and read back through the CLI.
    let out = dir.path().join("scenes/custom");
    let o = mcnav(&["scenes", "import-sh3d", path.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let l = scene::load(&out.join("custom.glb")).unwrap();
    assert_eq!(l.semantics, imp.scene.semantics);
    assert_eq!(l.geometry_hash(), imp.scene.geometry_hash());
    assert_eq!(l.textures.len(), 3);
}

#[test]
fn glb_writer_round_trips_through_the_gltf_loader() {
    let mut s = sim::authoring::synth::furnished_flat(3_000, 2);
    s.textures.push(Texture { width: 2, height: 2, rgba: vec![255, 0, 0, 255, 0, 255, 0, 255, 0, 0, 255, 255, 255, 255, 255, 128] });
    s.materials[0].base_color_texture = Some(0);
    for (k, uv) in s.meshes[0].uvs.iter_mut().enumerate() {
        *uv = [k as f32 * 0.5, 1.0 - k as f32 * 0.25];
    }
    for c in s.meshes[1].colors.iter_mut() {
        *c = [10, 20, 30, 40];
    }
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("flat.glb");
    sim::authoring::export::write_glb(&s, &p).unwrap();
    let l = scene::load(&p).unwrap();
    assert_eq!(l.triangle_count(), s.triangle_count());
    assert_eq!(l.meshes.len(), s.meshes.len());
    for (a, b) in s.meshes.iter().zip(&l.meshes) {
        assert_eq!(a.positions, b.positions);
        assert_eq!(a.indices, b.indices);
        assert_eq!(a.uvs, b.uvs);
        assert_eq!(a.colors, b.colors);
        assert_eq!(a.instance_ids, b.instance_ids);
        assert_eq!(a.material, b.material);
        for (n, m) in a.normals.iter().zip(&b.normals) {
            assert!((Vec3::from(*n) - Vec3::from(*m)).length() < 1e-6);
        }
    }
    assert_eq!(l.materials.len(), s.materials.len() + 1, "the loader appends its default material");
    for (a, b) in s.materials.iter().zip(&l.materials) {
        assert_eq!((&a.name, a.base_color, a.base_color_texture, a.double_sided), (&b.name, b.base_color, b.base_color_texture, b.double_sided));
    }
    assert_eq!(l.textures.len(), 1);
    assert_eq!(l.textures[0].rgba, s.textures[0].rgba);
    assert_eq!(l.semantics, s.semantics);
    assert_eq!(l.geometry_hash(), s.geometry_hash());
    assert!(l.warnings.is_empty(), "{:?}", l.warnings);
}

/// Write `NAME.glb` (render mesh), `NAME.semantic.glb` (id-painted texture + vertex colours) and
/// `NAME.semantic.txt` in HM3D's layout: Z-up files, habitat-sim's world = (x, z, −y).
fn write_hm3d_fixture(dir: &Path) -> PathBuf {
    // World (Y-up) geometry: a floor and two boxes; instance 1 "chair" (red), 2 "bed" (green).
    let floor = scene::shapes::floor_quad(-3.0, -6.0, 3.0, 0.0, 0.0, 0);
    let chair = scene::shapes::box_mesh(Vec3::new(-1.5, 0.0, -4.0), Vec3::new(-0.5, 1.0, -3.0), 0, 0);
    let bed = scene::shapes::box_mesh(Vec3::new(0.5, 0.0, -4.5), Vec3::new(2.0, 0.6, -2.5), 0, 0);
    let to_file = |mut m: Mesh| {
        for p in &mut m.positions {
            *p = [p[0], -p[2], p[1]];
        }
        for n in &mut m.normals {
            *n = [n[0], -n[2], n[1]];
        }
        m
    };
    let render = Scene {
        name: "fixture".into(),
        meshes: vec![to_file(floor.clone()), to_file(chair.clone()), to_file(bed.clone())],
        materials: vec![Material { name: "grey".into(), base_color: [0.6, 0.6, 0.6, 1.0], base_color_texture: None, double_sided: true }],
        ..Default::default()
    };
    // Semantic mesh: a 2×2 id texture, top row red (chair) and green (bed), bottom row black (the floor: no id).
    let paint = Texture { width: 2, height: 2, rgba: [[255, 0, 0, 255], [0, 255, 0, 255], [0, 0, 0, 255], [0, 0, 0, 255]].concat() };
    let colour = |mut m: Mesh, rgb: [u8; 3], uv: [f32; 2]| {
        m.colors = vec![[rgb[0], rgb[1], rgb[2], 255]; m.positions.len()];
        m.uvs = vec![uv; m.positions.len()];
        m.material = 0;
        to_file(m)
    };
    let semantic = Scene {
        name: "fixture.semantic".into(),
        meshes: vec![colour(floor, [0, 0, 0], [0.25, 0.75]), colour(chair, [255, 0, 0], [0.25, 0.25]), colour(bed, [0, 255, 0], [0.75, 0.25])],
        materials: vec![Material { name: "ids".into(), base_color: [1.0; 4], base_color_texture: Some(0), double_sided: true }],
        textures: vec![paint],
        ..Default::default()
    };
    let glb = dir.join("fixture.glb");
    sim::authoring::export::write_glb(&render, &glb).unwrap();
    sim::authoring::export::write_glb(&semantic, &dir.join("fixture.semantic.glb")).unwrap();
    // write_glb also writes semantic.json files; HM3D has none.
    for f in ["fixture.semantic.json", "fixture.semantic.semantic.json"] {
        let _ = std::fs::remove_file(dir.join(f));
    }
    std::fs::write(dir.join("fixture.semantic.txt"), "HM3D Semantic Annotations\n1,FF0000,\"chair\",0\n2,00FF00,\"bed, double\",1\n3,0000FF,\"lamp\",1\n")
        .unwrap();
    glb
}

#[test]
fn hm3d_layout_fixture_loads_with_instances_and_renders_their_ids() {
    let dir = tempfile::tempdir().unwrap();
    let glb = write_hm3d_fixture(dir.path());
    let s = scene::load(&glb).unwrap();
    assert!(s.semantic_meshes.is_some(), "semantic.glb picked up");
    let sem = &s.semantics;
    assert_eq!(sem.instances.len(), 3);
    let chair = sem.instance(1).unwrap();
    let bed = sem.instance(2).unwrap();
    assert_eq!((chair.category.as_str(), chair.name.as_str(), chair.region), ("chair", "chair_1", Some(0)));
    assert_eq!((bed.category.as_str(), bed.name.as_str(), bed.raw_category.as_str(), bed.region), ("bed", "bed, double_2", "bed, double", Some(1)));
    assert!(sem.instance(3).unwrap().aabb.is_empty(), "the lamp has no painted geometry");
    // Z-up → Y-up: boxes are back where they were built; AABBs come from the semantic mesh's vertex colours.
    assert!((chair.aabb.min - Vec3::new(-1.5, 0.0, -4.0)).length() < 1e-5 && (chair.aabb.max - Vec3::new(-0.5, 1.0, -3.0)).length() < 1e-5, "{:?}", chair.aabb);
    assert!((bed.aabb.center() - Vec3::new(1.25, 0.3, -3.5)).length() < 1e-5, "{:?}", bed.aabb);
    let b = s.bounds();
    assert!((b.min.y - 0.0).abs() < 1e-5 && (b.max.y - 1.0).abs() < 1e-5, "Y up after the Z-up conversion: {b:?}");
    assert_eq!(sem.regions.iter().map(|r| r.id).collect::<Vec<_>>(), vec![0, 1]);

    // Rendered ids: looking down −Z from z = 0 at 1.2 m, the chair is left, the bed right, the floor 0.
    let pose = Pose::from_yaw_pitch(Vec3::new(0.0, 1.2, 0.5), 0.0, -0.3);
    let f = render(&s, &pose, 160, 120, 79.0);
    let k = SensorSpec { width: 160, height: 120, hfov_deg: 79.0, ..Default::default() }.intrinsics();
    let at = |p: Vec3| {
        let c = pose.view().transform_point3(p);
        let (u, v) = (k.cx + k.fx * c.x / -c.z, k.cy - k.fy * c.y / -c.z);
        f.instance[f.index(u as u32, v as u32)]
    };
    assert_eq!(at(Vec3::new(-1.0, 0.5, -3.0)), 1, "chair front face");
    assert_eq!(at(Vec3::new(1.25, 0.6, -3.5)), 2, "bed top");
    assert_eq!(at(Vec3::new(0.0, 0.0, -1.5)), 0, "floor: black texel, no instance");
    let ids: std::collections::BTreeSet<u32> = f.instance.iter().copied().collect();
    assert_eq!(ids, [0, 1, 2].into_iter().collect(), "only known ids appear");
}

/// HM3D's stage defaults, as `hm3d_annotated_basis.scene_dataset_config.json` gives them, with the semantic
/// files looked up through `prefix` (HM3D itself has none: they sit beside the stage).
fn hm3d_dataset_config(dir: &Path, prefix: &str) -> scene::SceneDatasetConfig {
    let text = format!(
        r#"{{"stages": {{"default_attributes": {{"shader_type": "flat", "up": [0,0,1], "front": [0,1,0], "origin": [0,0,0],
            "semantic_descriptor_filename": "{prefix}%%CONFIG_NAME_AS_ASSET_FILENAME%%.semantic.txt",
            "semantic_asset": "{prefix}%%CONFIG_NAME_AS_ASSET_FILENAME%%.semantic.glb", "has_semantic_textures": true}},
            "paths": {{".glb": ["*.glb"]}}}}}}"#
    );
    let p = dir.join("test.scene_dataset_config.json");
    std::fs::write(&p, text).unwrap();
    scene::SceneDatasetConfig::load(&p).unwrap()
}

#[test]
fn hm3d_scene_dataset_config_gives_the_frame_and_the_semantic_files() {
    let dir = tempfile::tempdir().unwrap();
    let glb = write_hm3d_fixture(dir.path());
    // HM3D's own config reproduces what the sibling rules find.
    let cfg = hm3d_dataset_config(dir.path(), "");
    assert!(cfg.lists(&glb));
    let (plain, configured) = (scene::load(&glb).unwrap(), scene::load_with(&glb, Some(&cfg)).unwrap());
    assert_eq!(configured.semantics, plain.semantics);
    assert_eq!(configured.geometry_hash(), plain.geometry_hash());
    assert!(configured.semantic_meshes.is_some());

    // Semantic files elsewhere: only the config finds them (and only the config says the stage is Z-up).
    std::fs::create_dir(dir.path().join("sem")).unwrap();
    for f in ["fixture.semantic.txt", "fixture.semantic.glb"] {
        std::fs::rename(dir.path().join(f), dir.path().join("sem").join(f)).unwrap();
    }
    let bare = scene::load(&glb).unwrap();
    assert!(bare.semantics.instances.is_empty());
    assert!((bare.bounds().max.z - 1.0).abs() < 1e-5, "without a config the file is read Y-up (its Z is height): {:?}", bare.bounds());
    let moved = scene::load_with(&glb, Some(&hm3d_dataset_config(dir.path(), "sem/"))).unwrap();
    assert_eq!(moved.semantics, plain.semantics, "instances, regions and AABBs from sem/");
    assert_eq!(moved.geometry_hash(), plain.geometry_hash());
    let chair = moved.semantics.instance(1).unwrap();
    assert!((chair.aabb.min - Vec3::new(-1.5, 0.0, -4.0)).length() < 1e-5, "{:?}", chair.aabb);

    // A config naming a descriptor that is not there loads the geometry and warns.
    let missing = scene::load_with(&glb, Some(&hm3d_dataset_config(dir.path(), "nowhere/"))).unwrap();
    assert!(missing.semantics.instances.is_empty());
    assert!(missing.warnings.iter().any(|w| w.contains("nowhere") && w.contains("scene dataset config")), "{:?}", missing.warnings);
    // A broken config names the file and the field.
    let bad = dir.path().join("bad.scene_dataset_config.json");
    std::fs::write(&bad, r#"{"stages": {"default_attributes": {"up": "z"}}}"#).unwrap();
    let e = scene::SceneDatasetConfig::load(&bad).unwrap_err().to_string();
    assert!(e.contains("bad.scene_dataset_config.json") && e.contains("stages.default_attributes.up"), "{e}");
}

#[test]
fn room_polygons_contain_their_centroid_probe() {
    // The reachability probe starts at the polygon's area centroid; for an L-shaped room that is outside the
    // polygon, so the probe searches inside it.
    let r = sh3d::RoomRecord {
        region: 0,
        name: "L".into(),
        polygon: vec![[0.0, 0.0], [4.0, 0.0], [4.0, 1.0], [1.0, 1.0], [1.0, 4.0], [0.0, 4.0]],
        floor_y: 0.0,
        area_m2: 7.0,
        floor_visible: true,
        level: None,
    };
    let c = r.centroid();
    assert!((c - Vec2::new(1.35714, 1.35714)).length() < 1e-3, "{c}");
    assert!(!r.contains(c.x, c.y));
    let floor = scene::shapes::scene_from(
        vec![scene::shapes::floor_quad(0.0, 0.0, 4.0, 1.0, 0.0, 0), scene::shapes::floor_quad(0.0, 1.0, 1.0, 4.0, 0.0, 0)],
        &[[0.5; 4]],
    );
    let nm = NavMesh::for_scene(&floor, &NavMeshSettings { agent_radius_m: 0.1, ..Default::default() }, None).unwrap();
    let reach = sim::authoring::sh3d::reach::room_reachability(&[r], &nm);
    assert!(reach[0].on_main_island, "{:?}", reach[0]);
    let p = reach[0].probe.unwrap();
    assert!(p[0] < 1.0 || p[2] < 1.0, "probe inside the L: {p:?}");
}
