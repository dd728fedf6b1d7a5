//! A placed piece of furniture → its meshes and its semantic [`Instance`].

use super::furniture::{self, Model, Placement};
use super::geometry::{self, MeshSink};
use super::levels::{self, Staircase};
use super::materials;
use super::xml::Element;
use super::{Ctx, Room, DEFAULT_PIECE};
use crate::scene::{Aabb, Instance, Mesh, SceneError};
use glam::{Vec2, Vec3};
use std::collections::BTreeMap;

/// Builds piece `id`'s meshes (appended to `meshes`; a staircase's flight surface included) and returns its
/// instance: category from its name and catalog id, region the smallest room of its level containing its centre,
/// AABB of its placed geometry, and the attributes the module docs list.
#[allow(clippy::too_many_arguments)]
pub(super) fn piece_instance(
    cx: &mut Ctx,
    id: u32,
    el: &Element,
    level: usize,
    model_name: &str,
    model: &Model,
    p: &Placement,
    staircase: Option<&Staircase>,
    rooms: &[(Room, bool)],
    meshes: &mut Vec<Mesh>,
) -> Result<Instance, SceneError> {
    let parts = furniture::place(model, p);
    let piece_color = cx.color(el, "color")?;
    let piece_texture = cx.texture_child(el, None)?;
    let mut sink = MeshSink::new(id);
    let mut aabb = Aabb::EMPTY;
    let mut color_area: Vec<(String, f32)> = Vec::new();
    let mut flight: Option<(Vec<[Vec3; 3]>, usize, f32)> = staircase.map(|_| (Vec::new(), 0, 0.0));
    for part in parts {
        let obj = part.material.as_ref().and_then(|n| model.materials.get(n)).cloned();
        let alpha = obj.as_ref().map(|o| o.alpha).unwrap_or(1.0);
        let over = part.material.as_ref().and_then(|n| el.children_named("material").find(|m| m.attr("key").or(m.attr("name")) == Some(n.as_str())));
        let (rgb, tex) = if let Some(c) = piece_color {
            (c, None)
        } else if let Some((t, _)) = piece_texture {
            ([1.0; 3], Some(t))
        } else if let Some(o) = over.filter(|o| o.attr("color").is_some() || o.children_named("texture").next().is_some()) {
            match cx.texture_child(o, None)? {
                Some((t, _)) => ([1.0; 3], Some(t)),
                None => (cx.color(o, "color")?.unwrap_or(DEFAULT_PIECE), None),
            }
        } else if let Some(o) = &obj {
            let tex = match &o.texture {
                Some(t) => cx.model_texture(el, model_name, t),
                None => None,
            };
            (if tex.is_some() { [1.0; 3] } else { o.diffuse }, tex)
        } else {
            (DEFAULT_PIECE, None)
        };
        let mat = cx.material(rgb, alpha, tex, true);
        let mesh = sink.mesh(mat);
        let base = mesh.positions.len() as u32;
        let mut area = 0.0;
        for t in part.indices.chunks_exact(3) {
            let [a, b, c] = [0, 1, 2].map(|i| part.positions[t[i] as usize]);
            area += 0.5 * (b - a).cross(c - a).length();
            if let Some((tris, _, _)) = &mut flight {
                tris.push([a, b, c]);
            }
        }
        if let Some((_, best_mat, best_area)) = &mut flight {
            if area > *best_area {
                (*best_mat, *best_area) = (mat, area);
            }
        }
        for (i, v) in part.positions.iter().enumerate() {
            mesh.positions.push((*v).into());
            mesh.normals.push(part.normals[i].into());
            mesh.uvs.push(part.uvs[i]);
            aabb.extend(*v);
        }
        mesh.indices.extend(part.indices.iter().map(|i| i + base));
        // A textured part's colour is its texture's mean over the texels its faces show.
        let rgb = match tex {
            Some(t) => materials::texture_mean(&cx.textures[t], &part.uvs, &part.indices).map(|m| [0, 1, 2].map(|i| m[i] * rgb[i])).unwrap_or(rgb),
            None => rgb,
        };
        // Areas add up per colour name, so the shades of one wood outweigh a differently coloured cane seat.
        let name = materials::color_name(rgb);
        match color_area.iter_mut().find(|(c, _)| *c == name) {
            Some((_, a)) => *a += area,
            None => color_area.push((name, area)),
        }
    }
    // A staircase's flight surface (see `levels`), in the material of its largest part.
    if let (Some((tris, mat, _)), Some(st)) = (flight, staircase) {
        let surface = levels::flight_surface(&tris, &st.outline, st.bottom_m);
        let mesh = sink.mesh(mat);
        for t in surface {
            let base = mesh.positions.len() as u32;
            let n = (t[1] - t[0]).cross(t[2] - t[0]).normalize_or(Vec3::Y);
            for v in t {
                mesh.positions.push(v.into());
                mesh.normals.push(n.into());
                mesh.uvs.push([0.0, 0.0]);
                aabb.extend(v);
            }
            mesh.indices.extend([base, base + 1, base + 2]);
        }
    }
    meshes.extend(sink.finish());
    let name = el.attr("name").unwrap_or("").to_string();
    let catalog_id = el.attr("catalogId");
    let category = crate::scene::categories::project_category_with_catalog(&name, catalog_id);
    let mut attributes = BTreeMap::new();
    let dominant = piece_color.map(materials::color_name).or_else(|| color_area.iter().max_by(|a, b| a.1.total_cmp(&b.1)).map(|(c, _)| c.clone()));
    if let Some(c) = dominant {
        attributes.insert("color".to_string(), c);
    }
    attributes.insert("type".to_string(), name.to_lowercase());
    if let Some(id) = catalog_id {
        attributes.insert("catalog_id".to_string(), id.to_string());
    }
    if let Some(mw) = materials::material_word(&name) {
        attributes.insert("material".to_string(), mw);
    }
    attributes.insert("size_m".to_string(), format!("{:.2}x{:.2}x{:.2}", p.width, p.depth, p.height));
    let region = rooms
        .iter()
        .enumerate()
        .filter(|(_, (r, _))| r.level == level && geometry::point_in_polygon(Vec2::new(p.x, p.y), &r.poly))
        .min_by(|a, b| a.1 .0.area.total_cmp(&b.1 .0.area))
        .map(|(i, _)| i as u32);
    Ok(Instance {
        id,
        name: format!("{category}_{id}"),
        category,
        raw_category: if name.is_empty() { catalog_id.unwrap_or("").to_string() } else { name },
        region,
        aabb,
        attributes,
    })
}
