"""Training options: one dataclass (trainer.Config) generates train.py's flags, is stored in
every checkpoint and is rebuilt from it; unknown stored options are refused."""

import dataclasses
import io
import os
import re
import sys
import tempfile
import unittest
import unittest.mock

import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, ".."))
sys.path.insert(0, HERE)

import fake_kitti  # noqa: E402
import export  # noqa: E402
import train  # noqa: E402
from dlf_torch import data, paths, trainer  # noqa: E402

FIELDS = dataclasses.fields(trainer.Config)


class ParserTest(unittest.TestCase):
    def test_parser_defaults_are_the_config_defaults(self):
        p = train.build_parser()
        for f in FIELDS:
            self.assertEqual(p.get_default(f.name), f.default, f.name)
        self.assertEqual(train.config_from_args(train.parse_args([])), trainer.Config())

    def test_every_option_has_a_flag_group_and_help_and_nothing_else_is_stored(self):
        p = train.build_parser()
        dests = {a.dest: a for a in p._actions}
        run_only = {"help", "data", "train_root", "val_root", "run_dir", "init",
                    "override_config", "max_minutes", "max_steps", "device", "threads"}
        self.assertEqual(set(dests) - run_only, {f.name for f in FIELDS})
        for f in FIELDS:
            self.assertIn(f.metadata["group"], trainer.OPTION_GROUPS)
            self.assertTrue(dests[f.name].help, f.name)
            self.assertEqual(dests[f.name].option_strings, ["--" + f.name])

    def test_flags_parse_into_the_config(self):
        cfg = train.config_from_args(train.parse_args(
            ["--crop", "192x384", "--match_cosine", "--lr", "2e-4", "--lidar_dropout", "0.5",
             "--cv_step_gain", "81", "--pretrain_matching_steps", "400"]))
        self.assertEqual(cfg.crop, (192, 384))
        self.assertTrue(cfg.match_cosine)
        self.assertEqual((cfg.lr, cfg.lidar_dropout, cfg.cv_step_gain), (2e-4, 0.5, 81.0))
        self.assertEqual(cfg.pretrain_matching_steps, 400)
        with self.assertRaises(SystemExit), unittest.mock.patch("sys.stderr", io.StringIO()):
            train.parse_args(["--aug", "faithful"])  # removed with the pilots

    def test_kitti2015_defaults_to_the_robust_loss(self):
        self.assertEqual(train.parse_args([]).loss, "multiscale")
        self.assertEqual(train.parse_args(["--data", "kitti2015"]).loss, "robust")
        self.assertEqual(train.parse_args(["--data", "kitti2015", "--loss", "multiscale"]).loss,
                         "multiscale")

    def test_paths_default_to_the_cache_root(self):
        with unittest.mock.patch.dict(os.environ, {"DLF_CACHE": "/somewhere"}):
            self.assertEqual(paths.cache_path("dlf-synth", "train"), "/somewhere/dlf-synth/train")
            self.assertEqual(train.parse_args([]).run_dir, "/somewhere/dlf-train/default")
            self.assertEqual(export.build_parser().parse_args([]).test_root,
                             "/somewhere/dlf-synth/test")
        with unittest.mock.patch.dict(os.environ, {"DLF_CACHE": ""}):
            self.assertEqual(paths.cache_root(), paths.DEFAULT_CACHE)

    def test_readme_lists_every_option(self):
        with open(os.path.join(HERE, "..", "README.md")) as f:
            readme = f.read()
        listed = set(re.findall(r"^\| `--(\w+)", readme, re.M))
        self.assertEqual(listed - {"data", "train_root", "val_root", "run_dir", "init",
                                   "override_config", "max_minutes", "max_steps", "device",
                                   "threads"}, {f.name for f in FIELDS})


class StoredConfigTest(unittest.TestCase):
    def test_round_trip_and_missing_keys_take_defaults(self):
        cfg = trainer.Config(crop=(192, 384), lr=2e-4, match_cosine=True)
        d = cfg.to_dict()
        self.assertEqual(d["crop"], [192, 384])
        self.assertEqual(trainer.Config.from_dict(d), cfg)
        del d["lr"]
        self.assertEqual(trainer.Config.from_dict(d).lr, trainer.Config().lr)

    def test_unknown_stored_option_is_refused_by_name(self):
        d = trainer.Config().to_dict()
        d["lidar_dropout_steps"] = 100000
        with self.assertRaisesRegex(ValueError, "run.pt: unknown training option.*"
                                                "'lidar_dropout_steps'"):
            trainer.Config.from_dict(d, source="run.pt")

    def test_train_and_export_refuse_a_checkpoint_with_an_unknown_option(self):
        with tempfile.TemporaryDirectory() as d:
            root = fake_kitti.make_dataset(os.path.join(d, "data"), 2, 96, 160)
            rd = os.path.join(d, "run")
            cfg = trainer.Config(widths="tiny", crop=(64, 128), val_count=0)
            trainer.run(cfg, data.KittiLayoutDataset(root), None, rd, torch.device("cpu"),
                        max_steps=0, log=lambda _m: None)
            path = os.path.join(rd, "latest.pt")
            ck = torch.load(path)
            ck["config"]["match_weight"] = 0.0
            torch.save(ck, path)
            for main, argv in ((train.main, ["--run_dir", rd, "--train_root", root,
                                             "--widths", "tiny", "--crop", "64x128"]),
                               (export.main, ["--checkpoint", path,
                                              "--out", os.path.join(d, "m.safetensors")])):
                err = io.StringIO()
                with unittest.mock.patch("sys.stderr", err):
                    self.assertEqual(main(argv), 2)
                self.assertIn("'match_weight'", err.getvalue())
                self.assertFalse(os.path.exists(os.path.join(d, "m.safetensors")))

    def test_train_root_given_twice_trains_on_both(self):
        with tempfile.TemporaryDirectory() as d:
            a = fake_kitti.make_dataset(os.path.join(d, "a"), 2, 96, 160)
            b = fake_kitti.make_dataset(os.path.join(d, "b"), 3, 96, 160)
            args = train.parse_args(["--train_root", a, "--train_root", b, "--val_count", "0"])
            train_set, _ = train.open_data(args, train.config_from_args(args))
            self.assertEqual(len(train_set), 5)
            self.assertEqual(train_set[4]["name"], data.KittiLayoutDataset(b)[2]["name"])
            one, _ = train.open_data(train.parse_args(["--train_root", a, "--val_count", "0"]),
                                     train.config_from_args(args))
            self.assertEqual(len(one), 2)
            args = train.parse_args(["--data", "ft3d", "--train_root", a, "--train_root", b])
            with self.assertRaisesRegex(ValueError, "more than once"):
                train.open_data(args, train.config_from_args(args))


if __name__ == "__main__":
    unittest.main()
