"""Dataset readers for training and validation (reference-network.md sections 1.5 and 6).

Every reader returns samples as dicts of numpy arrays at the original resolution:
  image0, image1   uint8 [H, W, 3], R, G, B (OpenCV's BGR is converted here, once)
  gt               float32 [H, W, 4] = (u, v, d0, d1) in pixels on frame t's grid, 0 where invalid
  valid            bool [H, W], the pixels the losses and metrics use
  lidar_src0       float32 [H, W] disparity (pixels, 0 = no measurement) the LiDAR input of frame
                   t is sampled from (frame t's grid)
  lidar_src1       the same for frame t+1 on frame t+1's own grid
  name             str, for messages

Layouts:
- KITTI layout (synthetic generator, KITTI 2015 "training" folder):
  image_2/NNNNNN_10.png, image_2/NNNNNN_11.png, flow_occ/, disp_occ_0/, disp_occ_1/ (all
  NNNNNN_10.png). Encodings: disparity = value / 256 (0 = invalid); flow = (value - 32768) / 64
  in channels R (u) and G (v), B = valid.
  * frame-t LiDAR source: disp_occ_0 (dense for the synthetic data; the sparse GT for KITTI, as
    the authors sample from it).
  * frame-t+1 LiDAR source, first present of: disp_dense_1/ (synthetic: dense t+1 disparity in
    its own view), disp_occ_1_transformedOnSecFrame/ (the authors' precomputed de-warped
    disp_occ_1 for KITTI 2015, download_preprocessed_kitti.sh), lidar_1/ (a fixed sparse scan
    on frame t+1's grid, used as is). KITTI 2015 without the authors' extra folder therefore
    falls back to nothing and the reader reports which folders it looked for.
  * valid: d0 > 0 (the spec's mask). With strict_valid (default for the synthetic data) also
    flow valid and d1 > 0, because the generator marks points that pass behind the camera at
    t+1 as invalid in flow and d1 only, and a zero target there would be wrong.
- FlyingThings3D, original layout under ROOT (section 6 scene lists; see Ft3dDataset).
"""

import bisect
import os
import re

import numpy as np

try:
    import cv2
    cv2.setNumThreads(1)
except ImportError:  # pragma: no cover - reported when a reader is used
    cv2 = None

# KITTI 2015 frames of data_loader/KITTI_test.txt (section 6): the authors' 20 test frames.
KITTI_TEST_FRAMES = (32, 37, 39, 40, 51, 61, 74, 87, 93, 95, 131, 133, 136, 150, 159, 163, 169,
                     174, 175, 197)

FRAME1_SOURCES = ("disp_dense_1", "disp_occ_1_transformedOnSecFrame", "lidar_1")


class DataError(ValueError):
    pass


def _need_cv2():
    if cv2 is None:
        raise DataError("OpenCV for Python is missing: install python3-opencv"
                        " (scripts/install-deps.sh)")


def read_png(path, expect_depth=None, expect_channels=None):
    _need_cv2()
    if not os.path.isfile(path):
        raise DataError(f"{path}: file not found")
    img = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if img is None:
        raise DataError(f"{path}: not a readable PNG (corrupt or truncated)")
    if expect_depth is not None and img.dtype != expect_depth:
        raise DataError(f"{path}: expected {np.dtype(expect_depth).name} pixels, got"
                        f" {img.dtype.name}")
    ch = 1 if img.ndim == 2 else img.shape[2]
    if expect_channels is not None and ch not in expect_channels:
        raise DataError(f"{path}: expected {expect_channels} channel(s), got {ch}")
    return img


def read_rgb(path):
    """8-bit colour PNG -> uint8 [H, W, 3] R, G, B (alpha dropped)."""
    img = read_png(path, np.uint8, (3, 4))
    return np.ascontiguousarray(img[:, :, 2::-1])


def read_kitti_disparity(path):
    """KITTI 16-bit disparity PNG -> float32 [H, W] pixels, 0 = invalid."""
    img = read_png(path, np.uint16, (1,))
    return img.astype(np.float32) / 256.0


def read_kitti_flow(path):
    """KITTI 16-bit flow PNG -> (u, v float32 [H, W] pixels, valid bool [H, W])."""
    img = read_png(path, np.uint16, (3,))
    # OpenCV order B, G, R = valid, v, u.
    u = (img[:, :, 2].astype(np.float32) - 32768.0) / 64.0
    v = (img[:, :, 1].astype(np.float32) - 32768.0) / 64.0
    return u, v, img[:, :, 0] > 0


