#!/usr/bin/python3
"""Side-by-side benchmark: voxray against VTK (Debian python3-vtk9) on the same volume,
camera, transfer function, sample distance, jitter and image size, in one run.

    bench/run_bench.py BUILD_DIR [--frames N] [--sizes 512x512,...] [--scenes a.json,...] [--quick]

Pairs: voxray --renderer gl vs vtkGPUVolumeRayCastMapper (both on the same OpenGL:
llvmpipe here), voxray --renderer cpu vs vtkFixedPointVolumeRayCastMapper (all threads).
Each renderer renders its frames in one process after a warm-up frame; the table gives
the median ms per frame and the ratio VTK / voxray (> 1: voxray is faster). The table
is written to bench/RESULTS.md and printed."""
import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def run_json(cmd, env=None):
    out = subprocess.run(cmd, check=True, capture_output=True, text=True, env=env)
    return json.loads(out.stdout.strip().splitlines()[-1])


def cpu_model():
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("build")
    ap.add_argument("--frames", type=int, default=5)
    ap.add_argument("--sizes", default="512x512")
    ap.add_argument("--scenes", default="chest-composite.json,chest-mip.json")
    ap.add_argument("--output", default=str(HERE / "RESULTS.md"))
    args = ap.parse_args()
    bench = Path(args.build) / "voxray_bench"
    xvfb = ["xvfb-run", "-a", "-s", "-screen 0 1280x1024x24"]
    rows = []
    for scene_name in args.scenes.split(","):
        scene = HERE / "scenes" / scene_name
        for size in args.sizes.split(","):
            common = ["--frames", str(args.frames), "--size", size]
            for ours, theirs in (("gl", "gpu"), ("cpu", "fixed")):
                mine = run_json([str(bench), str(scene), "--renderer", ours] + common)
                vtk = run_json(xvfb + [str(HERE / "vtk_bench.py"), str(scene), "--mapper", theirs] + common)
                rows.append((scene_name, size, ours, mine, vtk))
                print(f"{scene_name} {size} {ours}: voxray {mine['median_ms']:.0f} ms, "
                      f"VTK {vtk['median_ms']:.0f} ms", file=sys.stderr)
    lines = [
        "# Benchmark: voxray vs VTK",
        "",
        f"Machine: {cpu_model()}, {os.cpu_count()} hardware threads; OpenGL: llvmpipe (Mesa, software) "
        f"through EGL for voxray and GLX under Xvfb for VTK; VTK {rows[0][4]['vtk'] if rows else '?'}.",
        f"Command: `./scripts/bench` ({args.frames} timed frames per renderer after one warm-up frame, "
        "each renderer in its own process; times include reading the image back).",
        "",
        "Same volume (bundled LIDC chest CT, 256×256×133 uint8), camera, transfer function, sample distance "
        "(0.5 × smallest spacing = 0.703 mm), jitter, image size; unshaded (VTK's shading model differs).",
        "",
        "| scene | size | voxray | median ms | VTK mapper | median ms | VTK / voxray | voxray samples/s |",
        "|---|---|---|---:|---|---:|---:|---:|",
    ]
    for scene_name, size, ours, mine, vtk in rows:
        ratio = vtk["median_ms"] / mine["median_ms"]
        mapper = "vtkGPUVolumeRayCastMapper" if ours == "gl" else "vtkFixedPointVolumeRayCastMapper"
        lines.append(f"| {scene_name.removesuffix('.json')} | {size} | {ours} ({mine['threads']} thr) | "
                     f"{mine['median_ms']:.0f} | {mapper} | {vtk['median_ms']:.0f} | {ratio:.2f}× | "
                     f"{mine['samples_per_second'] / 1e6:.1f} M |")
    text = "\n".join(lines) + "\n"
    Path(args.output).write_text(text)
    print(text)


if __name__ == "__main__":
    main()
