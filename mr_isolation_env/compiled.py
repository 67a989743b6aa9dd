"""Helpers for the numba-compiled kernels: serial and parallel builds of one source, and
when the parallel one is used.

**Thread count.** The parallel builds run on :func:`threads` threads:

* ``MR_ISOLATION_THREADS`` (environment, read on first use) — a whole number ≥ 1, or
  ``auto`` (the default);
* ``auto``: 1 in a subprocess worker (``multiprocessing.parent_process()`` is set, e.g.
  SB3's ``SubprocVecEnv``, a ``multiprocessing.Pool``), so N workers do not start N thread
  pools on the same cores; otherwise the cores this process may run on
  (``os.sched_getaffinity``), at most ``NUMBA_NUM_THREADS``;
* :func:`set_threads` overrides both from Python.

With one thread the parallel builds are never called (no thread pool is started).

**Serial or parallel, per call.** A loop that steps L lanes (the simulator, the vector env,
the evaluation's batch) asks its :class:`ParallelChooser` at every control step. The
rule:

1. serial if fewer than :data:`PARALLEL_MIN_LANES` lanes are active, or one thread;
2. otherwise the mode whose measured wall time per loop iteration is lower: the chooser
   times every iteration of the caller's loop (kernels, Python and policy included) in
   blocks — :data:`ParallelChooser.BLOCK` iterations serial, and at least 20 ms parallel
   (when a core is taken the parallel builds run at full speed but for stalls of whole
   scheduler slices, which only a longer block samples) — and compares the other mode in
   a probe block bracketed by two blocks of the current one. It starts parallel (serial
   if another chooser of the process went serial for a taken core in the last 10 s),
   leaves it on one probe where parallel is ≥ 5 % slower than serial (its time: the
   faster of the two blocks around the probe, so that one slow event — a lane's reset,
   a pause of the VM — does not count; where only their mean is slower, it probes again
   at once and leaves if that repeats), and takes it again only when it is ≥ 10 % faster
   in two probes in a row. Probes repeat with a doubling interval (256 to 8192 iterations)
   while the decision holds, and soon when a parallel block shows a core taken: its CPU
   use (``time.process_time`` over wall time, ≈ 2 with two busy threads) falls below
   half way to 1, or its time doubles. Iterations much longer than the rest and than
   0.25 s (a training update) are not counted. A probe already slower than 1.5× the
   current mode is cut short, and lost probes are spaced to cost ≤ 2 % of the wall time.

Per-step parallel regions (one fork/join per control step and kernel) are cheap on idle
cores but stall when a core is taken: every region waits for the thread the scheduler
parked behind the other process. The choice above falls back to the serial builds then,
and picks the parallel ones wherever they still win (large lane counts). Lanes are
independent, so results are bit for bit the same in either mode and for any thread count.

The threading layer and its wait policy are numba's and OpenMP's defaults (OpenMP where
installed, else workqueue; idle OpenMP threads spin briefly, then sleep). Measured on the
2-core development VM, a passive pool (``OMP_WAIT_POLICY=PASSIVE``: no spinning) holds up
better when a core is taken but costs a thread wake-up per region, which made the
parallel builds ~2× slower than spinning ones on idle cores (evaluation, N = 16) — the
chooser gives the contention case to the serial builds instead. Users may still set
``OMP_WAIT_POLICY`` / ``GOMP_SPINCOUNT`` themselves; the chooser measures whatever results.
"""

from __future__ import annotations

import os
import time
import types
import warnings
from collections.abc import Callable

#: lanes from which the parallel builds are used
PARALLEL_MIN_LANES = 8
#: the environment variable that sets the thread count of the parallel builds
THREADS_ENV = "MR_ISOLATION_THREADS"

_threads: int | None = None      # resolved thread count (None: not yet read)
_adaptive: bool = True           # False: always parallel when allowed (the pre-#11 rule)
_taken_at: float = float("-inf")  # perf_counter time a chooser last saw a core taken


def renamed(f: Callable, name: str) -> Callable:
    """A copy of ``f`` under another name, so numba caches its two builds separately."""
    g = types.FunctionType(f.__code__, f.__globals__, name, f.__defaults__, f.__closure__)
    g.__qualname__ = name
    g.__doc__ = f.__doc__
    return g


#: LLVM fast-math flags of the output kernels' dot products: reassociation and FMA
#: contraction let them vectorise (results change at the rounding level only). No
#: 'nnan'/'ninf': the kernels test for non-finite values. Only for functions that call
#: no other compiled function: numba would compile the callees with these flags too.
FASTMATH = {"reassoc", "contract"}


