"""experiments/pseudo_label_probe.py: its label reader, its loss on a known case and its loop."""

import os
import shutil
import sys
import tempfile
import unittest

import numpy as np
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:0] = [HERE, os.path.join(HERE, ".."), os.path.join(HERE, "..", "experiments")]
import fake_kitti  # noqa: E402
import pseudo_label_probe as probe  # noqa: E402
from dlf_torch import preprocess  # noqa: E402
from test_input_rule_probe import pair, tiny_model  # noqa: E402


class PseudoLabelProbeTest(unittest.TestCase):
    def test_labels_are_read_as_four_channels_with_their_mask(self):
        with tempfile.TemporaryDirectory() as root:
            fake_kitti.make_dataset(root, count=1, h=8, w=16)
            for src, dst in (("flow_occ", "flow"), ("disp_occ_0", "disp_0"),
                             ("disp_occ_1", "disp_1")):
                shutil.copytree(os.path.join(root, src), os.path.join(root, "labels", dst))
            label, mask = probe.read_labels(os.path.join(root, "labels"), "000000")
        self.assertEqual(tuple(label.shape), (1, 4, 8, 16))
        np.testing.assert_allclose(label[0, 0, 1:].numpy(), 1.5)
        np.testing.assert_allclose(label[0, 1, 1:].numpy(), -0.25)
        np.testing.assert_allclose(label[0, 3] - label[0, 2], 0.5, atol=1 / 128)
        self.assertFalse(bool(mask[0, 0, 0, 0]))  # the fake set's invalid flow pixel
        self.assertEqual(int(mask.sum()), 8 * 16 - 1)

    def test_loss_of_the_networks_own_output_is_the_penalty_floor(self):
        m = tiny_model()
        im0, im1, l0, l1 = pair(64, 128)
        with torch.no_grad():
            own = torch.from_numpy(preprocess.predict(m, im0, im1, l0, l1)).permute(2, 0, 1)[None]
            mask = torch.ones(1, 1, 64, 128, dtype=torch.bool)
            floor = probe.pseudo_label_loss(m, (im0, im1, l0, l1), own, mask)
            off = own.clone()
            off[:, 2] += 0.99  # d0 off by 0.99 px: (0.99 + 0.01)^0.4 = 1
            one = probe.pseudo_label_loss(m, (im0, im1, l0, l1), off, mask)
        self.assertAlmostEqual(float(floor), 0.01 ** 0.4, places=4)
        self.assertAlmostEqual(float(one), 1.0, places=4)

    def test_the_loop_fits_the_adapted_frame_and_scores_both_sets(self):
        torch.manual_seed(0)
        m = tiny_model()
        im0, im1, l0, l1 = pair(64, 128, seed=1)
        gt = np.zeros((64, 128, 4), np.float32)
        gt[..., 0], gt[..., 2], gt[..., 3] = 2.0, 20.0, 21.0
        valid = np.ones((64, 128), bool)
        frames = {"a": (im0, im1, l0, l1, gt, valid)}
        label = torch.from_numpy(gt).permute(2, 0, 1)[None]
        labels = {"a": (label, torch.ones(1, 1, 64, 128, dtype=torch.bool))}
        before = float(probe.pseudo_label_loss(m, frames["a"], *labels["a"]))
        table = probe.run(m, frames, labels, ["a"], [], steps=30, lr=3e-3, score_every=10,
                          log=lambda _: None)
        after = float(probe.pseudo_label_loss(m, frames["a"], *labels["a"]))
        self.assertEqual([t[0] for t in table], [0, 10, 20, 30])
        self.assertLess(after, 0.5 * before)
        self.assertTrue(np.isnan(table[-1][2]["SF"]))  # no held-out frame


if __name__ == "__main__":
    unittest.main()
