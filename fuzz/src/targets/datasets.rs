//! The dataset targets: Habitat episode files (ON, IIN, TN texts), baked navmesh files and profiles.

use super::{files, read, seeds_of, Env, Target};
use crate::mutate::{Kind, Mutator};
use std::io::{Read, Write};
use std::path::Path;

/// A Habitat episode file's first `n` episodes, with only the goals they use (and at most 8 view points each).
pub fn first_episodes(json: &serde_json::Value, n: usize) -> serde_json::Value {
    let mut v = json.clone();
    let eps: Vec<serde_json::Value> = json["episodes"].as_array().map(|a| a.iter().take(n).cloned().collect()).unwrap_or_default();
    let trim_goal = |g: &mut serde_json::Value| {
        if let Some(vp) = g.get_mut("view_points").and_then(|x| x.as_array_mut()) {
            vp.truncate(8);
        }
        if let Some(ig) = g.get_mut("image_goals").and_then(|x| x.as_array_mut()) {
            ig.truncate(2);
        }
    };
    if let Some(map) = v.get_mut("goals_by_category").and_then(|g| g.as_object_mut()) {
        let used: Vec<String> = eps
            .iter()
            .map(|e| {
                let scene = e["scene_id"].as_str().unwrap_or("").rsplit('/').next().unwrap_or("").to_string();
                format!("{scene}_{}", e["object_category"].as_str().unwrap_or(""))
            })
            .collect();
        map.retain(|k, _| used.contains(k));
        for goals in map.values_mut().filter_map(|g| g.as_array_mut()) {
            goals.truncate(3);
            goals.iter_mut().for_each(trim_goal);
        }
    }
    if let Some(map) = v.get_mut("goals").and_then(|g| g.as_object_mut()) {
        // Instance goals are keyed `<scene stem>_<goal_object_id>`.
        let used: Vec<(String, String)> = eps
            .iter()
            .map(|e| {
                let base = e["scene_id"].as_str().unwrap_or("").rsplit('/').next().unwrap_or("");
                (base.split('.').next().unwrap_or("").to_string(), format!("_{}", e["goal_object_id"].as_str().unwrap_or("")))
            })
            .collect();
        map.retain(|k, _| used.iter().any(|(stem, id)| k.starts_with(stem.as_str()) && k.ends_with(id.as_str())));
        map.values_mut().for_each(trim_goal);
    }
    v["episodes"] = serde_json::Value::Array(eps);
    v
}

fn gunzip(p: &Path) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    flate2::read::GzDecoder::new(std::fs::File::open(p).map_err(|e| format!("{}: {e}", p.display()))?)
        .read_to_end(&mut out)
        .map_err(|e| format!("{}: {e}", p.display()))?;
    Ok(out)
}

fn gzip_mutated(m: &mut Mutator, v: Vec<u8>) -> Vec<u8> {
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    let _ = gz.write_all(&v);
    let mut out = gz.finish().unwrap_or(v);
    if m.chance(0.1) {
        let other = out.clone();
        out = m.mutate(&out, &other, Kind::Binary);
    }
    out
}

pub(super) struct Episodes;
impl Target for Episodes {
    fn name(&self) -> &'static str {
        "episodes"
    }
    fn kind(&self) -> Kind {
        Kind::Text
    }
    fn input_name(&self) -> &'static str {
        "fuzz.json.gz"
    }
    fn setup(&mut self, env: &Env, _dir: &Path) -> Result<Vec<(String, Vec<u8>)>, String> {
        let mut paths = Vec::new();
        let habitat = env.shared.join("data/habitat-episodes");
        for v in ["objectnav_hm3d_v1", "objectnav_hm3d_v2", "instance_imagenav_hm3d_v3"] {
            paths.extend(files(&habitat.join(v).join("val_mini/content"), &[".json.gz"], 1 << 30)?.into_iter().take(1));
        }
        for t in ["on", "iin"] {
            paths.extend(files(&env.repo.join("episodes").join(t).join("val/content"), &[".json.gz"], 1 << 30)?.into_iter().take(1));
        }
        let mut seeds = Vec::new();
        for p in paths {
            let v: serde_json::Value = serde_json::from_slice(&gunzip(&p)?).map_err(|e| format!("{}: {e}", p.display()))?;
            seeds.push((format!("{} (first 3 episodes)", p.display()), serde_json::to_vec_pretty(&first_episodes(&v, 3)).map_err(|e| e.to_string())?));
        }
        Ok(seeds)
    }
    fn encode(&self, m: &mut Mutator, v: Vec<u8>) -> Vec<u8> {
        gzip_mutated(m, v)
    }
    fn exec(&mut self, path: &Path) -> Result<(), String> {
        let ds = bench::task::Dataset::load(path).map_err(|e| e.to_string())?;
        for e in &ds.episodes {
            let _ = (e.goals.len(), e.goal_key());
        }
        Ok(())
    }
}

