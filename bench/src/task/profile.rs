//! Evaluation profiles: one validated TOML document holding the task limits, measures, sensor, body, oracle
//! switch and the agent's own settings. Bundled profiles live in `bench/profiles/`; any key can be overridden with
//! `key.path=value` (the value in TOML syntax).

use super::MeasureConfig;
use api::TaskKind;
use serde::{Deserialize, Serialize};
use sim::body::BodySpec;
use sim::sensor::SensorSpec;

/// The bundled profiles: (name, TOML text).
pub const BUNDLED: &[(&str, &str)] = &[
    ("objectnav-hm3d", include_str!("../../profiles/objectnav-hm3d.toml")),
    ("mcnav-on", include_str!("../../profiles/mcnav-on.toml")),
    ("mcnav-iin", include_str!("../../profiles/mcnav-iin.toml")),
    ("mcnav-tn", include_str!("../../profiles/mcnav-tn.toml")),
    ("unigoal-iin", include_str!("../../profiles/unigoal-iin.toml")),
];

/// Ground-truth switches, one per component that may receive it. Each is written into the saved config, and a
/// run with any of them on is labelled an upper bound in its summary.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OracleConfig {
    /// The agent's oracle detector may receive each observation's [`api::OracleView`] (instance ids and the
    /// visible instances' attributes).
    pub perception: bool,
    /// The agent's oracle VLM may receive the oracle view of each image it is shown.
    pub vlm: bool,
    /// The harness's privileged geodesic follower (`--agent shortest-path`) may run.
    pub follower: bool,
}

impl OracleConfig {
    /// Whether any ground truth reaches the run's agent (its figures are then an upper bound).
    pub fn any(&self) -> bool {
        self.perception || self.vlm || self.follower
    }
    /// The components granted ground truth, for the run's record.
    pub fn granted(&self) -> Vec<&'static str> {
        let mut v = Vec::new();
        if self.perception {
            v.push("perception");
        }
        if self.vlm {
            v.push("vlm");
        }
        if self.follower {
            v.push("follower");
        }
        v
    }
    /// `Ok` when every need an agent declares is granted; otherwise the key to set.
    pub fn grant(&self, needs: &api::OracleNeeds) -> Result<(), String> {
        if needs.perception && !self.perception {
            return Err("the agent's oracle detector needs ground truth: add --set oracle.perception=true (or use a real detector, --set agent.perception.kind=nanodet)".into());
        }
        if needs.vlm && !self.vlm {
            return Err("the agent's oracle VLM needs ground truth: add --set oracle.vlm=true (or serve a real VLM, --vlm openai --vlm-url …)".into());
        }
        Ok(())
    }
}

/// A validated profile.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Profile {
    #[serde(default)]
    pub description: String,
    /// The task this profile evaluates; a dataset of another task is refused.
    pub task: TaskKind,
    /// `environment.max_episode_steps`.
    pub max_episode_steps: u32,
    /// `environment.max_episode_seconds`: an optional wall-clock limit per episode (UniGoal uses 1000 s). An
    /// episode that runs past it ends as habitat ends it (the measures are scored where the agent stands) with
    /// outcome `time_limit`. Wall-clock limits make records depend on the machine, so none is set by default.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_episode_seconds: Option<f64>,
    pub measures: MeasureConfig,
    #[serde(default)]
    pub sensor: SensorSpec,
    #[serde(default)]
    pub body: BodySpec,
    /// The Detour navmesh: `source = "rebuild"` (bake for the body, habitat-lab ≥ 0.2.5) or `"file"` (the
    /// scene's `.navmesh`, as habitat-lab ≤ 0.2.3 and UniGoal), and habitat-sim's bake settings.
    #[serde(default)]
    pub navmesh: sim::nav::NavmeshConfig,
    #[serde(default)]
    pub oracle: OracleConfig,
    /// The agent's settings, passed through to it (validated by the agent).
    #[serde(default)]
    pub agent: toml::Table,
}

