//! HM3D semantics: `NAME.semantic.txt` (id, colour, category, region) and the texture-painted `NAME.semantic.glb`.
//!
//! Follows habitat-sim's `HM3DSemanticScene.cpp`: the first line must contain `HM3D Semantic Annotations`; each
//! later line is `<id>,<RRGGBB>,"<category>",<region>`; an object's name is `<category>_<id>`. Colours in the
//! semantic glb's textures (nearest texel) map to ids; unknown colours and black map to 0. Instance bounding
//! boxes come from the semantic mesh's vertex colours, as habitat-sim computes them.

use super::{categories::project_category, gltf_load, Aabb, AssetFrame, IdTexture, Instance, Region, Scene, SceneError, SemanticMeshes};
use glam::Vec3;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// One parsed `semantic.txt` line.
#[derive(Clone, Debug, PartialEq)]
pub struct Hm3dObject {
    pub id: u32,
    pub color: u32,
    pub category: String,
    pub region: i64,
}

/// Parse `semantic.txt`; errors name the line.
pub fn parse_semantic_txt(path: &Path, text: &str) -> Result<Vec<Hm3dObject>, SceneError> {
    let mut lines = text.lines();
    match lines.next() {
        Some(first) if first.contains("HM3D Semantic Annotations") => {}
        _ => return Err(SceneError::new(path, "line 1: expected the header 'HM3D Semantic Annotations'")),
    }
    let mut out = Vec::new();
    for (i, line) in lines.enumerate() {
        let ln = i + 2;
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        // id,RRGGBB,"category, may have commas",region — split on the quotes like habitat-sim.
        let parts: Vec<&str> = line.split('"').collect();
        if parts.len() < 3 {
            return Err(SceneError::new(path, format!("line {ln}: expected <id>,<RRGGBB>,\"<category>\",<region>, got '{line}'")));
        }
        let head: Vec<&str> = parts[0].trim_end_matches(',').split(',').collect();
        let category = parts[1..parts.len() - 1].join("\"");
        let tail = parts[parts.len() - 1].trim_start_matches(',').trim();
        if head.len() != 2 {
            return Err(SceneError::new(path, format!("line {ln}: expected '<id>,<RRGGBB>,' before the category")));
        }
        let id: u32 = head[0].trim().parse().map_err(|_| SceneError::new(path, format!("line {ln}: instance id '{}' is not an integer", head[0])))?;
        let color = u32::from_str_radix(head[1].trim(), 16)
            .ok()
            .filter(|_| head[1].trim().len() == 6)
            .ok_or_else(|| SceneError::new(path, format!("line {ln}: colour '{}' is not RRGGBB hex", head[1])))?;
        let region: i64 = tail.parse().map_err(|_| SceneError::new(path, format!("line {ln}: region id '{tail}' is not an integer")))?;
        out.push(Hm3dObject { id, color, category, region });
    }
    Ok(out)
}

/// Attach `txt`'s objects and the ids painted in `sem_glb` (loaded in `frame`, the stage's frame).
pub(super) fn attach(scene: &mut Scene, txt: &Path, sem_glb: &Path, frame: AssetFrame) -> Result<(), SceneError> {
    let text = api::fsutil::read_text_capped(txt, api::fsutil::MAX_TEXT_BYTES).map_err(|e| SceneError::new(txt, e))?;
    let objects = parse_semantic_txt(txt, &text)?;
    let by_color: HashMap<u32, u32> = objects.iter().map(|o| (o.color, o.id)).collect();
    let mut instances: BTreeMap<u32, Instance> = BTreeMap::new();
    for o in &objects {
        if o.id == 0 {
            continue;
        }
        instances.insert(
            o.id,
            Instance {
                id: o.id,
                category: project_category(&o.category),
                raw_category: o.category.clone(),
                name: format!("{}_{}", o.category, o.id),
                region: u32::try_from(o.region).ok(),
                aabb: Aabb::EMPTY,
                attributes: Default::default(),
            },
        );
    }
    let mut regions: Vec<u32> = objects.iter().filter_map(|o| u32::try_from(o.region).ok()).collect();
    regions.sort();
    regions.dedup();

    if sem_glb.is_file() {
        let sem = gltf_load::load(sem_glb, frame)?;
        let lookup = |rgb: [u8; 3]| {
            let c = (rgb[0] as u32) << 16 | (rgb[1] as u32) << 8 | rgb[2] as u32;
            if c == 0 {
                0
            } else {
                by_color.get(&c).copied().unwrap_or(0)
            }
        };
        let id_textures: Vec<IdTexture> = sem
            .textures
            .iter()
            .map(|t| IdTexture { width: t.width, height: t.height, ids: t.rgba.chunks_exact(4).map(|p| lookup([p[0], p[1], p[2]])).collect() })
            .collect();
        let mut meshes = Vec::new();
        for mut m in sem.meshes {
            // Per-vertex ids from vertex colours (used for bounding boxes, and for drawing when untextured).
            m.instance_ids = m.colors.iter().map(|c| lookup([c[0], c[1], c[2]])).collect();
            for (p, id) in m.positions.iter().zip(&m.instance_ids) {
                if let Some(inst) = instances.get_mut(id) {
                    inst.aabb.extend(Vec3::from(*p));
                }
            }
            // Point the mesh at its id texture, or past the end for "use vertex ids".
            let tex = sem.materials.get(m.material).and_then(|mat| mat.base_color_texture);
            m.material = tex.unwrap_or(usize::MAX);
            meshes.push(m);
        }
        scene.semantic_meshes = Some(SemanticMeshes { meshes, id_textures });
    } else {
        scene.warnings.push(format!("{} not found: instance ids will not be rendered", sem_glb.display()));
    }
    scene.semantics.instances = instances.into_values().collect();
    scene.semantics.regions = regions.into_iter().map(|id| Region { id, name: String::new(), aabb: None }).collect();
    Ok(())
}
