//! Analytic FLOP counts: 2 FLOPs per multiply-accumulate of convolutions, linear layers and
//! attention matmuls; element-wise ops (activations, norms, softmax, additions) are not counted
//! (they are < 2% of every GC-DA network).

/// A linear layer applied to `rows` rows.
pub fn linear(rows: usize, d_in: usize, d_out: usize) -> u64 {
    2 * (rows * d_in * d_out) as u64
}

/// A 2-d convolution producing a `[b_sz, c_out, h_out, w_out]` map.
pub fn conv2d(b_sz: usize, c_in: usize, c_out: usize, kernel: usize, h_out: usize, w_out: usize) -> u64 {
    2 * (b_sz * c_in * kernel * kernel * c_out * h_out * w_out) as u64
}

/// One Transformer encoder layer over `b_sz` sequences of `seq_len` tokens: Q/K/V/output
/// projections, the two attention matmuls and the feed-forward block.
pub fn encoder_layer(b_sz: usize, seq_len: usize, d_model: usize, d_ff: usize) -> u64 {
    let rows = b_sz * seq_len;
    4 * linear(rows, d_model, d_model)
        + 2 * 2 * (b_sz * seq_len * seq_len * d_model) as u64
        + linear(rows, d_model, d_ff)
        + linear(rows, d_ff, d_model)
}
