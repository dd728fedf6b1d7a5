//! Sweet Home 3D homes → mcnav scenes.
//!
//! Reads `Home.xml` (from a `.sh3d` zip, a plain file, or an entry of a jar such as Debian's
//! `/usr/share/sweethome3d/sweethome3d.jar`; see [`HomeSource::parse`] for the `INPUT` syntax) and the OBJ models
//! it names, and builds:
//! - walls as solids with their joins mitred, curved walls (`arcExtent`) in ≤ 5° segments, sloped tops
//!   (`heightAtEnd`), and a hole for every door or window whose centre lies in the wall (sill, lintel and jambs
//!   included), so rooms connect;
//! - room floors (facing up) and ceilings (facing down, so the roof is not walkable), with the rooms' colours or
//!   textures;
//! - every visible piece (furniture, lights, doors and windows; pieces of groups individually) placed as
//!   [`furniture::place`] documents, coloured with the piece colour, its per-material overrides, the model's MTL
//!   or Sweet Home 3D's default OBJ materials (read from `OBJLoader.class` in the jar). Doors and floor-level
//!   windows are imported **open**: parts named `sweethome3d_opening_on_hinge_N…` turn to sash N's end angle,
//!   `…_on_rail_1…` slide over rail 2.
//!
//! Every piece becomes a semantic [`Instance`] (ids 1.. in document order): category from its name and catalog
//! id through `sim/data/categories.toml`, region = the smallest room polygon containing its centre, AABB of its
//! placed geometry, attributes `color` (palette name of its colour), `type` (catalog name), `catalog_id`,
//! `size_m`, and `material` when the name says it. Rooms become [`Region`]s.
//!
//! Conventions (verified against renders of the example homes): cm → m; world X = plan x, Y = elevation, Z = plan
//! y. Every level of a multi-level home is imported at its elevation, with holes cut for its staircases
//! ([`levels`]); [`ImportOptions::level`] imports one level alone.

pub mod archive;
mod cameras;
pub mod furniture;
pub mod geometry;
pub mod levels;
pub mod materials;
mod pieces;
pub mod reach;
mod record;
pub mod variants;
pub mod xml;

pub use archive::{HomeSource, DEFAULT_SH3D_JAR, EXAMPLES_DIR};
pub use record::{read_record, record_path, ImportRecord, Imported, LevelRecord, RoomRecord, StoredCamera, BLOCKED_VIEW_M};

use crate::scene::{Aabb, Material, Mesh, Region, Scene, SceneError, SemanticScene, Texture};
use archive::Archive;
use furniture::{Model, Placement, Sash};
use geometry::{MeshSink, Opening, WallLook, WallSpec};
use glam::{Vec2, Vec3};
use levels::{Level, Staircase};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use xml::Element;

/// Largest magnitude of any number in a Home.xml (cm): 100 km.
const MAX_ABS_CM: f32 = 1.0e7;

/// Bumped whenever the importer's output for the same home changes.
pub const IMPORTER_VERSION: &str = "mcnav-sh3d-2";

/// The example homes of Debian's `sweethome3d` package that make the bundled default scene set: the five of one
/// level and two of two levels with a staircase (issue 15). 3BedroomHouseWithAttic and 4BedroomHouse, the other two
/// multi-level examples, stay out, so there are homes the benchmark was not built on.
pub const EXAMPLE_HOMES: [&str; 7] = [
    "Studio",
    "1BedroomApartmentWithRoundWall",
    "2BedroomApartment",
    "2BedroomApartmentWithBowWindow",
    "3BedroomApartment",
    "2BedroomHouseWithBasement",
    "3BedroomHouseWithMezzanine",
];

#[derive(Clone, Debug)]
pub struct ImportOptions {
    /// Sweet Home 3D's jar: classpath models (`com/eteks/…/chair.obj`) and default OBJ materials come from it.
    pub sh3d_jar: PathBuf,
    /// Open doors and floor-level windows (see the module docs).
    pub open_doors: bool,
    /// The one level to import (its name or id) from a multi-level home; `None`: every level.
    pub level: Option<String>,
    /// Pieces (by index in document order) whose door leaves are left out. Filled by [`import_source`] for doors
    /// whose open leaf cuts rooms off the main navigable island; give it to force the same.
    pub leafless_doors: Vec<usize>,
    /// Textures larger than this (pixels, longer side) are scaled down on import (`None`: kept as they are).
    pub max_texture_px: Option<u32>,
}

