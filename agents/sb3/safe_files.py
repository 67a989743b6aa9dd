"""Pickle-free run files: the normaliser as ``.npz``, SB3 model zips read without unpickling.

Loading a run folder runs no code from it (docs/trust.md):

* **Normaliser** (``vecnormalize.npz`` beside ``model.zip``, ``best_vecnormalize.npz``
  beside ``best_model.zip``): VecNormalize's statistics as plain arrays — ``obs_mean``,
  ``obs_var``, ``obs_count``, ``ret_mean``, ``ret_var``, ``ret_count``, and the scalars
  ``clip_obs``, ``clip_reward``, ``epsilon``, ``gamma``, ``norm_obs``, ``norm_reward`` —
  read with ``np.load(allow_pickle=False)`` into a real (env-less, frozen) VecNormalize,
  so SB3's own arithmetic normalises the observations.
* **Model zip**: SB3 stores some entries of its ``data`` JSON cloudpickled
  (``":serialized:"``: the policy class, the spaces, schedules, rollout state). Every such
  entry is replaced through SB3's ``custom_objects`` before SB3 reads the file: the policy
  class from the algorithm's aliases (``hyperparams.policy`` of ``agent.json``), the spaces
  from their plain-JSON shape (the agent's action box [−1, 1]¹⁶), schedules by constants,
  ``train_freq`` from ``agent.json``,
  ``policy_kwargs`` from ``agent.json`` (:func:`agents.sb3.zoo.kwargs_expression`), anything
  else by ``None`` (training-time state). The weights are read by SB3 ≥ 2.8 with
  ``torch.load(weights_only=True)``.

Every defect of a file is a ``ValueError`` naming the file and the key.
"""

from __future__ import annotations

import io
import json
import math
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from mr_isolation_env.atomic import write_atomic_with

#: the npz keys (arrays, then scalars) of a saved normaliser
NORM_ARRAYS = ("obs_mean", "obs_var", "ret_mean", "ret_var")
NORM_SCALARS = ("obs_count", "ret_count", "clip_obs", "clip_reward", "epsilon", "gamma",
                "norm_obs", "norm_reward")
NORM_FORMAT = 1
#: SB3 first reading .pth files with torch.load(weights_only=True) (2.3.x–2.7.x do not)
MIN_SB3 = (2, 8)


#: the environment variable that opts in to unpickling (docs/trust.md)
ALLOW_PICKLE_ENV = "MR_ISOLATION_ALLOW_PICKLE"


def pickle_allowed(allow_pickle: bool | None) -> bool:
    """``allow_pickle`` if given, else whether ``MR_ISOLATION_ALLOW_PICKLE=1`` is set."""
    import os

    return os.environ.get(ALLOW_PICKLE_ENV, "") == "1" if allow_pickle is None else bool(allow_pickle)


def load_pickled_normalizer(path: Path, what: str = "an old run's normaliser") -> Any:
    """An opted-in pickled VecNormalize (frozen: ``training`` off), with a warning:
    unpickling runs any code the file holds. ``ValueError`` if it does not load."""
    import pickle
    import warnings

    warnings.warn(f"{path}: unpickling {what} ({ALLOW_PICKLE_ENV}=1 / allow_pickle=True); "
                  "this runs any code the file holds — load only runs you trust, and convert them "
                  "with agents.sb3.loading.convert_pickled_run", UserWarning, stacklevel=3)
    try:
        with open(path, "rb") as f:
            norm = pickle.load(f)  # noqa: S301 - explicit, documented opt-in
    except Exception as exc:  # noqa: BLE001 - unpickling raises anything
        raise ValueError(f"{path}: not a loadable pickled normaliser ({type(exc).__name__}: {exc})") from None
    if hasattr(norm, "training"):
        norm.training = False
    return norm


def normalizer_path(model: Path) -> Path:
    """The normaliser file of a model zip: ``best_model.zip`` → ``best_vecnormalize.npz``,
    ``model.zip`` → ``vecnormalize.npz``, ``X.zip`` → ``X_vecnormalize.npz``."""
    model = Path(model)
    if model.name in ("best_model.zip", "model.zip"):
        return model.with_name(model.name.replace("model.zip", "vecnormalize.npz"))
    return model.with_name(f"{model.stem}_vecnormalize.npz")


