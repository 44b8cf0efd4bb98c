"""Trainer: checkpoint-resume equivalence, CSV log, batches, checkpoint errors."""

import csv
import json
import os
import sys
import tempfile
import unittest

import numpy as np
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, ".."))
sys.path.insert(0, HERE)

import fake_kitti  # noqa: E402
from dlf_torch import data, losses, ops, trainer  # noqa: E402
from dlf_torch.model import DeepLiDARFlow  # noqa: E402


def quiet(_msg):
    pass


class TrainerTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        torch.set_num_threads(1)
        cls.tmp = tempfile.TemporaryDirectory()
        cls.root = fake_kitti.make_dataset(os.path.join(cls.tmp.name, "data"), 3, 96, 160)
        cls.ds = data.KittiLayoutDataset(cls.root)

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def cfg(self, **kw):
        base = dict(widths="tiny", crop=(64, 128), batch=2, epoch_steps=100, val_count=0,
                    seed=3)
        base.update(kw)
        return trainer.Config(**base)

    def run_dir(self, name):
        return os.path.join(self.tmp.name, name)

    def params(self, run_dir):
        return trainer.load_checkpoint(os.path.join(run_dir, "latest.pt"))["model"]

    def test_resume_equals_uninterrupted(self):
        cfg = self.cfg()
        straight, split = self.run_dir("straight"), self.run_dir("split")
        s3 = trainer.run(cfg, self.ds, None, straight, torch.device("cpu"), max_steps=3,
                         log=quiet)
        trainer.run(cfg, self.ds, None, split, torch.device("cpu"), max_steps=2, log=quiet)
        two = self.params(split)
        s = trainer.run(cfg, self.ds, None, split, torch.device("cpu"), max_steps=3, log=quiet)
        self.assertEqual(s3["step"], 3)
        self.assertEqual(s["step"], 3)
        self.assertEqual(s["runs"], 2)
        a, b = self.params(straight), self.params(split)
        for k in a:
            self.assertTrue(torch.equal(a[k], b[k]), k)
        # The third step changed the weights, so the comparison above is not vacuous.
        self.assertTrue(any(not torch.equal(a[k], two[k]) for k in a))
        ca = trainer.load_checkpoint(os.path.join(straight, "latest.pt"))
        cb = trainer.load_checkpoint(os.path.join(split, "latest.pt"))
        self.assertEqual(ca["state"]["epoch_loss_sum"], cb["state"]["epoch_loss_sum"])
        for ga, gb in zip(ca["optimizer"]["state"].values(), cb["optimizer"]["state"].values()):
            self.assertTrue(torch.equal(ga["exp_avg_sq"], gb["exp_avg_sq"]))

    def test_csv_log_rows(self):
        cfg = self.cfg(epoch_steps=1, val_count=1, seed=5)
        rd = self.run_dir("csv")
        trainer.run(cfg, self.ds, self.ds, rd, torch.device("cpu"), max_steps=2, log=quiet)
        with open(os.path.join(rd, "log.csv"), newline="") as f:
            reader = csv.DictReader(f)
            rows = list(reader)
            self.assertEqual(reader.fieldnames, trainer.CSV_FIELDS)
        self.assertEqual([int(r["step"]) for r in rows], [1, 2])
        self.assertLess(float(rows[0]["wall_time_s"]), float(rows[1]["wall_time_s"]))
        for r in rows:
            for n in (1000, 5000):
                for k in ("D1", "D2", "Fl", "SF"):
                    self.assertTrue(0.0 <= float(r[f"val_{k}_{n}"]) <= 100.0)
                self.assertGreater(float(r[f"val_SF-EPE_{n}"]), 0.0)
        # Row 1's train loss is the loss of step 0 computed independently from the initial
        # weights (seeded initialisation) and the batch of step 0.
        model = DeepLiDARFlow(trainer.WIDTH_PRESETS["tiny"]).init_weights_(
            torch.Generator().manual_seed(5))
        x, gt, valid, _ = trainer.make_batch(self.ds, cfg, 0)
        with torch.no_grad():
            loss0 = losses.multiscale_loss(model(x).multiscale, gt, valid).item()
        self.assertAlmostEqual(float(rows[0]["train_loss"]) / loss0, 1.0, places=5)
        self.assertTrue(os.path.exists(os.path.join(rd, "best.pt")))

    def test_csv_drops_rows_beyond_checkpoint(self):
        path = os.path.join(self.tmp.name, "drop.csv")
        for s in (10, 20, 30):
            trainer.append_csv_row(path, {"step": s, "train_loss": "1"})
        trainer.append_csv_row(path, {"step": 25, "train_loss": "2"}, max_step=25)
        self.assertEqual([int(r["step"]) for r in trainer.read_csv_rows(path)], [10, 20, 25])

    def test_batch_shapes_and_determinism(self):
        cfg = self.cfg()
        x, gt, valid, infos = trainer.make_batch(self.ds, cfg, 7)
        self.assertEqual(tuple(x.shape), (2, 2, 64, 128, 4))
        self.assertEqual(tuple(gt.shape), (2, 64, 128, 4))
        self.assertEqual(tuple(valid.shape), (2, 64, 128))
        x2, _, _, _ = trainer.make_batch(self.ds, cfg, 7)
        self.assertTrue(torch.equal(x, x2))
        x3, _, _, _ = trainer.make_batch(self.ds, cfg, 8)
        self.assertFalse(torch.equal(x, x3))
        # Disparity channel: 0 where no LiDAR, normalised values elsewhere; GT from the files.
        d = x[..., 3]
        self.assertGreater(int((d != 0).sum()), 0)
        np.testing.assert_allclose(gt[..., 0].numpy()[valid.numpy()], 1.5)
        for info in infos:
            self.assertTrue(0.002 <= info["density"] <= 0.2)

    def test_lidar_dropout_zeroes_both_frames_of_the_chosen_samples(self):
        # Dropout 1: no LiDAR value at any step; dropout 0: LiDAR in both frames.
        cfg = self.cfg(lidar_dropout=1.0)
        for step in (0, 4, 100000):
            x, _, _, infos = trainer.make_batch(self.ds, cfg, step)
            self.assertEqual(int((x[..., 3] != 0).sum()), 0)
            self.assertTrue(all(i["lidar_dropped"] for i in infos))
        x, _, _, infos = trainer.make_batch(self.ds, self.cfg(), 5)
        self.assertGreater(int((x[:, 0, ..., 3] != 0).sum()), 0)
        self.assertGreater(int((x[:, 1, ..., 3] != 0).sum()), 0)
        self.assertFalse(any(i["lidar_dropped"] for i in infos))
        # The images are the same as without dropout at the same step.
        x_plain, _, _, _ = trainer.make_batch(self.ds, self.cfg(), 2)
        x_drop, _, _, _ = trainer.make_batch(self.ds, cfg, 2)
        self.assertTrue(torch.equal(x_plain[..., :3], x_drop[..., :3]))
        # About half of the samples with probability 0.5.
        half = self.cfg(lidar_dropout=0.5, batch=1)
        dropped = sum(trainer.make_batch(self.ds, half, s)[3][0]["lidar_dropped"] for s in range(200))
        self.assertTrue(60 < dropped < 140, dropped)
        with self.assertRaises(ValueError):
            self.cfg(lidar_dropout=1.5)

    def test_image_dropout_blanks_both_images_and_keeps_only_d0_in_the_loss(self):
        cfg = self.cfg(image_dropout=1.0)
        x, _, _, infos = trainer.make_batch(self.ds, cfg, 3)
        self.assertTrue(all(i["image_dropped"] for i in infos))
        self.assertEqual(float(x[..., :3].abs().max()), 0.0)  # the mean colour: zero input
        # The LiDAR input is that of the same step without dropout.
        x_plain, _, _, infos_plain = trainer.make_batch(self.ds, self.cfg(), 3)
        self.assertTrue(torch.equal(x_plain[..., 3], x[..., 3]))
        self.assertGreater(float(x_plain[..., :3].abs().max()), 0.0)
        self.assertFalse(any(i["image_dropped"] for i in infos_plain))
        np.testing.assert_array_equal(
            trainer.loss_channels([infos[0], infos_plain[0]]).numpy(),
            [[0, 0, 1, 0], [1, 1, 1, 1]])
        half = self.cfg(image_dropout=0.5, batch=1)
        dropped = sum(trainer.make_batch(self.ds, half, s)[3][0]["image_dropped"]
                      for s in range(200))
        self.assertTrue(60 < dropped < 140, dropped)
        with self.assertRaises(ValueError):
            self.cfg(image_dropout=-0.1)

    def test_each_pass_visits_every_frame(self):
        cfg = self.cfg(batch=1)
        seen = [trainer.frame_index(cfg, 3, s, 0) for s in range(3)]
        self.assertEqual(sorted(seen), [0, 1, 2])

    def test_crop_larger_than_frame_is_an_error(self):
        with self.assertRaisesRegex(ValueError, "smaller than the crop"):
            trainer.make_batch(self.ds, self.cfg(crop=(128, 128)), 0)

    def test_resized_frames_are_the_inference_input_with_flow_on_its_grid(self):
        # 96x160 frames resized to 128x128 (larger than the frame: allowed in this mode).
        cfg = self.cfg(batch=1, frame_input="resize", crop=(128, 128), aug="none",
                       lidar_dropout=0.0)
        x, gt, valid, infos = trainer.make_batch(self.ds, cfg, 4)
        s = self.ds[infos[0]["index"]]
        self.assertEqual(tuple(x.shape), (1, 2, 128, 128, 4))
        self.assertEqual(infos[0]["crop"], (None, None))
        rows = ops.legacy_nearest_indices(96, 128)
        cols = ops.legacy_nearest_indices(160, 128)
        want = s["gt"][rows][:, cols].astype(np.float32)
        np.testing.assert_allclose(gt[0, ..., 0].numpy(), want[..., 0] * (128 / 160), rtol=1e-6)
        np.testing.assert_allclose(gt[0, ..., 1].numpy(), want[..., 1] * (128 / 96), rtol=1e-6)
        np.testing.assert_array_equal(gt[0, ..., 2:].numpy(), want[..., 2:])
        np.testing.assert_array_equal(valid[0].numpy(), s["valid"][rows][:, cols])
        # The images are those of preprocess' resize64 input of the same frame.
        img = s["image0"][rows][:, cols].astype(np.float32) / 255.0 - np.asarray(
            trainer.KITTI_PREPROCESSING["rgb_mean"], np.float32)
        np.testing.assert_allclose(x[0, 0, ..., :3].numpy(), img, rtol=0, atol=1e-6)

    def test_corrupt_checkpoint_names_the_file(self):
        path = os.path.join(self.tmp.name, "bad.pt")
        with open(path, "wb") as f:
            f.write(b"not a checkpoint")
        with self.assertRaisesRegex(ValueError, "bad.pt"):
            trainer.load_checkpoint(path)

    def test_cost_volume_step_gain_scales_only_the_cost_volume_slices(self):
        # Adam's first step from a fresh state is -lr * g / (|g| + eps) per element (analytic,
        # independent of the gradient's scale). With weight decay 0 and cv_step_gain 5 the 81
        # cost-volume input channels of every estimator conv1 kernel must move 5 times that,
        # every other parameter exactly that.
        lr, gain = 1e-3, 5.0
        cfg = self.cfg(weight_decay=0.0, lr=lr, cv_step_gain=gain)
        model = DeepLiDARFlow(trainer.WIDTH_PRESETS["tiny"]).init_weights_(
            torch.Generator().manual_seed(11))
        batch = trainer.make_batch(self.ds, cfg, 0)
        x, gt, valid, _ = batch
        losses.multiscale_loss(model(x).multiscale, gt, valid).backward()
        grads = {n: p.grad.clone() for n, p in model.named_parameters()}
        before = {n: p.detach().clone() for n, p in model.named_parameters()}
        model.zero_grad(set_to_none=True)
        opt = trainer.make_optimizer(model, cfg)
        trainer.train_step(model, opt, batch, cfg, torch.device("cpu"))
        cv = {id(w) for w, _ in model.cost_volume_kernels()}
        self.assertEqual(len(cv), 5)
        checked_cv = 0
        for n, p in model.named_parameters():
            g = grads[n]
            expect = -lr * g / (g.abs() + 1e-8)
            if id(p) in cv:
                self.assertEqual(p.shape[1] - 81 in (2 * 4, 2 * 4 + 8), True)
                expect[:, :81] *= gain
                checked_cv += int((g[:, :81] != 0).sum())
            torch.testing.assert_close(p.detach() - before[n], expect, rtol=1e-4, atol=1e-7,
                                       msg=lambda m, n=n: f"{n}: {m}")
        self.assertGreater(checked_cv, 0)
        with self.assertRaises(ValueError):
            self.cfg(cv_step_gain=0.0)
        with self.assertRaises(ValueError):
            self.cfg(cv_step_gain=float("nan"))

    def test_unwarped_matching_weight_adds_the_pretraining_loss_to_the_step(self):
        batch = trainer.make_batch(self.ds, self.cfg(), 0)
        x, gt, valid, _ = batch
        model = DeepLiDARFlow(trainer.WIDTH_PRESETS["tiny"]).init_weights_(
            torch.Generator().manual_seed(12))
        with torch.no_grad():
            out = model(x, keep_matching=True)
            paper = float(losses.multiscale_loss(out.multiscale, gt, valid))
            f1s, f2s = model.features(x)
            unwarped = float(losses.matching_loss([(a, b, None) for a, b in zip(f1s, f2s)], gt,
                                                  valid, 2.0, cosine=True))
        self.assertEqual(len(out.features[0]), 5)
        self.assertGreater(unwarped, 0)
        cfg = self.cfg(match_unwarped_weight=2.0, match_temperature=2.0, match_cosine=True)
        got = trainer.train_step(model, trainer.make_optimizer(model, cfg), batch, cfg,
                                 torch.device("cpu"))
        self.assertAlmostEqual(got, paper + 2.0 * unwarped, delta=1e-4 * (paper + 2 * unwarped))
        with self.assertRaises(ValueError):
            self.cfg(match_unwarped_weight=-1.0)

    def test_image_dropped_step_is_the_d0_loss_of_those_samples_and_no_matching(self):
        # Batch of 2 with both samples' images dropped: the step's loss is the multiscale loss
        # on d0 alone; the matching term (weight 2) adds nothing.
        cfg = self.cfg(image_dropout=1.0, match_unwarped_weight=2.0, match_cosine=True)
        batch = trainer.make_batch(self.ds, cfg, 1)
        x, gt, valid, infos = batch
        model = DeepLiDARFlow(trainer.WIDTH_PRESETS["tiny"]).init_weights_(
            torch.Generator().manual_seed(13))
        with torch.no_grad():
            out = model(x)
            only_d0 = [o.clone() for o in out.multiscale]
            for o in only_d0:
                o[..., [0, 1, 3]] = 0.0
            gt_d0 = gt.clone()
            gt_d0[..., [0, 1, 3]] = 0.0
            want = float(losses.multiscale_loss(only_d0, gt_d0, valid))
        got = trainer.train_step(model, trainer.make_optimizer(model, cfg), batch, cfg,
                                 torch.device("cpu"))
        self.assertAlmostEqual(got, want, delta=1e-5 * want)

    def test_matching_pretraining_trains_the_guidance_then_the_whole_network(self):
        cfg = self.cfg(pretrain_matching_steps=2, pretrain_lr=1e-3, lr=1e-4, match_cosine=True,
                       match_temperature=10.0)
        rd = self.run_dir("pretrain")
        trainer.run(cfg, self.ds, None, rd, torch.device("cpu"), max_steps=0, log=quiet)
        p0 = self.params(rd)
        trainer.run(cfg, self.ds, None, rd, torch.device("cpu"), max_steps=2, log=quiet)
        p2 = self.params(rd)
        s = trainer.run(cfg, self.ds, None, rd, torch.device("cpu"), max_steps=3, log=quiet)
        p3 = self.params(rd)

        def changed(a, b, part):
            keys = [k for k in a if part in k]
            self.assertTrue(keys, part)
            return [k for k in keys if not torch.equal(a[k], b[k])]
        # Pre-training moves the guidance network (the features) and nothing after the
        # cost volume; the first normal step moves the estimators too.
        self.assertTrue(changed(p0, p2, "rgb_encoder"))
        self.assertEqual(changed(p0, p2, "estimators"), [])
        self.assertEqual(changed(p0, p2, "context"), [])
        self.assertTrue(changed(p2, p3, "estimators"))
        self.assertEqual(s["lr_history"][:2], [[0, 1e-3], [2, 1e-4]])
        # The pre-trained weights are kept (as they were before the rescaling at the switch).
        pre = trainer.load_checkpoint(os.path.join(rd, "pretrained.pt"))
        self.assertEqual(pre["state"]["step"], 2)
        self.assertEqual(changed(p2, pre["model"], "rgb_encoder"), [])

    def test_matching_pretraining_makes_the_features_match(self):
        # Frame t's pixel x shows what frame t+1 shows at x + 8 (flow u = 8): after pre-training
        # steps on that pair, level 3 (8 px = one cell) finds the shift more often than at init.
        from dlf_torch import ops
        from dlf_torch.model import DECODER_LEVELS
        torch.manual_seed(0)
        rng = np.random.default_rng(0)
        # Texture at the scale of level 3's cells: random values on a 4 px grid, bilinear.
        img = torch.from_numpy(rng.random((1, 3, 16, 34)).astype(np.float32))
        img = torch.nn.functional.interpolate(img, size=(64, 136), mode="bilinear",
                                              align_corners=False) - 0.5
        x = torch.zeros(1, 2, 64, 128, 4)
        x[0, 0, ..., :3] = img[0, :, :, 8:].permute(1, 2, 0)
        x[0, 1, ..., :3] = img[0, :, :, :128].permute(1, 2, 0)
        gt = torch.zeros(1, 64, 128, 4)
        gt[..., 0] = 8.0
        valid = torch.ones(1, 64, 128, dtype=torch.bool)
        # Light widths: the tiny test widths have too few channels to learn this.
        model = DeepLiDARFlow(trainer.parse_widths("light")).init_weights_(torch.Generator().manual_seed(1))
        cfg = self.cfg(widths="light", match_cosine=True, match_temperature=10.0)
        opt = trainer.make_optimizer(model, cfg)
        for group in opt.param_groups:
            group["lr"] = 1e-3
        lv3 = DECODER_LEVELS.index(3)

        def hit_rate():
            with torch.no_grad():
                f1s, f2s = model.features(x)
            cv = ops.correlation(f1s[lv3], f2s[lv3])[0]
            want = 4 * 9 + (4 + 1)  # dy = 0, dx = +1 cell
            inner = cv[:, 1:-1, 2:-2]
            return float((inner.argmax(dim=0) == want).float().mean())
        before = hit_rate()
        for _ in range(60):
            trainer.pretrain_matching_step(model, opt, (x, gt, valid, None), cfg, torch.device("cpu"))
        after = hit_rate()
        self.assertGreater(after, before + 0.2, f"level-3 hit rate {before:.2f} -> {after:.2f}")

    def test_cost_volume_init_scale_applies_once(self):
        # Zero steps: the stored model is the seeded initialisation, with the cost-volume
        # slices times 3 when cv_init_scale = 3; a resumed run does not scale them again.
        plain, scaled = self.run_dir("cv_plain"), self.run_dir("cv_scaled")
        trainer.run(self.cfg(), self.ds, None, plain, torch.device("cpu"), max_steps=0,
                    log=quiet)
        cfg = self.cfg(cv_init_scale=3.0)
        trainer.run(cfg, self.ds, None, scaled, torch.device("cpu"), max_steps=0, log=quiet)
        a, b = self.params(plain), self.params(scaled)
        n_scaled = 0
        for k in a:
            if k.startswith("estimators.") and k.endswith("conv1.weight"):
                torch.testing.assert_close(b[k][:, :81], 3.0 * a[k][:, :81])
                torch.testing.assert_close(b[k][:, 81:], a[k][:, 81:])
                n_scaled += 1
            else:
                self.assertTrue(torch.equal(a[k], b[k]), k)
        self.assertEqual(n_scaled, 5)
        trainer.run(cfg, self.ds, None, scaled, torch.device("cpu"), max_steps=0, log=quiet)
        c = self.params(scaled)
        self.assertTrue(all(torch.equal(b[k], c[k]) for k in b))

    def test_option_validation(self):
        with self.assertRaises(ValueError):
            trainer.parse_crop("100x128")
        with self.assertRaises(ValueError):
            trainer.parse_widths("enormous")
        with self.assertRaises(ValueError):
            trainer.Config(loss="l2")
        with self.assertRaises(ValueError):
            trainer.Config(crop=(100, 128))
        with self.assertRaises(ValueError):
            trainer.Config(cv_step_gain=0.0)
        with self.assertRaises(ValueError):
            trainer.Config(grey_probability=1.5)
        with self.assertRaises(ValueError):
            trainer.Config(disp_loss_weight=float("nan"))
        with self.assertRaises(ValueError):
            trainer.Config(lidar_loss_weight=-1.0)
        for bad in (1.0, -0.1, float("nan")):
            with self.assertRaises(ValueError):
                trainer.Config(ema_decay=bad)
        with self.assertRaises(ValueError):
            trainer.Config(snapshot_epochs=-1)
        with self.assertRaises(TypeError):
            trainer.Config(bogus=1)

    def test_weight_average_follows_the_exponential_recurrence(self):
        # Independent truth: the first update copies w1, each later one gives
        # d * avg + (1 - d) * w, computed here by hand for three weight vectors.
        lin = torch.nn.Linear(2, 1, bias=False)
        avg = trainer.make_weight_average(lin, 0.9)
        ws = [torch.tensor([[1.0, -2.0]]), torch.tensor([[3.0, 0.0]]), torch.tensor([[0.0, 4.0]])]
        for w in ws:
            with torch.no_grad():
                lin.weight.copy_(w)
            avg.update_parameters(lin)
        want = 0.9 * (0.9 * ws[0] + 0.1 * ws[1]) + 0.1 * ws[2]
        self.assertTrue(torch.allclose(avg.module.weight, want, atol=1e-6))
        self.assertIsNone(trainer.make_weight_average(lin, 0.0))

    def test_weight_average_is_checkpointed_resumed_and_used_by_default(self):
        cfg = self.cfg(ema_decay=0.5, epoch_steps=1, snapshot_epochs=2)
        straight, split = self.run_dir("ema_straight"), self.run_dir("ema_split")
        trainer.run(cfg, self.ds, None, straight, torch.device("cpu"), max_steps=4, log=quiet)
        trainer.run(cfg, self.ds, None, split, torch.device("cpu"), max_steps=2, log=quiet)
        trainer.run(cfg, self.ds, None, split, torch.device("cpu"), max_steps=4, log=quiet)
        ca = trainer.load_checkpoint(os.path.join(straight, "latest.pt"))
        cb = trainer.load_checkpoint(os.path.join(split, "latest.pt"))
        self.assertEqual(ca["ema_updates"], 4)
        self.assertEqual(cb["ema_updates"], 4)
        for k in ca["ema"]:  # a resumed run trains its weights, not their average
            self.assertTrue(torch.equal(ca["ema"][k], cb["ema"][k]), k)
            self.assertTrue(torch.equal(ca["model"][k], cb["model"][k]), k)
        # The average is not the last step's weights, and loading picks it unless told not to.
        self.assertTrue(any(not torch.equal(ca["ema"][k], ca["model"][k]) for k in ca["ema"]))
        avg = trainer.model_from_checkpoint(ca).state_dict()
        raw = trainer.model_from_checkpoint(ca, average=False).state_dict()
        for k in avg:
            self.assertTrue(torch.equal(avg[k], ca["ema"][k]), k)
            self.assertTrue(torch.equal(raw[k], ca["model"][k]), k)
        # Snapshots of every second epoch (1 step each), with the average of their step.
        self.assertEqual(sorted(f for f in os.listdir(straight) if f.startswith("step-")),
                         ["step-0000002.pt", "step-0000004.pt"])
        s2 = trainer.load_checkpoint(os.path.join(straight, "step-0000002.pt"))
        self.assertEqual(s2["state"]["step"], 2)
        self.assertEqual(s2["ema_updates"], 2)
        # A run without the option keeps no average, and loading gives its weights.
        plain = self.run_dir("ema_off")
        trainer.run(self.cfg(), self.ds, None, plain, torch.device("cpu"), max_steps=1, log=quiet)
        cp = trainer.load_checkpoint(os.path.join(plain, "latest.pt"))
        self.assertNotIn("ema", cp)

    def test_resume_refuses_a_checkpoint_with_an_unknown_option(self):
        # A run dir whose latest.pt stores an option this trainer lacks (here one of the
        # removed pilot options): trainer.run refuses it and names the option.
        rd = self.run_dir("old_options")
        trainer.run(self.cfg(), self.ds, None, rd, torch.device("cpu"), max_steps=0, log=quiet)
        path = os.path.join(rd, "latest.pt")
        ck = torch.load(path)
        ck["config"]["affine_pairs"] = 0.0
        torch.save(ck, path)
        with self.assertRaisesRegex(ValueError, "latest.pt: unknown training option.*'affine_pairs'"):
            trainer.run(self.cfg(), self.ds, None, rd, torch.device("cpu"), max_steps=1,
                        log=quiet)