impl Default for ImportOptions {
    fn default() -> Self {
        ImportOptions { sh3d_jar: PathBuf::from(DEFAULT_SH3D_JAR), open_doors: true, level: None, leafless_doors: Vec::new(), max_texture_px: None }
    }
}

/// Import a home given as `INPUT` (see [`HomeSource::parse`]).
pub fn import(input: &str, opts: &ImportOptions) -> Result<Imported, SceneError> {
    let src = HomeSource::parse(input, &opts.sh3d_jar).map_err(|e| SceneError::new(Path::new(input), e))?;
    import_source(&src, opts)
}

/// Write `DIR/NAME.glb`, `DIR/NAME.semantic.json` and `DIR/NAME.sh3d.json`; returns the GLB's path.
pub fn write(imported: &Imported, dir: &Path, name: &str) -> Result<PathBuf, SceneError> {
    let glb = dir.join(format!("{name}.glb"));
    let mut scene = imported.scene.clone();
    scene.name = name.to_string();
    super::export::write_glb(&scene, &glb)?;
    let rec = record_path(&glb);
    let json = serde_json::to_string_pretty(&imported.record).map_err(|e| SceneError::new(&rec, e.to_string()))?;
    super::export::write_atomically(&rec, json.as_bytes()).map_err(|e| SceneError::new(&rec, format!("cannot write: {e}")))?;
    Ok(glb)
}

// ---------------------------------------------------------------------------------------------------------------

struct Ctx<'a> {
    archive: &'a Archive,
    home: PathBuf,
    materials: Vec<Material>,
    material_index: HashMap<([u32; 4], Option<usize>, bool), usize>,
    textures: Vec<Texture>,
    texture_index: HashMap<String, usize>,
    /// Model textures that could not be read (warned once each).
    missing_textures: std::collections::BTreeSet<String>,
    default_mtl: String,
    warnings: Vec<String>,
    max_texture_px: Option<u32>,
}

