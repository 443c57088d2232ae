"""planner_node against bad inputs, one at a time, over real topics; writes docs/bad_inputs.md.

One node (module fixture) drives a kinematic robot (uneven_planner.tools.soak.PlannerHarness: valid
odometry at 50 Hz, valid odom-frame clouds of a generated terrain at 5 Hz) towards a goal 20 m
away. Each test publishes one kind of bad input and records what the node did: is it alive,
does cmd_vel keep coming (and finite), what its diagnostics counters and status said, what it
commanded, and what it logged. The last test writes the table to docs/bad_inputs.md.
"""

from dataclasses import dataclass, replace
import datetime
import math
from pathlib import Path
from typing import Callable, Optional

from claimed_domains import free_domain
import numpy as np
import pytest
from sensor_msgs.msg import PointField

from uneven_planner.sim.terrains import make_terrain
from uneven_planner.tools.soak import PlannerHarness, READY_TIMEOUT_S, running_planner

ROOT = Path(__file__).resolve().parents[1]
TABLE = ROOT / 'docs' / 'bad_inputs.md'
START = (-8.0, -6.0, math.atan2(12.0, 16.0))
GOAL = (8.0, 6.0)
CONE = (-9.0, 0.0)  # a 3 m cone with 63 degree flanks, off the route
COUNTERS = ('clouds', 'clouds_dropped', 'odom_dropped', 'goals_dropped')
MIN_RATE_HZ = 2.0  # cmd_vel messages a second that show the node still commanding
CASES = []
RESULTS = {}


def _grid():
    grid = make_terrain('hills', seed=3, size=30.0, resolution=0.1)
    gx, gy = np.meshgrid(grid.xs, grid.ys)
    cone = np.clip(3.0 * (1.0 - np.hypot(gx - CONE[0], gy - CONE[1]) / 1.5), 0.0, None)
    return replace(grid, heights=grid.heights + cone)


@pytest.fixture(scope='module')
def harness(tmp_path_factory):
    log_path = tmp_path_factory.mktemp('bad_inputs') / 'planner_node.log'
    with running_planner(log_path, ['tracking.v_max:=0.3', 'replan_period_s:=1.0'],
                         lambda: PlannerHarness(_grid(), START), free_domain(),
                         READY_TIMEOUT_S) as h:
        h.send_goal(GOAL)
        assert h.spin(90.0, until=lambda: h.last_diag().get('status') == 'ok'
                      and any(abs(m.linear.x) > 0.02 for _, m in h.cmds[-5:])), \
            (h.last_diag(), log_path.read_text()[-3000:])
        yield h


@dataclass(frozen=True)
class Case:
    """One bad input: how to build it, what the node should do, the counter that shows it."""

    name: str
    topic: str  # points | odom | goal_pose
    expected: str
    counter: Optional[str]
    build: Callable
    sole: bool = False  # replace the valid stream of the topic for the case's window
    delivered: bool = True  # False: best-effort transport need not deliver it at all


def case(name, topic, expected, counter=None, sole=False, delivered=True):
    def register(build):
        CASES.append(Case(name, topic, expected, counter, build, sole, delivered))
        return build
    return register


def _fields(datatype, offsets=(0, 4, 8), names='xyz'):
    return [PointField(name=n, offset=o, datatype=datatype, count=1)
            for n, o in zip(names, offsets)]


def _structured(h, format_, point_step, big=False):
    """A valid cloud of the terrain around the robot with a custom layout."""
    msg = h.cloud_msg()
    xyz = h.cloud_points_near()
    order = '>' if big else '<'
    size = np.dtype(format_).itemsize
    dtype = np.dtype({'names': list('xyz'), 'formats': [order + format_] * 3,
                      'offsets': [0, size, 2 * size], 'itemsize': point_step})
    cloud = np.zeros(xyz.shape[0], dtype)
    for i, axis in enumerate('xyz'):
        cloud[axis] = xyz[:, i]
    msg.fields = _fields(PointField.FLOAT64 if size == 8 else PointField.FLOAT32,
                         (0, size, 2 * size))
    msg.point_step, msg.width, msg.row_step = point_step, xyz.shape[0], point_step * xyz.shape[0]
    msg.is_bigendian = big
    msg.data = cloud.tobytes()
    return msg


