"""The launch file builds a description with both nodes (skipped where launch_ros is absent)."""

import importlib.util
import pathlib

import pytest

launch_ros_actions = pytest.importorskip('launch_ros.actions')
launch_utilities = pytest.importorskip('launch.utilities')
launch = pytest.importorskip('launch')

REPO = pathlib.Path(__file__).resolve().parents[1]


def _load_launch_file():
    spec = importlib.util.spec_from_file_location(
        'uneven_planner_launch', REPO / 'launch' / 'uneven_planner.launch.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_launch_description_builds(tmp_path, monkeypatch):
    # A minimal install prefix, so get_package_share_directory works without colcon.
    index = tmp_path / 'share' / 'ament_index' / 'resource_index' / 'packages'
    index.mkdir(parents=True)
    (index / 'uneven_planner').write_text('')
    (tmp_path / 'share' / 'uneven_planner' / 'config').mkdir(parents=True)
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))

    description = _load_launch_file().generate_launch_description()
    nodes = [e for e in description.entities if isinstance(e, launch_ros_actions.Node)]
    executables = sorted(node.node_executable for node in nodes)
    assert executables == ['husky_sim_node', 'husky_sim_node', 'planner_node']
    assert {node.node_package for node in nodes} == {'uneven_planner'}

    context = launch.LaunchContext()
    defaults = {arg.name: launch_utilities.perform_substitutions(context, arg.default_value)
                for arg in description.get_launch_arguments()}
    share = tmp_path / 'share' / 'uneven_planner' / 'config'
    assert defaults['sim_params'] == str(share / 'sim.yaml')
    assert defaults['planner_params'] == str(share / 'planner.yaml')
    assert defaults['terrain_file'] == ''
    assert defaults['use_sim_time'] == 'true'  # both nodes follow the sim's /clock
