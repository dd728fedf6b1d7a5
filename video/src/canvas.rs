//! A small RGB raster with the drawing the video panels and report plots need: rectangles, thick lines, discs,
//! filled triangles, blits (with nearest-neighbour scaling) and 8×8 bitmap text.

use font8x8::UnicodeFonts;

pub type Rgb = [u8; 3];

/// An RGB image, 3 bytes a pixel, rows from the top.
#[derive(Clone, Debug, PartialEq)]
pub struct Canvas {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

/// Pixel advance of one glyph at scale 1.
pub const GLYPH: u32 = 8;

impl Canvas {
    pub fn new(width: u32, height: u32, bg: Rgb) -> Canvas {
        let mut c = Canvas { width, height, rgb: vec![0; (width * height * 3) as usize] };
        c.fill(bg);
        c
    }

    pub fn fill(&mut self, c: Rgb) {
        for px in self.rgb.chunks_exact_mut(3) {
            px.copy_from_slice(&c);
        }
    }

    #[inline]
    pub fn put(&mut self, x: i32, y: i32, c: Rgb) {
        if x >= 0 && y >= 0 && (x as u32) < self.width && (y as u32) < self.height {
            let i = ((y as u32 * self.width + x as u32) * 3) as usize;
            self.rgb[i..i + 3].copy_from_slice(&c);
        }
    }

    #[inline]
    pub fn get(&self, x: u32, y: u32) -> Rgb {
        let i = ((y * self.width + x) * 3) as usize;
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    /// Mix `c` over the pixel with opacity `a` (0..=1).
    #[inline]
    pub fn blend(&mut self, x: i32, y: i32, c: Rgb, a: f32) {
        if x >= 0 && y >= 0 && (x as u32) < self.width && (y as u32) < self.height {
            let i = ((y as u32 * self.width + x as u32) * 3) as usize;
            for (d, &s) in self.rgb[i..i + 3].iter_mut().zip(&c) {
                *d = (*d as f32 * (1.0 - a) + s as f32 * a).round() as u8;
            }
        }
    }

    pub fn fill_rect(&mut self, x: i32, y: i32, w: i32, h: i32, c: Rgb) {
        let (x0, y0) = (x.max(0), y.max(0));
        let (x1, y1) = ((x + w).min(self.width as i32), (y + h).min(self.height as i32));
        if x1 <= x0 || y1 <= y0 {
            return;
        }
        // Fill the first row pixel by pixel, then copy it down.
        let n = (x1 - x0) as usize * 3;
        let first = ((y0 as u32 * self.width + x0 as u32) * 3) as usize;
        for px in self.rgb[first..first + n].chunks_exact_mut(3) {
            px.copy_from_slice(&c);
        }
        for yy in y0 + 1..y1 {
            let d = ((yy as u32 * self.width + x0 as u32) * 3) as usize;
            self.rgb.copy_within(first..first + n, d);
        }
    }

    /// Darken a rectangle (text backgrounds on top of images).
    pub fn shade_rect(&mut self, x: i32, y: i32, w: i32, h: i32, a: f32) {
        for yy in y.max(0)..(y + h).min(self.height as i32) {
            for xx in x.max(0)..(x + w).min(self.width as i32) {
                self.blend(xx, yy, [0, 0, 0], a);
            }
        }
    }

    /// Rectangle outline `t` pixels thick, drawn inside `(x, y, w, h)`.
    pub fn rect(&mut self, x: i32, y: i32, w: i32, h: i32, t: i32, c: Rgb) {
        let t = t.max(1).min(w.max(1)).min(h.max(1));
        self.fill_rect(x, y, w, t, c);
        self.fill_rect(x, y + h - t, w, t, c);
        self.fill_rect(x, y, t, h, c);
        self.fill_rect(x + w - t, y, t, h, c);
    }

    /// A line `t` pixels thick (square brush).
    pub fn line(&mut self, x0: f32, y0: f32, x1: f32, y1: f32, t: i32, c: Rgb) {
        let n = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as i32).max(1);
        let r = (t.max(1) - 1) / 2;
        let extra = (t.max(1) - 1) % 2;
        for k in 0..=n {
            let f = k as f32 / n as f32;
            let (x, y) = ((x0 + (x1 - x0) * f).round() as i32, (y0 + (y1 - y0) * f).round() as i32);
            self.fill_rect(x - r, y - r, 2 * r + 1 + extra, 2 * r + 1 + extra, c);
        }
    }

