"""How a receding-horizon planning cycle ends: a plan accepted or kept, a stop, a goal ended.

A cycle computes outside the lock and changes the planner's state (``nav.planner_state``)
only at its end, and only while its token (stop epoch, goal id) is current: a stop, cancel or
new goal since the cycle began is never undone by it. Each end records the replan latency
where one was measured, the cycle's verdict on its new plan (``nav.give_up``) and the report.
"""

from __future__ import annotations

from typing import Any, Optional

from uneven_planner.nav.cycle_report import CycleReport
from uneven_planner.nav.gates import Status
from uneven_planner.nav.planner_state import PlannerState
from uneven_planner.nav.reference import Reference


class CycleOutcomes(PlannerState):
    """The ends of a planning cycle, each under the lock and only with a current token."""

    def _current(self, token: tuple[int, int]) -> bool:
        """Tell whether no stop and no new goal came since the cycle took ``token`` (lock held)."""
        return token == (self._follower.epoch, self._goal.goal_id)

    def _accept(self, now: float, token: tuple[int, int], plan: Reference, result: Any,
                status: Status, base: dict, latency: float) -> CycleReport:
        """Install a checked plan as pending (it takes over at its start time)."""
        with self._lock:
            self._latencies.record(latency)
            if not self._current(token):  # stopped, or a newer goal came
                return self._report(CycleReport(now, self._follower.status, latency_s=latency,
                                                **base))
            self._follower.accept(plan, result, status, now)
            self._plan_for_old_goal = False
            self._note_verdict(now, None)
            return self._report(CycleReport(now, status, planned=True, latency_s=latency,
                                            **base))

    def _keep_or_fail(self, now: float, token: tuple[int, int], kept: Optional[Status],
                      reference: Optional[Reference], status: Status, base: dict,
                      latency: Optional[float]) -> CycleReport:
        """Keep following a plan that still passes on the newest fit, else stop."""
        if reference is not None and kept is None:
            with self._lock:
                if latency is not None:
                    self._latencies.record(latency)
                if not self._current(token):
                    return self._report(CycleReport(now, self._follower.status,
                                                    latency_s=latency or 0.0, **base))
                self._follower.checked_at = now
                self._note_verdict(now, status)
                return self._report(CycleReport(
                    now, Status('ok', f'kept the followed plan (new one: {status.reason}: '
                                f'{status.message})'), latency_s=latency or 0.0,
                    refused=status, **base))
        if kept is not None:
            status = Status(kept.reason, f'{kept.message}; new plan: {status.message}')
        return self._fail(now, token, status, base, latency)

    def _finish(self, now: float, token: tuple[int, int], status: Status,
                base: dict) -> CycleReport:
        """End the goal with a terminal status (unless a stop or a new goal came since)."""
        with self._lock:
            if self._current(token):
                self._give_up(status)
            return self._report(CycleReport(now, status, **base))

    def _fail(self, now: float, token: tuple[int, int], status: Status, base: dict,
              latency: Optional[float] = None) -> CycleReport:
        """Stop the robot for a planning failure and report it.

        A stop since the cycle began already set its own status, which stays.
        """
        with self._lock:
            if latency is not None:
                self._latencies.record(latency)
            if self._follower.epoch != token[0]:
                return self._report(CycleReport(now, self._follower.status,
                                                latency_s=latency or 0.0, **base))
            self._stop(status)
            self._note_verdict(now, status)
            return self._report(CycleReport(now, status, latency_s=latency or 0.0, **base))

    def _note_verdict(self, now: float, refusal: Optional[Status]) -> None:
        """Remember this cycle's verdict on a new plan: None accepted, else why not (lock held)."""
        self._verdicts.note(now, refusal, self.config.stuck_time_s)

    def _report(self, report: CycleReport) -> CycleReport:
        """Remember and return a report."""
        self.last_report = report
        return report