def read_pfm(path):
    """PFM (Pf grey or PF colour) -> float32 [H, W] or [H, W, 3], flipped to top-down rows."""
    if not os.path.isfile(path):
        raise DataError(f"{path}: file not found")
    with open(path, "rb") as f:
        data = f.read()
    m = re.match(rb"(P[Ff])\s+(\d+)\s+(\d+)\s+(-?[0-9.eE+-]+)\s", data)
    if not m:
        raise DataError(f"{path}: not a PFM file (bad header)")
    channels = 3 if m.group(1) == b"PF" else 1
    w, h, scale = int(m.group(2)), int(m.group(3)), float(m.group(4))
    dtype = np.dtype("<f4") if scale < 0 else np.dtype(">f4")
    need = w * h * channels * 4
    body = data[m.end():]
    if len(body) < need:
        raise DataError(f"{path}: truncated PFM ({len(body)} of {need} data bytes)")
    arr = np.frombuffer(body[:need], dtype=dtype).reshape(h, w, channels)[::-1]
    arr = arr.astype(np.float32)
    return arr[:, :, 0] if channels == 1 else arr


def _check_same_size(name, arrays):
    shapes = {k: a.shape[:2] for k, a in arrays.items()}
    ref = shapes[next(iter(shapes))]
    for k, s in shapes.items():
        if s != ref:
            raise DataError(f"{name}: {k} is {s[0]}x{s[1]}, expected {ref[0]}x{ref[1]}")


class ConcatFrames:
    """The frames of several datasets one after the other (train.py with --train_root given more
    than once): index i of the whole is index i - offset of the part that holds it."""

    def __init__(self, parts):
        self.parts = list(parts)
        if not self.parts:
            raise DataError("no datasets to concatenate")
        self.root = " + ".join(str(getattr(d, "root", "?")) for d in self.parts)
        self.offsets = [0]
        for d in self.parts:
            self.offsets.append(self.offsets[-1] + len(d))

    def __len__(self):
        return self.offsets[-1]

    def __getitem__(self, i):
        if not 0 <= i < len(self):
            raise IndexError(f"frame {i} of {len(self)}")
        j = bisect.bisect_right(self.offsets, i) - 1
        return self.parts[j][i - self.offsets[j]]


class KittiLayoutDataset:
    """Frames of a KITTI-2015-layout folder (synthetic generator output or KITTI itself).

    root: dataset folder; ids: list of frame ids ("000042") or None for every frame found in
    image_2/. strict_valid: see the module docstring (None = True when disp_dense_1/ exists,
    i.e. for the synthetic data, False otherwise).
    """

    def __init__(self, root, ids=None, strict_valid=None):
        self.root = os.fspath(root)
        img_dir = os.path.join(self.root, "image_2")
        if not os.path.isdir(img_dir):
            raise DataError(f"{self.root}: no image_2/ folder (not a KITTI-layout dataset)")
        if ids is None:
            ids = sorted(f[:-7] for f in os.listdir(img_dir) if f.endswith("_10.png"))
            meta = os.path.join(self.root, "synth_meta")
            if os.path.isdir(meta):
                # The generator writes synth_meta/NNNNNN.json last: only complete frames.
                done = {f[:-5] for f in os.listdir(meta) if f.endswith(".json")}
                ids = [i for i in ids if i in done]
        self.ids = list(ids)
        if not self.ids:
            raise DataError(f"{img_dir}: no *_10.png frames")
        self.frame1_source = None
        for sub in FRAME1_SOURCES:
            if os.path.isdir(os.path.join(self.root, sub)):
                self.frame1_source = sub
                break
        if self.frame1_source is None:
            raise DataError(f"{self.root}: no frame-t+1 disparity folder (looked for"
                            f" {', '.join(FRAME1_SOURCES)})")
        if strict_valid is None:
            strict_valid = self.frame1_source == "disp_dense_1"
        self.strict_valid = bool(strict_valid)

    def __len__(self):
        return len(self.ids)

    def path(self, sub, fid, suffix="_10"):
        return os.path.join(self.root, sub, f"{fid}{suffix}.png")

    def __getitem__(self, i):
        fid = self.ids[i]
        image0 = read_rgb(self.path("image_2", fid, "_10"))
        image1 = read_rgb(self.path("image_2", fid, "_11"))
        u, v, fvalid = read_kitti_flow(self.path("flow_occ", fid))
        d0 = read_kitti_disparity(self.path("disp_occ_0", fid))
        d1 = read_kitti_disparity(self.path("disp_occ_1", fid))
        src1 = read_kitti_disparity(self.path(self.frame1_source, fid))
        name = f"{self.root}/{fid}"
        _check_same_size(name, {"image_2/_10": image0, "image_2/_11": image1, "flow_occ": u,
                                "disp_occ_0": d0, "disp_occ_1": d1, self.frame1_source: src1})
        valid = d0 > 0
        if self.strict_valid:
            valid &= fvalid & (d1 > 0)
        gt = np.stack([u, v, d0, d1], axis=2)
        gt[~(d0 > 0)] = 0.0  # section 1.5: all four channels 0 where d0 <= 0
        return {"image0": image0, "image1": image1, "gt": gt, "valid": valid,
                "lidar_src0": d0.copy(), "lidar_src1": src1, "name": name}