@case('PointCloud2 empty (width 0)', 'points', 'dropped (empty)', 'clouds_dropped')
def _empty(h):
    return h.conv.xyz_to_cloud(np.zeros((0, 3)), 'odom', h.stamp())


@case('PointCloud2 with 15 % NaN / Inf points', 'points',
      'accepted; the non-finite points are skipped')
def _some_nan(h):
    xyz = h.cloud_points_near()
    xyz[::10, 0] = np.nan
    xyz[5::20, 2] = np.inf
    return h.conv.xyz_to_cloud(xyz, 'odom', h.stamp())


@case('PointCloud2 all NaN / Inf', 'points', 'dropped (no_finite)', 'clouds_dropped')
def _all_nan(h):
    xyz = np.full((5000, 3), np.nan)
    xyz[::2, 1] = np.inf
    return h.conv.xyz_to_cloud(xyz, 'odom', h.stamp())


@case('PointCloud2 without a z field', 'points', 'dropped (missing_field)', 'clouds_dropped')
def _no_z(h):
    msg = h.cloud_msg()
    msg.fields = _fields(PointField.FLOAT32, (0, 4), 'xy')
    return msg


@case('PointCloud2 padded point_step 16', 'points', 'accepted; padding skipped')
def _padded(h):
    return _structured(h, 'f4', 16)


@case('PointCloud2 odd point_step 13 (unaligned)', 'points', 'accepted; padding skipped')
def _odd(h):
    return _structured(h, 'f4', 13)


@case('PointCloud2 point_step 10 < fields (x, y, z float32)', 'points',
      'dropped (bad_layout)', 'clouds_dropped')
def _short_step(h):
    msg = h.cloud_msg()
    msg.point_step, msg.row_step = 10, 10 * msg.width
    msg.data = bytes(msg.row_step)
    return msg


@case('PointCloud2 float64 fields', 'points', 'accepted')
def _float64(h):
    return _structured(h, 'f8', 24)


@case('PointCloud2 big-endian (is_bigendian, big-endian data)', 'points', 'accepted')
def _big_endian(h):
    return _structured(h, 'f4', 12, big=True)


@case('PointCloud2 data 5 bytes short of height * row_step', 'points', 'dropped (bad_size)',
      'clouds_dropped')
def _short_data(h):
    msg = h.cloud_msg()
    msg.data = bytes(msg.data)[:-5]
    return msg


@case('PointCloud2 with 1,000,000 points (12 MB)', 'points',
      'dropped (too_large: max_cloud_points 500000) if the best-effort transport delivers '
      'it; node unaffected either way', 'clouds_dropped', delivered=False)
def _million(h):
    xyz = h.cloud_points_near()
    xyz = np.resize(xyz, (1_000_000, 3))
    return h.conv.xyz_to_cloud(xyz, 'odom', h.stamp())


@case("PointCloud2 in unknown frame 'velodyne'", 'points', 'dropped (cloud_unknown_frame)',
      'clouds_dropped')
def _unknown_cloud_frame(h):
    return h.cloud_msg(frame='velodyne')


def _odom(h, position=None, quaternion=None):
    msg = h.odom_msg()
    if position is not None:
        p = msg.pose.pose.position
        p.x, p.y, p.z = position
    if quaternion is not None:
        q = msg.pose.pose.orientation
        q.x, q.y, q.z, q.w = quaternion
    return msg


@case('Odometry NaN position (among valid odometry)', 'odom', 'dropped', 'odom_dropped')
def _odom_nan(h):
    return _odom(h, position=(math.nan, 0.0, 0.0))


@case('Odometry zero quaternion', 'odom', 'dropped', 'odom_dropped')
def _odom_zero_q(h):
    return _odom(h, quaternion=(0.0, 0.0, 0.0, 0.0))


@case('Odometry non-unit quaternion (0, 0, 0, 2)', 'odom', 'dropped', 'odom_dropped')
def _odom_non_unit(h):
    return _odom(h, quaternion=(0.0, 0.0, 0.0, 2.0))


@case('Odometry NaN position only (no valid odometry for 2 s)', 'odom',
      'dropped; stale_odom: zero commands until valid odometry returns', 'odom_dropped',
      sole=True)
