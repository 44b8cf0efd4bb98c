"""Readers (KITTI PNG encodings, PFM), metrics, nearest fill and augmentation."""

import os
import struct
import sys
import tempfile
import unittest

import cv2
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, ".."))
sys.path.insert(0, HERE)

import fake_kitti  # noqa: E402
from dlf_torch import augment, data, metrics  # noqa: E402


class ReaderTest(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.d = self.tmp.name

    def tearDown(self):
        self.tmp.cleanup()

    def p(self, name):
        return os.path.join(self.d, name)

    def test_rgb_is_converted_from_bgr(self):
        img = np.zeros((2, 3, 3), np.uint8)
        img[..., 0], img[..., 1], img[..., 2] = 10, 20, 30  # OpenCV order B, G, R
        cv2.imwrite(self.p("c.png"), img)
        np.testing.assert_array_equal(data.read_rgb(self.p("c.png"))[0, 0], [30, 20, 10])

    def test_kitti_flow_encoding(self):
        f = np.zeros((1, 2, 3), np.uint16)
        f[0, 0] = (1, 32768 - 32, 32768 + 96)   # valid, v = -0.5, u = 1.5
        f[0, 1] = (0, 32768, 0)                 # invalid, u = -512
        cv2.imwrite(self.p("f.png"), f)
        u, v, valid = data.read_kitti_flow(self.p("f.png"))
        self.assertEqual((u[0, 0], v[0, 0], u[0, 1]), (1.5, -0.5, -512.0))
        np.testing.assert_array_equal(valid[0], [True, False])

    def test_kitti_disparity_encoding(self):
        cv2.imwrite(self.p("d.png"), np.array([[0, 256 * 30 + 64]], np.uint16))
        np.testing.assert_array_equal(data.read_kitti_disparity(self.p("d.png")), [[0, 30.25]])

    def test_errors_name_the_file(self):
        with self.assertRaisesRegex(data.DataError, "missing.png: file not found"):
            data.read_rgb(self.p("missing.png"))
        cv2.imwrite(self.p("full.png"), np.zeros((8, 8), np.uint16))
        with open(self.p("full.png"), "rb") as f:
            head = f.read(20)
        with open(self.p("trunc.png"), "wb") as f:
            f.write(head)
        with self.assertRaisesRegex(data.DataError, "trunc.png: not a readable PNG"):
            data.read_kitti_disparity(self.p("trunc.png"))
        cv2.imwrite(self.p("u8.png"), np.zeros((4, 4), np.uint8))
        with self.assertRaisesRegex(data.DataError, "u8.png: expected uint16"):
            data.read_kitti_disparity(self.p("u8.png"))
        with self.assertRaisesRegex(data.DataError, "full.png: expected \\(3,\\) channel"):
            data.read_kitti_flow(self.p("full.png"))

    def test_pfm_is_flipped_and_validated(self):
        body = struct.pack("<6f", 1, 2, 3, 4, 5, 6)  # bottom row first: (1 2 3), (4 5 6)
        with open(self.p("a.pfm"), "wb") as f:
            f.write(b"Pf\n3 2\n-1.0\n" + body)
        np.testing.assert_array_equal(data.read_pfm(self.p("a.pfm")), [[4, 5, 6], [1, 2, 3]])
        with open(self.p("big.pfm"), "wb") as f:
            f.write(b"Pf\n3 2\n1.0\n" + struct.pack(">6f", 1, 2, 3, 4, 5, 6))
        np.testing.assert_array_equal(data.read_pfm(self.p("big.pfm"))[1], [1, 2, 3])
        with open(self.p("t.pfm"), "wb") as f:
            f.write(b"Pf\n3 2\n-1.0\n" + body[:10])
        with self.assertRaisesRegex(data.DataError, "t.pfm: truncated"):
            data.read_pfm(self.p("t.pfm"))
        with open(self.p("x.pfm"), "wb") as f:
            f.write(b"P6\n3 2\n255\n")
        with self.assertRaisesRegex(data.DataError, "x.pfm: not a PFM"):
            data.read_pfm(self.p("x.pfm"))

    def test_kitti_layout_dataset(self):
        root = fake_kitti.make_dataset(self.p("ds"), 2, 32, 48)
        ds = data.KittiLayoutDataset(root)
        self.assertEqual(ds.ids, ["000000", "000001"])
        s = ds[1]
        np.testing.assert_allclose(s["gt"][5, 5, :2], [1.5, -0.25])
        self.assertFalse(s["valid"][0, 0])       # flow invalid there (strict validity)
        self.assertEqual(int(s["valid"].sum()), 32 * 48 - 1)
        np.testing.assert_allclose(s["lidar_src1"], s["gt"][..., 3])
        # Only frames with synth_meta/ JSON count once synth_meta/ exists.
        os.makedirs(os.path.join(root, "synth_meta"))
        open(os.path.join(root, "synth_meta", "000000.json"), "w").close()
        self.assertEqual(data.KittiLayoutDataset(root).ids, ["000000"])

    def test_concat_frames(self):
        a = data.KittiLayoutDataset(fake_kitti.make_dataset(self.p("a"), 2, 32, 48))
        b = data.KittiLayoutDataset(fake_kitti.make_dataset(self.p("b"), 3, 32, 48))
        ab = data.ConcatFrames([a, b])
        self.assertEqual(len(ab), 5)
        self.assertEqual([ab[i]["name"] for i in range(5)],
                         [a[0]["name"], a[1]["name"], b[0]["name"], b[1]["name"], b[2]["name"]])
        self.assertIn(a.root, ab.root)
        self.assertIn(b.root, ab.root)
        with self.assertRaises(IndexError):
            ab[5]
        with self.assertRaises(data.DataError):
            data.ConcatFrames([])

    def test_kitti_layout_errors(self):
        with self.assertRaisesRegex(data.DataError, "no image_2"):
            data.KittiLayoutDataset(self.p("nothing"))
        root = fake_kitti.make_dataset(self.p("ds2"), 1, 32, 48)
        cv2.imwrite(os.path.join(root, "disp_occ_1", "000000_10.png"),
                    np.zeros((16, 48), np.uint16))
        with self.assertRaisesRegex(data.DataError, "disp_occ_1 is 16x48, expected 32x48"):
            data.KittiLayoutDataset(root)[0]
        os.rename(os.path.join(root, "disp_dense_1"), os.path.join(root, "other"))
        with self.assertRaisesRegex(data.DataError, "no frame-t\\+1 disparity folder"):
            data.KittiLayoutDataset(root)

    def test_kitti2015_split(self):
        test, train = data.kitti2015_ids("test"), data.kitti2015_ids("train")
        self.assertEqual((len(test), len(train)), (20, 180))
        self.assertIn("000032", test)
        self.assertNotIn("000032", train)


def write_pfm(path, arr):
    arr = np.asarray(arr, np.float32)
    h, w = arr.shape[:2]
    kind = b"PF" if arr.ndim == 3 else b"Pf"
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, "wb") as f:
        f.write(kind + b"\n%d %d\n-1.0\n" % (w, h) + arr[::-1].astype("<f4").tobytes())


