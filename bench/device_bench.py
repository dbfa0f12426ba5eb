#!/usr/bin/env python3
"""The GL renderer on a lent NVIDIA GPU (issue 4: timings at 1920x1080 for both volumes), in
one prepared run, since a session that is lent a GPU has 15 minutes of it in all.

  scripts/device-bench            here: builds voxray_bench and packs .device/ (below), then
                                  prints the command to give the device tool
  device_bench.py run             there: the six bench scenes with --renderer gl, and cpu on
                                  that machine's cores, into $OUT (runs.jsonl, log.txt, PNGs)
  device_bench.py report DIR      here: each GPU image's PSNR against the bench reference and
                                  against voxray cpu here, and the table, bench/RESULTS-nvidia.md

.device/ (ignored by git, carried by the device tool) holds what the bare GPU machine lacks:
voxray_bench and the shared libraries it links (glibc is there; libstdc++ and libgcc_s are used
only if missing), both volumes with scene files that name them, and Debian's GL dispatch
libraries (glvnd's libEGL and libOpenGL, which find NVIDIA's driver; device/README.md).
"""
import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
PACK = ROOT / ".device"
SCENES = ["chest-composite", "chest-mip", "chest-iso", "brain-composite", "brain-mip", "brain-iso"]
GL_DEBS = ["libegl1", "libglvnd0", "libopengl0", "libgl1", "libglx0", "libgles2"]
# Carried only where the machine has none (a newer one there is kept: it runs our binary too).
FALLBACK_LIBS = ("libstdc++.so", "libgcc_s.so")
SYSTEM_LIBS = ("linux-vdso", "ld-linux", "libc.so", "libm.so", "libpthread.so", "libdl.so", "librt.so")
NVIDIA_EGL_VENDOR = "/usr/local/nvidia/share/glvnd/egl_vendor.d/10_nvidia.json"
# The device tool's command: unpack the GL dispatch libraries (its README's recipe), then run.
DEVICE_COMMAND = ("for f in .device/gl/*.deb; do dpkg -x $f /; done; ldconfig; "
                  "PYTHONUNBUFFERED=1 python3 bench/device_bench.py run")


def fail(message):
    sys.exit(f"device_bench.py: error: {message}")


def linked_libraries(exe):
    """(name, path) of each shared library that `exe` loads, from ldd."""
    out = subprocess.run(["ldd", str(exe)], capture_output=True, text=True, check=True).stdout
    libs = []
    for line in out.splitlines():
        parts = line.split("=>")
        if len(parts) == 2 and parts[1].strip().startswith("/"):
            libs.append((parts[0].strip(), parts[1].split("(")[0].strip()))
    return libs


def pack(args):
    exe = Path(args.build).resolve() / "voxray_bench"
    if not exe.exists():
        fail(f"{exe} is missing (cmake --build {args.build} --target voxray_bench)")
    shutil.rmtree(PACK, ignore_errors=True)
    for folder in ("bin", "lib", "lib-fallback", "data", "scenes", "gl"):
        (PACK / folder).mkdir(parents=True)
    shutil.copy2(exe, PACK / "bin")
    for name, path in linked_libraries(exe):
        if name.startswith(SYSTEM_LIBS):
            continue
        shutil.copy2(path, PACK / ("lib-fallback" if name.startswith(FALLBACK_LIBS) else "lib") / name)
    for name in SCENES:
        scene = json.loads((HERE / "scenes" / f"{name}.json").read_text())
        volume = (HERE / "scenes" / scene["volume"]["path"]).resolve()
        if not volume.exists():
            fail(f"{volume}: the volume of {name}.json is missing")
        shutil.copy2(volume, PACK / "data" / volume.name)
        scene["volume"]["path"] = f"../data/{volume.name}"  # relative to the scene file, as every scene's
        (PACK / "scenes" / f"{name}.json").write_text(json.dumps(scene, indent=1) + "\n")
    # Debian's packages of this machine's release, for amd64 whatever this machine is.
    lists = Path("/tmp/voxray-device-apt")
    (lists / "partial").mkdir(parents=True, exist_ok=True)
    apt = ["-oAPT::Architecture=amd64", "-oAPT::Architectures=amd64", f"-oDir::State::Lists={lists}"]
    for step in (["update"], ["download", *GL_DEBS]):
        if subprocess.run(["apt-get", *apt, "-qq", *step], cwd=PACK / "gl").returncode != 0:
            fail(f"apt-get {step[0]} failed: the GL dispatch libraries ({', '.join(GL_DEBS)}) come from "
                 "this machine's Debian mirror")
    size = sum(f.stat().st_size for f in PACK.rglob("*") if f.is_file())
    print(f"packed {PACK} ({size / 2**20:.1f} MiB; the device tool carries at most 64 MiB with the tree)")
    print("device tool: run with carry [\".device\"], timeout_s 420, command:")
    print(f"  {DEVICE_COMMAND}")
    print(f"then here: /usr/bin/python3 bench/device_bench.py report <files_at>")


