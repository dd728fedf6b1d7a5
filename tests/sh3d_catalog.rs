//! Sweet Home 3D homes furnished from Debian's `sweethome3d-furniture` catalogs (issue 21), written by the test
//! from the installed package's files: catalog spellings of model paths, models naming textures that were never
//! shipped, textured pieces' colours, stored cameras on an elevated level, and paths that leave the home.

use sim::authoring::sh3d;
use std::io::Read;
use std::path::Path;

const CATALOG: &str = "/usr/share/sweethome3d/furniture/BlendSwap-CC-0.sh3f";

fn opts() -> sh3d::ImportOptions {
    sh3d::ImportOptions { sh3d_jar: sh3d::DEFAULT_SH3D_JAR.into(), ..Default::default() }
}

/// Copy every catalog entry under `folder/` into `home` (keeping the catalog's paths), as a user who unpacked the
/// catalog beside their Home.xml would have it.
fn unpack(home: &Path, folder: &str) {
    let f = std::fs::File::open(CATALOG).unwrap_or_else(|e| panic!("{CATALOG}: {e} (install Debian's sweethome3d-furniture; .ci/run does)"));
    let mut z = zip::ZipArchive::new(f).unwrap();
    let names: Vec<String> = z.file_names().filter(|n| n.starts_with(&format!("{folder}/")) && !n.ends_with('/')).map(String::from).collect();
    assert!(!names.is_empty(), "{folder} in {CATALOG}");
    for n in names {
        let mut bytes = Vec::new();
        z.by_name(&n).unwrap().read_to_end(&mut bytes).unwrap();
        let p = home.join(&n);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, bytes).unwrap();
    }
}

fn piece(name: &str, model: &str, x: f32, y: f32) -> String {
    format!("<pieceOfFurniture level='l0' name='{name}' model='{model}' x='{x}' y='{y}' width='60' depth='60' height='90'/>\n")
}

/// One elevated level (a flat on the second floor) with a room, a stored camera and the given pieces.
fn home_xml(pieces: &str) -> String {
    format!(
        "<?xml version='1.0'?>\n<home version='6400' wallHeight='250.0'>\n\
         <level id='l0' name='Second floor' elevation='262' floorThickness='12' height='250'/>\n\
         <observerCamera attribute='storedCamera' name='Corner' x='50' y='50' z='396' yaw='5.5' pitch='0.2' fieldOfView='1.05'/>\n\
         <room level='l0' name='Living room'><point x='0' y='0'/><point x='500' y='0'/><point x='500' y='400'/><point x='0' y='400'/></room>\n\
         {pieces}</home>\n"
    )
}

#[test]
fn catalog_furniture_imports_with_its_spelling_missing_textures_and_texture_colours() {
    let dir = tempfile::tempdir().unwrap();
    let home = dir.path();
    for m in ["blendswap-cc-0/bed1", "blendswap-cc-0/antiqueChair", "blendswap-cc-0/oakChair"] {
        unpack(home, m);
    }
    // The catalogs' own spelling, with a leading `/` (item 4); bed1's material names a texture the catalog does
    // not ship, `C:/Documents and Settings/…/WoodFine0031_10_S.jpg` (item 1).
    let pieces = piece("Bed", "/blendswap-cc-0/bed1/bed1.obj", 150.0, 150.0)
        + &piece("Chair", "/blendswap-cc-0/antiqueChair/antiqueChair.obj", 350.0, 100.0)
        + &piece("Oak chair", "/blendswap-cc-0/oakChair/oakChair.obj", 350.0, 300.0);
    let xml = home.join("Home.xml");
    std::fs::write(&xml, home_xml(&pieces)).unwrap();
    let imp = sh3d::import(xml.to_str().unwrap(), &opts()).unwrap_or_else(|e| panic!("{e}"));
    let inst = |raw: &str| imp.scene.semantics.instances.iter().find(|i| i.raw_category == raw).unwrap_or_else(|| panic!("{raw}"));
    let warned: Vec<&String> = imp.record.warnings.iter().filter(|w| w.contains("bed1") && w.contains("WoodFine0031_10_S.jpg")).collect();
    assert_eq!(warned.len(), 1, "one warning names the model and its missing texture: {:?}", imp.record.warnings);
    assert_eq!(inst("Bed").category, "bed");
    // bed1's materials are untextured greens and creams besides the missing wood: its colour comes from them.
    assert_ne!(inst("Bed").attributes["color"], "white");
    // Textured pieces take their colour from the texels their faces show (item 3): cherry and oak are browns.
    for raw in ["Chair", "Oak chair"] {
        let c = &inst(raw).attributes["color"];
        assert!(["brown", "dark brown", "dark red", "orange", "beige"].contains(&c.as_str()), "{raw}: colour '{c}' from its wood texture");
    }
    // A stored camera's z is already absolute: 3.96 m, not the level's 2.62 m added again (item 2).
    let cam = &imp.record.cameras[0];
    assert!((cam.position[1] - 3.96).abs() < 1e-4, "camera height {} m", cam.position[1]);
    // The pieces stand on the level's floor.
    let bed = inst("Bed");
    assert!((bed.aabb.min.y - 2.62).abs() < 0.02, "bed on the second floor: {:?}", bed.aabb);
}

#[test]
fn model_paths_must_stay_inside_the_home() {
    let dir = tempfile::tempdir().unwrap();
    let home = dir.path().join("home");
    unpack(&home, "blendswap-cc-0/oakChair");
    // The same model one folder up: reachable only by leaving the home.
    unpack(dir.path(), "blendswap-cc-0/oakChair");
    for model in ["../blendswap-cc-0/oakChair/oakChair.obj", "blendswap-cc-0/../../blendswap-cc-0/oakChair/oakChair.obj"] {
        let xml = home.join("Home.xml");
        std::fs::write(&xml, home_xml(&piece("Oak chair", model, 100.0, 100.0))).unwrap();
        let e = sh3d::import(xml.to_str().unwrap(), &opts()).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("must stay inside the home") && e.contains("Oak chair"), "{model}: {e}");
    }
    // An absolute path is an entry of the home, not a file of the machine: `/tmp/x/…` is looked up as `tmp/x/…`.
    let abs = dir.path().join("blendswap-cc-0/oakChair/oakChair.obj");
    let xml = home.join("Home.xml");
    std::fs::write(&xml, home_xml(&piece("Oak chair", abs.to_str().unwrap(), 100.0, 100.0))).unwrap();
    let e = sh3d::import(xml.to_str().unwrap(), &opts()).err().map(|e| e.to_string()).unwrap_or_default();
    assert!(e.contains("not found"), "{e}");
}
