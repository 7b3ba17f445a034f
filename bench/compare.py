"""One run of gcda_policy's criterion benches and the PyTorch twin, with the burn / PyTorch ratios.

    PYTHONPATH=<dir with torch> python3 bench/compare.py [--out bench/compare.md]

Runs `cargo bench -p gcda_policy --bench networks` (release, criterion), then
`bench/torch/twin.py --json` in the same invocation on the same machine, reads criterion's median
estimates from `target/criterion/<group>/<bench>/new/estimates.json`, and prints (and writes with
`--out`) a markdown table: burn time, PyTorch time and burn / PyTorch for the local- and
global-action networks (batch-1 inference and one RAdam step at batch 16), plus every other
criterion figure. Not part of the build or CI: it needs torch, which the build never does.
"""
import argparse
import datetime
import json
import os
import pathlib
import platform
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent


def criterion_ms(target: pathlib.Path, group: str, bench: str):
    """Median of criterion's estimate in ms, or None when the bench did not run."""
    path = target / "criterion" / group / bench / "new" / "estimates.json"
    if not path.exists():
        return None
    return json.loads(path.read_text())["median"]["point_estimate"] / 1e6


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", help="also write the markdown table here")
    ap.add_argument("--skip-cargo", action="store_true", help="reuse the last criterion results")
    args = ap.parse_args()
    target = pathlib.Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip()
    started = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    if not args.skip_cargo:
        subprocess.run(["cargo", "bench", "-p", "gcda_policy", "--bench", "networks"], cwd=ROOT,
                       check=True)
    twin = subprocess.run([sys.executable, str(ROOT / "bench/torch/twin.py"), "--json"], cwd=ROOT,
                          check=True, capture_output=True, text=True).stdout
    torch_rows = [json.loads(line) for line in twin.splitlines() if line.startswith("{")]
    torch_version = torch_rows[0]["torch"] if torch_rows else "?"
    lines = [
        f"`python3 bench/compare.py`, started {started}, commit {commit}, {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} CPUs; burn 0.22.1 flex (criterion median), PyTorch {torch_version} "
        f"({torch_rows[0]['threads'] if torch_rows else '?'} threads, median), same invocation.",
        "",
        "| bench | preset | burn (ms) | PyTorch (ms) | burn / PyTorch |",
        "|---|---|---|---|---|",
    ]
    for row in torch_rows:
        for kind, group, key in [("inference b1", "infer", "infer_b1_ms"),
                                 ("train step b16", "train_b16", "train_b16_ms")]:
            # criterion writes group "infer/paper" as the directory "infer_paper".
            burn = criterion_ms(target, f"{group}_{row['preset']}", row["network"])
            pt = row[key]
            ratio = f"{burn / pt:.2f}" if burn and pt else "-"
            lines.append(f"| {row['network']} {kind} | {row['preset']} | "
                         f"{burn if burn is None else round(burn, 2)} | {pt if pt is None else round(pt, 2)} | {ratio} |")
    lines += ["", "| criterion bench (burn only) | median (ms) |", "|---|---|"]
    for group_dir in sorted((target / "criterion").glob("*_*")):
        if not group_dir.name.startswith(("infer_", "train_b16_")):
            continue
        for bench_dir in sorted(group_dir.iterdir()):
            ms = criterion_ms(target, group_dir.name, bench_dir.name)
            if ms is not None:
                lines.append(f"| {group_dir.name}/{bench_dir.name} | {ms:.2f} |")
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        tmp = pathlib.Path(args.out + ".tmp")
        tmp.write_text(text)
        tmp.replace(args.out)


if __name__ == "__main__":
    sys.exit(main())
