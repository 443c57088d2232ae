"""The ``uneven-planner`` command: pose prediction, validation, planning, simulation, benchmarks.

Every error a user can cause ends in a one-line message on stderr and exit status 2; heavy
modules are imported inside the sub-commands so ``--help`` stays fast.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
from typing import Callable, Optional, Sequence

from uneven_planner.errors import UserError

EXIT_USER_ERROR = 2


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line (no usage dump) and raise UserError."""

    def error(self, message: str) -> None:
        raise UserError(f'{message} (see {self.prog} --help)')


def parse_xy(text: str) -> tuple[float, float]:
    """Parse 'X,Y' into two finite floats."""
    return tuple(_parse_floats(text, 2, 'X,Y'))  # type: ignore[return-value]


def parse_xyyaw(text: str) -> tuple[float, float, float]:
    """Parse 'X,Y,YAW' (metres, metres, radians) into three finite floats."""
    return tuple(_parse_floats(text, 3, 'X,Y,YAW'))  # type: ignore[return-value]


def _parse_floats(text: str, count: int, shape: str) -> list[float]:
    import math
    parts = text.split(',')
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected {shape}, got {text!r}') from None
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f'expected {shape} with finite numbers, got {text!r}')
    return values


def write_json(path: str, payload: dict) -> None:
    """Write a JSON result, creating the parent folder; a clear error if it cannot."""
    folder = os.path.dirname(os.path.abspath(path))
    try:
        os.makedirs(folder, exist_ok=True)
        with open(path, 'w', encoding='utf-8') as handle:
            json.dump(payload, handle, indent=2, allow_nan=False)
            handle.write('\n')
    except OSError as exc:
        raise UserError(f'cannot write {path}: {exc.strerror}') from None


def _cmd_make_terrain(args: argparse.Namespace) -> None:
    from uneven_planner.core.terrain_file import save_terrain
    from uneven_planner.sim.terrains import make_terrain, max_slope_deg
    try:
        grid = make_terrain(args.kind, seed=args.seed, size=args.size,
                            resolution=args.resolution)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    save_terrain(args.out, grid)
    if args.plot:
        from uneven_planner.experiments.terrain_figures import plot_terrain
        plot_terrain(grid, args.plot, f'{args.kind} (seed {args.seed})')
    ny, nx = grid.heights.shape
    print(f'wrote {args.out}: {args.kind} seed {args.seed}, {nx}x{ny} cells of '
          f'{grid.resolution:g} m, max slope {max_slope_deg(grid):.1f} deg')


def _cmd_predict_pose(args: argparse.Namespace) -> None:
    from uneven_planner.tools.pose_io import predict_pose_file
    result = predict_pose_file(args.terrain, args.poses, center=args.center, model=args.model)
    write_json(args.out, result)
    print(f'wrote {args.out}: {len(result["poses"])} poses')


def _models(chosen: list[str] | None) -> tuple[str, ...]:
    from uneven_planner.core.pose import DEFAULT_MODEL, MODELS
    if not chosen:
        return (DEFAULT_MODEL,)
    if 'all' in chosen:
        return (DEFAULT_MODEL,) + tuple(m for m in MODELS if m != DEFAULT_MODEL)
    return tuple(dict.fromkeys(chosen))


def _cmd_validate_pose(args: argparse.Namespace) -> None:
    from uneven_planner.core.terrain_file import load_terrain
    from uneven_planner.core.terrain_fit import DEFAULT_TERRAIN_MODEL
    from uneven_planner.experiments.pose_validation import plot_errors, validate_pose
    grid = load_terrain(args.terrain)
    terrain_models = tuple(dict.fromkeys(args.terrain_model or [DEFAULT_TERRAIN_MODEL]))
    sources = tuple(dict.fromkeys(args.fit_from or ['grid']))
    result = validate_pose(grid, samples=args.samples, seed=args.seed,
                           models=_models(args.model), terrain_models=terrain_models,
                           sources=sources)
    result['terrain'] = args.terrain
    write_json(args.out, result)
    if args.plot:
        plot_errors({args.terrain: result}, args.plot)
    print(f'wrote {args.out}: {args.samples} samples on {args.terrain}')
    for model, summary in result['models'].items():
        print('  ' + model.ljust(24) + '  '.join(
            f'{key} median {s["median"]:.3f} p95 {s["p95"]:.3f} max {s["max"]:.3f}'
            for key, s in summary.items()))


