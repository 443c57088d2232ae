"""uneven_planner.tools.soak: a short soak of a real planner_node child reports sane figures."""

import math
import os

import pytest

from uneven_planner.cli import main
from uneven_planner.tools.soak import run_soak


@pytest.mark.slow
def test_short_soak_reports_memory_latency_and_rate(tmp_path):
    before = os.environ.get('ROS_DOMAIN_ID')
    report = run_soak(duration_s=15.0, points=20_000, rate_hz=5.0,
                      log_path=str(tmp_path / 'planner_node.log'))
    assert os.environ.get('ROS_DOMAIN_ID') == before  # the private domain is undone
    assert report['ready'] and report['alive'], (tmp_path / 'planner_node.log').read_text()[-3000:]
    assert report['exit_code'] == 0  # SIGINT ended it cleanly
    rss = report['rss_mb']
    assert rss['samples'] >= 10 and math.isfinite(rss['growth']) and rss['last'] > 100.0
    assert report['cmd_vel_rate_hz'] >= 15.0
    assert report['clouds_sent'] >= 50 and report['node_counters']['clouds'] >= 10
    assert report['node_counters']['clouds_dropped'] == 0
    assert report['replans'] >= 1 and report['replan_latency_ms']['p50'] > 0.0
    assert report['statuses'].get('ok', 0) > 0


def test_bad_arguments_exit_2(capsys):
    assert main(['soak', '--duration', '0']) == 2
    err = capsys.readouterr().err
    assert err.startswith('uneven-planner: error: ') and '--duration' in err
    assert len(err.strip().splitlines()) == 1