if __name__ == "__main__":
    unittest.main()


class ExportTest(unittest.TestCase):
    def test_fp16_export_roundtrip(self):
        sys.path.insert(0, os.path.join(HERE, ".."))
        import export
        from dlf_torch import safetensors_io
        net = DeepLiDARFlow(trainer.WIDTH_PRESETS["tiny"]).init_weights_(
            torch.Generator().manual_seed(1), bias_range=0.1)
        cfg = trainer.Config(widths="tiny")
        opt = trainer.make_optimizer(net, cfg)
        with tempfile.TemporaryDirectory() as d:
            ck_path = os.path.join(d, "latest.pt")
            trainer.save_checkpoint(ck_path, net, opt, cfg, {"step": 5, "elapsed_s": 1.0})
            out = os.path.join(d, "m.safetensors")
            export.export_fp16(trainer.load_checkpoint(ck_path), out, {"iterations": 5})
            tensors, meta = safetensors_io.load(out)
            self.assertEqual(meta["dlf.format"], "deeplidarflow-weights")
            self.assertEqual(meta["dlf.widths"], net.widths.to_json())
            self.assertIn('"iterations":5', meta["dlf.provenance"])
            # Trained on unresized crops: its flow is declared in network pixels.
            self.assertEqual(json.loads(meta["dlf.preprocessing"])["flow_units"], "network")
            self.assertEqual(len(tensors), len(net.tf_parameters()))
            with open(out, "rb") as f:
                n = int.from_bytes(f.read(8), "little")
                header = f.read(n).decode()
            self.assertNotIn('"F32"', header)
            loaded, _ = DeepLiDARFlow.from_safetensors(out)
            for name, t in net.tf_state().items():
                want = t.numpy().astype(np.float16).astype(np.float32)
                got = loaded.tf_state()[name].numpy()
                np.testing.assert_array_equal(got, want, name)


