"""The compiled twin of :class:`agents.search.structured.StructuredPolicy` (law S1, 12 or 14
features): the features of L lanes in one numba call
(:func:`baselines.kernels.structured_features`), the weighted sum and clipping in another
(:func:`baselines.kernels.structured_combine`). It has the reference's hooks for the
``modulate`` form (``feature_names``, ``require_features``, ``features``, ``combine``), so
forms, the search and the vector env run it in place of the NumPy class.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from baselines.kernels import M_SIZE, structured_combine, structured_features
from baselines.lanes import CompiledPolicy, lqg_constants, observer_constants
from mr_isolation_env.plant.inverse import THESIS_INVERSE


class StructuredLanes(CompiledPolicy):
    """``StructuredPolicy`` compiled (see module docstring); ``ref`` is the reference
    object, whose parameters, population and used features it reads."""

    def __init__(self, ref: Any) -> None:
        self.feature_names = ref.feature_names
        self.initial_lanes = ref.n_members
        self._constants(ref)
        super().__init__(ref)

    def _constants(self, ref: Any) -> None:
        self._used = np.array([bool(ref._used[f]) for f in ref.feature_names], dtype=np.bool_)
        self._obs_consts = observer_constants(ref._observer)
        self._lqg_consts = lqg_constants(ref._lqg)
        self._scalars = (float(ref._ds), float(ref._vs), float(ref._fs), float(ref._dt),
                         float(ref.elapsed_scale_s), float(ref.lqg_cap))
        inv = THESIS_INVERSE  # the reference's hierarchical_commands default
        self._inv = (float(ref.params["zeta_kn"]), float(inv.kx), float(inv.kxd_a), float(inv.kxd_b),
                     np.ascontiguousarray(inv.table, dtype=np.float64))

    @property
    def thetas(self) -> np.ndarray:
        return self.reference.thetas

    @property
    def n_members(self) -> int:
        return self.reference.n_members

    def require_features(self, names: Sequence[str]) -> None:
        """As the reference's: compute ``names`` every step (restarts the estimators)."""
        self.reference.require_features(names)
        self._constants(self.reference)
        self.reset(self.n_lanes)

    def reset(self, n_lanes: int = 1) -> None:
        M = self.reference.n_members
        if n_lanes % M:
            raise ValueError(f"{n_lanes} lanes do not split into {M} members")
        L = self.n_lanes = int(n_lanes)
        self._theta = np.ascontiguousarray(np.repeat(self.reference.thetas, L // M, axis=0))
        self._none = np.zeros((L, len(self.feature_names)))
        self._steps = np.zeros(L)
        self._peak = np.zeros((L, 16))
        self._xo = np.zeros((L, self._obs_consts[0].shape[0]))
        self._prev = np.zeros((L, 3))
        self._fresh = np.ones(L, dtype=np.bool_)
        self._xk = np.zeros((L, 54))
        self._m = np.zeros((L, M_SIZE))
        self._vabs = np.zeros((L, 3))
        self._hv = np.zeros((L, 16))
        self._hfd = np.zeros((L, 2))
        self.last_desired_force = np.zeros((L, 16))
        self._phi = np.zeros((L, len(self.feature_names), 16))

    def reset_lanes(self, lanes: np.ndarray) -> None:
        lanes = np.asarray(lanes, dtype=bool)
        if lanes.shape[0] == self.n_lanes:
            self._xo[lanes] = 0.0
            self._fresh[lanes] = True
            self._xk[lanes] = 0.0
            self._steps[lanes] = 0.0
            self._peak[lanes] = 0.0

    def features(self, obs: np.ndarray) -> np.ndarray:
        """The features (L, 14, 16) of the observation batch (in θ's order; the unused ones
        are not meaningful); advances the estimators. The array is reused every step."""
        o = obs if isinstance(obs, np.ndarray) and obs.ndim == 2 and obs.flags.c_contiguous \
            and obs.dtype in (np.float32, np.float64) else np.ascontiguousarray(np.atleast_2d(obs), dtype=np.float64)
        if o.shape[0] != self.n_lanes:
            self.reset(o.shape[0])
        ds, vs, fs, dt, el, cap = self._scalars
        PhiT, G0T, G1T, KbT, CbT = self._obs_consts
        C, LkT, KT, PhikT, GFT = self._lqg_consts
        zeta, kx, kxd_a, kxd_b, seg = self._inv
        structured_features(o, self._idx, self._scale, self._P, self._used, ds, vs, fs, dt, el, cap,
                            self._steps, self._peak, PhiT, G0T, G1T, KbT, CbT, self._xo, self._prev,
                            self._fresh, zeta, kx, kxd_a, kxd_b, seg, C, LkT, KT, PhikT, GFT, self._xk,
                            self._m, self._vabs, self._hv, self._hfd, self.last_desired_force,
                            self._phi)
        return self._phi

    def combine(self, phi: np.ndarray, weight_offsets: np.ndarray | None = None,
                out: np.ndarray | None = None) -> np.ndarray:
        """The commands (L, 16) of law (S1) from :meth:`features`, θ plus the per-lane
        ``weight_offsets`` (L, 14) (``None``: θ alone)."""
        out = np.empty((self.n_lanes, 16)) if out is None else out
        has = weight_offsets is not None
        off = np.ascontiguousarray(weight_offsets, dtype=np.float64) if has else self._none
        structured_combine(self._theta, off, has, self._used, phi, out)
        return out

    def act_into(self, obs: np.ndarray, out: np.ndarray) -> None:
        self.combine(self.features(obs), None, out)
