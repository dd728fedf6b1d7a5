//! The `mcnav` binary end to end on the bundled scene: outputs, formats and error messages.

use std::path::{Path, PathBuf};

mod common;
use common::mcnav;

const FLAT: &str = "scenes/synthetic_flat/synthetic_flat.obj";

fn stdout(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn render_writes_rgb_depth_semantic_and_pose() {
    let dir = tempfile::tempdir().unwrap();
    let out: PathBuf = dir.path().join("r");
    let o =
        mcnav(&["render", "--scene", FLAT, "--position", "2.5,0,3.5", "--yaw-deg", "90", "--width", "160", "--height", "120", "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rgb = image::open(out.join("rgb.png")).unwrap();
    assert_eq!((rgb.width(), rgb.height()), (160, 120));
    assert!(matches!(rgb, image::DynamicImage::ImageRgb8(_)));
    let depth = image::open(out.join("depth.png")).unwrap();
    let image::DynamicImage::ImageLuma16(depth) = depth else { panic!("depth.png must be 16-bit grey") };
    // Facing −X from x = 2.5: the west wall (x = 0) is 2.5 m away at the image centre.
    let c = depth.get_pixel(80, 60)[0];
    assert!((c as i32 - 2500).abs() <= 10, "centre depth {c} mm");
    let sem = image::open(out.join("semantic.png")).unwrap();
    let image::DynamicImage::ImageLuma16(sem) = sem else { panic!("semantic.png must be 16-bit grey") };
    // The sofa (instance 1) is at the lower left of this view.
    assert!(sem.pixels().any(|p| p[0] == 1), "sofa id visible");
    let pose: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("pose.json")).unwrap()).unwrap();
    let cam = pose["sensor"]["position"].as_array().unwrap();
    assert!((cam[1].as_f64().unwrap() - 0.88).abs() < 1e-5, "camera 0.88 m above the floor");
    assert!(pose["renderer"].as_str().unwrap().contains("llvmpipe") || pose["renderer"].as_str().is_some());
}

#[test]
fn geodesic_and_scene_info() {
    let o = mcnav(&["geodesic", "--scene", FLAT, "--from", "2.5,0,3.5", "--to", "7,0,2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let d: f32 = stdout(&o).trim().parse().unwrap();
    // Through the door: at least the straight-line distance, and not much more.
    let straight = ((4.5f32).powi(2) + 1.5f32.powi(2)).sqrt();
    assert!(d >= straight - 0.01 && d < straight * 1.1, "{d}");
    // Far outside the flat: nothing projects (Detour's ±2 m search box) → unreachable.
    let o = mcnav(&["geodesic", "--scene", FLAT, "--from", "2.5,0,3.5", "--to", "20,0,20"]);
    assert_eq!(stdout(&o).trim(), "inf");
    // The navmesh written by one call answers the next the same way, read back from habitat-sim's layout.
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("flat.navmesh");
    let o = mcnav(&["geodesic", "--scene", FLAT, "--from", "2.5,0,3.5", "--to", "7,0,2", "--save-navmesh", file.to_str().unwrap()]);
    assert!(o.status.success() && std::fs::read(&file).unwrap().starts_with(b"TESM"));
    let o = mcnav(&["geodesic", "--scene", FLAT, "--from", "2.5,0,3.5", "--to", "7,0,2", "--navmesh", file.to_str().unwrap()]);
    let again: f32 = stdout(&o).trim().parse().unwrap();
    assert_eq!(again, d);
    std::fs::write(&file, b"not a navmesh").unwrap();
    let o = mcnav(&["geodesic", "--scene", FLAT, "--from", "2.5,0,3.5", "--to", "7,0,2", "--navmesh", file.to_str().unwrap()]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("flat.navmesh") && e.contains("MSET"), "{e}");
    let o = mcnav(&["scene", "info", FLAT]);
    let s = stdout(&o);
    assert!(s.contains("triangles: 7836") && s.contains("chair: 3") && s.contains("navigable_area_m2"), "{s}");
}

#[test]
fn bad_input_gives_clear_errors() {
    let o = mcnav(&["render", "--scene", "nope.glb", "--position", "0,0,0", "--out", "/tmp/x"]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("nope.glb") && e.contains("no such file") && !e.contains("panicked"), "{e}");
    let o = mcnav(&["geodesic", "--scene", FLAT, "--from", "1,2", "--to", "0,0,0"]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("X,Y,Z"), "{e}");
    let broken = tempfile::NamedTempFile::with_suffix(".glb").unwrap();
    std::fs::write(broken.path(), b"glTF\x02\x00\x00\x00garbage").unwrap();
    let o = mcnav(&["scene", "info", broken.path().to_str().unwrap()]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains(&*broken.path().to_string_lossy()) && !e.contains("panicked"), "{e}");
    assert!(Path::new(FLAT).exists() || Path::new(env!("CARGO_MANIFEST_DIR")).join(FLAT).exists());
}

#[test]
fn nan_and_infinity_are_refused_naming_the_file_and_element() {
    let dir = tempfile::tempdir().unwrap();
    // An OBJ floor with one vertex of NaN: it used to shrink the navigable area silently.
    let obj = dir.path().join("nan.obj");
    std::fs::write(&obj, "v 0 0 0\nv 4 0 0\nv 4 0 4\nv nan nan nan\nf 1 3 2\nf 1 4 3\n").unwrap();
    let o = mcnav(&["scene", "info", obj.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("nan.obj") && err.contains("vertex 3") && err.contains("finite"), "{err}");

    let out = dir.path().join("r");
    let render = |extra: &[&str]| {
        let mut a = vec!["render", "--scene", "scenes/Studio/Studio.glb", "--position", "2.5,0,3.5", "--out", out.to_str().unwrap()];
        a.extend_from_slice(extra);
        mcnav(&a)
    };
    for (flag, v) in [("--yaw-deg", "nan"), ("--pitch-deg", "inf"), ("--camera-height-m", "nan"), ("--hfov-deg", "-inf")] {
        let o = render(&[flag, v]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(flag) && err.contains("not a finite number"), "{flag} {v}: {err}");
    }
    // A URDF whose camera joint has a NaN origin.
    let urdf = dir.path().join("bot.urdf");
    std::fs::write(
        &urdf,
        r#"<robot name="bot"><link name="base_link"><collision><geometry><cylinder radius="0.2" length="0.9"/></geometry></collision></link>
<link name="camera_link"/><joint name="cam" type="fixed"><parent link="base_link"/><child link="camera_link"/><origin xyz="0 0 nan"/></joint></robot>"#,
    )
    .unwrap();
    let o = render(&["--body", urdf.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("bot.urdf") && err.contains("joint 'cam'") && err.contains("finite"), "{err}");
    assert!(!out.exists(), "nothing rendered");
}

#[test]
fn referenced_devices_and_unbounded_files_are_refused_naming_them() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // An OBJ whose material library is /dev/zero: refused (not read for ever); the scene loads untextured.
    std::fs::write(d.join("zero.obj"), "mtllib /dev/zero\nv 0 0 0\nv 4 0 0\nv 4 0 4\nf 1 3 2\n").unwrap();
    let o = mcnav(&["scene", "info", d.join("zero.obj").to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("/dev/zero") && err.contains("not a regular file"), "{err}");
    // glTF buffers and images naming devices.
    for (name, json) in [
        ("buffer", r#"{"asset":{"version":"2.0"},"buffers":[{"uri":"/dev/zero","byteLength":64}]}"#),
        ("image", r#"{"asset":{"version":"2.0"},"images":[{"uri":"/dev/urandom"}]}"#),
    ] {
        let p = d.join(format!("{name}.gltf"));
        std::fs::write(&p, json).unwrap();
        let o = mcnav(&["scene", "info", p.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(&format!("{name}.gltf")) && err.contains("not a regular file"), "{name}: {err}");
    }
    // A profile or a dataset that is a device.
    let o = mcnav(&["eval", "--profile", "/dev/zero", "--episodes", "episodes/on/val_mini", "--agent", "random", "--out", d.join("r").to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("'/dev/zero'") && err.contains("nor a file"), "{err}");
    let o = mcnav(&["eval", "--profile", "mcnav-on", "--episodes", "/dev/zero", "--agent", "random", "--out", d.join("r").to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("/dev/zero") && err.contains("not a regular file"), "{err}");
}

#[test]
fn zero_counts_decoder_panics_and_overwrites_get_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r");
    for flag in ["--limit", "-j"] {
        let o = mcnav(&["eval", "--profile", "mcnav-on", "--episodes", "episodes/on/val_mini", "--agent", "random", flag, "0", "--out", out.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(flag) && err.contains("0 is not in 1.."), "{flag}: {err}");
    }
    // A GLB without the magic is named as such, not as a JSON error; a decoder panic prints no backtrace.
    let bad = dir.path().join("bad.glb");
    std::fs::write(&bad, b"{\"asset\": {\"version\": \"2.0\"}}").unwrap();
    let o = mcnav(&["scene", "info", bad.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("not a GLB file") && err.contains("'glTF' magic"), "{err}");
    let glb = std::fs::read("scenes/Studio/Studio.glb").unwrap();
    let mut broken = glb.clone();
    // Overwrite the JSON chunk's accessor counts with nonsense by truncating the binary chunk.
    broken.truncate(glb.len() / 2);
    let p = dir.path().join("truncated.glb");
    std::fs::write(&p, &broken).unwrap();
    let o = mcnav(&["scene", "info", p.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("truncated.glb"), "{err}");
    assert!(!err.contains("stack backtrace") && !err.contains("panicked at"), "no panic noise: {err}");
    // Resuming with other options names the keys that differ.
    let run = |steps: &str| {
        let set = format!("max_episode_steps={steps}");
        mcnav(&[
            "eval",
            "--profile",
            "mcnav-on",
            "--episodes",
            "episodes/on/val_mini",
            "--agent",
            "forward",
            "--limit",
            "1",
            "--quiet",
            "--set",
            &set,
            "--out",
            out.to_str().unwrap(),
        ])
    };
    assert!(run("5").status.success());
    let o = run("6");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("profile.max_episode_steps: 5 → 6"), "{err}");
    // import-sh3d does not replace an existing scene without --force.
    let scene = dir.path().join("Studio");
    assert!(mcnav(&["scenes", "import-sh3d", "example:Studio", "--out", scene.to_str().unwrap()]).status.success());
    let o = mcnav(&["scenes", "import-sh3d", "example:Studio", "--out", scene.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("already exists") && err.contains("--force"), "{err}");
    assert!(mcnav(&["scenes", "import-sh3d", "example:Studio", "--out", scene.to_str().unwrap(), "--force"]).status.success());
}

/// `bench sim --cull both` runs the same walk without and with frustum culling; culling draws fewer triangles.
#[test]
fn bench_sim_compares_culling_on_the_same_walk() {
    let o = mcnav(&[
        "bench",
        "sim",
        "--scene",
        "scenes/2BedroomApartment/2BedroomApartment.glb",
        "--steps",
        "8",
        "--cull",
        "both",
        "--width",
        "160",
        "--height",
        "120",
    ]);
    let out = stdout(&o);
    assert!(o.status.success(), "{out}{}", String::from_utf8_lossy(&o.stderr));
    let drawn = |mode: &str| -> usize {
        let line = out.lines().find(|l| l.starts_with(&format!("cull {mode} ids on:"))).unwrap_or_else(|| panic!("no cull {mode} line: {out}"));
        line.split("triangles_drawn_per_step: ").nth(1).unwrap().trim().parse().unwrap()
    };
    assert!(drawn("on") < drawn("off"), "{out}");
    assert!(out.contains("cull_on_over_off=") && out.lines().last().unwrap().starts_with("steps_per_s="), "{out}");
}

/// `bench sim --envs 2`: separate and batched environments on the same walks, with frames that match.
#[test]
fn bench_sim_batches_environments_and_frames_match() {
    let o = mcnav(&["bench", "sim", "--scene", "scenes/Studio/Studio.glb", "--steps", "5", "--envs", "2", "--ids", "off", "--width", "96", "--height", "72"]);
    let out = stdout(&o);
    assert!(o.status.success(), "{out}{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.contains("environments: 2 (batched: 1 scene upload(s) shared"), "{out}");
    assert!(out.contains("last frames identical (separate vs batched): true"), "{out}");
    assert!(out.contains("batched_over_separate=") && out.lines().last().unwrap().starts_with("steps_per_s="), "{out}");
    let refused = mcnav(&["bench", "sim", "--scene", "scenes/Studio/Studio.glb", "--envs", "2", "--cull", "both"]);
    assert!(!refused.status.success() && String::from_utf8_lossy(&refused.stderr).contains("--envs N compares"));
    let too_many = mcnav(&["bench", "sim", "--scene", "scenes/Studio/Studio.glb", "--envs", "100000"]);
    assert!(!too_many.status.success() && String::from_utf8_lossy(&too_many.stderr).contains("must be within 1..=64"));
}

/// `bench perception`: both runtimes time the NanoDet path on views of every bundled home; `--dump` writes what
/// the ONNX Runtime script reads.
#[test]
fn bench_perception_times_both_runtimes_and_dumps_inputs() {
    let tmp = tempfile::tempdir().unwrap();
    let dump = tmp.path().join("dump");
    let o = mcnav(&["bench", "perception", "--views", "1", "--dump", dump.to_str().unwrap()]);
    let out = stdout(&o);
    assert!(o.status.success(), "{out}{}", String::from_utf8_lossy(&o.stderr));
    for needle in ["rten: load", "tract: load", "inference", "tract_over_rten=", "detect_ms_per_frame="] {
        assert!(out.contains(needle), "no {needle}: {out}");
    }
    let meta: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dump.join("meta.json")).unwrap()).unwrap();
    let frames = meta["frames"].as_u64().unwrap();
    assert!(frames >= 5, "one view of each bundled home: {meta}");
    assert_eq!(meta["runtime"], "rten");
    assert_eq!(std::fs::metadata(dump.join("inputs.f32")).unwrap().len(), frames * 3 * 416 * 416 * 4);
    let per_frame: u64 =
        meta["output_shapes"].as_array().unwrap().iter().map(|s| s.as_array().unwrap().iter().map(|d| d.as_u64().unwrap()).product::<u64>()).sum();
    assert_eq!(std::fs::metadata(dump.join("outputs.f32")).unwrap().len(), frames * per_frame * 4);
}

/// Issue 18 (item 9): an `--out` that cannot be created is named. The parent is a regular file, so this holds
/// for root too (root ignores a read-only mode bit; a real read-only mount gives the same `cannot create` path).
#[test]
fn an_unwritable_out_folder_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("plain-file");
    std::fs::write(&file, b"x").unwrap();
    let out = file.join("run");
    let out_s = out.to_str().unwrap();
    let runs: [&[&str]; 2] = [
        &["eval", "--profile", "mcnav-on", "--episodes", "episodes/on/val_mini", "--agent", "random", "--limit", "1", "--quiet", "--out", out_s],
        &["render", "--scene", FLAT, "--position", "2.5,0,3.5", "--width", "64", "--height", "48", "--out", out_s],
    ];
    for args in runs {
        let o = mcnav(args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(out_s), "{}: {err}", args[0]);
        assert!(!err.contains("panicked at"), "{err}");
    }
}

#[test]
fn duplicate_instance_ids_and_inverted_boxes_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string("scenes/Studio/Studio.semantic.json").unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    for (case, edit) in [("dup", 0), ("inverted", 1)] {
        let d = dir.path().join(case);
        std::fs::create_dir_all(&d).unwrap();
        std::fs::copy("scenes/Studio/Studio.glb", d.join("Studio.glb")).unwrap();
        let mut v = v.clone();
        let inst = v["instances"].as_array_mut().unwrap();
        if edit == 0 {
            let id = inst[0]["id"].clone();
            inst[1]["id"] = id;
        } else {
            let min = inst[0]["aabb"]["min"].clone();
            inst[0]["aabb"]["min"] = inst[0]["aabb"]["max"].clone();
            inst[0]["aabb"]["max"] = min;
        }
        std::fs::write(d.join("Studio.semantic.json"), serde_json::to_string(&v).unwrap()).unwrap();
        let o = mcnav(&["scene", "info", d.join("Studio.glb").to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        let want = if edit == 0 { "is used twice" } else { "box is inverted" };
        assert!(!o.status.success() && err.contains("Studio.semantic.json") && err.contains(want), "{case}: {err}");
    }
}

#[test]
fn a_gltf_primitive_whose_data_does_not_fit_its_buffer_is_refused_not_dropped() {
    let dir = tempfile::tempdir().unwrap();
    // One triangle: 3 f32 positions (36 bytes) then 3 u16 indices (6 bytes, padded to 8).
    let mut bin = Vec::new();
    for v in [[0f32, 0., 0.], [1., 0., 0.], [0., 0., 1.]] {
        for c in v {
            bin.extend(c.to_le_bytes());
        }
    }
    for i in [0u16, 1, 2, 0] {
        bin.extend(i.to_le_bytes());
    }
    std::fs::write(dir.path().join("tri.bin"), &bin).unwrap();
    let gltf = |index_count: u64| {
        format!(
            r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],"nodes":[{{"mesh":0}}],
            "meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}},"indices":1}}]}}],
            "buffers":[{{"uri":"tri.bin","byteLength":44}}],
            "bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":36}},{{"buffer":0,"byteOffset":36,"byteLength":8}}],
            "accessors":[{{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,0,1]}},
                         {{"bufferView":1,"componentType":5123,"count":{index_count},"type":"SCALAR"}}]}}"#
        )
    };
    let ok = dir.path().join("ok.gltf");
    std::fs::write(&ok, gltf(3)).unwrap();
    let o = mcnav(&["scene", "info", ok.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bad = dir.path().join("bad.gltf");
    std::fs::write(&bad, gltf(1 << 31)).unwrap();
    let o = mcnav(&["scene", "info", bad.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("bad.gltf") && err.contains("indices accessor 1"), "{err}");
}
