"""Hand-computed checks of the emulated TF1 operators (reference-network.md section 2)."""

import math
import os
import sys
import unittest

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from dlf_torch import ops  # noqa: E402


def t4(a):
    """2-D list -> [1, 1, h, w] float32 tensor."""
    return torch.tensor(a, dtype=torch.float32)[None, None]


class SamePaddingTest(unittest.TestCase):
    def test_padding_amounts(self):
        self.assertEqual(ops.same_padding(4, 3, 2), (0, 1))  # stride 2, even input
        self.assertEqual(ops.same_padding(5, 3, 2), (1, 1))
        self.assertEqual(ops.same_padding(7, 3, 1), (1, 1))
        self.assertEqual(ops.same_padding(7, 3, 1, dilation=4), (4, 4))
        self.assertEqual(ops.same_padding(7, 1, 1), (0, 0))

    def test_stride2_even_input_window(self):
        # x[i, j] = 4 i + j + 1; with pad (top 0, bottom 1), output (0, 0) sums rows/cols 0..2.
        x = torch.arange(1, 17, dtype=torch.float32).reshape(1, 1, 4, 4)
        y = ops.conv2d_same(x, torch.ones(1, 1, 3, 3), stride=2)
        self.assertEqual(tuple(y.shape), (1, 1, 2, 2))
        self.assertEqual(y[0, 0, 0, 0].item(), 1 + 2 + 3 + 5 + 6 + 7 + 9 + 10 + 11)  # 54
        self.assertEqual(y[0, 0, 0, 1].item(), 3 + 4 + 7 + 8 + 11 + 12)  # cols 2..3 (+ pad)
        self.assertEqual(y[0, 0, 1, 0].item(), 9 + 10 + 11 + 13 + 14 + 15)
        self.assertEqual(y[0, 0, 1, 1].item(), 11 + 12 + 15 + 16)
        # The centre tap of output (0, 0) reads input (1, 1) (= 6), not (0, 0).
        centre = torch.zeros(1, 1, 3, 3)
        centre[0, 0, 1, 1] = 1
        y = ops.conv2d_same(x, centre, stride=2)
        self.assertEqual(y[0, 0].tolist(), [[6.0, 8.0], [14.0, 16.0]])

    def test_dilated_same_size(self):
        x = torch.zeros(1, 1, 7, 7)
        x[0, 0, 3, 3] = 1.0
        w = torch.zeros(1, 1, 3, 3)
        w[0, 0, 0, 0] = 2.0  # tap (0, 0) at dilation 2 reads (y - 2, x - 2)
        y = ops.conv2d_same(x, w, dilation=2)
        self.assertEqual(tuple(y.shape), (1, 1, 7, 7))
        self.assertEqual(y[0, 0, 5, 5].item(), 2.0)
        self.assertEqual(float(y.abs().sum()), 2.0)

    def test_tf_kernel_layout(self):
        # TF kernel [kh, kw, cin, cout]: output channel co at (y, x) with a 1x1 kernel is
        # sum_ci x[ci] * K[0, 0, ci, co].
        k = np.array([[[[1.0, 2.0, 3.0], [10.0, 20.0, 30.0]]]], dtype=np.float32)  # [1,1,2,3]
        w = ops.conv_kernel_tf_to_torch(torch.from_numpy(k))
        x = torch.tensor([1.0, 0.5]).view(1, 2, 1, 1)
        self.assertEqual(ops.conv2d_same(x, w)[0, :, 0, 0].tolist(), [6.0, 12.0, 18.0])
        np.testing.assert_array_equal(ops.conv_kernel_torch_to_tf(w).numpy(), k)