impl Ctx<'_> {
    fn err(&self, el: &Element, msg: impl std::fmt::Display) -> SceneError {
        SceneError::new(&self.home, format!("{}: {msg}", el.label()))
    }
    fn num(&self, el: &Element, key: &str) -> Result<Option<f32>, SceneError> {
        match el.attr(key) {
            None => Ok(None),
            Some(v) => {
                let x = v.trim().parse::<f32>().ok().filter(|x| x.is_finite()).ok_or_else(|| self.err(el, format!("attribute {key}='{v}' is not a number")))?;
                // Sweet Home 3D works in cm: anything beyond 100 km is a corrupt file, not a home.
                if x.abs() > MAX_ABS_CM {
                    return Err(self.err(el, format!("attribute {key}='{v}' is out of range (|value| ≤ {MAX_ABS_CM} cm)")));
                }
                Ok(Some(x))
            }
        }
    }
    fn req(&self, el: &Element, key: &str) -> Result<f32, SceneError> {
        self.num(el, key)?.ok_or_else(|| self.err(el, format!("missing attribute {key}")))
    }
    fn color(&self, el: &Element, key: &str) -> Result<Option<[f32; 3]>, SceneError> {
        match el.attr(key) {
            None => Ok(None),
            Some(v) => materials::parse_color(v).map(Some).ok_or_else(|| self.err(el, format!("attribute {key}='{v}' is not an ARGB colour"))),
        }
    }
    fn material(&mut self, rgb: [f32; 3], alpha: f32, texture: Option<usize>, double_sided: bool) -> usize {
        let c = [rgb[0], rgb[1], rgb[2], alpha];
        let key = (c.map(f32::to_bits), texture, double_sided);
        if let Some(&i) = self.material_index.get(&key) {
            return i;
        }
        let hex = format!("{:02x}{:02x}{:02x}", (rgb[0] * 255.0).round() as u8, (rgb[1] * 255.0).round() as u8, (rgb[2] * 255.0).round() as u8);
        let name = match texture {
            Some(t) => format!("sh3d_tex{t}_{hex}"),
            None => format!("sh3d_{hex}"),
        };
        self.materials.push(Material { name, base_color: c, base_color_texture: texture, double_sided });
        self.material_index.insert(key, self.materials.len() - 1);
        self.materials.len() - 1
    }
    /// Decode an image the home or a model names; cached by name.
    fn texture(&mut self, el: &Element, image: &str) -> Result<usize, SceneError> {
        if let Some(&i) = self.texture_index.get(image) {
            return Ok(i);
        }
        let (bytes, from) = self.archive.read(image).map_err(|e| self.err(el, format!("texture image {e}")))?;
        let mut img = image::load_from_memory(&bytes).map_err(|e| self.err(el, format!("texture image {from}: cannot decode: {e}")))?.to_rgba8();
        if let Some(max) = self.max_texture_px.filter(|&m| m > 0 && img.width().max(img.height()) > m) {
            let s = max as f32 / img.width().max(img.height()) as f32;
            let (w, h) = (((img.width() as f32 * s).round() as u32).max(1), ((img.height() as f32 * s).round() as u32).max(1));
            img = image::imageops::resize(&img, w, h, image::imageops::FilterType::Triangle);
        }
        self.textures.push(Texture { width: img.width(), height: img.height(), rgba: img.into_raw() });
        self.texture_index.insert(image.to_string(), self.textures.len() - 1);
        Ok(self.textures.len() - 1)
    }
    /// A texture a model's material names (`map_Kd`). Catalog models name files that were never shipped
    /// (`C:/Documents and Settings/…/WoodFine.jpg`): such a part keeps its material's colour, with one warning
    /// naming the model and the texture.
    fn model_texture(&mut self, el: &Element, model: &str, image: &str) -> Option<usize> {
        if self.missing_textures.contains(image) {
            return None;
        }
        match self.texture(el, image) {
            Ok(i) => Some(i),
            Err(e) => {
                self.missing_textures.insert(image.to_string());
                let piece = el.attr("name").unwrap_or("?");
                self.warnings.push(format!("model {model} (piece '{piece}'): texture '{image}' unavailable ({e}); using its material's colour"));
                None
            }
        }
    }
    /// `<texture attribute='…' image='…' width='…' height='…'>` child → (texture, size in metres).
    fn texture_child(&mut self, el: &Element, attribute: Option<&str>) -> Result<Option<(usize, [f32; 2])>, SceneError> {
        let Some(t) = el.children_named("texture").find(|t| t.attr("attribute") == attribute) else { return Ok(None) };
        let image = t.attr("image").ok_or_else(|| self.err(t, "texture without image"))?.to_string();
        let w = self.num(t, "width")?.unwrap_or(100.0) / 100.0;
        let h = self.num(t, "height")?.unwrap_or(100.0) / 100.0;
        let idx = self.texture(t, &image)?;
        Ok(Some((idx, [w.max(1e-3), h.max(1e-3)])))
    }
    /// A surface's material: texture child, else colour attribute, else `default`.
    fn surface(&mut self, el: &Element, color_key: &str, texture_attr: &str, default: [f32; 3]) -> Result<(usize, Option<[f32; 2]>), SceneError> {
        if let Some((tex, size)) = self.texture_child(el, Some(texture_attr))? {
            return Ok((self.material([1.0; 3], 1.0, Some(tex), false), Some(size)));
        }
        let c = self.color(el, color_key)?.unwrap_or(default);
        Ok((self.material(c, 1.0, None, false), None))
    }
}

const DEFAULT_WALL: [f32; 3] = [0.94, 0.94, 0.94];
const DEFAULT_FLOOR: [f32; 3] = [0.75, 0.75, 0.75];
const DEFAULT_CEILING: [f32; 3] = [0.98, 0.98, 0.98];
const DEFAULT_PIECE: [f32; 3] = [0.8, 0.8, 0.8];

/// An angle in (−π, π].
fn wrap_angle(a: f32) -> f32 {
    let t = std::f32::consts::TAU;
    let w = a - t * (a / t).round();
    if w <= -std::f32::consts::PI {
        w + t
    } else {
        w
    }
}

