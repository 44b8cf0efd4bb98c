"""real_card.py: D1 at the LiDAR pixels, the card's section replaced or appended, and its
refusals (missing model, card or source), without running the C++ tools."""

import os
import subprocess
import sys
import tempfile
import unittest

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:0] = [os.path.join(HERE, "..")]
import real_card  # noqa: E402


class RealCardTest(unittest.TestCase):
    def test_d1_at_lidar_uses_only_the_lidar_pixels_and_the_kitti_rule(self):
        lidar = np.zeros((2, 3), np.float32)
        lidar[0, 0], lidar[1, 2], lidar[0, 1] = 10.0, 100.0, 50.0
        est = np.full((2, 3), 999.0, np.float32)  # wrong everywhere but where set below
        est[0, 0] = 13.5   # 3.5 px > 3 and > 5 % of 10: outlier
        est[1, 2] = 104.0  # 4 px but < 5 % of 100: inlier
        est[0, 1] = np.nan  # no estimate: counted as 0, an outlier
        d1, n = real_card.d1_at_lidar(est, lidar)
        self.assertEqual(n, 3)
        self.assertAlmostEqual(d1, 200.0 / 3)
        d1, n = real_card.d1_at_lidar(est, np.zeros((2, 3), np.float32))
        self.assertTrue(np.isnan(d1))
        self.assertEqual(n, 0)
        with self.assertRaises(ValueError):
            real_card.d1_at_lidar(est, np.zeros((3, 2), np.float32))

    def test_the_section_is_replaced_in_place_or_appended(self):
        new = real_card.SECTION + "\n\nnew table\n"
        card = "# Card\n\n## Data\nd\n\n" + real_card.SECTION + "\n\nold table\n\n## Metrics\nm\n"
        out = real_card.replace_section(card, new)
        self.assertEqual(out, "# Card\n\n## Data\nd\n\n" + real_card.SECTION +
                         "\n\nnew table\n\n## Metrics\nm\n")
        self.assertEqual(real_card.replace_section(out, new), out)  # idempotent
        last = "# Card\n\n" + real_card.SECTION + "\nold\n"
        self.assertEqual(real_card.replace_section(last, new), "# Card\n\n" + new)
        self.assertEqual(real_card.replace_section("# Card\n", new), "# Card\n\n" + new)

    def test_the_section_reports_both_methods_and_the_lidar_d1(self):
        dense = {"D1": 1.0, "D2": 2.0, "Fl": 3.0, "SF": 4.0, "SF_EPE": 0.5}
        table = {"network": {"dense": dense}, "network_refined": {"dense": dense}}
        text = real_card.section("m.safetensors", [(5000, table, 12.345)], 5, "/x/kitti-2012-flow")
        self.assertIn("| network | 5000 | 1.00 | 2.00 | 3.00 | 4.00 | 0.500 | 12.35 |", text)
        self.assertIn("| network + refined | 5000 | 1.00 | 2.00 | 3.00 | 4.00 | 0.500 |  |", text)
        self.assertIn("kitti-2012-flow", text)

    def test_bad_arguments_are_refused_with_one_line(self):
        script = os.path.join(HERE, "..", "real_card.py")
        with tempfile.TemporaryDirectory() as d:
            card = os.path.join(d, "card.md")
            with open(card, "w") as f:
                f.write("# Card\n")
            for args, text in (
                    (["--model", os.path.join(d, "none.safetensors"), "--card", card], "--model"),
                    (["--model", card, "--card", os.path.join(d, "none.md")], "--card"),
                    (["--model", card, "--card", card, "--src", d], "no image_0 folder"),
                    (["--model", card, "--card", card, "--src", d, "--points", "x"], "")):
                r = subprocess.run([sys.executable, script] + args, capture_output=True, text=True)
                self.assertNotEqual(r.returncode, 0, args)
                self.assertIn("real_card.py: error:", r.stderr, args)
                self.assertIn(text, r.stderr, args)
                self.assertNotIn("Traceback", r.stderr, args)
            with open(card) as f:
                self.assertEqual(f.read(), "# Card\n")  # untouched


if __name__ == "__main__":
    unittest.main()
