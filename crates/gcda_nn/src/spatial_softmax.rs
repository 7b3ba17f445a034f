//! SpatialSoftmax (Finn et al., "Deep spatial autoencoders"): a softmax over the pixels of each
//! feature channel, then the expected image coordinates `(x, y)` of each channel in `[-1, 1]`.

use crate::Result;
use crate::check::check_shape;
use crate::init::ParamRng;
use burn::module::{Module, Param};
use burn::tensor::activation::softmax;
use burn::tensor::{Device, Tensor, TensorData};

/// SpatialSoftmax with a learned temperature (`exp(log_temperature)` divides the logits), as in
/// Finn et al.; initial temperature 1.
#[derive(Module, Debug)]
pub struct SpatialSoftmax {
    /// `[1]`, log of the softmax temperature.
    pub log_temperature: Param<Tensor<1>>,
}

impl SpatialSoftmax {
    /// A SpatialSoftmax with temperature 1.
    pub fn new(rng: &mut ParamRng, device: &Device) -> Self {
        Self::with_temperature(rng, 1.0, device)
    }

    /// A SpatialSoftmax whose learned temperature starts at `temperature` (above 0).
    pub fn with_temperature(_rng: &mut ParamRng, temperature: f32, device: &Device) -> Self {
        Self {
            log_temperature: Param::from_tensor(Tensor::full([1], temperature.ln(), device)),
        }
    }

    /// Expected coordinates of each channel.
    ///
    /// # Shapes
    /// - `xs`: `[b, c, h, w]`
    /// - returns `[b, 2 * c]`, ordered `[x_0, y_0, x_1, y_1, ...]`, `x` left to right and `y` top to
    ///   bottom, both in `[-1, 1]` (pixel centres).
    pub fn forward(&self, xs: Tensor<4>) -> Result<Tensor<2>> {
        let [b_sz, c, h, w] = xs.dims();
        check_shape(
            "SpatialSoftmax::forward xs",
            &[b_sz, c, h, w],
            &[None, None, None, None],
        )?;
        let device = xs.device();
        let temp = self.log_temperature.val().exp().reshape([1, 1, 1]);
        let logits = xs.reshape([b_sz, c, h * w]) / temp;
        let probs = softmax(logits, 2); // [b, c, h*w]
        let (pos_x, pos_y) = pixel_grid(h, w, &device);
        let ex = (probs.clone() * pos_x.reshape([1, 1, h * w])).sum_dim(2); // [b, c, 1]
        let ey = (probs * pos_y.reshape([1, 1, h * w])).sum_dim(2);
        Ok(Tensor::cat(vec![ex, ey], 2).reshape([b_sz, 2 * c]))
    }
}

/// Pixel-centre coordinates in `[-1, 1]` of an `h x w` grid, row-major, as two `[h*w]` tensors.
fn pixel_grid(h: usize, w: usize, device: &Device) -> (Tensor<1>, Tensor<1>) {
    let coord = |i: usize, n: usize| {
        if n <= 1 {
            0.0
        } else {
            -1.0 + 2.0 * i as f32 / (n - 1) as f32
        }
    };
    let mut xs = Vec::with_capacity(h * w);
    let mut ys = Vec::with_capacity(h * w);
    for r in 0..h {
        for c in 0..w {
            xs.push(coord(c, w));
            ys.push(coord(r, h));
        }
    }
    (
        Tensor::from_data(TensorData::new(xs, [h * w]), device),
        Tensor::from_data(TensorData::new(ys, [h * w]), device),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::check::to_vec;

    #[test]
    fn peak_gives_its_coordinates() {
        let device = crate::cpu_device();
        let ss = SpatialSoftmax::new(&mut ParamRng::new(0), &device);
        // channel 0 peaks at row 0 col 4 (x=+1, y=-1); channel 1 at row 2, col 0 (x=-1, y=+1).
        let mut data = vec![0.0f32; 2 * 3 * 5];
        data[4] = 50.0;
        data[15 + 2 * 5] = 50.0;
        let xs = Tensor::<4>::from_data(TensorData::new(data, [1, 2, 3, 5]), &device);
        let out = to_vec("ss", ss.forward(xs).unwrap()).unwrap();
        let want = [1.0, -1.0, -1.0, 1.0];
        for (o, w) in out.iter().zip(want) {
            assert!((o - w).abs() < 1e-3, "{out:?}");
        }
    }

    #[test]
    fn uniform_map_gives_centre() {
        let device = crate::cpu_device();
        let ss = SpatialSoftmax::new(&mut ParamRng::new(0), &device);
        let out = to_vec("ss", ss.forward(Tensor::zeros([2, 3, 4, 6], &device)).unwrap()).unwrap();
        assert_eq!(out.len(), 12);
        assert!(out.iter().all(|v| v.abs() < 1e-5));
    }

    #[test]
    fn a_lower_temperature_pulls_the_point_towards_the_strongest_pixel() {
        let device = crate::cpu_device();
        // One channel, 1x5: a weak bump at the right end over a flat map.
        let mut data = vec![0.0f32; 5];
        data[4] = 1.0;
        let xs = || Tensor::<4>::from_data(TensorData::new(data.clone(), [1, 1, 1, 5]), &device);
        let x_at = |t: f32| {
            let ss = SpatialSoftmax::with_temperature(&mut ParamRng::new(0), t, &device);
            to_vec("ss", ss.forward(xs()).unwrap()).unwrap()[0]
        };
        let (warm, cold) = (x_at(1.0), x_at(0.1));
        assert!(warm > 0.1 && warm < 0.5, "{warm}");
        assert!(cold > 0.99, "{cold}");
        assert_eq!(x_at(1.0), {
            let ss = SpatialSoftmax::new(&mut ParamRng::new(0), &device);
            to_vec("ss", ss.forward(xs()).unwrap()).unwrap()[0]
        });
    }
}