fn is_true(el: &Element, key: &str) -> bool {
    el.attr(key).is_some_and(|v| v.eq_ignore_ascii_case("true"))
}
fn is_false(el: &Element, key: &str) -> bool {
    el.attr(key).is_some_and(|v| v.eq_ignore_ascii_case("false"))
}

/// Visible leaf pieces in document order (groups expanded; their members carry absolute coordinates).
fn collect_pieces<'a>(el: &'a Element, out: &mut Vec<&'a Element>) {
    for c in &el.children {
        match c.name.as_str() {
            "pieceOfFurniture" | "doorOrWindow" | "light" if !is_false(c, "visible") => out.push(c),
            "furnitureGroup" if !is_false(c, "visible") => collect_pieces(c, out),
            _ => {}
        }
    }
}

struct Room {
    name: String,
    poly: Vec<Vec2>,
    area: f32,
    /// Index into the imported levels.
    level: usize,
}

/// Import a home. With `open_doors`, a door whose open leaf cuts rooms off the main navigable island (a WC door
/// swinging out across a narrow corridor) is imported without its leaf, with a warning naming it and the rooms:
/// after the first import, the rooms' reachability is checked on a navmesh baked with habitat's default agent
/// ([`reach::unreachable_rooms`]); while rooms are cut off, each opened door is tried without its leaf in
/// document order and kept so when that reconnects rooms.
pub fn import_source(src: &HomeSource, opts: &ImportOptions) -> Result<Imported, SceneError> {
    let mut best = import_once(src, opts)?;
    if !opts.open_doors || best.opened_doors.is_empty() {
        return Ok(best);
    }
    let settings = crate::nav::NavMeshSettings::default();
    let cut_off = |imp: &Imported| crate::nav::NavMesh::for_scene(&imp.scene, &settings, None).map(|nm| reach::unreachable_rooms(&imp.record.rooms, &nm));
    let mut lost = cut_off(&best).map_err(|e| SceneError::new(&best.scene.source, e))?;
    let mut opts = opts.clone();
    for (k, name, line) in best.opened_doors.clone() {
        if lost.is_empty() {
            break;
        }
        if opts.leafless_doors.contains(&k) {
            continue;
        }
        let mut trial_opts = opts.clone();
        trial_opts.leafless_doors.push(k);
        let mut trial = import_once(src, &trial_opts)?;
        let trial_lost = cut_off(&trial).map_err(|e| SceneError::new(&trial.scene.source, e))?;
        if trial_lost.len() < lost.len() {
            let freed: Vec<String> = lost.iter().filter(|r| !trial_lost.contains(r)).map(|r| format!("'{r}'")).collect();
            let w = format!("door '{name}' (line {line}): its open leaf cut off {} from the main navigable area; imported without its leaf", freed.join(", "));
            trial.scene.warnings.push(w.clone());
            trial.record.warnings.push(w);
            opts = trial_opts;
            best = trial;
            lost = trial_lost;
        }
    }
    if !lost.is_empty() {
        let names: Vec<String> = lost.iter().map(|r| format!("'{r}'")).collect();
        let w = format!(
            "{} cannot be reached from the main navigable area (body radius {} m, climb {} m), with every door open; their objects get no view points",
            names.join(", "),
            settings.agent_radius_m,
            settings.agent_max_climb_m
        );
        best.scene.warnings.push(w.clone());
        best.record.warnings.push(w);
        let nm = crate::nav::NavMesh::for_scene(&best.scene, &settings, None).map_err(|e| SceneError::new(&best.scene.source, e))?;
        best.record.unreachable_rooms = reach::room_reachability(&best.record.rooms, &nm).into_iter().filter(|r| !r.on_main_island).map(|r| r.region).collect();
    }
    Ok(best)
}

