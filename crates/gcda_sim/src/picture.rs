//! Drawing on finished images, for pictures people look at: outlines and crosses drawn over a
//! render, the two eyes side by side, several images tiled into one, and PNG export. Nothing here
//! casts a ray; the renderer ([`crate::render`]) makes the images and re-exports these helpers.

use crate::error::SimError;
use gcda_types::{RgbImage, StereoImage};

/// Draws a one-pixel rectangle outline (pixel coordinates of the image).
pub fn draw_rect(img: &mut RgbImage, x0: i64, y0: i64, w: i64, h: i64, rgb: [u8; 3]) {
    for x in x0..x0 + w {
        img.put_pixel(x, y0, rgb);
        img.put_pixel(x, y0 + h - 1, rgb);
    }
    for y in y0..y0 + h {
        img.put_pixel(x0, y, rgb);
        img.put_pixel(x0 + w - 1, y, rgb);
    }
}

/// Draws a cross of half-size `r` pixels.
pub fn draw_cross(img: &mut RgbImage, x: i64, y: i64, r: i64, rgb: [u8; 3]) {
    for d in -r..=r {
        img.put_pixel(x + d, y, rgb);
        img.put_pixel(x, y + d, rgb);
    }
}

/// Copies `img` into `out` with its top-left corner at `(x_off, y_off)`; `img` must fit.
fn blit(out: &mut RgbImage, img: &RgbImage, x_off: u32, y_off: u32) {
    let w = out.width;
    for y in 0..img.height {
        let src = (y * img.width * 3) as usize..((y + 1) * img.width * 3) as usize;
        let dst = (((y + y_off) * w + x_off) * 3) as usize;
        out.data[dst..dst + (img.width * 3) as usize].copy_from_slice(&img.data[src]);
    }
}

/// Places the two eyes side by side in one image (left eye on the left).
pub fn side_by_side(stereo: &StereoImage) -> RgbImage {
    let (l, r) = (&stereo.left, &stereo.right);
    let w = l.width + r.width;
    let h = l.height.max(r.height);
    let mut out = RgbImage::black(w, h);
    for (img, x_off) in [(l, 0u32), (r, l.width)] {
        blit(&mut out, img, x_off, 0);
    }
    out
}

/// Tiles `images` row by row, `cols` per row, each in a cell of the largest width and height
/// (black where an image is smaller).
pub fn grid(images: &[RgbImage], cols: usize) -> RgbImage {
    let cols = cols.max(1);
    let cw = images.iter().map(|i| i.width).max().unwrap_or(0);
    let ch = images.iter().map(|i| i.height).max().unwrap_or(0);
    let rows = images.len().div_ceil(cols);
    let w = cw * cols.min(images.len().max(1)) as u32;
    let mut out = RgbImage::black(w, ch * rows as u32);
    for (k, img) in images.iter().enumerate() {
        blit(&mut out, img, cw * (k % cols) as u32, ch * (k / cols) as u32);
    }
    out
}

/// Writes an RGB image as PNG.
pub fn write_png(path: &std::path::Path, img: &RgbImage) -> Result<(), SimError> {
    let err = |reason: String| SimError::Png {
        path: path.display().to_string(),
        reason,
    };
    let f = std::fs::File::create(path).map_err(|e| err(e.to_string()))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(f), img.width, img.height);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut w = enc.write_header().map_err(|e| err(e.to_string()))?;
    w.write_image_data(&img.data).map_err(|e| err(e.to_string()))?;
    w.finish().map_err(|e| err(e.to_string()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn filled(width: u32, height: u32, v: u8) -> RgbImage {
        RgbImage {
            width,
            height,
            data: vec![v; (width * height * 3) as usize],
        }
    }

    #[test]
    fn side_by_side_and_grid_place_every_image() {
        let stereo = StereoImage {
            left: filled(2, 1, 1),
            right: filled(3, 2, 2),
        };
        let both = side_by_side(&stereo);
        assert_eq!((both.width, both.height), (5, 2));
        // Row 0: left eye then right eye; row 1: black under the shorter left eye.
        assert_eq!(&both.data[..15], &[1, 1, 1, 1, 1, 1, 2, 2, 2, 2, 2, 2, 2, 2, 2]);
        assert_eq!(&both.data[15..21], &[0; 6]);
        let tiles = grid(&[filled(1, 1, 7), filled(2, 1, 8), filled(1, 1, 9)], 2);
        assert_eq!((tiles.width, tiles.height), (4, 2));
        assert_eq!(&tiles.data[..12], &[7, 7, 7, 0, 0, 0, 8, 8, 8, 8, 8, 8]);
        assert_eq!(&tiles.data[12..18], &[9, 9, 9, 0, 0, 0]);
    }
}
