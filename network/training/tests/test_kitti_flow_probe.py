"""experiments/kitti_flow_probe.py against the real KITTI flow ground truth in ../shared/data/kitti-flow
(its README gives the ranges: 1242x375, about 16 % valid, u about -184.25 ... 74.61,
v about -7.17 ... 53.27)."""

import os
import sys
import tempfile
import unittest

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:0] = [os.path.join(HERE, ".."), os.path.join(HERE, "..", "experiments")]
import kitti_flow_probe  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.dirname(HERE)))
PAIR = os.path.join(os.environ.get("DLF_SHARED_DATA", os.path.join(REPO, "..", "shared", "data")),
                    "kitti-flow")


class KittiFlowProbeTest(unittest.TestCase):
    def test_reads_the_published_ground_truth(self):
        path = os.path.join(PAIR, "flow_gt.png")
        if not os.path.isfile(path):
            self.skipTest(f"{path} not found (shared data)")
        flow, valid = kitti_flow_probe.read_kitti_flow(path)
        self.assertEqual(flow.shape, (375, 1242, 2))
        self.assertAlmostEqual(valid.mean(), 0.16, delta=0.01)
        u, v = flow[..., 0][valid], flow[..., 1][valid]
        self.assertAlmostEqual(float(u.min()), -184.25, delta=0.02)
        self.assertAlmostEqual(float(u.max()), 74.61, delta=0.02)
        self.assertAlmostEqual(float(v.min()), -7.17, delta=0.02)
        self.assertAlmostEqual(float(v.max()), 53.27, delta=0.02)
        # Zero flow: the error is |gt| and every pixel with |gt| > 3 px is an outlier.
        s = kitti_flow_probe.flow_scores(np.zeros_like(flow), flow, valid)
        mag = np.linalg.norm(flow, axis=2)[valid]
        self.assertAlmostEqual(s["EPE"], float(mag.mean()), places=4)
        self.assertAlmostEqual(s["Fl"], 100.0 * float((mag > 3.0).mean()), places=4)

    def test_missing_pair_is_an_error_naming_the_file(self):
        with tempfile.TemporaryDirectory() as d:
            err = __import__("io").StringIO()
            old, sys.stderr = sys.stderr, err
            try:
                rc = kitti_flow_probe.main(["--weights", "x.safetensors", "--pair", d])
            finally:
                sys.stderr = old
            self.assertEqual(rc, 2)
            self.assertIn(os.path.join(d, "frame1.png"), err.getvalue())


if __name__ == "__main__":
    unittest.main()
