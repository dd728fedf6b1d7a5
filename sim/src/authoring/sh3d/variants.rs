//! Furnished variants of a home (issue 15): the same walls and rooms, with the ObjectNav goal furniture (chair,
//! sofa, bed, toilet, tv_monitor, plant) replaced by models from Debian's `sweethome3d-furniture` catalogs, so a
//! benchmark has several distinct models per goal category instead of one chair model everywhere.
//!
//! - A catalog (`.sh3f`, a zip) lists its models in `PluginFurnitureCatalog.properties` (Java properties:
//!   `name#N`, `model#N`, `width#N` …, `creator#N`; the catalog's `license`); each model's folder holds its OBJ,
//!   materials, textures and licence file. [`read_catalog`] reads it; a model's project category comes from its
//!   name and catalog id through `sim/data/categories.toml`, as for any imported piece.
//! - Variant `k` of a home with seed `s` picks, for each goal category, one catalog model (seeded by `s`, the home
//!   and `k`) among those whose name has the category as its head noun ([`head_category`]) and that are small
//!   ([`MAX_MODEL_BYTES`], [`MAX_OBJ_BYTES`], so the repository stays small): every piece of that category
//!   gets it, as a real home has one kind of chair. The piece keeps its place, level, elevation and angle; the new
//!   model is scaled uniformly to fit inside the old piece's box (so nothing new blocks a path), and loses the old
//!   piece's colour and material overrides, which named the old model's materials.
//! - [`make_variant`] writes the new `Home.xml` and unpacks the chosen models beside it, ready for [`super::import`];
//!   the [`VariantRecord`] lists every replacement with its catalog, creator and licence.

use super::xml::Element;
use crate::scene::categories::project_category_with_catalog;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

/// The goal categories a variant refurnishes (habitat's six ObjectNav categories).
pub const VARIANT_CATEGORIES: [&str; 6] = ["chair", "sofa", "bed", "toilet", "tv_monitor", "plant"];

/// Largest compressed size of a model's folder (OBJ, materials, textures) a variant may use.
pub const MAX_MODEL_BYTES: u64 = 400 * 1024;

/// Debian's catalogs, in the order variants draw from.
pub const DEBIAN_CATALOGS: [&str; 5] = [
    "/usr/share/sweethome3d/furniture/BlendSwap-CC-0.sh3f",
    "/usr/share/sweethome3d/furniture/BlendSwap-CC-BY.sh3f",
    "/usr/share/sweethome3d/furniture/KatorLegaz.sh3f",
    "/usr/share/sweethome3d/furniture/Reallusion.sh3f",
    "/usr/share/sweethome3d/furniture/Scopia.sh3f",
];

/// One model of a catalog.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CatalogModel {
    /// The catalog file's stem (`BlendSwap-CC-0`).
    pub catalog: String,
    pub id: String,
    pub name: String,
    /// Project category (from the name and id).
    pub category: String,
    /// The OBJ's entry in the catalog (no leading `/`).
    pub model: String,
    pub width_cm: f32,
    pub depth_cm: f32,
    pub height_cm: f32,
    pub creator: String,
    /// The catalog's licence line.
    pub license: String,
    /// Licence files in the model's folder (entry names).
    pub license_files: Vec<String>,
    /// Compressed bytes of the model's folder.
    pub bytes: u64,
    /// Uncompressed bytes of the OBJ (about 60 bytes a triangle).
    pub obj_bytes: u64,
}

impl CatalogModel {
    fn folder(&self) -> &str {
        self.model.rsplit_once('/').map(|(d, _)| d).unwrap_or("")
    }
}

/// Java `.properties` value unescaping (`\uXXXX`, `\:`, `\=`, `\\`, …); the file is ISO-8859-1.
fn unescape(v: &str) -> String {
    let mut out = String::new();
    let mut it = v.chars().peekable();
    while let Some(c) = it.next() {
        if c != '\\' {
            out.push(c);
            continue;
        }
        match it.next() {
            Some('u') => {
                let hex: String = (0..4).filter_map(|_| it.next()).collect();
                if let Some(ch) = u32::from_str_radix(&hex, 16).ok().and_then(char::from_u32) {
                    out.push(ch);
                }
            }
            Some('n') => out.push('\n'),
            Some('t') => out.push('\t'),
            Some(o) => out.push(o),
            None => {}
        }
    }
    out
}

