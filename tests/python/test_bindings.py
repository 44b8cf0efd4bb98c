"""The Python module deeplidarflow (python/deeplidarflow_module.cc) against files and frames
with known truth: KITTI PNG round trips on the shared KITTI files, the metrics on hand-made
cases, and the estimator end to end on a generated frame (images, velodyne scans and
calibration read here, independently of the library's readers)."""

import os
import subprocess
import sys
import tempfile
import unittest

import numpy as np

import deeplidarflow as dlf

SOURCE = os.environ.get("DLF_SOURCE_DIR", os.path.join(os.path.dirname(__file__), "..", ".."))
SHARED = next((p for p in (os.path.join(SOURCE, "shared", "data"), os.path.join(SOURCE, "..", "shared", "data"))
               if os.path.isdir(p)), None)
BIN = os.environ.get("DLF_BIN_DIR", "")


def read_calib(path):
    out = {}
    with open(path) as f:
        for line in f:
            key, _, val = line.partition(":")
            try:
                out[key.strip()] = np.array([float(x) for x in val.split()])
            except ValueError:
                pass
    return out


def read_png(path):
    import cv2  # only for reading the test's own inputs
    return cv2.imread(path, cv2.IMREAD_UNCHANGED)


@unittest.skipIf(SHARED is None, "shared/data not found")
class KittiFilesTest(unittest.TestCase):
    def test_disparity_round_trip(self):
        d = dlf.read_kitti_disparity(os.path.join(SHARED, "kitti-2015-disparity", "disp_occ_0_000046_10.png"))
        raw = read_png(os.path.join(SHARED, "kitti-2015-disparity", "disp_occ_0_000046_10.png")).astype(np.float64)
        self.assertEqual(d.shape, raw.shape)
        np.testing.assert_array_equal(np.isnan(d), raw == 0)
        np.testing.assert_allclose(d[raw > 0], raw[raw > 0] / 256.0, rtol=0, atol=1e-6)
        with tempfile.TemporaryDirectory() as tmp:
            dlf.write_kitti_disparity(os.path.join(tmp, "d.png"), d)
            np.testing.assert_array_equal(read_png(os.path.join(tmp, "d.png")), raw.astype(np.uint16))

    def test_flow_round_trip(self):
        f = dlf.read_kitti_flow(os.path.join(SHARED, "kitti-flow", "flow_gt.png"))
        raw = read_png(os.path.join(SHARED, "kitti-flow", "flow_gt.png"))[..., ::-1].astype(np.float64)  # BGR -> RGB
        ok = raw[..., 2] > 0
        self.assertEqual(f.shape, raw.shape[:2] + (2,))
        np.testing.assert_allclose(f[ok, 0], (raw[ok, 0] - 2 ** 15) / 64.0, atol=1e-6)
        np.testing.assert_allclose(f[ok, 1], (raw[ok, 1] - 2 ** 15) / 64.0, atol=1e-6)
        self.assertTrue(np.isnan(f[~ok]).all())

    def test_missing_file_raises(self):
        with self.assertRaisesRegex(FileNotFoundError, "nope.png"):
            dlf.read_kitti_disparity("/nonexistent/nope.png")

    def test_paths_and_exceptions_are_pythons(self):
        # Regression (own-data issue, item 1): pathlib.Path raised TypeError, and every error was
        # a RuntimeError.
        import pathlib
        p = pathlib.Path(SHARED) / "kitti-2015-disparity" / "disp_occ_0_000046_10.png"
        self.assertEqual(dlf.read_kitti_disparity(p).shape, dlf.read_kitti_disparity(str(p)).shape)
        with tempfile.TemporaryDirectory() as tmp:
            bad = pathlib.Path(tmp) / "not_a_png.png"
            bad.write_bytes(b"this is not a PNG")
            with self.assertRaisesRegex(ValueError, "not_a_png.png"):
                dlf.read_kitti_flow(bad)
            with self.assertRaises(OSError):  # a folder that does not exist
                dlf.write_kitti_disparity(pathlib.Path(tmp) / "no" / "d.png", np.ones((4, 4), np.float32))