impl Profile {
    /// A bundled profile by name, or a TOML file by path; then `overrides` (`key.path=value`) in order.
    pub fn resolve(name_or_path: &str, overrides: &[String]) -> Result<Profile, String> {
        let (text, origin) = match BUNDLED.iter().find(|(n, _)| *n == name_or_path) {
            Some((_, t)) => (t.to_string(), format!("profile '{name_or_path}'")),
            None => {
                let p = std::path::Path::new(name_or_path);
                if !p.is_file() {
                    let names: Vec<&str> = BUNDLED.iter().map(|(n, _)| *n).collect();
                    return Err(format!("unknown profile '{name_or_path}': not a bundled profile ({}) nor a file", names.join(", ")));
                }
                (api::fsutil::read_text_capped(p, api::fsutil::MAX_TEXT_BYTES).map_err(|e| format!("{name_or_path}: {e}"))?, name_or_path.to_string())
            }
        };
        let mut table: toml::Table = toml::from_str(&text).map_err(|e| format!("{origin}: {e}"))?;
        for o in overrides {
            apply_override(&mut table, o)?;
        }
        if let Some(key) = non_finite_key(&toml::Value::Table(table.clone()), "") {
            return Err(format!("{origin}: {key} is not a finite number (nan and inf are refused)"));
        }
        let p: Profile = toml::Value::Table(table).try_into().map_err(|e: toml::de::Error| format!("{origin}: {}", e.message()))?;
        p.validate().map_err(|e| format!("{origin}: {e}"))?;
        Ok(p)
    }

    pub fn validate(&self) -> Result<(), String> {
        self.sensor.validate().map_err(|e| format!("sensor: {e}"))?;
        self.body.validate().map_err(|e| format!("body: {e}"))?;
        self.navmesh.validate()?;
        if let Some(v) = self.agent.get("goal").and_then(|g| g.get("category_from")) {
            if !matches!(v.as_str(), Some("inferred") | Some("dataset")) {
                return Err(format!("agent.goal.category_from = {v}: expected \"inferred\" or \"dataset\""));
            }
        }
        if self.max_episode_steps == 0 {
            return Err("max_episode_steps must be > 0".into());
        }
        if let Some(t) = self.max_episode_seconds {
            if !(t > 0.0) {
                return Err(format!("max_episode_seconds {t} must be > 0"));
            }
        }
        if !(self.measures.view_point_radius_m >= 0.0) {
            return Err(format!("measures.view_point_radius_m {} must be ≥ 0", self.measures.view_point_radius_m));
        }
        if !(self.measures.success_distance > 0.0) {
            return Err(format!("measures.success_distance {} must be > 0", self.measures.success_distance));
        }
        Ok(())
    }

    /// `agent.goal.category_from = "dataset"`: IIN and TN agents are told the goal category from the dataset
    /// (a comparison setting; by default they infer it from the goal image or text, as the paper does).
    pub fn category_from_dataset(&self) -> bool {
        self.agent.get("goal").and_then(|g| g.get("category_from")).and_then(|v| v.as_str()) == Some("dataset")
    }

    pub fn to_toml(&self) -> String {
        toml_text(self).unwrap_or_default()
    }
}

/// Pretty TOML for a config, every float printed as it was written. `f32` fields widen to `f64` when serialized
/// (`0.2f32` would print `0.20000000298023224`); a float that is exactly an `f32` is printed by its shortest
/// `f32` spelling instead, which reads back to the same `f32`.
pub fn toml_text<T: Serialize>(v: &T) -> Result<String, String> {
    fn tidy(v: &mut toml::Value) {
        match v {
            toml::Value::Float(f) => {
                let narrow = *f as f32;
                if f.is_finite() && narrow as f64 == *f {
                    if let Ok(short) = narrow.to_string().parse::<f64>() {
                        *f = short;
                    }
                }
            }
            toml::Value::Array(a) => a.iter_mut().for_each(tidy),
            toml::Value::Table(t) => t.iter_mut().for_each(|(_, v)| tidy(v)),
            _ => {}
        }
    }
    let mut value = toml::Value::try_from(v).map_err(|e| e.to_string())?;
    tidy(&mut value);
    toml::to_string_pretty(&value).map_err(|e| e.to_string())
}

/// The dotted key of the first NaN or infinite float in `v`, if any.
fn non_finite_key(v: &toml::Value, at: &str) -> Option<String> {
    match v {
        toml::Value::Float(f) if !f.is_finite() => Some(at.to_string()),
        toml::Value::Table(t) => t.iter().find_map(|(k, v)| non_finite_key(v, &if at.is_empty() { k.clone() } else { format!("{at}.{k}") })),
        toml::Value::Array(a) => a.iter().enumerate().find_map(|(i, v)| non_finite_key(v, &format!("{at}[{i}]"))),
        _ => None,
    }
}

