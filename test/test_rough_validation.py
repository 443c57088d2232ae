"""Q1 from the robot's LiDAR scans on a rough kind, and the rough kinds on the command line."""

import numpy as np
import pytest

from uneven_planner.cli import main
from uneven_planner.core.terrain_file import load_terrain
from uneven_planner.experiments.pose_validation import validate_pose
from uneven_planner.sim.terrains import make_terrain


@pytest.mark.slow
def test_fit_from_scans_sees_less_than_the_grid_but_still_predicts():
    grid = make_terrain('bumpy', 4, size=18.0)
    result = validate_pose(grid, samples=1, seed=4, pipelines=[
        ('grid', 'residual', 'wheel3'), ('scans', 'residual', 'wheel3'),
        ('scan-cells', 'residual', 'wheel3')])
    assert result['summary_model'] == 'grid:residual/wheel3'
    assert set(result['models']) == {'grid:residual/wheel3', 'scans:residual/wheel3',
                                     'scan-cells:residual/wheel3'}
    for record in result['samples']:
        # 21 scans of 16 x 180 rays merged into 0.1 m cells: thousands of cells, not the
        # ~15k of the full patch (rings, occlusion and the blind zone around the sensor).
        assert 1000 < record['scan_points'] < 15000
        for predicted in record['predicted'].values():
            assert np.isfinite([predicted['z'], predicted['roll'], predicted['pitch']]).all()
    for label, summary in result['models'].items():
        assert summary['roll_deg']['max'] < 5.0 and summary['pitch_deg']['max'] < 5.0, label


def test_make_terrain_writes_a_rough_kind_and_its_picture(tmp_path):
    out, png = tmp_path / 'rocks.npz', tmp_path / 'rocks.png'
    assert main(['make-terrain', '--kind', 'rocks', '--seed', '2', '--size', '12',
                 '--out', str(out), '--plot', str(png)]) == 0
    assert load_terrain(out).shape == (121, 121)
    assert png.stat().st_size > 20_000
    assert main(['make-terrain', '--kind', 'ledges', '--size', '41', '--out', str(out)]) == 2
