"""highfive: RRT* with a learned configuration-space obstacle cache, on Drake."""

from __future__ import annotations

__version__ = "0.1.0"
