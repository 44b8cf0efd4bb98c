"""LiDAR sampler: density, pattern and noise properties."""

import math
import os
import sys
import unittest

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from dlf_torch import sampling  # noqa: E402

H, W = 375, 1242


def dense(value=20.0):
    return np.full((H, W), value, np.float32)


class UniformTest(unittest.TestCase):
    def test_expected_count_is_density_of_all_pixels(self):
        d = dense()
        d[:, : W // 2] = 0  # half invalid: the count still targets density * H * W
        rng = np.random.default_rng(1)
        n = H * W
        for density in (0.002, 0.01, 0.2):
            m = sampling.sample_uniform(d, density, rng)
            mu = density * n
            sd = math.sqrt(mu * (1 - 2 * density))  # binomial, p = 2 * density on half
            self.assertLess(abs(m.sum() - mu), 5 * sd, density)
            self.assertFalse(m[:, : W // 2].any())

    def test_density_above_valid_fraction_keeps_every_valid_pixel(self):
        d = dense()
        d[:, 100:] = 0
        m = sampling.sample_uniform(d, 0.2, np.random.default_rng(0))
        np.testing.assert_array_equal(m, d > 0)

    def test_no_valid_pixel(self):
        m = sampling.sample_uniform(np.zeros((10, 10), np.float32), 0.1,
                                    np.random.default_rng(0))
        self.assertFalse(m.any())


class ScanTest(unittest.TestCase):
    def test_count_close_to_target(self):
        rng = np.random.default_rng(2)
        for density in (0.002, 0.01, 0.05, 0.2):
            m = sampling.sample_scan(dense(), density, rng)
            target = density * H * W
            self.assertLess(abs(m.sum() - target) / target, 0.05, density)

    def test_lines_follow_the_beam_geometry(self):
        # Nothing above the highest beam (+2 deg, shifted by at most half a beam spacing):
        # at the image centre row cy - f tan(2.22 deg) ~ 145, at the edges higher up (1/cos),
        # never above row ~128 for KITTI's camera.
        m = sampling.sample_scan(dense(), 0.05, np.random.default_rng(3))
        ys, xs = np.nonzero(m)
        self.assertGreater(ys.min(), 120)
        # Along one column the points sit on at most one row per beam (64), while a uniform
        # draw of the same density would hit far more distinct rows in a 200-column band.
        centre = np.abs(xs - 610) < 100
        per_col = [len(np.unique(ys[xs == c])) for c in range(510, 711)]
        self.assertLessEqual(max(per_col), 64)
        u = sampling.sample_uniform(dense(), 0.05, np.random.default_rng(3))
        uy, ux = np.nonzero(u)
        self.assertLess(len(np.unique(ys[centre])), 0.5 * len(np.unique(uy[np.abs(ux - 610) < 100])))
        # A beam 10 deg below the horizon: row cy + f tan(10 deg) at the principal point,
        # further down towards the edges (1 / cos(azimuth)); at column 0 the azimuth is
        # atan(609.5593 / 721.5377).
        rows = sampling.scan_rows(H, W, [-10.0])[0]
        t = 721.5377 * math.tan(math.radians(10))
        self.assertAlmostEqual(rows.min(), 172.854 + t, 1)
        phi0 = math.atan(609.5593 / 721.5377)
        self.assertAlmostEqual(rows[0], 172.854 + t / math.cos(phi0), 6)

    def test_invalid_pixels_are_skipped(self):
        d = dense()
        d[250:] = 0
        m = sampling.sample_scan(d, 0.05, np.random.default_rng(4))
        self.assertFalse(m[250:].any())
        self.assertTrue(m[:250].any())


class NoiseTest(unittest.TestCase):
    def test_without_noise_values_are_the_source(self):
        src = (np.random.default_rng(0).integers(256, 256 * 100, (H, W)) / 256.0).astype(np.float32)
        mask = sampling.sample_uniform(src, 0.05, np.random.default_rng(1))
        out = sampling.apply_noise(src, mask, np.random.default_rng(2), 0.0, 0.0)
        np.testing.assert_array_equal(out[mask], src[mask])
        self.assertFalse(out[~mask].any())

    def test_relative_noise_level(self):
        src = dense(40.0)
        mask = np.ones((H, W), bool)
        out = sampling.apply_noise(src, mask, np.random.default_rng(5), 0.01, 0.0)
        rel = src / out - 1.0  # = sigma * n
        self.assertAlmostEqual(float(rel.std()), 0.01, delta=0.0005)
        self.assertTrue((out > 0).all())
        np.testing.assert_array_equal(out * 256.0, np.floor(out * 256.0))  # 1/256 px steps

    def test_outlier_fraction(self):
        src = dense(40.0)
        mask = np.ones((H, W), bool)
        out = sampling.apply_noise(src, mask, np.random.default_rng(6), 0.0, 0.1, max_disp=100)
        changed = out != src
        # Outliers are uniform in [1, 100); a few land within 1/256 px of 40 and look unchanged.
        self.assertAlmostEqual(float(changed.mean()), 0.1, delta=0.005)


class PairAndExactTest(unittest.TestCase):
    def test_pair_uses_independent_masks_and_one_density(self):
        s = sampling.LidarSampler(density=0.01, scan_probability=0.0, noise_sigma_max=0.0,
                                  outlier_max=0.0)
        l0, l1, info = s.sample_pair(dense(10), dense(12), np.random.default_rng(7))
        self.assertEqual(info["pattern"], "uniform")
        self.assertEqual(set(np.unique(l0)) - {0.0}, {10.0})
        self.assertEqual(set(np.unique(l1)) - {0.0}, {12.0})
        overlap = ((l0 > 0) & (l1 > 0)).sum()
        self.assertLess(overlap, 0.05 * (l0 > 0).sum())  # independent: ~1 % overlap

    def test_draw_density_range_is_log_uniform(self):
        rng = np.random.default_rng(8)
        v = np.array([sampling.draw_density(rng) for _ in range(4000)])
        self.assertGreaterEqual(v.min(), 0.002)
        self.assertLessEqual(v.max(), 0.2)
        # Log-uniform on [0.002, 0.2]: half the draws below the geometric mean 0.02.
        self.assertAlmostEqual(float((v < 0.02).mean()), 0.5, delta=0.03)

    def test_sample_exact(self):
        d = dense()
        d[:10] = 0
        out = sampling.sample_exact(d, 5000, np.random.default_rng(9))
        self.assertEqual(int((out > 0).sum()), 5000)
        self.assertFalse(out[:10].any())
        small = np.zeros((4, 4), np.float32)
        small[1, 1] = 3.0
        self.assertEqual(int((sampling.sample_exact(small, 10, np.random.default_rng(0)) > 0)
                             .sum()), 1)


if __name__ == "__main__":
    unittest.main()