/// The models of a `.sh3f` catalog (doors, windows and staircases left out: a variant replaces furniture).
pub fn read_catalog(path: &Path) -> Result<Vec<CatalogModel>, String> {
    let f = std::fs::File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut z = zip::ZipArchive::new(f).map_err(|e| format!("{}: not a readable catalog zip: {e}", path.display()))?;
    let mut raw = Vec::new();
    z.by_name("PluginFurnitureCatalog.properties")
        .map_err(|e| format!("{}: no PluginFurnitureCatalog.properties ({e})", path.display()))?
        .read_to_end(&mut raw)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let text: String = raw.iter().map(|&b| b as char).collect();
    let mut global: BTreeMap<String, String> = BTreeMap::new();
    let mut items: BTreeMap<u32, BTreeMap<String, String>> = BTreeMap::new();
    for line in text.lines() {
        let line = line.trim_start();
        if line.starts_with('#') || line.starts_with('!') || line.is_empty() {
            continue;
        }
        let Some((k, v)) = line.split_once('=') else { continue };
        let v = unescape(v.trim());
        match k.trim().split_once('#') {
            Some((key, n)) => {
                if let Ok(n) = n.parse::<u32>() {
                    items.entry(n).or_default().insert(key.to_string(), v);
                }
            }
            None => {
                global.insert(k.trim().to_string(), v);
            }
        }
    }
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("catalog").to_string();
    let license = global.get("license").cloned().unwrap_or_default();
    let names: Vec<(String, u64, u64)> =
        (0..z.len()).filter_map(|i| z.by_index_raw(i).ok().map(|e| (e.name().to_string(), e.compressed_size(), e.size()))).collect();
    let mut out = Vec::new();
    for (n, e) in items {
        let get = |k: &str| e.get(k).cloned().unwrap_or_default();
        let num = |k: &str| -> Result<f32, String> {
            get(k)
                .parse::<f32>()
                .ok()
                .filter(|x| x.is_finite() && *x > 0.0)
                .ok_or_else(|| format!("{}: model #{n}: {k}#{n}='{}' is not a positive number", path.display(), get(k)))
        };
        if get("doorOrWindow") == "true" || e.contains_key("staircaseCutOutShape") || get("model").is_empty() {
            continue;
        }
        let (id, name) = (get("id"), get("name"));
        let model = get("model").trim_start_matches('/').to_string();
        let folder = model.rsplit_once('/').map(|(d, _)| format!("{d}/")).unwrap_or_default();
        let in_folder: Vec<&(String, u64, u64)> = names.iter().filter(|(x, _, _)| !folder.is_empty() && x.starts_with(&folder)).collect();
        out.push(CatalogModel {
            catalog: stem.clone(),
            category: project_category_with_catalog(&name, Some(&id)),
            id,
            name,
            width_cm: num("width")?,
            depth_cm: num("depth")?,
            height_cm: num("height")?,
            creator: get("creator"),
            license: license.clone(),
            license_files: in_folder.iter().filter(|(x, _, _)| x.to_lowercase().contains("licen")).map(|(x, _, _)| x.clone()).collect(),
            bytes: in_folder.iter().map(|(_, s, _)| *s).sum(),
            obj_bytes: names.iter().find(|(x, _, _)| *x == model).map(|(_, _, u)| *u).unwrap_or(u64::MAX),
            model,
        });
    }
    Ok(out)
}

/// Largest OBJ a variant may use (about 3,000 triangles): every piece of the category gets a copy of its geometry.
pub const MAX_OBJ_BYTES: u64 = 200 * 1024;

/// The goal category a catalog model's name is the head noun of, if any: `Chair with cushion` is a chair,
/// `TV stand`, `Toilet brush` and `TV remote control` are not a TV or a toilet (a loose `contains` match would say
/// so). Text in parentheses and after `with` is dropped; then the last word decides.
pub fn head_category(name: &str) -> Option<&'static str> {
    let mut n = name.to_lowercase();
    while let (Some(a), Some(b)) = (n.find('('), n.find(')')) {
        if b < a {
            break;
        }
        n.replace_range(a..=b, " ");
    }
    if let Some(i) = n.find(" with ") {
        n.truncate(i);
    }
    let words: Vec<&str> = n.split(|c: char| !c.is_alphabetic()).filter(|w| !w.is_empty() && !["unit", "seats", "seat"].contains(w)).collect();
    let head = *words.last()?;
    let cat = match head {
        "chair" | "chairs" | "armchair" | "stool" => "chair",
        "sofa" | "couch" | "settee" | "futon" => "sofa",
        "bed" | "beds" => "bed",
        "toilet" | "toilets" | "wc" => "toilet",
        "tv" | "television" | "monitor" => "tv_monitor",
        "plant" | "plants" | "tree" | "flowers" | "cactus" | "bonsai" | "bamboo" | "fern" | "palm" => "plant",
        _ => return None,
    };
    Some(cat)
}

