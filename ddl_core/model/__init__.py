"""DDL-Net, one small module per concept of the paper (Sec. 3)."""
from __future__ import annotations

from ddl_core.model.ddlnet import DDLNet, DDLOutput
from ddl_core.model.network import DepthNetwork

__all__ = ['DDLNet', 'DDLOutput', 'DepthNetwork']
