"""The command line: outputs as DESIGN.md specifies, and one-line errors for user mistakes."""

import json
import subprocess
import sys

import numpy as np
import pytest

from uneven_planner.cli import main
from uneven_planner.core.terrain_file import load_terrain


def run_cli(*args, timeout=300):
    return subprocess.run([sys.executable, '-m', 'uneven_planner', *args], capture_output=True,
                          text=True, timeout=timeout)


@pytest.fixture(scope='module')
def hills(tmp_path_factory):
    path = tmp_path_factory.mktemp('terrain') / 'hills.npz'
    assert main(['make-terrain', '--kind', 'hills', '--seed', '3', '--out', str(path)]) == 0
    return path


def test_make_terrain_writes_a_loadable_file(hills):
    grid = load_terrain(hills)
    assert grid.heights.ndim == 2 and grid.resolution == pytest.approx(0.1)


def test_predict_pose_keeps_input_order_and_keys(hills, tmp_path):
    poses = tmp_path / 'poses.csv'
    rows = [(1.0, -1.0, 0.3), (-2.0, 0.5, 2.0), (0.0, 2.0, -1.0)]
    poses.write_text('x,y,yaw\n' + '\n'.join(','.join(map(str, r)) for r in rows) + '\n')
    out = tmp_path / 'out.json'
    assert main(['predict-pose', '--terrain', str(hills), '--poses', str(poses),
                 '--out', str(out)]) == 0
    result = json.loads(out.read_text())
    assert [(p['x'], p['y'], p['yaw']) for p in result['poses']] == rows
    grid = load_terrain(hills)
    for p in result['poses']:
        assert set(p) == {'x', 'y', 'yaw', 'z', 'roll', 'pitch', 'residual'}
        # base_link stands about 0.145 m above the ground under it on gentle hills
        assert p['z'] - float(grid.height_at(p['x'], p['y'])) == pytest.approx(0.145, abs=0.03)
        assert abs(p['roll']) < 0.4 and abs(p['pitch']) < 0.4 and p['residual'] >= 0.0
    assert result['center'] == pytest.approx([-1.0 / 3.0, 0.5])


def _bad_terrain(tmp_path, kind):
    path = tmp_path / f'{kind}.npz'
    if kind == 'corrupt':
        path.write_bytes(b'not a zip file at all')
    elif kind == 'nan':
        np.savez(path, heights=np.full((10, 10), np.nan), resolution=0.1)
    elif kind == 'one_d':
        np.savez(path, heights=np.zeros(10), resolution=0.1)
    elif kind == 'resolution':
        np.savez(path, heights=np.zeros((10, 10)), resolution=0.0)
    elif kind == 'missing':
        return tmp_path / 'does_not_exist.npz'
    return path


@pytest.mark.parametrize('kind', ['missing', 'corrupt', 'nan', 'one_d', 'resolution'])
def test_bad_terrain_is_one_line_error(tmp_path, kind):
    poses = tmp_path / 'poses.csv'
    poses.write_text('x,y,yaw\n0,0,0\n')
    proc = run_cli('predict-pose', '--terrain', str(_bad_terrain(tmp_path, kind)), '--poses',
                   str(poses), '--out', str(tmp_path / 'o.json'))
    assert proc.returncode == 2
    assert proc.stderr.startswith('uneven-planner: error: ')
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert 'Traceback' not in proc.stderr


@pytest.mark.parametrize('case', ['missing_poses', 'off_terrain', 'bad_row', 'unknown_option',
                                  'bad_start'])
def test_user_errors_are_one_line(hills, tmp_path, case):
    poses = tmp_path / 'poses.csv'
    poses.write_text('x,y,yaw\n0,0,0\n')
    args = ['predict-pose', '--terrain', str(hills), '--poses', str(poses),
            '--out', str(tmp_path / 'o.json')]
    if case == 'missing_poses':
        args[4] = str(tmp_path / 'nope.csv')
    elif case == 'off_terrain':
        poses.write_text('x,y,yaw\n40,0,0\n')
    elif case == 'bad_row':
        poses.write_text('x,y,yaw\n0,zero,0\n')
    elif case == 'unknown_option':
        args.append('--bogus')
    elif case == 'bad_start':
        args = ['plan', '--terrain', str(hills), '--start', '1,2', '--goal', '3,0',
                '--out', str(tmp_path / 'o.json')]
    proc = run_cli(*args)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.startswith('uneven-planner: error: ')
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr


def test_goal_outside_the_patch_is_a_clear_error(hills, tmp_path):
    proc = run_cli('plan', '--terrain', str(hills), '--start', '0,0,0', '--goal', '6.5,0',
                   '--out', str(tmp_path / 'o.json'))
    assert proc.returncode == 2
    assert 'patch' in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_plan_json_and_plot(hills, tmp_path):
    out, png = tmp_path / 'plan.json', tmp_path / 'plan.png'
    proc = run_cli('plan', '--terrain', str(hills), '--start', '-2,-1,0', '--goal', '2,2',
                   '--out', str(out), '--plot', str(png))
    assert proc.returncode == 0, proc.stderr
    result = json.loads(out.read_text())
    for key in ('trajectory', 'min_tipover_angle_deg', 'solve_time_s', 'compile_time_s',
                'iterations', 'method'):
        assert key in result
    first, last = result['trajectory'][0], result['trajectory'][-1]
    assert np.hypot(first['x'] + 2.0, first['y'] + 1.0) < 0.01
    assert np.hypot(last['x'] - 2.0, last['y'] - 2.0) < 0.01
    assert len(first['tipover_deg']) == 4
    assert result['min_tipover_angle_deg'] == pytest.approx(
        min(min(r['tipover_deg']) for r in result['trajectory']))
    assert png.stat().st_size > 10_000


@pytest.mark.slow
def test_validate_pose_summary(hills, tmp_path):
    out = tmp_path / 'v.json'
    proc = run_cli('validate-pose', '--terrain', str(hills), '--samples', '3', '--out', str(out))
    assert proc.returncode == 0, proc.stderr
    result = json.loads(out.read_text())
    assert len(result['samples']) == 3
    for key in ('z_cm', 'roll_deg', 'pitch_deg'):
        assert set(result['summary'][key]) == {'median', 'p95', 'max'}
    # gentle hills: the default model is within a few millimetres and tenths of a degree
    assert result['summary']['z_cm']['max'] < 1.0
    assert result['summary']['roll_deg']['max'] < 1.0
    assert result['summary']['pitch_deg']['max'] < 1.0
