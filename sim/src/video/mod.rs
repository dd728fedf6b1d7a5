//! Episode videos and visual reports (issue 8).
//!
//! - [`recorder::EpisodeVideo`]: a [`FrameSink`](crate::harness::runner::FrameSink) that composes each step's
//!   panels ([`compose`]: RGB with the goal's visible box and the agent's detections and target
//!   ([`DebugOverlay`](crate::harness::DebugOverlay)), depth colour map, top-down map — the agent's own with
//!   the episode's goals and view points drawn through its [`MapFrame`](crate::harness::MapFrame) — text strip), encodes
//!   H.264 with OpenH264 ([`encode`]) and writes `videos/<scene>_<episode>.mp4` plus a JSON sidecar.
//! - [`run_recorded`]: what `mcnav eval --video none|failures|all` calls per episode.
//! - [`replay`]: re-runs an episode's recorded actions through the simulator, optionally shadowed by the run's
//!   own agent (its map and overlays; the VLM from cache), and regenerates its video; the raw frames hash to the
//!   original run's.
//! - [`report`]: PNG plots of a run (SR/SPL per category, success vs start distance, outcomes).
//! - [`links_markdown`]: the videos and plots section of `summary.md`.

pub mod bench;
pub mod canvas;
pub mod compose;
pub mod encode;
pub mod map;
pub mod recorder;
pub mod replay;
pub mod report;

use crate::harness::runner::{run_episode, run_episode_with, EpisodeRecord, EpisodeRun, FrameSink, SceneWorld};
use crate::harness::Agent;
use std::path::Path;

/// Which episodes get a video.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum VideoMode {
    #[default]
    None,
    /// Episodes that did not succeed.
    Failures,
    All,
}

impl std::str::FromStr for VideoMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "none" | "off" => Ok(VideoMode::None),
            "failures" | "failed" => Ok(VideoMode::Failures),
            "all" => Ok(VideoMode::All),
            _ => Err(format!("unknown video mode '{s}' (expected none, failures or all)")),
        }
    }
}

impl VideoMode {
    pub fn keeps(self, rec: &EpisodeRecord) -> bool {
        match self {
            VideoMode::None => false,
            VideoMode::Failures => rec.success <= 0.0,
            VideoMode::All => true,
        }
    }
}

/// `<scene>_<episode>.mp4` for an episode key `<scene>:<episode>` (characters other than `A-Za-z0-9._-` become `_`).
pub fn video_file_name(key: &str) -> String {
    let s: String = key.chars().map(|c| if c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '_') { c } else { '_' }).collect();
    format!("{s}.mp4")
}

/// Run one episode, recording it when `mode` asks; the video goes to `videos_dir/<scene>_<episode>.mp4`. A video
/// that fails is logged and skipped: the episode record is the same either way.
pub fn run_recorded(mode: VideoMode, videos_dir: &Path, world: &mut SceneWorld, agent: &mut dyn Agent, run: &EpisodeRun) -> Option<EpisodeRecord> {
    if mode == VideoMode::None {
        return run_episode(world, agent, run);
    }
    let name = agent.name().to_string();
    let mut video = match recorder::EpisodeVideo::new(world, run.episode, run.profile, run.text_goal, &name) {
        Ok(v) => Some(v),
        Err(e) => {
            log::warn!("{}: no video: {e}", run.episode.key());
            None
        }
    };
    let rec = run_episode_with(world, agent, run, video.as_mut().map(|v| v as &mut dyn FrameSink))?;
    if let Some(v) = video {
        if mode.keeps(&rec) && v.frames() > 0 {
            let path = videos_dir.join(video_file_name(&rec.key));
            if let Err(e) = v.finish(&rec, &path, "eval") {
                log::warn!("{}: video not written: {e}", rec.key);
            }
        }
    }
    Some(rec)
}

/// The plot files [`report::write_plots`] makes, with their captions.
pub const PLOTS: [(&str, &str); 3] =
    [("sr_spl_per_category.png", "SR and SPL per category"), ("success_vs_distance.png", "Success vs geodesic start distance"), ("outcomes.png", "Episode outcomes")];

/// The `summary.md` section linking the run's plots and each episode's video, when there are any.
pub fn links_markdown(dir: &Path, recs: &[EpisodeRecord]) -> String {
    let mut md = String::new();
    let plots: Vec<_> = PLOTS.iter().filter(|(f, _)| dir.join("plots").join(f).is_file()).collect();
    if !plots.is_empty() {
        md.push_str("\n## Plots\n\n");
        for (f, cap) in plots {
            md.push_str(&format!("![{cap}](plots/{f})\n\n"));
        }
    }
    let vids: Vec<(&EpisodeRecord, String)> = recs.iter().map(|r| (r, video_file_name(&r.key))).filter(|(_, f)| dir.join("videos").join(f).is_file()).collect();
    if !vids.is_empty() {
        md.push_str("\n## Videos\n\n| episode | category | outcome | steps | video |\n|---|---|---|---|---|\n");
        for (r, f) in vids {
            let o = serde_json::to_value(r.outcome).ok().and_then(|v| v.as_str().map(String::from)).unwrap_or_default();
            md.push_str(&format!("| {} | {} | {o} | {} | [{f}](videos/{f}) |\n", r.key, r.object_category, r.num_steps));
        }
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn modes_and_file_names() {
        assert_eq!("failures".parse::<VideoMode>(), Ok(VideoMode::Failures));
        assert!("some".parse::<VideoMode>().is_err());
        assert_eq!(video_file_name("synthetic_flat:12"), "synthetic_flat_12.mp4");
        assert_eq!(video_file_name("a b/c:1"), "a_b_c_1.mp4");
    }
}