class DeconvTest(unittest.TestCase):
    def test_output_size(self):
        w = torch.zeros(3, 5, 4, 4)
        self.assertEqual(tuple(ops.deconv4x4_same(torch.zeros(1, 3, 3, 7), w).shape),
                         (1, 5, 6, 14))

    def test_hand_values_cout(self):
        # TF kernel [4, 4, cout=2, cin=1], K[ky, kx, co, 0] = 10 ky + kx + 100 co.
        k = np.zeros((4, 4, 2, 1), np.float32)
        for ky in range(4):
            for kx in range(4):
                for co in range(2):
                    k[ky, kx, co, 0] = 10 * ky + kx + 100 * co
        w = ops.deconv_kernel_tf_to_torch(torch.from_numpy(k))
        x = torch.zeros(1, 1, 2, 2)
        x[0, 0, 0, 0] = 1.0
        x[0, 0, 1, 1] = 2.0
        bias = torch.tensor([0.5, -1.0])
        y = ops.deconv4x4_same(x, w, bias)
        self.assertEqual(tuple(y.shape), (1, 2, 4, 4))
        for co, b in enumerate((0.5, -1.0)):
            # out[2i + ky - 1, 2j + kx - 1] += in[i, j] * K[ky, kx]
            self.assertAlmostEqual(y[0, co, 0, 0].item(), 11 + 100 * co + b, places=4)
            self.assertAlmostEqual(y[0, co, 1, 1].item(), (22 + 100 * co) + 2 * (100 * co) + b,
                                   places=4)
            self.assertAlmostEqual(y[0, co, 3, 3].item(), 2 * (22 + 100 * co) + b, places=4)
            self.assertAlmostEqual(y[0, co, 0, 3].item(), b, places=5)  # nothing lands here
            self.assertAlmostEqual(y[0, co, 3, 0].item(), b, places=5)
            # (2, 0) gets in[0, 0] at tap (3, 1); in[1, 1] would need kx = -1.
            self.assertAlmostEqual(y[0, co, 2, 0].item(), (31 + 100 * co) + b, places=4)
        np.testing.assert_array_equal(ops.deconv_kernel_torch_to_tf(w).numpy(), k)

    def test_hand_values_cin(self):
        # TF kernel [4, 4, cout=1, cin=2], K[.., 0, ci] = 1 + 1000 ci.
        k = np.zeros((4, 4, 1, 2), np.float32)
        k[:, :, 0, 1] = 1000.0
        k += 1.0
        w = ops.deconv_kernel_tf_to_torch(torch.from_numpy(k))
        x = torch.zeros(1, 2, 1, 1)
        x[0, 1, 0, 0] = 1.0
        y = ops.deconv4x4_same(x, w)
        self.assertEqual(y[0, 0].tolist(), [[1001.0, 1001.0], [1001.0, 1001.0]])


class NConvTest(unittest.TestCase):
    def setUp(self):
        # Channel 0: S = [[1,2,3],[4,5,6],[7,8,9]]; channel 1: S = 1 everywhere.
        s = np.zeros((3, 3, 1, 2), np.float64)
        s[:, :, 0, 0] = np.arange(1, 10).reshape(3, 3)
        s[:, :, 0, 1] = 1.0
        raw = np.log(np.expm1(s)).astype(np.float32)  # softplus(raw) = S
        self.w = ops.conv_kernel_tf_to_torch(torch.from_numpy(raw))
        self.b = torch.tensor([-0.5, 0.3])
        x = torch.zeros(1, 1, 4, 5)
        c = torch.zeros(1, 1, 4, 5)
        x[0, 0, 1, 1], c[0, 0, 1, 1] = 2.0, 1.0
        x[0, 0, 1, 2], c[0, 0, 1, 2] = 4.0, 0.5
        x[0, 0, 0, 0] = 100.0  # no confidence: must not contribute
        self.data, self.conf = ops.nconv(x, c, self.w, self.b)

    def lrelu02(self, v):
        return v if v > 0 else 0.2 * v

    def test_shapes(self):
        self.assertEqual(tuple(self.data.shape), (1, 2, 4, 5))
        self.assertEqual(tuple(self.conf.shape), (1, 2, 4, 5))

    def test_channel0(self):
        # Output (y, x) reads input (y + ky - 1, x + kx - 1) with weight S[ky, kx].
        cases = {(1, 1): (5 * 2 + 6 * 4 * 0.5, 5 + 6 * 0.5),   # num 22, den 8
                 (0, 0): (9 * 2, 9),                           # only (1,1) at tap (2,2)
                 (2, 3): (1 * 4 * 0.5, 1 * 0.5)}               # only (1,2) at tap (0,0)
        for (y, x), (num, den) in cases.items():
            self.assertAlmostEqual(self.data[0, 0, y, x].item(),
                                   self.lrelu02(num / (den + 1e-5) - 0.5), places=4)
            self.assertAlmostEqual(self.conf[0, 0, y, x].item(), den / 45.0, places=6)

    def test_channel1(self):
        self.assertAlmostEqual(self.data[0, 1, 1, 1].item(), 4.0 / (1.5 + 1e-5) + 0.3, places=4)
        self.assertAlmostEqual(self.conf[0, 1, 1, 1].item(), 1.5 / 9.0, places=6)

    def test_zero_denominator_gives_lrelu_of_bias(self):
        # (3, 4) sees rows 2..4, cols 3..5: no confidence at all.
        self.assertAlmostEqual(self.data[0, 0, 3, 4].item(), 0.2 * -0.5, places=6)
        self.assertAlmostEqual(self.data[0, 1, 3, 4].item(), 0.3, places=6)
        self.assertEqual(self.conf[0, 0, 3, 4].item(), 0.0)


