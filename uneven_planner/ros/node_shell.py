"""What the package's node shells share: the cloud intake and the process's ``main()`` runner.

:class:`CloudInbox` is the ``points`` subscription's side of planner_node and baseline_node:
it keeps the newest well-formed cloud for the node's map timer, which decodes it (a cloud a
timer has not taken yet is superseded, so a slow map update never builds a backlog).

:func:`run_node` is every node's ``main()``: ``--help`` and unknown arguments, ``rclpy.init``
with the process's own signal handling (SIGINT / SIGTERM set an event that ends the spin loop
between callbacks, so no callback is cut off half-way: rclpy's handler would invalidate the
context under a running one), the node's construction, the spin loop on the package's
executor (``ros.executor``), and the clean-up, whatever ended the loop.
"""

from __future__ import annotations

import signal
import sys
import threading
from typing import Any, Callable, Optional, Sequence

import rclpy
from rclpy.executors import Executor
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import PointCloud2
from uneven_planner.nav.cloud_codec import CloudError
from uneven_planner.ros.conversions import check_cloud
from uneven_planner.ros.executor import make_executor

SPIN_TIMEOUT_S = 0.1  # the spin loop sees a stop request at least this often


class CloudInbox:
    """The newest well-formed cloud, waiting for the map timer; counts what it receives.

    ``counts`` is the node's counter dict (keys ``clouds``, ``clouds_dropped``,
    ``clouds_superseded``), updated in place under the inbox's lock; ``warn(kind, message)``
    logs a malformed cloud (rate-limited by the node).
    """

    def __init__(self, counts: dict[str, int], warn: Callable[[str, str], None]) -> None:
        """Start empty."""
        self._counts = counts
        self._warn = warn
        self._lock = threading.Lock()
        self._msg: Optional[PointCloud2] = None

    def put(self, msg: PointCloud2, max_points: int) -> None:
        """Keep ``msg`` if its layout is well-formed (``check_cloud``), superseding the last.

        A malformed cloud is counted, logged and dropped here, so it cannot supersede a good
        one.
        """
        try:
            check_cloud(msg, max_points=max_points)
        except CloudError as error:
            with self._lock:
                self._counts['clouds'] += 1
                self._counts['clouds_dropped'] += 1
            self._warn(f'cloud_{error.kind}', f'dropped malformed cloud ({error.kind}): '
                       f'{error}')
            return
        with self._lock:
            self._counts['clouds'] += 1
            if self._msg is not None:
                self._counts['clouds_superseded'] += 1
            self._msg = msg

    def take(self) -> Optional[PointCloud2]:
        """Return the kept cloud (None if there is none) and empty the inbox."""
        with self._lock:
            msg, self._msg = self._msg, None
        return msg


def spin_until(executor: Executor, done: Callable[[], bool]) -> None:
    """Spin ``executor`` one callback at a time until ``done()``."""
    while not done():
        executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)


def _spin(node: Any, executor: Executor, stop: threading.Event) -> int:
    """Spin until a stop request (the default of :func:`run_node`'s ``spin``); exit code 0."""
    spin_until(executor, stop.is_set)
    return 0


def _destroy(node: Any) -> None:
    """Destroy the node (the default of :func:`run_node`'s ``close``)."""
    node.destroy_node()


def run_node(name: str, argv: Optional[Sequence[str]], usage: Callable[[], str],
             make_node: Callable[[threading.Event], Any],
             errors: type[Exception] | tuple[type[Exception], ...], *,
             spin: Callable[[Any, Executor, threading.Event], int] = _spin,
             close: Callable[[Any], None] = _destroy) -> int:
    """Run a node until SIGINT / SIGTERM; return the process's exit code.

    Args:
        name: the node's name, in messages (``NAME: error: ...``).
        argv: the arguments after the program (None: ``sys.argv[1:]``); everything before
            ``--ros-args`` is the node's own: ``-h`` / ``--help`` prints ``usage()`` (exit 0),
            anything else is an error (exit 2), as is an argument rclpy refuses.
        usage: the ``--help`` text.
        make_node: builds the node, given the stop event (set by SIGINT / SIGTERM).
        errors: what ``make_node`` or ``spin`` raise for a configuration the node cannot run
            with; its message is printed on one line (exit 1).
        spin: runs the node on the executor (it is added already) until the stop event or
            the node is done; returns the exit code. Default: spin until the stop event.
        close: the clean-up of a built node, whatever ended the loop. Default: destroy it.
    """
    args = sys.argv[1:] if argv is None else list(argv)
    own = args[:args.index('--ros-args')] if '--ros-args' in args else args
    if '-h' in own or '--help' in own:
        print(usage())
        return 0
    if own:
        print(f'{name}: error: unknown arguments {own} (see --help)', file=sys.stderr)
        return 2
    try:
        # Own signal handling: a stop request ends the loop between callbacks.
        rclpy.init(args=[name] + args, signal_handler_options=SignalHandlerOptions.NO)
    except RuntimeError as error:
        print(f'{name}: error: {str(error).split(", at ")[0]}', file=sys.stderr)
        return 2
    stop = threading.Event()
    previous = {signum: signal.signal(signum, lambda *_: stop.set())
                for signum in (signal.SIGINT, signal.SIGTERM)}
    node = None
    code = 0
    try:
        node = make_node(stop)
        executor = make_executor()
        executor.add_node(node)
        code = spin(node, executor, stop)
    except errors as error:
        print(f'{name}: error: {error}', file=sys.stderr)
        code = 1
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        if node is not None:
            close(node)
        rclpy.try_shutdown()
    return code