# -- the normaliser -----------------------------------------------------------------
def normalizer_state(norm: Any) -> dict[str, np.ndarray]:
    """A VecNormalize's statistics as plain arrays (a copy: later updates do not show). Over
    Dict observations (a privileged critic's ``{"actor", "critic"}``, agents.sb3.privileged) the
    keys' statistics are concatenated in the space's key order: the flat layout the
    observation had before it was split (the keys are updated together, so one count)."""
    rms = norm.obs_rms
    if isinstance(rms, dict):
        mean = np.concatenate([np.ravel(r.mean) for r in rms.values()])
        var = np.concatenate([np.ravel(r.var) for r in rms.values()])
        count = next(iter(rms.values())).count
    else:
        mean, var, count = rms.mean, rms.var, rms.count
    out = {"format": np.array(NORM_FORMAT),
           "obs_mean": np.array(mean, dtype=np.float64),
           "obs_var": np.array(var, dtype=np.float64),
           "ret_mean": np.array(norm.ret_rms.mean, dtype=np.float64).reshape(()),
           "ret_var": np.array(norm.ret_rms.var, dtype=np.float64).reshape(())}
    out |= {k: np.array(float({"obs_count": count, "ret_count": norm.ret_rms.count}.get(k)
                              if k in ("obs_count", "ret_count") else getattr(norm, k)))
            for k in NORM_SCALARS}
    out["norm_obs"] = np.array(bool(norm.norm_obs))
    out["norm_reward"] = np.array(bool(norm.norm_reward))
    return out


def save_normalizer(state: dict[str, np.ndarray], path: Path) -> None:
    """Write :func:`normalizer_state` to ``path`` (npz, atomically)."""
    def write(tmp: str) -> None:
        with open(tmp, "wb") as f:
            np.savez(f, **state)

    write_atomic_with(Path(path), write)


def normalizer_from_state(state: dict[str, np.ndarray], source: str = "normaliser") -> Any:
    """A frozen, env-less VecNormalize holding ``state`` (checked: shapes, finite values,
    var ≥ 0, clip_obs > 0, epsilon > 0); ``ValueError`` naming ``source`` and the key."""
    from gymnasium import spaces
    from stable_baselines3.common.running_mean_std import RunningMeanStd
    from stable_baselines3.common.vec_env import VecNormalize

    missing = [k for k in (*NORM_ARRAYS, *NORM_SCALARS) if k not in state]
    if missing:
        raise ValueError(f"{source}: missing key(s) {missing} (a normaliser file holds "
                         f"{', '.join((*NORM_ARRAYS, *NORM_SCALARS))})")
    arr: dict[str, np.ndarray] = {}
    for key in (*NORM_ARRAYS, *NORM_SCALARS):
        v = np.asarray(state[key])
        if v.dtype.kind not in "biuf":
            raise ValueError(f"{source}: key {key!r} holds {v.dtype} data, expected numbers")
        if key not in ("obs_mean", "obs_var") and v.shape != ():
            raise ValueError(f"{source}: key {key!r} has shape {v.shape}, expected a scalar")
        v = v.astype(np.float64)
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{source}: key {key!r} holds NaN or infinite values")
        arr[key] = v
    mean, var = arr["obs_mean"], arr["obs_var"]
    if mean.ndim != 1 or mean.shape != var.shape or mean.size == 0:
        raise ValueError(f"{source}: keys 'obs_mean' {mean.shape} and 'obs_var' {var.shape} must be "
                         "vectors of one length")
    for key in ("obs_var", "ret_var", "obs_count", "ret_count"):
        if np.any(arr[key] < 0):
            raise ValueError(f"{source}: key {key!r} must be ≥ 0")
    for key in ("clip_obs", "clip_reward", "epsilon"):
        if not arr[key] > 0:
            raise ValueError(f"{source}: key {key!r} must be > 0, got {float(arr[key])}")
    obs_rms, ret_rms = RunningMeanStd(shape=mean.shape), RunningMeanStd(shape=())
    obs_rms.mean, obs_rms.var, obs_rms.count = mean, var, float(arr["obs_count"])
    ret_rms.mean, ret_rms.var, ret_rms.count = arr["ret_mean"], arr["ret_var"], float(arr["ret_count"])
    norm = VecNormalize.__new__(VecNormalize)
    norm.__setstate__({
        "obs_rms": obs_rms, "ret_rms": ret_rms, "clip_obs": float(arr["clip_obs"]),
        "clip_reward": float(arr["clip_reward"]), "epsilon": float(arr["epsilon"]),
        "gamma": float(arr["gamma"]), "norm_obs": bool(arr["norm_obs"]),
        "norm_reward": bool(arr["norm_reward"]), "norm_obs_keys": None, "training": False,
        "observation_space": spaces.Box(-np.inf, np.inf, mean.shape, np.float32),
        "action_space": spaces.Box(-1.0, 1.0, (16,), np.float32), "num_envs": 1,
        "render_mode": None, "old_obs": np.array([]), "old_reward": np.array([]),
        "returns": np.zeros(1), "class_attributes": {}})
    return norm