class MaxPoolNormalizedTest(unittest.TestCase):
    def test_gather_and_ties(self):
        conf = t4([[0.5, 0.7, 1.0, 1.0],
                   [0.7, 0.1, 1.0, 1.0],
                   [0.0, 0.0, 0.2, 0.3],
                   [0.0, 0.9, 0.3, 0.3]])
        data = t4([[1, 2, 5, 6],
                   [3, 4, 7, 8],
                   [9, 10, 13, 14],
                   [11, 12, 15, 16]])
        d, c = ops.max_pool_normalized(data, conf)
        # Tie 0.7 at TR and BL: TR (first in row-major order) wins. All-equal: TL wins.
        self.assertEqual(d[0, 0].tolist(), [[2.0, 5.0], [12.0, 14.0]])
        np.testing.assert_allclose(c[0, 0].numpy(), [[0.7, 1.0], [0.9, 0.3]], rtol=1e-6)

    def test_channels_independent_and_gradient(self):
        conf = torch.zeros(1, 2, 2, 2)
        conf[0, 0, 1, 0] = 1.0  # channel 0 argmax BL
        conf[0, 1, 0, 1] = 1.0  # channel 1 argmax TR
        data = torch.arange(8, dtype=torch.float32).reshape(1, 2, 2, 2).requires_grad_()
        d, _ = ops.max_pool_normalized(data, conf)
        self.assertEqual(d.flatten().tolist(), [2.0, 5.0])
        d.sum().backward()
        self.assertEqual(data.grad.flatten().tolist(), [0, 0, 1, 0, 0, 1, 0, 0])


class LegacyResizeTest(unittest.TestCase):
    def test_nearest_indices(self):
        self.assertEqual(ops.legacy_nearest_indices(3, 2).tolist(), [0, 1])
        self.assertEqual(ops.legacy_nearest_indices(2, 5).tolist(), [0, 0, 0, 1, 1])
        self.assertEqual(ops.legacy_nearest_indices(2, 4).tolist(), [0, 0, 1, 1])

    def test_nearest_kitti_counts(self):
        # Spec 1.3: 375x1242 -> 384x1216 duplicates 9 rows and drops 26 columns.
        rows = ops.legacy_nearest_indices(375, 384)
        cols = ops.legacy_nearest_indices(1242, 1216)
        self.assertEqual(384 - len(np.unique(rows)), 9)
        self.assertEqual(1242 - len(np.unique(cols)), 26)
        self.assertEqual(rows[-1], 374)  # floor(383 * 375/384) = floor(374.02)

    def test_nearest_resize_tensor(self):
        x = t4([[1, 2, 3], [4, 5, 6], [7, 8, 9]])
        # rows 3 -> 2: s = 1.5 -> 0, 1; cols 3 -> 5: s = 0.6 -> floor(0, .6, 1.2, 1.8, 2.4).
        self.assertEqual(ops.legacy_nearest_resize(x, (2, 5))[0, 0].tolist(),
                         [[1, 1, 2, 2, 3], [4, 4, 5, 5, 6]])

    def test_upsample_nearest2x(self):
        x = t4([[1, 2], [3, 4]])
        self.assertEqual(ops.upsample_nearest2x(x)[0, 0].tolist(),
                         [[1, 1, 2, 2], [1, 1, 2, 2], [3, 3, 4, 4], [3, 3, 4, 4]])

    def test_bilinear_1d(self):
        x = t4([[1, 4, 10]])
        # 3 -> 2: s = 1.5; out 0 at 0, out 1 at 1.5 -> (4 + 10) / 2.
        np.testing.assert_allclose(ops.legacy_bilinear_resize(x, (1, 2))[0, 0, 0].numpy(),
                                   [1, 7], rtol=1e-6)
        x = t4([[2, 7]])
        # 2 -> 5: s = 0.4; positions 0, .4, .8, 1.2, 1.6, upper index clamped to 1.
        np.testing.assert_allclose(ops.legacy_bilinear_resize(x, (1, 5))[0, 0, 0].numpy(),
                                   [2, 4, 6, 7, 7], rtol=1e-6)

    def test_bilinear_2d_up(self):
        x = t4([[0, 10], [20, 30]])
        y = ops.legacy_bilinear_resize(x, (5, 5))[0, 0].numpy()
        self.assertAlmostEqual(float(y[1, 2]), 20 * 0.4 + 10 * 0.8, places=5)
        self.assertAlmostEqual(float(y[2, 3]), 20 * 0.8 + 10, places=5)
        self.assertAlmostEqual(float(y[4, 4]), 30, places=5)
        r = np.minimum(0.4 * np.arange(5), 1.0)
        np.testing.assert_allclose(y, 20 * r[:, None] + 10 * r[None, :], atol=1e-5)

    def test_bilinear_2d_down(self):
        x = torch.tensor([[3.0 * r + c for c in range(3)] for r in range(3)])[None, None]
        y = ops.legacy_bilinear_resize(x, (2, 2))[0, 0]
        np.testing.assert_allclose(y.numpy(), [[0, 1.5], [4.5, 6]], atol=1e-6)

    def test_bilinear_integer_downsample_is_point_sampling(self):
        x = torch.randn(1, 3, 8, 12, generator=torch.Generator().manual_seed(0))
        y = ops.legacy_bilinear_resize(x, (2, 3))
        self.assertTrue(torch.equal(y, x[:, :, ::4, ::4]))

    def test_same_size_is_identity(self):
        x = torch.randn(1, 2, 3, 4)
        self.assertIs(ops.legacy_bilinear_resize(x, (3, 4)), x)