class Ft3dTest(unittest.TestCase):
    def test_split_lists_and_one_pair(self):
        with tempfile.TemporaryDirectory() as root:
            for letter in "ABC":
                for i in range(760):
                    os.makedirs(os.path.join(root, "frames_finalpass", "TRAIN", letter,
                                             f"{i:04d}"))
            train = data.Ft3dDataset(root, "train")
            val = data.Ft3dDataset(root, "val")
            # Section 6: 726 / 737 / 738 usable scenes, the last 50 per letter for validation.
            self.assertEqual(len(train), 9 * (726 + 737 + 738 - 150))
            self.assertEqual(len(val), 9 * 150)
            # A: indices 0..745 minus 20 blacklisted = 726 kept; the last 50 of them start at
            # index 695 (no blacklisted index above 728 ... 745 except 728 itself).
            self.assertEqual(val.pairs[0][:4], ("TRAIN", "A", "0695", 6))
            self.assertNotIn("0728", {p[2] for p in val.pairs if p[1] == "A"})
            self.assertNotIn("0746", {p[2] for p in val.pairs + train.pairs})
            # Write one pair and read it.
            j = os.path.join
            s = j("TRAIN", "A", "0000")
            img = np.zeros((4, 6, 4), np.uint8)
            img[..., 2] = 200  # R in OpenCV's BGRA order
            os.makedirs(j(root, "frames_finalpass", s, "left"))
            for f in ("0006", "0007"):
                cv2.imwrite(j(root, "frames_finalpass", s, "left", f + ".png"), img)
            write_pfm(j(root, "disparity", s, "left", "0006.pfm"), np.full((4, 6), 30.0))
            write_pfm(j(root, "disparity", s, "left", "0007.pfm"), np.full((4, 6), 31.0))
            write_pfm(j(root, "disparity_change", s, "into_future", "left", "0006.pfm"),
                      np.full((4, 6), -2.0))
            flow = np.zeros((4, 6, 3), np.float32)
            flow[..., 0], flow[..., 1] = 3.0, -1.0
            write_pfm(j(root, "optical_flow", s, "into_future", "left",
                        "OpticalFlowIntoFuture_0006_L.pfm"), flow)
            smp = train[0]
            np.testing.assert_array_equal(smp["gt"][0, 0], [3.0, -1.0, 30.0, 28.0])
            np.testing.assert_array_equal(smp["image0"][0, 0], [200, 0, 0])
            self.assertTrue(smp["valid"].all())
            np.testing.assert_array_equal(smp["lidar_src1"], 31.0)
            with self.assertRaisesRegex(data.DataError, "0007.pfm: file not found"):
                os.remove(j(root, "disparity", s, "left", "0007.pfm"))
                train[0]


