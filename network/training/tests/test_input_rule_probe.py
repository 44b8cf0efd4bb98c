"""experiments/input_rule_probe.py: its variants against the plain prediction on cases where
the answer is known."""

import os
import sys
import unittest

import numpy as np
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:0] = [HERE, os.path.join(HERE, ".."), os.path.join(HERE, "..", "experiments")]
from dlf_torch import preprocess  # noqa: E402
from dlf_torch.model import TRAINED_PREPROCESSING, DeepLiDARFlow, Widths  # noqa: E402
import input_rule_probe as probe  # noqa: E402


def tiny_model():
    w = Widths(pyramid=[4, 4, 4, 4, 4, 4], fusion_depth=2, fusion_out=4,
               estimator=[4, 4, 4, 4, 4], context=[4, 4, 4, 4, 4, 4])
    m = DeepLiDARFlow(w).init_weights_(torch.Generator().manual_seed(3), 0.1).eval()
    m.preprocessing = dict(TRAINED_PREPROCESSING)
    return m


def pair(h, w, seed=0):
    rng = np.random.default_rng(seed)
    ims = [rng.integers(0, 256, (h, w, 3)).astype(np.uint8) for _ in range(2)]
    lid = [np.where(rng.random((h, w)) < 0.05, 20.0 + 10 * rng.random((h, w)), 0.0)
           .astype(np.float32) for _ in range(2)]
    return ims[0], ims[1], lid[0], lid[1]


class InputRuleProbeTest(unittest.TestCase):
    def test_no_padding_and_no_resize_on_a_multiple_of_64(self):
        m = tiny_model()
        im0, im1, l0, l1 = pair(64, 128)
        plain = preprocess.predict(m, im0, im1, l0, l1)
        v = probe.variants(m, im0, im1, l0, l1)
        for name in ("file", "input-units", "network-units", "network-units+dd", "pad-zero",
                     "pad-edge", "pad-reflect-centre"):
            np.testing.assert_allclose(v[name], plain, rtol=0, atol=1e-5, err_msg=name)

    def test_padding_cuts_back_to_the_frame_and_rescale_follows_the_resize(self):
        m = tiny_model()
        im0, im1, l0, l1 = pair(70, 140, 1)
        v = probe.variants(m, im0, im1, l0, l1)
        for name, p in v.items():
            self.assertEqual(p.shape, (70, 140, 4), name)
            self.assertTrue(np.isfinite(p).all(), name)
        np.testing.assert_allclose(v["network-units"][..., 0],
                                   v["input-units"][..., 0] * 140 / 128, rtol=1e-6)
        np.testing.assert_array_equal(v["file"], v["network-units"])
        # d1 - d0 follows u's gain in the +dd variant only.
        dd = v["network-units+dd"]
        np.testing.assert_allclose(dd[..., 3] - dd[..., 2],
                                   (v["input-units"][..., 3] - v["input-units"][..., 2])
                                   * 140 / 128, rtol=1e-5, atol=1e-6)

    def test_mirroring_a_mirrored_pair_gives_the_plain_estimate_mirrored(self):
        m = tiny_model()
        im0, im1, l0, l1 = pair(64, 128, 2)
        prep = m.preprocessing
        back = probe.mirrored(m, im0[:, ::-1], im1[:, ::-1], l0[:, ::-1], l1[:, ::-1], prep)
        plain = preprocess.predict(m, im0, im1, l0, l1)[:, ::-1].copy()
        plain[..., 0] *= -1
        np.testing.assert_allclose(back, plain, rtol=0, atol=1e-5)


if __name__ == "__main__":
    unittest.main()
