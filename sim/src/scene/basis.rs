//! Basis Universal textures (`KHR_texture_basisu`; HM3D's `*.basis.glb`), decoded to RGBA8 on load with the
//! upstream transcoder that the `basis-universal` crate builds from source.
//!
//! The crate transcodes `.basis` files. A KTX2 file carrying Basis data holds the same pieces in another
//! container, so it is repacked into a `.basis` file first: for ETC1S (supercompression scheme 1, BasisLZ) the
//! endpoint and selector codebooks, the Huffman tables and each image's RGB (and alpha) slice from the
//! supercompression global data and the level index; for UASTC (scheme 0, none) the level's blocks. Only the first
//! image of the base level is decoded (mcnav does not mipmap). Zstandard-supercompressed UASTC (scheme 2) is refused
//! with a clear error: the crate builds the transcoder without Zstandard. Layouts: KTX 2.0 specification §3
//! (header, index, level index), §3.10 (BasisLZ global data), Khronos Data Format 1.3 (colour models 163 ETC1S and
//! 166 UASTC); `.basis`: `basisu_file_headers.h`.

use super::Texture;
use basis_universal::{BasisTextureFormat, TranscodeParameters, Transcoder, TranscoderTextureFormat};

const KTX2_MAGIC: [u8; 12] = [0xAB, b'K', b'T', b'X', b' ', b'2', b'0', 0xBB, 0x0D, 0x0A, 0x1A, 0x0A];

/// Whether `bytes` is a KTX2 file.
pub fn is_ktx2(bytes: &[u8]) -> bool {
    bytes.starts_with(&KTX2_MAGIC)
}

/// Whether `bytes` is a `.basis` file (signature `sB`).
pub fn is_basis(bytes: &[u8]) -> bool {
    bytes.len() > 2 && bytes[0] == b's' && bytes[1] == b'B'
}

/// Decode a KTX2 (Basis ETC1S or UASTC) or `.basis` texture to RGBA8, or say why not.
pub fn decode(bytes: &[u8]) -> Result<Texture, String> {
    let basis = if is_ktx2(bytes) {
        ktx2_to_basis(bytes)?
    } else if is_basis(bytes) {
        bytes.to_vec()
    } else {
        return Err("neither a KTX2 nor a .basis file".into());
    };
    transcode(&basis)
}

fn transcode(basis: &[u8]) -> Result<Texture, String> {
    basis_universal::transcoder_init();
    let mut t = Transcoder::new();
    if !t.validate_header(basis) {
        return Err("the Basis header is invalid".into());
    }
    // Full validation (header and data CRC-16s, slice ranges) before the C++ transcoder reads the data.
    if !t.validate_file_checksums(basis, true) {
        return Err("the Basis file is damaged (checksum or slice ranges)".into());
    }
    let desc = t.image_level_description(basis, 0, 0).ok_or("the Basis file has no image 0, level 0")?;
    t.prepare_transcoding(basis).map_err(|_| "the Basis transcoder refused the file (codebooks or tables)".to_string())?;
    let params = TranscodeParameters { image_index: 0, level_index: 0, ..Default::default() };
    let rgba = t.transcode_image_level(basis, TranscoderTextureFormat::RGBA32, params).map_err(|e| format!("Basis transcoding failed: {e:?}"))?;
    t.end_transcoding();
    let (w, h) = (desc.original_width, desc.original_height);
    if rgba.len() < (w * h * 4) as usize {
        return Err(format!("the transcoder returned {} bytes for {w} x {h}", rgba.len()));
    }
    Ok(Texture { width: w, height: h, rgba: rgba[..(w * h * 4) as usize].to_vec() })
}

fn u32_at(b: &[u8], at: usize) -> Result<u32, String> {
    b.get(at..at + 4).map(|s| u32::from_le_bytes(s.try_into().unwrap())).ok_or_else(|| format!("KTX2 truncated at byte {at}"))
}
fn u64_at(b: &[u8], at: usize) -> Result<u64, String> {
    b.get(at..at + 8).map(|s| u64::from_le_bytes(s.try_into().unwrap())).ok_or_else(|| format!("KTX2 truncated at byte {at}"))
}
fn u16_at(b: &[u8], at: usize) -> Result<u16, String> {
    b.get(at..at + 2).map(|s| u16::from_le_bytes(s.try_into().unwrap())).ok_or_else(|| format!("KTX2 truncated at byte {at}"))
}
fn range(b: &[u8], ofs: u64, len: u64, what: &str) -> Result<std::ops::Range<usize>, String> {
    let end = ofs
        .checked_add(len)
        .filter(|&e| e <= b.len() as u64)
        .ok_or_else(|| format!("KTX2 {what} (bytes {ofs}+{len}) lies outside the {}-byte file", b.len()))?;
    Ok(ofs as usize..end as usize)
}

