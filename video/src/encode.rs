//! H.264 encoding (OpenH264, built from its bundled source) into MP4 samples, and the MP4 container (the pure-Rust
//! `mp4` crate): Annex-B NAL units from the encoder become length-prefixed (AVCC) samples, with SPS and PPS moved
//! into the `avcC` box.

use openh264::encoder::{Complexity, Encoder, EncoderConfig, FrameRate, IntraFramePeriod, RateControlMode, UsageType};
use openh264::formats::{RgbSliceU8, YUVBuffer};
use openh264::{OpenH264API, Timestamp};
use std::path::Path;

/// Frames per second of every mcnav video.
pub const FPS: u32 = 30;
/// Track timescale: 512 ticks a frame at 30 fps (ffmpeg's default for 30 fps MP4).
pub const TRACK_TIMESCALE: u32 = FPS * 512;

/// One encoded frame: AVCC (4-byte big-endian length + NAL) VCL units.
#[derive(Clone, Debug)]
pub struct Sample {
    pub data: Vec<u8>,
    /// An IDR frame (a sync sample in the MP4).
    pub sync: bool,
}

/// The encoded stream so far.
#[derive(Clone, Debug, Default)]
pub struct EncodedStream {
    pub width: u32,
    pub height: u32,
    pub sps: Vec<u8>,
    pub pps: Vec<u8>,
    pub samples: Vec<Sample>,
}

/// An OpenH264 encoder for RGB frames of one size.
pub struct H264Encoder {
    enc: Encoder,
    yuv: YUVBuffer,
    stream: EncodedStream,
}

impl H264Encoder {
    /// `width` and `height` must be even (4:2:0 chroma). Rate control is off: every frame is coded at OpenH264's
    /// default QP (26, with adaptive quantisation), so text stays legible and no frame is skipped (bit-rate
    /// modes need frame skipping to hold a rate).
    pub fn new(width: u32, height: u32) -> Result<H264Encoder, String> {
        if width == 0 || height == 0 || width & 1 != 0 || height & 1 != 0 {
            return Err(format!("video size {width}x{height} must be even and non-zero"));
        }
        let cfg = EncoderConfig::new()
            .usage_type(UsageType::CameraVideoRealTime)
            .rate_control_mode(RateControlMode::Off)
            .max_frame_rate(FrameRate::from_hz(FPS as f32))
            // Every step must be a frame: no rate-control frame skipping.
            .skip_frames(false)
            .intra_frame_period(IntraFramePeriod::from_num_frames(2 * FPS))
            .complexity(Complexity::Low)
            .background_detection(false)
            .scene_change_detect(false)
            // One thread: episodes already run in parallel, and the stream is the same on every machine.
            .num_threads(1);
        let enc = Encoder::with_api_config(OpenH264API::from_source(), cfg).map_err(|e| format!("openh264: {e}"))?;
        Ok(H264Encoder { enc, yuv: YUVBuffer::new(width as usize, height as usize), stream: EncodedStream { width, height, ..Default::default() } })
    }

    pub fn frames(&self) -> usize {
        self.stream.samples.len()
    }

    /// Encode one RGB frame of the encoder's size.
    pub fn encode_rgb(&mut self, rgb: &[u8]) -> Result<(), String> {
        let (w, h) = (self.stream.width as usize, self.stream.height as usize);
        if rgb.len() != w * h * 3 {
            return Err(format!("frame has {} bytes, expected {}", rgb.len(), w * h * 3));
        }
        self.yuv.read_rgb8(RgbSliceU8::new(rgb, (w, h)));
        let ts = Timestamp::from_millis(self.stream.samples.len() as u64 * 1000 / FPS as u64);
        let bs = self.enc.encode_at(&self.yuv, ts).map_err(|e| format!("openh264 encode: {e}"))?;
        let mut sample = Sample { data: Vec::new(), sync: false };
        for l in 0..bs.num_layers() {
            let layer = bs.layer(l).expect("layer index in range");
            for n in 0..layer.nal_count() {
                let nal = strip_start_code(layer.nal_unit(n).expect("nal index in range"));
                let Some(&hdr) = nal.first() else { continue };
                match hdr & 0x1f {
                    7 => {
                        if self.stream.sps.is_empty() {
                            self.stream.sps = nal.to_vec();
                        }
                    }
                    8 => {
                        if self.stream.pps.is_empty() {
                            self.stream.pps = nal.to_vec();
                        }
                    }
                    t => {
                        sample.sync |= t == 5;
                        sample.data.extend_from_slice(&(nal.len() as u32).to_be_bytes());
                        sample.data.extend_from_slice(nal);
                    }
                }
            }
        }
        if sample.data.is_empty() {
            return Err(format!("openh264 produced no picture for frame {}", self.stream.samples.len()));
        }
        self.stream.samples.push(sample);
        Ok(())
    }

