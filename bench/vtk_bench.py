#!/usr/bin/python3
"""Renders a voxray scene with VTK (Debian python3-vtk9) and times it, for the
side-by-side benchmark. Same volume, world placement, camera, transfer function,
shading terms, sample distance, image size and jitter as voxray; prints one JSON line
like voxray_bench (per-frame ms, median, peak resident memory).

    xvfb-run -a bench/vtk_bench.py SCENE.json --mapper gpu|fixed [--frames N] [--size WxH] [-o OUT.png]

Translated: NRRD (gzip or raw) and NIfTI volumes; points transfer functions (or a
preset holding one); composite, MIP and isosurface; perspective camera; gradient
shading with a headlight (VTK's default light). vtkFixedPointVolumeRayCastMapper has
no isosurface blend mode: there an isosurface is emulated by compositing with a step
opacity (0 below the iso value, 1 from it on) and the colour the TF gives at the iso
value, which stops each ray at the first sample at or above it (no refinement)."""
import argparse
import gzip
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import vtk
from vtk.util import numpy_support

ROOT = Path(__file__).resolve().parent.parent


def read_nrrd(path):
    """Reads the NRRD files voxray's bench uses (gzip or raw, axis-aligned) into a
    vtkImageData. vtkNrrdReader in VTK 9.1 reads raw encoding only, so the header is
    parsed here."""
    blob = Path(path).read_bytes()
    header, _, payload = blob.partition(b"\n\n")
    fields = {}
    for line in header.decode().splitlines()[1:]:
        if ":" in line and not line.startswith("#"):
            k, v = line.split(":", 1)
            fields[k.strip()] = v.strip()
    sizes = [int(s) for s in fields["sizes"].split()]
    types = {"uchar": np.uint8, "unsigned char": np.uint8, "short": np.int16, "ushort": np.uint16, "float": np.float32}
    data = gzip.decompress(payload) if fields.get("encoding") in ("gzip", "gz") else payload
    array = np.frombuffer(data, dtype=types[fields["type"]])
    dirs = fields["space directions"].replace("(", " ").replace(")", " ").replace(",", " ").split()
    spacing = [float(dirs[0]), float(dirs[4]), float(dirs[8])]
    origin = [float(x) for x in fields.get("space origin", "(0,0,0)").strip("()").split(",")]
    image = vtk.vtkImageData()
    image.SetDimensions(sizes)
    image.SetSpacing(spacing)
    image.SetOrigin(origin)
    image.GetPointData().SetScalars(numpy_support.numpy_to_vtk(array, deep=True))
    return image, None


def read_nifti(path):
    """Reads a NIfTI volume. vtkNIFTIImageReader gives the voxels on an index grid
    (spacing = pixdim, origin 0) and keeps the orientation apart, as a matrix from that
    grid to NIfTI's RAS world. voxray renders in that world (sform, else qform), so the
    same matrix goes on the vtkVolume and the scene's camera sees the same thing."""
    reader = vtk.vtkNIFTIImageReader()
    reader.SetFileName(str(path))
    reader.Update()
    header = reader.GetNIFTIHeader()
    if header.GetSFormCode() > 0:
        matrix = reader.GetSFormMatrix()
    elif header.GetQFormCode() > 0:
        matrix = reader.GetQFormMatrix()
    else:
        matrix = None  # plain pixdim scaling: the grid is the world, as in voxray
    return reader.GetOutput(), matrix  # no copy: the peak memory stays VTK's own


def read_volume(path):
    name = path.name.lower()
    if name.endswith(".nii") or name.endswith(".nii.gz"):
        return read_nifti(path)
    if name.endswith(".nrrd"):
        return read_nrrd(path)
    raise SystemExit(f"vtk_bench.py: error: {path}: only .nrrd and .nii/.nii.gz volumes are translated")


