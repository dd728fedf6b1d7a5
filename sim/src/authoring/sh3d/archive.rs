//! Where a home and its models come from: a `.sh3d` zip, a plain `Home.xml`, or an entry inside a jar.
//!
//! Input syntax (see [`HomeSource::parse`]):
//! - `PATH.sh3d`: a Sweet Home 3D file (zip); `Home.xml` inside, model paths are entries of the zip.
//! - `PATH.xml`: a plain Home.xml; model paths resolve against its folder, then inside the Sweet Home 3D jar.
//! - `jar:JAR!/ENTRY`: ENTRY (a Home.xml or a .sh3d) inside the zip/jar JAR; models resolve against JAR's entries.
//! - `example:NAME`: shorthand for `jar:<sh3d jar>!/com/eteks/sweethome3d/io/resources/examples/NAME.xml`.

use std::cell::RefCell;
use std::io::{Cursor, Read};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::SystemTime;

/// Debian's `sweethome3d` package installs its jar here.
pub const DEFAULT_SH3D_JAR: &str = "/usr/share/sweethome3d/sweethome3d.jar";
/// Folder of the example homes inside the jar.
pub const EXAMPLES_DIR: &str = "com/eteks/sweethome3d/io/resources/examples";

/// A parsed `INPUT` argument.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum HomeSource {
    Sh3d(PathBuf),
    Xml(PathBuf),
    Jar { jar: PathBuf, entry: String },
}

impl HomeSource {
    /// Parse `INPUT` (see the module docs). `sh3d_jar` is used for `example:NAME`.
    pub fn parse(spec: &str, sh3d_jar: &Path) -> Result<HomeSource, String> {
        if let Some(name) = spec.strip_prefix("example:") {
            let name = name.trim_end_matches(".xml");
            if name.is_empty() || name.contains('/') {
                return Err(format!("'{spec}': expected example:NAME, e.g. example:Studio"));
            }
            return Ok(HomeSource::Jar { jar: sh3d_jar.to_path_buf(), entry: format!("{EXAMPLES_DIR}/{name}.xml") });
        }
        if let Some(rest) = spec.strip_prefix("jar:") {
            let rest = rest.strip_prefix("file:").unwrap_or(rest);
            let (jar, entry) = rest
                .split_once("!/")
                .ok_or_else(|| format!("'{spec}': expected jar:PATH_TO_JAR!/ENTRY (e.g. jar:{DEFAULT_SH3D_JAR}!/{EXAMPLES_DIR}/Studio.xml)"))?;
            if entry.is_empty() {
                return Err(format!("'{spec}': empty entry after '!/'"));
            }
            return Ok(HomeSource::Jar { jar: PathBuf::from(jar), entry: entry.to_string() });
        }
        let p = PathBuf::from(spec);
        let ext = p.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()).unwrap_or_default();
        match ext.as_str() {
            "sh3d" | "zip" => Ok(HomeSource::Sh3d(p)),
            "xml" => Ok(HomeSource::Xml(p)),
            _ => {
                // Sniff: zips start with "PK".
                let mut head = [0u8; 2];
                let is_zip = std::fs::File::open(&p).and_then(|mut f| f.read_exact(&mut head)).is_ok() && &head == b"PK";
                Ok(if is_zip { HomeSource::Sh3d(p) } else { HomeSource::Xml(p) })
            }
        }
    }

    /// A short name for the home: the file stem (`Studio`, `MyHome`).
    pub fn stem(&self) -> String {
        let s = match self {
            HomeSource::Sh3d(p) | HomeSource::Xml(p) => p.file_name().and_then(|f| f.to_str()).unwrap_or("home").to_string(),
            HomeSource::Jar { entry, .. } => entry.rsplit('/').next().unwrap_or("home").to_string(),
        };
        let s = s.rsplit_once('.').map(|(a, _)| a.to_string()).unwrap_or(s);
        if s.eq_ignore_ascii_case("home") {
            // Home.xml in a folder: use the folder name.
            if let HomeSource::Xml(p) = self {
                if let Some(d) = p.parent().and_then(|d| d.file_name()).and_then(|f| f.to_str()) {
                    return d.to_string();
                }
            }
        }
        s
    }

    /// The canonical spelling, for provenance records.
    pub fn describe(&self) -> String {
        match self {
            HomeSource::Sh3d(p) | HomeSource::Xml(p) => p.display().to_string(),
            HomeSource::Jar { jar, entry } => format!("jar:{}!/{}", jar.display(), entry),
        }
    }
}

type Zip = zip::ZipArchive<Cursor<Arc<[u8]>>>;

/// Most bytes read from one archive entry (Home.xml, a model, a texture) after decompression.
pub const MAX_ENTRY_BYTES: u64 = api::fsutil::MAX_TEXT_BYTES;

/// Files of one container: an in-memory zip, or a folder.
enum Container {
    Zip { label: String, zip: RefCell<Zip> },
    Dir(PathBuf),
}

