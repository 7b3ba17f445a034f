#!/usr/bin/env python3
"""Loads a gcda-written dataset with LeRobot's own LeRobotDataset (v3.0) and checks every frame.

usage: check_lerobot_load.py DATASET_DIR

Needs `pip install lerobot==0.4.4` (pulls torch). Runs offline: HF_HUB_OFFLINE=1 is set here so a
missing file fails instead of falling back to a hub download. Exit code 0 = every frame loaded
and matched the dataset's own parquet content, gcda's meta/gcda.json and stats.json.
"""
import json
import os
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_DATASETS_CACHE", tempfile.mkdtemp(prefix="hf-datasets-"))

import numpy as np  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402
from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata  # noqa: E402


def fail(msg):
    print(f"FAIL: {msg}")
    sys.exit(1)


def main():
    root = Path(sys.argv[1]).resolve()
    info = json.loads((root / "meta/info.json").read_text())
    gcda = json.loads((root / "meta/gcda.json").read_text())
    meta = LeRobotDatasetMetadata("local/gcda-check", root=root)
    ds = LeRobotDataset("local/gcda-check", root=root)
    n = info["total_frames"]
    if len(ds) != n or ds.num_episodes != info["total_episodes"]:
        fail(f"len {len(ds)} / episodes {ds.num_episodes} vs info.json {n} / {info['total_episodes']}")

    # Ground truth straight from the parquet files (sorted, as LeRobot reads them).
    files = sorted((root / "data").glob("*/*.parquet"))
    rows = []
    for f in files:
        rows.extend(pq.read_table(f).to_pylist())
    if len(rows) != n:
        fail(f"{len(rows)} parquet rows, expected {n}")

    tasks = list(meta.tasks.index)
    subtasks = list(meta.subtasks.index) if meta.subtasks is not None else []
    features = info["features"]
    image_keys = [k for k, v in features.items() if v["dtype"] == "image"]
    vec_keys = [k for k, v in features.items() if v["dtype"] == "float32" and v["shape"] != [1]]
    from PIL import Image
    import io

    for i in range(n):
        item = ds[i]
        row = rows[i]
        if int(item["index"]) != i or int(item["index"]) != row["index"]:
            fail(f"frame {i}: index {item['index']}")
        for k in ("episode_index", "frame_index", "task_index", "subtask_index", "action_type"):
            if int(item[k]) != row[k]:
                fail(f"frame {i}: {k} {int(item[k])} != parquet {row[k]}")
        if abs(float(item["timestamp"]) - row["frame_index"] / info["fps"]) > 1e-6:
            fail(f"frame {i}: timestamp {float(item['timestamp'])}")
        if item["task"] != tasks[row["task_index"]]:
            fail(f"frame {i}: task {item['task']!r}")
        if subtasks and item.get("subtask") != subtasks[row["subtask_index"]]:
            fail(f"frame {i}: subtask {item.get('subtask')!r}")
        for k in vec_keys:
            got = item[k].numpy()
            if got.shape != tuple(features[k]["shape"]) or got.dtype != np.float32:
                fail(f"frame {i}: {k} shape {got.shape} dtype {got.dtype}")
            if not np.array_equal(got, np.asarray(row[k], dtype=np.float32)):
                fail(f"frame {i}: {k} values differ")
        for k in image_keys:
            h, w, c = features[k]["shape"]
            got = item[k].numpy()
            if got.shape != (c, h, w) or got.dtype != np.float32:
                fail(f"frame {i}: {k} shape {got.shape} dtype {got.dtype}")
            want = np.asarray(Image.open(io.BytesIO(row[k]["bytes"])).convert("RGB"), dtype=np.float32) / 255.0
            if not np.array_equal(got, want.transpose(2, 0, 1)):
                fail(f"frame {i}: {k} pixels differ")

    # Episodes table: LeRobot's view, plus the gcda/* columns it must have tolerated.
    eps = meta.episodes
    for e in range(ds.num_episodes):
        ep = eps[e]
        if ep["dataset_to_index"] - ep["dataset_from_index"] != ep["length"]:
            fail(f"episode {e}: index range")
    ep_cols = set(eps.column_names)
    for c in ("gcda/subtask", "gcda/goal_frame", "gcda/annotation", "gcda/case", "gcda/seed"):
        if c not in ep_cols:
            fail(f"episodes table lost column {c}")
    # Stats as LeRobot loads them.
    for k in vec_keys + image_keys:
        st = meta.stats[k]
        for s in ("min", "max", "mean", "std", "count"):
            if s not in st:
                fail(f"stats {k} has no {s}")
        if k in image_keys and tuple(st["mean"].shape) != (3, 1, 1):
            fail(f"stats {k} mean shape {st['mean'].shape}")
    # A torch DataLoader over the dataset, as training would use it.
    import torch

    dl = torch.utils.data.DataLoader(ds, batch_size=8, shuffle=True, num_workers=0)
    batch = next(iter(dl))
    if batch[image_keys[0]].shape[1:] != (3, features[image_keys[0]]["shape"][0], features[image_keys[0]]["shape"][1]):
        fail("dataloader batch shape")
    # delta_timestamps exercises the episode index ranges (queries across frames of an episode).
    fps = info["fps"]
    dds = LeRobotDataset("local/gcda-check", root=root, delta_timestamps={"action": [0.0, 1.0 / fps]})
    for i in (0, n // 2, n - 1):
        item = dds[i]
        if tuple(item["action"].shape) != (2, features["action"]["shape"][0]):
            fail(f"delta_timestamps frame {i}: action shape {tuple(item['action'].shape)}")
        if not np.array_equal(item["action"][0].numpy(), np.asarray(rows[i]["action"], dtype=np.float32)):
            fail(f"delta_timestamps frame {i}: action[0] differs")
    print(
        f"OK: LeRobot {__import__('lerobot').__version__} loaded {n} frames / {ds.num_episodes} episodes of {root} "
        f"(image_kind={gcda['image_kind']}, images={image_keys}, tasks={tasks}, subtasks={subtasks})"
    )


if __name__ == "__main__":
    main()
