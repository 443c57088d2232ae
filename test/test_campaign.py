"""The closed-loop campaign without the sim: courses, runs, resume, summary, progress.

The runner that drives the sim is injected, so these tests check the campaign's bookkeeping
(which runs, where the reports go, what is reused, what the summary and the report say) on
synthetic reports; the runs themselves are `sim` runs, tested in test_closed_loop.py.
"""

import io
import json
import math

import numpy as np
import pytest
from uneven_planner.core.terrain_file import save_terrain, TerrainGrid
from uneven_planner.errors import UserError
from uneven_planner.experiments import closed_loop as cl
from uneven_planner.ros.domain_claim import claim_domain
from uneven_planner.ros.sim_monitor import contact_spells
from uneven_planner.sim.terrains import make_terrain


def test_courses_cover_every_kind_with_several_seeds_and_stay_on_the_terrain():
    courses = [cl.course(i) for i in range(cl.DEFAULT_COURSES)]
    assert len(courses) >= 24
    assert {c.kind for c in courses} == set(cl.CAMPAIGN_KINDS)
    for kind in cl.CAMPAIGN_KINDS:
        assert len({c.seed for c in courses if c.kind == kind}) >= 2
    assert 0 not in {c.seed for c in courses}  # the tuning seed
    lengths = [c.straight_m for c in courses]
    assert min(lengths) >= 10.0 - 1e-9 and max(lengths) <= 30.0 + 1e-9
    assert any(length >= 25.0 for length in lengths)
    assert len({c.name for c in courses}) == len(courses)
    half = 0.5 * cl.TERRAIN_SIZE - 2.0
    for c in courses:
        assert all(abs(v) <= half for v in (*c.start[:2], *c.goal))
        assert math.isclose(c.start[2], math.atan2(c.goal[1] - c.start[1],
                                                   c.goal[0] - c.start[0]), abs_tol=1e-9)


def test_steep_courses_cross_the_hazard_along_the_way_and_end_on_the_moat_island():
    courses = [cl.course(i, 'steep') for i in range(cl.DEFAULT_COURSES)]
    assert {c.kind for c in courses} == set(cl.COURSE_SETS['steep'])
    for kind in cl.COURSE_SETS['steep']:
        assert len({c.seed for c in courses if c.kind == kind}) >= 2
    assert 0 not in {c.seed for c in courses}
    moved = []
    for c in courses:
        half = 0.5 * cl.course_length(c.index)
        terrain = cl.course_terrain(c.kind, c.seed)
        goal_yaw = 0.0  # the goal faces on along the way

        def fit(end, yaw, start):
            return cl.standable(terrain, end, yaw) and (not start
                                                        or cl.clear_ahead(terrain, end, yaw))

        # An end stays on the way unless the way's end is no place to stand (a boulder under
        # the wheels or just ahead of a start, an embankment's face); then it is the nearest
        # place that is.
        if c.kind != 'moat':
            assert fit(c.goal, goal_yaw, False)
            assert (c.goal == (half, 0.0)) == fit((half, 0.0), goal_yaw, False)
        assert fit(c.start[:2], c.start[2], True)
        nominal_yaw = math.atan2(c.goal[1], c.goal[0] + half)
        assert (c.start[:2] == (-half, 0.0)) == fit((-half, 0.0), nominal_yaw, True)
        assert math.dist(c.start[:2], (-half, 0.0)) <= cl.END_MAX_SHIFT_M
        if c.start[:2] != (-half, 0.0) or c.goal not in ((half, 0.0), (0.0, 0.0)):
            moved.append(c.name)
        assert c.goal == (0.0, 0.0) if c.kind == 'moat' else c.goal[0] > 0.0 > c.start[0]
        assert math.isclose(c.start[2], math.atan2(c.goal[1] - c.start[1],
                                                   c.goal[0] - c.start[0]), abs_tol=1e-9)
    # The starts the generators put on a hazard or facing one in the blind disc (measured
    # 2026-12-21: 24-27 deg of roll or pitch on a boulder, 33 deg of roll on an embankment's
    # face, a boulder 0.5-1.5 m ahead); every other end is on the way.
    assert moved == ['04_boulders_1', '10_boulders_2', '12_embankment_3', '16_boulders_3',
                     '18_embankment_4', '22_boulders_4'], moved
    jobs = cl.campaign_jobs(1, ('planner', 'no_cb'), 'on', kinds='steep')
    assert [j.key for j in jobs] == ['00_embankment_1__planner', '00_embankment_1__no_cb']
    assert cl.VARIANTS['no_cb'][2] == {'w_clearance': 0.0}
    with pytest.raises(UserError, match='unknown course set'):
        cl.campaign_jobs(1, ('planner',), 'on', kinds='cliffs')


