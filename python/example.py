"""Renders the bundled chest CT from Python, and a volume made with numpy.

Run from the repository root after ./scripts/build:
    PYTHONPATH=build/python /usr/bin/python3 python/example.py
"""
import numpy as np

import voxray

chest = voxray.load("data/lidc2-chest-ct.nrrd")
print(chest, chest.spacing, chest.range)

image = voxray.render(chest, {
    "camera": {"position": [180, 900, 166], "target": [180, 180, 166], "up": [0, 0, -1]},
    "tf.type": "preset", "tf.preset": "ct-8bit",
    "shading.enabled": True,
    "image.width": 384, "image.height": 384,
})
print(image.shape, image.dtype)
voxray.save_png("out/python-chest.png", image)

# A numpy array (nz, ny, nx) is wrapped without a copy: a ball of radius 20 voxels.
z, y, x = np.mgrid[0:64, 0:64, 0:64].astype(np.float32)
ball = voxray.Volume(40 - np.sqrt((x - 32) ** 2 + (y - 32) ** 2 + (z - 32) ** 2), spacing=(1, 1, 1))
print(ball, "borrowed:", ball.borrowed)
voxray.save_png("out/python-ball.png", voxray.render(ball, {
    "render.mode": "isosurface", "render.iso_value": 20, "shading.enabled": True,
    "image.width": 256, "image.height": 256,
}))
