"""PyTorch twin of the gaze predictor on the synthetic blob benchmark (`gcda bench gaze-synthetic`).

Same network as `gcda_policy::gaze` at the `sim` preset (five 3x3 convolutions 16-16-32-32-16,
strides 2-2-1-1-1, He initialisation, SpatialSoftmax with a learned temperature, MDN of 8
full-covariance Gaussians parametrised by the precision's Cholesky factor, log-diagonal clamped to
[-5, 8]), the same loss (NLL), optimiser (RAdam, decoupled weight decay 0.01, batch 16) and the same
distribution of synthetic images and labels (one yellow blob of radius 2.5 px in a 128x72 global
image, random disparity, the eye tracker's shared fixation offset and per-eye jitter). It answers
one question: does the recipe localize the blob in this framework too? If the twin learns and gcda
does not, the defect is in gcda's networks; if neither does, it is the recipe.

    python3 bench/torch/gaze_twin.py --steps 2000            # whitened gaze (what gcda trains)
    python3 bench/torch/gaze_twin.py --steps 2000 --pixels   # range-normalised pixels
    python3 bench/torch/gaze_twin.py --steps 2000 --keypoint-loss 1   # with gcda's keypoint loss

`gaze_twin_dataset.py` trains the same network on a recorded dataset's global images.

Prints the same columns as `gcda bench gaze-synthetic`.
"""

import argparse
import math
import time

import torch
import torch.nn as nn

W, H, RW, RH = 128, 72, 512, 288


def make(n, g, radius=2.5, offset_frac=0.01, jitter_frac=0.003):
    """`n` stereo images `[n, 6, H, W]` in [0, 1], noisy gaze labels and true centres (raw px)."""
    base = torch.tensor([0.45, 0.42, 0.38]).view(1, 3, 1, 1)
    img = base.repeat(n, 2, 1, 1) + 0.03 * torch.randn(n, 6, H, W, generator=g)
    margin = 2 * radius + 2
    disp = torch.rand(n, generator=g) * (1.5 * radius + 1) + 0.5 * radius
    x = margin + disp + torch.rand(n, generator=g) * (W - 2 * margin - disp)
    y = margin + torch.rand(n, generator=g) * (H - 2 * margin)
    yy, xx = torch.meshgrid(torch.arange(H) + 0.5, torch.arange(W) + 0.5, indexing="ij")
    colour = torch.tensor([0.92, 0.8, 0.12]).view(1, 3, 1, 1)
    for eye, cx in enumerate([x, x - disp]):
        inside = ((xx[None] - cx[:, None, None]) ** 2 + (yy[None] - y[:, None, None]) ** 2) < radius**2
        m = inside.float()[:, None]
        img[:, 3 * eye : 3 * eye + 3] = img[:, 3 * eye : 3 * eye + 3] * (1 - m) + colour * m
    sx, sy = RW / W, RH / H
    truth = torch.stack([x * sx, y * sy, (x - disp) * sx, y * sy], 1)
    offset = offset_frac * RW * torch.randn(n, 2, generator=g)
    jitter = jitter_frac * RW * torch.randn(n, 2, generator=g)
    vergence = 0.2 * jitter_frac * RW * torch.randn(n, 2, generator=g)
    shared = offset + jitter
    gaze = truth + torch.cat([shared, shared + vergence], 1)
    return img.clamp(0, 1), gaze, truth


class SpatialSoftmax(nn.Module):
    def __init__(self, temperature=1.0):
        super().__init__()
        self.log_temperature = nn.Parameter(torch.full((1,), math.log(temperature)))

    def forward(self, x):
        b, c, h, w = x.shape
        p = torch.softmax(x.view(b, c, h * w) / self.log_temperature.exp(), 2)
        px = torch.linspace(-1, 1, w).repeat(h)
        py = torch.linspace(-1, 1, h).repeat_interleave(w)
        return torch.cat([(p * px).sum(2, keepdim=True), (p * py).sum(2, keepdim=True)], 2).view(b, 2 * c)