class InitHistoryTest(unittest.TestCase):
    """A run started from exported weights records their provenance; the exporter turns the
    chain into stages with the total iterations and wall time."""

    def test_init_provenance_is_recorded_and_staged(self):
        sys.path.insert(0, os.path.join(HERE, ".."))
        import export
        with tempfile.TemporaryDirectory() as d:
            root = fake_kitti.make_dataset(os.path.join(d, "data"), 2, 96, 160)
            ds = data.KittiLayoutDataset(root)
            net = DeepLiDARFlow(trainer.WIDTH_PRESETS["tiny"]).init_weights_(
                torch.Generator().manual_seed(1))
            cfg = trainer.Config(widths="tiny", crop=(64, 128), batch=2, epoch_steps=100,
                                 val_count=0, seed=3)
            ck = os.path.join(d, "first.pt")
            trainer.save_checkpoint(ck, net, trainer.make_optimizer(net, cfg), cfg,
                                    {"step": 7, "elapsed_s": 30.0})
            first = os.path.join(d, "first.safetensors")
            export.export_fp16(trainer.load_checkpoint(ck), first,
                               {"iterations": 7, "wall_time_s": 30.0, "loss": "multiscale"})
            st = trainer.run(cfg, ds, None, os.path.join(d, "second"), torch.device("cpu"),
                             max_steps=2, init_weights=first, log=quiet)
            self.assertEqual(st["init"]["path"], "first.safetensors")
            self.assertEqual(st["init"]["provenance"]["iterations"], 7)
            stages = export.training_stages({"iterations": st["step"], "wall_time_s": 4.0,
                                             "loss": "robust",
                                             "earlier_training": st["init"]["provenance"]})
            self.assertEqual([s["iterations"] for s in stages], [7, 2])
            self.assertEqual([s["loss"] for s in stages], ["multiscale", "robust"])
            self.assertAlmostEqual(sum(s["wall_time_s"] for s in stages), 34.0)

    def test_card_tables_and_recipe(self):
        sys.path.insert(0, os.path.join(HERE, ".."))
        import export
        from dlf_torch import metrics
        m = {k: float(i + 1) for i, k in enumerate(metrics.NAMES)}
        head, rule, row = export.table([("test (2 frames)", 5000, m)]).splitlines()
        # Every row has as many cells as the header (the card once had 7 values under 5 names).
        self.assertEqual(head.count("|"), rule.count("|"))
        self.assertEqual(head.count("|"), row.count("|"))
        self.assertIn("| SF-EPE px |", head)
        self.assertIn("| 5.000 |", row)  # SF-EPE to 1/1000 px, percentages to 1/100
        self.assertIn("| 1.00 |", row)
        cfg = trainer.Config(crop=(192, 384), lr=2e-4, match_cosine=True,
                             flow_head_init="identity").to_dict()
        self.assertEqual(export.non_default_options(cfg),
                         "--crop 192x384 --flow_head_init identity --lr 0.0002 --match_cosine")
        self.assertEqual(export.non_default_options(trainer.Config().to_dict()), "")

    def test_curve_over_all_stages_png_and_table(self):
        sys.path.insert(0, os.path.join(HERE, ".."))
        import cv2
        import export
        # Stage 1 (1000 iterations, 3600 s) and stage 2 (400 iterations, 1200 s) carry their
        # curves; stage 2's wall times count from stage 2's start (3600 s in).
        stage1_curve = export.compact_curve([
            {"step": 500.0, "wall_time_s": 1800.0, "val_SF-EPE_5000": 101.5},
            {"step": 1000.0, "wall_time_s": 3600.0, "val_SF-EPE_5000": 95.0}])
        stage2_curve = export.compact_curve([
            {"step": 200.0, "wall_time_s": 600.0, "val_SF-EPE_1000": 92.0,
             "val_SF-EPE_5000": 89.0, "val_SF_5000": 98.2, "val_D1_5000": 54.0},
            {"step": 400.0, "wall_time_s": 1200.0, "val_SF-EPE_1000": 90.0,
             "val_SF-EPE_5000": 87.5, "val_SF_5000": 97.9, "val_D1_5000": 40.0}])
        prov = {"iterations": 400, "wall_time_s": 1200.0, "validation_curve": stage2_curve,
                "earlier_training": {"iterations": 1000, "wall_time_s": 3600.0,
                                     "validation_curve": stage1_curve}}
        stages = export.training_stages(prov)
        points = export.combined_curve(stages)
        self.assertEqual([(p["stage"], p["iteration"]) for p in points],
                         [(1, 500), (1, 1000), (2, 1200), (2, 1400)])
        self.assertEqual([round(p["t_h"], 4) for p in points],
                         [0.5, 1.0, round(4200 / 3600, 4), round(4800 / 3600, 4)])
        md = export.curve_table(points)
        self.assertIn("| 1 | 500 | 500 | 0.50 | - | 101.50 | - | - | - | - |", md)
        self.assertIn("| 2 | 400 | 1400 | 1.33 | 90.00 | 87.50 | 97.90 | 40.00 | - | - |", md)
        # A stage without a stored curve adds no points.
        del prov["earlier_training"]["validation_curve"]
        self.assertEqual([p["stage"] for p in export.combined_curve(
            export.training_stages(prov))], [2, 2])
        new_row = export.compact_curve([{"step": 10.0, "wall_time_s": 10.0,
                                         "val_SF-EPE_5000": 4.0, "val_Fl_5000": 70.0,
                                         "val_flow-ratio_5000": 0.4321}])
        (pt,) = export.combined_curve(export.training_stages(
            {"iterations": 10, "wall_time_s": 10.0, "validation_curve": new_row}))
        self.assertIn("| 70.00 | 0.432 |", export.curve_table([pt]))
        with tempfile.TemporaryDirectory() as d:
            path = os.path.join(d, "c.png")
            export.write_curve(points, path, [1.0])
            img = cv2.imread(path)
            self.assertEqual(img.shape, (360, 640, 3))
            self.assertLess(img.mean(), 255)  # something was drawn