def load_normalizer(path: Path) -> Any:
    """The normaliser saved at ``path`` (never unpickles); ``ValueError`` naming the file."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            state = {k: data[k] for k in data.files}
    except ValueError as exc:  # an object array needs pickle: refused
        raise ValueError(f"{path}: not a plain normaliser file ({exc})") from None
    except (OSError, EOFError, zipfile.BadZipFile, KeyError, RuntimeError) as exc:
        raise ValueError(f"{path}: unreadable normaliser file ({type(exc).__name__}: {exc})") from None
    except Exception as exc:  # noqa: BLE001 - zlib/zipfile raise several types on a corrupt member
        raise ValueError(f"{path}: corrupt normaliser file ({type(exc).__name__}: {exc})") from None
    return normalizer_from_state(state, source=str(path))


# -- the model zip --------------------------------------------------------------------
def _schedule_value(value: Any, default: float) -> float:
    """A constant for a schedule entry (``0.2``, ``"lin_3e-4"``): prediction never uses it."""
    if isinstance(value, str) and value.startswith("lin_"):
        value = value[4:]
    try:
        v = float(value)
    except (TypeError, ValueError):
        return default
    return v if math.isfinite(v) else default


def _box_shape(entry: Any, key: str, source: str) -> tuple[int, ...]:
    shape = entry.get("_shape") if isinstance(entry, dict) else None
    if not (isinstance(shape, list) and 0 < len(shape) <= 4 and
            all(isinstance(n, int) and not isinstance(n, bool) and 0 < n <= 100_000 for n in shape)):
        raise ValueError(f"{source}: entry {key!r} of its data gives no valid box shape ({shape!r})")
    return tuple(shape)


def _action_size(meta: dict[str, Any]) -> int:
    """The action size of the run's spec (its action form, agents.spec); 16 without one."""
    from ..spec import AgentSpec

    try:
        return AgentSpec.from_dict(meta["spec"]).action_size
    except (KeyError, TypeError, ValueError, AttributeError):
        return 16


