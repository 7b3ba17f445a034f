//! PNG encoding/decoding of RGB frames, and [`write_png`].
//!
//! Encoding uses the png crate's `Fast` compression (fdeflate) with the `Sub` filter: on
//! rendered 128x72 scenes it is the fastest filtered choice to decode and 38% smaller than `Up`
//! (measurements in docs/benchmarks.md). Decoding accepts any PNG LeRobot/PIL could have written
//! (RGB, RGBA, grey, palette, 16-bit) and converts it to 8-bit RGB, as PIL's `.convert("RGB")`.

use crate::error::{DataError, Result};
use gcda_types::RgbImage;
use std::path::Path;

/// PNG compression used by the writer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PngCompression {
    /// fdeflate's fastest mode, `Sub` filter.
    Fastest,
    /// fdeflate tuned for PNG, `Sub` filter: fast to encode and decode (default).
    #[default]
    Fast,
    /// zlib-level compression with adaptive filtering: ~40% smaller, ~20x slower to encode,
    /// ~3x slower to decode (used for contact sheets).
    Balanced,
}

/// Encodes an RGB image as PNG.
pub fn encode_png(img: &RgbImage, compression: PngCompression) -> Result<Vec<u8>> {
    let expected = img.width as usize * img.height as usize * 3;
    if img.data.len() != expected || img.width == 0 || img.height == 0 {
        return Err(DataError::OutOfRange {
            what: "rgb image".into(),
            detail: format!(
                "{}x{} needs {expected} bytes, has {}",
                img.width,
                img.height,
                img.data.len()
            ),
        });
    }
    let mut out = Vec::with_capacity(expected / 2 + 64);
    {
        let mut enc = png::Encoder::new(&mut out, img.width, img.height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let (c, filter) = match compression {
            PngCompression::Fastest => (png::Compression::Fastest, png::Filter::Sub),
            PngCompression::Fast => (png::Compression::Fast, png::Filter::Sub),
            PngCompression::Balanced => (png::Compression::Balanced, png::Filter::Adaptive),
        };
        enc.set_compression(c);
        enc.set_filter(filter);
        let map = |e: png::EncodingError| DataError::OutOfRange {
            what: "png encode".into(),
            detail: e.to_string(),
        };
        let mut w = enc.write_header().map_err(map)?;
        w.write_image_data(&img.data).map_err(map)?;
        w.finish().map_err(map)?;
    }
    Ok(out)
}

/// Header facts of a PNG, read without decoding pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PngHeader {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
}

/// Why a PNG could not be decoded (no file context; the caller adds it).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PngError(pub String);

/// Decodes PNG bytes to 8-bit RGB. When `expect` is given, the header's size is checked against it
/// before any pixel buffer is allocated (a corrupt header cannot make us allocate gigabytes).
pub fn decode_png(bytes: &[u8], expect: Option<(u32, u32)>) -> std::result::Result<RgbImage, PngError> {
    if bytes.starts_with(&[0xFF, 0xD8, 0xFF]) {
        return Err(PngError(
            "JPEG image bytes: gcda reads PNG images only (re-encode the dataset as PNG)".into(),
        ));
    }
    let limits = png::Limits { bytes: 256 << 20 };
    let mut dec = png::Decoder::new_with_limits(std::io::Cursor::new(bytes), limits);
    dec.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let header = dec
        .read_header_info()
        .map_err(|e| PngError(format!("bad PNG header: {e}")))?;
    let (w, h) = (header.width, header.height);
    if let Some((ew, eh)) = expect
        && (w, h) != (ew, eh)
    {
        return Err(PngError(format!(
            "image is {w}x{h}, the feature's shape says {ew}x{eh}"
        )));
    }
    let mut reader = dec.read_info().map_err(|e| PngError(format!("bad PNG: {e}")))?;
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| PngError("PNG too large".into()))?;
    let mut buf = vec![0u8; size];
    let info = reader
        .next_frame(&mut buf)
        .map_err(|e| PngError(format!("corrupt PNG data: {e}")))?;
    buf.truncate(info.buffer_size());
    let px = w as usize * h as usize;
    let data = match info.color_type {
        png::ColorType::Rgb => buf,
        png::ColorType::Rgba => buf.chunks_exact(4).flat_map(|c| [c[0], c[1], c[2]]).collect(),
        png::ColorType::Grayscale => buf.iter().flat_map(|&g| [g, g, g]).collect(),
        png::ColorType::GrayscaleAlpha => buf.chunks_exact(2).flat_map(|c| [c[0], c[0], c[0]]).collect(),
        png::ColorType::Indexed => return Err(PngError("palette PNG was not expanded".into())),
    };
    if data.len() != px * 3 {
        return Err(PngError(format!(
            "decoded {} bytes, expected {}",
            data.len(),
            px * 3
        )));
    }
    RgbImage::from_raw(w, h, data).map_err(|e| PngError(e.to_string()))
}

/// Writes `img` to `path` as a PNG (for `gcda dataset view` contact sheets).
pub fn write_png(path: impl AsRef<Path>, img: &RgbImage) -> Result<()> {
    let path = path.as_ref();
    let bytes = encode_png(img, PngCompression::Balanced)?;
    std::fs::write(path, bytes).map_err(|e| DataError::io(path, "write png", e))
}

/// Reads a PNG file as RGB (for tests and tools).
pub fn read_png(path: impl AsRef<Path>) -> Result<RgbImage> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, "read png", e))?;
    decode_png(&bytes, None).map_err(|e| DataError::parquet(path, e.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn test_image() -> RgbImage {
        let (w, h) = (37u32, 21u32);
        let data = (0..w * h)
            .flat_map(|i| [(i % 251) as u8, (i * 7 % 256) as u8, (i / 3 % 256) as u8])
            .collect();
        RgbImage::from_raw(w, h, data).unwrap()
    }

    #[test]
    fn png_roundtrips_at_every_level() {
        let img = test_image();
        for c in [
            PngCompression::Fastest,
            PngCompression::Fast,
            PngCompression::Balanced,
        ] {
            let bytes = encode_png(&img, c).unwrap();
            assert_eq!(decode_png(&bytes, Some((37, 21))).unwrap(), img);
        }
    }

    #[test]
    fn wrong_size_and_garbage_are_errors() {
        let bytes = encode_png(&test_image(), PngCompression::Fast).unwrap();
        assert!(
            decode_png(&bytes, Some((38, 21)))
                .unwrap_err()
                .0
                .contains("37x21")
        );
        assert!(decode_png(&bytes[..bytes.len() / 2], None).is_err());
        assert!(decode_png(b"not a png", None).is_err());
        assert!(
            decode_png(&[0xFF, 0xD8, 0xFF, 0xE0], None)
                .unwrap_err()
                .0
                .contains("JPEG")
        );
    }
}