def kitti2015_ids(split):
    """Frame ids of the authors' KITTI 2015 split: 'train' (180 frames) or 'test' (20)."""
    test = set(KITTI_TEST_FRAMES)
    if split == "test":
        return [f"{i:06d}" for i in KITTI_TEST_FRAMES]
    if split == "train":
        return [f"{i:06d}" for i in range(200) if i not in test]
    raise DataError(f"unknown KITTI 2015 split {split!r} (train or test)")


# Section 6: blacklisted scene indices per letter of the FT3D TRAIN split.
FT3D_BLACKLIST = {
    "A": (12, 18, 60, 91, 96, 132, 169, 179, 186, 364, 398, 441, 456, 483, 518, 521, 653, 658,
          676, 728),
    "B": (18, 53, 172, 189, 316, 400, 424, 459, 668),
    "C": (31, 80, 140, 260, 323, 398, 419, 651),
}


class Ft3dDataset:
    """FlyingThings3D in its original layout (left camera, 'frames_finalpass'), section 6.

    Expected paths under ROOT, for PART in TRAIN/TEST, L in A/B/C, scene SSSS, frame FFFF:
      ROOT/frames_finalpass/PART/L/SSSS/left/FFFF.png
      ROOT/disparity/PART/L/SSSS/left/FFFF.pfm
      ROOT/disparity_change/PART/L/SSSS/into_future/left/FFFF.pfm
      ROOT/optical_flow/PART/L/SSSS/into_future/left/OpticalFlowIntoFuture_FFFF_L.pfm
    split 'train' / 'val': TRAIN scenes range(746) of each letter minus the blacklist, the last
    50 per letter being 'val'; 'test': every TEST scene. Pairs 0006->0007 ... 0014->0015.
    GT: u, v = flow channels 0, 1; d0 = disparity; d1 = d0 + disparity change. Every pixel is
    valid (valid = d0 > 0, as the spec's mask); the t+1 LiDAR source is frame t+1's disparity.
    """

    def __init__(self, root, split):
        self.root = os.fspath(root)
        part = "TEST" if split == "test" else "TRAIN"
        self.pairs = []
        for letter in "ABC":
            d = os.path.join(self.root, "frames_finalpass", part, letter)
            if not os.path.isdir(d):
                raise DataError(f"{d}: folder not found (FlyingThings3D original layout)")
            scenes = sorted(os.listdir(d))
            if split in ("train", "val"):
                black = set(FT3D_BLACKLIST[letter])
                keep = [scenes[i] for i in range(min(746, len(scenes))) if i not in black]
                keep = keep[:-50] if split == "train" else keep[-50:]
            elif split == "test":
                keep = scenes
            else:
                raise DataError(f"unknown FT3D split {split!r} (train, val or test)")
            for s in keep:
                for f in range(6, 15):
                    self.pairs.append((part, letter, s, f))
        if not self.pairs:
            raise DataError(f"{self.root}: no FlyingThings3D pairs for split {split!r}")

    def __len__(self):
        return len(self.pairs)

    def __getitem__(self, i):
        part, letter, s, f = self.pairs[i]
        j = os.path.join
        r = self.root
        a, b = f"{f:04d}", f"{f + 1:04d}"
        image0 = read_rgb(j(r, "frames_finalpass", part, letter, s, "left", a + ".png"))
        image1 = read_rgb(j(r, "frames_finalpass", part, letter, s, "left", b + ".png"))
        d0 = read_pfm(j(r, "disparity", part, letter, s, "left", a + ".pfm"))
        d0n = read_pfm(j(r, "disparity", part, letter, s, "left", b + ".pfm"))
        dc = read_pfm(j(r, "disparity_change", part, letter, s, "into_future", "left",
                        a + ".pfm"))
        flow = read_pfm(j(r, "optical_flow", part, letter, s, "into_future", "left",
                          f"OpticalFlowIntoFuture_{a}_L.pfm"))
        name = f"{r}/{part}/{letter}/{s}/{a}"
        _check_same_size(name, {"image0": image0, "image1": image1, "disparity": d0,
                                "disparity t+1": d0n, "disparity_change": dc, "flow": flow})
        gt = np.stack([flow[:, :, 0], flow[:, :, 1], d0, d0 + dc], axis=2).astype(np.float32)
        valid = d0 > 0
        gt[~valid] = 0.0
        return {"image0": image0, "image1": image1, "gt": gt, "valid": valid,
                "lidar_src0": d0.astype(np.float32), "lidar_src1": d0n.astype(np.float32),
                "name": name}


def open_dataset(kind, root, split=None):
    """kind: 'kitti-layout' (synthetic or any KITTI-layout folder, every frame), 'kitti2015'
    (authors' 180/20 split of the KITTI 2015 training folder) or 'ft3d'."""
    if kind == "kitti-layout":
        return KittiLayoutDataset(root)
    if kind == "kitti2015":
        return KittiLayoutDataset(root, kitti2015_ids(split or "train"), strict_valid=False)
    if kind == "ft3d":
        return Ft3dDataset(root, split or "train")
    raise DataError(f"unknown dataset kind {kind!r} (kitti-layout, kitti2015, ft3d)")