/// One replaced piece.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Replacement {
    /// The piece's name and line in the original Home.xml.
    pub piece: String,
    pub line: usize,
    pub category: String,
    pub catalog: String,
    pub id: String,
    pub name: String,
    pub creator: String,
    pub license: String,
    pub license_files: Vec<String>,
    /// Uniform scale of the catalog model (to fit the old piece's box).
    pub scale: f32,
}

/// What made a variant: written as `NAME.variant.json` beside the scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VariantRecord {
    pub home: String,
    pub variant: u32,
    pub seed: u64,
    pub catalogs: Vec<String>,
    /// The model chosen per category (catalog id).
    pub models: BTreeMap<String, String>,
    pub replaced: Vec<Replacement>,
}

/// `'` and `&` escaped for a single-quoted XML attribute.
fn attr_escape(v: &str) -> String {
    v.replace('&', "&amp;").replace('\'', "&apos;").replace('<', "&lt;")
}

/// The byte ranges of the `<pieceOfFurniture>` elements in `xml` (start of the tag, end of the element), in order.
fn piece_spans(xml: &str) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut at = 0;
    while let Some(i) = xml[at..].find("<pieceOfFurniture ") {
        let start = at + i;
        let Some(close) = xml[start..].find('>') else { break };
        let tag_end = start + close + 1;
        let end = if xml[..tag_end].ends_with("/>") {
            tag_end
        } else {
            match xml[tag_end..].find("</pieceOfFurniture>") {
                Some(j) => tag_end + j + "</pieceOfFurniture>".len(),
                None => break,
            }
        };
        out.push((start, end));
        at = end;
    }
    out
}

/// The models of every catalog, in order (read once for any number of variants).
pub fn read_catalogs(catalogs: &[PathBuf]) -> Result<Vec<CatalogModel>, String> {
    let mut models = Vec::new();
    for c in catalogs {
        models.extend(read_catalog(c)?);
    }
    Ok(models)
}

