"""Import Open3D on machines without the system ``libusb-1.0.so.0``.

Open3D's wheels link against ``libusb-1.0.so.0``, which a fresh machine of ours lacks. The PyPI
package ``libusb-package`` ships a copy whose SONAME is ``libusb-1.0.so.0``; loading it with
``RTLD_GLOBAL`` before ``import open3d`` satisfies the dynamic linker with no apt step.
Every module of viewgrasp imports Open3D through here: ``from ._o3d import o3d``.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import importlib
from typing import Any


def _preload_libusb() -> None:
    if ctypes.util.find_library("usb-1.0"):
        return
    try:
        import libusb_package
    except ImportError:  # pragma: no cover - it is a declared dependency
        return
    path = libusb_package.get_library_path()
    if path is not None:
        ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)


_preload_libusb()

# Typed as Any: Open3D's bundled stubs reject valid calls (numpy arrays to ``o3d.core.Tensor``).
o3d: Any = importlib.import_module("open3d")

__all__ = ["o3d"]