    pub fn disc(&mut self, cx: f32, cy: f32, r: f32, c: Rgb) {
        let r2 = r * r;
        for y in (cy - r).floor() as i32..=(cy + r).ceil() as i32 {
            for x in (cx - r).floor() as i32..=(cx + r).ceil() as i32 {
                let (dx, dy) = (x as f32 + 0.5 - cx, y as f32 + 0.5 - cy);
                if dx * dx + dy * dy <= r2 {
                    self.put(x, y, c);
                }
            }
        }
    }

    pub fn triangle(&mut self, p: [(f32, f32); 3], c: Rgb) {
        let (minx, maxx) = (p.iter().map(|q| q.0).fold(f32::INFINITY, f32::min), p.iter().map(|q| q.0).fold(f32::NEG_INFINITY, f32::max));
        let (miny, maxy) = (p.iter().map(|q| q.1).fold(f32::INFINITY, f32::min), p.iter().map(|q| q.1).fold(f32::NEG_INFINITY, f32::max));
        let edge = |a: (f32, f32), b: (f32, f32), x: f32, y: f32| (b.0 - a.0) * (y - a.1) - (b.1 - a.1) * (x - a.0);
        let area = edge(p[0], p[1], p[2].0, p[2].1);
        if area.abs() < 1e-6 {
            return;
        }
        for y in miny.floor() as i32..=maxy.ceil() as i32 {
            for x in minx.floor() as i32..=maxx.ceil() as i32 {
                let (fx, fy) = (x as f32 + 0.5, y as f32 + 0.5);
                let w = [edge(p[1], p[2], fx, fy), edge(p[2], p[0], fx, fy), edge(p[0], p[1], fx, fy)];
                if w.iter().all(|v| v * area >= 0.0) {
                    self.put(x, y, c);
                }
            }
        }
    }

    /// Copy an RGB image to `(x, y)` unscaled.
    pub fn blit(&mut self, src: &[u8], sw: u32, sh: u32, x: i32, y: i32) {
        for sy in 0..sh as i32 {
            let ty = y + sy;
            if ty < 0 || ty >= self.height as i32 {
                continue;
            }
            let x0 = x.max(0);
            let x1 = (x + sw as i32).min(self.width as i32);
            if x1 <= x0 {
                continue;
            }
            let s = ((sy as u32 * sw + (x0 - x) as u32) * 3) as usize;
            let d = ((ty as u32 * self.width + x0 as u32) * 3) as usize;
            let n = ((x1 - x0) * 3) as usize;
            self.rgb[d..d + n].copy_from_slice(&src[s..s + n]);
        }
    }

    /// Scale an RGB image (nearest neighbour) to fit inside `(x, y, w, h)`, keeping its aspect, centred.
    #[allow(clippy::too_many_arguments)]
    pub fn blit_fit(&mut self, src: &[u8], sw: u32, sh: u32, x: i32, y: i32, w: u32, h: u32) {
        if sw == 0 || sh == 0 || src.len() < (sw * sh * 3) as usize {
            return;
        }
        let s = (w as f32 / sw as f32).min(h as f32 / sh as f32);
        let (tw, th) = (((sw as f32 * s) as u32).max(1), ((sh as f32 * s) as u32).max(1));
        let (ox, oy) = (x + (w - tw.min(w)) as i32 / 2, y + (h - th.min(h)) as i32 / 2);
        for ty in 0..th {
            let sy = ((ty as f32 + 0.5) / s) as u32;
            for tx in 0..tw {
                let sx = ((tx as f32 + 0.5) / s) as u32;
                let i = ((sy.min(sh - 1) * sw + sx.min(sw - 1)) * 3) as usize;
                self.put(ox + tx as i32, oy + ty as i32, [src[i], src[i + 1], src[i + 2]]);
            }
        }
    }

    /// Draw `text` with the 8×8 font at integer `scale`; returns the width drawn. Characters outside ASCII draw as '?'.
    pub fn text(&mut self, x: i32, y: i32, text: &str, scale: u32, c: Rgb) -> u32 {
        let s = scale.max(1) as i32;
        let mut cx = x;
        for ch in text.chars() {
            let g = font8x8::BASIC_FONTS.get(ch).or_else(|| font8x8::BASIC_FONTS.get('?')).unwrap_or([0; 8]);
            for (row, bits) in g.iter().enumerate() {
                for col in 0..8 {
                    if bits & (1 << col) != 0 {
                        self.fill_rect(cx + col * s, y + row as i32 * s, s, s, c);
                    }
                }
            }
            cx += GLYPH as i32 * s;
        }
        (cx - x) as u32
    }