/// Write variant `variant` of the home `home_xml` (its text, named `home` for the seed) into `dir`: the new
/// `Home.xml` and the chosen catalog models (from `models`, [`read_catalogs`] of `catalogs`), unpacked. Pieces of a
/// goal category with no catalog model left are kept.
pub fn make_variant(
    home: &str,
    home_xml: &str,
    catalogs: &[PathBuf],
    models: &[CatalogModel],
    variant: u32,
    seed: u64,
    dir: &Path,
) -> Result<VariantRecord, String> {
    let root = super::xml::parse(home_xml)?;
    // Pieces in document order, as the importer numbers them; only plain furniture (not doors, windows, lights).
    let mut elements: Vec<&Element> = Vec::new();
    fn walk<'a>(e: &'a Element, out: &mut Vec<&'a Element>) {
        for c in &e.children {
            match c.name.as_str() {
                "pieceOfFurniture" => out.push(c),
                "furnitureGroup" => walk(c, out),
                _ => {}
            }
        }
    }
    walk(&root, &mut elements);
    let spans = piece_spans(home_xml);
    if spans.len() != elements.len() {
        return Err(format!("{home}: {} <pieceOfFurniture> tags in the text but {} elements parsed", spans.len(), elements.len()));
    }
    // One model per category, seeded by the seed, the home and the variant.
    let mut h: u64 = seed ^ 0x5EED_0FC0_FFEE;
    for b in home.bytes() {
        h = h.wrapping_mul(0x100_0000_01B3).wrapping_add(b as u64);
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(h ^ (variant as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let mut chosen: BTreeMap<String, CatalogModel> = BTreeMap::new();
    for cat in VARIANT_CATEGORIES {
        let pool: Vec<&CatalogModel> = models
            .iter()
            .filter(|m| m.category == cat && head_category(&m.name) == Some(cat) && m.bytes <= MAX_MODEL_BYTES && m.obj_bytes <= MAX_OBJ_BYTES)
            .collect();
        if !pool.is_empty() {
            chosen.insert(cat.to_string(), pool[rng.random_range(0..pool.len())].clone());
        }
    }
    let num = |e: &Element, k: &str| e.attr(k).and_then(|v| v.parse::<f32>().ok()).filter(|v| v.is_finite() && *v > 0.0);
    let mut out = String::with_capacity(home_xml.len());
    let mut last = 0;
    let mut replaced = Vec::new();
    for (el, &(start, end)) in elements.iter().zip(&spans) {
        let name = el.attr("name").unwrap_or("");
        let cat = project_category_with_catalog(name, el.attr("catalogId"));
        let Some(m) = chosen.get(&cat) else { continue };
        let (Some(w), Some(d), Some(hgt)) = (num(el, "width"), num(el, "depth"), num(el, "height")) else { continue };
        let s = (w / m.width_cm).min(d / m.depth_cm).min(hgt / m.height_cm);
        let mut attrs: Vec<(String, String)> = Vec::new();
        for k in ["level", "x", "y", "elevation", "angle", "visible", "nameVisible", "movable"] {
            if let Some(v) = el.attr(k) {
                attrs.push((k.to_string(), v.to_string()));
            }
        }
        attrs.push(("catalogId".into(), m.id.clone()));
        attrs.push(("name".into(), m.name.clone()));
        attrs.push(("creator".into(), m.creator.clone()));
        attrs.push(("model".into(), format!("/{}", m.model)));
        attrs.push(("width".into(), format!("{}", m.width_cm * s)));
        attrs.push(("depth".into(), format!("{}", m.depth_cm * s)));
        attrs.push(("height".into(), format!("{}", m.height_cm * s)));
        out.push_str(&home_xml[last..start]);
        out.push_str("<pieceOfFurniture");
        for (k, v) in &attrs {
            out.push_str(&format!(" {k}='{}'", attr_escape(v)));
        }
        out.push_str("/>");
        last = end;
        replaced.push(Replacement {
            piece: name.to_string(),
            line: el.line,
            category: cat.clone(),
            catalog: m.catalog.clone(),
            id: m.id.clone(),
            name: m.name.clone(),
            creator: m.creator.clone(),
            license: m.license.clone(),
            license_files: m.license_files.clone(),
            scale: s,
        });
    }
    out.push_str(&home_xml[last..]);
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    std::fs::write(dir.join("Home.xml"), &out).map_err(|e| format!("{}: {e}", dir.display()))?;
    // Unpack the chosen models' folders.
    for m in chosen.values() {
        let path = catalogs.iter().find(|c| c.file_stem().and_then(|s| s.to_str()) == Some(m.catalog.as_str())).ok_or("catalog vanished")?;
        let f = std::fs::File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut z = zip::ZipArchive::new(f).map_err(|e| format!("{}: {e}", path.display()))?;
        let folder = format!("{}/", m.folder());
        let names: Vec<String> = z.file_names().filter(|n| n.starts_with(&folder) && !n.ends_with('/')).map(String::from).collect();
        for n in names {
            if n.contains("..") {
                return Err(format!("{}: entry '{n}' leaves the catalog", path.display()));
            }
            let mut bytes = Vec::new();
            z.by_name(&n).map_err(|e| e.to_string())?.read_to_end(&mut bytes).map_err(|e| e.to_string())?;
            let p = dir.join(&n);
            std::fs::create_dir_all(p.parent().unwrap_or(dir)).map_err(|e| e.to_string())?;
            std::fs::write(&p, bytes).map_err(|e| format!("{}: {e}", p.display()))?;
        }
    }
    Ok(VariantRecord {
        home: home.to_string(),
        variant,
        seed,
        catalogs: catalogs.iter().map(|c| c.display().to_string()).collect(),
        models: chosen.iter().map(|(c, m)| (c.clone(), m.id.clone())).collect(),
        replaced,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn head_nouns_decide_the_category() {
        for (name, cat) in [
            ("Chair with cushion", Some("chair")),
            ("Armchair", Some("chair")),
            ("Toilets unit", Some("toilet")),
            ("Wall flat TV", Some("tv_monitor")),
            ("Sofa 3 seats", Some("sofa")),
            ("Convertible sofa (opened)", Some("sofa")),
            ("Bonsai tree", Some("plant")),
        ] {
            assert_eq!(head_category(name), cat, "{name}");
        }
        for name in ["TV stand", "Toilet brush", "TV remote control", "Bathroom tissue", "Bedside table", "Plant pot", "Intercom with screen"] {
            assert_eq!(head_category(name), None, "{name}");
        }
    }

    #[test]
    fn properties_values_unescape() {
        assert_eq!(unescape(r"Caf\u00e9 chair"), "Café chair");
        assert_eq!(unescape(r"a\:b\=c\\d"), "a:b=c\\d");
    }

    #[test]
    fn piece_spans_cover_self_closing_and_open_elements() {
        let xml = "<home>\n<pieceOfFurniture name='a' x='1'/>\n<furnitureGroup><pieceOfFurniture name='b'>\n<material name='m'/>\n</pieceOfFurniture></furnitureGroup>\n</home>";
        let s = piece_spans(xml);
        assert_eq!(s.len(), 2);
        assert_eq!(&xml[s[0].0..s[0].1], "<pieceOfFurniture name='a' x='1'/>");
        assert!(xml[s[1].0..s[1].1].starts_with("<pieceOfFurniture name='b'>") && xml[s[1].0..s[1].1].ends_with("</pieceOfFurniture>"));
    }
}
