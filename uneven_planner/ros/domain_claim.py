"""ROS domains claimed machine-wide, so that two runs on one machine never share one.

``uneven-planner sim`` and the campaign's runs each put a simulator and a planner on a private
ROS_DOMAIN_ID, as ``soak`` and ``bench``'s start-up figures do a planner_node. Two runs on
one domain exchange odometry, clouds and commands: a planner then drives on the other run's
robot (seen: two campaigns started together on the default ``--domain-base`` timed out on
courses each reaches alone, and one crashed on the mixed ground-truth track). A claim is an
exclusive ``flock`` on one file per domain in the temporary directory, held while the run
lasts; the kernel drops it when the holder exits, however it ends, so a killed run leaves no
stale claim. Runs of other software on the same domains are not seen.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from pathlib import Path
import random
import tempfile
from typing import Iterator, Optional, Sequence

from uneven_planner.errors import UserError

DOMAINS = range(1, 201)  # drawn from when no domain is asked for


def _lock_path(domain: int) -> Path:
    return Path(tempfile.gettempdir()) / f'uneven_planner_ros_domain_{domain}.lock'


def _try_claim(domain: int) -> Optional[int]:
    """Return an open descriptor holding ``domain``'s lock, or None if another holds it."""
    fd = os.open(_lock_path(domain), os.O_RDWR | os.O_CREAT, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    os.ftruncate(fd, 0)
    os.write(fd, str(os.getpid()).encode())
    return fd


def _holder(domain: int) -> str:
    """The pid written by the domain's holder, for the error message."""
    try:
        return _lock_path(domain).read_text().strip() or 'unknown'
    except OSError:
        return 'unknown'


@contextlib.contextmanager
def claim_domain(domain: Optional[int] = None,
                 candidates: Sequence[int] = DOMAINS) -> Iterator[int]:
    """Hold a ROS domain no other run of this package on this machine holds; yield it.

    ``domain`` given: that one, or UserError naming its holder. None: a free one of
    ``candidates`` in random order, or UserError if every one is held.
    """
    if domain is not None:
        fd = _try_claim(domain)
        if fd is None:
            raise UserError(f'ROS domain {domain} is in use by another run on this machine '
                            f'(pid {_holder(domain)}): choose another (--domain-base)')
    else:
        order = random.sample(list(candidates), len(candidates))
        fd = None
        for domain in order:
            fd = _try_claim(domain)
            if fd is not None:
                break
        if fd is None:
            raise UserError(f'all {len(order)} ROS domains are in use by other runs on this '
                            f'machine')
    try:
        yield domain
    finally:
        os.close(fd)


def check_free(domains: Sequence[int]) -> None:
    """Raise UserError unless every one of ``domains`` is free now (claimed and let go)."""
    with contextlib.ExitStack() as stack:
        for domain in domains:
            stack.enter_context(claim_domain(domain))
