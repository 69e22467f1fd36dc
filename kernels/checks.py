"""Argument checks shared by every kernel wrapper: shape, dtype and device of ``wp.array``s.

Wrappers call these before ``wp.launch`` so that a wrong buffer fails at the Python boundary
with a message naming the argument, not as a silent out-of-bounds read inside a kernel.
"""

from __future__ import annotations

from collections.abc import Sequence

import warp as wp

__all__ = ["KernelArgumentError", "check_array", "common_device"]


class KernelArgumentError(ValueError):
    """A kernel wrapper got an array of the wrong shape, dtype or device."""


def check_array(name: str, arr, dtype, shape: Sequence[int | None], device=None) -> None:
    """Raise :class:`KernelArgumentError` unless ``arr`` is a ``wp.array`` of ``dtype`` and ``shape``.

    ``shape`` entries of ``None`` match any extent; ``device`` (when given) must equal ``arr.device``.
    """
    if not isinstance(arr, wp.array):
        raise KernelArgumentError(f"{name}: expected a wp.array, got {type(arr).__name__}")
    if arr.dtype != dtype:
        raise KernelArgumentError(
            f"{name}: expected dtype {wp.types.type_repr(dtype)}, got {wp.types.type_repr(arr.dtype)}"
        )
    if arr.ndim != len(shape) or any(want is not None and got != want for got, want in zip(arr.shape, shape)):
        want = tuple("*" if s is None else s for s in shape)
        raise KernelArgumentError(f"{name}: expected shape {want}, got {tuple(arr.shape)}")
    if device is not None and arr.device != device:
        raise KernelArgumentError(f"{name}: on device {arr.device}, expected {device}")


def common_device(**arrays):
    """The one device all ``arrays`` live on; raise :class:`KernelArgumentError` if they differ."""
    devices = {name: a.device for name, a in arrays.items() if isinstance(a, wp.array)}
    if not devices:
        raise KernelArgumentError("no wp.array arguments given")
    first = next(iter(devices.values()))
    for name, dev in devices.items():
        if dev != first:
            raise KernelArgumentError(f"{name}: on device {dev}, other arrays on {first}")
    return first