def run(args):
    out = Path(os.environ.get("OUT", "device-out"))
    out.mkdir(parents=True, exist_ok=True)
    log = open(out / "log.txt", "w")

    def say(text):
        print(text, flush=True)
        log.write(text + "\n")
        log.flush()

    exe = PACK / "bin" / "voxray_bench"
    env = dict(os.environ)
    env["LD_LIBRARY_PATH"] = str(PACK / "lib")
    missing = subprocess.run(["ldd", str(exe)], capture_output=True, text=True, env=env).stdout
    if "not found" in missing:
        env["LD_LIBRARY_PATH"] += ":" + str(PACK / "lib-fallback")
        say("using the carried libstdc++ / libgcc_s: " + " ".join(l.split()[0] for l in missing.splitlines() if "not found" in l))
    if Path(NVIDIA_EGL_VENDOR).exists():
        env.setdefault("__EGL_VENDOR_LIBRARY_FILENAMES", NVIDIA_EGL_VENDOR)
    for probe in (["nvidia-smi", "--query-gpu=name,driver_version,memory.total", "--format=csv,noheader"],
                  ["sh", "-c", "grep -m1 'model name' /proc/cpuinfo; nproc; ldd --version | head -1"]):
        try:
            say(subprocess.run(probe, capture_output=True, text=True, timeout=60).stdout.strip())
        except (OSError, subprocess.TimeoutExpired) as e:
            say(f"{probe[0]}: {e}")
    results = open(out / "runs.jsonl", "w")
    for renderer, frames in (("gl", args.frames), ("cpu", args.cpu_frames)):
        for name in SCENES:
            cmd = [str(exe), str(PACK / "scenes" / f"{name}.json"), "--renderer", renderer, "--size", args.size,
                   "--frames", str(frames), "--warmup", str(args.warmup)]
            if renderer == "gl":
                cmd += ["-o", str(out / f"{name}-gl.png")]
            start = time.monotonic()
            try:
                done = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=240)
            except subprocess.TimeoutExpired:
                done = subprocess.CompletedProcess(cmd, "timed out after 240 s", "", "")
            if done.returncode != 0:
                say(f"{name} {renderer}: failed ({done.returncode}): {done.stderr.strip()}")
                if renderer == "gl" and name == SCENES[0]:
                    fail("the first GL run failed; not going on (log.txt)")
                continue
            line = json.loads(done.stdout.strip().splitlines()[-1])
            line["scene_name"] = name
            results.write(json.dumps(line) + "\n")
            results.flush()
            say(f"{name} {renderer}: median {line['median_ms']:.2f} ms, {line['samples_per_second'] / 1e9:.2f} G samples/s, "
                f"peak RSS {line['max_rss_mib']:.0f} MiB ({time.monotonic() - start:.0f} s) {line['gl_renderer']}")
            if renderer == "gl" and "NVIDIA" not in line["gl_renderer"] and not args.any_gl:
                fail(f"the GL runs went to {line['gl_renderer']!r}, not to the NVIDIA driver; not going on")