class MetricsTest(unittest.TestCase):
    def test_hand_case(self):
        gt = np.zeros((1, 4, 4), np.float64)
        gt[0, :] = (10, 0, 20, 100)
        pred = gt.copy()
        pred[0, 1, 2] += 4.0    # d0 error 4 > 3 and > 1 (5 % of 20): D1 outlier
        pred[0, 2, 0] += 2.5    # flow error 2.5 < 3: no outlier
        pred[0, 3, 3] += 3.5    # d1 error 3.5 > 3 but < 5 (5 % of 100): no outlier
        m = metrics.frame_metrics(pred, gt, np.ones((1, 4), bool))
        self.assertEqual((m["D1"], m["D2"], m["Fl"], m["SF"]), (25.0, 0.0, 0.0, 25.0))
        self.assertAlmostEqual(m["SF-EPE"], (4 + 2.5 + 3.5) / 4)

    def test_flow_epe_and_ratio_to_zero_flow(self):
        # True flows (3, 4) and (6, 8): zero flow's EPE = (5 + 10) / 2 = 7.5. Prediction errors
        # 1 px and 2 px: Fl-EPE 1.5, ratio 0.2; zero flow itself scores exactly 1.
        gt = np.zeros((1, 2, 4))
        gt[0, 0, :2], gt[0, 1, :2] = (3, 4), (6, 8)
        gt[0, :, 2:] = 20
        pred = gt.copy()
        pred[0, 0, 0] += 1.0
        pred[0, 1, 1] -= 2.0
        m = metrics.frame_metrics(pred, gt, np.ones((1, 2), bool))
        self.assertAlmostEqual(m["Fl-EPE"], 1.5)
        self.assertAlmostEqual(m["flow-ratio"], 0.2)
        zero = gt.copy()
        zero[..., :2] = 0
        self.assertAlmostEqual(metrics.frame_metrics(zero, gt, np.ones((1, 2), bool))["flow-ratio"], 1.0)
        # Without true motion the ratio is undefined.
        still = np.zeros((1, 1, 4))
        self.assertTrue(np.isnan(metrics.frame_metrics(still, still, np.ones((1, 1), bool))["flow-ratio"]))

    def test_zero_magnitude_uses_absolute_test_and_mask(self):
        gt = np.zeros((1, 2, 4))
        gt[0, :, 2] = 10
        pred = gt.copy()
        pred[0, 0, 3] = 3.5  # d1 GT 0: outlier since error > 3
        pred[0, 1, 0] = 9.0  # masked out
        m = metrics.frame_metrics(pred, gt, np.array([[True, False]]))
        self.assertEqual((m["D2"], m["Fl"], m["SF"]), (100.0, 0.0, 100.0))
        self.assertTrue(np.isnan(metrics.frame_metrics(pred, gt, np.zeros((1, 2), bool))["SF"]))

    def test_nan_prediction_is_an_outlier(self):
        gt = np.ones((1, 2, 4)) * 50
        pred = gt.copy()
        pred[0, 0, 0] = np.nan
        m = metrics.frame_metrics(pred, gt, np.ones((1, 2), bool))
        self.assertEqual(m["SF"], 50.0)
        self.assertEqual(m["SF-EPE"], np.inf)

    def test_nearest_fill_and_baseline(self):
        s = np.zeros((1, 7), np.float32)
        s[0, 1], s[0, 5] = 10.0, 20.0
        filled = metrics.nearest_fill(s)[0]
        np.testing.assert_array_equal(filled[[0, 1, 2, 4, 5, 6]], [10, 10, 10, 20, 20, 20])
        self.assertIn(filled[3], (10.0, 20.0))  # equidistant
        g = np.zeros((3, 3), np.float32)
        g[2, 2] = 5.0
        b = metrics.zero_flow_baseline(g)
        np.testing.assert_array_equal(b[..., 2], np.full((3, 3), 5.0))
        np.testing.assert_array_equal(b[..., :2], 0)
        np.testing.assert_array_equal(b[..., 3], b[..., 2])

    def test_nearest_fill_in_two_dimensions(self):
        lidar = np.zeros((5, 9), np.float32)
        lidar[1, 1], lidar[3, 8] = 10.0, 40.0  # no pixel equally far from both
        got = metrics.nearest_fill(lidar)
        ys, xs = np.mgrid[0:5, 0:9]
        nearer_first = (ys - 1) ** 2 + (xs - 1) ** 2 < (ys - 3) ** 2 + (xs - 8) ** 2
        np.testing.assert_array_equal(got, np.where(nearer_first, 10.0, 40.0))
        self.assertTrue((metrics.nearest_fill(np.zeros((3, 4), np.float32)) == 0).all())


