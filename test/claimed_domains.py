"""ROS domains for tests, claimed machine-wide (``ros.domain_claim``) while the tests run.

A test that starts nodes takes its domain from ``free_domain``: one no other run of the
package holds (a campaign or ``sim`` beside the suite), kept until the test process exits.
"""

from contextlib import ExitStack
from typing import Sequence

from uneven_planner.ros.domain_claim import claim_domain, DOMAINS

_HELD = ExitStack()  # never closed: the claims end with the process


def free_domain(candidates: Sequence[int] = DOMAINS) -> int:
    """Claim a free domain of ``candidates`` for the rest of this process; return it."""
    return _HELD.enter_context(claim_domain(candidates=candidates))