def test_the_tuning_courses_are_the_steep_courses_on_the_seed_no_campaign_uses():
    tuning = [cl.course(i, 'steep_tuning') for i in range(6)]
    assert [c.kind for c in tuning] == list(cl.COURSE_SETS['steep'])
    assert {c.seed for c in tuning} == {0}
    campaign = [cl.course(i, 'steep') for i in range(6)]
    for t, c in zip(tuning, campaign):
        assert t.name == c.name[:-1] + '0'
        terrain = cl.course_terrain(t.kind, 0)
        assert cl.standable(terrain, t.start[:2], t.start[2])
        assert cl.clear_ahead(terrain, t.start[:2], t.start[2])
    jobs = cl.campaign_jobs(6, ('baseline',), 'on', kinds='steep_tuning')
    assert [job.key for job in jobs] == [f'{t.name}__baseline' for t in tuning]


def test_jobs_run_every_variant_and_planner_once_more_without_noise():
    jobs = cl.campaign_jobs(2, tuple(cl.VARIANTS), 'both')
    assert len(jobs) == 2 * (len(cl.VARIANTS) + 1)
    assert [j.key for j in jobs if not j.sensing] == ['00_bumpy_1__planner__nonoise',
                                                      '01_rocks_1__planner__nonoise']
    assert all(not j.sensing for j in cl.campaign_jobs(1, ('no_cs',), 'off'))
    with pytest.raises(UserError, match='unknown variant'):
        cl.campaign_jobs(1, ('planner', 'nav2'), 'on')
    with pytest.raises(UserError):
        cl.campaign_jobs(1, ('planner',), 'sometimes')


def test_courses_picks_a_subset_in_order():
    jobs = cl.campaign_jobs(24, ('planner', 'lane'), 'on', kinds='steep', only=(22, 4))
    assert [j.key for j in jobs] == ['04_boulders_1__planner', '04_boulders_1__lane',
                                     '22_boulders_4__planner', '22_boulders_4__lane']
    assert cl.VARIANTS['lane'][2] == {'start_lane_half_width': 0.45}
    for bad in ((24,), (-1,), ()):
        with pytest.raises(UserError, match='--courses'):
            cl.campaign_jobs(24, ('planner',), 'on', only=bad)


def test_localizer_adds_planner_with_the_stand_in_once_more_per_course():
    jobs = cl.campaign_jobs(1, ('planner', 'baseline'), 'on', localizer=True)
    assert [(j.key, j.label) for j in jobs] == [
        ('00_bumpy_1__planner', 'planner'), ('00_bumpy_1__baseline', 'baseline'),
        ('00_bumpy_1__planner__loc', 'planner/loc')]
    run = cl.sim_run_for(jobs[-1], 't.npz', 60.0, 'logs', 61)
    assert run.localizer and run.planner == 'planner' and run.sim_overrides == {'noise_seed': 0}
    assert not cl.sim_run_for(jobs[0], 't.npz', 60.0, 'logs', 61).localizer
    assert not any(j.localizer for j in cl.campaign_jobs(1, ('baseline',), 'on', True))


def test_variants_reach_the_nodes_as_parameters():
    job_on, job_off = cl.Job(cl.course(3), 'paper', True), cl.Job(cl.course(3), 'baseline', False)
    on = cl.sim_run_for(job_on, 't.npz', 60.0, 'logs', 61)
    assert on.planner == 'planner' and on.ros_domain_id == 61
    assert on.planner_overrides == {'terrain_model': 'fourier', 'num_frequencies': 100,
                                    'pose_model': 'paper'}
    assert on.sim_overrides == {'noise_seed': 3}
    off = cl.sim_run_for(job_off, 't.npz', 60.0, 'logs', 62)
    assert off.planner == 'baseline' and off.sim_overrides == cl.NOISE_OFF
    assert not cl.sim_run_for(cl.Job(cl.course(0), 'no_cs', True), 't', 1.0, 'l', 60) \
        .use_stability


