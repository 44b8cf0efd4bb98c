"""diagnose.py: cost-volume share and flow-by-magnitude on analytic cases."""

import os
import sys
import unittest

import numpy as np
import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import diagnose  # noqa: E402
from dlf_torch import trainer  # noqa: E402
from dlf_torch.model import DECODER_LEVELS, DeepLiDARFlow  # noqa: E402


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
            for w, sl in trainer.cost_volume_kernels(net):
                w[:, sl] = 0
        self.assertTrue(all(v == 0 for v in diagnose.cost_volume_share(net, x).values()))

    def test_share_scales_with_the_cost_volume_kernels(self):
        net, x = tiny_net(), noise_input()
        a = diagnose.cost_volume_share(net, x)
        with torch.no_grad():
            for w, sl in trainer.cost_volume_kernels(net):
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


if __name__ == "__main__":
    unittest.main()