class WarpTest(unittest.TestCase):
    def setUp(self):
        self.f2 = torch.tensor([[10.0 * y + x for x in range(3)] for y in range(3)])[None, None]

    def warp_at(self, y, x, u, v):
        flow = torch.zeros(1, 2, 3, 3)
        flow[0, 0, y, x], flow[0, 1, y, x] = u, v
        return ops.bilinear_warp(self.f2, flow)[0, 0, y, x].item()

    def test_interior(self):
        # Bilinear interpolation of the linear field 10 y + x at (1.5, 1.25).
        self.assertAlmostEqual(self.warp_at(1, 1, 0.25, 0.5), 16.25, places=5)
        self.assertAlmostEqual(self.warp_at(1, 1, -0.75, 1.0), 20.25, places=5)

    def test_border_clamping(self):
        self.assertAlmostEqual(self.warp_at(0, 2, 0.5, 0.0), 2.0, places=5)     # x1 = 3 -> 2
        self.assertAlmostEqual(self.warp_at(1, 0, -1.25, 0.0), 10.0, places=5)  # x0, x1 < 0
        self.assertAlmostEqual(self.warp_at(2, 2, 0.5, 0.5), 22.0, places=5)
        # y0 = -1 clamps to row 0 with weight 0.5: border value 1, not zero-padded 0.5.
        self.assertAlmostEqual(self.warp_at(0, 1, 0.0, -0.5), 1.0, places=5)
        self.assertAlmostEqual(self.warp_at(1, 1, 7.0, -9.0), 2.0, places=5)    # far outside

    def test_zero_flow_identity_and_gradient(self):
        flow = torch.zeros(1, 2, 3, 3, requires_grad=True)
        out = ops.bilinear_warp(self.f2, flow)
        self.assertTrue(torch.equal(out, self.f2))
        flow2 = torch.zeros(1, 2, 3, 3)
        flow2[0, 0, 1, 1], flow2[0, 1, 1, 1] = 0.25, 0.5
        flow2.requires_grad_()
        ops.bilinear_warp(self.f2, flow2)[0, 0, 1, 1].backward()
        self.assertAlmostEqual(flow2.grad[0, 0, 1, 1].item(), 1.0, places=5)   # d/du
        self.assertAlmostEqual(flow2.grad[0, 1, 1, 1].item(), 10.0, places=5)  # d/dv

    def test_matches_border_grid_sample(self):
        g = torch.Generator().manual_seed(3)
        f2 = torch.randn(2, 5, 6, 7, generator=g)
        flow = torch.randn(2, 2, 6, 7, generator=g) * 3
        ys, xs = torch.meshgrid(torch.arange(6.0), torch.arange(7.0), indexing="ij")
        gx = 2 * (xs + flow[:, 0]) / 6 - 1
        gy = 2 * (ys + flow[:, 1]) / 5 - 1
        ref = F.grid_sample(f2, torch.stack([gx, gy], dim=-1), mode="bilinear",
                            padding_mode="border", align_corners=True)
        np.testing.assert_allclose(ops.bilinear_warp(f2, flow).numpy(), ref.numpy(), atol=1e-5)