    /// Text on a darkened box, for labels on top of images.
    pub fn label(&mut self, x: i32, y: i32, text: &str, scale: u32, c: Rgb) {
        let s = scale.max(1) as i32;
        let w = text_width(text, scale) as i32;
        self.shade_rect(x - s, y - s, w + 2 * s, 8 * s + 2 * s, 0.6);
        self.text(x, y, text, scale, c);
    }

    pub fn to_image(&self) -> image::RgbImage {
        image::RgbImage::from_raw(self.width, self.height, self.rgb.clone()).expect("canvas size")
    }

    pub fn save_png(&self, path: &std::path::Path) -> Result<(), String> {
        self.to_image().save(path).map_err(|e| format!("{}: {e}", path.display()))
    }
}

/// Width in pixels of `text` at `scale`.
pub fn text_width(text: &str, scale: u32) -> u32 {
    text.chars().count() as u32 * GLYPH * scale.max(1)
}

/// Cut `text` into lines of at most `max_chars` characters, at spaces where possible.
pub fn wrap(text: &str, max_chars: usize) -> Vec<String> {
    let max_chars = max_chars.max(1);
    let mut lines = Vec::new();
    let mut cur = String::new();
    for word in text.split_whitespace() {
        let wlen = word.chars().count();
        if !cur.is_empty() && cur.chars().count() + 1 + wlen > max_chars {
            lines.push(std::mem::take(&mut cur));
        }
        if wlen > max_chars {
            let chars: Vec<char> = word.chars().collect();
            for chunk in chars.chunks(max_chars) {
                if !cur.is_empty() {
                    lines.push(std::mem::take(&mut cur));
                }
                cur = chunk.iter().collect();
            }
            continue;
        }
        if !cur.is_empty() {
            cur.push(' ');
        }
        cur.push_str(word);
    }
    if !cur.is_empty() {
        lines.push(cur);
    }
    lines
}

/// The turbo colour map (Google's polynomial fit), `t` in [0, 1].
pub fn turbo(t: f32) -> Rgb {
    let t = t.clamp(0.0, 1.0);
    let r = 0.135_721_38 + t * (4.615_392_6 + t * (-42.660_323 + t * (132.131_08 + t * (-152.942_4 + t * 59.286_38))));
    let g = 0.091_402_61 + t * (2.194_188_4 + t * (4.842_966_6 + t * (-14.185_033 + t * (4.277_299 + t * 2.829_566))));
    let b = 0.106_673_3 + t * (12.641_946 + t * (-60.582_047 + t * (110.362_77 + t * (-89.903_11 + t * 27.348_25))));
    [(r.clamp(0.0, 1.0) * 255.0).round() as u8, (g.clamp(0.0, 1.0) * 255.0).round() as u8, (b.clamp(0.0, 1.0) * 255.0).round() as u8]
}

/// 256 entries of [`turbo`].
pub fn turbo_lut() -> [Rgb; 256] {
    let mut lut = [[0u8; 3]; 256];
    for (i, c) in lut.iter_mut().enumerate() {
        *c = turbo(i as f32 / 255.0);
    }
    lut
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_draws_glyph_pixels_and_reports_width() {
        let mut c = Canvas::new(64, 16, [0, 0, 0]);
        let w = c.text(0, 0, "Hi", 1, [255, 255, 255]);
        assert_eq!(w, 16);
        let lit = c.rgb.chunks(3).filter(|p| p[0] == 255).count();
        assert!(lit > 10, "glyphs draw pixels ({lit})");
        assert!((16..64).all(|x| (0..16).all(|y| c.get(x, y) == [0, 0, 0])), "nothing right of the text");
        assert_eq!(text_width("abc", 2), 48);
    }

    #[test]
    fn wrap_breaks_at_spaces_and_splits_long_words() {
        assert_eq!(wrap("the red chair by the window", 10), vec!["the red", "chair by", "the window"]);
        assert_eq!(wrap("abcdefghijkl", 5), vec!["abcde", "fghij", "kl"]);
    }

    #[test]
    fn blit_fit_keeps_aspect_and_turbo_spans_blue_to_red() {
        let src = vec![200u8; 4 * 2 * 3];
        let mut c = Canvas::new(40, 40, [0, 0, 0]);
        c.blit_fit(&src, 4, 2, 0, 0, 40, 40);
        // 4×2 scaled ×10 → 40×20, centred vertically at y 10..30.
        assert_eq!(c.get(20, 5), [0, 0, 0]);
        assert_eq!(c.get(20, 15), [200, 200, 200]);
        let (lo, hi) = (turbo(0.15), turbo(0.9));
        assert!(lo[2] > lo[0] && hi[0] > hi[2], "{lo:?} {hi:?}");
    }
}