def in_subprocess_worker() -> bool:
    """True in a child started by :mod:`multiprocessing` (any start method)."""
    import multiprocessing

    return multiprocessing.parent_process() is not None


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


def _numba_max_threads() -> int:
    import numba

    return int(numba.config.NUMBA_NUM_THREADS)


def parse_threads(value: str | None) -> int | None:
    """The thread count ``MR_ISOLATION_THREADS`` asks for (None for unset/``auto``).

    Raises ``ValueError`` on anything but a whole number ≥ 1 or ``auto``."""
    if value is None or value.strip().lower() in ("", "auto"):
        return None
    try:
        n = int(value)
    except ValueError:
        n = 0
    if n < 1:
        raise ValueError(f"{THREADS_ENV} must be a whole number ≥ 1 or 'auto', got {value!r}")
    return n


def default_threads() -> int:
    """The thread count the ``auto`` rule gives here (see the module docstring)."""
    if in_subprocess_worker():
        return 1
    return max(1, min(available_cores(), _numba_max_threads()))


def _clip(n: int, source: str) -> int:
    top = _numba_max_threads()
    if n > top:
        warnings.warn(f"{source} asks for {n} threads; numba allows {top} (NUMBA_NUM_THREADS): "
                      f"using {top}", RuntimeWarning, stacklevel=3)
        return top
    return n


def threads() -> int:
    """Threads of the parallel builds (1: they are not used). Resolved once, on first use."""
    global _threads
    if _threads is None:
        n = parse_threads(os.environ.get(THREADS_ENV))
        _threads = default_threads() if n is None else _clip(n, THREADS_ENV)
    return _threads


def set_threads(n: int | None = None, *, adaptive: bool = True) -> None:
    """Set the thread count of the parallel builds (``None``: back to ``MR_ISOLATION_THREADS``
    / the ``auto`` rule). ``adaptive=False`` always takes the parallel builds where lanes
    allow (the fixed rule before issue #11; for benchmarks). Applies to every chooser from
    its next step."""
    global _threads, _adaptive
    if n is not None and (int(n) != n or n < 1):
        raise ValueError(f"threads must be a whole number ≥ 1, got {n}")
    _threads = None if n is None else _clip(int(n), "set_threads")
    _adaptive = bool(adaptive)


def is_adaptive() -> bool:
    """Whether new choosers time serial against parallel (see :func:`set_threads`)."""
    return _adaptive


def use_threads(n: int) -> None:
    """Make the calling thread's parallel regions run on ``n`` threads (numba's count is
    per calling thread)."""
    import numba

    if numba.get_num_threads() != n:
        numba.set_num_threads(n)


