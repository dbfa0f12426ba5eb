#!/usr/bin/python3
"""Side-by-side benchmark: voxray against VTK (Debian python3-vtk9) on the same volume,
camera, transfer function, shading, sample distance, jitter and image size.

    bench/run_bench.py BUILD_DIR [--quick] [--frames N] [--rounds R] [--sizes 512x512,...] [--scenes a.json,...]

For every scene and image size it runs, each in its own process:
  - voxray cpu (all threads) vs vtkFixedPointVolumeRayCastMapper (all threads),
  - voxray gl vs vtkGPUVolumeRayCastMapper, both on the same OpenGL (llvmpipe here),
  - voxray cpu with one thread (thread scaling),
  - bare_loop: the same rays and tiles taking trilinear samples only (the speed limit),
    one sample at a time and in vectorised runs,
  - a reference image: voxray cpu at step 0.125 with 16 jittered progressive frames,
    against which every renderer's image gets a PSNR (RGB, 8-bit). References are
    cached under BUILD_DIR/bench-cache, keyed by the scene, size and voxray_bench binary.
The table (see bench/README.md for each column) goes to bench/RESULTS.md and stdout;
progress goes to stderr."""
import argparse
import datetime
import hashlib
import json
import math
import os
import platform
import shlex
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import vtk
from vtk.util import numpy_support

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
XVFB = ["xvfb-run", "-a", "-s", "-screen 0 1280x1024x24"]
DEFAULT_SCENES = "chest-composite.json,chest-mip.json,chest-iso.json,brain-composite.json,brain-mip.json,brain-iso.json"
REFERENCE_STEP = 0.125
REFERENCE_FRAMES = 16
PAIRS = (("cpu", "fixed", "vtkFixedPointVolumeRayCastMapper"), ("gl", "gpu", "vtkGPUVolumeRayCastMapper"))

START = time.monotonic()


def log(message):
    print(f"[{time.monotonic() - START:6.0f} s] {message}", file=sys.stderr, flush=True)