class MetricsTest(unittest.TestCase):
    def test_hand_made_outliers(self):
        h, w = 10, 20
        flow = np.zeros((h, w, 2), np.float32)
        flow[..., 0] = 4.0
        d0 = np.full((h, w), 30.0, np.float32)
        d1 = np.full((h, w), 31.0, np.float32)
        est_d0 = d0.copy()
        est_d0[:, :5] += 10.0  # a quarter of the pixels: 10 px off (> 3 px and > 5 %)
        r = dlf.evaluate(flow, est_d0, d1, flow, d0, d1)
        self.assertAlmostEqual(r["D1"], 25.0)
        self.assertAlmostEqual(r["D2"], 0.0)
        self.assertAlmostEqual(r["Fl"], 0.0)
        self.assertAlmostEqual(r["SF"], 25.0)
        self.assertAlmostEqual(r["D1_EPE"], 2.5, places=5)

    def test_size_mismatch_raises(self):
        a = np.zeros((4, 4), np.float32)
        with self.assertRaises(ValueError):
            dlf.evaluate(np.zeros((4, 4, 2), np.float32), a, a, np.zeros((4, 5, 2), np.float32),
                         np.zeros((4, 5), np.float32), np.zeros((4, 5), np.float32))


@unittest.skipIf(not BIN, "DLF_BIN_DIR (the build's bin folder) not set")
class EmptyArrayTest(unittest.TestCase):
    # Regression (reliability issue, item 3): an array with a zero dimension segfaulted.
    def test_zero_sized_arrays_raise_value_error(self):
        path = os.path.join(tempfile.mkdtemp(), "f.png")
        for shape in [(5, 0, 2), (0, 5, 2), (0, 0, 2)]:
            with self.assertRaisesRegex(ValueError, "height and width"):
                dlf.write_kitti_flow(path, np.zeros(shape, np.float32))
        with self.assertRaisesRegex(ValueError, "height and width"):
            dlf.write_kitti_disparity(path, np.zeros((0, 4), np.float32))
        a = np.zeros((4, 4), np.float32)
        with self.assertRaisesRegex(ValueError, "height and width"):
            dlf.evaluate(np.zeros((4, 4, 2), np.float32), a, a, np.zeros((4, 0, 2), np.float32),
                         np.zeros((4, 0), np.float32), np.zeros((4, 0), np.float32))
        self.assertFalse(os.path.exists(path))