    pub fn finish(self) -> EncodedStream {
        self.stream
    }
}

/// A NAL unit without its Annex-B start code (`00 00 01` or `00 00 00 01`).
pub fn strip_start_code(nal: &[u8]) -> &[u8] {
    if nal.starts_with(&[0, 0, 0, 1]) {
        &nal[4..]
    } else if nal.starts_with(&[0, 0, 1]) {
        &nal[3..]
    } else {
        nal
    }
}

/// Write the stream as an MP4 file (one H.264 video track, 30 fps). Returns the file size.
pub fn write_mp4(path: &Path, s: &EncodedStream) -> Result<u64, String> {
    if s.sps.len() < 4 || s.pps.is_empty() {
        return Err("no SPS/PPS: nothing was encoded".into());
    }
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).map_err(|e| format!("{}: {e}", d.display()))?;
    }
    let tmp = path.with_extension("mp4.tmp");
    let err = |e: mp4::Error| format!("{}: {e}", tmp.display());
    {
        let f = std::fs::File::create(&tmp).map_err(|e| format!("{}: {e}", tmp.display()))?;
        let cfg = mp4::Mp4Config {
            major_brand: "isom".parse().unwrap(),
            minor_version: 512,
            compatible_brands: ["isom", "iso2", "avc1", "mp41"].iter().map(|b| b.parse().unwrap()).collect(),
            timescale: 1000,
        };
        let mut w = mp4::Mp4Writer::write_start(std::io::BufWriter::new(f), &cfg).map_err(err)?;
        w.add_track(&mp4::TrackConfig {
            track_type: mp4::TrackType::Video,
            timescale: TRACK_TIMESCALE,
            language: "und".into(),
            media_conf: mp4::MediaConfig::AvcConfig(mp4::AvcConfig {
                width: s.width as u16,
                height: s.height as u16,
                seq_param_set: s.sps.clone(),
                pic_param_set: s.pps.clone(),
            }),
        })
        .map_err(err)?;
        let delta = TRACK_TIMESCALE / FPS;
        for (i, smp) in s.samples.iter().enumerate() {
            let sample = mp4::Mp4Sample {
                start_time: i as u64 * delta as u64,
                duration: delta,
                rendering_offset: 0,
                is_sync: smp.sync,
                bytes: bytes::Bytes::copy_from_slice(&smp.data),
            };
            w.write_sample(1, &sample).map_err(err)?;
        }
        w.write_end().map_err(err)?;
        use std::io::Write;
        w.into_writer().flush().map_err(|e| format!("{}: {e}", tmp.display()))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(std::fs::metadata(path).map(|m| m.len()).unwrap_or(0))
}

/// What an MP4 file holds, read back with the `mp4` crate and a box walk of its own.
#[derive(Clone, Debug)]
pub struct Mp4Probe {
    /// Every box as (depth, fourcc), in file order (containers opened).
    pub boxes: Vec<(usize, String)>,
    pub tracks: usize,
    pub width: u32,
    pub height: u32,
    pub timescale: u32,
    /// `stts` sample deltas, one a sample.
    pub sample_deltas: Vec<u32>,
    pub sample_count: u32,
    pub sync_samples: u32,
    pub sps: Vec<u8>,
    pub pps: Vec<u8>,
}

impl Mp4Probe {
    /// Frames per second from the timescale and the (constant) sample delta; `None` when deltas differ.
    pub fn fps(&self) -> Option<f64> {
        let d = *self.sample_deltas.first()?;
        self.sample_deltas.iter().all(|&x| x == d).then(|| self.timescale as f64 / d as f64)
    }
    pub fn has_path(&self, path: &[&str]) -> bool {
        // Boxes along `path` appear nested in order.
        let mut want = 0;
        for (depth, name) in &self.boxes {
            if want < path.len() && *depth == want && name == path[want] {
                want += 1;
            }
        }
        want == path.len()
    }
}