/// `a.b.c=value`: set a nested key; the value is parsed as TOML (bare words become strings).
pub fn apply_override(table: &mut toml::Table, o: &str) -> Result<(), String> {
    let (key, raw) = o.split_once('=').ok_or_else(|| format!("override '{o}' must look like key.path=value"))?;
    let value: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t.remove("v").unwrap(),
        Err(_) => toml::Value::String(raw.to_string()),
    };
    let parts: Vec<&str> = key.trim().split('.').collect();
    let mut t = table;
    for p in &parts[..parts.len() - 1] {
        t = t
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(Default::default()))
            .as_table_mut()
            .ok_or_else(|| format!("override '{o}': '{p}' is not a table"))?;
    }
    t.insert(parts[parts.len() - 1].to_string(), value);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nan_and_inf_are_refused_naming_the_key() {
        for v in ["nan", "inf", "-inf"] {
            let e = Profile::resolve("mcnav-on", &[format!("body.radius_m={v}")]).unwrap_err();
            assert!(e.contains("body.radius_m is not a finite number"), "{e}");
        }
        let e = Profile::resolve("mcnav-on", &["agent.base.perception.oracle.score_sigma=nan".into()]).unwrap_err();
        assert!(e.contains("agent.base.perception.oracle.score_sigma"), "{e}");
    }

    #[test]
    fn bundled_profiles_load_with_the_documented_values() {
        for (n, _) in BUNDLED {
            Profile::resolve(n, &[]).unwrap_or_else(|e| panic!("{e}"));
        }
        let on = Profile::resolve("objectnav-hm3d", &[]).unwrap();
        assert_eq!((on.max_episode_steps, on.measures.success_distance, on.body.sliding), (500, 0.1, false));
        assert_eq!((on.sensor.min_depth_m, on.sensor.max_depth_m, on.body.radius_m), (0.5, 5.0, 0.18));
        let iin = Profile::resolve("mcnav-iin", &[]).unwrap();
        assert_eq!((iin.max_episode_steps, iin.measures.success_distance, iin.sensor.max_depth_m), (1000, 1.0, 30.0));
        let u = Profile::resolve("unigoal-iin", &[]).unwrap();
        assert_eq!((u.body.radius_m, u.body.sliding, u.measures.success_distance), (0.10, true, 1.0));
        // UniGoal's YAML sets turn_angle twice; PyYAML keeps the last (15°). Its task sets a 1000 s wall clock,
        // and habitat-lab 0.2.3 loads the scene's navmesh file.
        assert_eq!((u.body.turn_deg, u.max_episode_seconds, u.navmesh.source), (15.0, Some(1000.0), sim::nav::NavmeshSource::File));
        for n in ["objectnav-hm3d", "mcnav-on", "mcnav-iin", "mcnav-tn"] {
            let p = Profile::resolve(n, &[]).unwrap();
            assert_eq!((p.body.motion, p.navmesh.source, p.max_episode_seconds), (sim::body::Motion::Navmesh, sim::nav::NavmeshSource::Rebuild, None), "{n}");
        }
    }

    #[test]
    fn navmesh_settings_are_checked_and_agent_fields_come_from_the_body() {
        let p = Profile::resolve("mcnav-on", &["navmesh.settings.cell_height=0.1".into(), "body.motion=\"physics\"".into()]).unwrap();
        assert_eq!((p.navmesh.settings.cell_height, p.body.motion), (0.1, sim::body::Motion::Physics));
        let e = Profile::resolve("mcnav-on", &["navmesh.settings.agent_radius=0.3".into()]).unwrap_err();
        assert!(e.contains("navmesh.settings.agent_radius") && e.contains("body.radius_m"), "{e}");
        let e = Profile::resolve("mcnav-on", &["navmesh.settings.verts_per_poly=9".into()]).unwrap_err();
        assert!(e.contains("verts_per_poly"), "{e}");
        let e = Profile::resolve("mcnav-on", &["navmesh.source=\"disk\"".into()]).unwrap_err();
        assert!(e.contains("navmesh") || e.contains("disk"), "{e}");
        let e = Profile::resolve("mcnav-on", &["body.motion=\"teleport\"".into()]).unwrap_err();
        assert!(e.contains("teleport") || e.contains("motion"), "{e}");
    }

    #[test]
    fn overrides_and_errors() {
        let p = Profile::resolve("mcnav-on", &["max_episode_steps=20".into(), "body.sliding=true".into(), "agent.tau_rev=0.8".into()]).unwrap();
        assert_eq!(p.max_episode_steps, 20);
        assert!(p.body.sliding);
        assert_eq!(p.agent.get("tau_rev").and_then(|v| v.as_float()), Some(0.8));
        let e = Profile::resolve("mcnav-on", &["body.radius=0.1".into()]).unwrap_err();
        assert!(e.contains("radius"), "{e}");
        let e = Profile::resolve("mcnav-on", &["max_episode_steps=0".into()]).unwrap_err();
        assert!(e.contains("max_episode_steps"), "{e}");
        assert!(Profile::resolve("nope", &[]).unwrap_err().contains("unknown profile"));
    }
}