fn import_once(src: &HomeSource, opts: &ImportOptions) -> Result<Imported, SceneError> {
    let archive = Archive::open(src, &opts.sh3d_jar).map_err(|e| SceneError::new(Path::new(&src.describe()), e))?;
    let home_path = PathBuf::from(&archive.home_label);
    let root = xml::parse(&archive.home_xml).map_err(|e| SceneError::new(&home_path, e))?;
    if root.name != "home" {
        return Err(SceneError::new(&home_path, format!("root element is <{}>, expected <home> (not a Sweet Home 3D Home.xml)", root.name)));
    }
    let level_els: Vec<&Element> = root.children_named("level").collect();
    let names = || level_els.iter().map(|l| l.attr("name").unwrap_or("?").to_string()).collect::<Vec<_>>().join(", ");
    let chosen: Vec<&Element> = match &opts.level {
        Some(want) => vec![*level_els
            .iter()
            .find(|l| l.attr("name") == Some(want.as_str()) || l.attr("id") == Some(want.as_str()))
            .ok_or_else(|| SceneError::new(&home_path, format!("no level named '{want}' (levels: {})", names())))?],
        None => level_els.clone(),
    };
    let default_mtl = archive.read_class(materials::OBJ_LOADER_CLASS).and_then(|c| materials::default_mtl_from_class(&c)).unwrap_or_default();
    let mut cx = Ctx {
        archive: &archive,
        home: home_path.clone(),
        materials: Vec::new(),
        material_index: HashMap::new(),
        textures: Vec::new(),
        texture_index: HashMap::new(),
        missing_textures: Default::default(),
        default_mtl,
        warnings: Vec::new(),
        max_texture_px: opts.max_texture_px,
    };
    if cx.default_mtl.is_empty() {
        cx.warnings.push(format!(
            "Sweet Home 3D's default OBJ materials not found ({} missing or without {}); unlisted materials are grey",
            opts.sh3d_jar.display(),
            materials::OBJ_LOADER_CLASS
        ));
    }
    let wall_height = cx.num(&root, "wallHeight")?.unwrap_or(250.0) / 100.0;
    let mut levels = Vec::new();
    for l in &chosen {
        levels.push(Level {
            id: l.attr("id").map(str::to_string),
            name: l.attr("name").unwrap_or("").to_string(),
            elevation_m: cx.num(l, "elevation")?.unwrap_or(0.0) / 100.0,
            height_m: cx.num(l, "height")?.map(|h| h / 100.0).unwrap_or(wall_height),
        });
    }
    if levels.is_empty() {
        levels.push(Level { id: None, name: String::new(), elevation_m: 0.0, height_m: wall_height });
    }
    // Roof levels: the topmost levels of a multi-level home on which no room has a ceiling hold only the outside of
    // the building (roof pieces, a flat roof); they are left out, since nobody walks there and their surfaces
    // would otherwise make the largest navigable island.
    while opts.level.is_none() && levels.len() > 1 {
        let top = (0..levels.len()).max_by(|&a, &b| levels[a].elevation_m.total_cmp(&levels[b].elevation_m)).unwrap_or(0);
        let id = levels[top].id.clone();
        let covered = root.children_named("room").any(|r| r.attr("level") == id.as_deref() && !is_false(r, "ceilingVisible"));
        if covered {
            break;
        }
        let l = levels.remove(top);
        cx.warnings.push(format!("level '{}' left out: no room on it has a ceiling (a roof level, the outside of the building)", l.name));
    }
    // The level an element belongs to (index into `levels`), `None` when its level is not imported. Elements that
    // name no level belong to the first (or the chosen) one.
    let level_of = |el: &Element| -> Option<usize> {
        match el.attr("level") {
            None => Some(0),
            Some(id) => levels.iter().position(|l| l.id.as_deref() == Some(id)),
        }
    };
    let multi_level = levels.len() > 1;
    let properties: BTreeMap<String, String> =
        root.children_named("property").filter_map(|p| Some((p.attr("name")?.to_string(), p.attr("value").unwrap_or("").to_string()))).collect();

    // Walls.
    let wall_els: Vec<(&Element, usize)> = root.children_named("wall").filter_map(|w| Some((w, level_of(w)?))).collect();
    let ids: HashMap<&str, usize> = wall_els.iter().enumerate().filter_map(|(i, (w, _))| Some((w.attr("id")?, i))).collect();
    let mut specs = Vec::new();
    for (w, _) in &wall_els {
        let p = |k: &str| cx.req(w, k).map(|v| v / 100.0);
        let height = cx.num(w, "height")?.map(|h| h / 100.0).unwrap_or(wall_height);
        let thickness = p("thickness")?;
        if thickness <= 0.0 {
            return Err(cx.err(w, "thickness must be positive"));
        }
        specs.push(WallSpec {
            start: Vec2::new(p("xStart")?, p("yStart")?),
            end: Vec2::new(p("xEnd")?, p("yEnd")?),
            thickness,
            height,
            height_at_end: cx.num(w, "heightAtEnd")?.map(|h| h / 100.0).unwrap_or(height),
            arc_extent: cx.num(w, "arcExtent")?,
            wall_at_start: w.attr("wallAtStart").and_then(|id| ids.get(id).copied()),
            wall_at_end: w.attr("wallAtEnd").and_then(|id| ids.get(id).copied()),
        });
    }
    let shapes = geometry::wall_shapes(&specs);

    // Rooms.
    let mut rooms = Vec::new();
    // Floors and ceilings are built once the staircases are known (they cut them); materials are made here, in
    // document order.
    let mut surfaces = Vec::new();
    for (r, li) in root.children_named("room").filter_map(|r| Some((r, level_of(r)?))) {
        let mut poly = Vec::new();
        for pt in r.children_named("point") {
            poly.push(Vec2::new(cx.req(pt, "x")? / 100.0, cx.req(pt, "y")? / 100.0));
        }
        if poly.len() < 3 {
            return Err(cx.err(r, format!("a room needs at least 3 points, has {}", poly.len())));
        }
        if poly.len() > geometry::MAX_POLYGON_POINTS {
            return Err(cx.err(r, format!("a room may have at most {} points, has {}", geometry::MAX_POLYGON_POINTS, poly.len())));
        }
        let floor_visible = !is_false(r, "floorVisible");
        let floor = if floor_visible { Some(cx.surface(r, "floorColor", "floorTexture", DEFAULT_FLOOR)?) } else { None };
        let ceiling = if !is_false(r, "ceilingVisible") { Some(cx.surface(r, "ceilingColor", "ceilingTexture", DEFAULT_CEILING)?) } else { None };
        surfaces.push((floor, ceiling));
        let area = geometry::signed_area(&poly).abs();
        rooms.push((Room { name: r.attr("name").unwrap_or("").to_string(), poly, area, level: li }, floor_visible));
    }

    // Pieces: validate and load every model before building anything.
    let mut piece_els = Vec::new();
    collect_pieces(&root, &mut piece_els);
    let piece_els: Vec<(&Element, usize)> = piece_els.into_iter().filter_map(|el| Some((el, level_of(el)?))).collect();
    let mut placements = Vec::new();
    let mut models: HashMap<String, Model> = HashMap::new();
    for (piece_index, &(el, li)) in piece_els.iter().enumerate() {
        let model = el.attr("model").ok_or_else(|| cx.err(el, "has no model attribute"))?.to_string();
        let m = |k: &str| cx.req(el, k).map(|v| v / 100.0);
        let (width, depth, height) = (m("width")?, m("depth")?, m("height")?);
        if !(width > 0.0 && depth > 0.0 && height > 0.0) {
            return Err(cx.err(el, format!("zero-size piece (width {width} m, depth {depth} m, height {height} m)")));
        }
        let model_rotation = match el.attr("modelRotation") {
            None => None,
            Some(v) => {
                let f: Vec<f32> = v.split_whitespace().filter_map(|x| x.parse().ok()).collect();
                Some(<[f32; 9]>::try_from(f).map_err(|_| cx.err(el, format!("modelRotation='{v}' is not 9 numbers")))?)
            }
        };
        let elevation = cx.num(el, "elevation")?.unwrap_or(0.0) / 100.0;
        let is_opening = el.name == "doorOrWindow";
        let open_sashes = if opts.open_doors && is_opening && elevation < 0.3 {
            let mut v = Vec::new();
            for s in el.children_named("sash") {
                v.push(Sash {
                    x_axis: cx.req(s, "xAxis")?,
                    y_axis: cx.req(s, "yAxis")?,
                    start_angle: cx.req(s, "startAngle")?,
                    end_angle: cx.req(s, "endAngle")?,
                });
            }
            if v.is_empty() {
                // Sliding doors have no sashes; an empty sash still enables rail sliding.
                v.push(Sash { x_axis: 0.0, y_axis: 0.0, start_angle: 0.0, end_angle: 0.0 });
            }
            v
        } else {
            Vec::new()
        };
        let placement = Placement {
            x: m("x")?,
            y: m("y")?,
            elevation: levels[li].elevation_m + elevation,
            angle: cx.num(el, "angle")?.unwrap_or(0.0),
            pitch: cx.num(el, "pitch")?.unwrap_or(0.0),
            roll: cx.num(el, "roll")?.unwrap_or(0.0),
            width,
            depth,
            height,
            mirrored: is_true(el, "modelMirrored"),
            model_rotation,
            without_leaves: !open_sashes.is_empty() && opts.leafless_doors.contains(&piece_index),
            open_sashes,
        };
        if !models.contains_key(&model) {
            let mut w = Vec::new();
            let loaded = furniture::load_model(&archive, &model, &cx.default_mtl, &mut w).map_err(|e| cx.err(el, format!("model {e}")))?;
            cx.warnings.extend(w);
            models.insert(model.clone(), loaded);
        }
        placements.push((model, placement));
    }

    // Openings in walls.
    let mut openings: Vec<Vec<Opening>> = vec![Vec::new(); shapes.len()];
    for (&(el, li), (_, p)) in piece_els.iter().zip(&placements) {
        if el.name != "doorOrWindow" {
            continue;
        }
        let c = Vec2::new(p.x, p.y);
        let h0 = p.elevation - levels[li].elevation_m;
        for (wi, shape) in shapes.iter().enumerate() {
            if wall_els[wi].1 != li {
                continue;
            }
            let (s, off) = shape.project(c);
            if off.abs() > 0.5 * (shape.thickness + p.depth) + 1e-3 || s < -0.5 * p.width || s > shape.length + 0.5 * p.width {
                continue;
            }
            let half = if shape.is_arc() {
                0.5 * p.width
            } else {
                // The piece's footprint projected on the wall; only pieces roughly parallel to the wall cut it.
                let t = shape.tangent(s.clamp(0.0, shape.length));
                let dir = Vec2::new(p.angle.cos(), p.angle.sin());
                let cos = dir.dot(t).abs();
                if cos < 0.7 {
                    continue;
                }
                0.5 * (p.width * cos + p.depth * (1.0 - cos * cos).max(0.0).sqrt())
            };
            if h0 >= shape.max_height() {
                continue;
            }
            openings[wi].push(Opening { s0: s - half, s1: s + half, h0, h1: h0 + p.height });
        }
    }

    // Staircases cut the floors and ceilings their flight passes through.
    let mut staircases = Vec::new();
    let mut staircase_of = HashMap::new();
    for (k, (&(el, _), (_, p))) in piece_els.iter().zip(&placements).enumerate() {
        let Some(path) = el.attr("staircaseCutOutShape") else { continue };
        let unit = levels::parse_cut_out(path).map_err(|e| cx.err(el, format!("staircaseCutOutShape: {e}")))?;
        let name = el.attr("name").unwrap_or("staircase").to_string();
        staircase_of.insert(k, staircases.len());
        staircases.push(Staircase { name, outline: levels::footprint(p, &unit), bottom_m: p.elevation, top_m: p.elevation + p.height });
    }

    // Structure: walls, floors, ceilings.
    let mut wall_sinks: Vec<MeshSink> = levels.iter().map(|_| MeshSink::new(0)).collect();
    for (i, (w, li)) in wall_els.iter().enumerate() {
        let left = cx.surface(w, "leftSideColor", "leftSideTexture", DEFAULT_WALL)?;
        let right = cx.surface(w, "rightSideColor", "rightSideTexture", DEFAULT_WALL)?;
        let top = match cx.color(w, "topColor")? {
            Some(c) => (cx.material(c, 1.0, None, false), None),
            None => left,
        };
        // Walls are built from y = 0; the finished meshes are lifted to the level below.
        geometry::build_wall(&shapes[i], &openings[i], &WallLook { left, right, top }, &mut wall_sinks[*li]);
    }
    let mut meshes: Vec<Mesh> = Vec::new();
    for (sink, level) in wall_sinks.into_iter().zip(&levels) {
        let mut wall_meshes = sink.finish();
        if level.elevation_m != 0.0 {
            for m in &mut wall_meshes {
                for p in &mut m.positions {
                    p[1] += level.elevation_m;
                }
            }
        }
        meshes.extend(wall_meshes);
    }
    let mut floors = MeshSink::new(0);
    let mut ceilings = MeshSink::new(0);
    for ((r, _), (floor, ceiling)) in rooms.iter().zip(&surfaces) {
        let level = &levels[r.level];
        for (surface, sink, y, up) in [(floor, &mut floors, level.elevation_m, true), (ceiling, &mut ceilings, level.ceiling_m(), false)] {
            let Some((mat, sc)) = *surface else { continue };
            let holes: Vec<&[Vec2]> = staircases.iter().filter(|s| s.cuts(y)).map(|s| s.outline.as_slice()).collect();
            levels::horizontal_polygon_cut(sink, mat, &r.poly, y, up, sc, &holes);
        }
    }
    meshes.extend(floors.finish());
    meshes.extend(ceilings.finish());

    // Regions.
    let regions: Vec<Region> = rooms
        .iter()
        .enumerate()
        .map(|(i, (r, _))| {
            let mut aabb = Aabb::EMPTY;
            for p in &r.poly {
                aabb.extend(Vec3::new(p.x, levels[r.level].elevation_m, p.y));
                aabb.extend(Vec3::new(p.x, levels[r.level].ceiling_m(), p.y));
            }
            Region { id: i as u32, name: r.name.clone(), aabb: Some(aabb) }
        })
        .collect();

    // Pieces → instances.
    let mut instances = Vec::new();
    for (k, (&(el, li), (model_name, p))) in piece_els.iter().zip(&placements).enumerate() {
        let staircase = staircase_of.get(&k).map(|&si| &staircases[si]);
        instances.push(pieces::piece_instance(&mut cx, k as u32 + 1, el, li, model_name, &models[model_name], p, staircase, &rooms, &mut meshes)?);
    }

    let cameras = cameras::stored_cameras(&mut cx, &root, opts, &levels, &rooms, &meshes, &instances)?;
    let scene = Scene {
        name: src.stem(),
        source: home_path,
        meshes,
        materials: cx.materials,
        textures: cx.textures,
        semantics: SemanticScene { instances, regions },
        warnings: cx.warnings.clone(),
        ..Default::default()
    };
    if scene.triangle_count() == 0 {
        return Err(SceneError::new(&scene.source, "the home has no walls, rooms or furniture"));
    }
    let record = ImportRecord {
        importer: IMPORTER_VERSION.to_string(),
        source: src.describe(),
        properties,
        cameras,
        rooms: rooms
            .iter()
            .enumerate()
            .map(|(i, (r, fv))| RoomRecord {
                region: i as u32,
                name: r.name.clone(),
                polygon: r.poly.iter().map(|p| [p.x, p.y]).collect(),
                floor_y: levels[r.level].elevation_m,
                level: multi_level.then(|| levels[r.level].name.clone()),
                area_m2: r.area,
                floor_visible: *fv,
            })
            .collect(),
        triangles: scene.triangle_count(),
        instances: scene.semantics.instances.len(),
        geometry_hash: scene.geometry_hash(),
        unreachable_rooms: Vec::new(),
        levels: if multi_level {
            levels
                .iter()
                .map(|l| LevelRecord {
                    name: l.name.clone(),
                    elevation_m: l.elevation_m,
                    height_m: l.height_m,
                    stairs_up_to_here: staircases.iter().filter(|s| s.cuts(l.elevation_m)).map(|s| s.name.clone()).collect(),
                })
                .collect()
        } else {
            Vec::new()
        },
        warnings: cx.warnings,
    };
    let opened_doors = piece_els
        .iter()
        .zip(&placements)
        .enumerate()
        .filter(|(_, (_, (_, p)))| !p.open_sashes.is_empty() && p.open_sashes.iter().any(|s| s.start_angle != s.end_angle))
        .map(|(k, ((el, _), _))| (k, el.attr("name").unwrap_or("door").to_string(), el.line))
        .collect();
    Ok(Imported { scene, record, opened_doors })
}