def _row(course, kind, label, outcome, margin, latencies=(100.0,), struck=False):
    return {'key': f'{course}__{label}', 'course': course, 'kind': kind, 'seed': 1,
            'variant': label, 'label': label, 'sensing': 'on', 'outcome': outcome,
            'reached': outcome == 'reached', 'tipped': outcome == 'tipped', 'struck': struck,
            'min_tipover_angle_deg': margin, 'mean_speed_mps': 0.5, 'picture': 'p.png',
            'planner_message': 'no way' if outcome == 'unreachable' else '',
            'replan_latencies_ms': list(latencies)}


def test_summary_compares_variants_over_the_courses_all_of_them_completed():
    rows = [_row('00_bumpy_1', 'bumpy', 'planner', 'reached', 30.0, (100.0, 300.0)),
            _row('00_bumpy_1', 'bumpy', 'baseline', 'reached', 20.0, struck=True),
            _row('01_rocks_1', 'rocks', 'planner', 'reached', 40.0),
            _row('01_rocks_1', 'rocks', 'baseline', 'tipped', 0.0)]
    summary = cl.summarize(rows)
    assert summary['planner']['reached'] == 2 and summary['planner']['success_rate'] == 1.0
    assert summary['baseline']['tipped'] == 1 and summary['baseline']['success_rate'] == 0.5
    assert summary['baseline']['struck'] == 1 and summary['planner']['struck'] == 0
    assert summary['planner']['mean_min_tipover_deg'] == 35.0
    assert summary['planner']['mean_min_tipover_common_deg'] == 30.0  # bumpy only
    assert summary['baseline']['mean_min_tipover_common_deg'] == 20.0
    assert summary['planner']['replan_latency_ms']['max'] == 300.0  # pooled over its runs
    assert summary['baseline']['replan_latency_ms']['p50'] == 100.0
    kinds = cl.kind_table(rows)
    assert kinds['rocks']['baseline'] == {'runs': 1, 'reached': 0, 'tipped': 1, 'struck': 0,
                                          'mean_min_tipover_deg': 0.0}
    text = cl.markdown(rows, summary, kinds, 'uneven-planner experiment closed-loop')
    assert '| planner | 2 / 2 | 100 % | 0 | 0 |' in text
    assert '| baseline | 1 / 2 | 50 % | 1 | 1 |' in text
    assert '| rocks | 1 / 1, 40.0 | 0 / 1, 0.0 |' in text
    rows[0]['true_final_distance_m'], rows[2]['true_final_distance_m'] = 0.2, 0.4
    summary = cl.summarize(rows)
    assert summary['planner']['mean_true_final_distance_m'] == pytest.approx(0.3)
    assert summary['baseline']['mean_true_final_distance_m'] is None
    assert cl.markdown(rows, summary, kinds).count(' | 0.30 |') == 1
    assert '01_rocks_1 baseline: **tipped** [picture](p.png)' in text
    assert 'uneven-planner experiment closed-loop' in text


def test_contact_spells_begin_and_end_where_the_sim_said_clipped_to_the_run():
    changes = [(5.0, True), (1.0, True), (2.0, False), (4.0, False), (0.5, False),
               (7.0, True)]
    # Sorted by time: on at 1, off at 2 and 4 (the second a repeat), on at 5 and 7 (a repeat).
    assert contact_spells(changes, 0.0, 8.0) == [(1.0, 2.0), (5.0, 8.0)]
    assert contact_spells(changes, 1.5, 6.0) == [(1.5, 2.0), (5.0, 6.0)]
    assert contact_spells([], 0.0, 8.0) == []
    assert contact_spells([(3.0, True), (3.0, False)], 0.0, 8.0) == []


