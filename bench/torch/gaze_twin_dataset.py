"""The PyTorch twin of the gaze predictor (`gaze_twin.py`) trained on a gcda dataset's recorded
global images and gaze, to tell a defect of gcda's networks from one of the recipe or the data.

Reads a LeRobot v3.0 dataset written by `gcda sim collect` (the stereo global images
`observation.images.left/right`, PNG, and `observation.gaze`, raw pixels). The last tenth of the
episodes (by index) is the validation split; the errors are the radial error in raw pixels, mean
of both eyes, of the mixture's mean and of its heaviest component's mean, over all validation
frames and over their first frames (t = 0, where the global network plans), beside the constant
predictor (the training split's mean gaze). No augmentation; constant learning rate. Images are
kept as bytes (a 1,500-episode PickCoin set is ~2 GB); `--max-frame-index K` loads only each
episode's first K frames, `--global-share S` draws that share of each batch from the frames labelled
global (`gcda train --gaze-global-share`).

    pip install torch pyarrow pillow numpy
    python3 bench/torch/gaze_twin_dataset.py DATA --steps 3000                      # NLL alone
    python3 bench/torch/gaze_twin_dataset.py DATA --steps 3000 --keypoint-loss 1    # gcda's loss
    python3 bench/torch/gaze_twin_dataset.py DATA --steps 15000 --keypoint-loss 1 --global-share 0.5
"""

import argparse
import glob
import io
import os
import sys
import time

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from gaze_twin import GazePredictor, point_estimates, stereo_error, train_step, whitening  # noqa: E402


def load(root, max_frame=None):
    """Stereo global images `[n, 6, h, w]` (uint8), gaze `[n, 4]`, episode and frame indices; only
    frames whose index is below `max_frame` when given (a large dataset does not fit in memory)."""
    import pyarrow.parquet as pq
    from PIL import Image

    files = sorted(glob.glob(os.path.join(root, "data", "chunk-*", "file-*.parquet")))
    if not files:
        sys.exit(f"{root}: no data/chunk-*/file-*.parquet (not a LeRobot v3.0 dataset)")
    images, gaze, episode, frame, kind = [], [], [], [], []
    cols = ["observation.images.left", "observation.images.right", "observation.gaze", "episode_index", "frame_index",
            "action_type"]
    for f in files:
        t = pq.read_table(f, columns=cols).to_pydict()
        for k in range(len(t["frame_index"])):
            if max_frame is not None and t["frame_index"][k] >= max_frame:
                continue
            eyes = [np.array(Image.open(io.BytesIO(t[c][k]["bytes"])).convert("RGB")) for c in cols[:2]]
            images.append(np.concatenate(eyes, -1))
            gaze.append(t["observation.gaze"][k])
            episode.append(t["episode_index"][k])
            frame.append(t["frame_index"][k])
            kind.append(t["action_type"][k])
    x = torch.tensor(np.stack(images)).permute(0, 3, 1, 2).contiguous()
    return x, torch.tensor(gaze, dtype=torch.float32), np.array(episode), np.array(frame), np.array(kind)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("data")
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--keypoint-loss", type=float, default=0.0)
    ap.add_argument("--first-frames-only", action="store_true", help="train on each episode's first frame only")
    ap.add_argument("--max-frame-index", type=int, default=None,
                    help="load (and train and validate on) only frames with a lower index")
    ap.add_argument("--global-share", type=float, default=None,
                    help="draw this share of each batch from the global-phase frames (action_type 0)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--every", type=int, default=250)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(a.seed)
    x, g, ep, fr, kind = load(a.data, a.max_frame_index)
    if x.shape[2:] != (72, 128) or g.shape[1] != 4:
        sys.exit(f"{a.data}: expected 128x72 global images and 4 gaze values, got {tuple(x.shape)} and {tuple(g.shape)}")
    val = ep >= int(0.9 * (ep.max() + 1))
    train = ~val & ((fr == 0) if a.first_frames_only else True)
    tri, vai, va0 = np.nonzero(train)[0], np.nonzero(val)[0], np.nonzero(val & (fr == 0))[0]
    trg = np.nonzero(train & (kind == 0))[0]
    m = g[tri].mean(0)
    to_z, to_px = whitening(g[tri])
    const = lambda idx: stereo_error(m[None].expand(len(idx), 4), g[idx])
    print(f"{a.data}: {len(tri)} training frames, {len(vai)} validation frames ({len(va0)} at t = 0); "
          f"constant {const(vai):.1f} px (t = 0: {const(va0):.1f}); keypoint loss {a.keypoint_loss}, lr {a.lr:g}")
    print("| step | train s | mixture mean | heaviest mean | mixture mean, t = 0 | heaviest mean, t = 0 |")
    print("|---|---|---|---|---|---|")
    net = GazePredictor()
    opt = torch.optim.RAdam(net.parameters(), lr=a.lr, weight_decay=0.01, decoupled_weight_decay=True)
    rng = np.random.default_rng(a.seed)
    spent = 0.0
    for step in range(a.steps + 1):
        if step % a.every == 0 or step == a.steps:
            with torch.no_grad():
                row = []
                for idx in (vai, va0):
                    mean, top = point_estimates(net(x[idx].float() / 255), to_px)
                    row += [stereo_error(mean, g[idx]), stereo_error(top, g[idx])]
            print(f"| {step} | {spent:.0f} | " + " | ".join(f"{v:.1f}" for v in row) + " |", flush=True)
        if step == a.steps:
            break
        t0 = time.time()
        if a.global_share is None:
            b = rng.choice(tri, 16)
        else:
            k = int(rng.binomial(16, a.global_share))
            b = np.concatenate([rng.choice(trg, k), rng.choice(tri, 16 - k)])
        train_step(net, opt, x[b].float() / 255, g[b], to_z, a.keypoint_loss)
        spent += time.time() - t0


if __name__ == "__main__":
    main()