/// CRC-16 of basisu (`basisu_transcoder.cpp`, `crc16`).
fn crc16(data: &[u8]) -> u16 {
    let mut crc: u16 = !0;
    for &b in data {
        let q = (b as u16) ^ (crc >> 8);
        let k = (q >> 4) ^ q;
        crc = (((crc << 8) ^ k) ^ (k << 5)) ^ (k << 12);
    }
    !crc
}

/// Little-endian packed unsigned integer of `n` bytes.
fn put(w: &mut Vec<u8>, v: u64, n: usize) {
    w.extend_from_slice(&v.to_le_bytes()[..n]);
}

const BASIS_HEADER_BYTES: usize = 77;
const BASIS_SLICE_BYTES: usize = 23;

/// One `.basis` slice: (data range in the KTX2 file, has alpha).
struct Slice {
    data: std::ops::Range<usize>,
    alpha: bool,
}

/// Repack the base level of a Basis KTX2 file into a `.basis` file.
fn ktx2_to_basis(b: &[u8]) -> Result<Vec<u8>, String> {
    let vk_format = u32_at(b, 12)?;
    let (width, height) = (u32_at(b, 20)?, u32_at(b, 24)?);
    let depth = u32_at(b, 28)?;
    let level_count = u32_at(b, 40)?.max(1);
    let scheme = u32_at(b, 44)?;
    if vk_format != 0 {
        return Err(format!("KTX2 vkFormat {vk_format}: not a Basis Universal texture (expected VK_FORMAT_UNDEFINED)"));
    }
    if width == 0 || height == 0 || depth > 1 || width > 16384 || height > 16384 {
        return Err(format!("KTX2 size {width} x {height} x {depth}: expected a 2-D texture of at most 16384²"));
    }
    let (dfd_ofs, sgd_ofs, sgd_len) = (u32_at(b, 48)? as u64, u64_at(b, 64)?, u64_at(b, 72)?);
    // Level 0's entry in the level index.
    let (level_ofs, level_len) = (u64_at(b, 80)?, u64_at(b, 88)?);
    let level = range(b, level_ofs, level_len, "level 0")?;
    // The basic data format descriptor: its colour model and first sample's channel id.
    let model = *b.get(dfd_ofs as usize + 12).ok_or("KTX2 data format descriptor truncated")?;
    let channel = |k: usize| b.get(dfd_ofs as usize + 4 + 24 + 16 * k + 3).map(|c| c & 0x0f);
    let srgb = b.get(dfd_ofs as usize + 14) == Some(&2);
    let (blocks_x, blocks_y) = (width.div_ceil(4), height.div_ceil(4));
    let (tex_format, mut flags, slices, codebooks) = match (model, scheme) {
        (163, 1) => {
            // ETC1S with BasisLZ: the global data header, one image descriptor per image, then the codebooks.
            let sgd = range(b, sgd_ofs, sgd_len, "supercompression global data")?;
            let g = &b[sgd.clone()];
            let (endpoints, selectors) = (u16_at(g, 0)?, u16_at(g, 2)?);
            let (ep_len, sel_len, tab_len, ext_len) = (u32_at(g, 4)? as u64, u32_at(g, 8)? as u64, u32_at(g, 12)? as u64, u32_at(g, 16)? as u64);
            let layers = u32_at(b, 32)?.max(1) as u64;
            let faces = u32_at(b, 36)?.max(1) as u64;
            let images = level_count as u64 * layers * faces;
            let descs = 20u64;
            let books = descs + 20 * images;
            if books + ep_len + sel_len + tab_len + ext_len > sgd_len {
                return Err(format!("KTX2 BasisLZ global data is {sgd_len} bytes, shorter than its parts"));
            }
            // Image 0 of level 0: levels are stored from the largest (level 0) and its images come first.
            let rgb = (u32_at(g, 24)? as u64, u32_at(g, 28)? as u64);
            let alpha = (u32_at(g, 32)? as u64, u32_at(g, 36)? as u64);
            let mut slices = vec![Slice { data: range(b, level_ofs + rgb.0, rgb.1, "RGB slice")?, alpha: false }];
            if alpha.1 > 0 {
                slices.push(Slice { data: range(b, level_ofs + alpha.0, alpha.1, "alpha slice")?, alpha: true });
            }
            if slices.iter().any(|s| s.data.end > level.end) {
                return Err("KTX2 slice lies outside level 0".into());
            }
            let at = |o: u64, l: u64| sgd.start + o as usize..sgd.start + (o + l) as usize;
            let cb = [at(books, ep_len), at(books + ep_len, sel_len), at(books + ep_len + sel_len, tab_len)];
            let mut flags = 1u64; // cBASISHeaderFlagETC1S
            if alpha.1 > 0 {
                flags |= 4; // cBASISHeaderFlagHasAlphaSlices
            }
            (0u64, flags, slices, Some((endpoints, selectors, cb)))
        }
        (166, 0) => {
            // UASTC, not supercompressed: the level is the 16-byte blocks of every image; image 0 comes first.
            let bytes = blocks_x as usize * blocks_y as usize * 16;
            if level.len() < bytes {
                return Err(format!("KTX2 UASTC level 0 is {} bytes, {bytes} expected for {width} x {height}", level.len()));
            }
            let alpha = matches!(channel(0), Some(3) | Some(5)); // RGBA, RRRG
            let mut flags = 0u64;
            if alpha {
                flags |= 4;
            }
            (1u64, flags, vec![Slice { data: level.start..level.start + bytes, alpha }], None)
        }
        (166, 2) => return Err("KTX2 UASTC with Zstandard supercompression is not supported (the transcoder is built without Zstandard)".into()),
        (m, s) => return Err(format!("KTX2 colour model {m} with supercompression scheme {s}: expected Basis ETC1S (163, BasisLZ) or UASTC (166)")),
    };
    if srgb {
        flags |= 16; // cBASISHeaderFlagSRGB
    }
    // Layout: header, slice descriptors, codebooks and tables, slice data.
    let mut data: Vec<u8> = Vec::new();
    let descs_at = BASIS_HEADER_BYTES;
    let mut at = descs_at + BASIS_SLICE_BYTES * slices.len();
    let mut cb_pos = [(0usize, 0usize); 3];
    if let Some((_, _, cb)) = &codebooks {
        for (k, r) in cb.iter().enumerate() {
            cb_pos[k] = (at, r.len());
            data.extend_from_slice(&b[r.clone()]);
            at += r.len();
        }
    }
    let mut slice_pos = Vec::new();
    for s in &slices {
        slice_pos.push((at, s.data.len(), crc16(&b[s.data.clone()])));
        data.extend_from_slice(&b[s.data.clone()]);
        at += s.data.len();
    }
    let mut descs = Vec::new();
    for (s, (ofs, len, crc)) in slices.iter().zip(&slice_pos) {
        put(&mut descs, 0, 3); // image index
        put(&mut descs, 0, 1); // level index
        put(&mut descs, s.alpha as u64, 1); // cSliceDescFlagsHasAlpha
        put(&mut descs, width as u64, 2);
        put(&mut descs, height as u64, 2);
        put(&mut descs, blocks_x as u64, 2);
        put(&mut descs, blocks_y as u64, 2);
        put(&mut descs, *ofs as u64, 4);
        put(&mut descs, *len as u64, 4);
        put(&mut descs, *crc as u64, 2);
    }
    let body: Vec<u8> = descs.into_iter().chain(data).collect();
    let (endpoints, selectors) = codebooks.as_ref().map_or((0, 0), |c| (c.0, c.1));
    let mut rest = Vec::new(); // the header from m_data_size on, which its CRC covers
    put(&mut rest, body.len() as u64, 4);
    put(&mut rest, crc16(&body) as u64, 2);
    put(&mut rest, slices.len() as u64, 3);
    put(&mut rest, 1, 3); // total images
    put(&mut rest, tex_format, 1);
    put(&mut rest, flags, 2);
    put(&mut rest, 0, 1); // cBASISTexType2D
    put(&mut rest, 0, 3);
    put(&mut rest, 0, 4);
    put(&mut rest, 0, 4);
    put(&mut rest, 0, 4);
    put(&mut rest, endpoints as u64, 2);
    put(&mut rest, cb_pos[0].0 as u64, 4);
    put(&mut rest, cb_pos[0].1 as u64, 3);
    put(&mut rest, selectors as u64, 2);
    put(&mut rest, cb_pos[1].0 as u64, 4);
    put(&mut rest, cb_pos[1].1 as u64, 3);
    put(&mut rest, cb_pos[2].0 as u64, 4);
    put(&mut rest, cb_pos[2].1 as u64, 4);
    put(&mut rest, descs_at as u64, 4);
    put(&mut rest, 0, 4);
    put(&mut rest, 0, 4);
    let mut out = Vec::with_capacity(BASIS_HEADER_BYTES + body.len());
    put(&mut out, (b'B' as u64) << 8 | b's' as u64, 2);
    put(&mut out, 0x13, 2);
    put(&mut out, BASIS_HEADER_BYTES as u64, 2);
    put(&mut out, crc16(&rest) as u64, 2);
    out.extend(rest);
    debug_assert_eq!(out.len(), BASIS_HEADER_BYTES);
    out.extend(body);
    // The format the transcoder sees must be the one the KTX2 file declared.
    let t = Transcoder::new();
    let want = if tex_format == 0 { BasisTextureFormat::ETC1S } else { BasisTextureFormat::UASTC4x4 };
    if !t.validate_header(&out) || t.basis_texture_format(&out) != want {
        return Err("the repacked Basis header does not validate".into());
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn data(name: &str) -> Vec<u8> {
        std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/basis").join(name)).unwrap()
    }

    fn png(name: &str) -> image::RgbaImage {
        image::load_from_memory(&data(name)).unwrap().to_rgba8()
    }

    /// Largest per-channel difference between two RGBA images of one size.
    fn max_diff(a: &[u8], b: &[u8]) -> u8 {
        a.iter().zip(b).map(|(x, y)| x.abs_diff(*y)).max().unwrap_or(255)
    }

    #[test]
    fn ktx2_from_upstream_basisu_decodes_as_basisu_decodes_it() {
        for codec in ["etc1s", "uastc"] {
            let t = decode(&data(&format!("texture_{codec}.ktx2"))).unwrap_or_else(|e| panic!("{codec}: {e}"));
            assert_eq!((t.width, t.height), (64, 64));
            let reference = png(&format!("texture_{codec}_reference.png"));
            assert!(max_diff(&t.rgba, reference.as_raw()) <= 1, "{codec}: differs from basisu's own decode by {}", max_diff(&t.rgba, reference.as_raw()));
            // And it is the picture: close to the source image (lossy, so only on average).
            let src = png("source.png");
            let mean: f64 = t.rgba.iter().zip(src.as_raw()).map(|(a, b)| a.abs_diff(*b) as f64).sum::<f64>() / t.rgba.len() as f64;
            assert!(mean < 12.0, "{codec}: mean difference from the source {mean}");
        }
    }

    #[test]
    fn basis_files_from_the_crates_encoder_decode_to_the_image() {
        use basis_universal::{BasisTextureFormat, Compressor, CompressorParams};
        // The same real image (assimp's CWALL02.jpg, cropped), encoded here by the basis-universal crate.
        let src = png("source.png");
        for format in [BasisTextureFormat::ETC1S, BasisTextureFormat::UASTC4x4] {
            let mut params = CompressorParams::new();
            params.set_basis_format(format);
            params.source_image_mut(0).init(src.as_raw(), src.width(), src.height(), 4);
            let mut c = Compressor::default();
            // SAFETY: the crate's documented sequence: init with live params, then process.
            unsafe {
                assert!(c.init(&params));
                c.process().unwrap();
            }
            let file = c.basis_file().to_vec();
            assert!(is_basis(&file));
            let t = decode(&file).unwrap_or_else(|e| panic!("{format:?}: {e}"));
            assert_eq!((t.width, t.height), (64, 64));
            let mean: f64 = t.rgba.iter().zip(src.as_raw()).map(|(a, b)| a.abs_diff(*b) as f64).sum::<f64>() / t.rgba.len() as f64;
            assert!(mean < 12.0, "{format:?}: mean difference from the source {mean}");
            // A flipped byte in the slice data is caught by the file's checksums, not decoded as garbage (KTX2
            // carries no such checksums; its repacked files get fresh ones).
            let mut bad = file.clone();
            let n = bad.len();
            bad[n - 5] ^= 0x5a;
            assert!(decode(&bad).unwrap_err().contains("damaged"), "{format:?}: {:?}", decode(&bad).err().unwrap_or_default());
        }
    }

    #[test]
    fn damaged_or_foreign_textures_are_refused_with_the_reason() {
        let good = data("texture_etc1s.ktx2");
        assert!(decode(b"\x89PNG....").unwrap_err().contains("neither"));
        let mut v = good.clone();
        v[12] = 37; // vkFormat R8G8B8A8_UNORM
        assert!(decode(&v).unwrap_err().contains("vkFormat 37"));
        assert!(decode(&good[..100]).unwrap_err().contains("outside"), "{}", decode(&good[..100]).unwrap_err());
        let mut v = data("texture_uastc.ktx2");
        v[44] = 2; // zstd
        assert!(decode(&v).unwrap_err().contains("Zstandard"));
    }
}
