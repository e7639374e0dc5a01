"""The diagnostics arithmetic, without a ROS graph."""
from __future__ import annotations

import math

from ddl_ros.node_stats import NodeStats


def test_rates_since_the_last_report_latency_percentiles_and_totals() -> None:
    stats = NodeStats(now=100.0, window=4)
    for _ in range(10):
        stats.count_set_in()
    for seconds in (0.5, 0.1, 0.2, 0.3, 0.4):          # the window keeps the last 4
        stats.count_published(seconds, predict_seconds=seconds * 0.8)
    report = dict(stats.report(102.0, dropped={'superseded': 5, 'error_value': 1}))
    assert report['rate_in_hz'] == '5.00' and report['rate_out_hz'] == '2.50'       # over 2 s
    assert report['inference_ms_p50'] == '300.0' and report['inference_ms_p95'] == '400.0'
    assert report['predict_ms_p50'] == '240.0'          # the predict's share of the same sets
    assert report['sets_in'] == '10' and report['published'] == '5'
    assert report['dropped_superseded'] == '5' and report['dropped_error_value'] == '1'
    keys = [key for key, _ in stats.report(103.0, dropped={'b': 0, 'a': 0})]
    assert keys[-2:] == ['dropped_a', 'dropped_b']                                  # sorted by reason
    # The second report counts from the first: nothing new in 1 s.
    stats.count_set_in()
    report = dict(stats.report(105.0, dropped={}))
    assert report['rate_in_hz'] == '0.50' and report['rate_out_hz'] == '0.00'


def test_no_latency_before_the_first_depth_and_restarted_rates() -> None:
    stats = NodeStats(now=0.0)
    report = dict(stats.report(1.0, dropped={}))
    assert math.isnan(float(report['inference_ms_p50'])) and report['published'] == '0'
    assert math.isnan(float(report['predict_ms_p50']))
    stats.count_set_in()
    stats.restart_rates(10.0)
    assert dict(stats.report(11.0, dropped={}))['rate_in_hz'] == '0.00'
