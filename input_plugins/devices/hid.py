"""HID access through ``hidapi``, kept in one place so a twin's HID bus can stand in for it.

Every function takes the ``hid`` module to use: hidapi's by default, or a twin bus
(`input_plugins.devices.hid_twin.TwinHidBus`), which offers the same ``enumerate()`` and ``device()``.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any


def hid_module() -> Any:
    """The ``hid`` module of the hidapi package; ImportError (with the fix) when it is missing."""
    try:
        import hid
    except ImportError as exc:
        raise ImportError("hidapi is not installed (pip install hidapi)") from exc
    return hid


def find_devices(vendor_ids: Sequence[int], product_ids: Sequence[int] | None = None,
                 hid: Any = None) -> list[dict[str, Any]]:
    hid = hid if hid is not None else hid_module()
    found = []
    for info in hid.enumerate():
        if info.get("vendor_id") in vendor_ids and (product_ids is None or info.get("product_id") in product_ids):
            found.append(info)
    return found


def open_path(path: bytes, hid: Any = None) -> Any:
    device = (hid if hid is not None else hid_module()).device()
    device.open_path(path)
    device.set_nonblocking(1)
    return device


def probe(vendor_ids: Sequence[int], product_ids: Sequence[int] | None = None) -> str:
    try:
        devices = find_devices(vendor_ids, product_ids)
    except ImportError as exc:
        return f"library missing: {exc}"
    except Exception as exc:   # hidapi without permission to enumerate, for one
        return f"device not found ({exc})"
    return f"usable ({len(devices)} found)" if devices else "device not found"
