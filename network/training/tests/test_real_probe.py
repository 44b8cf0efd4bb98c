"""experiments/real_probe.py: its reader of a real set (grey images, LiDAR rasters, the valid
mask), the grey conversion and D1 at the LiDAR pixels, on hand-made cases."""

import os
import sys
import tempfile
import unittest

import cv2
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:0] = [HERE, os.path.join(HERE, ".."), os.path.join(HERE, "..", "experiments")]
import fake_kitti  # noqa: E402
import real_probe  # noqa: E402


class RealProbeTest(unittest.TestCase):
    def test_lidar_d1_counts_only_the_lidar_pixels_with_the_kitti_rule(self):
        lidar = np.zeros((2, 3), np.float32)
        lidar[0, 0], lidar[1, 2], lidar[0, 1] = 10.0, 100.0, 50.0
        pred = np.zeros((2, 3, 4), np.float32)
        pred[..., 2] = 999.0  # wrong everywhere but where set below
        pred[0, 0, 2] = 13.5   # 3.5 px > 3 and > 5 % of 10: outlier
        pred[1, 2, 2] = 104.0  # 4 px but < 5 % of 100: inlier
        pred[0, 1, 2] = 52.0   # 2 px: inlier
        self.assertAlmostEqual(real_probe.lidar_d1(pred, lidar), 100.0 / 3)
        self.assertTrue(np.isnan(real_probe.lidar_d1(pred, np.zeros((2, 3), np.float32))))

    def test_blank_images_are_one_constant_grey_of_the_same_shape(self):
        img = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
        b = real_probe.blank(img)
        self.assertEqual((b.shape, b.dtype), (img.shape, img.dtype))
        self.assertTrue((b == real_probe.BLANK_GREY).all())

    def test_grey_is_bt601_luma_in_three_channels(self):
        rgb = np.zeros((1, 2, 3), np.uint8)
        rgb[0, 0] = (255, 0, 0)
        rgb[0, 1] = (10, 200, 30)
        g = real_probe.grey(rgb)
        self.assertEqual(g.shape, (1, 2, 3))
        self.assertTrue((g[..., 0] == g[..., 2]).all())
        self.assertEqual(int(g[0, 0, 0]), round(0.299 * 255))
        self.assertEqual(int(g[0, 1, 0]), round(0.299 * 10 + 0.587 * 200 + 0.114 * 30))

    def test_real_frames_read_grey_images_rasters_and_the_joint_valid_mask(self):
        with tempfile.TemporaryDirectory() as root:
            fake_kitti.make_dataset(root, count=1, h=8, w=16)
            # A grey image pair and LiDAR rasters, as dlf-kitti2012 writes them.
            for suf in ("_10", "_11"):
                cv2.imwrite(os.path.join(root, "image_2", "000000" + suf + ".png"),
                            np.full((8, 16), 77, np.uint8))
            for t in (0, 1):
                os.makedirs(os.path.join(root, f"lidar_{t}"))
                lid = np.zeros((8, 16), np.float32)
                lid[3, 4] = 12.0 + t
                cv2.imwrite(os.path.join(root, f"lidar_{t}", "000000_10.png"),
                            fake_kitti.disp_png(lid))
            frames = list(real_probe.real_frames(root))
            self.assertEqual(len(frames), 1)
            im0, im1, l0, l1, gt, valid = frames[0]
            self.assertEqual(im0.shape, (8, 16, 3))
            self.assertTrue((im0 == 77).all() and (im1 == 77).all())
            self.assertEqual(float(l0[3, 4]), 12.0)
            self.assertEqual(float(l1[3, 4]), 13.0)
            self.assertEqual(int((l0 > 0).sum()), 1)
            np.testing.assert_allclose(gt[..., 0], 1.5)
            self.assertFalse(valid[0, 0])  # the fake flow is invalid there
            self.assertEqual(int(valid.sum()), 8 * 16 - 1)

    def test_a_checkpoint_loads_its_average_unless_raw_is_asked(self):
        import torch
        from dlf_torch import trainer
        from dlf_torch.model import DeepLiDARFlow
        net = DeepLiDARFlow(trainer.WIDTH_PRESETS["tiny"]).init_weights_(
            torch.Generator().manual_seed(2))
        cfg = trainer.Config(widths="tiny", ema_decay=0.9)
        avg = trainer.make_weight_average(net, cfg.ema_decay)
        avg.update_parameters(net)
        with torch.no_grad():
            for p in net.parameters():
                p.add_(1.0)
        with tempfile.TemporaryDirectory() as d:
            path = os.path.join(d, "latest.pt")
            trainer.save_checkpoint(path, net, trainer.make_optimizer(net, cfg), cfg,
                                    {"step": 1}, avg)
            got_avg = real_probe.load_model(path).state_dict()
            got_raw = real_probe.load_model(path + ":raw").state_dict()
        for k, v in net.state_dict().items():
            self.assertTrue(torch.equal(got_raw[k], v), k)
            self.assertTrue(torch.equal(got_avg[k], avg.module.state_dict()[k]), k)
        self.assertTrue(any(not torch.equal(got_avg[k], got_raw[k]) for k in got_raw))


if __name__ == "__main__":
    unittest.main()