def box_scene_and_rigs():
    """A wall at 20 m and three brighter boxes at 6-9 m (640x320, f = 500 px), scanned in a
    LiDAR frame (x forward, y left, z up) one point per pixel of every second row: the image,
    the scan, the right camera_from_lidar, one rotated by 1 degree about the camera's y axis,
    and (f, cx, cy)."""
    h, w, f, cx, cy = 320, 640, 500.0, 319.5, 159.5
    img = np.full((h, w, 3), 60, np.uint8)
    depth = np.full((h, w), 20.0)
    for i, (x, y, bw, bh) in enumerate([(80, 60, 120, 150), (300, 120, 90, 160),
                                        (470, 40, 110, 110)]):
        img[y:y + bh, x:x + bw] = 160 + 30 * i
        depth[y:y + bh, x:x + bw] = 6.0 + 1.5 * i
    rows, cols = np.mgrid[0:h:2, 0:w]
    z = depth[rows, cols].ravel()
    cam_pts = np.stack([(cols.ravel() - cx) * z / f, (rows.ravel() - cy) * z / f, z], axis=1)
    right = np.eye(4)
    right[:3, :3] = [[0, -1, 0], [0, 0, -1], [1, 0, 0]]
    scan = cam_pts @ right[:3, :3]  # camera -> LiDAR frame (rows of R^T p)
    a = np.radians(1.0)
    tilt = np.eye(4)
    tilt[:3, :3] = [[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]
    return img, scan, right, tilt, (f, cx, cy)


class EstimatorTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        cls.root = os.path.join(cls.tmp.name, "synth")
        subprocess.run([os.path.join(BIN, "dlf-synth"), "--out", cls.root, "--split", "test", "--count", "1",
                        "--width", "640", "--height", "192", "--lidar_pattern", "raycast", "--lidar_points", "3000"],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def frame(self):
        import cv2
        r = self.root
        cam = read_calib(os.path.join(r, "calib_cam_to_cam", "000000.txt"))
        velo = read_calib(os.path.join(r, "calib_velo_to_cam", "000000.txt"))
        p2, p3 = cam["P_rect_02"].reshape(3, 4), cam["P_rect_03"].reshape(3, 4)
        fx = p2[0, 0]
        baseline = (p2[0, 3] - p3[0, 3]) / fx
        t = np.eye(4)
        t[:3, :3] = velo["R"].reshape(3, 3)
        t[:3, 3] = velo["T"]
        if "R_rect_00" in cam:  # rectified camera from the unrectified one
            rr = np.eye(4)
            rr[:3, :3] = cam["R_rect_00"].reshape(3, 3)
            t = rr @ t
        # The rectified left colour camera sits at -P2[0, 3] / fx along x from camera 0.
        t[0, 3] += p2[0, 3] / fx
        rig = dlf.Rig(fx, p2[1, 1], p2[0, 2], p2[1, 2], baseline, t)
        img = [cv2.imread(os.path.join(r, "image_2", f"000000_{k}.png")) for k in ("10", "11")]  # BGR
        scans = [np.fromfile(os.path.join(r, "velodyne", f"000000_{k}.bin"), np.float32).reshape(-1, 4)
                 for k in ("10", "11")]
        return rig, img, scans

    def test_estimate_end_to_end(self):
        rig, img, scans = self.frame()
        est = dlf.SceneFlowEstimator(rig, methods=["conventional", "conventional_refined"], threads=2)
        r = est.estimate(img[0], img[1], scans[0], scans[1], channel_order="bgr")
        self.assertEqual(sorted(r), ["conventional", "conventional_refined"])
        gt_flow = dlf.read_kitti_flow(os.path.join(self.root, "flow_occ", "000000_10.png"))
        gt_d0 = dlf.read_kitti_disparity(os.path.join(self.root, "disp_occ_0", "000000_10.png"))
        gt_d1 = dlf.read_kitti_disparity(os.path.join(self.root, "disp_occ_1", "000000_10.png"))
        h, w = gt_d0.shape
        sf = {}
        for name, e in r.items():
            self.assertEqual(e["flow"].shape, (h, w, 2))
            self.assertEqual(e["d0"].shape, (h, w))
            self.assertEqual(e["motion"].shape, (h, w, 3))
            self.assertEqual(e["point_motion"].shape, (len(scans[0]), 3))
            m = dlf.evaluate(e["flow"], e["d0"], e["d1"], gt_flow, gt_d0, gt_d1)
            sf[name] = m["SF"]
            self.assertLess(m["D1"], 40.0, name)  # LiDAR-anchored depth on a driving frame
            # Both keep their own LiDAR input: the share of its points their d0 misses.
            self.assertGreater(e["lidar_points"], 0)
            self.assertLess(e["lidar_disagreeing_percent"], 5.0, name)
            # Each valid LiDAR point's motion is the motion of its pixel.
            ok = e["point_valid"]
            self.assertGreater(ok.sum(), 0.3 * len(ok))
            px = e["point_pixel"][ok]
            np.testing.assert_allclose(e["point_motion"][ok], e["motion"][px[:, 1], px[:, 0]], atol=1e-5)
        self.assertLess(sf["conventional_refined"], sf["conventional"])
        # The refined method's camera motion: a rigid transform whose forward motion is about
        # the generator's ego speed (driving profile: up to 1.5 m per frame), a static mask,
        # and the conventional method's d0 confidence in [0, 1].
        t = r["conventional_refined"]["ego_motion"]
        self.assertEqual(t.shape, (4, 4))
        np.testing.assert_allclose(t[:3, :3] @ t[:3, :3].T, np.eye(3), atol=1e-6)
        self.assertLess(np.linalg.norm(t[:3, 3]), 2.0)
        self.assertIsNone(r["conventional"]["ego_motion"])
        mask = r["conventional_refined"]["static_mask"]
        self.assertEqual(mask.shape, (h, w))
        self.assertGreater((mask == 255).mean(), 0.3)  # a driving scene is mostly static
        conf = r["conventional"]["confidence"]
        self.assertEqual(conf.shape, (h, w))
        self.assertTrue(((conf >= 0) & (conf <= 1)).all())
        self.assertIsNone(r["conventional_refined"]["confidence"])
        # The same images in RGB order give the same estimate.
        r2 = est.estimate(img[0][..., ::-1], img[1][..., ::-1], scans[0], scans[1], channel_order="rgb")
        np.testing.assert_array_equal(r2["conventional"]["flow"], r["conventional"]["flow"])

    def test_own_motion_is_zero_on_the_static_background(self):
        # Regression (own-data issue, item 4): `motion` includes the camera's motion; mapping
        # needs each point's own motion. On the generator's ground-truth background (obj_map 0)
        # the refined method's own motion is about 0 while its motion is the camera's.
        rig, img, scans = self.frame()
        est = dlf.SceneFlowEstimator(rig, methods=["conventional", "conventional_refined"], threads=1)
        r = est.estimate(img[0], img[1], scans[0], scans[1], channel_order="bgr")
        self.assertIsNone(r["conventional"]["own_motion"])  # no camera motion estimated
        e = r["conventional_refined"]
        own, mot = e["own_motion"], e["motion"]
        self.assertEqual(own.shape, mot.shape)
        bg = (read_png(os.path.join(self.root, "obj_map", "000000_10.png")) == 0)
        ok = bg & np.isfinite(own).all(axis=2)
        self.assertGreater(ok.sum(), 0.3 * bg.sum())
        own_m = np.linalg.norm(own[ok], axis=1)
        cam_m = np.linalg.norm(mot[ok], axis=1)
        self.assertGreater(np.median(cam_m), 0.1)   # the camera moves (0.25 m on this frame)
        self.assertLess(np.median(own_m), 0.01)     # the background does not
        np.testing.assert_array_equal(np.isnan(own), np.isnan(mot))
        # Per LiDAR point: the own motion of its pixel; points and motions stop at max_depth.
        v = e["point_valid"]
        px = e["point_pixel"][v]
        np.testing.assert_allclose(e["point_own_motion"][v], own[px[:, 1], px[:, 0]], atol=1e-6)
        z = e["points"][..., 2]
        self.assertTrue((z[np.isfinite(z)] <= 80.0).all())
        near = dlf.SceneFlowEstimator(rig, methods=["conventional"], threads=1, max_depth=20.0)
        z20 = near.estimate(img[0], img[1], scans[0], scans[1], channel_order="bgr")["conventional"]["points"][..., 2]
        self.assertTrue((z20[np.isfinite(z20)] <= 20.0).all())
        self.assertLess(np.isfinite(z20).sum(), np.isfinite(z).sum())

    def test_motion_is_nan_exactly_where_an_end_is_missing_or_too_far(self):
        # User-frictions issue, item 4: "motion is NaN at some valid points". By design: a
        # motion needs both ends, so it is NaN where d1 is missing or the point at t+1 lies
        # beyond max_depth, while the point at t is valid.
        rig, img, scans = self.frame()
        est = dlf.SceneFlowEstimator(rig, methods=["conventional"], threads=1, max_depth=30.0)
        e = est.estimate(img[0], img[1], scans[0], scans[1], channel_order="bgr")["conventional"]
        points_ok = np.isfinite(e["points"]).all(axis=2)
        motion_ok = np.isfinite(e["motion"]).all(axis=2)
        self.assertFalse((motion_ok & ~points_ok).any())
        with np.errstate(divide="ignore", invalid="ignore"):
            z1 = rig.fx * rig.baseline / e["d1"]
        expected = points_ok & (e["d1"] > 0) & (z1 <= 30.0)
        differ = expected != motion_ok
        self.assertLessEqual(differ.sum(), 0.0005 * differ.size)  # rounding at z1 = 30 m only
        self.assertGreater((points_ok & ~motion_ok).sum(), 0)  # such points exist on this frame

    def test_static_mask_is_the_written_one(self):
        # One definition of "static" (the final motion label 0): the mask Python returns is the
        # static_mask PNG dlf-run writes for the same frame, pixel for pixel (it used to be the
        # pre-assignment probability >= 0.5, which differs on reassigned segments).
        out = os.path.join(self.tmp.name, "run_static")
        subprocess.run([os.path.join(BIN, "dlf-run"), "--root", self.root, "--out", out, "--methods",
                        "conventional_refined", "--threads", "1", "--quiet", "--pfm=false", "--ply=false"],
                       check=True, stdout=subprocess.DEVNULL)
        pipe = dlf.Pipeline(methods=["conventional_refined"], threads=1)
        mask = pipe.process(dlf.FrameSource(root=self.root), "000000")["conventional_refined"]["static_mask"]
        png = read_png(os.path.join(out, "conventional_refined", "static_mask", "000000_10.png"))
        labels = read_png(os.path.join(out, "conventional_refined", "motion_labels", "000000_10.png"))
        np.testing.assert_array_equal(mask, png)
        np.testing.assert_array_equal(mask == 255, labels == 1)  # PNG labels: 1 = static
        self.assertGreater((labels != 1).sum(), 0)  # the frame has moving or free pixels

    def test_a_misaligned_rig_gives_a_warning(self):
        # The box scene through the right rig, then one rotated by 1 degree (one frame alone).
        import warnings
        img, scan, right, tilt, (f, cx, cy) = box_scene_and_rigs()
        for rig_t, expect in ((right, False), (tilt @ right, True)):
            est = dlf.SceneFlowEstimator(dlf.Rig(f, f, cx, cy, 0.5, rig_t), methods=["conventional"],
                                         threads=1, pooled_alignment_frames=0)
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                est.estimate(img, img, scan, scan, channel_order="rgb")
            msgs = [str(c.message) for c in caught if issubclass(c.category, UserWarning)]
            hits = [m for m in msgs if "depth edges" in m]
            self.assertEqual(bool(hits), expect, msgs)
            if expect:
                self.assertIn("about the camera's y axis", hits[0])

    def test_the_first_frames_are_pooled_into_one_calibration_check(self):
        # The same box scene through a rig 1 degree off: with pooled_alignment_frames=2 the
        # second call also warns about the pooled check, once; the third does not.
        import warnings
        img, scan, right, tilt, (f, cx, cy) = box_scene_and_rigs()
        est = dlf.SceneFlowEstimator(dlf.Rig(f, f, cx, cy, 0.5, tilt @ right),
                                     methods=["conventional"], threads=1,
                                     pooled_alignment_frames=2)
        pooled = []
        for _ in range(3):
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                est.estimate(img, img, scan, scan, channel_order="rgb")
            pooled.append([str(c.message) for c in caught
                           if "calibration check (first 2 frames pooled)" in str(c.message)])
        self.assertEqual([len(p) for p in pooled], [0, 1, 0], pooled)
        with self.assertRaises(ValueError):
            dlf.SceneFlowEstimator(dlf.Rig(f, f, cx, cy, 0.5, right), methods=["conventional"],
                                   pooled_alignment_frames=-1)
    def test_bad_input_raises(self):
        rig, img, scans = self.frame()
        est = dlf.SceneFlowEstimator(rig, methods=["conventional"])
        with self.assertRaisesRegex(ValueError, "channel_order"):
            est.estimate(img[0], img[1], scans[0], scans[1], channel_order="gbr")
        with self.assertRaisesRegex(ValueError, "N x 3"):
            est.estimate(img[0], img[1], scans[0][:, :2], scans[1], channel_order="bgr")
        with self.assertRaises(ValueError):
            est.estimate(img[0], img[1][:100], scans[0], scans[1], channel_order="bgr")
        with self.assertRaises(ValueError):  # no point in front of the camera
            est.estimate(img[0], img[1], np.zeros((0, 3)), scans[1], channel_order="bgr")
        with self.assertRaisesRegex(ValueError, "4 x 4 or 3 x 4"):
            dlf.Rig(700, 700, 300, 100, 0.5, np.eye(3))
        with self.assertRaises(FileNotFoundError):
            dlf.SceneFlowEstimator(rig, methods=["network"], model="/nonexistent/w.safetensors")

    def test_images_are_refused_rather_than_cast(self):
        # Regression (own-data issue, item 1): a float image in [0, 1] was cast to uint8 (all 0
        # or 1) and ran, Fl 77 %; the channel order defaulted to RGB while cv2 reads BGR.
        rig, img, scans = self.frame()
        est = dlf.SceneFlowEstimator(rig, methods=["conventional"], threads=1)
        with self.assertRaisesRegex(ValueError, "dtype float32, expected uint8"):
            est.estimate(img[0].astype(np.float32) / 255, img[1].astype(np.float32) / 255,
                         scans[0], scans[1], channel_order="bgr")
        with self.assertRaisesRegex(ValueError, "channel_order is required"):
            est.estimate(img[0], img[1], scans[0], scans[1])
        # Grey images run (as in the CLI) and need no channel order: the same estimate as the
        # grey image replicated to three channels.
        g = [im.mean(axis=2).round().astype(np.uint8) for im in img]
        r = est.estimate(g[0], g[1], scans[0], scans[1])
        r3 = est.estimate(np.dstack([g[0]] * 3), np.dstack([g[1]] * 3), scans[0], scans[1],
                          channel_order="rgb")
        np.testing.assert_array_equal(r["conventional"]["flow"], r3["conventional"]["flow"])
        with self.assertRaisesRegex(ValueError, "grey"):
            est.estimate(g[0], img[1], scans[0], scans[1], channel_order="bgr")

    def test_rig_from_kitti_files_and_3x4(self):
        # Rig.from_kitti is the rig this test builds by hand from the same files (frame()), and
        # a 3 x 4 [R | t] is the 4 x 4 without its last row.
        rig, _, _ = self.frame()
        import pathlib
        r = pathlib.Path(self.root)
        k = dlf.Rig.from_kitti(r / "calib_cam_to_cam" / "000000.txt", r / "calib_velo_to_cam" / "000000.txt")
        for a in ("fx", "fy", "cx", "cy", "baseline"):
            self.assertAlmostEqual(getattr(k, a), getattr(rig, a), places=9)
        np.testing.assert_allclose(k.camera_from_lidar, rig.camera_from_lidar, atol=1e-9)
        r34 = dlf.Rig(rig.fx, rig.fy, rig.cx, rig.cy, rig.baseline, rig.camera_from_lidar[:3])
        np.testing.assert_array_equal(r34.camera_from_lidar, rig.camera_from_lidar)
        with self.assertRaises(FileNotFoundError):
            dlf.Rig.from_kitti(r / "nope.txt", r / "calib_velo_to_cam" / "000000.txt")
        with self.assertRaises(FileNotFoundError):
            dlf.Rig.from_file(r / "rig.json")


@unittest.skipIf(not BIN, "DLF_BIN_DIR (the build's bin folder) not set")
class SequenceTest(unittest.TestCase):
    """A KITTI raw drive (date-level calibration) built from a generated frame, run from the
    CLI and from Python: the same estimates."""

    @classmethod
    def setUpClass(cls):
        import shutil
        cls.tmp = tempfile.TemporaryDirectory()
        t = cls.tmp.name
        cls.root = os.path.join(t, "synth")
        subprocess.run([os.path.join(BIN, "dlf-synth"), "--out", cls.root, "--split", "test", "--count", "1",
                        "--width", "320", "--height", "96", "--lidar_points", "1500"],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        date = os.path.join(t, "2011_09_26")
        cls.drive = os.path.join(date, "2011_09_26_drive_0001_sync")
        os.makedirs(os.path.join(cls.drive, "image_02", "data"))
        os.makedirs(os.path.join(cls.drive, "velodyne_points", "data"))
        shutil.copy(os.path.join(cls.root, "calib_cam_to_cam", "000000.txt"), os.path.join(date, "calib_cam_to_cam.txt"))
        shutil.copy(os.path.join(cls.root, "calib_velo_to_cam", "000000.txt"), os.path.join(date, "calib_velo_to_cam.txt"))
        for k, time in enumerate(("10", "11", "10")):
            shutil.copy(os.path.join(cls.root, "image_2", f"000000_{time}.png"),
                        os.path.join(cls.drive, "image_02", "data", f"{k:010d}.png"))
            shutil.copy(os.path.join(cls.root, "velodyne", f"000000_{time}.bin"),
                        os.path.join(cls.drive, "velodyne_points", "data", f"{k:010d}.bin"))
        cls.out = os.path.join(t, "out")
        subprocess.run([os.path.join(BIN, "dlf-run"), "--kitti_raw", cls.drive, "--frames", "0-0", "--out", cls.out,
                        "--methods", "conventional", "--threads", "1", "--quiet", "--pfm=false", "--ply=false"],
                       check=True, stdout=subprocess.DEVNULL)

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def test_raw_drive_from_python_gives_the_cli_estimate(self):
        src = dlf.FrameSource(kitti_raw=self.drive)
        self.assertEqual(src.ids, ["0000000000", "0000000001"])
        self.assertIn("KITTI raw drive", src.describe())
        frame = src.load("0000000000")
        self.assertEqual(frame["image0"].shape, (96, 320, 3))
        # The 3D scans too (own-data issue, item 1): the drive's files, unchanged.
        raw = np.fromfile(os.path.join(self.drive, "velodyne_points", "data", "0000000000.bin"), np.float32)
        np.testing.assert_array_equal(frame["scan0"], raw.reshape(-1, 4))
        self.assertEqual(frame["scan1"].shape[1], 4)
        self.assertGreater(np.isfinite(frame["lidar0"]).sum(), 1000)
        self.assertNotIn("gt_flow", frame)
        pipe = dlf.Pipeline(methods=["conventional"], threads=1)
        r = pipe.process(src, "0000000000")["conventional"]
        # Per point of the frame-t scan, as estimate() gives it (own-data issue, item 1).
        self.assertEqual(r["point_motion"].shape, (len(frame["scan0"]), 3))
        ok = r["point_valid"]
        self.assertGreater(ok.sum(), 1000)
        px = r["point_pixel"][ok]
        at = r["motion"][px[:, 1], px[:, 0]]  # NaN where the pixel's point leaves max_depth
        near = np.isfinite(at).all(axis=1)
        self.assertGreater(near.mean(), 0.8)
        np.testing.assert_array_equal(r["point_motion"][ok][near], at[near])
        cli_d0 = dlf.read_kitti_disparity(os.path.join(self.out, "conventional", "disp_0", "0000000000_10.png"))
        cli_flow = dlf.read_kitti_flow(os.path.join(self.out, "conventional", "flow", "0000000000_10.png"))
        np.testing.assert_array_equal(np.isnan(cli_d0), ~(r["d0"] > 0))
        ok = np.isfinite(cli_d0)
        np.testing.assert_allclose(r["d0"][ok], cli_d0[ok], atol=1.0 / 256 + 1e-6)  # the PNG's 1/256 px steps
        np.testing.assert_allclose(r["flow"], cli_flow, atol=1.0 / 64 + 1e-5)
        # The dataset root has ground truth: load() returns it.
        frame = dlf.FrameSource(root=self.root).load("000000")
        self.assertEqual(frame["gt_d0"].shape, (96, 320))

    def test_bad_sources_raise(self):
        with self.assertRaisesRegex(ValueError, "exactly one"):
            dlf.FrameSource()
        with self.assertRaisesRegex(FileNotFoundError, "nothing_here"):
            dlf.FrameSource(kitti_raw=os.path.join(self.tmp.name, "nothing_here"))
        with self.assertRaisesRegex(ValueError, "images and scans") as e:  # no CLI flag names
            dlf.FrameSource(rig=os.path.join(self.tmp.name, "rig.json"))
        self.assertNotIn("--", str(e.exception))


if __name__ == "__main__":
    unittest.main()