pub(super) struct EpisodesText;
impl Target for EpisodesText {
    fn name(&self) -> &'static str {
        "episodes-text"
    }
    fn kind(&self) -> Kind {
        Kind::Text
    }
    fn input_name(&self) -> &'static str {
        "val/val_text.json.gz"
    }
    fn setup(&mut self, env: &Env, dir: &Path) -> Result<Vec<(String, Vec<u8>)>, String> {
        // The bundled TN split cut to its first content file's first 3 episodes (and their text goals).
        let src = env.repo.join("episodes/tn/val_mini");
        let to = dir.join("val");
        std::fs::create_dir_all(to.join("content")).map_err(|e| e.to_string())?;
        std::fs::copy(src.join("val_mini.json.gz"), to.join("val.json.gz")).map_err(|e| e.to_string())?;
        let content = files(&src.join("content"), &[".json.gz"], 1 << 30)?.into_iter().next().ok_or("episodes/tn/val_mini/content is empty")?;
        let v: serde_json::Value = serde_json::from_slice(&gunzip(&content)?).map_err(|e| format!("{}: {e}", content.display()))?;
        bench::task::dataset::write_json_gz(&to.join("content").join(content.file_name().unwrap_or_default()), &first_episodes(&v, 3))
            .map_err(|e| e.to_string())?;
        let keys: Vec<String> =
            bench::task::Dataset::load(&to.join("val.json.gz")).map_err(|e| e.to_string())?.episodes.iter().filter_map(|e| e.goal_key()).collect();
        let p = src.join("val_mini_text.json.gz");
        let mut v: serde_json::Value = serde_json::from_slice(&gunzip(&p)?).map_err(|e| format!("{}: {e}", p.display()))?;
        if let Some(m) = v.get_mut("attribute_data").and_then(|a| a.as_object_mut()) {
            m.retain(|k, _| keys.contains(k));
        }
        Ok(vec![(format!("{} (the 3 episodes' goals)", p.display()), serde_json::to_vec_pretty(&v).map_err(|e| e.to_string())?)])
    }
    fn encode(&self, m: &mut Mutator, v: Vec<u8>) -> Vec<u8> {
        gzip_mutated(m, v)
    }
    fn exec(&mut self, path: &Path) -> Result<(), String> {
        let ds = bench::task::Dataset::load(&path.with_file_name("val.json.gz")).map_err(|e| e.to_string())?;
        let _ = ds.text_goals.len();
        Ok(())
    }
}

