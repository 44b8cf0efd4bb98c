"""Losses of reference-network.md section 5 on hand-computed cases."""

import math
import os
import sys
import unittest

import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from dlf_torch import losses  # noqa: E402

SIZES = [(1, 1), (2, 2), (4, 4), (8, 8), (16, 16)]  # levels 6..2 of a 64x64 input


def outputs_const(values, batch=2):
    """One constant NHWC output per level; values[l] is a 4-vector (pixels / 20)."""
    return [torch.tensor(v, dtype=torch.float32).view(1, 1, 1, 4).expand(batch, h, w, 4).clone()
            .requires_grad_(True) for v, (h, w) in zip(values, SIZES)]


class MultiscaleLossTest(unittest.TestCase):
    def test_sum_per_image_then_batch_mean(self):
        gt = torch.zeros(2, 64, 64, 4)
        gt[0, ..., 0] = 20.0   # image 0: u = 20 px -> 1 in /20 units, error 1 per pixel
        gt[1, ..., 2] = 40.0   # image 1: d0 = 40 px -> 2, error 2 per pixel
        loss = losses.multiscale_loss(outputs_const([[0, 0, 0, 0]] * 5), gt)
        # sum_l w_l * mean(1 * n_l, 2 * n_l) with n_l = 1, 4, 16, 64, 256 pixels.
        expected = 1.5 * (0.32 * 1 + 0.08 * 4 + 0.02 * 16 + 0.01 * 64 + 0.005 * 256)
        self.assertAlmostEqual(loss.item(), expected, places=4)  # 4.32

    def test_euclidean_norm_over_four_channels(self):
        gt = torch.zeros(1, 64, 64, 4)
        outs = outputs_const([[0.3, 0.4, 0, 0]] * 4 + [[0, 0, 1.2, 0.5]], batch=1)
        loss = losses.multiscale_loss(outs, gt)
        # 3-4-5: 0.5 per pixel at levels 6..3; 5-12-13: 1.3 per pixel at level 2 (256 px).
        expected = 0.5 * (0.32 + 0.08 * 4 + 0.02 * 16 + 0.01 * 64) + 1.3 * 0.005 * 256
        self.assertAlmostEqual(loss.item(), expected, places=4)

    def test_gt_is_point_subsampled(self):
        # Only GT pixels at (s*y, s*x) are seen at level scale s: a GT that is 20 px there and
        # 0 elsewhere gives the same loss as a constant 20 px GT.
        gt = torch.zeros(1, 64, 64, 4)
        for s, (h, w) in zip((64, 32, 16, 8, 4), SIZES):
            gt[0, ::s, ::s, 0] = 20.0
        loss_sparse = losses.multiscale_loss(outputs_const([[0] * 4] * 5, 1), gt)
        loss_const = losses.multiscale_loss(outputs_const([[0] * 4] * 5, 1),
                                            torch.full((1, 64, 64, 4), 0.0).index_fill(
                                                3, torch.tensor([0]), 20.0))
        self.assertAlmostEqual(loss_sparse.item(), loss_const.item(), places=5)

    def test_zero_error_has_zero_finite_gradient(self):
        gt = torch.zeros(1, 64, 64, 4)
        outs = outputs_const([[0, 0, 0, 0]] * 5, batch=1)
        loss = losses.multiscale_loss(outs, gt)
        loss.backward()
        self.assertEqual(loss.item(), 0.0)
        for o in outs:
            self.assertTrue(torch.isfinite(o.grad).all())
            self.assertEqual(o.grad.abs().sum().item(), 0.0)

    def test_mask_removes_pixels(self):
        gt = torch.zeros(1, 64, 64, 4)
        gt[..., 0] = 20.0
        valid = torch.zeros(1, 64, 64, dtype=torch.bool)
        valid[:, :32] = True  # top half
        loss = losses.multiscale_loss(outputs_const([[0] * 4] * 5, 1), gt, valid)
        # Level 6 (1x1, samples row 0): 1 pixel; the others: half of their pixels.
        expected = 0.32 * 1 + 0.08 * 2 + 0.02 * 8 + 0.01 * 32 + 0.005 * 128
        self.assertAlmostEqual(loss.item(), expected, places=4)


    def test_channel_weights_keep_only_the_named_channels_per_sample(self):
        # Sample 0 all channels (3-4-5 in u, v plus d0 12: norm 13); sample 1 only d0 (12).
        gt = torch.zeros(2, 64, 64, 4)
        outs = outputs_const([[0.3, 0.4, 1.2, 0]] * 5, batch=2)
        ch = torch.tensor([[1.0, 1, 1, 1], [0, 0, 1, 0]])
        n = 0.32 * 1 + 0.08 * 4 + 0.02 * 16 + 0.01 * 64 + 0.005 * 256
        loss = losses.multiscale_loss(outs, gt, channels=ch)
        self.assertAlmostEqual(loss.item(), n * (1.3 + 1.2) / 2, places=4)


