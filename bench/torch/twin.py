"""PyTorch twins of gcda_policy's LocalActionNet and GlobalActionNet (GC-DA, trajectory output).

Same layers and widths as the Rust `paper()` / `sim()` presets (ResNet stem + 4 residual stages,
scalar tokens with learned positions, post-norm Transformer encoders without dropout, 3-layer MLPs
of 200, sinusoidal positions on the trajectory sequence). Times batch-1 inference and one RAdam
(decoupled weight decay) training step at batch 16, 2 threads, like the criterion benches:

    python3 bench/torch/twin.py                               # both presets, inference + training
    python3 bench/torch/twin.py --preset sim --train-only --json   # what `gcda bench train` runs

Convolutions use He (Kaiming normal, fan-in) initialisation with zero bias, as gcda_nn does.
"""
import argparse
import json
import math
import statistics
import sys
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

torch.set_num_threads(2)

PRESETS = {
    # fovea (w, h), resnet (stem, [(c, stride)]), local transformer, global: d_model, small, traj, max_len
    "paper": dict(fovea=(320, 180), stem=32, blocks=[(32, 1), (64, 2), (128, 2), (128, 2)],
                  local_t=(64, 4, 2, 256), d_model=128, small_t=(32, 2, 2, 128), traj_t=(128, 4, 2, 256), max_len=100),
    "sim": dict(fovea=(128, 72), stem=16, blocks=[(16, 1), (32, 2), (64, 2), (64, 2)],
                local_t=(32, 2, 2, 128), d_model=64, small_t=(16, 2, 1, 64), traj_t=(64, 4, 2, 128), max_len=64),
}


class ResBlock(nn.Module):
    def __init__(s, cin, cout, stride):
        super().__init__()
        s.c1 = nn.Conv2d(cin, cout, 3, stride, 1)
        s.c2 = nn.Conv2d(cout, cout, 3, 1, 1)
        s.sc = nn.Conv2d(cin, cout, 1, stride) if (cin != cout or stride != 1) else None

    def forward(s, x):
        h = s.c2(F.relu(s.c1(x)))
        return F.relu(h + (s.sc(x) if s.sc is not None else x))


class ResNet(nn.Module):
    def __init__(s, stem, blocks):
        super().__init__()
        s.stem = nn.Conv2d(6, stem, 3, 2, 1)
        layers, c = [], stem
        for co, st in blocks:
            layers.append(ResBlock(c, co, st))
            c = co
        s.blocks = nn.Sequential(*layers)
        s.log_temperature = nn.Parameter(torch.zeros(1))
        s.out_dim = 3 * c

    def forward(s, x):
        # f_t = [channel means, SpatialSoftmax (x, y) per channel], as gcda_nn::conv::ResNet.
        m = s.blocks(F.relu(s.stem(x)))
        b, c, h, w = m.shape
        p = torch.softmax(m.flatten(2) / s.log_temperature.exp(), dim=2)
        ys, xs = torch.meshgrid(torch.linspace(-1, 1, h), torch.linspace(-1, 1, w), indexing="ij")
        ex = (p * xs.flatten()).sum(2)
        ey = (p * ys.flatten()).sum(2)
        pts = torch.stack([ex, ey], 2).flatten(1)
        return torch.cat([m.mean(dim=(2, 3)), pts], 1)


def mlp(d_in, d_out, hidden=200, n=3):
    layers = []
    for i in range(n):
        a = d_in if i == 0 else hidden
        b = d_out if i == n - 1 else hidden
        layers.append(nn.Linear(a, b))
        if i < n - 1:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


def encoder(t):
    d, h, n, ff = t
    layer = nn.TransformerEncoderLayer(d, h, ff, dropout=0.0, activation="relu", batch_first=True, norm_first=False)
    return nn.TransformerEncoder(layer, n, enable_nested_tensor=False)


class Tokenizer(nn.Module):
    def __init__(s, n, d):
        super().__init__()
        s.proj = nn.Linear(1, d)
        s.pos = nn.Parameter(torch.randn(n, d) * 0.02)

    def forward(s, x):
        return s.proj(x.unsqueeze(-1)) + s.pos


class Local(nn.Module):
    def __init__(s, p):
        super().__init__()
        s.resnet = ResNet(p["stem"], p["blocks"])
        f = s.resnet.out_dim
        d = p["local_t"][0]
        s.goal_mlp = mlp(f, 20)
        s.tok = Tokenizer(20, d)
        s.enc = encoder(p["local_t"])
        s.action_mlp = mlp(f + 20 * d, 14)

    def forward(s, fovea):
        f = s.resnet(fovea)
        goal = s.goal_mlp(f)
        h = s.enc(s.tok(goal)).flatten(1)
        return goal, s.action_mlp(torch.cat([f, h], 1))


