//! Small helpers for the CLI: argument parsing and image output.

use anyhow::{Context, Result};
use glam::Vec3;
use sim::sensor::Frame;
use std::path::{Path, PathBuf};

/// `X,Y,Z` → Vec3.
pub fn parse_vec3(s: &str) -> Result<Vec3, String> {
    let v: Vec<f32> = s.split(',').map(|p| p.trim().parse::<f32>().map_err(|_| format!("'{p}' is not a number (expected X,Y,Z)"))).collect::<Result<_, _>>()?;
    match v.as_slice() {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok(Vec3::new(*x, *y, *z)),
        _ => Err(format!("expected three finite numbers X,Y,Z, got '{s}'")),
    }
}

/// A finite number (`nan`, `inf` are refused: they would render nothing and exit 0).
pub fn finite_f32(s: &str) -> Result<f32, String> {
    match s.trim().parse::<f32>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err(format!("'{s}' is not a finite number")),
        Err(_) => Err(format!("'{s}' is not a number")),
    }
}

/// Cache directory for baked navmeshes: `$MCNAV_CACHE` or `$XDG_CACHE_HOME/mcnav` or `~/.cache/mcnav`.
pub fn navmesh_cache_dir() -> Option<PathBuf> {
    let base = std::env::var_os("MCNAV_CACHE").map(PathBuf::from).or_else(|| {
        std::env::var_os("XDG_CACHE_HOME")
            .map(|x| PathBuf::from(x).join("mcnav"))
            .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache/mcnav")))
    })?;
    Some(base.join("navmesh"))
}

/// `rgb.png` (8-bit RGB), `depth.png` (16-bit millimetres, 0 = no hit), `semantic.png` (16-bit instance ids).
pub fn write_frame_pngs(f: &Frame, dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let rgb = image::RgbImage::from_raw(f.width, f.height, f.rgb.clone()).context("rgb buffer size")?;
    let at = |n: &str| dir.join(n);
    rgb.save(at("rgb.png")).with_context(|| format!("cannot write {}", at("rgb.png").display()))?;
    let depth: Vec<u16> = f.depth.iter().map(|d| (d * 1000.0).round().clamp(0.0, 65535.0) as u16).collect();
    image::ImageBuffer::<image::Luma<u16>, _>::from_raw(f.width, f.height, depth)
        .context("depth size")?
        .save(at("depth.png"))
        .with_context(|| format!("cannot write {}", at("depth.png").display()))?;
    let ids: Vec<u16> = f.instance.iter().map(|&i| i.min(65535) as u16).collect();
    image::ImageBuffer::<image::Luma<u16>, _>::from_raw(f.width, f.height, ids)
        .context("semantic size")?
        .save(at("semantic.png"))
        .with_context(|| format!("cannot write {}", at("semantic.png").display()))?;
    Ok(())
}
