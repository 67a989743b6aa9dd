"""The policy protocol shared by scripted baselines and learned agents (ARCHITECTURE.md).

A policy maps the observation the agents see (a float32 vector, or a batch (L, n) of
them) to 16 normalised commands in [0, 1] (or (L, 16)). It may be built from an env
with ``from_env(env)``, taking the env's :class:`~.model.ControlModel` and observation
layout — never the simulator's hidden state.
"""

from __future__ import annotations

from typing import Any, Callable, Mapping, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Policy(Protocol):
    """``reset()`` at the start of each episode; ``act(observation) -> commands``."""

    name: str

    def reset(self) -> None: ...

    def act(self, observation: np.ndarray) -> np.ndarray: ...


@runtime_checkable
class LaneKernel(Protocol):
    """A policy compiled over lanes (ARCHITECTURE.md "Compiled controllers beside their
    references"): the Policy protocol plus ``act_into(obs, out)``, which writes the
    commands of one control step of L lanes — ``obs`` (L, n) float32 or float64,
    C-contiguous, as the policy observes it — into ``out`` (L, 16) float64, in one
    compiled call. ``reset(n_lanes)`` and ``reset_lanes(mask)`` restart its state."""

    name: str

    def reset(self, n_lanes: int = 1) -> None: ...

    def reset_lanes(self, lanes: np.ndarray) -> None: ...

    def act(self, observation: np.ndarray) -> np.ndarray: ...

    def act_into(self, observation: np.ndarray, out: np.ndarray) -> None: ...


def lane_kernel(policy: Any) -> LaneKernel | None:
    """The compiled twin of ``policy`` through its optional hook ``lane_kernel()`` (a
    scripted controller's numba lanes), or None when it has none (a learned agent, a
    plain callable). The twin's state is its own: build it before the first step."""
    make = getattr(policy, "lane_kernel", None)
    kernel = make() if callable(make) else None
    return kernel if kernel is not None and callable(getattr(kernel, "act_into", None)) else None


def closed_loop_block(policy: Any) -> Callable | None:
    """The whole-record compiled loop of ``policy`` through its optional hook
    ``closed_loop_block()`` (a compiled twin whose controller and the plant run in one
    numba loop, ``baselines/closed_loop.py``), or None. The block is called as
    ``block(sim, G, lengths, lo, hi, k0, k1, run, bad_obs, bad_cmd)``: lanes lo ≤ l < hi of
    the :class:`~mr_isolation_env.sim.simulation.Simulator` ``sim`` (ground ``G``
    (n_max, L, 2), m/s², record ``lengths`` (L,) int64) through samples k0 ≤ k < k1, each
    sample folded into the running J and each step decided by the policy, exactly as the
    batch runner's Python loop does it with measurements passed through; ``run`` =
    (src, inv_scale, acc, norm, weights, dt, terms, reward) as ``observe_lanes`` takes
    them; ``bad_obs[l]``/``bad_cmd[l]`` (int64, −1) receive the first step with a
    non-finite sample / command. An optional last argument ``io`` = (noise, Z, dbuf,
    lbuf) carries the sensors' noise and delay and the actuators' latency (see
    ``baselines/closed_loop.py``; None: passed through)."""
    make = getattr(policy, "closed_loop_block", None)
    return make() if callable(make) else None


def join_env_config(base: Mapping[str, Any], extra: Mapping[str, Any] | None,
                    conflict: Callable[[str, Any, Any], Exception],
                    default_observation: tuple[str, ...] = ()) -> dict[str, Any]:
    """``base`` plus the env config keys a policy asks for (``extra``, e.g. a factory's
    ``env_config``): observation fields are joined (``base``'s first, or
    ``default_observation`` when it names none); any other key must agree, else
    ``conflict(key, base's value, extra's value)`` is raised."""
    cfg = dict(base)
    for k, v in dict(extra or {}).items():
        if k == "observation":
            have = list(cfg.get("observation", default_observation))
            cfg["observation"] = tuple(have + [f for f in v if f not in have])
        elif k in cfg and cfg[k] != v:
            raise conflict(k, cfg[k], v)
        else:
            cfg[k] = v
    return cfg
