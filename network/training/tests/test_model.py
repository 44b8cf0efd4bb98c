"""Graph-level checks of dlf_torch.model: checkpoint names/shapes/counts against the spec,
weights-file round trip and errors, output shapes, the final resize and autograd."""

import json
import os
import re
import sys
import tempfile
import unittest

import numpy as np
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

from dlf_torch import ops, safetensors_io  # noqa: E402
from dlf_torch.model import DeepLiDARFlow, Widths, count_parameters  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.dirname(HERE)))
SPEC_CANDIDATES = [os.path.join(REPO, "shared", "design", "reference-network.md"),
                   os.path.join(os.path.dirname(REPO), "shared", "design",
                                "reference-network.md")]

TINY = Widths(pyramid=[4, 4, 6, 6, 8, 8], fusion_depth=3, fusion_out=5,
              estimator=[6, 6, 5, 5, 4], context=[6, 6, 5, 5, 4, 4])


def tiny_model(seed=0):
    return DeepLiDARFlow(TINY).init_weights_(torch.Generator().manual_seed(seed), 0.1)


def random_input(h, w, seed=0):
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(1, 2, h, w, 4, generator=g) - 0.4
    mask = torch.rand(1, 2, h, w, generator=g) < 0.05
    x[..., 3] = torch.where(mask, torch.randn(1, 2, h, w, generator=g), torch.zeros(()))
    return x


class AuthorsGraphTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.model = DeepLiDARFlow()

    def test_parameter_and_tensor_counts(self):
        # Spec section 8.1: 8,296,404 trainable parameters in 257 tensors.
        self.assertEqual(count_parameters(self.model), 8296404)
        self.assertEqual(len(self.model.tf_parameters()), 257)
        self.assertEqual(sum(p.numel() for p in self.model.parameters()), 8296404)

    def test_selected_names_and_shapes(self):
        shapes = self.model.tf_shapes()
        expect = {
            "model/guidance_network/rgb_features_encoder_decoder/conv1a/kernel": (3, 3, 3, 16),
            "model/guidance_network/rgb_guidance_connections/kernels_0b": (3, 3, 1, 16),
            "model/guidance_network/final_scene_flow_tensors/kernels__pyr_top":
                (3, 3, 196, 196),
            "model/guidance_network/final_scene_flow_tensors/upsampling5to4/kernels_6to5":
                (3, 3, 196, 128),
            "model/guidance_network/final_scene_flow_tensors/conv_pyr_top/kernel":
                (1, 1, 392, 196),
            "model/guidance_network/final_scene_flow_tensors/deconv_upsample5to4/kernel":
                (4, 4, 128, 196),
            "model/scene_flow_estimator_6/conv1/kernel": (3, 3, 209, 128),
            "model/scene_flow_estimator_3/conv1/kernel": (3, 3, 217, 128),
            "model/scene_flow_estimator_5/deconv_up_feature/kernel": (4, 4, 4, 32),
            "model/context_network/conv1/kernel": (3, 3, 36, 128),
            "model/guidance_network/rgb_guidance_connections_1/biases5b": (1, 1, 1, 196),
            "model/guidance_network/final_scene_flow_tensors_1/refine1/biasesrefinement":
                (1, 1, 1, 32),
        }
        for name, shape in expect.items():
            self.assertEqual(shapes[name], shape, name)
        self.assertNotIn("model/scene_flow_estimator_2/deconv_up_flow/kernel", shapes)

    def test_matches_spec_variable_list(self):
        spec = next((p for p in SPEC_CANDIDATES if os.path.exists(p)), None)
        if spec is None:
            self.skipTest("reference-network.md not found (shared/design)")
        with open(spec, encoding="utf-8") as f:
            text = f.read()
        listed = {}
        for m in re.finditer(r"^(model/\S+), \[([0-9, ]+)\]", text, re.M):
            listed[m.group(1)] = tuple(int(v) for v in m.group(2).split(","))
        self.assertEqual(len(listed), 257)
        self.assertEqual(dict(self.model.tf_shapes()), listed)