class CostVolumeTest(unittest.TestCase):
    def test_channel_order_and_values(self):
        g = torch.Generator().manual_seed(7)
        c, h, w = 16, 11, 12
        f1 = torch.randint(0, 2, (1, c, h, w), generator=g).float() * 2 - 1
        dy0, dx0 = 1, -2
        # f2w[y + dy0, x + dx0] = f1[y, x]; other pixels random.
        f2w = torch.randint(0, 2, (1, c, h, w), generator=g).float() * 2 - 1
        f2w[:, :, dy0:, :w + dx0] = f1[:, :, :h - dy0, -dx0:]
        cv = ops.cost_volume(f1, f2w)
        self.assertEqual(tuple(cv.shape), (1, 81, h, w))
        k = 9 * (dy0 + 4) + (dx0 + 4)
        self.assertEqual(k, 47)
        for y, x in ((3, 4), (5, 6), (2, 9)):
            self.assertEqual(int(cv[0, :, y, x].argmax()), 47)
            self.assertAlmostEqual(cv[0, 47, y, x].item(), (c / c) / 81.0, places=6)
        # k = 40 is zero displacement: mean_c(f1 f2w) / 81, lrelu(0.1) on negatives.
        y, x = 6, 3
        raw = float((f1[0, :, y, x] * f2w[0, :, y, x]).mean()) / 81.0
        expect = raw if raw > 0 else 0.1 * raw
        self.assertAlmostEqual(cv[0, 40, y, x].item(), expect, places=7)
        # k = 0 is (dy, dx) = (-4, -4): reads outside the image at (0, 0) -> exactly 0.
        self.assertEqual(float(cv[0, :9, 0, 0].abs().max()), 0.0)
        # k = 80 is (+4, +4): f2w[y + 4, x + 4].
        raw = float((f1[0, :, 2, 3] * f2w[0, :, 6, 7]).mean()) / 81.0
        self.assertAlmostEqual(cv[0, 80, 2, 3].item(), raw if raw > 0 else 0.1 * raw, places=7)


class CorrelationGradientTest(unittest.TestCase):
    """ops.correlation's hand-written backward against autograd through cost_volume_planes
    (the definition) and against finite differences."""

    def test_gradcheck_float64(self):
        g = torch.Generator().manual_seed(11)
        f1 = torch.randn(2, 3, 5, 7, dtype=torch.float64, generator=g, requires_grad=True)
        f2 = torch.randn(2, 3, 5, 7, dtype=torch.float64, generator=g, requires_grad=True)
        self.assertTrue(torch.autograd.gradcheck(lambda a, b: ops.correlation(a, b, 2), (f1, f2)))

    def test_equals_autograd_through_the_planes(self):
        g = torch.Generator().manual_seed(12)
        a = torch.randn(2, 8, 9, 13, generator=g, requires_grad=True)
        b = torch.randn(2, 8, 9, 13, generator=g, requires_grad=True)
        w = torch.randn(2, 81, 9, 13, generator=g)
        ref = torch.stack(ops.cost_volume_planes(a, b), dim=1)
        (ref * w).sum().backward()
        ga, gb = a.grad.clone(), b.grad.clone()
        a.grad = b.grad = None
        out = ops.correlation(a, b)
        np.testing.assert_allclose(out.detach().numpy(), ref.detach().numpy(), rtol=0, atol=1e-7)
        (out * w).sum().backward()
        np.testing.assert_allclose(a.grad.numpy(), ga.numpy(), rtol=0, atol=1e-6)
        np.testing.assert_allclose(b.grad.numpy(), gb.numpy(), rtol=0, atol=1e-6)
        # Only one input needing a gradient (the matching loss's detached frame).
        c = b.detach().clone().requires_grad_(True)
        (ops.correlation(a.detach(), c) * w).sum().backward()
        np.testing.assert_allclose(c.grad.numpy(), gb.numpy(), rtol=0, atol=1e-6)

    def test_shape_mismatch_is_an_error(self):
        with self.assertRaisesRegex(ValueError, "must be equal"):
            ops.correlation(torch.zeros(1, 2, 3, 4), torch.zeros(1, 2, 3, 5))


class InitTest(unittest.TestCase):
    def test_truncated_normal_bounds(self):
        t = torch.empty(20000)
        ops.truncated_normal_(t, 0.5, torch.Generator().manual_seed(0))
        self.assertLessEqual(float(t.abs().max()), 1.0)
        # Std of N(0, s) truncated at 2s is 0.8796 s.
        self.assertAlmostEqual(float(t.std()), 0.5 * 0.8796, delta=0.01)

    def test_xavier_std(self):
        self.assertAlmostEqual(ops.xavier_truncated_std(27, 144), math.sqrt(2.6 / 171))


if __name__ == "__main__":
    unittest.main()
