"""Minimal safetensors reader/writer (plain Python + numpy), see network/FORMAT.md.

Layout: 8-byte little-endian unsigned header length N, N bytes of UTF-8 JSON, then the packed
tensor bytes (row-major, little endian). The JSON maps each tensor name to
{"dtype", "shape", "data_offsets": [begin, end]} (offsets relative to the data block) and may
hold "__metadata__": {str: str}. Supported dtypes: F32, F16, U8.

Errors raise SafetensorsError (a ValueError) whose message names the file and the problem.
"""

import json
import os
import struct
import tempfile

import numpy as np

DTYPES = {
    "F32": np.dtype("<f4"),
    "F16": np.dtype("<f2"),
    "U8": np.dtype("u1"),
}
_NAME_OF = {np.dtype("float32"): "F32", np.dtype("float16"): "F16", np.dtype("uint8"): "U8"}

# Refuse absurd headers before allocating (the reference format caps it at 100 MB).
MAX_HEADER_BYTES = 100 * 1024 * 1024


class SafetensorsError(ValueError):
    pass


def _to_numpy(value):
    if hasattr(value, "detach"):  # torch tensor
        value = value.detach().cpu().numpy()
    return np.asarray(value)


def save(path, tensors, metadata=None):
    """Write tensors (dict name -> numpy array or torch tensor) atomically to path.

    Tensors are written in the dict's order; dtypes must be float32, float16 or uint8.
    metadata: dict str -> str (stored as "__metadata__").
    """
    path = os.fspath(path)
    header = {}
    blobs = []
    offset = 0
    for name, value in tensors.items():
        if not isinstance(name, str) or not name or name == "__metadata__":
            raise SafetensorsError(f"{path}: invalid tensor name {name!r}")
        arr = _to_numpy(value)
        dtype_name = _NAME_OF.get(arr.dtype)
        if dtype_name is None:
            raise SafetensorsError(f"{path}: tensor '{name}' has unsupported dtype {arr.dtype}"
                                   " (supported: float32, float16, uint8)")
        data = np.ascontiguousarray(arr, dtype=DTYPES[dtype_name]).tobytes()
        header[name] = {"dtype": dtype_name, "shape": [int(d) for d in arr.shape],
                        "data_offsets": [offset, offset + len(data)]}
        blobs.append(data)
        offset += len(data)
    if metadata:
        for k, v in metadata.items():
            if not isinstance(k, str) or not isinstance(v, str):
                raise SafetensorsError(f"{path}: metadata must map str to str, got {k!r}: {v!r}")
        header["__metadata__"] = dict(metadata)
    raw = json.dumps(header, separators=(",", ":")).encode("utf-8")
    raw += b" " * ((-len(raw)) % 8)  # pad with spaces so the data block is 8-byte aligned

    directory = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".safetensors", dir=directory)
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp creates 0600; use the usual permissions
        with os.fdopen(fd, "wb") as f:
            f.write(struct.pack("<Q", len(raw)))
            f.write(raw)
            for blob in blobs:
                f.write(blob)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def load(path):
    """Read a safetensors file. Returns (tensors, metadata): dict name -> numpy array (native
    dtype, in file order) and dict str -> str (empty when absent)."""
    path = os.fspath(path)
    try:
        with open(path, "rb") as f:
            blob = f.read()
    except OSError as e:
        raise SafetensorsError(f"{path}: cannot read file: {e.strerror}") from e
    if len(blob) < 8:
        raise SafetensorsError(f"{path}: file too short ({len(blob)} bytes) for a safetensors"
                               " header")
    (n,) = struct.unpack("<Q", blob[:8])
    if n > MAX_HEADER_BYTES or 8 + n > len(blob):
        raise SafetensorsError(f"{path}: header length {n} exceeds the file size {len(blob)}")
    try:
        header = json.loads(blob[8:8 + n].decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise SafetensorsError(f"{path}: header is not valid UTF-8 JSON: {e}") from e
    if not isinstance(header, dict):
        raise SafetensorsError(f"{path}: header JSON is not an object")
    data = memoryview(blob)[8 + n:]
    metadata = header.pop("__metadata__", None) or {}
    if not isinstance(metadata, dict) or not all(
            isinstance(k, str) and isinstance(v, str) for k, v in metadata.items()):
        raise SafetensorsError(f"{path}: __metadata__ must map strings to strings")

    entries = []
    for name, info in header.items():
        if not isinstance(info, dict):
            raise SafetensorsError(f"{path}: entry '{name}' is not an object")
        dtype_name = info.get("dtype")
        shape = info.get("shape")
        offs = info.get("data_offsets")
        if dtype_name not in DTYPES:
            raise SafetensorsError(f"{path}: tensor '{name}' has unsupported dtype"
                                   f" {dtype_name!r} (supported: F32, F16, U8)")
        if (not isinstance(shape, list)
                or not all(isinstance(d, int) and not isinstance(d, bool) and d >= 0
                           for d in shape)):
            raise SafetensorsError(f"{path}: tensor '{name}' has an invalid shape {shape!r}")
        if (not isinstance(offs, list) or len(offs) != 2
                or not all(isinstance(o, int) and not isinstance(o, bool) for o in offs)
                or not 0 <= offs[0] <= offs[1]):
            raise SafetensorsError(f"{path}: tensor '{name}' has invalid data_offsets {offs!r}")
        if offs[1] > len(data):
            raise SafetensorsError(f"{path}: tensor '{name}' data_offsets {offs} exceed the data"
                                   f" block ({len(data)} bytes; file truncated?)")
        dt = DTYPES[dtype_name]
        count = int(np.prod(shape, dtype=np.int64)) if shape else 1
        if count * dt.itemsize != offs[1] - offs[0]:
            raise SafetensorsError(f"{path}: tensor '{name}' of shape {shape} and dtype"
                                   f" {dtype_name} needs {count * dt.itemsize} bytes, offsets"
                                   f" give {offs[1] - offs[0]}")
        entries.append((offs[0], offs[1], name, dt, shape))

    # Tensors must tile the data block without gaps or overlaps.
    pos = 0
    for begin, end, name, _, _ in sorted(entries, key=lambda e: (e[0], e[1])):
        if begin != pos:
            raise SafetensorsError(f"{path}: tensor '{name}' starts at {begin}, expected {pos}"
                                   " (gap or overlap in the data block)")
        pos = end
    if pos != len(data):
        raise SafetensorsError(f"{path}: {len(data) - pos} trailing bytes after the last tensor")

    tensors = {}
    for begin, end, name, dt, shape in entries:
        arr = np.frombuffer(data[begin:end], dtype=dt).reshape(shape)
        tensors[name] = arr.astype(dt.newbyteorder("="), copy=True)
    return tensors, dict(metadata)