class ParallelChooser:
    """Per-iteration choice between the serial and the parallel builds for one loop.

    Call :meth:`tick` once per iteration of the loop (at the same point every time) with
    the number of active lanes; it returns whether this iteration runs parallel and
    keeps it in :attr:`parallel`. ``forced``: True/False to bypass the timing (tests,
    benchmarks). The rule is in the module docstring.

    The loop runs in its current mode in timed blocks; a probe is one block of the other
    mode between two blocks of the current one ("before", "probe", "after"), compared
    with their mean — for the parallel mode with the faster of the two, probing again at
    once where only the mean loses. Parallel → serial on one probe where parallel is
    :attr:`LEAVE` × slower (or on :attr:`CONFIRM` such doubtful probes in a row); serial → parallel needs :attr:`CONFIRM` probes in a row where
    parallel is :attr:`GAIN` × faster. A parallel block lasts at least
    :attr:`PARALLEL_BLOCK_S`: when a core is taken, the parallel builds run at full speed
    most of the time and stall for whole scheduler slices (measured on the 2-core VM,
    N = 16: median step 115 µs, as idle; 99th percentile 23 ms; mean 7× idle), so only
    a block that spans several slices measures them.
    """

    #: iterations of a serial block, and the fewest of a parallel one (the first of each
    #: block is not averaged: it straddles a switch and pays the threads' wake-up)
    BLOCK = 16
    #: a parallel block lasts at least this many seconds (see the class docstring)
    PARALLEL_BLOCK_S = 0.02
    #: iterations between probes: first, and the cap of the doubling
    FIRST_INTERVAL = 256
    MAX_INTERVAL = 8192
    #: the parallel mode is left only when its time exceeds LEAVE × the serial time ...
    LEAVE = 1.05
    #: ... and taken again only when its time is below GAIN × the serial time ...
    GAIN = 0.9
    #: ... in CONFIRM probes in a row
    CONFIRM = 2
    #: in the parallel mode, a block's CPU use over wall time, minus one, below UTIL_DROP ×
    #: that of the parallel mode so far means a core was taken: probe at once
    UTIL_DROP = 0.5
    #: ... as does a block slower than SLOWDOWN × the parallel mode's reference time
    SLOWDOWN = 2.0
    #: a probe is cut short once its time per iteration (over at least ABORT_MIN
    #: iterations) exceeds ABORT × the current mode's
    ABORT = 1.5
    ABORT_MIN = 4
    #: probes lost by a wide margin are spaced so that they cost at most this fraction
    #: of the wall time
    PROBE_BUDGET = 0.02
    #: iterations longer than OUTLIER × the current mode's time and than OUTLIER_S are
    #: not the loop's own (a training update, a pause) and are not counted
    OUTLIER = 50.0
    OUTLIER_S = 0.25
    #: a chooser created within this many seconds of another's going serial for a taken
    #: core (its parallel blocks' CPU use) starts serial
    MEMORY_S = 10.0

    def __init__(self, n_lanes: int, forced: bool | None = None) -> None:
        self.n_lanes = int(n_lanes)
        self.forced = forced
        #: mode of the current iteration
        self.parallel = False
        #: (iteration, mode chosen) after each decision, for diagnostics
        self.decisions: list[tuple[int, bool]] = []
        #: iterations at which a parallel block's slowdown or CPU use started a probe
        self.triggers: list[int] = []
        self._current = True          # the mode the loop runs outside probes
        self._phase = "before"        # before → probe → after → run → before …
        self._last: float | None = None
        self._cpu0: float | None = None   # process CPU time at the block's start
        self._wall0 = 0.0                 # perf_counter time at the block's start
        self._skipped = False             # an iteration of the block was not counted
        self._n = 0                   # iterations timed in this block
        self._sum = 0.0               # their time, the block's first excluded
        self._spent = 0.0             # their time, the block's first included
        self._ref = float("nan")      # per-iteration time of the current mode
        self._util = float("nan")     # CPU use / wall time of the parallel mode (high mark)
        self._before = float("nan")
        self._probe = float("nan")
        self._wins = 0
        self._doubts = 0              # probes in a row that parallel won only on its faster block
        self._countdown = 0
        self._not_before = 0.0        # perf_counter time before which no probe starts
        self._interval = self.FIRST_INTERVAL
        self._iterations = 0
        self._before_util = self._probe_util = float("nan")
        if time.perf_counter() - _taken_at < self.MEMORY_S:
            # another chooser of this process went serial for a taken core moments ago:
            # start serial, probe parallel after the first interval
            self._current, self._phase, self._countdown = False, "run", self.FIRST_INTERVAL

    @property
    def threads(self) -> int:
        """Threads of the parallel mode (the current :func:`threads`)."""
        return _threads if _threads is not None else threads()

    @property
    def adaptive(self) -> bool:
        """Whether the mode is timed and chosen (else parallel wherever allowed)."""
        return self.forced is None and _adaptive

    @property
    def allowed(self) -> bool:
        """Whether the parallel builds may be used at all (threads > 1, enough lanes)."""
        return self.threads > 1 and self.n_lanes >= PARALLEL_MIN_LANES and self.forced is not False

    def tick(self, n_active: int | None = None) -> bool:
        """Account the iteration that just ended and choose the mode of the next one."""
        self._iterations += 1
        n = self.n_lanes if n_active is None else n_active
        if not self.allowed or n < PARALLEL_MIN_LANES:
            self._last = None  # gated iterations are not timed
            self.parallel = False
            return False
        if not self.adaptive:
            return self._set(True)
        now = time.perf_counter()
        if self._last is None:
            self._cpu0 = None  # a block's CPU time is measured from its first timed tick
        else:
            self._record(now - self._last)
        self._last = now
        if self._cpu0 is None:
            self._cpu0, self._wall0, self._skipped = time.process_time(), now, False
        if self._block_done():
            self._end_block(now)
        mode = self._block_mode()
        return self._set(mode)

    # -- internals ------------------------------------------------------------
    def _set(self, mode: bool) -> bool:
        if mode and not self.parallel:
            use_threads(self.threads)
        self.parallel = mode
        return mode

    def _block_mode(self) -> bool:
        return (not self._current) if self._phase == "probe" else self._current

    def _record(self, dt: float) -> None:
        ref = self._before if self._phase == "probe" else self._ref
        if dt > self.OUTLIER_S and ref == ref and dt > self.OUTLIER * ref:
            self._skipped = True
            return  # not the loop's own time
        if self._n:
            self._sum += dt
        self._spent += dt
        self._n += 1

    def _block_done(self) -> bool:
        if self._aborted():
            return True
        if self._n < self.BLOCK:
            return False
        return not self._block_mode() or self._spent >= self.PARALLEL_BLOCK_S

    def _aborted(self) -> bool:
        return (self._phase == "probe" and self._before == self._before
                and self._spent > self.ABORT * self._before * max(self._n, self.ABORT_MIN))

    def _end_block(self, now: float) -> None:
        aborted = self._aborted()
        mean = self._sum / (self._n - 1) if self._n > 1 and not aborted else float("inf")
        spent, n = self._spent, self._n
        wall = now - self._wall0
        util = (float("nan") if self._skipped or self._cpu0 is None or wall <= 0
                else (time.process_time() - self._cpu0) / wall)
        self._n, self._sum, self._spent, self._cpu0 = 0, 0.0, 0.0, None
        if self._phase == "before":
            self._before, self._before_util = mean, util
            self._phase = "probe"
        elif self._phase == "probe":
            self._probe, self._probe_util = mean, util
            self._phase = "after"
            excess = spent - n * self._before  # what the probe cost over the current mode
            self._not_before = now + max(0.0, excess) / self.PROBE_BUDGET
        elif self._phase == "after":
            # the current mode's time: the mean of the two blocks around the probe; for
            # the parallel mode the faster of them, so that one event in one block (a
            # lane's reset, a pause of the VM) does not make it leave — where only their
            # mean loses, it probes again at once and leaves if that happens twice
            mid = 0.5 * (self._before + mean)
            if self._current:
                taken = self._taken(self._before_util) or self._taken(util)
                self._decide(min(self._before, mean), doubt=bool(mid > self.LEAVE * self._probe))
            else:
                taken = self._taken(self._probe_util)
                self._decide(mid)
            if taken and not self._current:   # serial because a core is taken: tell the
                global _taken_at               # choosers that start soon
                _taken_at = now
        else:  # run
            self._countdown -= n
            triggered = self._current and self._contended(mean, util)
            if triggered:
                self.triggers.append(self._iterations)
                self._interval = self.FIRST_INTERVAL   # a core was taken? probe (within
                self._countdown = 0                   # the budget), after a new block
            elif self._current:
                self._ref = 0.8 * self._ref + 0.2 * mean
                if util == util:
                    self._util = util if self._util != self._util else max(
                        util, 0.9 * self._util + 0.1 * util)
            if self._countdown <= 0 and now >= self._not_before:
                self._before, self._before_util = mean, util
                self._phase = "before" if triggered else "probe"

    def _taken(self, util: float) -> bool:
        """Whether a parallel block's CPU use says a core was taken (see UTIL_DROP; before
        any run block, against the thread count: all threads busy)."""
        top = self._util if self._util == self._util else float(self.threads)
        return bool(util == util and top > 1.2 and util - 1.0 < self.UTIL_DROP * (top - 1.0))

    def _contended(self, mean: float, util: float) -> bool:
        """Whether a parallel run block looks like a core was taken: its CPU use fell
        (threads parked behind another process) or its time rose well above the mode's."""
        if mean > self.SLOWDOWN * self._ref:
            return True
        return self._util == self._util and self._taken(util)

    def _decide(self, cur: float, doubt: bool = False) -> None:
        t_par, t_ser = (self._probe, cur) if not self._current else (cur, self._probe)
        # hysteresis: parallel is left when LEAVE slower, entered when GAIN faster
        # (CONFIRM times)
        par_wins = bool(t_par < (self.LEAVE if self._current else self.GAIN) * t_ser)
        doubted = self._current and par_wins and doubt
        self._doubts = self._doubts + 1 if doubted else 0
        if self._doubts >= self.CONFIRM:   # the parallel mode lost twice on its mean time
            par_wins, self._doubts = False, 0
        self._wins = self._wins + 1 if par_wins else 0
        new = par_wins and (self._current or self._wins >= self.CONFIRM)
        if new != self._current:
            self._interval = self.FIRST_INTERVAL
            self._ref = self._probe
        elif (par_wins and not self._current) or self._doubts:   # confirm at once
            self._interval = 0
            self._ref = cur
        else:
            self._interval = min(max(2 * self._interval, self.FIRST_INTERVAL), self.MAX_INTERVAL)
            self._ref = cur
        self._current = new
        self.decisions.append((self._iterations, new))
        self._phase = "run"
        self._countdown = self._interval