class RobustLossTest(unittest.TestCase):
    def test_channel_weights_drop_channels_from_the_l1(self):
        gt = torch.zeros(2, 8, 8, 4)
        gt[..., 2] = 1.0  # all valid; d0 = 0.05 in /20 units
        outs = [torch.tensor([0.5, 0.5, 0.05, 0.99]).view(1, 1, 1, 4).expand(2, 1, 1, 4)
                for _ in range(5)]
        ch = torch.tensor([[1.0, 1, 1, 1], [0, 0, 1, 0]])
        loss = losses.robust_loss(outs, gt, channels=ch)
        # Sample 0: L1 = 1.99 -> 2^0.4; sample 1: only d0, exact -> 0.01^0.4. Weights sum 9.
        self.assertAlmostEqual(loss.item(), 9 * (2.0 ** 0.4 + 0.01 ** 0.4) / 2, places=4)

    def test_pooled_mean_and_weights(self):
        gt = torch.zeros(2, 8, 8, 4)
        gt[0, ..., 2] = 19.8                  # L1 = 0.99 -> (1.0)^0.4 = 1, all 64 valid
        gt[1, :4, :, 2] = 20.0 * 31.99        # L1 = 31.99 -> 32^0.4 = 4, 32 valid pixels
        outs = [torch.zeros(2, 1, 1, 4) for _ in range(5)]
        loss = losses.robust_loss(outs, gt)
        # Pooled over the batch: (64 * 1 + 32 * 4) / 96 = 2 (a per-image mean would be 2.5);
        # weights 1 + 1 + 1 + 2 + 4 = 9.
        self.assertAlmostEqual(loss.item(), 18.0, places=4)

    def test_level_weights(self):
        gt = torch.zeros(1, 8, 8, 4)
        gt[..., 2] = 0.2  # d0 > 0 everywhere; GT_rel = (0, 0, 0.01, 0)
        base = [0.0, 0.0, 0.01, 0.0]
        # Exact outputs give (0 + 0.01)^0.4 per level; level k off by 0.99 in u gives 1.
        for k, w in enumerate(losses.ROBUST_WEIGHTS):
            outs = [torch.tensor(base).view(1, 1, 1, 4).clone() for _ in range(5)]
            outs[k][..., 0] = 0.99
            loss = losses.robust_loss(outs, gt)
            expected = 9 * 0.01 ** 0.4 + w * (1.0 - 0.01 ** 0.4)
            self.assertAlmostEqual(loss.item(), expected, places=4)

    def test_prediction_is_upsampled_bilinearly(self):
        # A 1x2 output (0 | 1 in u) upsampled to 1x4 by the legacy rule: x_in = x * 0.5,
        # so columns get 0, 0.5, 1, 1 -> L1 against 0: those values.
        gt = torch.zeros(1, 1, 4, 4)
        gt[..., 2] = 1e-6 * 20  # valid, GT_rel d0 = 1e-6 (negligible)
        o = torch.zeros(1, 1, 2, 4)
        o[0, 0, 1, 0] = 1.0
        outs = [torch.zeros(1, 1, 1, 4)] * 4 + [o]
        loss = losses.robust_loss(outs, gt)
        per = [(v + 1e-6 + 0.01) ** 0.4 for v in (0.0, 0.5, 1.0, 1.0)]
        expected = 5 * (1e-6 + 0.01) ** 0.4 + 4 * sum(per) / 4
        self.assertAlmostEqual(loss.item(), expected, places=4)

    def test_no_valid_pixel_gives_zero(self):
        loss = losses.robust_loss([torch.ones(1, 1, 1, 4)] * 5, torch.zeros(1, 4, 4, 4))
        self.assertEqual(loss.item(), 0.0)


