"""`ContactSchedule`: each foot's stance / swing at any time, from one clock and a gait.

Time `t` (s) is whatever clock the caller runs on (sim time in lockstep, wall time in real
time); the schedule holds no clock. The gait phase is anchored to the clock:
phase(t) = ((t - phase_origin_s) / period_s) mod 1, and foot i lifts off whenever the phase
passes `phase_offsets[i]`, swinging for `swing_s = (1 - duty_factor) * period_s`.

Start and stop ("stand -> trot -> stand"): the feet follow that pattern only between a start
and a stop. A lift-off happens iff its time lies in a walking interval [t_start, t_stop);
a swing that began inside it always runs to its touch-down, so no foot is left in swing
after a stop.

- `start(t_cmd)`: t_start is the first lift-off of the pattern (of any foot) at or after
  t_cmd + transition_s, a clean phase boundary: on a trot, phase 0 or 1/2, whichever comes
  first, and the pair lifting off there swings first; every other foot is down.
- `stop(t_cmd)`: t_stop = t_cmd + transition_s; no lift-off from then on, the feet in swing
  touch down at their scheduled touch-downs, the last one at most `swing_s` after t_stop.

The schedule before t_cmd + transition_s is never changed by a command; with transition_s
at least the MPC horizon, the MPC sees every lift-off of a start before it happens.

Horizon rule (`stage_stance`): a foot is in stance over an MPC stage [t_k, t_k+1) if it is
in stance for at least half of it (the time-weighted majority, ties to stance). The
timing error is at most half a stage and unbiased, whereas "stance over the whole stage"
shortens each stance by up to a stage at both ends, and on a trot whose double support is
shorter than a stage (duty factor near 1/2) it gives stages with no foot in contact at
all; ties go to stance because extra support is the safer error. The exact stance fraction
is `stage_stance_fraction`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from robot_stack.locomotion.gait_settings import GaitSettings, flight_phase

_TIE_TOLERANCE = 1e-9   # relative: a stance fraction this close below 1/2 is a tie (round-off)


@dataclass(frozen=True)
class ContactState:
    """The feet at one time (arrays in the order of `GaitSettings.feet`).

    stance          (n,) bool  foot on the ground
    phase           (n,)       fraction in [0, 1) of the current swing or stance that has
                               passed; 0 for a stance with no scheduled start or end (standing)
    next_liftoff_s  (n,) s     first lift-off strictly after t (inf: none scheduled)
    next_touchdown_s (n,) s    first touch-down strictly after t (the end of the current
                               swing for a foot in swing; inf: none scheduled)
    """

    stance: np.ndarray
    phase: np.ndarray
    next_liftoff_s: np.ndarray
    next_touchdown_s: np.ndarray


class ContactSchedule:
    """The contact schedule of one gait (see the module docstring for the rules)."""

    def __init__(self, gait: GaitSettings, *, phase_origin_s: float = 0.0) -> None:
        """`phase_origin_s` (s): the clock time of gait phase 0 (e.g. the run's start on a wall
        clock, which keeps the phase arithmetic away from large times). `gait` is expected to
        be checked (`read_gait_settings`); a gait with a flight phase is a ValueError here."""
        if not math.isfinite(phase_origin_s):
            raise ValueError(f"phase_origin_s must be finite, got {phase_origin_s}")
        self.gait = gait
        self.feet = gait.feet
        self.phase_origin_s = float(phase_origin_s)
        if gait.walks:
            if gait.period_s is None or gait.duty_factor is None or gait.phase_offsets is None \
                    or gait.transition_s is None or len(gait.phase_offsets) != len(gait.feet) \
                    or not 0.0 < gait.duty_factor < 1.0:
                raise ValueError(f"gait {gait.name!r} is incomplete: check it with read_gait_settings")
            if flight_phase(gait.phase_offsets, gait.duty_factor) is not None:
                raise ValueError(f"gait {gait.name!r} has a phase with no foot in stance")
            self._period = float(gait.period_s)
            self._offsets = tuple(float(o) for o in gait.phase_offsets)
            self._swing = gait.swing_s
            self._lead = float(gait.transition_s)
        self._intervals: list[list[float]] = []    # walking intervals [t_start, t_stop), sorted, disjoint
        self._last_command_s = -math.inf

    # -- commands ------------------------------------------------------------------
    @property
    def swing_s(self) -> float:
        """s, one swing's duration (0 for a stand)."""
        return self.gait.swing_s

    @property
    def stance_s(self) -> float:
        """s, one stance's duration while walking (inf for a stand)."""
        return self.gait.stance_s

    @property
    def intervals(self) -> list[tuple[float, float]]:
        """The walking intervals [t_start, t_stop) (s) the commands made so far."""
        return [(a, b) for a, b in self._intervals]

    def walking(self, t: float) -> bool:
        """True if t lies in a walking interval (lift-offs happen)."""
        return any(a <= t < b for a, b in self._intervals)

    def start(self, t_cmd: float) -> float:
        """Start walking on a command at t_cmd (s); returns the first lift-off time (s) of
        the walk, or inf for a stand. Already walking (or starting): nothing changes."""
        self._command(t_cmd)
        if not self.gait.walks:
            return math.inf
        if self._intervals and self._intervals[-1][1] == math.inf:
            return self._intervals[-1][0]
        earliest = t_cmd + self._lead
        if self._intervals:
            earliest = max(earliest, self._intervals[-1][1])     # after a pending stop
        t_start = min(self._first_liftoff_at_or_after(i, earliest) for i in range(len(self.feet)))
        self._intervals.append([t_start, math.inf])
        return t_start

    def stop(self, t_cmd: float) -> float:
        """Stop walking on a command at t_cmd (s); returns the time (s) from which every foot
        is down (the last touch-down; t_cmd if none is due). Not walking: nothing changes."""
        self._command(t_cmd)
        if self._intervals and self._intervals[-1][1] == math.inf:
            interval = self._intervals[-1]
            interval[1] = max(t_cmd + self._lead, interval[0])
            if interval[1] <= interval[0]:
                self._intervals.pop()                            # a start that never began
        return self.all_down_s(t_cmd)

    def all_down_s(self, t: float) -> float:
        """s, the time from which every foot stays down (inf while walking; t if no swing
        is due after t)."""
        if not self._intervals:
            return t
        if self._intervals[-1][1] == math.inf:
            return math.inf
        last = max(t, self._intervals[-1][0])
        for i in range(len(self.feet)):
            liftoff = self._last_included_at_or_before(i, self._intervals[-1][1], strict=True)
            if liftoff is not None:
                last = max(last, liftoff + self._swing)
        return last

    def _command(self, t_cmd: float) -> None:
        if not math.isfinite(t_cmd):
            raise ValueError(f"a command time must be finite, got {t_cmd}")
        if t_cmd < self._last_command_s:
            raise ValueError(f"commands must come in time order: {t_cmd} s after {self._last_command_s} s")
        self._last_command_s = t_cmd

    # -- queries -------------------------------------------------------------------
    def state(self, t: float) -> ContactState:
        """Every foot's stance / swing, phase and next events at time t (s)."""
        n = len(self.feet)
        stance = np.ones(n, dtype=bool)
        phase = np.zeros(n)
        next_liftoff = np.full(n, math.inf)
        next_touchdown = np.full(n, math.inf)
        if not self.gait.walks:
            return ContactState(stance, phase, next_liftoff, next_touchdown)
        for i in range(n):
            last = self._last_included_at_or_before(i, t)
            following = self._first_included_after(i, t)
            next_liftoff[i] = following if following is not None else math.inf
            if last is not None and t < last + self._swing:
                stance[i] = False
                phase[i] = (t - last) / self._swing
                next_touchdown[i] = last + self._swing
            else:
                next_touchdown[i] = next_liftoff[i] + self._swing
                if last is not None and following is not None:
                    touchdown = last + self._swing
                    phase[i] = (t - touchdown) / (following - touchdown)
        return ContactState(stance, np.clip(phase, 0.0, np.nextafter(1.0, 0.0)), next_liftoff, next_touchdown)

    def stance(self, t: float) -> np.ndarray:
        """(n,) bool, the feet in stance at time t (s)."""
        return self.state(t).stance

    def next_liftoff_s(self, t: float) -> np.ndarray:
        """(n,) s, each foot's first lift-off strictly after t (inf: none scheduled)."""
        return self.state(t).next_liftoff_s

    def next_touchdown_s(self, t: float) -> np.ndarray:
        """(n,) s, each foot's first touch-down strictly after t (inf: none scheduled)."""
        return self.state(t).next_touchdown_s

    def stage_stance_fraction(self, node_times: np.ndarray) -> np.ndarray:
        """(N, n) fraction of each stage [node_times[k], node_times[k+1]) that each foot
        spends in stance; `node_times` (N+1,) s: the MPC's shooting nodes, increasing."""
        nodes = np.asarray(node_times, dtype=float)
        if nodes.ndim != 1 or nodes.size < 2 or not np.all(np.isfinite(nodes)) or np.any(np.diff(nodes) <= 0):
            raise ValueError("node_times must be a finite, strictly increasing vector of at least 2 times")
        n = len(self.feet)
        out = np.ones((nodes.size - 1, n))
        if not self.gait.walks:
            return out
        a, b = nodes[:-1, None], nodes[1:, None]        # (N, 1) stage bounds
        for i in range(n):
            swings = np.asarray(self._swings_overlapping(i, nodes[0], nodes[-1]), dtype=float)
            if swings.size == 0:
                continue
            overlap = np.minimum(b, swings + self._swing) - np.maximum(a, swings)   # (N, n_swings) s
            out[:, i] = 1.0 - np.maximum(overlap, 0.0).sum(axis=1) / (b[:, 0] - a[:, 0])
        return out

    def stage_stance(self, node_times: np.ndarray) -> np.ndarray:
        """(N, n) bool, stance flag per MPC stage and foot by the majority rule (module
        docstring); `node_times` (N+1,) s as in `stage_stance_fraction`."""
        return self.stage_stance_fraction(node_times) >= 0.5 - _TIE_TOLERANCE

    # -- lift-off arithmetic ---------------------------------------------------------
    def _liftoff(self, i: int, k: int) -> float:
        """s, foot i's lift-off of cycle k of the unbounded pattern."""
        return self.phase_origin_s + (k + self._offsets[i]) * self._period

    def _cycle_at_or_before(self, i: int, t: float) -> int:
        """The largest cycle k with _liftoff(i, k) <= t."""
        k = math.floor((t - self.phase_origin_s) / self._period - self._offsets[i])
        while self._liftoff(i, k + 1) <= t:
            k += 1
        while self._liftoff(i, k) > t:
            k -= 1
        return k

    def _first_liftoff_at_or_after(self, i: int, t: float) -> float:
        k = self._cycle_at_or_before(i, t)
        return self._liftoff(i, k) if self._liftoff(i, k) >= t else self._liftoff(i, k + 1)

    def _first_included_after(self, i: int, t: float) -> float | None:
        """s, foot i's first lift-off strictly after t inside a walking interval, or None."""
        for a, b in self._intervals:
            if b <= t:
                continue
            k = max(self._cycle_at_or_before(i, t) + 1, self._cycle_at_or_before(i, a))
            if self._liftoff(i, k) < a:
                k += 1
            if self._liftoff(i, k) < b:
                return self._liftoff(i, k)
        return None

    def _last_included_at_or_before(self, i: int, t: float, strict: bool = False) -> float | None:
        """s, foot i's last lift-off at or before t (strictly before, if `strict`) inside a
        walking interval, or None."""
        for a, b in reversed(self._intervals):
            if a > t or (strict and a >= t):
                continue
            k = self._cycle_at_or_before(i, min(t, b))
            while self._liftoff(i, k) >= b or (strict and self._liftoff(i, k) >= t):
                k -= 1
            if self._liftoff(i, k) >= a:
                return self._liftoff(i, k)
        return None

    def _swings_overlapping(self, i: int, a: float, b: float) -> list[float]:
        """Lift-off times (s) of foot i's scheduled swings that overlap [a, b)."""
        out = []
        first = self._last_included_at_or_before(i, a)
        liftoff = first if first is not None else self._first_included_after(i, a)
        while liftoff is not None and liftoff < b:
            if liftoff + self._swing > a:
                out.append(liftoff)
            liftoff = self._first_included_after(i, liftoff)
        return out