def sinusoid(n, d):
    pe = torch.zeros(n, d)
    for p in range(n):
        for i in range(d):
            a = p / 10000 ** ((2 * (i // 2)) / d)
            pe[p, i] = math.sin(a) if i % 2 == 0 else math.cos(a)
    return pe


class Global(nn.Module):
    def __init__(s, p):
        super().__init__()
        s.resnet = ResNet(p["stem"], p["blocks"])
        f = s.resnet.out_dim
        ds, dm = p["small_t"][0], p["d_model"]
        s.max_len = p["max_len"]
        s.state_tok = Tokenizer(24, ds)
        s.state_enc = encoder(p["small_t"])
        s.fuse = nn.Linear(f + 24 * ds, dm)
        s.head = mlp(dm, 21)
        s.goal_tok = Tokenizer(20, ds)
        s.goal_enc = encoder(p["small_t"])
        s.goal_proj = nn.Linear(20 * ds, dm)
        s.traj_enc = encoder(p["traj_t"])
        s.state_out = nn.Linear(dm, 20)
        s.register_buffer("pe", sinusoid(s.max_len + 1, dm))

    def forward(s, fovea, state, gaze, lengths):
        b = fovea.shape[0]
        f = s.resnet(fovea)
        hs = s.state_enc(s.state_tok(torch.cat([state, gaze], 1))).flatten(1)
        e = s.fuse(torch.cat([f, hs], 1))
        head = s.head(e)
        goal, length = head[:, :20], head[:, 20:]
        g = s.goal_proj(s.goal_enc(s.goal_tok(goal)).flatten(1))
        L = max(lengths)
        S = L + 1
        first = torch.zeros(b, S, 1)
        first[:, 0] = 1
        last = torch.zeros(b, S, 1)
        pad = torch.zeros(b, S, dtype=torch.bool)
        for i, n in enumerate(lengths):
            last[i, n] = 1
            pad[i, n + 1:] = True
        seq = first * e[:, None] + last * g[:, None] + s.pe[:S]
        h = s.traj_enc(seq, src_key_padding_mask=pad)
        return goal, length, s.state_out(h[:, 1:S])


def median_ms(fn, n, warm=3):
    for _ in range(warm):
        fn()
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts) * 1e3


def he_init(net):
    for m in net.modules():
        if isinstance(m, nn.Conv2d):
            nn.init.kaiming_normal_(m.weight, mode="fan_in", nonlinearity="relu")
            nn.init.zeros_(m.bias)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", choices=["paper", "sim", "all"], default="all")
    ap.add_argument("--train-only", action="store_true")
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--json", action="store_true", help="one JSON object per network")
    args = ap.parse_args()
    torch.manual_seed(0)
    for name, p in PRESETS.items():
        if args.preset not in ("all", name):
            continue
        fw, fh = p["fovea"]
        for net_name in ["local_action", "global_action"]:
            net = Local(p) if net_name == "local_action" else Global(p)
            he_init(net)
            opt = torch.optim.RAdam(net.parameters(), lr=1e-5, weight_decay=0.01, decoupled_weight_decay=True)

            def run(b, lens):
                x = torch.randn(b, 6, fh, fw)
                if net_name == "local_action":
                    return lambda: net(x)
                st, gz = torch.randn(b, 20), torch.randn(b, 4)
                return lambda: net(x, st, gz, lens)

            inf = None
            if not args.train_only:
                with torch.no_grad():
                    net.eval()
                    inf = median_ms(run(1, [p["max_len"] // 2]), 20)
            net.train()
            fwd = run(16, [1 + (i * 7) % p["max_len"] for i in range(16)])

            def step():
                opt.zero_grad()
                out = fwd()
                loss = sum(o.square().mean() for o in out)
                loss.backward()
                opt.step()

            tr = median_ms(step, args.steps, warm=2)
            n_params = sum(q.numel() for q in net.parameters())
            if args.json:
                print(json.dumps(dict(preset=name, network=net_name, params=n_params, infer_b1_ms=inf,
                                      train_b16_ms=tr, torch=torch.__version__, threads=torch.get_num_threads())),
                      flush=True)
            else:
                print(f"torch {name} {net_name}: params {n_params} infer_b1 {inf if inf is None else round(inf, 2)} ms train_b16 {tr:.1f} ms",
                      flush=True)


if __name__ == "__main__":
    sys.exit(main())
