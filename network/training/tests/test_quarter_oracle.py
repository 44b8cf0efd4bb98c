"""experiments/quarter_oracle.py: the best quarter-resolution output of a disparity map."""

import os
import sys
import unittest

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:0] = [os.path.join(HERE, ".."), os.path.join(HERE, "..", "experiments")]
import quarter_oracle  # noqa: E402


class QuarterOracleTest(unittest.TestCase):
    def test_a_plane_is_reproduced_and_a_step_errs_only_at_the_step(self):
        flat = np.full((16, 24), 30.0, np.float32)
        np.testing.assert_allclose(quarter_oracle.quarter_oracle(flat), flat, rtol=1e-6)
        step = flat.copy()
        step[:, 12:] = 60.0  # a depth edge on a cell boundary
        err = np.abs(quarter_oracle.quarter_oracle(step) - step)
        self.assertLess(err[:, :9].max(), 1e-4)   # far from the edge: exact
        self.assertLess(err[:, 15:].max(), 1e-4)
        self.assertGreater(err[:, 10:14].max(), 3.0)  # at it: blurred by the upsampling

    def test_empty_cells_take_the_nearest_filled_value(self):
        gt = np.zeros((8, 8), np.float32)
        gt[0:4, 0:4] = 20.0  # one filled cell of four
        np.testing.assert_allclose(quarter_oracle.quarter_oracle(gt), 20.0, rtol=1e-6)
        self.assertTrue((quarter_oracle.quarter_oracle(np.zeros((8, 8), np.float32)) == 0).all())


if __name__ == "__main__":
    unittest.main()
