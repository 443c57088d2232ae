"""Pose predictor: z, roll and pitch of the rigid vehicle resting on the terrain model.

Given the terrain f and the planar pose (x, y, yaw), the predictor solves a small non-linear
least squares (NLS) problem for the height z of the ``base_link`` origin, roll beta and pitch
gamma (R = Rz(yaw) Ry(pitch) Rx(roll), REP-103), and returns the four contact points and the
least-squares residual, which says whether four-wheel contact is possible (paper's Remark 1).

Sign convention, from R = Rz Ry Rx and the body z axis R e_z = Rz (sin g cos b, -sin b,
cos g cos b): on a plane with unit normal n, written (n_f, n_l, n_z) in the yawed frame
(forward, left, up), the vehicle rests with roll = -asin(n_l) and pitch = atan2(n_f, n_z).
Ground rising to the vehicle's left (n_l < 0) gives a positive roll (left side up); ground
rising ahead (n_f < 0) gives a negative pitch (nose up).

Models (``model``, static):
    ``'paper'``: the paper's form: 15 unknowns (z, beta, gamma, x_ci, y_ci, z_ci), 16 equations
        (12 loop closure p_og + R [delta_i h, r_i w, -l] - p_oc,i, 4 terrain z_ci - f(x_ci,
        y_ci)), Gauss-Newton with the contact blocks eliminated in closed form (the exact
        15-unknown step, solved through a 3x3 Schur complement).
    ``'reduced'``: loop closure substituted: 3 unknowns, 4 residuals z_ci - f(x_ci, y_ci) at
        the body contact points p_og + R [delta_i h, r_i w, -l].
    ``'wheel'`` (default): each wheel is a disc of radius r in the body x-z plane around its
        hub; the residual is the disc's signed distance to the terrain's tangent plane at the
        contact point (found by one refinement from the point under the hub), so the disc
        touches the surface along its normal, not at a point under the hub.
    ``'wheel3'``: one-sided contact with the wheel geometry: the rigid vehicle rests on three
        wheels, in one of the two stances that rock about the diagonal the four-wheel fit
        leaves floating; the lower one, blended with the other over the band where both are
        statically stable, so the pose is continuous where the stance flips (``_one_sided``).
        ``residual`` still reports the four-wheel least-squares residual (to second order).

Files, one idea each (lower ones import none above them):
    ``elementwise``: the component-tuple algebra the solver's kernels are made of; ``rotation``.
    ``grid``: the terrain tabulated for speed (``terrain_grid``, ``TerrainGrid``, ``surface``).
    ``forms``: the NLS forms, the residuals of each model, and the vehicle geometry they use.
    ``solver``: ``Solver``, the solve as a small value (model, iterations, how it is
        differentiated), ``MODELS``; Gauss-Newton on the least-squares forms.
    ``implicit``: the implicit gradients of a least-squares solution and of a stance.
    ``one_sided``: ``'wheel3'``, the three-wheel stances and their blend.
    ``predict``: the entry points (``predict_pose``, ``predict_poses``, ``predict_attitude``)
        and their result, ``Pose``.

This package exports the names the rest of the project uses; the underscore names are the
package's own, shared between its files.
"""

from uneven_planner.core.pose.elementwise import rotation
from uneven_planner.core.pose.grid import (
    GRID_HALF_SIZE, GRID_RESOLUTION, surface, surface_height, Terrain, terrain_grid,
    TerrainGrid)
from uneven_planner.core.pose.predict import (
    Pose, predict_attitude, predict_pose, predict_poses)
from uneven_planner.core.pose.solver import DEFAULT_MODEL, MODELS

__all__ = [
    'DEFAULT_MODEL', 'GRID_HALF_SIZE', 'GRID_RESOLUTION', 'MODELS', 'Pose', 'predict_attitude',
    'predict_pose', 'predict_poses', 'rotation', 'surface', 'surface_height', 'Terrain',
    'terrain_grid', 'TerrainGrid',
]
