"""experiments/diagnose.py: cost-volume share, matching accuracy and flow-by-magnitude on analytic cases."""

import math
import os
import sys
import unittest

import numpy as np
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:0] = [os.path.join(HERE, ".."), os.path.join(HERE, "..", "experiments")]

import diagnose  # noqa: E402
from dlf_torch import ops, trainer  # noqa: E402
from dlf_torch.model import DECODER_LEVELS, DeepLiDARFlow, Widths  # noqa: E402


def tiny_net(seed=0):
    return DeepLiDARFlow(trainer.WIDTH_PRESETS["tiny"]).init_weights_(
        torch.Generator().manual_seed(seed)).eval()


def noise_input(h=128, w=192, seed=1):
    g = torch.Generator().manual_seed(seed)
    return torch.rand(1, 2, h, w, 4, generator=g) - 0.5


class DiagnoseTest(unittest.TestCase):
    def test_share_is_zero_without_cost_volume_kernels_and_positive_with(self):
        net, x = tiny_net(), noise_input()
        share = diagnose.cost_volume_share(net, x)
        self.assertEqual(sorted(share), sorted(DECODER_LEVELS))
        self.assertTrue(all(v > 0 for v in share.values()), share)
        with torch.no_grad():
            for w, sl in net.cost_volume_kernels():
                w[:, sl] = 0
        self.assertTrue(all(v == 0 for v in diagnose.cost_volume_share(net, x).values()))

    def test_share_scales_with_the_cost_volume_kernels(self):
        net, x = tiny_net(), noise_input()
        a = diagnose.cost_volume_share(net, x)
        with torch.no_grad():
            for w, sl in net.cost_volume_kernels():
                w[:, sl] *= 4
        b = diagnose.cost_volume_share(net, x)
        for lv in DECODER_LEVELS:
            self.assertAlmostEqual(b[lv] / a[lv], 4.0, places=4)

    def test_flow_by_magnitude_bins(self):
        gt = np.zeros((1, 4, 4), np.float32)
        gt[0, :, 0] = [1.0, 2.0, 30.0, 200.0]  # u only
        pred = gt.copy()
        pred[0, 3, 0] = 150.0                   # 50 px off at 200 px: an outlier
        pred[0, 2, 0] = 31.0                    # 1 px off: not an outlier
        rows = diagnose.flow_by_magnitude(pred, gt, np.ones((1, 4), bool))
        self.assertEqual([(r[0], r[1]) for r in rows], [(0, 5), (20, 40), (160, float("inf"))])
        (_, _, p0, e0, z0, f0), (_, _, p1, e1, z1, f1), (_, _, p2, e2, z2, f2) = rows
        self.assertEqual((p0, p1, p2), (50.0, 25.0, 25.0))
        self.assertEqual((e0, z0, f0), (0.0, 1.5, 0.0))
        self.assertEqual((e1, z1, f1), (1.0, 30.0, 0.0))
        self.assertEqual((e2, z2, f2), (50.0, 200.0, 100.0))

    def test_bad_weights_path_is_an_error(self):
        self.assertEqual(diagnose.main(["--weights", "/nonexistent.safetensors",
                                        "--data", "/nonexistent"]), 2)

    def test_matching_accuracy_with_planted_shifted_features(self):
        """Frame t+1's features are frame t's shifted by the ground-truth flow on every level's
        grid, and the zero-initialised estimators never warp: the cost volume peaks at the truth
        wherever the shifted content is inside the image, and nowhere else."""
        h, w, u = 128, 256, 16.0   # u = 16 px: 4, 2, 1, 0.5 and 0.25 px at levels 2..6
        net = DeepLiDARFlow(Widths(pyramid=(4,) * 6, fusion_depth=2, fusion_out=64,
                                   estimator=(4,) * 5, context=(4,) * 6)).eval()  # all zero
        g = torch.Generator().manual_seed(3)
        feats = {0: [], 1: []}
        shifts = {}
        for lv in DECODER_LEVELS:
            f = torch.randn(1, 64, h >> lv, w >> lv, generator=g)
            s = int(round(u / 2 ** lv))   # torch.round: 0.5 -> 0 (half to even)
            shifts[lv] = s
            f2 = torch.zeros_like(f)      # f2[x + s] = f[x]
            f2[..., s:] = f[..., :f.shape[3] - s] if s else f
            feats[0].append(f)
            feats[1].append(f2)
        net.guidance = lambda _rgb, _disp, frame: feats[frame]
        gt = np.zeros((h, w, 4), np.float32)
        gt[..., 0] = u
        valid = np.ones((h, w), bool)
        valid[:, :8] = False          # the first 2 level-2 columns (nearest resize) are invalid
        acc = diagnose.matching_accuracy(net, torch.zeros(1, 2, h, w, 4), gt, valid)
        self.assertEqual(sorted(acc), sorted(DECODER_LEVELS))
        for lv in DECODER_LEVELS:
            wl = w >> lv
            cols = [x for x in range(wl) if x * (w // wl) >= 8]   # valid columns of that grid
            inside = [x for x in cols if x + shifts[lv] < wl]
            in_window, accuracy, _, _ = acc[lv]
            self.assertEqual(in_window, 100.0)
            self.assertAlmostEqual(accuracy, 100.0 * len(inside) / len(cols), places=6)

    def test_patch_descriptor_matches_shifted_texture_and_not_a_flat_image(self):
        rng = np.random.default_rng(2)
        h, w, u = 64, 256, 8                     # 8 px: 2 blocks at level 2, 1 at level 3
        big = (rng.random((h, w + u, 3)) * 255).astype(np.float32)
        image0, image1 = big[:, u:], big[:, :w]  # image1[x + u] = image0[x]
        gt = np.zeros((h, w, 4), np.float32)
        gt[..., 0] = u
        valid = np.ones((h, w), bool)
        acc = diagnose.patch_descriptor_accuracy(image0, image1, gt, valid, levels=(3, 2))
        for lv in (3, 2):
            in_window, accuracy = acc[lv]
            self.assertEqual(in_window, 100.0)
            # every block whose 3x3 neighbourhood and shifted copy are inside: exact match
            wl, s = w >> lv, u >> lv
            self.assertGreaterEqual(accuracy, 100.0 * (wl - s - 2) / wl)
        flat = np.full((h, w, 3), 128.0, np.float32)
        for lv, (in_window, accuracy) in diagnose.patch_descriptor_accuracy(
                flat, flat, gt, valid, levels=(3, 2)).items():
            self.assertEqual((in_window, accuracy), (100.0, 0.0))

    def test_offset_spread_of_a_column_checkerboard(self):
        """F1 = 1, F2w = a * (-1)^x: at a pixel >= 4 from the edge 81 * plane(dy, dx) =
        s * a * (-1)^dx, so 45 offsets give s * a and 36 give -s * a: population std
        a * sqrt(1 - (1/9)^2). On a 1 x 1 grid of constant features only offset (0, 0) is inside
        the image: one value a and 80 zeros, std a * sqrt(80) / 81."""
        a, c, h, w = 3.0, 8, 12, 20
        f1 = torch.ones(1, c, h, w)
        f2w = a * (1 - 2 * (torch.arange(w) % 2)).float().view(1, 1, 1, w).expand(1, c, h, w)
        cv = ops.correlation(f1, f2w)[0]
        self.assertAlmostEqual(diagnose.offset_spread(cv, border=4), a * math.sqrt(80 / 81),
                               places=5)
        self.assertLess(diagnose.offset_spread(cv), a * math.sqrt(80 / 81) - 0.1)  # padding
        one = ops.correlation(torch.ones(1, c, 1, 1), torch.full((1, c, 1, 1), a))[0]
        self.assertAlmostEqual(diagnose.offset_spread(one), a * math.sqrt(80) / 81, places=6)
        self.assertTrue(math.isnan(diagnose.offset_spread(one, border=1)))

    def test_init_preset_weights(self):
        net = diagnose.load_model("init:tiny")
        self.assertEqual(net.widths, trainer.WIDTH_PRESETS["tiny"])
        self.assertFalse(net.training)
        with self.assertRaisesRegex(ValueError, "init:huge: unknown width preset"):
            diagnose.load_model("init:huge")

    def test_feature_cosine_of_independent_and_of_nearly_constant_features(self):
        g = torch.Generator().manual_seed(4)
        iid = torch.randn(1, 64, 32, 64, generator=g)
        self.assertLess(abs(diagnose.feature_cosine(iid)), 0.05)
        # a common vector of norm 8 plus unit-variance noise in 64 channels: cos = 64 / 128
        common = torch.randn(64, generator=g)
        common = 8.0 * common / common.norm()
        nearly = common.view(1, 64, 1, 1) + torch.randn(1, 64, 32, 64, generator=g)
        self.assertAlmostEqual(diagnose.feature_cosine(nearly), 0.5, delta=0.03)
        self.assertAlmostEqual(diagnose.feature_cosine(common.view(1, 64, 1, 1).expand(
            1, 64, 8, 8).contiguous()), 1.0, places=5)


if __name__ == "__main__":
    unittest.main()