class LidarPixelLossTest(unittest.TestCase):
    def test_only_d0_at_the_lidar_pixels_counts(self):
        # The same upsampling as above: d0 = 0, 10, 20, 20 px at the four pixels. LiDAR at
        # pixels 1 and 3 (gt 10 and 30): errors 0 and 10; d1 and the flow do not count.
        o = torch.zeros(1, 1, 2, 4, requires_grad=True)
        with torch.no_grad():
            o[0, 0, 1, 2] = 1.0
            o[..., 3] = 5.0
            o[..., 0] = 7.0
        gt = torch.zeros(1, 1, 4, 4)
        gt[..., 2] = torch.tensor([1.0, 10.0, 20.0, 30.0])
        gt[..., 3] = 12.0
        mask = torch.tensor([[[False, True, False, True]]])
        loss = losses.lidar_pixel_loss(o, gt, mask)
        self.assertAlmostEqual(loss.item(), 5.0, places=5)
        loss.backward()
        self.assertEqual(o.grad[..., [0, 1, 3]].abs().sum().item(), 0.0)
        self.assertGreater(o.grad[..., 2].abs().sum().item(), 0.0)
        self.assertEqual(losses.lidar_pixel_loss(o, gt, torch.zeros_like(mask)).item(), 0.0)


class DisparityLossTest(unittest.TestCase):
    def test_upsampled_disparities_against_hand_values(self):
        # refined2 1x2 (d0 = 0 | 1 in /20 units, d1 = 0.5 everywhere) upsampled to 1x4 by the
        # legacy rule (x_in = x / 2): d0 = 0, 10, 20, 20 px; d1 = 10 px; the flow is ignored.
        o = torch.zeros(1, 1, 2, 4)
        o[0, 0, 1, 2] = 1.0
        o[..., 3] = 0.5
        o[..., 0] = 7.0  # a flow error must not count
        gt = torch.zeros(1, 1, 4, 4)
        gt[..., 2] = torch.tensor([1.0, 10.0, 20.0, 30.0])
        gt[..., 3] = 12.0
        loss = losses.disparity_loss(o, gt)
        expected = ((1 + 0 + 0 + 10) + 4 * 2) / 4
        self.assertAlmostEqual(loss.item(), expected, places=5)
        valid = torch.tensor([[[True, False, False, True]]])
        self.assertAlmostEqual(losses.disparity_loss(o, gt, valid).item(),
                               ((1 + 2) + (10 + 2)) / 2, places=5)

    def test_channel_weights_leave_d1_out(self):
        o = torch.zeros(1, 2, 2, 4)
        gt = torch.zeros(1, 4, 4, 4)
        gt[..., 2], gt[..., 3] = 3.0, 5.0
        ch = torch.tensor([[0.0, 0, 1, 0]])
        self.assertAlmostEqual(losses.disparity_loss(o, gt, channels=ch).item(), 3.0, places=5)
        self.assertAlmostEqual(losses.disparity_loss(o, gt).item(), 8.0, places=5)

    def test_gradient_reaches_only_the_disparities_and_no_pixel_gives_zero(self):
        o = torch.zeros(1, 2, 2, 4, requires_grad=True)
        gt = torch.ones(1, 8, 8, 4)
        losses.disparity_loss(o, gt).backward()
        self.assertEqual(o.grad[..., :2].abs().sum().item(), 0.0)
        self.assertGreater(o.grad[..., 2:].abs().sum().item(), 0.0)
        self.assertEqual(losses.disparity_loss(o, torch.zeros(1, 8, 8, 4)).item(), 0.0)


def planted(h, w, shift, seed=0, channels=64):
    """Random features f1 [1, C, h, w] and f2w with f2w[y + sy, x + sx] = f1[y, x] (zero where
    nothing lands)."""
    g = torch.Generator().manual_seed(seed)
    f1 = torch.randn(1, channels, h, w, generator=g)
    sx, sy = shift
    f2 = torch.zeros_like(f1)
    f2[..., sy:, sx:] = f1[..., :h - sy, :w - sx]
    return f1.requires_grad_(True), f2.requires_grad_(True)


