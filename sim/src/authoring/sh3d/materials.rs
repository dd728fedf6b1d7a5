//! Colours and materials of a home: Sweet Home 3D's default OBJ material library, ARGB colours, colour names.

use serde::Deserialize;
use std::collections::BTreeMap;
use std::sync::OnceLock;

/// The class whose constant pool holds the OBJ material library Sweet Home 3D applies to `usemtl` names that no
/// `mtllib` defines (the example homes' models rely on it: `usemtl amber` without any `mtllib`).
pub const OBJ_LOADER_CLASS: &str = "com/eteks/sweethome3d/j3d/OBJLoader.class";

/// Extract the default MTL text from `OBJLoader.class` bytes: the one UTF-8 constant that holds `newmtl`.
pub fn default_mtl_from_class(class: &[u8]) -> Option<String> {
    if class.len() < 10 || class[..4] != [0xCA, 0xFE, 0xBA, 0xBE] {
        return None;
    }
    let count = u16::from_be_bytes([class[8], class[9]]) as usize;
    let mut i = 10usize;
    let mut k = 1usize;
    let mut best: Option<String> = None;
    while k < count {
        let tag = *class.get(i)?;
        match tag {
            1 => {
                let len = u16::from_be_bytes([*class.get(i + 1)?, *class.get(i + 2)?]) as usize;
                let bytes = class.get(i + 3..i + 3 + len)?;
                if let Ok(s) = std::str::from_utf8(bytes) {
                    if s.contains("newmtl ") && best.as_ref().is_none_or(|b| b.len() < s.len()) {
                        best = Some(s.to_string());
                    }
                }
                i += 3 + len;
            }
            3 | 4 => i += 5,
            5 | 6 => {
                i += 9;
                k += 1;
            }
            7 | 8 | 16 | 19 | 20 => i += 3,
            9 | 10 | 11 | 12 | 17 | 18 => i += 5,
            15 => i += 4,
            _ => return best,
        }
        k += 1;
    }
    best
}

/// `AARRGGBB` (or `RRGGBB`) hex as Sweet Home 3D writes colours → sRGB in 0..1. Alpha is ignored: Sweet Home 3D
/// draws furniture, walls and rooms opaque whatever the colour's alpha byte says.
pub fn parse_color(s: &str) -> Option<[f32; 3]> {
    let s = s.trim();
    let v = u32::from_str_radix(s, 16).ok()?;
    if s.len() != 8 && s.len() != 6 {
        return None;
    }
    let c = |shift: u32| ((v >> shift) & 0xFF) as f32 / 255.0;
    Some([c(16), c(8), c(0)])
}

#[derive(Debug, Deserialize)]
struct Sh3dData {
    colors: BTreeMap<String, String>,
    materials: BTreeMap<String, String>,
}

/// Palette (name, L*a*b*) and material words.
type Data = (Vec<(String, [f32; 3])>, BTreeMap<String, String>);

fn data() -> &'static Data {
    static D: OnceLock<Data> = OnceLock::new();
    D.get_or_init(|| {
        let d: Sh3dData = toml::from_str(include_str!("sh3d.toml")).expect("bundled sh3d.toml is valid");
        let colors = d
            .colors
            .into_iter()
            .map(|(n, hex)| {
                let rgb = parse_color(&hex).expect("sh3d.toml colours are RRGGBB");
                (n, lab(rgb))
            })
            .collect();
        (colors, d.materials)
    })
}

/// sRGB (0..1) → CIE L*a*b* (D65).
fn lab(c: [f32; 3]) -> [f32; 3] {
    let lin = |u: f32| if u <= 0.04045 { u / 12.92 } else { ((u + 0.055) / 1.055).powf(2.4) };
    let [r, g, b] = c.map(lin);
    let x = (0.4124 * r + 0.3576 * g + 0.1805 * b) / 0.95047;
    let y = 0.2126 * r + 0.7152 * g + 0.0722 * b;
    let z = (0.0193 * r + 0.1192 * g + 0.9505 * b) / 1.08883;
    let f = |t: f32| if t > 0.008856 { t.cbrt() } else { 7.787 * t + 16.0 / 116.0 };
    let (fx, fy, fz) = (f(x), f(y), f(z));
    [116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)]
}