def test_strikes_are_drawn_where_contact_began_and_a_tip_where_the_run_ended():
    executed = {'t': [10.0, 10.5, 11.0, 11.5], 'x': [0.0, 1.0, 2.0, 3.0],
                'y': [0.0, 0.0, 1.0, 1.0]}
    report = {'executed': executed, 'outcome': 'tipped', 'chassis_strikes_s': [10.6, 11.4]}
    strikes, tip = cl.run_events(report)
    assert strikes.tolist() == [[1.0, 0.0], [3.0, 1.0]]
    assert tip.tolist() == [[3.0, 1.0]]
    older = {'executed': executed, 'outcome': 'reached'}  # written before the key existed
    strikes, tip = cl.run_events(older)
    assert strikes.shape == (0, 2) and tip.shape == (0, 2)


def test_progress_line_says_outcome_times_and_time_left():
    row = _row('06_hills_1', 'hills', 'baseline', 'reached', 30.0)
    row['time_s'] = 18.23
    assert cl.progress_line(7, 120, row, 41.2, 4800.0) == \
        '[7/120] 06_hills_1 baseline: reached 18.2 s sim, 41 s wall; ~1 h 20 min left'
    assert cl.progress_line(120, 120, row, 41.2, 0.0).endswith('41 s wall; done')
    assert cl.progress_line(3, 120, row, None, None).endswith('reached (reused)')


def _fake_report(job, out_dir, timeout_s, domain_id):
    (sx, sy, _), (gx, gy) = job.course.start, job.course.goal
    t = [0.0, 10.0, 20.0]
    return {'outcome': 'reached', 'reached': True, 'tipped': False, 'time_s': 20.0,
            'mean_speed_mps': 0.6, 'replans_per_s': 1.0, 'path_length_m': 12.0,
            'min_tipover_angle_deg': 30.0 + domain_id,
            'replan_latency_ms': {'p50': 90.0, 'p95': 120.0},
            'replan_latencies_ms': [90.0, 120.0], 'plans': [], 'start': list(job.course.start),
            'goal': list(job.course.goal), 'terrain': 'x',
            'executed': {'t': t, 'x': [sx, 0.5 * (sx + gx), gx], 'y': [sy, 0.5 * (sy + gy), gy],
                         'tipover_min_deg': [40.0, 35.0, 38.0]}}


def test_a_report_already_there_is_reused_and_only_the_rest_is_run(tmp_path):
    first = cl.Job(cl.course(0), 'planner', True)
    (tmp_path / 'runs').mkdir()
    (tmp_path / 'terrains').mkdir()  # a terrain already there is reused too (saves ~10 s)
    save_terrain(tmp_path / 'terrains' / 'bumpy_1.npz',
                 TerrainGrid.centered(np.zeros((161, 161)), 0.1))
    reused = _fake_report(first, '', 0.0, 0)
    reused['outcome'], reused['reached'] = 'stuck', False
    (tmp_path / 'runs' / (first.key + '.json')).write_text(json.dumps(reused))
    ran = []

    def runner(job, out_dir, timeout_s, domain_id):
        ran.append((job.key, domain_id))
        return _fake_report(job, out_dir, timeout_s, domain_id)

    stream = io.StringIO()
    payload = cl.run_campaign(str(tmp_path), courses=1, variants=('planner', 'baseline'),
                              sensing='on', runner=runner, stream=stream, domain_base=70,
                              command='uneven-planner experiment closed-loop --pairs 1')
    assert ran == [('00_bumpy_1__baseline', 70)]
    lines = stream.getvalue().splitlines()
    assert lines[0] == '[1/2] 00_bumpy_1 planner: stuck (reused)'
    assert lines[1].startswith('[2/2] 00_bumpy_1 baseline: reached 20.0 s sim, ')
    assert [r['outcome'] for r in payload['rows']] == ['stuck', 'reached']
    assert payload['summary']['baseline']['mean_min_tipover_deg'] == 100.0
    saved = json.loads((tmp_path / 'closed_loop.json').read_text())
    assert saved['summary'] == payload['summary']
    for name in ('runs/00_bumpy_1__baseline.json', 'runs/00_bumpy_1__baseline.png',
                 'closed_loop.md', 'margins.png', 'kind_bumpy.png'):
        assert (tmp_path / name).stat().st_size > 0, name
    again = io.StringIO()
    cl.run_campaign(str(tmp_path), courses=1, variants=('planner', 'baseline'), sensing='on',
                    runner=runner, stream=again)
    assert len(ran) == 1 and again.getvalue().count('(reused)') == 2


