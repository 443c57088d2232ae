"""ros.domain_claim: a ROS domain held by one process is refused to another, and let go."""

import subprocess
import sys
import textwrap

import pytest

from uneven_planner.errors import UserError
from uneven_planner.ros.domain_claim import check_free, claim_domain

HOLD = textwrap.dedent("""
    import sys, time
    from uneven_planner.ros.domain_claim import claim_domain
    with claim_domain(int(sys.argv[1])):
        print('held', flush=True)
        time.sleep(60)
""")


def _holder(domain: int) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, '-c', HOLD, str(domain)], stdout=subprocess.PIPE,
                            text=True)
    assert proc.stdout.readline().strip() == 'held'
    return proc


def test_a_domain_another_process_holds_is_refused_by_name_until_it_exits():
    proc = _holder(217)
    try:
        with pytest.raises(UserError, match=rf'ROS domain 217 is in use .*pid {proc.pid}'):
            with claim_domain(217):
                pass
        with pytest.raises(UserError, match='217'):
            check_free([216, 217])
        with claim_domain(None, candidates=[217, 218]) as drawn:
            assert drawn == 218  # the free one
    finally:
        proc.kill()
        proc.wait(timeout=10)
    with claim_domain(217) as domain:  # the kernel let go of the killed holder's lock
        assert domain == 217
    check_free([216, 217])


def test_every_candidate_held_is_an_error_and_a_released_claim_is_free_again():
    with claim_domain(219):
        with pytest.raises(UserError, match='all 1 ROS domains are in use'):
            with claim_domain(None, candidates=[219]):
                pass
    with claim_domain(None, candidates=[219]) as domain:
        assert domain == 219
