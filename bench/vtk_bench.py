#!/usr/bin/python3
"""Renders a voxray scene with VTK (Debian python3-vtk9) and times it, for the
side-by-side benchmark. Same volume, camera, transfer function, sample distance,
image size and jitter as voxray; prints one JSON line like voxray_bench.

    xvfb-run -a bench/vtk_bench.py SCENE.json --mapper gpu|fixed [--frames N] [--size WxH] [-o OUT.png]

Only what both renderers share is translated: points transfer functions (or a preset
holding one), composite/mip, perspective camera, unshaded (VTK's shading model differs
from DESIGN.md §5, so shaded timings would not compare like with like)."""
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


def read_nrrd_gzip(path):
    """Reads the NRRD files voxray's bench uses (gzip or raw, uchar/short) into numpy.
    vtkNrrdReader in VTK 9.1 reads raw encoding only, so the header is parsed here."""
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
    array = np.frombuffer(data, dtype=types[fields["type"]]).reshape(sizes[::-1])
    dirs = fields["space directions"].replace("(", " ").replace(")", " ").replace(",", " ").split()
    spacing = [float(dirs[0]), float(dirs[4]), float(dirs[8])]
    origin = [float(x) for x in fields.get("space origin", "(0,0,0)").strip("()").split(",")]
    return array, spacing, origin


def load_tf(scene):
    tf = scene.get("tf", {})
    if tf.get("type") == "preset":
        tf = json.loads((ROOT / "presets" / (tf["preset"] + ".json")).read_text())["tf"]
    return tf


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scene")
    ap.add_argument("--mapper", choices=["gpu", "fixed"], default="gpu")
    ap.add_argument("--frames", type=int, default=7)
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--size", default="")
    ap.add_argument("--threads", type=int, default=0)
    ap.add_argument("-o", "--output", default="")
    args = ap.parse_args()

    scene_path = Path(args.scene).resolve()
    scene = json.loads(scene_path.read_text())
    array, spacing, origin = read_nrrd_gzip(scene_path.parent / scene["volume"]["path"])
    width = scene.get("image", {}).get("width", 512)
    height = scene.get("image", {}).get("height", 512)
    if args.size:
        width, height = (int(x) for x in args.size.split("x"))

    image = vtk.vtkImageData()
    image.SetDimensions(array.shape[2], array.shape[1], array.shape[0])
    image.SetSpacing(spacing)
    image.SetOrigin(origin)
    image.GetPointData().SetScalars(numpy_support.numpy_to_vtk(array.ravel(), deep=True))

    tf = load_tf(scene)
    color = vtk.vtkColorTransferFunction()
    for v, r, g, b in tf["color_points"]:
        color.AddRGBPoint(v, r, g, b)
    opacity = vtk.vtkPiecewiseFunction()
    for v, a in tf["opacity_points"]:
        opacity.AddPoint(v, a)

    prop = vtk.vtkVolumeProperty()
    prop.SetColor(color)
    prop.SetScalarOpacity(opacity)
    prop.SetInterpolationTypeToLinear()
    prop.ShadeOff()
    smallest = min(spacing)
    prop.SetScalarOpacityUnitDistance(smallest)  # voxray's default tf.unit_distance

    render = scene.get("render", {})
    step = render.get("step", 0.5) * smallest
    if args.mapper == "gpu":
        mapper = vtk.vtkGPUVolumeRayCastMapper()
        mapper.SetUseJittering(1 if render.get("jitter", True) else 0)
    else:
        mapper = vtk.vtkFixedPointVolumeRayCastMapper()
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
    if render.get("mode", "composite") == "mip":
        mapper.SetBlendModeToMaximumIntensity()
    else:
        mapper.SetBlendModeToComposite()

    volume = vtk.vtkVolume()
    volume.SetMapper(mapper)
    volume.SetProperty(prop)
    renderer = vtk.vtkRenderer()
    renderer.AddVolume(volume)
    renderer.SetBackground(0, 0, 0)
    cam = scene.get("camera", {})
    camera = renderer.GetActiveCamera()
    camera.SetPosition(cam["position"])
    camera.SetFocalPoint(cam["target"])
    camera.SetViewUp(cam["up"])
    camera.SetViewAngle(cam.get("fov_deg", 30))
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

    if args.output:
        grab = vtk.vtkWindowToImageFilter()
        grab.SetInput(window)
        grab.ReadFrontBufferOff()
        writer = vtk.vtkPNGWriter()
        writer.SetFileName(args.output)
        writer.SetInputConnection(grab.GetOutputPort())
        writer.Write()

    print(json.dumps({"renderer": "vtk-" + args.mapper, "scene": args.scene, "width": width, "height": height,
                      "frames": args.frames, "ms": times, "median_ms": statistics.median(times),
                      "gl_renderer": window.ReportCapabilities().split("OpenGL renderer string:")[-1].split("\n")[0].strip()
                      if args.mapper == "gpu" else "", "vtk": vtk.vtkVersion.GetVTKVersion()}))


if __name__ == "__main__":
    sys.exit(main())
