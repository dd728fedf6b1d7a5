//! Episode videos end to end (issue 8): `mcnav eval --video`, the MP4 structure (boxes, one frame per step plus
//! the final pose, 30 fps), decoding the first frame, replay determinism (raw frames hash to the run's), the
//! `failures` selection, and `mcnav report`'s plots and summary links.

use api::TaskKind;
use bench::eval::read_records;
use bench::task::generate::{generate, GenerateOptions, SceneEntry};
use sim::render::Backend;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use video::compose::Layout;
use video::encode::{decode_frames, probe, psnr};
use video::recorder::VideoSidecar;
use video::video_file_name;

mod common;
use common::mcnav;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// Four ObjectNav episodes on the bundled synthetic flat, generated once per test binary.
fn dataset() -> &'static PathBuf {
    static DS: OnceLock<PathBuf> = OnceLock::new();
    DS.get_or_init(|| {
        let out = std::env::temp_dir().join(format!("mcnav-video-test-{}", std::process::id())).join("on/val");
        let scenes =
            [SceneEntry { path: Path::new(ROOT).join("scenes/synthetic_flat/synthetic_flat.obj"), scene_id: "synthetic_flat/synthetic_flat.obj".into() }];
        let opts = GenerateOptions { task: TaskKind::On, per_scene: 4, seed: 11, ..Default::default() };
        let ds = generate(&scenes, &opts, Backend::Auto, None, &|_| {}).unwrap();
        ds.save(&out).unwrap();
        out
    })
}

