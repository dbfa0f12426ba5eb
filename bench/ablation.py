#!/usr/bin/env python3
"""What each technique of the CPU renderer gains (issue 4): the bench scenes rendered by
voxray_bench with everything on, and again with one technique switched off at a time, in
alternating rounds; writes bench/ABLATION.md.

  /usr/bin/python3 bench/ablation.py build [--size 512x512] [--frames 5] [--rounds 3] [--scenes a.json,b.json]

Each variant's image is compared with the all-on image of the same scene: the techniques
that only save work must give the same picture (identical bytes, or a PSNR that says how far).
"""
import argparse
import datetime
import os
import statistics
import sys
import time
from pathlib import Path

import run_bench

HERE = Path(__file__).resolve().parent

# (label, voxray_bench arguments). The SIMD rows are added from the targets this build and
# processor have, below the widest.
TECHNIQUE_OFF = [
    ("all on", []),
    ("without the cell mask (bricks still leapt)", ["--without", "cell-mask"]),
    ("without empty-space skipping (no brick leaps, no cell mask)", ["--without", "skipping"]),
    ("without early ray termination (render.early_exit=1)", ["--set", "render.early_exit=1"]),
    ("without the y-pair copy (gathers from the volume itself, the TF channel by channel)", ["--without", "y-pairs"]),
]
LANES = {"AVX3": 16, "AVX3_DL": 16, "AVX3_ZEN4": 16, "AVX2": 8, "SSE4": 4, "SSSE3": 4, "EMU128": 4, "SCALAR": 1,
         "NEON": 4, "SVE": "?", "WASM": 4}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("build")
    ap.add_argument("--size", default="512x512")
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--scenes", default=run_bench.DEFAULT_SCENES)
    ap.add_argument("--output", default=str(HERE / "ABLATION.md"))
    args = ap.parse_args()
    exe = Path(args.build).resolve() / "voxray_bench"
    if not exe.exists():
        sys.exit(f"ablation.py: error: {exe} is missing (cmake --build {args.build} --target voxray_bench)")
    images = Path(args.build).resolve() / "ablation-images"
    images.mkdir(parents=True, exist_ok=True)
    timing = ["--renderer", "cpu", "--size", args.size, "--frames", str(args.frames), "--warmup", str(args.warmup)]

    first_scene = HERE / "scenes" / args.scenes.split(",")[0]
    probe = run_bench.run_json([str(exe), str(first_scene), "--renderer", "cpu", "--size", "16x16", "--frames", "1"])
    targets = probe["simd_targets"]
    def lanes(name):
        n = LANES.get(name, "?")
        return f"{n} lane" + ("" if n == 1 else "s")
    variants = TECHNIQUE_OFF + [(f"{name} ({lanes(name)}) instead of {targets[0]} ({lanes(targets[0])})", ["--simd-target", name])
                                for name in targets[1:]]
    start = time.monotonic()
    rows = []
    for scene_name in args.scenes.split(","):
        scene = HERE / "scenes" / scene_name
        stem = scene_name.removesuffix(".json")
        times = {label: [] for label, _ in variants}
        outs = {}
        for round_index in range(args.rounds):
            order = variants if round_index % 2 == 0 else variants[::-1]  # drift falls on both ends alike
            for label, extra in order:
                number = variants.index((label, extra))
                png = images / f"{stem}-{number}.png"
                run_bench.log(f"{stem}: {label} (round {round_index + 1} of {args.rounds})")
                out = run_bench.run_json([str(exe), str(scene), "-o", str(png)] + timing + extra)
                times[label].append(out["median_ms"])
                outs[label] = out
        base_label = variants[0][0]
        base_png = images / f"{stem}-0.png"
        base_rgb = run_bench.read_rgb(base_png)
        for number, (label, _) in enumerate(variants):
            png = images / f"{stem}-{number}.png"
            same = png.read_bytes() == base_png.read_bytes()
            paired = statistics.median(t / b for t, b in zip(times[label], times[base_label]))
            rows.append((stem, label, statistics.median(times[label]), paired, outs[label]["samples"],
                         outs[label]["simd_target"], "identical" if same else f"{run_bench.fmt_psnr(run_bench.psnr(run_bench.read_rgb(png), base_rgb))} dB"))
    minutes = (time.monotonic() - start) / 60
    lines = [
        "# What each technique of the CPU renderer gains",
        "",
        f"Written by `bench/ablation.py` on {run_bench.cpu_model()} ({len(os.sched_getaffinity(0))} hardware threads), "
        f"{datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC, in {minutes:.1f} min: "
        f"`voxray_bench --renderer cpu` on every thread at {args.size}, {args.frames} timed frames after {args.warmup} "
        f"warm-up, {args.rounds} rounds in alternating order. Each row switches one technique off "
        "(`voxray_bench --without`, `--simd-target`, `--set`); everything else stays on.",
        "",
        "| scene | variant | median ms | time / all on (paired median) | samples a frame | SIMD | image against all on |",
        "|---|---|---:|---:|---:|---|---|",
    ]
    for stem, label, ms, paired, samples, target, image in rows:
        lines.append(f"| {stem} | {label} | {ms:.1f} | {paired:.2f}× | {samples / 1e6:.1f} M | {target} | {image} |")
    lines += [
        "",
        "Time / all on: the median over rounds of each round's time over the all-on time of the same round; "
        "above 1 the technique saves that factor. Samples: volume samples the renderer took in one frame "
        "(empty-space skipping and early exit take fewer; the others take the same). Thread scaling is "
        "bench/RESULTS.md's column. Image: identical bytes, or the PSNR against the all-on image (the "
        "skipped samples are transparent, so the pictures agree to the rounding of the sums).",
    ]
    Path(args.output).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