/// Jars opened by this process, by path, length and modification time: Sweet Home 3D's own jar (17 MB, about
/// 2,000 entries) is read by every import, and a process that imports many homes (a catalog, the tests, the
/// fuzzer) reads and indexes it once. A clone of a cached archive shares its bytes and index.
static JARS: Mutex<Vec<(PathBuf, u64, Option<SystemTime>, Zip)>> = Mutex::new(Vec::new());
const JARS_KEPT: usize = 4;

impl Container {
    fn open_zip(label: String, bytes: Vec<u8>) -> Result<Container, String> {
        let zip = zip::ZipArchive::new(Cursor::new(Arc::<[u8]>::from(bytes))).map_err(|e| format!("not a readable zip: {e}"))?;
        Ok(Container::Zip { label, zip: RefCell::new(zip) })
    }

    /// A jar, from the process's cache when the file has not changed since it was read.
    fn open_jar(p: &Path) -> Result<Container, String> {
        let meta = std::fs::metadata(p).map_err(|e| format!("{}: cannot read: {e}", p.display()))?;
        let (len, mtime) = (meta.len(), meta.modified().ok());
        let label = p.display().to_string();
        let mut jars = JARS.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((.., z)) = jars.iter().find(|(q, l, m, _)| q == p && *l == len && *m == mtime) {
            return Ok(Container::Zip { label, zip: RefCell::new(z.clone()) });
        }
        let zip: Zip = zip::ZipArchive::new(Cursor::new(Arc::<[u8]>::from(read_file(p)?))).map_err(|e| format!("{}: not a readable zip: {e}", p.display()))?;
        jars.retain(|(q, ..)| q != p);
        if jars.len() >= JARS_KEPT {
            jars.remove(0);
        }
        jars.push((p.to_path_buf(), len, mtime, zip.clone()));
        Ok(Container::Zip { label, zip: RefCell::new(zip) })
    }
    fn read(&self, name: &str) -> Option<Vec<u8>> {
        match self {
            Container::Zip { zip, .. } => {
                let mut z = zip.borrow_mut();
                let f = z.by_name(name).ok()?;
                // The declared size is the archive's word, not a fact: it sizes the first allocation only up to
                // 1 MiB, and the read stops past the cap (a header claiming 2 GB once aborted the process).
                let mut buf = Vec::with_capacity(f.size().min(1 << 20) as usize);
                f.take(MAX_ENTRY_BYTES + 1).read_to_end(&mut buf).ok()?;
                if buf.len() as u64 > MAX_ENTRY_BYTES {
                    log::warn!("{}: entry '{name}' is over {MAX_ENTRY_BYTES} bytes; not read", self.label());
                    return None;
                }
                Some(buf)
            }
            Container::Dir(d) => {
                // `name` is normalised (relative, no `..`): it stays inside the folder.
                api::fsutil::read_capped(&d.join(name), api::fsutil::MAX_TEXT_BYTES).ok()
            }
        }
    }
    fn label(&self) -> String {
        match self {
            Container::Zip { label, .. } => label.clone(),
            Container::Dir(d) => d.display().to_string(),
        }
    }
}

/// An opened home: its Home.xml text and the containers its models are looked up in.
pub struct Archive {
    /// Where Home.xml came from, for error messages (`Studio.xml`, `home.sh3d!/Home.xml`).
    pub home_label: String,
    pub home_xml: String,
    containers: Vec<Container>,
}

fn read_file(p: &Path) -> Result<Vec<u8>, String> {
    api::fsutil::read_capped(p, api::fsutil::MAX_ASSET_BYTES).map_err(|e| format!("{}: {e}", p.display()))
}

