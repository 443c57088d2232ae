"""config/uneven_planner.rviz parses and shows only topics the two nodes really publish.

The nodes are built in this process (the planner configured with its JAX compile skipped)
and their own publishers and subscriptions are read, so a renamed topic fails here, not in a
user's RViz.
"""

from importlib.resources import files
import os
import re

from claimed_domains import free_domain
import pytest
import rclpy
import yaml

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RVIZ = os.path.join(REPO, 'config', 'uneven_planner.rviz')
MESSAGE = {  # RViz display or tool class -> the message type it subscribes to / publishes
    'rviz_default_plugins/PointCloud2': 'sensor_msgs/msg/PointCloud2',
    'rviz_default_plugins/MarkerArray': 'visualization_msgs/msg/MarkerArray',
    'rviz_default_plugins/Path': 'nav_msgs/msg/Path',
    'rviz_default_plugins/Odometry': 'nav_msgs/msg/Odometry',
    'rviz_default_plugins/SetGoal': 'geometry_msgs/msg/PoseStamped',
}


def _type_name(msg_type):
    return f'{msg_type.__module__.split(".")[0]}/msg/{msg_type.__name__}'


def _topics(entries):
    """(class, topic) of every display or tool that names a topic."""
    return [(entry['Class'], entry['Topic']['Value']) for entry in entries
            if isinstance(entry.get('Topic'), dict)]


@pytest.fixture(scope='module')
def rviz():
    with open(RVIZ) as stream:
        return yaml.safe_load(stream)


@pytest.fixture(scope='module')
def endpoints():
    """{topic: type} published by husky_sim_node and planner_node, and the planner's inputs."""
    from uneven_planner.ros.husky_sim_node import HuskySimNode
    from uneven_planner.ros.planner_node import PlannerNode, SUCCESS
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=free_domain())
    nodes = []
    patch = pytest.MonkeyPatch()
    patch.setattr(PlannerNode, '_compile', lambda self, planner, attitude, settings: True)
    try:
        nodes.append(HuskySimNode(context=context))
        nodes.append(PlannerNode(context=context))
        assert nodes[1].trigger_configure() == SUCCESS, nodes[1].failed  # makes its topics
        published = {pub.topic_name: _type_name(pub.msg_type)
                     for node in nodes for pub in node.publishers}
        planner_inputs = {sub.topic_name: _type_name(sub.msg_type)
                          for sub in nodes[1].subscriptions}
        yield published, planner_inputs
    finally:
        patch.undo()
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown(context=context)


def test_the_file_shows_cloud_patch_plan_odometry_and_a_goal_tool_in_odom(rviz):
    manager = rviz['Visualization Manager']
    assert manager['Global Options']['Fixed Frame'] == 'odom'
    shown = {topic for cls, topic in _topics(manager['Displays'])}
    assert {'/points_odom', '/planner_node/markers', '/plan', '/odom'} <= shown
    assert _topics(manager['Tools']) == [('rviz_default_plugins/SetGoal', '/goal_pose')]
    enabled = {d['Topic']['Value'] for d in manager['Displays']
               if isinstance(d.get('Topic'), dict) and d['Enabled']}
    assert '/points' not in enabled  # the sensor-frame cloud needs TF, which the sim lacks


def test_every_topic_is_one_a_node_publishes_with_that_type(rviz, endpoints):
    published, planner_inputs = endpoints
    manager = rviz['Visualization Manager']
    for cls, topic in _topics(manager['Displays']):
        assert topic in published, f'{topic} is published by neither node'
        assert published[topic] == MESSAGE[cls], topic
    for cls, topic in _topics(manager['Tools']):
        assert planner_inputs.get(topic) == MESSAGE[cls], f'planner_node does not take {topic}'


def test_qos_matches_the_publishers(rviz):
    """Sensor-data topics are best effort; the latched plan and markers transient local."""
    displays = {d['Topic']['Value']: d['Topic'] for d in
                rviz['Visualization Manager']['Displays'] if isinstance(d.get('Topic'), dict)}
    for topic in ('/points', '/points_odom'):
        assert displays[topic]['Reliability Policy'] == 'Best Effort'
    for topic in ('/plan', '/planner_node/markers'):
        assert displays[topic]['Durability Policy'] == 'Transient Local'


def test_installed_for_pip_and_colcon():
    assert files('uneven_planner').joinpath('config', 'uneven_planner.rviz').is_file()
    with open(os.path.join(REPO, 'setup.py')) as stream:
        setup = stream.read()
    assert re.search(r"'config/\*\.rviz'", setup)  # package_data (pip)
    assert re.search(r"glob\('config/\*\.rviz'\)", setup)  # data_files (colcon share/)
