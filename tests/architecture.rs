//! The layering the workspace promises (`README.md`, Layout): `api` ← `sim` ← `bench` ← `video`, and the agent
//! on `api` alone. The agent's normal (non-dev) dependency closure must not reach the world, the benchmark, the
//! videos or their heavy crates: ground truth and the renderer are then not one import away from the policy.

use std::collections::{BTreeMap, BTreeSet, VecDeque};

/// Package name → the names of its normal dependencies, from `cargo metadata`'s resolve graph.
fn normal_deps() -> (BTreeMap<String, Vec<String>>, BTreeMap<String, String>) {
    // This machine's platform only (the lock file's other platforms' crates need not be downloaded).
    let rustc = std::process::Command::new("rustc").arg("-vV").output().expect("rustc -vV runs");
    let host = String::from_utf8_lossy(&rustc.stdout).lines().find_map(|l| l.strip_prefix("host: ").map(str::to_string)).expect("rustc names its host");
    let out = std::process::Command::new(env!("CARGO"))
        .args([
            "metadata",
            "--format-version",
            "1",
            "--offline",
            "--filter-platform",
            &host,
            "--manifest-path",
            concat!(env!("CARGO_MANIFEST_DIR"), "/Cargo.toml"),
        ])
        .output()
        .expect("cargo metadata runs");
    assert!(out.status.success(), "cargo metadata: {}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let names: BTreeMap<String, String> =
        v["packages"].as_array().unwrap().iter().map(|p| (p["id"].as_str().unwrap().to_string(), p["name"].as_str().unwrap().to_string())).collect();
    let mut deps = BTreeMap::new();
    for n in v["resolve"]["nodes"].as_array().unwrap() {
        let id = n["id"].as_str().unwrap().to_string();
        let normal: Vec<String> = n["deps"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|d| d["dep_kinds"].as_array().unwrap().iter().any(|k| k["kind"].is_null()))
            .map(|d| d["pkg"].as_str().unwrap().to_string())
            .collect();
        deps.insert(id, normal);
    }
    (deps, names)
}

/// Every package `root` reaches through normal dependencies.
fn closure(root: &str) -> BTreeSet<String> {
    let (deps, names) = normal_deps();
    let start = names.iter().find(|(_, n)| n.as_str() == root).map(|(id, _)| id.clone()).unwrap_or_else(|| panic!("no package {root}"));
    let (mut seen, mut queue) = (BTreeSet::new(), VecDeque::from([start]));
    while let Some(id) = queue.pop_front() {
        for d in deps.get(&id).into_iter().flatten() {
            if seen.insert(d.clone()) {
                queue.push_back(d.clone());
            }
        }
    }
    seen.into_iter().map(|id| names[&id].clone()).collect()
}

#[test]
fn the_agent_depends_on_the_api_alone_of_the_workspace() {
    let c = closure("agent");
    assert!(c.contains("api"), "{c:?}");
    for banned in ["sim", "bench", "video", "wgpu", "openh264", "rapier3d", "parry3d", "mp4"] {
        assert!(!c.contains(banned), "the agent's normal dependencies reach {banned}: {c:?}");
    }
}

#[test]
fn layers_point_one_way() {
    let api = closure("api");
    for banned in ["sim", "bench", "video", "agent", "wgpu"] {
        assert!(!api.contains(banned), "api reaches {banned}");
    }
    let sim = closure("sim");
    assert!(sim.contains("api") && sim.contains("wgpu"));
    for banned in ["bench", "video", "agent", "openh264"] {
        assert!(!sim.contains(banned), "sim reaches {banned}");
    }
    let bench = closure("bench");
    for banned in ["video", "agent", "openh264"] {
        assert!(!bench.contains(banned), "bench reaches {banned}: videos plug in as a frame sink, agents as api::Agent");
    }
    assert!(!closure("video").contains("agent"), "video reaches the agent");
}

/// Every `.rs` file under `dir`, recursively.
fn rust_files(dir: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

#[test]
fn no_shipped_code_looks_up_files_in_the_build_tree() {
    // A binary copied to a cluster node must not look for data where it was built: compile-time paths
    // (`env!("CARGO_MANIFEST_DIR")`) are for tests only. Files of tests, and the text after a file's first
    // `#[cfg(test)]`, are test code.
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = Vec::new();
    for krate in ["src", "api/src", "sim/src", "bench/src", "video/src", "agent/src"] {
        rust_files(&root.join(krate), &mut files);
    }
    assert!(files.len() > 50, "found the sources");
    let test_file = |p: &std::path::Path| {
        let n = p.file_name().unwrap().to_string_lossy();
        n == "tests.rs" || n.ends_with("_tests.rs") || n == "testing.rs" || p.components().any(|c| c.as_os_str() == "tests")
    };
    let needle = ["CARGO_MANIFEST", "_DIR"].concat();
    let offenders: Vec<String> = files
        .iter()
        .filter(|p| !test_file(p))
        .filter(|p| {
            let text = std::fs::read_to_string(p).unwrap();
            let shipped = text.split("#[cfg(test)]").next().unwrap_or("");
            shipped.contains(&needle)
        })
        .map(|p| p.strip_prefix(root).unwrap().display().to_string())
        .collect();
    assert!(offenders.is_empty(), "shipped code names the build tree: {offenders:?}");
}
