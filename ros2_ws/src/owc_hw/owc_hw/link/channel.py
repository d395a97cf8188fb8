"""The optical channel model of the link layer: ``owc_common.optical_channel``, the one model
the sim twin uses too (OR of the light in view, reproducible chip errors), re-exported here so
the link layer's callers (``owc_hw.link``, tests/test_link_channel.py) keep their imports.
"""
from __future__ import annotations

from owc_common.optical_channel import apply_ber, combine, dark, upsample

__all__ = ["apply_ber", "combine", "dark", "upsample"]