def _planner_config(args: argparse.Namespace):
    from dataclasses import replace

    from uneven_planner.core.planner import PlannerConfig
    config = PlannerConfig(method=args.method, use_stability=not args.no_stability)
    if args.batch is not None:
        if args.batch < 2:
            raise UserError(f'--batch must be at least 2, got {args.batch}')
        config = replace(config, batch=args.batch)
    if args.w_theta is not None:
        if not args.w_theta >= 0.0:
            raise UserError(f'--w-theta must be a non-negative number, got {args.w_theta}')
        config = replace(config, w_theta=args.w_theta)
    return replace(config, seed=args.seed)


def _cmd_plan(args: argparse.Namespace) -> None:
    from uneven_planner.core.planner import plan_result_to_json
    from uneven_planner.core.terrain_file import load_terrain
    from uneven_planner.experiments.planning import compiled_planner, plan_query, Query
    grid = load_terrain(args.terrain)
    start = args.start[:2]
    query = Query(start=start, goal=args.goal, center=args.center or start)
    config = _planner_config(args)
    planner = compiled_planner(config)
    result, terrain = plan_query(planner, grid, query)
    payload = plan_result_to_json(result)
    payload.update({'terrain': args.terrain, 'start': list(args.start), 'goal': list(args.goal),
                    'center': list(query.center), 'config': _jsonable(config)})
    write_json(args.out, payload)
    if args.plot:
        from uneven_planner.experiments.plots import plot_plan
        plot_plan(result, grid, args.plot, terrain=terrain, center=query.center)
    print(f'wrote {args.out}: {config.method}, min tip-over angle '
          f'{result.min_tipover_angle_deg:.1f} deg, {result.iterations} iterations, '
          f'solve {1e3 * result.solve_time_s:.0f} ms (compile {result.compile_time_s:.1f} s)')


def _jsonable(config) -> dict:
    from dataclasses import asdict
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(config).items()}