class OverrideLrTest(unittest.TestCase):
    def test_resume_with_override_uses_the_new_learning_rate_and_logs_it(self):
        with tempfile.TemporaryDirectory() as d:
            root = fake_kitti.make_dataset(os.path.join(d, "data"), 2, 96, 160)
            ds = data.KittiLayoutDataset(root)
            base = dict(widths="tiny", crop=(64, 128), batch=2, epoch_steps=100, val_count=0,
                        seed=3)
            run_dir = os.path.join(d, "run")
            trainer.run(trainer.Config(lr=1e-4, **base), ds, None, run_dir, torch.device("cpu"),
                        max_steps=1, log=quiet)
            st = trainer.run(trainer.Config(lr=1e-5, **base), ds, None, run_dir,
                             torch.device("cpu"), max_steps=2, log=quiet)
            self.assertEqual(st["lr_history"], [[0, 1e-4], [1, 1e-5]])
            ck = trainer.load_checkpoint(os.path.join(run_dir, "latest.pt"))
            self.assertEqual([g["lr"] for g in ck["optimizer"]["param_groups"]], [1e-5, 1e-5])

    def test_option_history_records_what_a_resumed_run_changed(self):
        import export
        with tempfile.TemporaryDirectory() as d:
            root = fake_kitti.make_dataset(os.path.join(d, "data"), 2, 96, 160)
            ds = data.KittiLayoutDataset(root)
            base = dict(widths="tiny", epoch_steps=100, val_count=0, seed=3)
            run_dir = os.path.join(d, "run")
            trainer.run(trainer.Config(crop=(64, 128), batch=2, **base), ds, None, run_dir,
                        torch.device("cpu"), max_steps=1, log=quiet)
            trainer.run(trainer.Config(crop=(64, 128), batch=2, **base), ds, None, run_dir,
                        torch.device("cpu"), max_steps=2, log=quiet)  # nothing changed
            st = trainer.run(trainer.Config(crop=(64, 64), batch=1, lidar_dropout=0.25, **base),
                             ds, None, run_dir, torch.device("cpu"), max_steps=3, log=quiet)
            hist = st["config_history"]
            self.assertEqual([h[0] for h in hist], [0, 2])
            self.assertEqual(hist[0][1]["crop"], [64, 128])
            self.assertNotIn("ckpt_minutes", hist[0][1])
            self.assertEqual(hist[1][1], {"crop": [64, 64], "batch": 1, "lidar_dropout": 0.25})
            self.assertEqual(trainer.options_in_force(hist, 1)["batch"], 2)
            self.assertEqual(trainer.options_in_force(hist)["batch"], 1)
            # The card: crops by step, and the changes as train.py flags.
            options = export.option_history(st)
            text = export.option_history_text(options)
            self.assertIn("from step 2: `--batch 1 --crop 64x64 --lidar_dropout 0.25`", text)
            self.assertEqual(export.shapes_text(options, 9, [1, 1]),
                             "batch 2, random crops 64x128 from step 0, then batch 1, random"
                             " crops 64x64 from step 2")
            self.assertEqual(export.shapes_text([], 9, [1, 2]), "batch 9, random crops 1x2")
            resized = [[0, {"batch": 1, "crop": [64, 128]}], [5, {"frame_input": "resize"}]]
            self.assertEqual(export.shapes_text(resized, 9, [1, 1]),
                             "batch 1, random crops 64x128 from step 0, then batch 1, whole"
                             " frames resized to 64x128 from step 5")