def _odom_nan_only(h):
    return _odom(h, position=(math.nan, math.nan, math.nan))


def _goal(h, xy, frame='odom'):
    msg = h._pose_type()
    msg.header.frame_id = frame
    msg.header.stamp = h.stamp()
    msg.pose.position.x, msg.pose.position.y = xy
    msg.pose.orientation.w = 0.0  # no heading
    return msg


@case('Goal with NaN x', 'goal_pose', 'dropped; the current goal is kept', 'goals_dropped')
def _goal_nan(h):
    return _goal(h, (math.nan, 1.0))


@case("Goal in unknown frame 'map'", 'goal_pose', 'dropped; the current goal is kept',
      'goals_dropped')
def _goal_map(h):
    return _goal(h, GOAL, frame='map')


@case('Goal off the terrain (25, 0), terrain spans +-15 m', 'goal_pose',
      'accepted; local goals inside the observed patch; stops where the map ends')
def _goal_off(h):
    return _goal(h, (25.0, 0.0))


@case('Goal 1e6 m away', 'goal_pose',
      'accepted; local goals inside the observed patch (no overflow)')
def _goal_far(h):
    return _goal(h, (1.0e6, -1.0e6))


@case('Goal on a 63 degree cone flank (unreachable)', 'goal_pose',
      'accepted; no plan ends on the steep flank (goal slope check), robot kept safe')
def _goal_unreachable(h):
    return _goal(h, (CONE[0] + 0.5, CONE[1]))


@case('PointCloud2 is_bigendian set on little-endian data', 'points', 'dropped (implausible)',
      'clouds_dropped')
def _wrong_endian_flag(h):
    msg = h.cloud_msg()
    msg.is_bigendian = True
    return msg


def _counters(h):
    values = h.last_diag()
    return {key: int(values.get(key, 0)) for key in COUNTERS}


def _new_warnings(h, offset):
    with open(h.log_path, 'rb') as log:
        log.seek(offset)
        text = log.read().decode(errors='replace')
    lines = [line.split(']: ', 1)[-1] for line in text.splitlines()
             if '[WARN]' in line or '[ERROR]' in line]
    return lines[0][:110] if lines else ''


def _publish(h, c, msg):
    pub = {'points': h.cloud_pub, 'odom': h.odom_pub, 'goal_pose': h.goal_pub}[c.topic]
    pub.publish(msg)


@pytest.mark.slow
@pytest.mark.parametrize('c', CASES, ids=[c.build.__name__.strip('_') for c in CASES])
def test_bad_input(harness, c):
    h = harness
    before = _counters(h)
    offset = h.log_path.stat().st_size
    first_diag, first_cmd = len(h.diags), len(h.cmds)
    msg = c.build(h)
    # The node keeps only the newest cloud: pause valid clouds so the bad one is the newest.
    h.publish_clouds = c.topic != 'points'
    h.publish_odom = not c.sole
    sends = 10 if c.sole else 3
    for _ in range(sends):
        if c.sole:
            msg = c.build(h)
        _publish(h, c, msg)
        h.spin(0.2)
    if c.counter:
        h.spin(2.5, until=lambda: _counters(h)[c.counter] > before[c.counter])
    else:
        h.spin(1.0)
    sole_cmds = [m for _, m in h.cmds[first_cmd:]][-10:]
    received = _counters(h)['clouds'] - before['clouds']  # only bad clouds were sent
    h.publish_clouds = h.publish_odom = True
    window = len(h.cmds)
    h.spin(1.0)
    cmds = [m for _, m in h.cmds[window:]]
    alive = h.proc.alive()
    rate = len(cmds) / 1.0
    after = _counters(h)
    delta = {key: after[key] - before[key] for key in COUNTERS[1:] if after[key] != before[key]}
    if c.topic == 'points':
        delta = dict(clouds_received=received, **delta)
    statuses = []
    for _, values in h.diags[first_diag:]:
        if values['status'] not in statuses:
            statuses.append(values['status'])
    speeds = [abs(m.linear.x) for _, m in h.cmds[first_cmd:]]
    finite = all(math.isfinite(m.linear.x) and math.isfinite(m.angular.z)
                 for _, m in h.cmds[first_cmd:])
    RESULTS[c.name] = {
        'case': c, 'alive': alive, 'rate': rate, 'delta': delta, 'statuses': statuses,
        'max_v': max(speeds, default=math.nan), 'finite': finite,
        'last': (cmds[-1].linear.x, cmds[-1].angular.z) if cmds else None,
        'sole_zero': all(m.linear.x == 0.0 and m.angular.z == 0.0 for m in sole_cmds),
        'log': _new_warnings(h, offset),
        'local_goal': h.last_diag().get('local_goal', 'none'),
    }
    if c.topic == 'goal_pose' and not c.counter:
        h.send_goal(GOAL)  # back to the real goal for the next case
        h.spin(1.0)
    assert alive, h.log_path.read_text()[-3000:]
    # 25 Hz nominal; beside CI's other tests on 2 cores it fell to 10-14 Hz while the node
    # re-planned (0fb2152), to 3 Hz once with three more jobs on the cores (62faa5f,
    # 2026-12-20). What holds on every run: it keeps commanding.
    assert rate >= MIN_RATE_HZ, (rate, statuses, h.last_diag(), (h.x, h.y))
    assert finite
    if c.counter and c.delivered:
        assert delta.get(c.counter, 0) >= 1, (delta, h.last_diag())
    if c.sole:
        assert 'stale_odom' in statuses and RESULTS[c.name]['sole_zero'], statuses


