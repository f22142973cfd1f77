"""Object-centred depth images: shape, range, object types differ."""

import numpy as np

from symjax.sim.depth import depth_images
from symjax.sim.objects import NOVEL, SEEN
from symjax.sim.scene import build_scene


def test_depth_images_shape_range_and_objects_differ(sim_cfg):
    imgs = {}
    for name in SEEN + NOVEL:
        scene = build_scene(name)
        qpos = np.stack([scene.home_qpos([0.6, 0.05]), scene.home_qpos([0.7, -0.1])])
        img = depth_images(scene, qpos, sim_cfg.camera_height, 64, sim_cfg.camera_fovy)
        assert img.shape == (2, 64, 64) and img.dtype == np.float32
        # the table at the camera height, the object closer; nothing beyond the table
        assert np.isclose(img.max(), sim_cfg.camera_height, atol=1e-4)
        assert img.min() < sim_cfg.camera_height - 0.01 and img.min() > 0.2
        np.testing.assert_allclose(img[0], img[1], atol=2e-3)  # object-centred: placement-free
        imgs[name] = img[0]
    names = list(imgs)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            if {a, b} == {"ball", "cylinder"}:  # same footprint, different profile
                assert np.abs(imgs[a] - imgs[b]).max() > 0.005
            else:
                assert np.abs(imgs[a] - imgs[b]).max() > 0.01, (a, b)
