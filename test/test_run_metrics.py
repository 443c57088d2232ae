"""Metrics of an executed track: acceleration from velocities, force-angle margins."""

import numpy as np
from uneven_planner.nav.run_metrics import executed_tipover_deg, planar_acceleration


def test_acceleration_is_the_velocity_slope_inside_the_track():
    t = np.arange(0.0, 3.0, 0.02)
    acc = planar_acceleration(t, 0.5 * t, -0.2 * t)
    inner = (t > 0.3) & (t < 2.7)
    assert np.allclose(acc[inner, :2], [0.5, -0.2]) and np.all(acc[:, 2] == 0.0)


def test_times_going_back_give_finite_figures_not_an_index_error():
    # A restarted simulator's clock (or two runs' topics crossed): t jumps back and forth.
    t = np.concatenate([np.arange(0.0, 2.0, 0.02), [5.0], np.arange(0.5, 1.5, 0.02), [0.2]])
    speed = np.sin(t)
    acc = planar_acceleration(t, speed, speed)
    assert acc.shape == (len(t), 3) and np.all(np.isfinite(acc))
    track = np.column_stack([t, np.zeros((len(t), 6)), speed, speed])
    margins = executed_tipover_deg(track)
    assert margins.shape == (len(t), 4) and np.all(np.isfinite(margins))
