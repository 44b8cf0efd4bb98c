"""experiments/tile_probe.py: the tiles cover the frame, and averaging overlapping tiles reproduces any
output that depends only on the pixel (independent truth: the input itself)."""

import os
import sys
import unittest

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:0] = [os.path.join(HERE, ".."), os.path.join(HERE, "..", "experiments")]
import tile_probe  # noqa: E402


class TileProbeTest(unittest.TestCase):
    def test_origins_cover_the_side_with_the_fewest_tiles(self):
        for size, tile in [(375, 192), (1242, 384), (384, 384), (1000, 64), (193, 192)]:
            o = tile_probe.tile_origins(size, tile)
            self.assertEqual(o[0], 0)
            self.assertEqual(o[-1], size - tile)
            self.assertEqual(len(o), -(-size // tile))
            covered = np.zeros(size, bool)
            for x in o:
                covered[x:x + tile] = True
            self.assertTrue(covered.all(), (size, tile, o))
        self.assertEqual(tile_probe.tile_origins(1242, 384), [0, 286, 572, 858])

    def test_tile_larger_than_the_frame_is_an_error(self):
        with self.assertRaises(ValueError):
            tile_probe.tile_origins(100, 192)
        with self.assertRaises(ValueError):
            tile_probe.tile_origins(100, 0)

    def test_pixelwise_output_survives_tiling_exactly(self):
        rng = np.random.default_rng(0)
        a = rng.normal(size=(375, 1242, 3))
        b = rng.normal(size=(375, 1242))
        out = tile_probe.tiled(lambda x, y: np.concatenate([x, y[..., None] ** 2], axis=2),
                               (a, b), (192, 384))
        np.testing.assert_allclose(out[..., :3], a, atol=1e-12)
        np.testing.assert_allclose(out[..., 3], b ** 2, atol=1e-12)

    def test_overlaps_are_averaged(self):
        calls = []

        def f(x):
            calls.append(x.shape)
            return np.full(x.shape[:2] + (1,), float(len(calls)))

        out = tile_probe.tiled(f, (np.zeros((4, 6)),), (4, 4))  # tiles at x 0 and 2
        self.assertEqual(len(calls), 2)
        np.testing.assert_allclose(out[0, :, 0], [1, 1, 1.5, 1.5, 2, 2])

    def test_flow_scores_of_zero_flow(self):
        gt = np.zeros((2, 3, 4))
        gt[..., 0] = [[0, 1, 4], [10, 2, 0]]
        valid = np.ones((2, 3), bool)
        epe, fl = tile_probe.flow_scores(np.zeros_like(gt), gt, valid)
        self.assertAlmostEqual(epe, 17 / 6)
        self.assertAlmostEqual(fl, 100 * 2 / 6)  # |gt| 4 and 10 exceed 3 px and 5 %

    def test_folder_without_frames_is_an_error_naming_it(self):
        import io
        import tempfile
        with tempfile.TemporaryDirectory() as d:
            err, old = io.StringIO(), sys.stderr
            sys.stderr = err
            try:
                rc = tile_probe.main(["--weights", "x.safetensors", "--data", d])
            finally:
                sys.stderr = old
            self.assertEqual(rc, 2)
            self.assertIn(d, err.getvalue())


if __name__ == "__main__":
    unittest.main()
