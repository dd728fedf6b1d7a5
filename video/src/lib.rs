//! Episode videos and visual reports (issue 8).
//!
//! - [`recorder::EpisodeVideo`]: a [`FrameSink`](bench::runner::FrameSink) that composes each step's
//!   panels ([`compose`]: RGB with the goal's visible box and the agent's detections and target
//!   ([`DebugOverlay`](api::DebugOverlay)), depth colour map, top-down map — the agent's own with
//!   the episode's goals and view points drawn through its [`MapFrame`](api::MapFrame) — text strip), encodes
//!   H.264 with OpenH264 ([`encode`]) and writes `videos/<scene>_<episode>.mp4` plus a JSON sidecar.
//! - [`VideoSinks`]: what `mcnav eval --video none|failures|all` hands the runner (a `bench::eval::SinkFactory`).
//! - [`replay`]: re-runs an episode's recorded actions through the simulator, optionally shadowed by the run's
//!   own agent (its map and overlays; the VLM from cache), and regenerates its video; the raw frames hash to the
//!   original run's.
//! - [`report`]: PNG plots of a run (SR/SPL per category, success vs start distance, outcomes).
//! - [`links_markdown`]: the videos and plots section of `summary.md`.

pub mod bench_video;
pub mod canvas;
pub mod compose;
pub mod encode;
pub mod map;
pub mod recorder;
pub mod replay;
pub mod report;

use bench::eval::{EpisodeSink, SinkFactory};
use bench::runner::{EpisodeRecord, EpisodeRun, FrameSink, SceneWorld, StepFrame};
use std::path::PathBuf;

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

pub use bench::eval::{links_markdown, video_file_name, PLOTS};

/// The eval run's episode videos: one [`recorder::EpisodeVideo`] per episode while `mode` may keep it, written to
/// `dir/<scene>_<episode>.mp4` when the episode's outcome is one `mode` keeps. A video that fails is logged and
/// skipped: the episode record is the same either way.
pub struct VideoSinks {
    pub mode: VideoMode,
    pub dir: PathBuf,
}

struct Pending {
    video: recorder::EpisodeVideo,
    mode: VideoMode,
    dir: PathBuf,
}

impl FrameSink for Pending {
    fn frame(&mut self, f: &StepFrame) {
        self.video.frame(f);
    }
}

impl EpisodeSink for Pending {
    fn finish(self: Box<Self>, rec: &EpisodeRecord) {
        if self.mode.keeps(rec) && self.video.frames() > 0 {
            let path = self.dir.join(video_file_name(&rec.key));
            if let Err(e) = self.video.finish(rec, &path, "eval") {
                log::warn!("{}: video not written: {e}", rec.key);
            }
        }
    }
}

impl SinkFactory for VideoSinks {
    fn open(&self, world: &mut SceneWorld, run: &EpisodeRun, agent: &str) -> Option<Box<dyn EpisodeSink>> {
        if self.mode == VideoMode::None {
            return None;
        }
        match recorder::EpisodeVideo::new(world, run.episode, run.profile, run.text_goal, agent) {
            Ok(video) => Some(Box::new(Pending { video, mode: self.mode, dir: self.dir.clone() })),
            Err(e) => {
                log::warn!("{}: no video: {e}", run.episode.key());
                None
            }
        }
    }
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
