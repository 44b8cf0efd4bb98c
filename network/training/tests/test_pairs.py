"""Affine training pairs (pairs.py): frame t+1 and the ground truth of a random warp of frame t."""

import math
import os
import sys
import unittest

import cv2
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from dlf_torch import pairs  # noqa: E402


def smooth_texture(h, w, seed):
    """A random RGB texture, blurred so that bilinear sampling is accurate."""
    rng = np.random.default_rng(seed)
    t = rng.uniform(0, 255, size=(h, w, 3)).astype(np.float32)
    return np.clip(cv2.GaussianBlur(t, (0, 0), 2.0) * 3 - 255, 0, 255).astype(np.uint8)


def sample(h=96, w=160, seed=0):
    d0 = np.full((h, w), 30.0, np.float32)
    d0[:10] = 0.0  # no ground truth in the top rows
    gt = np.zeros((h, w, 4), np.float32)
    gt[..., 2] = d0
    return {"image0": smooth_texture(h, w, seed), "image1": np.zeros((h, w, 3), np.uint8),
            "gt": gt, "valid": d0 > 0, "lidar_src0": d0.copy(), "lidar_src1": d0.copy(),
            "name": "synthetic"}


class AffinePairTest(unittest.TestCase):
    def test_flow_maps_frame_t_onto_frame_t1(self):
        s = sample()
        p = pairs.affine_pair(s, np.random.default_rng(1), shift_px=6.0, rot_deg=2.0, scale=0.05)
        h, w = s["valid"].shape
        ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
        mx, my = xs + p["gt"][..., 0], ys + p["gt"][..., 1]
        back = cv2.remap(p["image1"].astype(np.float32), mx, my, cv2.INTER_LINEAR)
        inside = (mx > 1) & (my > 1) & (mx < w - 2) & (my < h - 2)
        err = np.abs(back - s["image0"].astype(np.float32)).mean(axis=2)[inside]
        self.assertGreater(inside.mean(), 0.5)
        self.assertLess(np.median(err), 2.0)
        # A wrong flow (shifted by 2 px) does not map the images onto each other.
        off = cv2.remap(p["image1"].astype(np.float32), mx + 2, my, cv2.INTER_LINEAR)
        self.assertGreater(np.median(np.abs(off - s["image0"].astype(np.float32)).mean(axis=2)[inside]),
                           4 * np.median(err))

    def test_ground_truth_of_the_warp(self):
        s = sample()
        rng = np.random.default_rng(5)
        m = pairs.random_affine(np.random.default_rng(5), 96, 160, 8.0, 3.0, 0.05)
        p = pairs.affine_pair(s, rng, shift_px=8.0, rot_deg=3.0, scale=0.05)
        scale = math.sqrt(abs(np.linalg.det(m[:, :2])))
        y, x = 50, 70  # flow = A p - p
        self.assertAlmostEqual(float(p["gt"][y, x, 0]), m[0, 0] * x + m[0, 1] * y + m[0, 2] - x, places=3)
        self.assertAlmostEqual(float(p["gt"][y, x, 1]), m[1, 0] * x + m[1, 1] * y + m[1, 2] - y, places=3)
        self.assertAlmostEqual(float(p["gt"][y, x, 3]), 30.0 * scale, places=3)
        self.assertTrue(np.all(p["gt"][:10] == 0))
        self.assertFalse(p["valid"][:10].any())
        self.assertTrue(p["valid"][10:].all())
        # The t+1 LiDAR source is frame t's, moved with the warp and scaled by the looming.
        vals = p["lidar_src1"][p["lidar_src1"] > 0]
        np.testing.assert_allclose(vals, 30.0 * scale, rtol=1e-5)
        self.assertEqual(int(s["image1"].max()), 0)  # the input sample is not modified

    def test_bounds_of_the_draw(self):
        rng = np.random.default_rng(0)
        for _ in range(200):
            m = pairs.random_affine(rng, 100, 200, 5.0, 2.0, 0.03)
            s = math.sqrt(abs(np.linalg.det(m[:, :2])))
            self.assertTrue(0.97 - 1e-9 <= s <= 1.03 + 1e-9)
            self.assertLessEqual(abs(math.degrees(math.atan2(m[1, 0], m[0, 0]))), 2.0 + 1e-9)


if __name__ == "__main__":
    unittest.main()
