//! SpatialSoftmax (Finn et al., "Deep spatial autoencoders"): a softmax over the pixels of each
//! feature channel, then the expected image coordinates `(x, y)` of each channel in `[-1, 1]`.

use crate::Result;
use crate::check::check_shape;
use crate::init::ParamRng;
use burn::module::{Module, Param};
use burn::tensor::activation::{log_softmax, softmax};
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
        let device = xs.device();
        let probs = softmax(self.logits(xs)?, 2); // [b, c, h*w]
        let (pos_x, pos_y) = pixel_grid(h, w, &device);
        let ex = (probs.clone() * pos_x.reshape([1, 1, h * w])).sum_dim(2); // [b, c, 1]
        let ey = (probs * pos_y.reshape([1, 1, h * w])).sum_dim(2);
        Ok(Tensor::cat(vec![ex, ey], 2).reshape([b_sz, 2 * c]))
    }

    /// Log-probabilities of the softmax over each channel's pixels, the distribution whose
    /// expectation [`Self::forward`] returns.
    ///
    /// # Shapes
    /// - `xs`: `[b, c, h, w]`
    /// - returns `[b, c, h * w]`, pixels row-major
    pub fn log_probs(&self, xs: Tensor<4>) -> Result<Tensor<3>> {
        Ok(log_softmax(self.logits(xs)?, 2))
    }

    /// The temperature-scaled logits `[b, c, h * w]`.
    fn logits(&self, xs: Tensor<4>) -> Result<Tensor<3>> {
        let [b_sz, c, h, w] = xs.dims();
        check_shape("SpatialSoftmax xs", &[b_sz, c, h, w], &[None, None, None, None])?;
        let temp = self.log_temperature.val().exp().reshape([1, 1, 1]);
        Ok(xs.reshape([b_sz, c, h * w]) / temp)
    }
}

/// The distribution over an `h x w` grid (row-major) that puts a point's mass on its four nearest
/// pixel centres, bilinearly: the target of a cross-entropy that pulls a channel's softmax onto
/// the point ([`SpatialSoftmax::log_probs`]). `point` is `[x, y]` in the coordinates of
/// [`SpatialSoftmax::forward`] (`[-1, 1]` from the first to the last pixel centre); a point
/// outside is clamped to the border. Its expectation over the grid is the (clamped) point itself.
pub fn bilinear_target(point: [f32; 2], h: usize, w: usize) -> Vec<f32> {
    let mut out = vec![0.0f32; h * w];
    if h == 0 || w == 0 {
        return out;
    }
    // Continuous grid index of the point, per axis: its two neighbours and the upper's weight.
    let axis = |v: f32, n: usize| -> (usize, usize, f32) {
        if n == 1 || !v.is_finite() {
            return (0, 0, 0.0);
        }
        let u = ((v.clamp(-1.0, 1.0) + 1.0) * 0.5 * (n - 1) as f32).clamp(0.0, (n - 1) as f32);
        let lo = (u.floor() as usize).min(n - 2);
        (lo, lo + 1, u - lo as f32)
    };
    let (x0, x1, fx) = axis(point[0], w);
    let (y0, y1, fy) = axis(point[1], h);
    for (r, wr) in [(y0, 1.0 - fy), (y1, fy)] {
        for (c, wc) in [(x0, 1.0 - fx), (x1, fx)] {
            out[r * w + c] += wr * wc;
        }
    }
    out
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

    #[test]
    fn a_bilinear_target_sums_to_one_and_its_expectation_is_the_point() {
        let (h, w) = (3, 5);
        for point in [[0.3f32, -0.6], [-1.0, 1.0], [1.0, -1.0], [0.0, 0.0], [2.5, -3.0]] {
            let t = bilinear_target(point, h, w);
            assert!((t.iter().sum::<f32>() - 1.0).abs() < 1e-6, "{t:?}");
            let (gx, gy) = pixel_grid(h, w, &crate::cpu_device());
            let (gx, gy) = (to_vec("x", gx).unwrap(), to_vec("y", gy).unwrap());
            let ex: f32 = t.iter().zip(&gx).map(|(p, x)| p * x).sum();
            let ey: f32 = t.iter().zip(&gy).map(|(p, y)| p * y).sum();
            let want = point.map(|v| v.clamp(-1.0, 1.0));
            assert!(
                (ex - want[0]).abs() < 1e-5 && (ey - want[1]).abs() < 1e-5,
                "{point:?}: {ex} {ey}"
            );
        }
    }

    #[test]
    fn log_probs_are_the_log_of_the_distribution_whose_expectation_forward_returns() {
        let device = crate::cpu_device();
        let ss = SpatialSoftmax::with_temperature(&mut ParamRng::new(0), 0.5, &device);
        let data: Vec<f32> = (0..2 * 12).map(|i| ((i * 7 % 11) as f32) * 0.3).collect();
        let xs = || Tensor::<4>::from_data(TensorData::new(data.clone(), [1, 2, 3, 4]), &device);
        let p: Vec<f32> = to_vec("lp", ss.log_probs(xs()).unwrap())
            .unwrap()
            .iter()
            .map(|v| v.exp())
            .collect();
        let (gx, gy) = pixel_grid(3, 4, &device);
        let (gx, gy) = (to_vec("x", gx).unwrap(), to_vec("y", gy).unwrap());
        let points = to_vec("ss", ss.forward(xs()).unwrap()).unwrap();
        for c in 0..2 {
            let pc = &p[c * 12..(c + 1) * 12];
            assert!((pc.iter().sum::<f32>() - 1.0).abs() < 1e-5);
            let ex: f32 = pc.iter().zip(&gx).map(|(p, x)| p * x).sum();
            let ey: f32 = pc.iter().zip(&gy).map(|(p, y)| p * y).sum();
            assert!((ex - points[2 * c]).abs() < 1e-5 && (ey - points[2 * c + 1]).abs() < 1e-5);
        }
    }
}