def run_json(cmd, cpu=None):
    """Runs one benchmark process (on hardware thread `cpu` alone where given) and returns the
    JSON line it prints last."""
    pin = (lambda: os.sched_setaffinity(0, {cpu})) if cpu is not None else None
    out = subprocess.run(cmd, capture_output=True, text=True, preexec_fn=pin)
    if out.returncode != 0:
        sys.exit(f"run_bench.py: error: {shlex.join(cmd)} failed ({out.returncode}):\n{out.stderr.strip()}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def cpu_model():
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor()


def read_rgb(path):
    """8-bit RGB of a PNG as an (h, w, 3) float array. Both renderers' PNGs are read
    through the same reader, so the row order is the same for all of them."""
    reader = vtk.vtkPNGReader()
    reader.SetFileName(str(path))
    reader.Update()
    image = reader.GetOutput()
    w, h, _ = image.GetDimensions()
    scalars = image.GetPointData().GetScalars()
    pixels = numpy_support.vtk_to_numpy(scalars).reshape(h, w, scalars.GetNumberOfComponents())
    return pixels[..., :3].astype(np.float64)


def psnr(a, b):
    mse = float(np.mean((a - b) ** 2))
    return math.inf if mse == 0.0 else 10.0 * math.log10(255.0 ** 2 / mse)


def misalignment(image, reference):
    """A one-pixel shift that raises the PSNR by more than 1 dB means the pictures are
    not aligned (camera or pixel-centre convention), so their PSNR measures the shift,
    not the rendering. Returns the better shift (dx, dy) or None."""
    def cropped_psnr(dx, dy):
        h, w, _ = image.shape
        a = image[max(dy, 0):h + min(dy, 0), max(dx, 0):w + min(dx, 0)]
        b = reference[max(-dy, 0):h + min(-dy, 0), max(-dx, 0):w + min(-dx, 0)]
        return psnr(a, b)
    base = cropped_psnr(0, 0)
    best = max(((dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1) if (dx, dy) != (0, 0)),
               key=lambda s: cropped_psnr(*s))
    return best if cropped_psnr(*best) > base + 1.0 else None


def reference_key(scene, size, voxray_bench):
    """What a reference image depends on: the scene text, the presets it may name, the
    size, the reference settings and the renderer binary (any code change relinks it)."""
    digest = hashlib.sha256()
    digest.update(scene.read_bytes())
    for preset in sorted((ROOT / "presets").glob("*.json")):
        digest.update(preset.read_bytes())
    digest.update(f"{size} {REFERENCE_STEP} {REFERENCE_FRAMES}".encode())
    digest.update(voxray_bench.read_bytes())
    return digest.hexdigest()[:16]


def reference_image(voxray_bench, scene, size, cache):
    """The reference PNG of a scene at a size, rendered into `cache` unless it is there."""
    reference = cache / f"{scene.stem}-{size}-{reference_key(scene, size, voxray_bench)}.png"
    if reference.exists():
        log(f"{scene.stem}-{size}: reference cached ({reference.name})")
    else:
        log(f"{scene.stem}-{size}: rendering the reference (step {REFERENCE_STEP}, {REFERENCE_FRAMES} frames)")
        run_json([str(voxray_bench), str(scene), "--renderer", "cpu", "--frames", "1", "--warmup", "0",
                  "--set", f"render.step={REFERENCE_STEP}", "--set", f"render.frames={REFERENCE_FRAMES}",
                  "--set", "render.jitter=true", "-o", str(reference), "--size", size])
    return reference


def median_round(outs):
    """The round whose median frame time is the median of the rounds (the lower one of an even
    count), with the highest peak RSS of all rounds and that round's private part of it."""
    pick = dict(sorted(outs, key=lambda out: out["median_ms"])[(len(outs) - 1) // 2])
    highest = max(outs, key=lambda out: out["max_rss_mib"])
    pick["max_rss_mib"] = highest["max_rss_mib"]
    pick["peak_private_mib"] = highest.get("peak_private_mib")
    return pick


def one_thread_time(per_cpu):
    """The one-thread frame time at the mean speed of the hardware threads: the harmonic mean
    of each thread's own one-thread time. The VM's two cores have run up to ~25 % apart, so a
    one-thread run on whichever core the OS picks measures the core as much as the code; against
    this time, N threads that each keep their core busy read N×."""
    return len(per_cpu) / sum(1.0 / ms for ms in per_cpu)


def mode_label(scene_json):
    render = scene_json.get("render", {})
    mode = render.get("mode", "composite")
    shaded = scene_json.get("shading", {}).get("enabled", False)
    if mode == "mip":
        return "MIP"
    if mode == "isosurface":
        return f"isosurface {render.get('iso_value', 'mid-range')}" + (", shaded" if shaded else "")
    return mode + (", shaded" if shaded else "")


def fmt_psnr(value):
    return "∞" if math.isinf(value) else f"{value:.1f}"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("build")
    ap.add_argument("--quick", action="store_true", help="512x512 only, 3 timed frames")
    ap.add_argument("--frames", type=int, default=5, help="timed frames per renderer (after --warmup)")
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--rounds", type=int, default=1,
                    help="measure each voxray/VTK pair this many times, alternating, and report the median round")
    ap.add_argument("--sizes", default="512x512,1024x1024")
    ap.add_argument("--scenes", default=DEFAULT_SCENES, help="comma-separated files in bench/scenes")
    ap.add_argument("--images", default="", help="where the PNGs are kept (default BUILD/bench-images)")
    ap.add_argument("--output", default=str(HERE / "RESULTS.md"))
    args = ap.parse_args()
    if args.quick:
        args.sizes, args.frames = "512x512", 3

    build = Path(args.build).resolve()
    voxray_bench, bare_loop = build / "voxray_bench", build / "bare_loop"
    for exe in (voxray_bench, bare_loop):
        if not exe.exists():
            sys.exit(f"run_bench.py: error: {exe} is missing (cmake --build {args.build} --target voxray_bench bare_loop)")
    images = Path(args.images) if args.images else build / "bench-images"
    cache = build / "bench-cache"
    images.mkdir(parents=True, exist_ok=True)
    cache.mkdir(parents=True, exist_ok=True)
    timing = ["--frames", str(args.frames), "--warmup", str(args.warmup)]
    # The one-thread runs go on each of these in turn: every hardware thread, or four spread over
    # them on a bigger machine (one-thread runs of every core would take most of the run there).
    usable = sorted(os.sched_getaffinity(0))
    cpus = usable if len(usable) <= 4 else usable[::len(usable) // 4][:4]

    rows, gl_strings, vtk_version, warnings, simd_target = [], {}, "?", [], "none"
    for scene_name in args.scenes.split(","):
        scene = HERE / "scenes" / scene_name
        scene_json = json.loads(scene.read_text())
        stem = scene_name.removesuffix(".json")
        for size in args.sizes.split(","):
            tag = f"{stem}-{size}"
            size_arg = ["--size", size]

            reference_rgb = read_rgb(reference_image(voxray_bench, scene, size, cache))

            def quality(png, who):
                rgb = read_rgb(png)
                shift = misalignment(rgb, reference_rgb)
                if shift:
                    warnings.append(f"{tag} {who}: a shift of {shift} px matches the reference better: not aligned")
                    log("warning: " + warnings[-1])
                return psnr(rgb, reference_rgb)

            log(f"{tag}: bare loop")
            bare = run_json([str(bare_loop), str(scene)] + size_arg + timing)
            simd_target = bare.get("simd_target", simd_target)
            for ours, theirs, mapper in PAIRS:
                mine_png, vtk_png = images / f"{tag}-voxray-{ours}.png", images / f"{tag}-vtk-{theirs}.png"
                # Rounds alternate voxray and VTK (and, for the CPU, voxray on one thread, on each
                # hardware thread in turn), so that each round's ratio compares runs seconds apart
                # on this VM, whose speed drifts.
                mine_rounds, vtk_rounds, single_rounds = [], [], []
                for round_index in range(args.rounds):
                    of = f" (round {round_index + 1} of {args.rounds})" if args.rounds > 1 else ""
                    log(f"{tag}: voxray {ours}{of}")
                    mine_rounds.append(run_json([str(voxray_bench), str(scene), "--renderer", ours, "-o",
                                                 str(mine_png)] + size_arg + timing))
                    if ours == "cpu" and len(usable) > 1:
                        per_cpu = []
                        for cpu in cpus:
                            log(f"{tag}: voxray cpu, 1 thread on cpu {cpu}{of}")
                            per_cpu.append(run_json([str(voxray_bench), str(scene), "--renderer", "cpu",
                                                     "--threads", "1"] + size_arg + timing, cpu)["median_ms"])
                        single_rounds.append(per_cpu)
                    log(f"{tag}: VTK {mapper}{of}")
                    vtk_rounds.append(run_json(XVFB + [str(HERE / "vtk_bench.py"), str(scene), "--mapper", theirs,
                                                       "-o", str(vtk_png)] + size_arg + timing))
                mine, theirs_out = median_round(mine_rounds), median_round(vtk_rounds)
                # Per hardware thread the median over the rounds, and the time at their mean speed from those.
                single = None
                if single_rounds:
                    per_cpu = [float(np.median([r[k] for r in single_rounds])) for k in range(len(cpus))]
                    single = {"per_cpu": per_cpu, "mean_speed": one_thread_time(per_cpu)}
                ratios = sorted(v["median_ms"] / m["median_ms"] for m, v in zip(mine_rounds, vtk_rounds))
                if mine.get("gl_renderer"):
                    gl_strings["voxray"] = mine["gl_renderer"]
                if theirs_out.get("gl_renderer"):
                    gl_strings["vtk"] = theirs_out["gl_renderer"]
                vtk_version = theirs_out["vtk"]
                rows.append({
                    "scene": stem, "mode": mode_label(scene_json), "size": size, "ours": ours, "mapper": mapper,
                    "emulated": theirs == "fixed" and scene_json.get("render", {}).get("mode") == "isosurface",
                    "mine": mine, "vtk": theirs_out, "single": single, "ratios": ratios,
                    "bare": bare if ours == "cpu" else None,
                    "psnr_mine": quality(mine_png, f"voxray {ours}"), "psnr_vtk": quality(vtk_png, mapper),
                })
                log(f"{tag}: voxray {ours} {mine['median_ms']:.0f} ms, VTK {theirs_out['median_ms']:.0f} ms")

    elapsed_min = (time.monotonic() - START) / 60.0
    command = "./scripts/bench" + ("" if len(sys.argv) <= 2 else " " + shlex.join(sys.argv[2:]))
    lines = [
        "# Benchmark: voxray vs VTK",
        "",
        f"Date: {datetime.datetime.now().astimezone().strftime('%Y-%m-%d %H:%M %Z')}. "
        f"Machine: {cpu_model()}, {os.cpu_count()} hardware threads, SIMD target {simd_target}. "
        f"OpenGL: {gl_strings.get('voxray', '?')} through EGL for voxray; "
        f"{gl_strings.get('vtk', '?')} through GLX under Xvfb for VTK {vtk_version}.",
        f"Command: `{command}` ({args.frames} timed frames per renderer after {args.warmup} warm-up frame(s), "
        f"each renderer in its own process; times include reading the image back"
        + (f"; {args.rounds} rounds alternating voxray and VTK, each row the median round, the VTK / voxray "
           f"column with the range of the rounds' ratios in brackets" if args.rounds > 1 else "")
        + f"). The run took {elapsed_min:.0f} min.",
        "",
        "Volumes: bundled LIDC chest CT (256×256×133 uint8, 1.41×1.41×2.5 mm) and the Colin27 brain "
        "(301×370×316 uint8, 0.5 mm, NIfTI sform world). Step 0.5 × smallest spacing; jitter on (the fixed-point "
        "mapper has none); same camera, TF, shading terms (ambient/diffuse/specular/power) and headlight. "
        "PSNR: RGB, 8-bit, against voxray cpu at step 0.125 with 16 jittered frames at the same size. "
        "Columns: bench/README.md.",
        "",
    ]
    if args.sizes != "512x512,1024x1024" or args.scenes != DEFAULT_SCENES or args.frames < 5:
        lines += ["**Partial run**: not the full matrix of `./scripts/bench` (6 scenes, 512² and 1024², 5 frames).", ""]
    lines += [
        "| scene | mode | size | voxray | voxray ms | VTK mapper | VTK ms | VTK / voxray | voxray Msamples/s "
        "| of bare loop, scalar | of bare loop, SIMD | speed-up 1→N thr (per core) | peak RSS MiB voxray / VTK | PSNR dB voxray / VTK |",
        "|---|---|---|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        mine, theirs = r["mine"], r["vtk"]
        ratio = theirs["median_ms"] / mine["median_ms"]
        spread = f" ({r['ratios'][0]:.2f}–{r['ratios'][-1]:.2f})" if len(r["ratios"]) > 1 else ""
        who = f"cpu ({mine['threads']} thr)" if r["ours"] == "cpu" else "gl (llvmpipe)"
        mapper = r["mapper"] + (" †" if r["emulated"] else "")
        def share(key):
            limit = r["bare"].get(key) if r["bare"] else None
            return f"{mine['samples_per_second'] / limit:.0%} of {limit / 1e6:.0f} M" if limit else "—"
        scaling = "—"
        if r["single"]:
            per_cpu = " / ".join(f"{ms / mine['median_ms']:.2f}" for ms in r["single"]["per_cpu"])
            scaling = f"{r['single']['mean_speed'] / mine['median_ms']:.2f}× ({per_cpu})"
        def memory(out):  # the peak; the part that the EGL context and shaders took; the private part
            notes = [f"context {out['gl_context_mib']:.0f}"] if out.get("gl_context_mib") else []
            if out.get("peak_private_mib") is not None:
                notes.append(f"private {out['peak_private_mib']:.0f}")
            return f"{out['max_rss_mib']:.0f}" + (f" ({', '.join(notes)})" if notes else "")
        lines.append(
            f"| {r['scene']} | {r['mode']} | {r['size']} | {who} | {mine['median_ms']:.0f} | {mapper} | "
            f"{theirs['median_ms']:.0f} | {ratio:.2f}×{spread} | {mine['samples_per_second'] / 1e6:.1f} | {share('samples_per_second')} | "
            f"{share('simd_samples_per_second')} | "
            f"{scaling} | {memory(mine)} / {memory(theirs)} | "
            f"{fmt_psnr(r['psnr_mine'])} / {fmt_psnr(r['psnr_vtk'])} |")
    lines += [
        "",
        "† vtkFixedPointVolumeRayCastMapper has no isosurface blend mode: emulated by compositing with a step "
        "opacity (0 below the iso value, 1 from it on) and the TF colour at the iso value; the ray stops at the first "
        "sample at or above the iso value, without refining the hit.",
        "",
        "Speed-up 1→N thr: the one-thread frame time at the hardware threads' mean speed (the harmonic mean "
        "of one-thread runs pinned to each in turn, each the median of the rounds) over the N-thread time; in "
        "parentheses, each hardware thread's own one-thread time over the N-thread time. On this VM the cores "
        "have run up to ~25 % apart, so a one-thread run on one core alone says as much about the core as "
        "about the code.",
        "",
        "Peak RSS of the GL rows: in parentheses, what creating the EGL context and linking the first "
        "ray-marching program added to voxray's resident memory, before any volume was uploaded (Mesa's "
        "llvmpipe: its code and threads; it compiles the shader itself at the first draw, which comes on top). "
        "Private: the peak less the pages mapped from files (the libraries' code and read-only data, shared "
        "with other processes; most of a GL row's are llvmpipe's LLVM), where the peak was still resident "
        "when read (after the GL upload or after a frame). voxray gl releases its host copy of the voxels "
        "once they are uploaded, as `voxray render` does. The target of issue 4 (2.5 × the raw volume "
        "+ 64 MB) is 86 MiB for the chest and 152 MiB for the brain.",
    ]
    if warnings:
        lines += ["", "Alignment warnings (their PSNR measures the misalignment):", ""] + [f"- {w}" for w in warnings]
    text = "\n".join(lines) + "\n"
    Path(args.output).write_text(text)
    print(text)
    log(f"done in {elapsed_min:.1f} min; images in {images}")


if __name__ == "__main__":
    main()
