"""The launch files: what they name (read with ast, here), the node they bring up (rclpy).

The descriptions are built where ``launch`` and ``launch_ros`` are importable (a full ROS 2
install; the PyPI wheels have neither, so those tests skip). The robot launch's remaps and
parameter files are read from the file itself with ``ast`` and applied to a real planner_node
through rclpy's own ``--ros-args``, as ``ros2 run`` passes them: topic names resolve under the
namespace, and the layered files apply in order, later ones winning.
"""

import ast
import importlib.util
import os
import pathlib
import re

from claimed_domains import free_domain
import pytest
import yaml

REPO = pathlib.Path(__file__).resolve().parents[1]
ROBOT_LAUNCH = REPO / 'launch' / 'husky_a200.launch.py'
NAMESPACE = '/a200_0000'


def _load_launch_file(name):
    spec = importlib.util.spec_from_file_location(name.replace('.', '_'), REPO / 'launch' / name)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _launch_modules():
    """Return (launch, launch_ros.actions, launch.utilities), or skip without them."""
    return (pytest.importorskip('launch'), pytest.importorskip('launch_ros.actions'),
            pytest.importorskip('launch.utilities'))


@pytest.fixture()
def share(tmp_path, monkeypatch):
    """A minimal install prefix, so get_package_share_directory works without colcon."""
    index = tmp_path / 'share' / 'ament_index' / 'resource_index' / 'packages'
    index.mkdir(parents=True)
    (index / 'uneven_planner').write_text('')
    (tmp_path / 'share' / 'uneven_planner' / 'config').mkdir(parents=True)
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))
    return tmp_path / 'share' / 'uneven_planner' / 'config'


def _defaults(launch, launch_utilities, description):
    context = launch.LaunchContext()
    return {arg.name: launch_utilities.perform_substitutions(context, arg.default_value)
            for arg in description.get_launch_arguments()}


def test_launch_description_builds(share):
    launch, launch_ros_actions, launch_utilities = _launch_modules()
    description = _load_launch_file('uneven_planner.launch.py').generate_launch_description()
    nodes = [e for e in description.entities if isinstance(e, launch_ros_actions.Node)]
    executables = sorted(node.node_executable for node in nodes)
    assert executables == ['husky_sim_node', 'husky_sim_node', 'planner_node']
    assert {node.node_package for node in nodes} == {'uneven_planner'}
    defaults = _defaults(launch, launch_utilities, description)
    assert defaults['sim_params'] == str(share / 'sim.yaml')
    assert defaults['planner_params'] == str(share / 'planner.yaml')
    assert defaults['terrain_file'] == ''
    assert defaults['use_sim_time'] == 'true'  # both nodes follow the sim's /clock


def test_robot_launch_description_builds(share):
    launch, launch_ros_actions, launch_utilities = _launch_modules()
    description = _load_launch_file('husky_a200.launch.py').generate_launch_description()
    nodes = [e for e in description.entities if isinstance(e, launch_ros_actions.Node)]
    assert [node.node_executable for node in nodes] == ['planner_node']
    defaults = _defaults(launch, launch_utilities, description)
    assert defaults == {'namespace': 'a200_0000', 'params_file': str(share / 'husky_a200.yaml'),
                        'use_sim_time': 'false', 'autostart': 'true',
                        'cmd_vel_topic': 'cmd_vel_planner'}


def _constants(path):
    """Return the module-level constants of a Python file (literals only), by name."""
    found = {}
    for statement in ast.parse(path.read_text()).body:
        if isinstance(statement, ast.Assign) and len(statement.targets) == 1 \
                and isinstance(statement.targets[0], ast.Name):
            try:
                found[statement.targets[0].id] = ast.literal_eval(statement.value)
            except ValueError:
                pass
    return found


def _declared_arguments(path):
    return {call.args[0].value for call in ast.walk(ast.parse(path.read_text()))
            if isinstance(call, ast.Call) and getattr(call.func, 'id', '') ==
            'DeclareLaunchArgument'}


def _robot_remaps():
    constants = _constants(ROBOT_LAUNCH)
    return list(constants['REMAPS']) + [('cmd_vel', constants['CMD_VEL_TOPIC'])]


