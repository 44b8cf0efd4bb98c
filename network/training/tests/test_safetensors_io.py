"""safetensors reader/writer: byte layout against the published format, round trips, and a
clear error for every kind of corrupt file."""

import json
import os
import struct
import sys
import tempfile
import unittest

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from dlf_torch import safetensors_io as st  # noqa: E402


def build_file(header, data):
    raw = json.dumps(header).encode("utf-8")
    return struct.pack("<Q", len(raw)) + raw + data


class SafetensorsTest(unittest.TestCase):
    def setUp(self):
        self.tmp = tempfile.TemporaryDirectory()
        self.path = os.path.join(self.tmp.name, "t.safetensors")

    def tearDown(self):
        self.tmp.cleanup()

    def write_bytes(self, blob):
        with open(self.path, "wb") as f:
            f.write(blob)

    def test_read_hand_built_file(self):
        # Two tensors: F32 [2] = (1.5, -2) and U8 [3] = (1, 2, 255), then F16 [1] = 0.5.
        data = struct.pack("<2f", 1.5, -2.0) + bytes([1, 2, 255]) + struct.pack("<e", 0.5)
        header = {"a": {"dtype": "F32", "shape": [2], "data_offsets": [0, 8]},
                  "b": {"dtype": "U8", "shape": [1, 3], "data_offsets": [8, 11]},
                  "c": {"dtype": "F16", "shape": [1], "data_offsets": [11, 13]},
                  "__metadata__": {"k": "v"}}
        self.write_bytes(build_file(header, data))
        tensors, meta = st.load(self.path)
        self.assertEqual(meta, {"k": "v"})
        np.testing.assert_array_equal(tensors["a"], np.array([1.5, -2.0], np.float32))
        self.assertEqual(tensors["b"].dtype, np.uint8)
        self.assertEqual(tensors["b"].tolist(), [[1, 2, 255]])
        self.assertEqual(tensors["c"].dtype, np.float16)
        self.assertEqual(float(tensors["c"][0]), 0.5)

    def test_written_layout(self):
        a = np.arange(6, dtype=np.float32).reshape(2, 3)
        b = np.array([7, 8], np.uint8)
        st.save(self.path, {"a": a, "b": b}, {"dlf.format": "x"})
        with open(self.path, "rb") as f:
            blob = f.read()
        (n,) = struct.unpack("<Q", blob[:8])
        self.assertEqual((8 + n) % 8, 0)  # data block 8-byte aligned
        header = json.loads(blob[8:8 + n].decode("utf-8"))
        self.assertEqual(header["__metadata__"], {"dlf.format": "x"})
        self.assertEqual(header["a"], {"dtype": "F32", "shape": [2, 3], "data_offsets": [0, 24]})
        self.assertEqual(header["b"], {"dtype": "U8", "shape": [2], "data_offsets": [24, 26]})
        data = blob[8 + n:]
        self.assertEqual(len(data), 26)
        self.assertEqual(struct.unpack("<6f", data[:24]), (0.0, 1.0, 2.0, 3.0, 4.0, 5.0))
        self.assertEqual(list(data[24:]), [7, 8])

    def test_round_trip_all_dtypes(self):
        rng = np.random.default_rng(0)
        tensors = {"f32": rng.standard_normal((3, 4, 5)).astype(np.float32),
                   "f16": rng.standard_normal((7,)).astype(np.float16),
                   "u8": rng.integers(0, 256, (2, 2, 3)).astype(np.uint8),
                   "scalar": np.array(3.25, np.float32),
                   "empty": np.zeros((0, 4), np.float32)}
        st.save(self.path, tensors, {"a": "1", "b": "{\"x\": [1]}"})
        back, meta = st.load(self.path)
        self.assertEqual(meta, {"a": "1", "b": "{\"x\": [1]}"})
        self.assertEqual(list(back), list(tensors))
        for k, v in tensors.items():
            self.assertEqual(back[k].dtype, v.dtype, k)
            np.testing.assert_array_equal(back[k], v)

    def test_atomic_write(self):
        st.save(self.path, {"a": np.ones(3, np.float32)})
        with self.assertRaisesRegex(st.SafetensorsError, "unsupported dtype"):
            st.save(self.path, {"a": np.ones(3, np.float64)})
        back, _ = st.load(self.path)  # previous file untouched
        np.testing.assert_array_equal(back["a"], np.ones(3, np.float32))
        self.assertEqual(os.listdir(self.tmp.name), ["t.safetensors"])  # no temp files left
        with self.assertRaisesRegex(st.SafetensorsError, "metadata"):
            st.save(self.path, {"a": np.ones(1, np.float32)}, {"k": 3})

    def assert_load_error(self, pattern):
        with self.assertRaises(st.SafetensorsError) as cm:
            st.load(self.path)
        self.assertIn(self.path, str(cm.exception))
        self.assertRegex(str(cm.exception), pattern)

    def good_file(self):
        st.save(self.path, {"a": np.arange(4, dtype=np.float32),
                            "b": np.arange(2, dtype=np.float32)})
        with open(self.path, "rb") as f:
            return f.read()

    def test_missing_file(self):
        os.unlink(self.path) if os.path.exists(self.path) else None
        self.assert_load_error("cannot read")

    def test_too_short(self):
        self.write_bytes(b"\x01\x00")
        self.assert_load_error("too short")

    def test_header_longer_than_file(self):
        blob = self.good_file()
        self.write_bytes(struct.pack("<Q", len(blob) * 4) + blob[8:])
        self.assert_load_error("header length")

    def test_truncated_data(self):
        blob = self.good_file()
        self.write_bytes(blob[:-5])
        self.assert_load_error("exceed the data block")

    def test_trailing_bytes(self):
        self.write_bytes(self.good_file() + b"\x00" * 4)
        self.assert_load_error("trailing bytes")

    def test_invalid_json(self):
        self.write_bytes(struct.pack("<Q", 5) + b"{abc}")
        self.assert_load_error("not valid UTF-8 JSON")

    def test_bad_entries(self):
        cases = [
            ({"a": {"dtype": "F64", "shape": [1], "data_offsets": [0, 8]}}, 8, "dtype"),
            ({"a": {"dtype": "F32", "shape": [-1], "data_offsets": [0, 4]}}, 4, "shape"),
            ({"a": {"dtype": "F32", "shape": [2], "data_offsets": [0, 4]}}, 4, "needs 8 bytes"),
            ({"a": {"dtype": "F32", "shape": [1], "data_offsets": [4, 0]}}, 4, "data_offsets"),
            ({"a": {"dtype": "F32", "shape": [1], "data_offsets": [4, 8]}}, 8, "gap"),
            ({"a": {"dtype": "F32", "shape": [1], "data_offsets": [0, 4]},
              "b": {"dtype": "F32", "shape": [1], "data_offsets": [0, 4]}}, 4, "overlap"),
            ({"a": "nope"}, 0, "not an object"),
            ({"__metadata__": {"k": 1}}, 0, "__metadata__"),
        ]
        for header, size, pattern in cases:
            with self.subTest(pattern=pattern):
                self.write_bytes(build_file(header, b"\x00" * size))
                self.assert_load_error(pattern)


if __name__ == "__main__":
    unittest.main()