def report(args):
    sys.path.insert(0, str(HERE))
    import run_bench  # numpy and VTK's PNG reader: here, not on the device

    got = Path(args.dir)
    runs = [json.loads(line) for line in (got / "runs.jsonl").read_text().splitlines() if line.strip()]
    exe = Path(args.build).resolve() / "voxray_bench"
    cache = Path(args.build).resolve() / "bench-cache"
    cache.mkdir(parents=True, exist_ok=True)
    work = Path(args.build).resolve() / "device-report"
    work.mkdir(parents=True, exist_ok=True)
    by = {(r["scene_name"], r["renderer"]): r for r in runs}
    gl_name = next((r["gl_renderer"] for r in runs if r["renderer"] == "gl"), "?")
    log_text = (got / "log.txt").read_text() if (got / "log.txt").exists() else ""
    lines = [
        "# voxray's GL renderer on an NVIDIA GPU",
        "",
        f"Made by `bench/device_bench.py` (run there, report here). GL: {gl_name}. "
        f"That machine: {' / '.join(l for l in log_text.splitlines()[:3] if l)}.",
        "",
        "| scene | size | gl ms | gl G samples/s | cpu ms there (threads) | gl peak RSS MiB | PSNR dB gl / cpu here, "
        "against the reference | PSNR dB gl against cpu here |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name in SCENES:
        gl = by.get((name, "gl"))
        if not gl:
            lines.append(f"| {name} | — | failed (log.txt) | | | | | |")
            continue
        size = f"{gl['width']}x{gl['height']}"
        scene = HERE / "scenes" / f"{name}.json"
        reference = run_bench.reference_image(exe, scene, size, cache)
        mine = work / f"{name}-{size}-cpu.png"
        run_bench.run_json([str(exe), str(scene), "--renderer", "cpu", "--size", size, "--frames", "1", "--warmup", "0",
                            "-o", str(mine)])
        ref_rgb, gl_rgb, cpu_rgb = (run_bench.read_rgb(p) for p in (reference, got / f"{name}-gl.png", mine))
        cpu = by.get((name, "cpu"))
        cpu_cell = f"{cpu['median_ms']:.1f} ({cpu['threads']})" if cpu else "—"
        lines.append(
            f"| {name} | {size} | {gl['median_ms']:.2f} | {gl['samples_per_second'] / 1e9:.2f} | {cpu_cell} | "
            f"{gl['max_rss_mib']:.0f} | {run_bench.fmt_psnr(run_bench.psnr(gl_rgb, ref_rgb))} / "
            f"{run_bench.fmt_psnr(run_bench.psnr(cpu_rgb, ref_rgb))} | {run_bench.fmt_psnr(run_bench.psnr(gl_rgb, cpu_rgb))} |")
    lines += ["", "gl ms: the median of the timed frames after the warm-up, each the render and the read-back of the "
              "image, as in bench/RESULTS.md. The reference: voxray cpu at step 0.125 with 16 jittered frames, "
              "rendered here (bench/README.md)."]
    Path(args.output).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="verb", required=True)
    p = sub.add_parser("pack")
    p.add_argument("build", nargs="?", default="build")
    r = sub.add_parser("run")
    r.add_argument("--size", default="1920x1080")
    r.add_argument("--frames", type=int, default=20)
    r.add_argument("--cpu-frames", type=int, default=5)
    r.add_argument("--warmup", type=int, default=2)
    r.add_argument("--any-gl", action="store_true", help="go on on an OpenGL that is not NVIDIA's (a dry run here)")
    q = sub.add_parser("report")
    q.add_argument("dir")
    q.add_argument("build", nargs="?", default="build")
    q.add_argument("--output", default=str(HERE / "RESULTS-nvidia.md"))
    args = ap.parse_args()
    {"pack": pack, "run": run, "report": report}[args.verb](args)


if __name__ == "__main__":
    main()