class AugmentTest(unittest.TestCase):
    def test_identity_parameters(self):
        x = np.random.default_rng(0).random((1, 2, 4, 5, 3)).astype(np.float32)
        p = {"sigma": 0.0, "contrast": 1.0, "gain": [1, 1, 1], "gamma": 1.0, "brightness": 0.0}
        y, _ = augment.photometric(x, None, p)
        np.testing.assert_allclose(y, x, atol=1e-6)

    def test_contrast_gain_gamma_brightness(self):
        x = np.zeros((1, 1, 1, 2, 3), np.float32)
        x[..., 0, :], x[..., 1, :] = 0.2, 0.6  # per-image channel mean 0.4
        p = {"sigma": 0.0, "contrast": 0.5, "gain": [1.0, 2.0, 1.0], "gamma": 2.0,
             "brightness": 0.1}
        y, _ = augment.photometric(x, None, p)
        # contrast: 0.3, 0.5; gain ch1: 0.6, 1.0; gamma 2; +0.1; clip.
        np.testing.assert_allclose(y[0, 0, 0, :, 0], [0.09 + 0.1, 0.25 + 0.1], atol=1e-6)
        np.testing.assert_allclose(y[0, 0, 0, :, 1], [0.36 + 0.1, 1.0], atol=1e-6)

    def test_random_draws_in_range(self):
        rng = np.random.default_rng(3)
        for _ in range(200):
            p = augment.draw_params(rng)
            self.assertTrue(0 <= p["sigma"] <= 0.04 and 0.2 <= p["contrast"] <= 1.4)
            self.assertTrue(0.7 <= p["gamma"] <= 1.5 and abs(p["brightness"]) <= 0.4)
            self.assertTrue(np.all((0.5 <= p["gain"]) & (p["gain"] <= 2.0)))