def resident_mib():
    """This process's peak resident memory (VmHWM) and, when the peak is now, its private part
    (less the pages mapped from files: the libraries, shared with other processes), else None;
    as voxray_bench reports them. Not resource.getrusage's ru_maxrss: Linux carries that over
    from the parent across fork + exec, so it would report the benchmark driver's size."""
    fields = {}
    for line in Path("/proc/self/status").read_text().splitlines():
        key, _, value = line.partition(":")
        if key in ("VmHWM", "VmRSS", "RssFile"):
            fields[key] = float(value.split()[0]) / 1024.0
    peak = fields.get("VmHWM", 0.0)
    private = peak - fields["RssFile"] if peak - fields.get("VmRSS", 0.0) < 0.5 else None
    return peak, private


def load_tf(scene):
    tf = scene.get("tf", {})
    if tf.get("type") == "preset":
        tf = json.loads((ROOT / "presets" / (tf["preset"] + ".json")).read_text())["tf"]
    if tf.get("type", "points") != "points":
        raise SystemExit("vtk_bench.py: error: only points transfer functions are translated")
    return tf


def build_transfer_functions(tf, mode, iso, data_range):
    """vtkColorTransferFunction and vtkPiecewiseFunction for the scene. For isosurfaces
    both renderers must give the surface the TF colour at the iso value with alpha 1
    (DESIGN.md §5), so the colour is made constant and the opacity 1 (GPU mapper) or a
    step at the iso value (fixed-point mapper's emulation)."""
    color = vtk.vtkColorTransferFunction()
    for v, r, g, b in tf["color_points"]:
        color.AddRGBPoint(v, r, g, b)
    opacity = vtk.vtkPiecewiseFunction()
    if mode != "isosurface":
        for v, a in tf["opacity_points"]:
            opacity.AddPoint(v, a)
        return color, opacity
    rgb = color.GetColor(iso)
    color = vtk.vtkColorTransferFunction()
    color.AddRGBPoint(data_range[0], *rgb)
    color.AddRGBPoint(data_range[1], *rgb)
    lo, hi = data_range
    eps = 1e-3 * (hi - lo)
    opacity.AddPoint(lo, 0.0)
    opacity.AddPoint(iso - eps, 0.0)
    opacity.AddPoint(iso, 1.0)
    opacity.AddPoint(hi, 1.0)
    return color, opacity


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scene")
    ap.add_argument("--mapper", choices=["gpu", "fixed"], default="gpu")
    ap.add_argument("--frames", type=int, default=7)
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--size", default="")
    ap.add_argument("--threads", type=int, default=0)
    ap.add_argument("-o", "--output", default="", help="PNG of the last timed frame")
    args = ap.parse_args()

    scene_path = Path(args.scene).resolve()
    scene = json.loads(scene_path.read_text())
    image, world_matrix = read_volume(scene_path.parent / scene["volume"]["path"])
    width = scene.get("image", {}).get("width", 512)
    height = scene.get("image", {}).get("height", 512)
    if args.size:
        width, height = (int(x) for x in args.size.split("x"))

    render = scene.get("render", {})
    mode = render.get("mode", "composite")
    if mode not in ("composite", "mip", "isosurface"):
        raise SystemExit(f"vtk_bench.py: error: render.mode {mode} is not translated")
    data_range = image.GetScalarRange()
    iso = render.get("iso_value", 0.5 * (data_range[0] + data_range[1]))  # voxray's default
    color, opacity = build_transfer_functions(load_tf(scene), mode, iso, data_range)

    prop = vtk.vtkVolumeProperty()
    prop.SetColor(color)
    prop.SetScalarOpacity(opacity)
    prop.SetInterpolationTypeToLinear()
    spacing = image.GetSpacing()
    smallest = min(spacing)
    prop.SetScalarOpacityUnitDistance(scene.get("tf", {}).get("unit_distance", smallest))
    shading = scene.get("shading", {})
    if shading.get("enabled", False):
        # voxray's defaults (DESIGN.md §4). VTK's default light is a white headlight of
        # intensity 1, like voxray's light.headlight = true.
        prop.ShadeOn()
        prop.SetAmbient(shading.get("ambient", 0.2))
        prop.SetDiffuse(shading.get("diffuse", 0.8))
        prop.SetSpecular(shading.get("specular", 0.0))
        prop.SetSpecularPower(shading.get("shininess", 32.0))
    else:
        prop.ShadeOff()

    step = render.get("step", 0.5) * smallest
    if args.mapper == "gpu":
        mapper = vtk.vtkGPUVolumeRayCastMapper()
        mapper.SetUseJittering(1 if render.get("jitter", True) else 0)
    else:
        mapper = vtk.vtkFixedPointVolumeRayCastMapper()  # no jittering in this mapper
        if args.threads:
            mapper.SetNumberOfThreads(args.threads)
    mapper.SetInputData(image)
    mapper.AutoAdjustSampleDistancesOff()
    mapper.SetSampleDistance(step)
    if args.mapper == "fixed":
        mapper.SetInteractiveSampleDistance(step)
        mapper.SetImageSampleDistance(1.0)
        mapper.SetMinimumImageSampleDistance(1.0)
        mapper.SetMaximumImageSampleDistance(1.0)
    if mode == "mip":
        mapper.SetBlendModeToMaximumIntensity()
    elif mode == "isosurface" and args.mapper == "gpu":
        mapper.SetBlendModeToIsoSurface()
        prop.GetIsoSurfaceValues().SetValue(0, iso)
    else:
        mapper.SetBlendModeToComposite()

    volume = vtk.vtkVolume()
    volume.SetMapper(mapper)
    volume.SetProperty(prop)
    if world_matrix is not None:
        volume.SetUserMatrix(world_matrix)
    renderer = vtk.vtkRenderer()
    renderer.AddVolume(volume)
    # VTK's default two-sided lighting stays on: VTK's GPU normals point up the gradient
    # (voxray's down it, DESIGN.md §5), so with one-sided lighting VTK lights the far
    # side of every surface and the picture goes dark; |N·L| lights the near side.
    background = scene.get("image", {}).get("background", [0, 0, 0, 1])
    renderer.SetBackground(*background[:3])
    cam = scene.get("camera", {})
    camera = renderer.GetActiveCamera()
    camera.SetPosition(cam["position"])
    camera.SetFocalPoint(cam["target"])
    camera.SetViewUp(cam["up"])
    camera.SetViewAngle(cam.get("fov_deg", 30))  # vertical, as voxray's
    renderer.ResetCameraClippingRange()

    window = vtk.vtkRenderWindow()
    window.SetOffScreenRendering(1)
    window.SetSize(width, height)
    window.AddRenderer(renderer)

    times = []
    pixels = vtk.vtkUnsignedCharArray()
    for i in range(args.warmup + args.frames):
        volume.Modified()  # force a new ray cast each frame
        start = time.perf_counter()
        window.Render()
        window.GetRGBACharPixelData(0, 0, width - 1, height - 1, 0, pixels)  # read back, as voxray does
        elapsed = (time.perf_counter() - start) * 1e3
        if i >= args.warmup:
            times.append(elapsed)
    peak, private = resident_mib()  # before the PNG, as voxray_bench reads it

    if args.output:
        # The pixels of the last timed frame (rows bottom-up, as vtkPNGWriter expects),
        # not a fresh render: with jitter a new render would be another picture.
        frame = vtk.vtkImageData()
        frame.SetDimensions(width, height, 1)
        frame.GetPointData().SetScalars(pixels)
        writer = vtk.vtkPNGWriter()
        writer.SetFileName(args.output)
        writer.SetInputData(frame)
        writer.Write()

    gl_renderer = ""
    if args.mapper == "gpu":
        gl_renderer = window.ReportCapabilities().split("OpenGL renderer string:")[-1].split("\n")[0].strip()
    print(json.dumps({"renderer": "vtk-" + args.mapper, "scene": args.scene, "width": width, "height": height,
                      "frames": args.frames, "ms": times, "median_ms": statistics.median(times),
                      "max_rss_mib": peak, "peak_private_mib": private,
                      "gl_renderer": gl_renderer, "vtk": vtk.vtkVersion.GetVTKVersion()}))


if __name__ == "__main__":
    sys.exit(main())
