"""planner_node's wiring of nav.attitude: the imu input, odom_2d, and 2-D odometry completed.

The node is built, configured and activated in this process with configure's JAX compile
skipped (``_compile`` replaced: nothing here plans) and no spinning; its callbacks are fed
real messages, so this checks the shell only; the closed loop is test_closed_loop_2d.py.
"""

import math

from claimed_domains import free_domain
import pytest
import rclpy
from rclpy.parameter import Parameter
from uneven_planner.ros.conversions import make_imu, make_odometry, sec_to_stamp
from uneven_planner.ros.planner_node import PlannerNode, SUCCESS


@pytest.fixture()
def context(monkeypatch):
    monkeypatch.setattr(PlannerNode, '_compile', lambda self, planner, attitude, settings: True)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=free_domain())
    yield context
    rclpy.shutdown(context=context)


def _node(context, **params):
    overrides = [Parameter(name, value=value) for name, value in params.items()]
    return PlannerNode(context=context, parameter_overrides=overrides)


def test_two_d_odometry_takes_roll_and_pitch_from_the_imu(context):
    node = _node(context)
    try:
        assert node.start(), node.failed
        inputs = {sub.topic_name: sub.msg_type.__name__ for sub in node.subscriptions}
        assert inputs['/imu'] == 'Imu'
        assert node._odom.attitude_source(node._attitude) == 'none'  # diagnostics: no odometry
        node._on_imu(make_imu(sec_to_stamp(5.0), 'base_link', (0.1, -0.2, 2.0), (0.0, 0.0, 0.0),
                              (0.0, 0.0, 9.81)))
        node._on_odom(make_odometry(sec_to_stamp(5.02), 'odom', 'base_link', (1.0, 2.0, 0.0),
                                    (0.0, 0.0, 0.5), (0.4, 0.0, 0.0)))
        state = node.rh.pose_at(None, 0.0)
        assert (state.roll, state.pitch, state.yaw) == pytest.approx((0.1, -0.2, 0.5))
        assert math.hypot(state.vx, state.vy) == pytest.approx(0.4 * math.cos(0.2))
        assert node._attitude.source == 'imu'
        node._on_odom(make_odometry(sec_to_stamp(5.04), 'odom', 'base_link', (1.0, 2.0, 0.3),
                                    (0.01, 0.0, 0.5)))  # 3-D odometry is taken as it is
        state = node.rh.pose_at(None, 0.0)
        assert (state.z, state.roll) == pytest.approx((0.3, 0.01))
        assert node._attitude.source == 'odometry'
        assert node._counts['callback_errors'] == 0
    finally:
        node.close()
        node.destroy_node()


def test_odom_2d_takes_a_bool_and_rejects_other_words(context):
    node = _node(context, odom_2d=False)
    try:
        assert node.trigger_configure() == SUCCESS, node.failed
        assert node._attitude.mode == 'false'
    finally:
        node.close()
        node.destroy_node()
    node = _node(context, odom_2d='sometimes')
    try:
        assert node.trigger_configure() != SUCCESS
        assert 'odom_2d must be one of auto, true, false' in node.failed
    finally:
        node.close()
        node.destroy_node()