impl Archive {
    /// Open `src`. `sh3d_jar` (when it exists) is searched last for classpath models such as
    /// `com/eteks/sweethome3d/io/resources/chair.obj` and for Sweet Home 3D's default OBJ materials.
    pub fn open(src: &HomeSource, sh3d_jar: &Path) -> Result<Archive, String> {
        let mut containers = Vec::new();
        let (home_label, home_xml) = match src {
            HomeSource::Sh3d(p) => {
                let c = Container::open_zip(p.display().to_string(), read_file(p)?).map_err(|e| format!("{}: {e}", p.display()))?;
                // The caller names the file.
                let xml = c.read("Home.xml").ok_or_else(|| {
                    "no readable Home.xml inside (files saved by Sweet Home 3D before 5.3 only hold a Java-serialised Home; re-save with a newer version)"
                        .to_string()
                })?;
                containers.push(c);
                (format!("{}!/Home.xml", p.display()), xml)
            }
            HomeSource::Xml(p) => {
                let xml = read_file(p)?;
                containers.push(Container::Dir(p.parent().map(Path::to_path_buf).unwrap_or_default()));
                (p.display().to_string(), xml)
            }
            HomeSource::Jar { jar, entry } => {
                let c = Container::open_jar(jar)?;
                let bytes = c.read(entry).ok_or_else(|| format!("{}: no entry '{entry}'", jar.display()))?;
                let label = format!("jar:{}!/{entry}", jar.display());
                if bytes.starts_with(b"PK") {
                    // A .sh3d inside the jar.
                    let inner = Container::open_zip(label.clone(), bytes).map_err(|e| format!("{label}: {e}"))?;
                    let xml = inner.read("Home.xml").ok_or_else(|| format!("{label}: no Home.xml inside"))?;
                    containers.push(inner);
                    containers.push(c);
                    (format!("{label}!/Home.xml"), xml)
                } else {
                    containers.push(c);
                    (label, bytes)
                }
            }
        };
        if sh3d_jar.is_file() && !matches!(src, HomeSource::Jar { jar, .. } if jar == sh3d_jar) {
            containers.push(Container::open_jar(sh3d_jar)?);
        }
        // The caller names the source; the label is added only where it says more (a Home.xml inside it).
        let home_xml = String::from_utf8(home_xml).map_err(|_| {
            if home_label == src.describe() {
                "not UTF-8 text".to_string()
            } else {
                format!("{home_label}: not UTF-8 text")
            }
        })?;
        Ok(Archive { home_label, home_xml, containers })
    }

    /// Read a model, texture or material file named as the home names it. Returns the bytes and where they came from.
    pub fn read(&self, name: &str) -> Result<(Vec<u8>, String), String> {
        let clean = normalize_name(name)?;
        for c in &self.containers {
            if let Some(b) = c.read(&clean) {
                return Ok((b, format!("{}!/{clean}", c.label())));
            }
        }
        let searched: Vec<String> = self.containers.iter().map(Container::label).collect();
        Err(format!("'{name}' not found (searched {})", searched.join(", ")))
    }

    /// Whether the Sweet Home 3D jar (or another jar holding its classes) is among the containers.
    pub fn read_class(&self, entry: &str) -> Option<Vec<u8>> {
        self.containers.iter().find_map(|c| c.read(entry))
    }
}

/// Strip URL forms Sweet Home 3D writes (`jar:file:/x.jar!/a/b.obj`, leading `/`) to an entry name.
fn normalize_name(name: &str) -> Result<String, String> {
    let n = name.trim();
    if n.starts_with("http://") || n.starts_with("https://") {
        return Err(format!("'{n}': remote models are not supported"));
    }
    let n = match n.rsplit_once("!/") {
        Some((_, entry)) => entry,
        None => n,
    };
    let n = n.strip_prefix("file:").unwrap_or(n);
    // Catalogs and Sweet Home 3D write entry names with a leading `/` (`/blendswap-cc-0/bed1/bed1.obj`): an
    // entry of the home's archive or folder, never a path from the file-system root.
    let n = n.trim_start_matches('/');
    if n.is_empty() {
        return Err("empty file name".into());
    }
    if n.split(['/', '\\']).any(|c| c == "..") || n.contains(':') {
        return Err(format!("'{name}': model and texture paths must stay inside the home (no '..' or drive letters)"));
    }
    Ok(n.to_string())
}

/// `dir/of/model.obj` + `tex.png` → `dir/of/tex.png` (for mtllib and map_Kd references).
pub fn sibling(model: &str, rel: &str) -> String {
    let rel = rel.replace('\\', "/");
    let model = normalize_name(model).unwrap_or_else(|_| model.to_string());
    match model.rsplit_once('/') {
        Some((dir, _)) => format!("{dir}/{rel}"),
        None => rel,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_input_specs() {
        let jar = Path::new("/j.jar");
        assert_eq!(HomeSource::parse("example:Studio", jar).unwrap(), HomeSource::Jar { jar: jar.into(), entry: format!("{EXAMPLES_DIR}/Studio.xml") });
        assert_eq!(HomeSource::parse("jar:/a/b.jar!/x/Home.xml", jar).unwrap(), HomeSource::Jar { jar: "/a/b.jar".into(), entry: "x/Home.xml".into() });
        assert_eq!(HomeSource::parse("h.sh3d", jar).unwrap(), HomeSource::Sh3d("h.sh3d".into()));
        assert_eq!(HomeSource::parse("d/Home.xml", jar).unwrap(), HomeSource::Xml("d/Home.xml".into()));
        assert_eq!(HomeSource::parse("d/Home.xml", jar).unwrap().stem(), "d");
        assert_eq!(HomeSource::parse("example:Studio", jar).unwrap().stem(), "Studio");
        assert!(HomeSource::parse("jar:/a/b.jar", jar).is_err());
        assert_eq!(sibling("com/x/chair.obj", "chair.mtl"), "com/x/chair.mtl");
        assert_eq!(sibling("jar:file:/a.jar!/com/x/chair.obj", "t.png"), "com/x/t.png");
        assert_eq!(sibling("0", "t.png"), "t.png");
    }
}
