"""Fixtures of the node tests: an rclpy context, the shipped checkpoint, and a driver node on the loopback graph."""
from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from ddl_core.checkpoint import DEFAULT_CHECKPOINT


@pytest.fixture()
def context() -> Iterator[object]:
    """An rclpy context of its own for one test (in-process nodes), shut down after it."""
    import rclpy
    from rclpy.context import Context
    ctx = Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


@pytest.fixture(scope='session')
def node_checkpoint() -> Path:
    """The shipped checkpoint (the node's default)."""
    assert DEFAULT_CHECKPOINT.is_file(), f'{DEFAULT_CHECKPOINT} is missing from the checkout'
    return DEFAULT_CHECKPOINT


@pytest.fixture(scope='module')
def graph_driver() -> Iterator[object]:
    """A ``graph_driver.Driver`` (its own rclpy context) for the module's tests, closed after them."""
    from graph_driver import Driver
    driver = Driver()
    try:
        yield driver
    finally:
        driver.close()