pub(super) struct NavmeshFile {
    pub(super) settings: sim::nav::NavMeshSettings,
}
impl Target for NavmeshFile {
    fn name(&self) -> &'static str {
        "navmesh"
    }
    fn kind(&self) -> Kind {
        Kind::Binary
    }
    fn input_name(&self) -> &'static str {
        "scene.navcache"
    }
    fn setup(&mut self, env: &Env, dir: &Path) -> Result<Vec<(String, Vec<u8>)>, String> {
        let glb = env.repo.join("scenes/Studio/Studio.glb");
        let scene = sim::scene::load(&glb).map_err(|e| e.to_string())?;
        let cache = dir.join("bake");
        sim::nav::NavMesh::for_scene(&scene, &self.settings, Some(&cache))?;
        let file = files(&cache, &[".navcache"], u64::MAX)?.into_iter().next().ok_or("the bake wrote no cache file")?;
        Ok(vec![(format!("{} baked at cell size {} m", glb.display(), self.settings.cell_size_m), read(&file)?)])
    }
    fn encode(&self, m: &mut Mutator, mut v: Vec<u8>) -> Vec<u8> {
        // Mostly with a valid checksum, so the structure checks behind it are reached.
        if v.len() >= 40 && m.chance(0.9) {
            use sha2::Digest;
            let n = v.len() - 32;
            let sum = sha2::Sha256::digest(&v[..n]);
            v[n..].copy_from_slice(&sum);
        }
        v
    }
    fn exec(&mut self, path: &Path) -> Result<(), String> {
        let nm = sim::nav::NavMesh::read_cache_file(path, &self.settings)?;
        // Queries a loaded file must survive: seeded from the file's length so they vary.
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(nm.node_count() as u64);
        let island = nm.main_island();
        let _ = (nm.area_m2(None), nm.island_count());
        for _ in 0..3 {
            let (Some(a), Some(b)) = (nm.random_point(&mut rng, island), nm.random_point(&mut rng, None)) else { break };
            let _ = nm.geodesic_distance(a, &[b]);
            let _ = nm.shortest_path(a, &[b]);
            let _ = (nm.snap_point(b + glam::Vec3::new(0.3, 0.5, -0.2), island), nm.island_of(a), nm.is_navigable(b));
        }
        Ok(())
    }
}

pub(super) struct ProfileToml;
impl Target for ProfileToml {
    fn name(&self) -> &'static str {
        "profile"
    }
    fn kind(&self) -> Kind {
        Kind::Text
    }
    fn input_name(&self) -> &'static str {
        "profile.toml"
    }
    fn setup(&mut self, env: &Env, _dir: &Path) -> Result<Vec<(String, Vec<u8>)>, String> {
        seeds_of(&files(&env.repo.join("bench/profiles"), &[".toml"], 1 << 20)?)
    }
    fn exec(&mut self, path: &Path) -> Result<(), String> {
        let p = bench::task::Profile::resolve(&path.to_string_lossy(), &[])?;
        let body = agent::registry::BodyParams { forward_step_m: p.body.forward_step_m, turn_deg: p.body.turn_deg, radius_m: p.body.radius_m };
        let _ = agent::registry::agent_config(&p.agent, body);
        let _ = agent::registry::mcnav_config(&p.agent, body);
        let _ = agent::registry::vlm_config(&p.agent);
        let _ = p.to_toml();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_episodes_keeps_the_goals_they_use() {
        let on = serde_json::json!({
            "episodes": [{"scene_id": "hm3d/x/ABC.basis.glb", "object_category": "bed"}, {"scene_id": "hm3d/x/ABC.basis.glb", "object_category": "sofa"}],
            "goals_by_category": {"ABC.basis.glb_bed": [{"view_points": [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]}], "ABC.basis.glb_sofa": [], "ABC.basis.glb_tv": []}
        });
        let t = first_episodes(&on, 1);
        assert_eq!(t["episodes"].as_array().unwrap().len(), 1);
        let g = t["goals_by_category"].as_object().unwrap();
        assert_eq!(g.keys().collect::<Vec<_>>(), vec!["ABC.basis.glb_bed"]);
        assert_eq!(g["ABC.basis.glb_bed"][0]["view_points"].as_array().unwrap().len(), 8);
        let iin = serde_json::json!({
            "episodes": [{"scene_id": "hm3d/x/ABC.basis.glb", "goal_object_id": "7"}],
            "goals": {"ABC.basis.glb_7": {"image_goals": [1, 2, 3]}, "ABC.basis.glb_8": {}}
        });
        let g = first_episodes(&iin, 5)["goals"].as_object().unwrap().clone();
        assert_eq!(g.keys().collect::<Vec<_>>(), vec!["ABC.basis.glb_7"]);
        assert_eq!(g["ABC.basis.glb_7"]["image_goals"].as_array().unwrap().len(), 2);
    }
}
