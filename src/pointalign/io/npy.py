"""``.npy`` arrays, never unpickled."""

from __future__ import annotations

import io

import numpy as np

from ..errors import InputError


def _from_buffer(data: bytes) -> np.ndarray:
    """The array of a ``.npy`` file's bytes, without copying them when they are C-ordered numbers (a view,
    read-only); ``np.load`` for everything else (Fortran order, objects: which it refuses without pickles)."""
    stream = io.BytesIO(data)
    version = np.lib.format.read_magic(stream)
    if version == (1, 0):
        shape, fortran, dtype = np.lib.format.read_array_header_1_0(stream)
    elif version == (2, 0):
        shape, fortran, dtype = np.lib.format.read_array_header_2_0(stream)
    else:
        return np.load(io.BytesIO(data), allow_pickle=False)
    if fortran or dtype.hasobject or dtype.kind not in "biuf":
        return np.load(io.BytesIO(data), allow_pickle=False)
    count = int(np.prod(shape, dtype=np.int64))
    if len(data) - stream.tell() < count * dtype.itemsize:
        raise ValueError(f"the file holds fewer bytes than its header's shape {shape} needs")
    return np.frombuffer(data, dtype=dtype, count=count, offset=stream.tell()).reshape(shape)


def load_npy(path: str, data: bytes) -> np.ndarray:
    """A numeric 2-D array from the bytes of a ``.npy`` file (a read-only view of them when they are
    C-ordered float64)."""
    try:
        array = _from_buffer(data)
    except ValueError as exc:
        if "pickle" in str(exc).lower():
            raise InputError(f"{path}: holds Python objects (pickles), which pointalign never loads") from None
        raise InputError(f"{path}: not a valid .npy file ({exc})") from None
    except Exception as exc:  # numpy raises several types for a damaged header
        raise InputError(f"{path}: not a valid .npy file ({exc})") from None
    if not isinstance(array, np.ndarray) or array.dtype.kind not in "biuf":
        raise InputError(f"{path}: expected a numeric array, found dtype {getattr(array, 'dtype', '?')}")
    if array.ndim != 2:
        raise InputError(f"{path}: expected a 2-D array (rows of coordinates), found shape {array.shape}")
    if array.shape[0] == 0:
        raise InputError(f"{path}: the array has no rows")
    return array.astype(np.float64, copy=False)