class WeightsFileTest(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.path = os.path.join(self.tmp.name, "w.safetensors")

    def tearDown(self):
        self.tmp.cleanup()

    def test_round_trip_tiny(self):
        m = tiny_model(1)
        m.save_safetensors(self.path, provenance="unit test")
        m2, meta = DeepLiDARFlow.from_safetensors(self.path)
        self.assertEqual(m2.widths, TINY)
        self.assertEqual(meta["dlf.format"], "deeplidarflow-weights")
        self.assertEqual(meta["dlf.provenance"], "unit test")
        self.assertEqual(json.loads(meta["dlf.preprocessing"])["input_rule"], "resize64")
        for (n, a), (_, b) in zip(m.tf_parameters().items(), m2.tf_parameters().items()):
            self.assertTrue(torch.equal(a, b), n)
        x = random_input(64, 128)
        with torch.no_grad():
            o1, o2 = m(x, (64, 128)), m2(x, (64, 128))
        self.assertTrue(torch.equal(o1.output, o2.output))

    def test_file_holds_tf_layouts(self):
        m = tiny_model(2)
        m.save_safetensors(self.path)
        tensors, _ = safetensors_io.load(self.path)
        self.assertEqual(len(tensors), 257)
        k = tensors["model/guidance_network/rgb_features_encoder_decoder/conv1a/kernel"]
        self.assertEqual(k.shape, (3, 3, 3, 4))  # [kh, kw, cin, cout]
        w = m.rgb_encoder["conv1a"].weight.detach().numpy()  # [cout, cin, kh, kw]
        self.assertEqual(k[2, 1, 0, 3], w[3, 0, 2, 1])
        d = tensors["model/scene_flow_estimator_6/deconv_up_feature/kernel"]
        self.assertEqual(d.shape, (4, 4, 4, 4))  # [kh, kw, cout=4, cin=estimator[4]=4]
        dw = m.estimators[0]["deconv_up_feature"].weight.detach().numpy()  # [cin, cout, ..]
        self.assertEqual(d[1, 3, 2, 0], dw[0, 2, 1, 3])
        b = tensors["model/guidance_network/rgb_guidance_connections_1/biases0b"]
        self.assertEqual(b.shape, (1, 1, 1, 4))
        np.testing.assert_array_equal(b.reshape(-1),
                                      m.depth_encoder[0].bias1.detach().numpy())

    def test_f16_weights_accepted(self):
        m = tiny_model(3)
        state = {n: t.numpy().astype(np.float16) for n, t in m.tf_state().items()}
        safetensors_io.save(self.path, state, {"dlf.widths": TINY.to_json()})
        m2, _ = DeepLiDARFlow.from_safetensors(self.path)
        a = m.rgb_encoder["conv2b"].weight
        b = m2.rgb_encoder["conv2b"].weight
        np.testing.assert_allclose(b.detach().numpy(), a.detach().numpy(), rtol=1e-3,
                                   atol=1e-4)

    def test_missing_tensor_is_an_error(self):
        m = tiny_model()
        state = {n: t.numpy() for n, t in m.tf_state().items()}
        del state["model/context_network/conv7/bias"]
        safetensors_io.save(self.path, state, {"dlf.widths": TINY.to_json()})
        with self.assertRaisesRegex(ValueError, "w.safetensors.*missing.*conv7/bias"):
            DeepLiDARFlow.from_safetensors(self.path)

    def test_wrong_shape_is_an_error(self):
        m = tiny_model()
        state = {n: t.numpy() for n, t in m.tf_state().items()}
        safetensors_io.save(self.path, state)  # no widths -> authors' widths expected
        with self.assertRaisesRegex(ValueError, "w.safetensors.*shape"):
            DeepLiDARFlow.from_safetensors(self.path)

    def test_bad_metadata_is_an_error(self):
        m = tiny_model()
        state = {n: t.numpy() for n, t in m.tf_state().items()}
        safetensors_io.save(self.path, state, {"dlf.widths": "{\"pyramid\": [1, 2]}"})
        with self.assertRaisesRegex(ValueError, "w.safetensors.*widths"):
            DeepLiDARFlow.from_safetensors(self.path)
        safetensors_io.save(self.path, state, {"dlf.format": "something-else"})
        with self.assertRaisesRegex(ValueError, "w.safetensors.*dlf.format"):
            DeepLiDARFlow.from_safetensors(self.path)
        safetensors_io.save(self.path, state, {"dlf.widths": TINY.to_json(),
                                               "dlf.preprocessing": "{\"flow_units\": \"mm\"}"})
        with self.assertRaisesRegex(ValueError, "w.safetensors.*flow_units"):
            DeepLiDARFlow.from_safetensors(self.path)

    def test_flow_units_round_trip(self):
        m = tiny_model(4)
        m.save_safetensors(self.path)
        self.assertNotIn("flow_units", DeepLiDARFlow.from_safetensors(self.path)[0].preprocessing)
        m.preprocessing = dict(m.preprocessing, flow_units="network")
        m.save_safetensors(self.path)
        m2, meta = DeepLiDARFlow.from_safetensors(self.path)
        self.assertEqual(json.loads(meta["dlf.preprocessing"])["flow_units"], "network")
        self.assertEqual(m2.preprocessing["flow_units"], "network")


class ForwardTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.model = tiny_model(5)
        cls.x = random_input(64, 128, seed=1)
        with torch.no_grad():
            cls.out = cls.model(cls.x, output_size=(70, 130))

    def test_shapes(self):
        shapes = [tuple(t.shape) for t in self.out.multiscale]
        self.assertEqual(shapes, [(1, 1, 2, 4), (1, 2, 4, 4), (1, 4, 8, 4), (1, 8, 16, 4),
                                  (1, 16, 32, 4)])
        self.assertEqual(tuple(self.out.flow2.shape), (1, 16, 32, 4))
        self.assertEqual(tuple(self.out.output.shape), (1, 70, 130, 4))

    def test_output_is_20x_legacy_resize_of_refined2(self):
        r = self.out.multiscale[4].permute(0, 3, 1, 2)
        ref = 20.0 * ops.legacy_bilinear_resize(r, (70, 130)).permute(0, 2, 3, 1)
        self.assertTrue(torch.allclose(self.out.output, ref, atol=1e-6))
        # Top-left aligned grid: output (0, 0) is exactly 20 * refined2[0, 0].
        self.assertTrue(torch.equal(self.out.output[0, 0, 0], 20 * self.out.multiscale[4][0, 0, 0]))

    def test_frame_biases_are_separate(self):
        m = tiny_model(5)
        with torch.no_grad():
            m.depth_refine[3].bias1.add_(0.5)
            changed = m(self.x).multiscale[4]
            m.depth_refine[3].bias1.sub_(0.5)
            m.depth_refine[3].bias0.add_(0.5)
            changed0 = m(self.x).multiscale[4]
        base = self.out.multiscale[4]
        self.assertGreater(float((changed - base).abs().max()), 1e-6)
        self.assertGreater(float((changed0 - base).abs().max()), 1e-6)
        self.assertGreater(float((changed0 - changed).abs().max()), 1e-6)

    def test_confidence_comes_from_nonzero_disparity(self):
        # Scaling RGB of pixels without LiDAR changes the output; the mask itself is implied
        # by disparity != 0, so a LiDAR sample moved to zero must change the output too.
        x = self.x.clone()
        idx = torch.nonzero(x[0, 0, :, :, 3])[0]
        x[0, 0, idx[0], idx[1], 3] = 0.0
        with torch.no_grad():
            y = self.model(x).multiscale[4]
        self.assertGreater(float((y - self.out.multiscale[4]).abs().max()), 0.0)

    def test_gradients_reach_every_parameter(self):
        m = tiny_model(6)
        out = m(random_input(64, 64, seed=2), output_size=(64, 64))
        loss = sum(o.abs().sum() for o in out.multiscale) + out.output.square().mean()
        loss.backward()
        for name, p in m.tf_parameters().items():
            self.assertIsNotNone(p.grad, name)
            self.assertGreater(float(p.grad.abs().sum()), 0.0, name)

    def test_input_checks(self):
        with self.assertRaisesRegex(ValueError, "multiples of 64"):
            self.model(torch.zeros(1, 2, 64, 96, 4))
        with self.assertRaisesRegex(ValueError, r"\[B, 2, H, W, 4\]"):
            self.model(torch.zeros(1, 64, 64, 4))

    def test_parameter_groups(self):
        m = tiny_model()
        n_k, n_b = len(m.kernel_parameters()), len(m.bias_parameters())
        self.assertEqual(n_k + n_b, 257)
        self.assertEqual(n_k, 106 + 15)  # tf.layers kernels + nconv raw kernels


class WidthsTest(unittest.TestCase):
    def test_json_round_trip_and_defaults(self):
        w = Widths()
        self.assertEqual(json.loads(w.to_json()),
                         {"pyramid": [16, 32, 64, 96, 128, 196], "fusion_depth": 16,
                          "fusion_out": 64, "estimator": [128, 128, 96, 64, 32],
                          "context": [128, 128, 128, 96, 64, 32]})
        self.assertEqual(Widths.from_json(TINY.to_json()), TINY)

    def test_invalid(self):
        with self.assertRaises(ValueError):
            Widths(pyramid=[1, 2, 3])
        with self.assertRaises(ValueError):
            Widths.from_json('{"colour": 3}')
        with self.assertRaises(ValueError):
            Widths(fusion_out=0)


class LsuvInitTest(unittest.TestCase):
    def test_unit_pre_activation_rms_and_unchanged_graph(self):
        from dlf_torch.model import Conv, Deconv
        model = DeepLiDARFlow(TINY).init_weights_(torch.Generator().manual_seed(0))
        names_before = list(model.tf_shapes().items())
        x = random_input(64, 128, seed=3)
        before = model.lsuv_(x)
        layers = [m for m in model.modules() if isinstance(m, (Conv, Deconv)) and m.act]
        self.assertEqual(len(before), len(layers))
        # Pre-activation RMS of every activated layer, recomputed from its inputs.
        seen = {}

        def grab(m, inp, _out):
            w, b = m.weight, m.bias
            y = (ops.conv2d_same(inp[0], w, b, m.stride, m.dilation) if isinstance(m, Conv)
                 else ops.deconv4x4_same(inp[0], w, b))
            seen.setdefault(id(m), []).append(y.flatten())
        hooks = [m.register_forward_hook(grab) for m in layers]
        with torch.no_grad():
            model(x)
        for h in hooks:
            h.remove()
        for m in layers:
            rms = float(torch.cat(seen[id(m)]).pow(2).mean().sqrt())
            self.assertAlmostEqual(rms, 1.0, delta=1e-3)
        self.assertEqual(list(model.tf_shapes().items()), names_before)
        # The untouched linear outputs keep the spec initialisation's scale (flow near 0).
        spec = DeepLiDARFlow(TINY).init_weights_(torch.Generator().manual_seed(0))
        torch.testing.assert_close(model.estimators[0]["conv_w"].weight,
                                   spec.estimators[0]["conv_w"].weight)



class IdentityFlowHeadsTest(unittest.TestCase):
    def test_zero_flow_and_bilinear_upsampling(self):
        import torch.nn.functional as F
        model = DeepLiDARFlow(TINY).init_weights_(torch.Generator().manual_seed(0))
        names_before = list(model.tf_shapes().items())
        model.init_flow_heads_identity_()
        self.assertEqual(list(model.tf_shapes().items()), names_before)
        with torch.no_grad():
            out = model(random_input(64, 128, seed=5), output_size=(64, 128))
        for o in out.multiscale + [out.flow2, out.output]:
            self.assertEqual(float(o.abs().max()), 0.0)
        # Each deconv_up_flow is torch's 2x bilinear upsampling (half-pixel centres), channel
        # by channel, away from the border row and column that SAME padding cuts.
        x = torch.randn(1, 4, 6, 8, generator=torch.Generator().manual_seed(1))
        want = F.interpolate(x, scale_factor=2, mode="bilinear", align_corners=False)
        for est in model.estimators:
            if "deconv_up_flow" in est:
                with torch.no_grad():
                    got = est["deconv_up_flow"](x)
                torch.testing.assert_close(got[..., 1:-1, 1:-1], want[..., 1:-1, 1:-1])

if __name__ == "__main__":
    unittest.main()