def replacements(cls: type, data: dict[str, Any], meta: dict[str, Any], source: str) -> dict[str, Any]:
    """``custom_objects`` replacing every ``:serialized:`` entry of a model zip's ``data``."""
    from gymnasium import spaces

    from mr_isolation_env.plant.observation import OBS_BOUND
    from .zoo import kwargs_expression

    hp = meta.get("hyperparams") if isinstance(meta.get("hyperparams"), dict) else {}
    out: dict[str, Any] = {}
    for key, entry in data.items():
        if not (isinstance(entry, dict) and ":serialized:" in entry):
            continue
        if key == "policy_class":
            policy = hp.get("policy", "MlpPolicy")
            aliases = getattr(cls, "policy_aliases", {})
            if not isinstance(policy, str) or policy not in aliases:
                raise ValueError(f"{source}: policy {policy!r} (agent.json hyperparams) is not one of "
                                 f"{cls.__name__}'s: {', '.join(aliases)}")
            out[key] = aliases[policy]
        elif key == "observation_space":
            out[key] = spaces.Box(-OBS_BOUND, OBS_BOUND, _box_shape(entry, key, source), np.float32)
        elif key == "action_space":
            shape, want = _box_shape(entry, key, source), (_action_size(meta),)
            if shape != want:
                raise ValueError(f"{source}: the model acts in {shape}, its agent.json's action form in {want}")
            out[key] = spaces.Box(-1.0, 1.0, want, np.float32)
        elif key in ("learning_rate", "lr_schedule"):
            out[key] = _schedule_value(hp.get("learning_rate"), 3e-4)
        elif key in ("clip_range", "clip_range_vf"):
            out[key] = _schedule_value(hp.get(key), 0.2) if key == "clip_range" or hp.get(key) else None
        elif key == "train_freq":  # off-policy: an int or (n, "step"/"episode")
            tf = hp.get(key, 1)
            tf = tuple(tf) if isinstance(tf, list) else tf
            ok = (isinstance(tf, int) and not isinstance(tf, bool) and tf >= 1) or (
                isinstance(tf, tuple) and len(tf) == 2 and isinstance(tf[0], int) and tf[0] >= 1
                and tf[1] in ("step", "episode"))
            out[key] = tf if ok else 1
        elif key == "policy_kwargs":
            pk = hp.get("policy_kwargs", {})
            out[key] = kwargs_expression(pk, f"{source}: agent.json hyperparams.policy_kwargs") \
                if isinstance(pk, str) else pk
        else:
            out[key] = None  # training-time state (last obs, buffers, noise): not needed to act
    return out


def load_model(cls: type, path: Path, meta: dict[str, Any], device: str = "cpu",
               overrides: dict[str, Any] | None = None) -> Any:
    """An SB3 model from its zip without unpickling anything (see module docstring).
    ``overrides``: further ``custom_objects`` (an RL Zoo run's action space, e.g.
    ``Box(0, 1, (16,))``, :mod:`agents.sb3.zoo_runs`), applied after the replacements."""
    import stable_baselines3

    version = tuple(int(p) for p in stable_baselines3.__version__.split(".")[:2] if p.isdigit())
    if version < MIN_SB3:
        raise ValueError(f"{path}: loading safely needs stable-baselines3 ≥ {'.'.join(map(str, MIN_SB3))} "
                         f"(torch.load weights_only=True), this is {stable_baselines3.__version__}")
    path = Path(path)
    try:
        blob = path.read_bytes()
        with zipfile.ZipFile(io.BytesIO(blob)) as archive:
            data = json.loads(archive.read("data").decode("utf-8"))
    except KeyError:
        raise ValueError(f"{path}: no 'data' entry (not an SB3 model zip)") from None
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise ValueError(f"{path}: its 'data' entry is not valid JSON ({exc})") from None
    except Exception as exc:  # noqa: BLE001 - zipfile/zlib raise several types on a corrupt file
        raise ValueError(f"{path}: not a readable model zip ({type(exc).__name__}: {exc})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: its 'data' entry is not a JSON object")
    shadow = sorted(k for k in data if callable(getattr(cls, str(k), None)))
    if shadow:  # SB3 sets every data entry as an attribute of the model
        raise ValueError(f"{path}: its 'data' entry would replace {cls.__name__} methods {shadow}")
    overrides = dict(overrides or {})  # entries replaced by the caller are not read here
    custom = replacements(cls, {k: v for k, v in data.items() if k not in overrides}, meta,
                          str(path)) | overrides
    try:
        model = cls.load(io.BytesIO(blob), device=device, custom_objects=custom)
    except Exception as exc:  # noqa: BLE001 - SB3/torch raise many types for a bad zip
        raise ValueError(f"{path}: not a loadable {cls.__name__} model ({type(exc).__name__}: "
                         f"{str(exc)[:300]})") from None
    import torch

    bad = [name for name, t in model.policy.state_dict().items()
           if torch.is_floating_point(t) and not bool(torch.isfinite(t).all())]
    if bad:
        raise ValueError(f"{path}: NaN or infinite weights in {bad[:5]}")
    return model