class CameraAugmentTest(unittest.TestCase):
    @staticmethod
    def neutral(b=1, grey=False):
        f = {"exposure": 1.0, "white_balance": np.ones(3, np.float32), "vignetting": 0.0,
             "vignetting_centre": np.zeros(2), "blur_sigma": 0.0, "jpeg_quality": 0}
        return [{"grey": grey, "frames": [dict(f), dict(f)]} for _ in range(b)]

    def test_neutral_parameters_are_the_identity(self):
        x = np.random.default_rng(0).random((2, 2, 8, 10, 3)).astype(np.float32)
        y, _ = augment.camera(x, None, params=self.neutral(2))
        np.testing.assert_array_equal(y, x)

    def test_exposure_differs_between_frames_and_grey_is_luma(self):
        x = np.full((1, 2, 4, 4, 3), 0.5, np.float32)
        x[..., 0] = 0.2
        p = self.neutral(1, grey=True)
        p[0]["frames"][1]["exposure"] = 1.5
        y, _ = augment.camera(x, None, params=p)
        luma = 0.299 * 0.2 + 0.587 * 0.5 + 0.114 * 0.5
        np.testing.assert_allclose(y[0, 0], luma, atol=1e-6)
        np.testing.assert_allclose(y[0, 1], 1.5 * luma, atol=1e-6)

    def test_vignetting_darkens_corners_not_the_centre_and_jpeg_stays_close(self):
        x = np.full((1, 2, 9, 9, 3), 0.8, np.float32)
        p = self.neutral()
        p[0]["frames"][0]["vignetting"] = p[0]["frames"][1]["vignetting"] = 0.3
        p[0]["frames"][1]["jpeg_quality"] = 90
        y, _ = augment.camera(x, None, params=p)
        self.assertAlmostEqual(float(y[0, 0, 4, 4, 0]), 0.8, places=5)
        self.assertAlmostEqual(float(y[0, 0, 0, 0, 0]), 0.8 * 0.7, places=5)
        self.assertLess(float(np.abs(y[0, 1] - y[0, 0]).max()), 0.03)

    def test_random_draws_in_range_and_grey_share(self):
        rng = np.random.default_rng(5)
        ps = augment.draw_camera_params(rng, 2000, 0.25)
        grey = np.mean([p["grey"] for p in ps])
        self.assertTrue(0.2 < grey < 0.3, grey)
        for p in ps:
            a, b = p["frames"]
            self.assertEqual(a["vignetting"], b["vignetting"])
            for f in (a, b):
                self.assertTrue(0.5 < f["exposure"] < 2.0 and 0 <= f["vignetting"] <= 0.35)
                self.assertTrue(f["blur_sigma"] == 0 or 0.3 <= f["blur_sigma"] <= 1.2)
                self.assertTrue(f["jpeg_quality"] == 0 or 50 <= f["jpeg_quality"] <= 95)
        x = rng.random((2, 2, 6, 6, 3)).astype(np.float32)
        y, _ = augment.camera(x, rng, 0.5)
        self.assertTrue(np.isfinite(y).all() and y.min() >= 0 and y.max() <= 1)


if __name__ == "__main__":
    unittest.main()