def _cmd_bench(args: argparse.Namespace) -> None:
    from uneven_planner.tools.bench import run_bench
    if args.repeats < 1:
        raise UserError(f'--repeats must be at least 1, got {args.repeats}')
    result = run_bench(repeats=args.repeats, plan_repeats=max(1, args.repeats // 4))
    write_json(args.out, result)
    for key, value in result.items():
        if isinstance(value, float) and key.endswith(('_ms', '_s', '_over_gd')):
            print(f'  {key:28s} {value:10.2f}')
    print(f'wrote {args.out}')


def _indices(text: Optional[str]) -> Optional[tuple[int, ...]]:
    """Parse a comma list of course indices (None: all)."""
    if text is None:
        return None
    try:
        return tuple(int(part) for part in text.split(',') if part.strip())
    except ValueError:
        raise UserError(f'--courses takes a comma list of course numbers, not {text!r}') \
            from None


def _cmd_experiment(args: argparse.Namespace) -> None:
    from uneven_planner.experiments.runner import run_experiment
    campaign = None
    if args.name == 'closed-loop':
        campaign = {'variants': tuple(v.strip() for v in args.variants.split(',') if v.strip()),
                    'sensing': args.sensing, 'jobs': args.jobs, 'timeout_s': args.timeout,
                    'domain_base': args.domain_base, 'localizer': args.localizer,
                    'kinds': args.kinds, 'only': _indices(args.courses),
                    'command': 'uneven-planner ' + shlex.join(sys.argv[1:])}
        if not args.timeout > 0:
            raise UserError('--timeout must be positive')
    summary = run_experiment(args.name, args.out, samples=args.samples, pairs=args.pairs,
                             seed=args.seed, campaign=campaign)
    print(summary)


def _cmd_soak(args: argparse.Namespace) -> None:
    from uneven_planner.tools.soak import run_soak
    if not (args.duration > 0 and args.points > 0 and args.rate > 0):
        raise UserError('--duration, --points and --rate must be positive')
    report = run_soak(args.duration, args.points, args.rate, log_path=args.log)
    if args.out:
        write_json(args.out, report)
    if not report.get('alive'):
        raise UserError(f'planner_node died during the soak (log: {report.get("log")})')


def _run_sim(terrain: str, start, goal, timeout: float, use_stability: bool, out: str,
             plot: str | None, bag: str | None, sim_overrides: dict | None = None,
             planner: str = 'planner', localizer: bool = False) -> dict:
    from uneven_planner.ros.sim_run import run_sim, SimRun
    out_dir = os.path.dirname(os.path.abspath(out))
    if bag and os.path.exists(bag):
        raise UserError(f'--bag {bag} already exists; rosbag2 writes a new folder')
    run = SimRun(terrain_file=terrain, start=tuple(start), goal=tuple(goal), timeout_s=timeout,
                 use_stability=use_stability, bag_dir=bag,
                 log_dir=os.path.join(out_dir, 'logs'), sim_overrides=sim_overrides or {},
                 planner=planner, localizer=localizer)
    report = run_sim(run)
    write_json(out, report)
    if plot:
        from uneven_planner.core.terrain_file import load_terrain
        from uneven_planner.experiments.plots import plot_sim_report
        from uneven_planner.sim.terrains import default_terrain_path
        plot_sim_report(report, load_terrain(terrain or default_terrain_path()), plot)
    lat = report['replan_latency_ms']
    p95 = 'n/a' if lat['p95'] is None else f'{lat["p95"]:.0f} ms'
    print(f'wrote {out}: {report["outcome"]}, final distance {report["final_distance_m"]:.2f} m '
          f'(true {report["true_final_distance_m"]:.2f} m) after {report["time_s"]:.1f} s, '
          f'min tip-over angle {report["min_tipover_angle_deg"]:.1f} deg, replan p95 {p95}, '
          f'cmd_vel {report["cmd_vel_rate_hz"]:.1f} Hz')
    return report


def _cmd_sim(args: argparse.Namespace) -> None:
    from uneven_planner.core.terrain_file import load_terrain
    load_terrain(args.terrain)  # a bad file is a one-line error before any process starts
    if args.planner == 'baseline' and args.no_stability:
        raise UserError('--no-stability is an option of the planner, not of the baseline')
    from uneven_planner.experiments.closed_loop import NOISE_OFF
    sim_overrides = dict(NOISE_OFF) if args.exact_sensing else {}
    if args.odom_3d:
        sim_overrides['odom_2d'] = False
    if args.no_imu:
        sim_overrides['publish_imu'] = False
    _run_sim(args.terrain, args.start, args.goal, args.timeout, not args.no_stability,
             args.out, args.plot, args.bag, sim_overrides, args.planner, args.localizer)


def _cmd_demo(args: argparse.Namespace) -> None:
    from uneven_planner.sim.terrains import HAZARD_GOAL, HAZARD_START
    out = os.path.join(args.out, 'report.json')
    _run_sim('', (HAZARD_START[0], HAZARD_START[1], 0.0), HAZARD_GOAL, args.timeout,
             not args.no_stability, out, os.path.join(args.out, 'report.png'), args.bag)


def _cache_option(parser: argparse.ArgumentParser) -> None:
    """``--jax-cache``: the one-shot commands keep their programs where planner_node does."""
    parser.add_argument('--jax-cache', default='', metavar='DIR',
                        help='traced and compiled programs, kept for the next call (default: '
                             '~/.cache/uneven_planner/jax, as planner_node; none: keep nothing)')


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every sub-command (also used to document the CLI)."""
    from uneven_planner.core.pose import DEFAULT_MODEL, MODELS
    from uneven_planner.core.terrain_fit import DEFAULT_TERRAIN_MODEL, TERRAIN_MODELS
    from uneven_planner.experiments.closed_loop import COURSE_SETS, VARIANTS
    from uneven_planner.sim.terrains import KINDS
    parser = _Parser(prog='uneven-planner',
                     description='Stable trajectories on uneven terrain for a Husky: pose '
                                 'prediction and validation, planning, closed-loop '
                                 'simulation, benchmarks.')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', parser_class=_Parser)
    sub.required = True

    p = sub.add_parser('make-terrain', help='write a generated terrain file (.npz)')
    p.add_argument('--kind', required=True, choices=KINDS)
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--size', type=float, default=30.0, help='side length in metres')
    p.add_argument('--resolution', type=float, default=0.1, help='metres per cell')
    p.add_argument('--out', required=True, metavar='FILE.npz')
    p.add_argument('--plot', default=None, metavar='FILE.png',
                   help='also write a picture (map, close-up, profile)')
    p.set_defaults(func=_cmd_make_terrain)

    p = sub.add_parser('predict-pose', help='predict z, roll, pitch for planar poses')
    p.add_argument('--terrain', required=True, metavar='FILE.npz')
    p.add_argument('--poses', required=True, metavar='FILE.csv', help='header x,y,yaw')
    p.add_argument('--center', type=parse_xy, default=None, metavar='X,Y',
                   help='patch centre (default: the mean of the queried x, y)')
    p.add_argument('--model', choices=MODELS, default=DEFAULT_MODEL)
    p.add_argument('--out', required=True, metavar='RESULT.json')
    _cache_option(p)
    p.set_defaults(func=_cmd_predict_pose)

    p = sub.add_parser('validate-pose', help='compare the pose predictor with the PyBullet Husky')
    p.add_argument('--terrain', required=True, metavar='FILE.npz')
    p.add_argument('--samples', type=int, default=50)
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--model', action='append', choices=MODELS + ('all',), default=None,
                   help='model(s) to compare (repeatable, or all; default: %s)' % DEFAULT_MODEL)
    p.add_argument('--terrain-model', action='append', choices=TERRAIN_MODELS, default=None,
                   help='terrain model(s) fitted (repeatable; default: %s, the planner; '
                        'fourier: the paper, N = 100)' % DEFAULT_TERRAIN_MODEL)
    p.add_argument('--fit-from', action='append', choices=('grid', 'scans', 'scan-cells'),
                   default=None,
                   help='fit the patch to the terrain grid (default), to the LiDAR scans the '
                        'robot takes driving up to each pose, or (a diagnostic) to the exact '
                        'heights of the map cells those scans observed (repeatable)')
    p.add_argument('--out', required=True, metavar='RESULT.json')
    p.add_argument('--plot', default=None, metavar='RESULT.png', help='error box plots')
    _cache_option(p)
    p.set_defaults(func=_cmd_validate_pose)

    p = sub.add_parser('plan', help='plan a stable trajectory on a terrain file')
    p.add_argument('--terrain', required=True, metavar='FILE.npz')
    p.add_argument('--start', required=True, type=parse_xyyaw, metavar='X,Y,YAW')
    p.add_argument('--goal', required=True, type=parse_xy, metavar='X,Y')
    p.add_argument('--center', type=parse_xy, default=None, metavar='X,Y',
                   help='patch centre (default: the start)')
    p.add_argument('--method', choices=('gd', 'cem'), default='gd')
    p.add_argument('--batch', type=int, default=None, help='CEM batch size (default 100)')
    p.add_argument('--no-stability', action='store_true', help='kinematic cost only')
    p.add_argument('--w-theta', type=float, default=None, help='paper: 0.2 or 0.05')
    p.add_argument('--seed', type=int, default=0, help='CEM seed')
    p.add_argument('--out', required=True, metavar='RESULT.json')
    p.add_argument('--plot', default=None, metavar='RESULT.png')
    _cache_option(p)
    p.set_defaults(func=_cmd_plan)

    p = sub.add_parser('bench', help='time the hot paths (medians after compilation, ms)')
    p.add_argument('--out', required=True, metavar='B.json')
    p.add_argument('--repeats', type=int, default=20)
    p.set_defaults(func=_cmd_bench)

    p = sub.add_parser('experiment', help="the paper's experiments: pose (Q1), stability (Q2), "
                                          'cem (Q3), closed-loop runs; pose-rough and '
                                          'plan-fidelity on the rough kinds; terrains '
                                          '(pictures); imu-attitude (roll/pitch from a raw '
                                          'IMU while driving); drops (pits, trenches, '
                                          'drop-offs driven at); clearance (belly clearance '
                                          "against PyBullet's chassis contact); tipover "
                                          '(the force-angle margin against PyBullet tipping '
                                          'the Husky); JSON and PNGs')
    p.add_argument('name', choices=('pose', 'stability', 'cem', 'closed-loop', 'terrains',
                                    'pose-rough', 'plan-fidelity', 'imu-attitude',
                                    'drops', 'clearance', 'tipover'))
    p.add_argument('--out', default='results/experiments', metavar='DIR')
    p.add_argument('--samples', type=int, default=50,
                   help='pose, pose-rough, clearance: settled poses per terrain')
    p.add_argument('--pairs', type=int, default=None,
                   help='stability/cem/plan-fidelity: pairs per terrain (4); closed-loop: '
                        'courses of 10-28 m (24); drops: hazards (21)')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--variants', default=','.join(VARIANTS),
                   help='closed-loop: comma list of %s (default all)' % ', '.join(VARIANTS))
    p.add_argument('--sensing', choices=('on', 'off', 'both'), default='both',
                   help="closed-loop: the sim's sensing noise; both (default): on for every "
                        'variant, plus planner once more without noise')
    p.add_argument('--jobs', type=int, default=1,
                   help='closed-loop: runs side by side, each in its own process (1)')
    p.add_argument('--timeout', type=float, default=120.0, metavar='S',
                   help='closed-loop: sim seconds a run may take after its goal (120)')
    p.add_argument('--domain-base', type=int, default=60,
                   help='closed-loop: ROS_DOMAIN_ID of job slot 0; slot k uses base + k (60)')
    p.add_argument('--localizer', action='store_true',
                   help="closed-loop: each course once more as planner/loc, with the sim's "
                        'localiser stand-in, the goal in map, reached judged in truth')
    p.add_argument('--kinds', choices=tuple(COURSE_SETS), default='default',
                   help='closed-loop: the course set: default (rough and smooth kinds, '
                        'seeded directions), steep (the steep kinds, across the hazard) or '
                        'steep_tuning (the steep courses on seed 0, for tuning)')
    p.add_argument('--courses', default=None, metavar='I,J',
                   help='closed-loop: run only these courses (their numbers in the names, '
                        'NN_kind_seed, below --pairs)')
    p.set_defaults(func=_cmd_experiment)

    p = sub.add_parser('soak', help='load planner_node with full-size clouds: memory growth, '
                                    'replan latency, cmd_vel rate')
    p.add_argument('--duration', type=float, default=60.0, help='soak seconds (60)')
    p.add_argument('--points', type=int, default=100_000, help='points per cloud')
    p.add_argument('--rate', type=float, default=10.0, help='clouds per second (10)')
    p.add_argument('--log', default=None, help="the node's log file (default: temp)")
    p.add_argument('--out', default=None, metavar='SOAK.json')
    p.set_defaults(func=_cmd_soak)

    p = sub.add_parser('sim', help='closed loop: sim and planner nodes over ROS 2 topics')
    p.add_argument('--terrain', required=True, metavar='FILE.npz')
    p.add_argument('--start', required=True, type=parse_xyyaw, metavar='X,Y,YAW')
    p.add_argument('--goal', required=True, type=parse_xy, metavar='X,Y')
    p.add_argument('--timeout', type=float, default=180.0, metavar='S',
                   help='sim seconds after the goal is sent (default 180)')
    p.add_argument('--no-stability', action='store_true', help='plan without the cost c_s')
    p.add_argument('--out', required=True, metavar='REPORT.json')
    p.add_argument('--plot', default=None, metavar='REPORT.png')
    p.add_argument('--bag', default=None, metavar='DIR', help='record the topics (mcap)')
    p.add_argument('--exact-sensing', action='store_true',
                   help='no LiDAR noise, no dropped returns, no odometry drift (config/sim.yaml '
                        'has them on, as on a robot)')
    p.add_argument('--odom-3d', action='store_true',
                   help='the sim publishes exact z, roll, pitch in odometry (default: 2-D '
                        'odometry, z, roll, pitch zero, as a stock Husky)')
    p.add_argument('--planner', choices=('planner', 'baseline'), default='planner',
                   help='the node that drives: planner_node (default) or baseline_node, the '
                        'costmap + A* + pure pursuit baseline (docs/baseline.md)')
    p.add_argument('--no-imu', action='store_true', help='the sim publishes no IMU')
    p.add_argument('--localizer', action='store_true',
                   help="the sim's localiser stand-in (true pose in map, 3 cm noise, 10 Hz) "
                        'feeds planner_node (use_localizer); the goal goes in map and '
                        '"reached" means within the tolerance in truth')
    p.set_defaults(func=_cmd_sim)

    p = sub.add_parser('demo', help='`sim` on the bundled default terrain (hazard between '
                                    'start and goal), headless')
    p.add_argument('--out', default='results/demo', metavar='DIR',
                   help='folder for report.json, report.png and logs (default results/demo)')
    p.add_argument('--timeout', type=float, default=180.0, metavar='S')
    p.add_argument('--no-stability', action='store_true')
    p.add_argument('--bag', default=None, metavar='DIR')
    p.set_defaults(func=_cmd_demo)
    return parser


USER_ERRORS: tuple[type[BaseException], ...] = (UserError,)
COORDINATE_OPTIONS = ('--start', '--goal', '--center')


def _join_negative_coordinates(argv: Sequence[str]) -> list[str]:
    """Let ``--start -2,1,0`` work: argparse would take ``-2,1,0`` for an option."""
    args = list(argv)
    out = []
    i = 0
    while i < len(args):
        value = args[i + 1] if i + 1 < len(args) else ''
        if args[i] in COORDINATE_OPTIONS and value[:1] == '-' and value[1:2] in '0123456789.':
            out.append(f'{args[i]}={args[i + 1]}')
            i += 2
        else:
            out.append(args[i])
            i += 1
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit status (0, or 2 for a user error)."""
    try:
        argv = sys.argv[1:] if argv is None else argv
        args = build_parser().parse_args(_join_negative_coordinates(argv))
        func: Callable[[argparse.Namespace], None] = args.func
        if hasattr(args, 'jax_cache'):
            from uneven_planner.core.program_cache import configure_caches
            configure_caches(args.jax_cache)
        func(args)
    except USER_ERRORS as exc:
        print(f'uneven-planner: error: {exc}', file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print('uneven-planner: interrupted', file=sys.stderr)
        return 130
    return 0


if __name__ == '__main__':
    sys.exit(main())
