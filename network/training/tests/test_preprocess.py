"""Preprocessing (reference-network.md 1.1-1.4) and the FORMAT.md input-size rules."""

import os
import sys
import unittest

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from dlf_torch import preprocess as pp  # noqa: E402
from dlf_torch.model import FT3D_PREPROCESSING, KITTI_PREPROCESSING, DeepLiDARFlow  # noqa: E402
from dlf_torch.model import TRAINED_PREPROCESSING  # noqa: E402
from dlf_torch.model import Widths  # noqa: E402


class NormalizeTest(unittest.TestCase):
    def test_hand_values(self):
        img = np.zeros((1, 3, 3), np.uint8)
        img[0, 0] = (255, 0, 51)
        disp = np.array([[48.149, 0.0, np.nan]])
        x = pp.normalize_frame(img, disp, KITTI_PREPROCESSING)
        self.assertEqual(x.dtype, np.float32)
        self.assertEqual(x.shape, (1, 3, 4))
        np.testing.assert_allclose(x[0, 0, :3], [1 - 0.3791041, -0.39846687, 0.2 - 0.38367166],
                                   rtol=1e-6)
        self.assertAlmostEqual(float(x[0, 0, 3]), (48.149 - 28.1591) / 19.9899, places=6)
        self.assertEqual(float(x[0, 1, 3]), 0.0)  # missing
        self.assertEqual(float(x[0, 2, 3]), 0.0)  # NaN -> missing

    def test_negative_disparity_missing_and_rgba(self):
        img = np.full((2, 2, 4), 128, np.uint8)  # RGBA: alpha dropped
        x = pp.normalize_frame(img, np.full((2, 2), -3.0), FT3D_PREPROCESSING)
        self.assertEqual(x.shape, (2, 2, 4))
        self.assertTrue(np.all(x[..., 3] == 0))
        self.assertAlmostEqual(float(x[0, 0, 2]), 128 / 255 - 0.36796424, places=6)

    def test_bad_inputs(self):
        with self.assertRaisesRegex(ValueError, "uint8"):
            pp.normalize_frame(np.zeros((2, 2, 3), np.float32), np.zeros((2, 2)))
        with self.assertRaisesRegex(ValueError, "does not match"):
            pp.normalize_frame(np.zeros((2, 2, 3), np.uint8), np.zeros((2, 3)))
        with self.assertRaisesRegex(ValueError, r"\[H, W, 3\]"):
            pp.normalize_frame(np.zeros((2, 2), np.uint8), np.zeros((2, 2)))


class SizeRuleTest(unittest.TestCase):
    def test_resize64(self):
        self.assertEqual(pp.network_size(375, 1242, "resize64"), ((384, 1216), (0, 0)))
        self.assertEqual(pp.network_size(150, 300, "resize64"), ((128, 320), (0, 0)))
        self.assertEqual(pp.network_size(20, 30, "resize64"), ((64, 64), (0, 0)))
        self.assertEqual(pp.network_size(96, 160, "resize64"), ((128, 192), (0, 0)))  # halves up

    def test_crop64(self):
        self.assertEqual(pp.network_size(540, 960, "crop64"), ((512, 960), (14, 0)))
        self.assertEqual(pp.network_size(130, 200, "crop64"), ((128, 192), (1, 4)))
        with self.assertRaisesRegex(ValueError, "at least 64"):
            pp.network_size(63, 200, "crop64")
        with self.assertRaisesRegex(ValueError, "unknown input rule"):
            pp.network_size(64, 64, "stretch")

    def test_prepare_frame_resize_keeps_sparse_values(self):
        img = np.zeros((150, 300, 3), np.uint8)
        disp = np.zeros((150, 300), np.float32)
        # Output row 127 reads floor(127 * 150/128) = 148; col 319 reads floor(319 * 0.9375) = 299.
        disp[148, 299] = 40.0
        disp[149, 0] = 50.0    # row 149 is never read (dropped)
        disp[0, 1] = 30.0      # col 1 is read by output col 2 only (floor(2 * 0.9375) = 1)
        x = pp.prepare_frame(img, disp, KITTI_PREPROCESSING)
        self.assertEqual(x.shape, (128, 320, 4))
        self.assertAlmostEqual(float(x[127, 319, 3]), (40 - 28.1591) / 19.9899, places=5)
        self.assertAlmostEqual(float(x[0, 2, 3]), (30 - 28.1591) / 19.9899, places=5)
        self.assertEqual(float(x[0, 1, 3]), 0.0)  # floor(1 * 0.9375) = 0
        vals = np.unique(x[..., 3])
        self.assertEqual(len(vals), 3)  # never blended: only 0 and the two samples

    def test_prepare_frame_crop(self):
        img = np.zeros((130, 200, 3), np.uint8)
        img[1, 4] = 255
        x = pp.prepare_frame(img, np.zeros((130, 200)), FT3D_PREPROCESSING)
        self.assertEqual(x.shape, (128, 192, 4))
        self.assertAlmostEqual(float(x[0, 0, 0]), 1 - 0.424101, places=6)


class PredictTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        w = Widths(pyramid=[4, 4, 4, 4, 4, 4], fusion_depth=2, fusion_out=4,
                   estimator=[4, 4, 4, 4, 4], context=[4, 4, 4, 4, 4, 4])
        cls.model = DeepLiDARFlow(w).init_weights_(torch.Generator().manual_seed(0), 0.1)
        rng = np.random.default_rng(0)
        cls.images = [rng.integers(0, 256, (70, 140, 3)).astype(np.uint8) for _ in range(2)]
        cls.disps = [np.where(rng.random((70, 140)) < 0.05, 30.0, 0.0) for _ in range(2)]

    def test_resize64_matches_manual_pipeline(self):
        sf = pp.predict(self.model, self.images[0], self.images[1], *self.disps)
        self.assertEqual(sf.shape, (70, 140, 4))
        self.assertTrue(np.all(np.isfinite(sf)))
        x = pp.prepare_input(self.images[0], self.images[1], *self.disps)
        self.assertEqual(x.shape, (1, 2, 64, 128, 4))
        with torch.no_grad():
            ref = self.model(torch.from_numpy(x), output_size=(70, 140)).output[0].numpy()
        np.testing.assert_array_equal(sf, ref)

    def test_crop64_nan_outside(self):
        sf = pp.predict(self.model, self.images[0], self.images[1], *self.disps,
                        prep=FT3D_PREPROCESSING)
        # 70x140 -> 64x128 at offsets (3, 6).
        inside = np.zeros((70, 140), bool)
        inside[3:67, 6:134] = True
        self.assertTrue(np.all(np.isfinite(sf[inside])))
        self.assertTrue(np.all(np.isnan(sf[~inside])))

    def test_network_pixel_flow_is_rescaled(self):
        # 70x140 -> 64x128: u scales by 140 / 128, v by 70 / 64; d0, d1 stay.
        a = pp.predict(self.model, self.images[0], self.images[1], *self.disps,
                       prep=KITTI_PREPROCESSING)
        b = pp.predict(self.model, self.images[0], self.images[1], *self.disps,
                       prep=TRAINED_PREPROCESSING)
        self.assertGreater(np.abs(a[..., :2]).max(), 1e-4)
        np.testing.assert_allclose(b[..., 0], a[..., 0] * (140 / 128), rtol=1e-6, atol=0)
        np.testing.assert_allclose(b[..., 1], a[..., 1] * (70 / 64), rtol=1e-6, atol=0)
        np.testing.assert_array_equal(b[..., 2:], a[..., 2:])
        self.assertEqual(pp.flow_gain(64, 128, TRAINED_PREPROCESSING), (1.0, 1.0))
        self.assertEqual(pp.flow_gain(70, 140, KITTI_PREPROCESSING), (1.0, 1.0))
        self.assertEqual(pp.flow_gain(70, 140, dict(FT3D_PREPROCESSING, flow_units="network")),
                         (1.0, 1.0))
        # Batched torch tensors (dlf-adapt's losses) get the same gains.
        t = torch.from_numpy(np.ascontiguousarray(a[None]))
        np.testing.assert_allclose(pp.to_input_pixels(t, TRAINED_PREPROCESSING)[0].numpy(), b,
                                   rtol=1e-6, atol=0)

    def test_model_preprocessing_is_the_default(self):
        m = DeepLiDARFlow(self.model.widths)
        m.load_state_dict(self.model.state_dict())
        m.preprocessing = dict(TRAINED_PREPROCESSING)
        np.testing.assert_array_equal(
            pp.predict(m, self.images[0], self.images[1], *self.disps),
            pp.predict(m, self.images[0], self.images[1], *self.disps,
                       prep=TRAINED_PREPROCESSING))

    def test_mismatched_images(self):
        with self.assertRaisesRegex(ValueError, "differ in shape"):
            pp.predict(self.model, self.images[0], self.images[1][:64], *self.disps)


if __name__ == "__main__":
    unittest.main()
