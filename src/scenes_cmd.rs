//! `mcnav scenes import-sh3d` and `mcnav scenes validate`: printing around `sim::authoring::sh3d` and `bench::validate`.

use anyhow::{bail, Context, Result};
use bench::validate;
use sim::authoring::sh3d;
use sim::render::{Backend, RenderContext};
use std::path::{Path, PathBuf};

/// Import a Sweet Home 3D home into `out/NAME.{glb,semantic.json,sh3d.json}`. Nothing is written on error.
pub fn import_sh3d(input: &str, out: &Path, name: Option<&str>, sh3d_jar: &Path, closed_doors: bool, level: Option<String>, force: bool) -> Result<()> {
    let opts = sh3d::ImportOptions { sh3d_jar: sh3d_jar.to_path_buf(), open_doors: !closed_doors, level, ..Default::default() };
    let imported = sh3d::import(input, &opts)?;
    let name = match name {
        Some(n) => n.to_string(),
        None => out
            .file_name()
            .and_then(|f| f.to_str())
            .filter(|f| !f.is_empty() && *f != "." && *f != "..")
            .map(str::to_string)
            .unwrap_or_else(|| imported.scene.name.clone()),
    };
    for w in &imported.record.warnings {
        eprintln!("warning: {w}");
    }
    let existing = out.join(format!("{name}.glb"));
    if existing.exists() && !force {
        bail!("{} already exists: pass --force to replace the scene (its semantics and import record too)", existing.display());
    }
    let glb = sh3d::write(&imported, out, &name)?;
    let s = &imported.scene;
    println!(
        "wrote {} ({} triangles, {} instances, {} rooms, {} stored cameras; geometry {})",
        glb.display(),
        s.triangle_count(),
        s.semantics.instances.len(),
        imported.record.rooms.len(),
        imported.record.cameras.len(),
        imported.record.geometry_hash
    );
    for (cat, n) in s.semantics.counts_by_category() {
        println!("  {cat}: {n}");
    }
    Ok(())
}

/// Longest side of a variant's textures (pixels).
pub const VARIANT_TEXTURE_PX: u32 = 256;

/// Variants FIRST … FIRST + COUNT − 1 of an example home into `out/HOME_vK/` (see `sh3d::variants`).
#[allow(clippy::too_many_arguments)]
pub fn variants(home: &str, first: u32, count: u32, seed: u64, out: &Path, catalogs: &[PathBuf], sh3d_jar: &Path, force: bool) -> Result<()> {
    let catalogs: Vec<PathBuf> = if catalogs.is_empty() { sh3d::variants::DEBIAN_CATALOGS.iter().map(PathBuf::from).collect() } else { catalogs.to_vec() };
    for c in &catalogs {
        if !c.is_file() {
            bail!("catalog {} not found (install Debian's sweethome3d-furniture, or name catalogs with --catalog)", c.display());
        }
    }
    let src = sh3d::HomeSource::parse(&format!("example:{home}"), sh3d_jar).map_err(|e| anyhow::anyhow!(e))?;
    let xml = sh3d::archive::Archive::open(&src, sh3d_jar).map_err(|e| anyhow::anyhow!("example:{home}: {e}"))?.home_xml;
    let models = sh3d::variants::read_catalogs(&catalogs).map_err(|e| anyhow::anyhow!(e))?;
    for k in first..first + count {
        let name = format!("{home}_v{k}");
        let dir = out.join(&name);
        if dir.join(format!("{name}.glb")).exists() && !force {
            bail!("{} already exists: pass --force to replace it", dir.join(format!("{name}.glb")).display());
        }
        let work = tempfile::tempdir().context("a temporary folder for the variant's Home.xml and models")?;
        let rec = sh3d::variants::make_variant(home, &xml, &catalogs, &models, k, seed, work.path()).map_err(|e| anyhow::anyhow!(e))?;
        // Catalog textures are photos up to 2048 px; 256 px keeps a variant small and looks the same at 640×480.
        let opts = sh3d::ImportOptions { sh3d_jar: sh3d_jar.to_path_buf(), max_texture_px: Some(VARIANT_TEXTURE_PX), ..Default::default() };
        let mut imported = sh3d::import(work.path().join("Home.xml").to_str().unwrap_or_default(), &opts)?;
        // The record names the recipe, not the temporary folder.
        imported.record.source = format!("variant {k} of example:{home}, seed {seed} (mcnav scenes variants {home} --first {k} --seed {seed})");
        for w in &imported.record.warnings {
            eprintln!("warning: {name}: {w}");
        }
        let glb = sh3d::write(&imported, &dir, &name)?;
        let path = dir.join(format!("{name}.variant.json"));
        std::fs::write(&path, serde_json::to_string_pretty(&rec)?).with_context(|| path.display().to_string())?;
        println!(
            "wrote {} ({} triangles, {} instances; {} pieces refurnished: {})",
            glb.display(),
            imported.scene.triangle_count(),
            imported.scene.semantics.instances.len(),
            rec.replaced.len(),
            rec.models.iter().map(|(c, m)| format!("{c} = {m}")).collect::<Vec<_>>().join(", ")
        );
    }
    Ok(())
}

/// Validate every scene under `dir`; errors (non-zero exit) when any fails, after reporting each.
pub fn validate_dir(dir: &Path, backend: Backend, cache: Option<PathBuf>) -> Result<()> {
    let scenes = validate::find_scenes(dir);
    if scenes.is_empty() {
        bail!("{}: no scene files (.glb, .gltf, .obj) found", dir.display());
    }
    let ctx = RenderContext::new(backend).context("cannot start the renderer")?;
    let settings = sim::nav::NavMeshSettings::default();
    let mut failed = Vec::new();
    for p in &scenes {
        let r = validate::validate_scene(p, &ctx, &settings, cache.as_deref());
        let status = if r.ok() { "ok" } else { "FAIL" };
        println!(
            "{}: {status} ({} triangles, {} instances; navigable {:.1} m², main island {:.1} m², {} islands)",
            p.display(),
            r.triangles,
            r.instances,
            r.navigable_m2,
            r.main_island_m2,
            r.islands
        );
        for (cat, names) in &r.objectnav {
            println!("  objectnav {cat} ({}): {}", names.len(), names.join(" "));
        }
        // Per level in a multi-level home (levels in the order their rooms come).
        let mut levels: Vec<Option<String>> = Vec::new();
        for x in &r.rooms {
            if !levels.contains(&x.level) {
                levels.push(x.level.clone());
            }
        }
        for level in &levels {
            let rooms: Vec<_> = r.rooms.iter().filter(|x| &x.level == level).collect();
            let reach = rooms.iter().filter(|x| x.on_main_island).count();
            let off: Vec<String> = rooms.iter().filter(|x| !x.on_main_island).map(|x| format!("'{}'", x.name)).collect();
            let label = match level {
                Some(l) => format!("level '{l}' rooms"),
                None => "rooms".to_string(),
            };
            if off.is_empty() {
                println!("  {label}: {reach}/{} on the main island", rooms.len());
            } else {
                println!("  {label}: {reach}/{} on the main island; not reachable: {}", rooms.len(), off.join(", "));
            }
        }
        for w in &r.warnings {
            println!("  warning: {w}");
        }
        for why in &r.reasons {
            println!("  reason: {why}");
        }
        if !r.ok() {
            failed.push(format!("{}: {}", p.display(), r.reasons.join("; ")));
        }
    }
    if !failed.is_empty() {
        bail!("{} of {} scenes failed:\n  {}", failed.len(), scenes.len(), failed.join("\n  "));
    }
    println!("{} scenes ok", scenes.len());
    Ok(())
}