class MatchingLossTest(unittest.TestCase):
    def test_flat_logits_give_log_81_whatever_the_target(self):
        f = torch.zeros(1, 8, 4, 8)
        gt = torch.zeros(1, 256, 512, 4)
        gt[..., 0], gt[..., 1] = 70.0, -100.0   # 1.09 and -1.56 level-6 px: a soft target
        loss = losses.matching_loss([(f, f, None)], gt)
        self.assertAlmostEqual(float(loss), math.log(81), places=5)

    def test_planted_shift_is_learnt_already_and_the_warp_is_subtracted(self):
        h, w, s = 8, 16, (2, 1)                 # level-6 grid of a 512 x 1024 input
        f1, f2 = planted(h, w, s)
        gt = torch.zeros(1, h * 64, w * 64, 4)
        gt[..., 0], gt[..., 1] = 3 * 64.0, 1 * 64.0   # 3 px, 1 px at level 6
        valid = torch.zeros(1, h * 64, w * 64, dtype=torch.bool)
        valid[:, s[1] * 64:(h - s[1]) * 64, : (w - s[0] - 1) * 64] = True  # content lands inside
        disp = torch.zeros(1, 2, h, w)
        disp[:, 0] = 1.0                         # warped by 1 px: residual (2, 1) = the shift
        good = losses.matching_loss([(f1, f2, disp)], gt, valid, temperature=50.0)
        self.assertLess(float(good), 1e-3)
        bad = losses.matching_loss([(f1, f2, None)], gt, valid, temperature=50.0)  # residual 3
        self.assertGreater(float(bad), 10.0)
        bad.backward()
        self.assertGreater(float(f1.grad.abs().sum()), 0)
        self.assertGreater(float(f2.grad.abs().sum()), 0)

    def test_cosine_mode_ignores_scale_and_common_components(self):
        # A planted shift matched by raw correlation at temperature 50 is matched by the cosine
        # logits whatever the features' scale and a large vector shared by every pixel; the
        # raw logits of the same tiny, offset features are flat (log 81 - ish).
        h, w, s = 8, 16, (2, 1)
        f1, f2 = planted(h, w, s)
        gt = torch.zeros(1, h * 64, w * 64, 4)
        gt[..., 0], gt[..., 1] = 2 * 64.0, 1 * 64.0
        valid = torch.zeros(1, h * 64, w * 64, dtype=torch.bool)
        valid[:, s[1] * 64:(h - s[1]) * 64, s[0] * 64: (w - s[0]) * 64] = True
        common = torch.full((1, f1.shape[1], 1, 1), 5.0)
        g1 = (1e-3 * f1.detach() + common).requires_grad_(True)
        g2 = (1e-3 * f2.detach() + common).requires_grad_(True)
        g2.data[..., :s[1], :] = common[..., 0, 0, None, None]  # the shifted-in border
        g2.data[..., :, :s[0]] = common[..., 0, 0, None, None]
        raw = losses.matching_loss([(g1, g2, None)], gt, valid, temperature=50.0)
        cos = losses.matching_loss([(g1, g2, None)], gt, valid, temperature=50.0, cosine=True)
        self.assertGreater(float(raw), 3.0)
        self.assertLess(float(cos), 0.5)
        cos.backward()
        self.assertGreater(float(g1.grad.abs().sum()), 0)
        u = losses.centred_unit(g1.detach())
        torch.testing.assert_close(u.norm(dim=1), torch.ones(1, h, w), atol=1e-3, rtol=0)

    def test_pixels_outside_the_window_or_invalid_are_left_out(self):
        f1, f2 = planted(4, 8, (0, 0))
        gt = torch.zeros(1, 256, 512, 4)
        gt[..., 0] = 5 * 64.0                    # 5 level-6 px: outside +-4 everywhere
        self.assertEqual(float(losses.matching_loss([(f1, f2, None)], gt)), 0.0)
        gt[..., 0] = 0.0
        none = torch.zeros(1, 256, 512, dtype=torch.bool)
        self.assertEqual(float(losses.matching_loss([(f1, f2, None)], gt, none)), 0.0)


if __name__ == "__main__":
    unittest.main()