class GazePredictor(nn.Module):
    def __init__(self, width=16, keypoints=16, n=8, d=4, temperature=1.0):
        super().__init__()
        chans = [(6, width, 2), (width, width, 2), (width, 2 * width, 1), (2 * width, 2 * width, 1), (2 * width, keypoints, 1)]
        self.convs = nn.ModuleList([nn.Conv2d(i, o, 3, s, 1) for i, o, s in chans])
        for c in self.convs:
            nn.init.kaiming_normal_(c.weight, nonlinearity="relu")
            nn.init.zeros_(c.bias)
        self.ss = SpatialSoftmax(temperature)
        self.fc1 = nn.Linear(2 * keypoints, 200)
        self.fc2 = nn.Linear(200, n * (1 + 2 * d + d * (d - 1) // 2))
        self.n, self.d = n, d

    def maps(self, x):
        """The last convolution's map, before the SpatialSoftmax."""
        for i, c in enumerate(self.convs):
            x = c(x)
            if i + 1 < len(self.convs):
                x = torch.relu(x)
        return x

    def forward(self, x, maps=None):
        x = self.maps(x) if maps is None else maps
        r = self.fc2(torch.relu(self.fc1(self.ss(x)))).view(x.shape[0], self.n, -1)
        d = self.d
        log_w = torch.log_softmax(r[:, :, 0], 1)
        mu = r[:, :, 1 : 1 + d]
        log_diag = r[:, :, 1 + d : 1 + 2 * d].clamp(-5, 8)
        u = torch.diag_embed(log_diag.exp())
        iu = torch.triu_indices(d, d, 1)
        u = u.clone()
        u[:, :, iu[0], iu[1]] = r[:, :, 1 + 2 * d :]
        return log_w, mu, log_diag, u


def nll(out, t):
    log_w, mu, log_diag, u = out
    z = (u @ (t[:, None, :] - mu)[..., None]).squeeze(-1)
    lc = log_w + log_diag.sum(2) - 0.5 * (z**2).sum(2) - 0.5 * 4 * math.log(2 * math.pi)
    return -torch.logsumexp(lc, 1).mean()


def bilinear_targets(points, h, w):
    """`[b, 2]` points in SpatialSoftmax coordinates ([-1, 1] from the first to the last pixel
    centre) -> `[b, h*w]` distributions on their four nearest pixel centres (as gcda_nn's
    `bilinear_target`)."""
    u = ((points[:, 0].clamp(-1, 1) + 1) * 0.5 * (w - 1)).clamp(0, w - 1)
    v = ((points[:, 1].clamp(-1, 1) + 1) * 0.5 * (h - 1)).clamp(0, h - 1)
    u0 = u.floor().clamp(max=w - 2)
    v0 = v.floor().clamp(max=h - 2)
    fu, fv = u - u0, v - v0
    t = torch.zeros(points.shape[0], h * w)
    for du, dv, wgt in [(0, 0, (1 - fu) * (1 - fv)), (1, 0, fu * (1 - fv)), (0, 1, (1 - fu) * fv), (1, 1, fu * fv)]:
        t.scatter_add_(1, ((v0 + dv) * w + (u0 + du)).long()[:, None], wgt[:, None])
    return t


def keypoint_loss(net, maps, gaze_px):
    """gcda's keypoint loss (`GazePredictor::keypoint_loss_px`): cross-entropy of feature point
    0's softmax against the left gaze and of feature point 1's against the right, summed over the
    eyes, averaged over the batch."""
    b, _, h, w = maps.shape
    log_p = torch.log_softmax(maps[:, :2].reshape(b, 2, h * w) / net.ss.log_temperature.exp(), 2)
    loss = 0.0
    for eye in range(2):
        pts = torch.stack([2 * gaze_px[:, 2 * eye] / RW - 1, 2 * gaze_px[:, 2 * eye + 1] / RH - 1], 1)
        loss = loss - (bilinear_targets(pts, h, w) * log_p[:, eye]).sum(1).mean()
    return loss


def train_step(net, opt, x, gaze_px, to_z, keypoint_weight):
    """One optimiser step on the NLL of the whitened gaze, plus the keypoint loss at its weight."""
    maps = net.maps(x)
    loss = nll(net(x, maps), to_z(gaze_px))
    if keypoint_weight > 0:
        loss = loss + keypoint_weight * keypoint_loss(net, maps, gaze_px)
    opt.zero_grad()
    loss.backward()
    opt.step()


def whitening(gazes):
    """gcda's `GazeWhitening` of `[n, 4]` gazes (mean, Cholesky factor of the covariance plus a
    0.5 px floor): the maps pixels -> whitened and back."""
    m = gazes.mean(0)
    chol = torch.linalg.cholesky(torch.cov(gazes.T) + 0.25 * torch.eye(4))
    inv = torch.linalg.inv(chol)
    return (lambda x: (x - m) @ inv.T), (lambda z: z @ chol.T + m)


def point_estimates(out, to_px):
    """The mixture's mean and its heaviest component's mean, in pixels."""
    log_w, mu = out[0], out[1]
    mean = to_px((log_w.exp()[..., None] * mu).sum(1))
    top = to_px(mu[torch.arange(len(mu)), log_w.argmax(1)])
    return mean, top


def stereo_error(p, t):
    return ((((p[:, :2] - t[:, :2]) ** 2).sum(1).sqrt() + ((p[:, 2:] - t[:, 2:]) ** 2).sum(1).sqrt()) / 2).mean().item()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--pixels", action="store_true", help="range-normalised pixel gaze instead of whitened")
    ap.add_argument("--lr", type=float, default=1e-4)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--temperature", type=float, default=1.0, help="initial SpatialSoftmax temperature")
    ap.add_argument("--keypoint-loss", type=float, default=0.0, help="weight of the keypoint loss (gcda's default: 1)")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(a.seed)
    g = torch.Generator().manual_seed(a.seed + 1)
    vx, vg, vt = make(256, torch.Generator().manual_seed(a.seed + 2))
    _, fit, _ = make(2000, torch.Generator().manual_seed(a.seed + 3))
    if a.pixels:
        scale = torch.tensor([2 / RW, 2 / RH, 2 / RW, 2 / RH])
        to_z = lambda x: x * scale - 1
        to_px = lambda z: (z + 1) / scale
    else:
        to_z, to_px = whitening(fit)
    net = GazePredictor(temperature=a.temperature)
    opt = torch.optim.RAdam(net.parameters(), lr=a.lr, weight_decay=0.01, decoupled_weight_decay=True)
    floor = stereo_error(vt, vg)
    constant = stereo_error(fit.mean(0, keepdim=True).expand_as(vg), vg)
    print(f"{'whitened' if not a.pixels else 'pixel'} gaze, floor {floor:.1f} px, constant {constant:.1f} px")
    print("| step | train s | nll | mixture mean | heaviest mean | heaviest vs true centre |")
    print("|---|---|---|---|---|---|")
    spent = 0.0
    for step in range(a.steps + 1):
        if step % 250 == 0 or step == a.steps:
            with torch.no_grad():
                out = net(vx)
                mean, top = point_estimates(out, to_px)
                print(f"| {step} | {spent:.0f} | {nll(out, to_z(vg)).item():.3f} | {stereo_error(mean, vg):.1f} | {stereo_error(top, vg):.1f} | {stereo_error(top, vt):.1f} |", flush=True)
        if step == a.steps:
            break
        t0 = time.time()
        x, gz, _ = make(16, g)
        train_step(net, opt, x, gz, to_z, a.keypoint_loss)
        spent += time.time() - t0


if __name__ == "__main__":
    main()
