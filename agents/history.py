"""Deployable history features of the agent's measurements (issue 27), batched over lanes.

Computed from what the agent observes alone — its measured fields (``AgentSpec.observation``,
after the env's sensor noise and delay) and its own previous action — so a deployed policy
reproduces them on a real building: :class:`agents.interface.AgentInterface` appends them in
training (:class:`agents.sb3.vec_env.SB3VecEnv`) and in evaluation (:class:`agents.sb3.loading.AgentPolicy`)
alike, as it does the frame stack. Units: every measured element m is the env's scaled
measurement, its physical value (m, m/s, rad, kN, m/s²) divided by the field's fixed scale
(:data:`mr_isolation_env.plant.observation.FIELD_SCALES`; e.g. ``force`` in units of 1000 kN);
nothing is divided by a quantity of the record (no uncontrolled response, no record length).
One sample per control step (0.005 s); k counts the samples of the episode so far (k = 1 at
its first observation).

* ``history_lags`` = (ℓ₁, …): m(t − ℓ·0.005 s) for each lag ℓ ≥ 1 (control steps; with the
  frame itself, lags 0…24 are ``history_lags=range(1, 25)``); before the episode's start, its
  first sample (as the frame stack pads);
* ``history_stats`` ``"peak"``: the running peak max_{s ≤ t} |m(s)|; ``"rms"``: the running
  RMS √(Σ_{s ≤ t} m(s)² / k), over the episode so far;
* ``previous_action``: the agent action in force over the last control step (in [−1, 1], after
  ``action_smoothing``); 0 at an episode's first observation.

Layout of the features (appended after the frame stack): the lags in the given order (each
the agent's fields in order), then peak, then RMS (in the given order), then the previous action.
"""

from __future__ import annotations

import numpy as np

#: the running statistics ``history_stats`` may name
HISTORY_STATS = ("peak", "rms")
#: the longest lag accepted (control steps: 5 s)
MAX_LAG = 1000


def history_size(lags: tuple[int, ...], stats: tuple[str, ...], previous_action: bool,
                 n_meas: int, action_size: int) -> int:
    """Number of history features for ``n_meas`` measured elements."""
    return (len(lags) + len(stats)) * n_meas + (action_size if previous_action else 0)


class History:
    """The history features of ``n_meas`` measured elements over lanes (module docstring)."""

    def __init__(self, lags: tuple[int, ...], stats: tuple[str, ...], previous_action: bool,
                 n_meas: int, action_size: int) -> None:
        self.lags = tuple(int(x) for x in lags)
        self.stats = tuple(stats)
        self.previous_action = bool(previous_action)
        self.n_meas, self.action_size = int(n_meas), int(action_size)
        self.size = history_size(self.lags, self.stats, self.previous_action, n_meas, action_size)
        self._depth = max(self.lags, default=0) + 1
        self.reset(1)

    def reset(self, n_lanes: int) -> None:
        """Fresh episodes in ``n_lanes`` lanes."""
        n, L = self.n_meas, int(n_lanes)
        self._buf = np.zeros((L, self._depth, n))  # _buf[:, ℓ] = m(t − ℓ)
        self._count = np.zeros(L, dtype=np.int64)
        self._peak = np.zeros((L, n))
        self._sumsq = np.zeros((L, n))
        self._prev = np.zeros((L, self.action_size))

    def clear(self, lanes: np.ndarray) -> None:
        """New episodes in the lanes of the bool mask ``lanes``."""
        self._buf[lanes] = 0.0
        self._count[lanes] = 0
        self._peak[lanes] = 0.0
        self._sumsq[lanes] = 0.0
        self._prev[lanes] = 0.0

    def note_action(self, action: np.ndarray) -> None:
        """The agent action (L, action_size) applied over the coming control step."""
        if self.previous_action:
            self._prev = np.array(action, dtype=float).reshape(-1, self.action_size)

    def _advance(self, meas: np.ndarray, buf: np.ndarray, count: np.ndarray, peak: np.ndarray,
                 sumsq: np.ndarray) -> np.ndarray:
        m = np.asarray(meas, dtype=float)
        if self._depth > 1:
            buf[:, 1:] = buf[:, :-1]
        buf[:, 0] = m
        fresh = count == 0
        if np.any(fresh):  # before the episode's start: its first sample
            buf[fresh] = m[fresh, None, :]
        count += 1
        np.maximum(peak, np.abs(m), out=peak)
        sumsq += m * m
        parts = [buf[:, lag] for lag in self.lags]
        for s in self.stats:
            parts.append(peak.copy() if s == "peak" else np.sqrt(sumsq / count[:, None]))
        if self.previous_action:
            parts.append(self._prev)
        if not parts:
            return np.zeros((m.shape[0], 0), dtype=np.float32)
        return np.concatenate(parts, axis=1).astype(np.float32)

    def observe(self, meas: np.ndarray) -> np.ndarray:
        """The features (L, size) float32 after the measured sample ``meas`` (L, n_meas);
        advances the history (call once per control step, in order)."""
        L = meas.shape[0]
        if self._buf.shape[0] != L:
            self.reset(L)
        return self._advance(meas, self._buf, self._count, self._peak, self._sumsq)

    def peek(self, meas: np.ndarray) -> np.ndarray:
        """The features :meth:`observe` would give for ``meas``, without advancing (an
        episode's terminal observation)."""
        return self._advance(meas, self._buf.copy(), self._count.copy(), self._peak.copy(),
                             self._sumsq.copy())