def test_a_campaign_on_domains_another_run_holds_stops_before_any_run(tmp_path):
    ran = []
    # Above the domains tests draw from (free_domain): one drew 71 in 8be0c44's clean clone.
    with claim_domain(221):  # another campaign's slot 1 (jobs 2 from 220)
        with pytest.raises(UserError, match='ROS domain 221 is in use'):
            cl.run_campaign(str(tmp_path), courses=1, variants=('planner',), sensing='on',
                            jobs=2, domain_base=220, stream=io.StringIO(),
                            runner=lambda *args: ran.append(args))
    assert ran == [] and not (tmp_path / 'runs').exists()


@pytest.mark.slow
def test_one_short_baseline_course_in_the_sim_writes_its_report_and_picture(tmp_path):
    # The real runner, the baseline node (the planner's JAX warm-up alone takes > 60 s):
    # 6 m on gentle hills, the noise off, on a ROS domain of the campaign's range. The
    # baseline does not always get there: with allow_unknown false it may not cross its
    # LiDAR's ~2 m blind disc (docs/baseline.md; 1 run in 3 here), so the test asks for a
    # named outcome, and for the goal only when it says 'reached'.
    short = cl.Course(99, 'hills', 1, (-3.0, 0.0, 0.0), (3.0, 0.0))
    job = cl.Job(short, 'baseline', False)
    (tmp_path / 'runs').mkdir()
    (tmp_path / 'terrains').mkdir()
    save_terrain(tmp_path / 'terrains' / 'hills_1.npz', make_terrain('hills', 1, size=16.0))
    row, wall_s = cl.execute(job, str(tmp_path), 60.0, cl.DOMAIN_BASE + 19)
    assert row['outcome'] in ('reached', 'unreachable', 'stuck'), row['planner_message']
    if row['outcome'] == 'reached':
        assert row['final_distance_m'] <= 0.5
    assert not row['tipped'] and row['min_tipover_angle_deg'] > 10.0
    assert row['replan_latency_p50_ms'] is not None and row['sensing'] == 'off' and wall_s > 0
    saved = json.loads((tmp_path / 'runs' / (job.key + '.json')).read_text())
    assert saved['straight_m'] == 6.0 and saved['outcome'] == row['outcome']
    assert saved['final_distance_m'] == row['final_distance_m']
    assert (tmp_path / 'runs' / (job.key + '.png')).stat().st_size > 10_000


@pytest.mark.parametrize('slope_deg, bump_m, expected', [
    (0.0, 0.0, True), (14.0, 0.0, True), (16.0, 0.0, False), (5.0, 0.05, True),
    (5.0, 0.15, False)])
def test_a_course_end_is_standable_up_to_its_slope_and_bumps_below_the_belly(
        slope_deg, bump_m, expected):
    coords = np.arange(-40, 41) * 0.1
    gx, gy = np.meshgrid(coords, coords)
    bump = bump_m * np.exp(-(gx ** 2 + gy ** 2) / (2 * 0.2 ** 2))
    tilted = np.tan(np.radians(slope_deg)) * (0.6 * gx + 0.8 * gy)
    assert cl.standable(TerrainGrid.centered(tilted + bump, 0.1), (0.0, 0.0), 0.3) == expected


@pytest.mark.parametrize('bump_m, expected', [(0.0, True), (0.05, True), (0.15, False)])
def test_a_start_faces_a_way_out_with_no_bump_the_belly_would_meet(bump_m, expected):
    coords = np.arange(-40, 41) * 0.1
    gx, gy = np.meshgrid(coords, coords)
    curved = 0.15 * gy ** 2 + 0.05 * gx  # a curved face beside the way is no bump
    bump = bump_m * np.exp(-((gx - 1.5) ** 2 + gy ** 2) / (2 * 0.25 ** 2))
    assert cl.clear_ahead(TerrainGrid.centered(curved + bump, 0.1), (0.0, 0.0), 0.0) == expected