fn eval(out: &Path, agent: &str, extra: &[&str]) {
    let ds = dataset().to_str().unwrap();
    let mut args = vec![
        "eval",
        "--profile",
        "mcnav-on",
        "--episodes",
        ds,
        "--scenes",
        "scenes",
        "--agent",
        agent,
        "--out",
        out.to_str().unwrap(),
        "--quiet",
        "--set",
        "sensor.width=160",
        "--set",
        "sensor.height=120",
    ];
    args.extend_from_slice(extra);
    let o = mcnav(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn eval_videos_parse_decode_and_replay_to_the_same_frames() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    eval(&run, "shortest-path", &["--video", "all", "--limit", "2"]);
    let recs = read_records(&run.join("episodes.jsonl")).unwrap();
    assert_eq!(recs.len(), 2);
    // Recording changes nothing in the records.
    let plain = tmp.path().join("plain");
    eval(&plain, "shortest-path", &["--limit", "2"]);
    assert_eq!(std::fs::read(run.join("episodes.jsonl")).unwrap(), std::fs::read(plain.join("episodes.jsonl")).unwrap());
    assert!(!plain.join("videos").exists());
    let layout = Layout::new(160, 120);
    let summary = std::fs::read_to_string(run.join("summary.md")).unwrap();
    for rec in &recs {
        let mp4 = run.join("videos").join(video_file_name(&rec.key));
        assert!(summary.contains(&format!("(videos/{})", video_file_name(&rec.key))), "summary.md links {}:\n{summary}", mp4.display());
        // Box structure, one frame per step plus the final pose, 30 fps.
        let p = probe(&mp4).unwrap();
        assert_eq!(p.boxes[0].1, "ftyp", "{:?}", p.boxes);
        assert!(p.boxes.iter().any(|(d, n)| *d == 0 && n == "mdat"));
        for path in [
            &["moov", "mvhd"][..],
            &["moov", "trak", "tkhd"],
            &["moov", "trak", "mdia", "mdhd"],
            &["moov", "trak", "mdia", "hdlr"],
            &["moov", "trak", "mdia", "minf", "stbl", "stsd", "avc1", "avcC"],
            &["moov", "trak", "mdia", "minf", "stbl", "stts"],
            &["moov", "trak", "mdia", "minf", "stbl", "stsz"],
            &["moov", "trak", "mdia", "minf", "stbl", "stss"],
        ] {
            assert!(p.has_path(path), "{path:?} in {:?}", p.boxes);
        }
        assert_eq!(p.tracks, 1);
        assert_eq!(p.sample_count, rec.num_steps + 1, "{}: frames = steps + 1", rec.key);
        assert_eq!(p.sample_deltas.len() as u32, rec.num_steps + 1);
        assert_eq!(p.fps(), Some(30.0));
        assert_eq!((p.width, p.height), (layout.width, layout.height));
        assert!(p.sync_samples >= 1 && p.sps.first().map(|b| b & 0x1f) == Some(7));
        let side = VideoSidecar::read(&mp4.with_extension("json")).unwrap();
        assert_eq!((side.frames, side.fps, side.source.as_str()), (rec.num_steps + 1, 30, "eval"));

        // Replay: no agent, the recorded actions; writes frame 0 as PNG.
        let re = tmp.path().join(format!("replay-{}.mp4", rec.episode_id));
        let still = tmp.path().join(format!("frame0-{}.png", rec.episode_id));
        let last = tmp.path().join(format!("last-{}.png", rec.episode_id));
        let o = mcnav(&[
            "replay",
            run.to_str().unwrap(),
            "--episode",
            &rec.key,
            "--out",
            re.to_str().unwrap(),
            "--still",
            &format!("0:{}", still.display()),
            "--still",
            &format!("last:{}", last.display()),
        ]);
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
        assert!(stdout.contains("frames: identical to the original run's"), "{stdout}");
        assert!(stdout.contains("record: replayed actions and measures equal the run's"), "{stdout}");
        let rside = VideoSidecar::read(&re.with_extension("json")).unwrap();
        assert_eq!(rside.raw_frames_xxh3, side.raw_frames_xxh3, "replayed raw frames hash as the run's");
        assert_eq!(rside.video_stream_sha256, side.video_stream_sha256, "and so does the encoded stream");
        assert_eq!(rside.frames, side.frames);

        // The first frame decodes and matches the composed frame the replay saved.
        let dec = decode_frames(&mp4, 1).unwrap();
        assert_eq!(dec.len(), 1);
        let png = image::open(&still).unwrap().to_rgb8();
        assert_eq!((dec[0].width, dec[0].height), png.dimensions());
        let q = psnr(&dec[0].rgb, png.as_raw());
        // 4:2:0 chroma and QP 26 on 8-pixel text at this small test size cost some dB; another frame of the same
        // episode (same layout, text, map) scores clearly lower.
        let other = psnr(&dec[0].rgb, image::open(&last).unwrap().to_rgb8().as_raw());
        eprintln!("{}: decoded frame 0 vs composed frame 0: {q:.1} dB, vs the last frame: {other:.1} dB", rec.key);
        assert!(q > 25.0 && q > other + 3.0, "{}: decoded first frame vs composed: PSNR {q:.1} dB (vs last frame {other:.1} dB)", rec.key);
    }
}

#[test]
fn failures_mode_records_only_failures_and_report_writes_plots() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    // Too few steps for most episodes: the follower times out on the long ones and succeeds on the short ones.
    eval(&run, "shortest-path", &["--video", "failures", "--set", "max_episode_steps=14"]);
    let recs = read_records(&run.join("episodes.jsonl")).unwrap();
    assert_eq!(recs.len(), 4);
    let mut failed = 0;
    for r in &recs {
        let has = run.join("videos").join(video_file_name(&r.key)).is_file();
        assert_eq!(has, r.success == 0.0, "{}: video only for failures ({:?})", r.key, r.outcome);
        failed += has as usize;
    }
    assert!(failed >= 1, "some episode failed: {:?}", recs.iter().map(|r| (r.num_steps, r.outcome)).collect::<Vec<_>>());

    let o = mcnav(&["report", run.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(run.join("summary.md")).unwrap();
    for (f, _) in video::PLOTS {
        let img = image::open(run.join("plots").join(f)).unwrap();
        assert!(img.width() > 300 && img.height() > 100, "{f}");
        assert!(md.contains(&format!("(plots/{f})")), "summary.md links {f}");
    }
    assert!(md.contains("## Videos"));
}

/// Replay with the run's own agent (mcnav-base, oracle perception): it is rebuilt from the run's config, fed
/// every observation and executes the recorded actions, so the raw frames and the composed video (its map,
/// detections and strategy included) are the run's. `--no-agent` gives the same raw frames but another video
/// (the harness map, no overlays), which shows the agent's panels are really drawn from the shadow agent.
#[test]
fn replay_with_the_runs_agent_reproduces_its_map_and_overlays() {
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    eval(&run, "mcnav-base", &["--video", "all", "--limit", "1", "--set", "oracle.perception=true", "--set", "max_episode_steps=80"]);
    let recs = read_records(&run.join("episodes.jsonl")).unwrap();
    assert_eq!(recs.len(), 1);
    let rec = &recs[0];
    assert!(rec.num_steps > 12, "{}: the agent looked around and moved ({} steps, {:?})", rec.key, rec.num_steps, rec.outcome);
    let side = VideoSidecar::read(&run.join("videos").join(video_file_name(&rec.key)).with_extension("json")).unwrap();
    assert_eq!(side.frames, rec.num_steps + 1);

    let re = tmp.path().join("replay.mp4");
    let mid = tmp.path().join("mid.png");
    let o = mcnav(&[
        "replay",
        run.to_str().unwrap(),
        "--episode",
        &rec.key,
        "--out",
        re.to_str().unwrap(),
        "--still",
        &format!("{}:{}", rec.num_steps / 2, mid.display()),
    ]);
    let (stdout, stderr) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{stdout}\n{stderr}");
    assert!(stdout.contains("agent: the run's agent chose every recorded action"), "{stdout}\n{stderr}");
    assert!(!stderr.contains("diverged"), "{stderr}");
    assert!(stdout.contains("frames: identical to the original run's"), "{stdout}");
    let rside = VideoSidecar::read(&re.with_extension("json")).unwrap();
    assert_eq!((rside.frames, &rside.raw_frames_xxh3), (side.frames, &side.raw_frames_xxh3), "replayed raw frames hash as the run's");
    assert_eq!(rside.video_stream_sha256, side.video_stream_sha256, "the composed frames (agent map, boxes, strategy) are the run's");
    // The agent's map panel is on the frame: its frontier centroids (red) and trajectory (cyan) are there.
    let png = image::open(&mid).unwrap().to_rgb8();
    let l = Layout::new(160, 120);
    let count = |col: [u8; 3]| {
        (l.map.x as u32..l.map.x as u32 + l.map.w).flat_map(|x| (0..l.map.h).map(move |y| (x, y))).filter(|&(x, y)| png.get_pixel(x, y).0 == col).count()
    };
    assert!(count(agent::policy::map_colours::FRONTIER_CENTROID) > 0, "red frontier centroids on the agent map");
    assert!(count(agent::policy::map_colours::TRAJECTORY) > 0, "cyan trajectory on the agent map");
    // The agent gives its map's frame, so the truth is drawn on it and named in its legend.
    assert!(count(video::compose::TRUTH_VIEW) >= 49, "the goal view points' legend swatch on the agent map");

    let plain = tmp.path().join("plain.mp4");
    let o = mcnav(&["replay", run.to_str().unwrap(), "--episode", &rec.key, "--out", plain.to_str().unwrap(), "--no-agent"]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    let pside = VideoSidecar::read(&plain.with_extension("json")).unwrap();
    assert_eq!(pside.raw_frames_xxh3, side.raw_frames_xxh3);
    assert_ne!(pside.video_stream_sha256, side.video_stream_sha256, "without the agent the panels differ");
}
