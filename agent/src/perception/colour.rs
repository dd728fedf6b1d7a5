//! Colour evidence for instance matching: keypoint geometry cannot tell one furniture model in another colour
//! from the goal instance (`agent/README.md`, IIN matcher calibration), colour can. An image is kept as a
//! quarter-resolution grid of colour bins ([`ColourGrid`]); a region's histogram is compared with another's by
//! histogram intersection ([`similarity`]).
//!
//! Bins: a pixel with saturation < 0.25 or value < 0.2 is grey, binned by value (4 bins); any other by hue (12
//! bins of 30° from 0°) × saturation (below / above 0.6), 28 bins in all. Coarse: red and orange (or a brown
//! bright enough not to be grey) share a hue bin, so they differ only when their saturations do.

/// Number of colour bins.
pub const BINS: usize = 28;
/// Grid cell side in pixels.
const CELL: usize = 4;

/// The bin of an RGB8 pixel.
pub fn bin(r: u8, g: u8, b: u8) -> u8 {
    let (r, g, b) = (r as f32 / 255.0, g as f32 / 255.0, b as f32 / 255.0);
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let v = max;
    let s = if max > 0.0 { (max - min) / max } else { 0.0 };
    if s < 0.25 || v < 0.2 {
        return ((v * 4.0) as u8).min(3);
    }
    let d = max - min;
    let h = if max == r {
        ((g - b) / d).rem_euclid(6.0)
    } else if max == g {
        (b - r) / d + 2.0
    } else {
        (r - g) / d + 4.0
    } * 60.0;
    let hb = ((h / 30.0) as u8).min(11);
    4 + hb * 2 + u8::from(s >= 0.6)
}

/// An image's colour bins on a grid of 4 × 4-pixel cells (each cell's centre pixel).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ColourGrid {
    pub width: u32,
    pub height: u32,
    gw: usize,
    gh: usize,
    bins: Vec<u8>,
}

impl ColourGrid {
    pub fn new(rgb: &[u8], w: u32, h: u32) -> ColourGrid {
        let (wu, hu) = (w as usize, h as usize);
        let (gw, gh) = (wu / CELL, hu / CELL);
        let mut bins = Vec::with_capacity(gw * gh);
        for gy in 0..gh {
            for gx in 0..gw {
                let (x, y) = (gx * CELL + CELL / 2, gy * CELL + CELL / 2);
                let i = (y * wu + x) * 3;
                bins.push(if i + 2 < rgb.len() { bin(rgb[i], rgb[i + 1], rgb[i + 2]) } else { 0 });
            }
        }
        ColourGrid { width: w, height: h, gw, gh, bins }
    }

    /// Normalised histogram of the pixel box `[x0, y0, x1, y1]` (empty box: all zeros).
    pub fn histogram(&self, r: [u32; 4]) -> [f32; BINS] {
        let mut hist = [0f32; BINS];
        if r[2] <= r[0] || r[3] <= r[1] {
            return hist;
        }
        let (x0, y0) = (r[0] as usize / CELL, r[1] as usize / CELL);
        let (x1, y1) = ((r[2] as usize).div_ceil(CELL).min(self.gw), (r[3] as usize).div_ceil(CELL).min(self.gh));
        let mut n = 0.0;
        for gy in y0..y1 {
            for gx in x0..x1 {
                hist[self.bins[gy * self.gw + gx] as usize] += 1.0;
                n += 1.0;
            }
        }
        if n > 0.0 {
            hist.iter_mut().for_each(|v| *v /= n);
        }
        hist
    }

    /// The central part of the image (the middle half in each direction), where an instance-image goal's object is.
    pub fn centre(&self) -> [u32; 4] {
        let (w, h) = (self.width, self.height);
        [w / 4, h / 4, w - w / 4, h - h / 4]
    }
}

/// The central part of a detection box grown by `pad` px (the pad removed, then the middle 60 %).
pub fn box_core(region: [u32; 4], pad: u32) -> [u32; 4] {
    let [x0, y0, x1, y1] = region;
    let (x0, y0, x1, y1) = (x0 + pad.min((x1 - x0) / 4), y0 + pad.min((y1 - y0) / 4), x1 - pad.min((x1 - x0) / 4), y1 - pad.min((y1 - y0) / 4));
    let (dx, dy) = ((x1 - x0) / 5, (y1 - y0) / 5);
    [x0 + dx, y0 + dy, x1 - dx, y1 - dy]
}

/// Histogram intersection of two normalised histograms, in [0, 1].
pub fn similarity(a: &[f32; BINS], b: &[f32; BINS]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x.min(*y)).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn solid(w: u32, h: u32, c: [u8; 3]) -> Vec<u8> {
        (0..w * h).flat_map(|_| c).collect()
    }

    #[test]
    fn bins_separate_hues_and_greys() {
        assert_eq!(bin(0, 0, 0), 0);
        assert_eq!(bin(255, 255, 255), 3);
        let (red, teal, blue, green) = (bin(200, 20, 20), bin(20, 160, 160), bin(20, 20, 200), bin(30, 180, 40));
        assert!([red, teal, blue, green].iter().all(|&b| b >= 4));
        assert!(red != teal && red != blue && teal != blue && green != teal && green != red, "{red} {teal} {blue} {green}");
        // 30° hue bins from 0°: red (0°) and orange (29°) share one, told apart only by saturation when it differs.
        assert_eq!(bin(200, 20, 20) / 2, bin(230, 120, 20) / 2);
        assert!((0..=255u8).all(|v| bin(v, v, v) < 4));
    }

    #[test]
    fn same_colour_regions_are_similar_and_other_colours_are_not() {
        let (w, h) = (64, 48);
        let brown = ColourGrid::new(&solid(w, h, [90, 55, 30]), w, h);
        let teal = ColourGrid::new(&solid(w, h, [20, 160, 160]), w, h);
        let full = [0, 0, w, h];
        assert!((similarity(&brown.histogram(full), &brown.histogram(brown.centre())) - 1.0).abs() < 1e-6);
        assert!(similarity(&brown.histogram(full), &teal.histogram(full)) < 0.01);
        assert_eq!(brown.histogram([10, 10, 10, 10]), [0.0; BINS]);
        let c = box_core([100, 100, 200, 160], 16);
        assert!(c[0] > 116 && c[2] < 184 && c[1] >= 116 && c[3] <= 144, "{c:?}");
    }
}