/// Walk an ISO-BMFF byte buffer's boxes (opening the containers a video file uses).
pub fn box_tree(data: &[u8]) -> Result<Vec<(usize, String)>, String> {
    fn walk(d: &[u8], depth: usize, out: &mut Vec<(usize, String)>) -> Result<(), String> {
        let mut i = 0usize;
        while i + 8 <= d.len() {
            let mut size = u32::from_be_bytes(d[i..i + 4].try_into().unwrap()) as u64;
            let name = String::from_utf8_lossy(&d[i + 4..i + 8]).to_string();
            let mut hdr = 8usize;
            if size == 1 {
                if i + 16 > d.len() {
                    return Err(format!("box {name}: truncated largesize"));
                }
                size = u64::from_be_bytes(d[i + 8..i + 16].try_into().unwrap());
                hdr = 16;
            } else if size == 0 {
                size = (d.len() - i) as u64;
            }
            if size < hdr as u64 || i as u64 + size > d.len() as u64 {
                return Err(format!("box {name} at {i}: size {size} runs past the end ({} bytes)", d.len()));
            }
            out.push((depth, name.clone()));
            let body = &d[i + hdr..i + size as usize];
            match name.as_str() {
                "moov" | "trak" | "mdia" | "minf" | "stbl" | "dinf" | "edts" => walk(body, depth + 1, out)?,
                // stsd: full box header (4) + entry count (4), then sample entries; avc1: 78 bytes of fields.
                "stsd" if body.len() >= 8 => walk(&body[8..], depth + 1, out)?,
                "avc1" if body.len() >= 78 => walk(&body[78..], depth + 1, out)?,
                _ => {}
            }
            i += size as usize;
        }
        Ok(())
    }
    let mut out = Vec::new();
    walk(data, 0, &mut out)?;
    Ok(out)
}

/// Read an MP4 written by [`write_mp4`] (or any single-video-track MP4).
pub fn probe(path: &Path) -> Result<Mp4Probe, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let boxes = box_tree(&bytes)?;
    let size = bytes.len() as u64;
    let r = mp4::Mp4Reader::read_header(std::io::Cursor::new(bytes), size).map_err(|e| format!("{}: {e}", path.display()))?;
    let (&id, t) = r.tracks().iter().next().ok_or("no track")?;
    let stbl = &t.trak.mdia.minf.stbl;
    let mut deltas = Vec::new();
    for e in &stbl.stts.entries {
        deltas.extend(std::iter::repeat_n(e.sample_delta, e.sample_count as usize));
    }
    Ok(Mp4Probe {
        boxes,
        tracks: r.tracks().len(),
        width: t.width() as u32,
        height: t.height() as u32,
        timescale: t.timescale(),
        sample_deltas: deltas,
        sample_count: r.sample_count(id).map_err(|e| e.to_string())?,
        sync_samples: stbl.stss.as_ref().map(|s| s.entries.len() as u32).unwrap_or(0),
        sps: t.sequence_parameter_set().map_err(|e| e.to_string())?.to_vec(),
        pps: t.picture_parameter_set().map_err(|e| e.to_string())?.to_vec(),
    })
}

/// Decode the first `n` frames of an MP4 (H.264 track 1) to RGB with OpenH264's decoder.
pub fn decode_frames(path: &Path, n: usize) -> Result<Vec<super::canvas::Canvas>, String> {
    use openh264::decoder::{Decoder, DecoderConfig};
    use openh264::formats::YUVSource;
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let size = bytes.len() as u64;
    let mut r = mp4::Mp4Reader::read_header(std::io::Cursor::new(bytes), size).map_err(|e| e.to_string())?;
    let (sps, pps, count) = {
        let (&id, t) = r.tracks().iter().next().ok_or("no track")?;
        (
            t.sequence_parameter_set().map_err(|e| e.to_string())?.to_vec(),
            t.picture_parameter_set().map_err(|e| e.to_string())?.to_vec(),
            r.sample_count(id).map_err(|e| e.to_string())?,
        )
    };
    let mut dec = Decoder::with_api_config(OpenH264API::from_source(), DecoderConfig::new()).map_err(|e| format!("openh264 decoder: {e}"))?;
    let mut out = Vec::new();
    for sid in 1..=count.min(n as u32) {
        let s = r.read_sample(1, sid).map_err(|e| e.to_string())?.ok_or("missing sample")?;
        let mut annexb = Vec::new();
        if sid == 1 {
            for ps in [&sps, &pps] {
                annexb.extend_from_slice(&[0, 0, 0, 1]);
                annexb.extend_from_slice(ps);
            }
        }
        let mut i = 0;
        let b = &s.bytes;
        while i + 4 <= b.len() {
            let len = u32::from_be_bytes(b[i..i + 4].try_into().unwrap()) as usize;
            annexb.extend_from_slice(&[0, 0, 0, 1]);
            annexb.extend_from_slice(&b[i + 4..(i + 4 + len).min(b.len())]);
            i += 4 + len;
        }
        if let Some(yuv) = dec.decode(&annexb).map_err(|e| format!("decode sample {sid}: {e}"))? {
            let (w, h) = yuv.dimensions();
            let mut rgb = vec![0u8; w * h * 3];
            yuv.write_rgb8(&mut rgb);
            out.push(super::canvas::Canvas { width: w as u32, height: h as u32, rgb });
        }
    }
    Ok(out)
}

