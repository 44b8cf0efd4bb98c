"""export.py: where the validation-curve plot goes (a candidate exported elsewhere must not
overwrite the repository's plot of the shipped model)."""

import os
import sys
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:0] = [os.path.join(HERE, "..")]
import export  # noqa: E402


class CurvePathTest(unittest.TestCase):
    def parse(self, *argv):
        return export.build_parser().parse_args(list(argv))

    def test_the_shipped_card_keeps_the_repository_plot(self):
        self.assertEqual(export.curve_path(self.parse()), "benchmarks/results/training-curve.png")
        self.assertEqual(export.curve_path(self.parse("--card", "./models/MODEL_CARD.md")),
                         "benchmarks/results/training-curve.png")

    def test_a_card_elsewhere_gets_its_plot_beside_it(self):
        args = self.parse("--out", "/tmp/c/cand.safetensors", "--card", "/tmp/c/card.md")
        self.assertEqual(export.curve_path(args), "/tmp/c/training-curve.png")
        self.assertEqual(export.curve_path(self.parse("--card", "card.md")), "training-curve.png")

    def test_an_explicit_curve_wins_and_empty_means_none(self):
        self.assertEqual(export.curve_path(self.parse("--card", "/tmp/a.md", "--curve", "x.png")),
                         "x.png")
        self.assertEqual(export.curve_path(self.parse("--curve", "")), "")


if __name__ == "__main__":
    unittest.main()