/// The name of the nearest palette colour (`sim/data/sh3d.toml`).
pub fn color_name(c: [f32; 3]) -> String {
    let l = lab(c);
    let d2 = |o: &[f32; 3]| (0..3).map(|i| (o[i] - l[i]).powi(2)).sum::<f32>();
    data().0.iter().min_by(|a, b| d2(&a.1).total_cmp(&d2(&b.1))).map(|(n, _)| n.clone()).unwrap_or_default()
}

/// The mean sRGB colour (0..1) a texture shows on a mesh: the texel under each triangle's UV centroid, weighted
/// by the triangle's UV area (repeat wrapping), so the parts of the image no face maps (atlas padding, unused
/// regions) do not count. Without usable UVs, the mean over the texels that are not transparent. `None` for an
/// empty or fully transparent texture.
pub fn texture_mean(tex: &crate::scene::Texture, uvs: &[[f32; 2]], indices: &[u32]) -> Option<[f32; 3]> {
    let (w, h) = (tex.width as usize, tex.height as usize);
    if w == 0 || h == 0 || tex.rgba.len() < w * h * 4 {
        return None;
    }
    let texel = |u: f32, v: f32| {
        let x = ((u.rem_euclid(1.0) * w as f32) as usize).min(w - 1);
        let y = ((v.rem_euclid(1.0) * h as f32) as usize).min(h - 1);
        &tex.rgba[(y * w + x) * 4..(y * w + x) * 4 + 4]
    };
    // (sum of colour × weight, sum of weights)
    let mut acc = ([0f64; 3], 0f64);
    let add = |acc: &mut ([f64; 3], f64), px: &[u8], wgt: f64| {
        if px[3] > 0 && wgt > 0.0 && wgt.is_finite() {
            for i in 0..3 {
                acc.0[i] += px[i] as f64 / 255.0 * wgt;
            }
            acc.1 += wgt;
        }
    };
    for t in indices.chunks_exact(3) {
        let Some([a, b, c]) = t.iter().map(|&i| uvs.get(i as usize).copied()).collect::<Option<Vec<_>>>().and_then(|v| <[[f32; 2]; 3]>::try_from(v).ok())
        else {
            continue;
        };
        let area = 0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1])).abs() as f64;
        add(&mut acc, texel((a[0] + b[0] + c[0]) / 3.0, (a[1] + b[1] + c[1]) / 3.0), area);
    }
    if acc.1 == 0.0 {
        for px in tex.rgba.chunks_exact(4) {
            add(&mut acc, px, 1.0);
        }
    }
    let (sum, weight) = acc;
    (weight > 0.0).then(|| sum.map(|s| (s / weight) as f32))
}

/// A material word in a catalog name (`Wooden chair` → `wood`), per `sim/data/sh3d.toml`.
pub fn material_word(name: &str) -> Option<String> {
    let lower = name.to_lowercase();
    lower.split(|c: char| !c.is_alphanumeric()).find_map(|w| data().1.get(w).cloned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colours_and_words() {
        assert_eq!(parse_color("FF00376B"), Some([0.0, 0x37 as f32 / 255.0, 0x6B as f32 / 255.0]));
        assert_eq!(parse_color("zz"), None);
        assert_eq!(color_name([0.0, 0.0, 0.0]), "black");
        assert_eq!(color_name([1.0, 1.0, 1.0]), "white");
        assert_eq!(color_name([0.0, 0.216, 0.42]), "dark blue");
        assert_eq!(color_name([0.0, 0.0, 1.0]), "blue");
        assert_eq!(color_name([0.55, 0.027, 0.0]), "dark red");
        assert_eq!(material_word("Wooden chair").as_deref(), Some("wood"));
        assert_eq!(material_word("Glass door cabinet").as_deref(), Some("glass"));
        assert_eq!(material_word("Chair"), None);
    }

    #[test]
    fn rejects_non_class_bytes() {
        assert_eq!(default_mtl_from_class(b"not a class"), None);
    }
}
