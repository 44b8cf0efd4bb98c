"""dlf-adapt (adapt.py) and its losses (dlf_torch/adapt.py): analytic cases of the loss terms,
the tool on a tiny model and a fake frame source (weights written, input untouched, resume,
bad input)."""

import argparse
import hashlib
import io
import os
import signal
import subprocess
import sys
import tempfile
import unittest
from unittest import mock

import numpy as np
import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import adapt as tool  # noqa: E402
from dlf_torch import adapt  # noqa: E402
from dlf_torch.model import DeepLiDARFlow, Widths  # noqa: E402

TINY = Widths(pyramid=[4, 4, 6, 6, 8, 8], fusion_depth=3, fusion_out=5,
              estimator=[6, 6, 5, 4, 4], context=[6, 6, 6, 5, 4, 4])


def textured(h, w, seed):
    rng = np.random.default_rng(seed)
    base = rng.uniform(0, 255, (h // 4 + 2, w // 4 + 2))
    img = np.kron(base, np.ones((4, 4)))[:h, :w]
    return np.repeat(img[:, :, None], 3, axis=2).astype(np.uint8)


class FakeSource:
    """ids and load(id) as deeplidarflow.FrameSource gives them: a scene shifted 2 px right
    between the frames, LiDAR disparity 8 px at 400 pixels (NaN elsewhere)."""

    def __init__(self, n=2, h=128, w=192, no_lidar=()):
        self.ids = [f"{i:06d}" for i in range(n)]
        self.h, self.w, self.no_lidar = h, w, set(no_lidar)

    def load(self, fid):
        i = self.ids.index(fid)
        im0 = textured(self.h, self.w, i)
        im1 = np.roll(im0, 2, axis=1)
        rng = np.random.default_rng(100 + i)
        lid = []
        for t in range(2):
            d = np.full((self.h, self.w), np.nan, np.float32)
            if fid not in self.no_lidar:
                idx = rng.choice(self.h * self.w, 400, replace=False)
                d.flat[idx] = 8.0
            lid.append(d)
        return {"id": fid, "image0": im0, "image1": im1, "lidar0": lid[0], "lidar1": lid[1]}


def read(path):
    with open(path, encoding="utf-8") as f:
        return f.read()


def digest(path):
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


class LossTermsTest(unittest.TestCase):
    def test_census_distance_is_zero_for_identical_images_and_ignores_gain(self):
        g = adapt.grey_tensor(textured(32, 48, 0))
        c = adapt.census(g)
        self.assertEqual(float(adapt.census_distance(c, c).abs().max()), 0.0)
        # A global gain changes the descriptor only a little (ternary census is robust to it).
        brighter = adapt.census_distance(c, adapt.census(g * 1.2)).mean()
        other = adapt.census_distance(c, adapt.census(adapt.grey_tensor(textured(32, 48, 1))))
        self.assertLess(float(brighter), 0.2 * float(other.mean()))

    def test_warp_by_an_integer_flow_moves_the_image(self):
        g = adapt.grey_tensor(textured(32, 48, 0))
        shifted = torch.roll(g, 3, dims=3)
        flow = torch.zeros(1, 2, 32, 48)
        flow[:, 0] = 3.0
        warped, inside = adapt.warp(shifted, flow)
        self.assertTrue(torch.allclose(warped[..., :45], g[..., :45], atol=1e-5))
        self.assertEqual(float(inside[..., 45:].max()), 0.0)
        self.assertEqual(float(inside[..., :45].min()), 1.0)

    def test_the_true_flow_has_the_lowest_loss(self):
        im0 = textured(64, 96, 3)
        im1 = np.roll(im0, 2, axis=1)
        g0, g1 = adapt.grey_tensor(im0), adapt.grey_tensor(im1)
        lid = torch.zeros(1, 1, 64, 96)
        lid[..., ::7, ::5] = 8.0
        w = adapt.AdaptLossWeights()

        def outputs(u, d):
            fw = torch.zeros(1, 4, 64, 96)
            fw[:, 0], fw[:, 2], fw[:, 3] = u, d, d
            bw = fw.clone()
            bw[:, 0] = -u
            return fw, bw

        true = adapt.pair_losses(*outputs(2.0, 8.0), g0, g1, lid, lid, w)
        for u, d in ((0.0, 8.0), (2.0, 6.0), (3.5, 8.0)):
            wrong = adapt.pair_losses(*outputs(u, d), g0, g1, lid, lid, w)
            self.assertLess(float(true["total"]), float(wrong["total"]), (u, d))
        self.assertLess(float(true["lidar"]), 0.011)  # Charbonnier floor 0.01
        self.assertGreater(float(true["visible"]), 0.9)

    def test_forward_backward_check_marks_inconsistent_pixels(self):
        f = torch.zeros(1, 2, 8, 8)
        f[:, 0] = 1.0
        bw = -f.clone()
        bw[..., :4, :] = 3.0  # the top half disagrees
        vis = adapt.visible_mask(f, bw, torch.ones(1, 1, 8, 8))
        self.assertEqual(float(vis[..., 4:, :].min()), 1.0)
        self.assertEqual(float(vis[..., :4, :].max()), 0.0)


class AdaptToolTest(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.dir = self.tmp.name
        torch.manual_seed(0)
        net = DeepLiDARFlow(TINY)
        net.init_weights_(torch.Generator().manual_seed(1), bias_range=0.1)
        self.model = os.path.join(self.dir, "in.safetensors")
        net.save_safetensors(self.model)
        self.out = os.path.join(self.dir, "adapted.safetensors")

    def tearDown(self):
        self.tmp.cleanup()

    def args(self, *extra):
        return tool.parse_args(["--root", "unused", "--model", self.model, "--out", self.out,
                                "--steps_per_frame", "2", "--lr", "1e-3", "--threads", "1",
                                "--progress", "off", *extra])

    def run_tool(self, source=None, *extra):
        with mock.patch("sys.stderr", new=io.StringIO()):
            return tool.run(self.args(*extra), FakeSource() if source is None else source)

    def weights(self, path):
        net, meta = DeepLiDARFlow.from_safetensors(path)
        return {k: v.detach().clone() for k, v in net.state_dict().items()}, meta

    def test_writes_adapted_weights_and_card_and_leaves_the_input(self):
        before = digest(self.model)
        self.assertEqual(self.run_tool(), 0)
        self.assertEqual(digest(self.model), before)
        w_in, _ = self.weights(self.model)
        w_out, meta = self.weights(self.out)
        self.assertTrue(any(not torch.equal(w_in[k], w_out[k]) for k in w_in))
        self.assertIn("dlf-adapt", meta["dlf.provenance"])
        card = read(os.path.join(self.dir, "adapted.md"))
        self.assertIn("000000, 000001", card)
        self.assertIn("Steps: 4 (2 per frame pair", card)

    def test_resumed_run_equals_an_uninterrupted_one(self):
        self.assertEqual(self.run_tool(), 0)
        straight, _ = self.weights(self.out)
        os.unlink(self.out)
        self.assertEqual(self.run_tool(None, "--fresh", "--stop_at_step", "1"), 0)
        self.assertFalse(os.path.exists(self.out))
        self.assertTrue(os.path.isfile(self.out + ".adapt/checkpoint.pt"))
        self.assertEqual(self.run_tool(), 0)
        resumed, _ = self.weights(self.out)
        for k in straight:
            self.assertTrue(torch.allclose(straight[k], resumed[k], atol=1e-6), k)

    def test_a_signal_checkpoints_and_stops_without_writing(self):
        real = adapt.step_loss

        def interrupted(*args, **kw):
            os.kill(os.getpid(), signal.SIGINT)
            return real(*args, **kw)
        with mock.patch.object(adapt, "step_loss", interrupted):
            self.assertEqual(self.run_tool(), 130)
        self.assertFalse(os.path.exists(self.out))
        ck = torch.load(self.out + ".adapt/checkpoint.pt")
        self.assertEqual(ck["state"]["step"], 1)
        self.assertIs(signal.getsignal(signal.SIGINT), signal.default_int_handler)

    def test_resume_with_other_options_is_refused(self):
        self.assertEqual(self.run_tool(None, "--stop_at_step", "1"), 0)
        with self.assertRaisesRegex(tool.AdaptError, "other settings.*--lr"):
            tool.run(tool.parse_args(["--root", "unused", "--model", self.model, "--out",
                                      self.out, "--lr", "1e-4", "--progress", "off"]),
                     FakeSource())

    def test_refuses_to_write_over_the_input_model(self):
        a = tool.parse_args(["--root", "unused", "--model", self.model, "--out", self.model])
        before = digest(self.model)
        with self.assertRaisesRegex(tool.AdaptError, "never overwritten"):
            tool.run(a, FakeSource())
        self.assertEqual(digest(self.model), before)

    def test_fewer_than_two_frame_pairs_with_lidar(self):
        with self.assertRaisesRegex(tool.AdaptError, "at least 2 frame pairs with LiDAR, got 1"):
            tool.run(self.args(), FakeSource(n=1))
        with mock.patch("sys.stderr", new=io.StringIO()):
            with self.assertRaisesRegex(tool.AdaptError, "got 1 \\(of 2 selected\\)"):
                tool.run(self.args(), FakeSource(n=2, no_lidar=["000001"]))
        # Three pairs, one without LiDAR: skipped with a warning, the other two used.
        self.assertEqual(self.run_tool(FakeSource(n=3, no_lidar=["000001"])), 0)
        self.assertIn("000000, 000002", read(os.path.join(self.dir, "adapted.md")))

    def test_non_finite_losses_stop_without_writing(self):
        def nan_loss(*_args, **_kw):
            x = torch.tensor(float("nan"), requires_grad=True)
            return {k: x for k in ("total", "lidar", "photo", "smooth", "fb", "disp",
                                   "visible")}
        with mock.patch.object(adapt, "step_loss", nan_loss), \
                mock.patch("sys.stderr", new=io.StringIO()):
            with self.assertRaisesRegex(tool.AdaptError, "non-finite.*nothing was written"):
                tool.run(self.args(), FakeSource())
        self.assertFalse(os.path.exists(self.out))

    def test_frame_selection(self):
        ids = ["a", "b", "c", "d"]
        self.assertEqual(tool.select_ids(ids, ""), ids)
        self.assertEqual(tool.select_ids(ids, "b,d"), ["b", "d"])
        self.assertEqual(tool.select_ids(ids, "1-2"), ["b", "c"])
        with mock.patch("sys.stderr", new=io.StringIO()):
            self.assertEqual(tool.select_ids(ids, "2-9"), ["c", "d"])
        with self.assertRaisesRegex(tool.AdaptError, "neither a frame id"):
            tool.select_ids(ids, "zz")

    def test_without_torch_the_tool_says_what_to_install(self):
        script = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "adapt.py")
        r = subprocess.run([sys.executable, "-c",
                            "import runpy, sys; sys.modules['torch'] = None;"
                            f" sys.argv = ['adapt.py', '--help']; runpy.run_path({script!r},"
                            " run_name='__main__')"], capture_output=True, text=True)
        self.assertEqual(r.returncode, 1)
        self.assertIn("needs Debian's python3-torch", r.stderr)
        self.assertNotIn("Traceback", r.stderr)

    def test_option_checks(self):
        for flags, msg in ((["--lr", "0"], "--lr"), (["--steps_per_frame", "0"], "steps"),
                           (["--lidar", "0", "--photo", "0"], "nothing would anchor"),
                           (["--smooth", "nan"], "--smooth")):
            with self.assertRaisesRegex(tool.AdaptError, msg):
                tool.run(self.args(*flags), FakeSource())
        with self.assertRaisesRegex(tool.AdaptError, "not found"):
            tool.run(tool.parse_args(["--root", "x", "--model", self.model + ".missing",
                                      "--out", self.out]), FakeSource())


if __name__ == "__main__":
    unittest.main()
