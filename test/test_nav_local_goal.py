"""Local goal choice: the goal inside the patch, else the point towards it, pulled back."""

import numpy as np
import pytest
from uneven_planner.nav.local_goal import choose_local_goal


def test_goal_inside_the_patch_is_final():
    xy, final = choose_local_goal((1.0, 1.0), (4.0, 5.0), patch_radius=7.0, margin=1.0)
    np.testing.assert_allclose(xy, [4.0, 5.0])
    assert final


def test_far_goal_is_replaced_by_the_point_at_radius_minus_margin():
    xy, final = choose_local_goal((1.0, 1.0), (1.0 + 30.0, 1.0 + 40.0), 7.0, 1.0)
    np.testing.assert_allclose(xy, [1.0 + 3.6, 1.0 + 4.8])
    assert not final


def test_goal_at_the_robot_is_final():
    xy, final = choose_local_goal((2.0, 3.0), (2.0, 3.0), 7.0, 1.0)
    np.testing.assert_allclose(xy, [2.0, 3.0])
    assert final


def test_pulled_back_along_the_ray_until_inside():
    def inside(p):
        return p[0] <= 2.5

    xy, final = choose_local_goal((0.0, 0.0), (20.0, 0.0), 7.0, 1.0, inside=inside)
    assert not final and xy[1] == 0.0 and 2.4 < xy[0] <= 2.5
    xy, final = choose_local_goal((0.0, 0.0), (4.0, 0.0), 7.0, 1.0, inside=inside)
    assert not final and 2.4 < xy[0] <= 2.5
    xy, final = choose_local_goal((0.0, 0.0), (2.0, 0.0), 7.0, 1.0, inside=inside)
    assert final and xy[0] == 2.0


def test_nothing_known_on_the_ray_holds_the_robot_position():
    xy, final = choose_local_goal((1.0, 2.0), (10.0, 2.0), 7.0, 1.0, inside=lambda p: False)
    np.testing.assert_allclose(xy, [1.0, 2.0])
    assert not final


@pytest.mark.parametrize('kwargs', [
    {'patch_radius': 1.0, 'margin': 1.0},
    {'patch_radius': 7.0, 'margin': -0.5},
    {'patch_radius': 7.0, 'margin': 1.0, 'step': 0.0},
    {'patch_radius': float('nan'), 'margin': 1.0},
])
def test_rejects_bad_parameters(kwargs):
    with pytest.raises(ValueError):
        choose_local_goal((0.0, 0.0), (5.0, 0.0), **kwargs)
    with pytest.raises(ValueError):
        choose_local_goal((0.0, np.nan), (5.0, 0.0), 7.0, 1.0)