/// Peak signal-to-noise ratio of two same-size RGB buffers, in dB (∞ when equal).
pub fn psnr(a: &[u8], b: &[u8]) -> f64 {
    assert_eq!(a.len(), b.len());
    let mse = a.iter().zip(b).map(|(&x, &y)| (x as f64 - y as f64).powi(2)).sum::<f64>() / a.len().max(1) as f64;
    if mse == 0.0 {
        f64::INFINITY
    } else {
        10.0 * (255.0f64 * 255.0 / mse).log10()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A moving pattern with text, like a panel frame.
    fn pattern(w: u32, h: u32, k: u32) -> super::super::canvas::Canvas {
        let mut c = super::super::canvas::Canvas::new(w, h, [20, 20, 30]);
        for y in 0..h {
            for x in 0..w / 2 {
                c.put(x as i32, y as i32, [(x * 255 / w) as u8, (y * 255 / h) as u8, 128]);
            }
        }
        c.fill_rect((k * 3 % w) as i32, 10, 20, 20, [250, 200, 40]);
        c.text(w as i32 / 2 + 4, h as i32 / 2, &format!("step {k}"), 1, [255, 255, 255]);
        c
    }

    #[test]
    fn encode_mux_probe_and_decode_round_trip() {
        let (w, h) = (176u32, 96u32);
        let mut enc = H264Encoder::new(w, h).unwrap();
        let frames: Vec<_> = (0..12).map(|k| pattern(w, h, k)).collect();
        for f in &frames {
            enc.encode_rgb(&f.rgb).unwrap();
        }
        let s = enc.finish();
        assert_eq!(s.samples.len(), 12);
        assert!(s.samples[0].sync, "the first frame is an IDR");
        assert_eq!(s.sps[0] & 0x1f, 7);
        assert_eq!(s.pps[0] & 0x1f, 8);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.mp4");
        let bytes = write_mp4(&path, &s).unwrap();
        assert!(bytes > 1000);
        let p = probe(&path).unwrap();
        assert_eq!(p.boxes[0].1, "ftyp");
        for path in [
            &["moov", "mvhd"][..],
            &["moov", "trak", "tkhd"],
            &["moov", "trak", "mdia", "mdhd"],
            &["moov", "trak", "mdia", "minf", "stbl", "stsd", "avc1", "avcC"],
            &["moov", "trak", "mdia", "minf", "stbl", "stsz"],
        ] {
            assert!(p.has_path(path), "{path:?} in {:?}", p.boxes);
        }
        assert!(p.boxes.iter().any(|(d, n)| *d == 0 && n == "mdat"));
        assert_eq!((p.tracks, p.width, p.height, p.sample_count), (1, w, h, 12));
        assert_eq!(p.fps(), Some(30.0));
        assert_eq!(p.sps, s.sps);
        let dec = decode_frames(&path, 2).unwrap();
        assert_eq!(dec.len(), 2);
        assert_eq!((dec[0].width, dec[0].height), (w, h));
        let q = psnr(&dec[0].rgb, &frames[0].rgb);
        eprintln!("first frame PSNR {q:.1} dB, {bytes} bytes");
        assert!(q > 30.0, "first frame PSNR {q:.1} dB");
    }

    #[test]
    fn odd_sizes_are_refused() {
        assert!(H264Encoder::new(175, 96).is_err());
    }
}