def test_robot_launch_names_clearpath_topics_private_goals_and_layered_files():
    constants = _constants(ROBOT_LAUNCH)
    assert _declared_arguments(ROBOT_LAUNCH) == {'namespace', 'params_file', 'use_sim_time',
                                                 'autostart', 'cmd_vel_topic'}
    assert constants['PARAM_FILES'] == ('planner.yaml', 'husky_a200.yaml')
    assert all((REPO / 'config' / name).is_file() for name in constants['PARAM_FILES'])
    # Dotted keys only: a name nested in two loaded files loses later dotted overrides (rcl).
    a200 = yaml.safe_load((REPO / 'config' / 'husky_a200.yaml').read_text())
    assert not any(isinstance(v, dict) for v in a200['/**']['ros__parameters'].values())
    assert dict(_robot_remaps()) == {
        'odom': 'platform/odom/filtered', 'points': 'sensors/lidar3d_0/points',
        'imu': 'sensors/imu_0/data', '/tf': 'tf', '/tf_static': 'tf_static',
        'goal_pose': '~/goal_pose', 'plan': '~/plan', 'localization': 'odometry/global',
        'cmd_vel': 'cmd_vel_planner'}


def test_the_documented_ros2_run_line_is_the_robot_launch():
    text = (REPO / 'docs' / 'planner_node.md').read_text()
    line = re.search(r'ros2 run uneven_planner planner_node --ros-args[^`]*?\n\n', text)
    assert line is not None
    line = line.group(0).replace('\\\n', ' ')
    remaps = re.findall(r'-r (\S+):=(\S+)', line)
    assert ('__ns', NAMESPACE) in remaps
    assert sorted(r for r in remaps if r[0] != '__ns') == sorted(_robot_remaps())
    files = re.findall(r'--params-file \S*?/?([\w.]+\.yaml)', line)
    assert files[:2] == list(_constants(ROBOT_LAUNCH)['PARAM_FILES'])


def _write(path, parameters):
    """Write a parameter file with dotted keys, as husky_a200.yaml; return its path."""
    path.write_text(yaml.safe_dump({'/**': {'ros__parameters': parameters}}))
    return str(path)


def _robot_args(files, last=()):
    args = ['--ros-args', '-r', f'__ns:={NAMESPACE}']
    for source, target in _robot_remaps():
        args += ['-r', f'{source}:={target}']
    for path in files:
        args += ['--params-file', path]
    return args + list(last)


@pytest.fixture()
def node_factory(monkeypatch):
    """Build planner_nodes (configure's compile skipped) from command-line arguments."""
    import rclpy
    from uneven_planner.ros.planner_node import PlannerNode
    monkeypatch.setattr(PlannerNode, '_compile', lambda self, planner, attitude, settings: True)
    made = []

    def make(args):
        context = rclpy.Context()
        rclpy.init(args=['planner_node'] + args, context=context,
                   domain_id=int(os.environ.get('ROS_DOMAIN_ID') or free_domain()))
        node = PlannerNode(context=context)
        made.append((node, context))
        return node

    yield make
    for node, context in made:
        node.close()
        node.destroy_node()
        rclpy.shutdown(context=context)


def test_the_robot_bring_up_resolves_on_a_real_node(node_factory, tmp_path):
    config = REPO / 'config'
    mine = _write(tmp_path / 'mine.yaml', {'goal_tolerance': 0.5, 'vehicle.mass': 62.0})
    node = node_factory(_robot_args([str(config / 'planner.yaml'),
                                     str(config / 'husky_a200.yaml'), mine],
                                    last=['-p', 'tracking.omega_max:=0.8']))
    assert node.start(), node.failed
    inputs = {sub.topic_name for sub in node.subscriptions}
    outputs = {pub.topic_name for pub in node.publishers}
    ns = NAMESPACE
    assert {f'{ns}/platform/odom/filtered', f'{ns}/sensors/lidar3d_0/points',
            f'{ns}/sensors/imu_0/data', f'{ns}/planner_node/goal_pose'} <= inputs
    assert {f'{ns}/planner_node/plan', f'{ns}/cmd_vel_planner'} <= outputs
    assert not {f'{ns}/goal_pose', f'{ns}/plan', f'{ns}/cmd_vel'} & (inputs | outputs)
    values = node._values
    assert values['goal_tolerance'] == 0.5 and values['vehicle.mass'] == 62.0  # yours
    assert values['vehicle.wheel_radius'] == 0.1651 and values['twist_stamped']  # the A200's
    assert values['replan_period_s'] == 0.5  # planner.yaml's, not overridden
    assert values['tracking.omega_max'] == 0.8  # -p, last (nested in one file only)


def test_later_parameter_files_win(node_factory, tmp_path):
    first = _write(tmp_path / 'first.yaml', {'goal_tolerance': 0.4, 'tracking.v_max': 0.6})
    second = _write(tmp_path / 'second.yaml', {'goal_tolerance': 0.2})
    node = node_factory(['--ros-args', '--params-file', first, '--params-file', second])
    assert (node._values['goal_tolerance'], node._values['tracking.v_max']) == (0.2, 0.6)
    node = node_factory(['--ros-args', '--params-file', second, '--params-file', first])
    assert (node._values['goal_tolerance'], node._values['tracking.v_max']) == (0.4, 0.6)