@pytest.mark.slow
def test_recovers_and_writes_table(harness):
    h = harness
    h.send_goal(GOAL)
    moving = h.spin(30.0, until=lambda: h.last_diag().get('status') == 'ok'
                    and any(abs(m.linear.x) > 0.02 for _, m in h.cmds[-5:]))
    final = h.last_diag().get('status')
    rows = [
        '# planner_node bad-input table',
        '',
        f'Generated by `test/test_bad_inputs.py` on '
        f'{datetime.datetime.now().astimezone().isoformat(timespec="seconds")}; do not edit. '
        'One planner_node (planner.yaml, tracking.v_max 0.3) drives a kinematic robot fed '
        'valid 50 Hz odometry and 5 Hz odom-frame clouds of a generated terrain towards a goal '
        '20 m away; each input is published (3 times; the odometry-only case 10 times over '
        '2 s, replacing the valid stream; valid clouds paused while a bad cloud is sent), then '
        'the node is watched for 1 s more. `clouds_received`: clouds the node counted from its '
        'last diagnostics before the case to the end of the bad-cloud phase (a few valid '
        'clouds sent just before are included). The node logs the first input problem of a '
        'kind, then at most every 10 s, so some rows show no new warning. cmd_vel continued: '
        f'at least {MIN_RATE_HZ:g} msg/s in the second after the case (25 nominal).',
        '',
        '| input | expected handling | node alive | cmd_vel continued (msg/s) '
        '| counter change | statuses seen | max commanded v (m/s) | node log (first warning) |',
        '|---|---|---|---|---|---|---|---|',
    ]
    for c in CASES:
        r = RESULTS.get(c.name)
        if r is None:
            rows.append(f'| {c.name} | {c.expected} | not run | | | | | |')
            continue
        delta = ', '.join(f'{k} +{v}' for k, v in r['delta'].items()) or 'none'
        local = f" (local goal {r['local_goal']})" if c.topic == 'goal_pose' else ''
        rows.append(
            f"| {c.name} | {c.expected} | {'yes' if r['alive'] else 'NO'} "
            f"| {'yes' if r['rate'] >= MIN_RATE_HZ else 'NO'} ({r['rate']:.0f}) | {delta} "
            f"| {', '.join(r['statuses'])}{local} | {r['max_v']:.2f}"
            f"{'' if r['finite'] else ' NON-FINITE'} | {r['log'].replace('|', '/')} |")
    rows += ['', f'After all cases, the real goal re-sent: status `{final}`, '
             f"{'moving again' if moving else 'NOT moving again within 30 s'}; "
             f"node alive: {'yes' if h.proc.alive() else 'NO'}.", '']
    TABLE.parent.mkdir(exist_ok=True)
    TABLE.write_text('\n'.join(rows))
    assert h.proc.alive()
    assert moving, h.last_diag()
