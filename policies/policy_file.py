"""Pickle-free policy files: a trained leader's actor and observation statistics as
safetensors, loaded by the plain forward of :mod:`policies.learned` without SB3.

SB3's ``model.zip`` and ``vecnormalize.pkl`` are pickles: loading one runs code. A policy
file holds only numbers and strings, so loading one runs none. ``train`` and ``imitate``
write ``model.safetensors`` beside ``model.zip`` (keep the zip to fine-tune);
``intermittent-mas export MODEL.zip`` writes one for an existing run.

A file holds

- tensors: ``layers.K.weight`` ``(out, in)`` and ``layers.K.bias`` of each linear layer of the
  actor (float32, as trained), ``obs.mean`` and ``obs.std`` (``sqrt(var + epsilon)``,
  float64) when the observations were normalised, ``action.low`` and ``action.high`` for a
  ``Box`` action;
- metadata (strings): ``format`` (:data:`FORMAT`), ``format_version``,
  ``observation_layout`` (the :data:`~intermittent_env.envs.observations.LEADER_OBS_VERSION`
  it was trained on, or on a team's env the
  :data:`~intermittent_env.envs.team.TEAM_OBS_VERSION`), ``layers`` (JSON: ``linear``,
  ``tanh``, ``relu`` or ``[clip, lo, hi]`` in order), ``head``, ``obs_shape``,
  ``obs_clip``, the run's ``algo``, ``action_type``, ``shield`` and ``env_id``, and
  ``sha256``: a digest of every tensor. safetensors checks the header and the sizes; the
  digest catches a changed value.

:func:`read_policy_file` refuses a file of another format or layout version, a file whose
digest or shapes do not match, and anything safetensors cannot read, each with one
:class:`PolicyFileError` naming the file and what is wrong. The policy it returns acts
exactly as the zip's plain forward (a test checks it on the shipped models).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from safetensors import SafetensorError, safe_open
from safetensors.numpy import save as safetensors_bytes
from torch import nn

from intermittent_env.envs.observations import LEADER_OBS_VERSION
from intermittent_env.envs.shield import DEPTH, LEG_CHOICES, checked_depth
from intermittent_env.envs.team import TARGET_MASKS, observation_layout
from intermittent_env.utils.atomic import atomic_write

from .learned import LearnedPolicy, ObsNormalizer

__all__ = ["FORMAT", "FORMAT_VERSION", "PolicyFileError", "PolicyInfo", "write_policy_file",
           "read_policy_file", "read_policy_info"]

FORMAT = "intermittent-mas-policy"
FORMAT_VERSION = 1


class PolicyFileError(ValueError):
    """A policy file that cannot be used: the message names the file and the problem."""


@dataclass(frozen=True)
class PolicyInfo:
    """What a policy file says about its run: the SB3 ``algo`` it was trained with, the env's
    ``action_type`` and ``shield``, the ``env_id``, the ``observation_layout`` version, and
    the shield's ``shield_depth`` and ``target_legs`` its env ran, and a team's
    ``target_masks`` (each stored only when not the default)."""

    algo: str
    action_type: str
    shield: bool
    env_id: str
    observation_layout: int = LEADER_OBS_VERSION
    target_legs: str = "earliest"
    shield_depth: int = DEPTH
    target_masks: str = "exist"


def _digest(tensors: Mapping[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in sorted(tensors):
        t = np.ascontiguousarray(tensors[name])
        h.update(f"{name}|{t.dtype.str}|{t.shape}|".encode())
        h.update(t.tobytes())
    return h.hexdigest()


def write_policy_file(policy: LearnedPolicy, path: str | Path, info: PolicyInfo) -> Path:
    """Write ``policy``'s actor and normalisation to ``path`` (atomically) with ``info``.
    Raises ``ValueError`` for an actor with a layer the plain forward has no numpy step for."""
    layers = policy.numpy_layers
    if layers is None:
        raise ValueError("the actor has a layer without a numpy step: it cannot be written "
                         "as a policy file")
    tensors: dict[str, np.ndarray] = {}
    kinds: list[Any] = []
    k = 0
    for kind, a, b in layers:
        if kind == "linear":
            tensors[f"layers.{k}.weight"] = np.ascontiguousarray(a.T)  # (out, in), as torch
            tensors[f"layers.{k}.bias"] = np.asarray(b)
            k += 1
            kinds.append("linear")
        elif kind == "clip":
            kinds.append(["clip", float(a), float(b)])
        else:
            kinds.append(kind)
    norm = policy.normalizer
    if norm is not None:
        tensors["obs.mean"], tensors["obs.std"] = norm.mean, norm.std
    head = policy.head
    if head.nvec is None:
        assert head.low is not None and head.high is not None
        tensors["action.low"] = np.asarray(head.low, np.float32)
        tensors["action.high"] = np.asarray(head.high, np.float32)
        head_meta: dict[str, Any] = {"kind": "box", "tanh": head.tanh, "unscale": head.unscale,
                                     "shape": list(policy.action_shape)}
    else:
        head_meta = {"kind": "discrete" if policy.action_shape == () else "multi-discrete",
                     "nvec": list(head.nvec)}
    metadata = {
        "format": FORMAT, "format_version": str(FORMAT_VERSION),
        "observation_layout": str(info.observation_layout),
        "layers": json.dumps(kinds), "head": json.dumps(head_meta),
        "obs_shape": json.dumps(list(policy.obs_shape)),
        "obs_clip": json.dumps(None if norm is None else norm.clip),
        "algo": info.algo, "action_type": info.action_type,
        "shield": json.dumps(info.shield), "env_id": info.env_id,
        "sha256": _digest(tensors),
    } | ({} if info.target_legs == "earliest" else {"target_legs": info.target_legs}) | (
        {} if info.shield_depth == DEPTH else {"shield_depth": str(info.shield_depth)}) | (
        {} if info.target_masks == "exist" else {"target_masks": info.target_masks})
    return atomic_write(path, safetensors_bytes(tensors, metadata))


def _open(path: Path) -> tuple[dict[str, str], dict[str, np.ndarray]]:
    if not path.is_file():
        raise PolicyFileError(f"{path}: no such policy file")
    try:
        with safe_open(str(path), framework="numpy") as f:
            return dict(f.metadata() or {}), {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118
    except (SafetensorError, OSError) as err:
        first = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise PolicyFileError(f"{path}: not a readable safetensors file ({first})") from None


def _info(path: Path, meta: Mapping[str, str]) -> PolicyInfo:
    if meta.get("format") != FORMAT:
        raise PolicyFileError(f"{path}: not an intermittent-mas policy file (format "
                              f"{meta.get('format')!r}, expected {FORMAT!r})")
    if meta.get("format_version") != str(FORMAT_VERSION):
        raise PolicyFileError(f"{path}: policy file format version "
                              f"{meta.get('format_version')!r}; this code reads "
                              f"{FORMAT_VERSION}")
    layout = meta.get("observation_layout")
    kind, version = observation_layout(meta.get("env_id", ""))
    if layout != str(version):
        raise PolicyFileError(f"{path}: trained on observation layout version {layout}, "
                              f"but this code's {kind} observation is version {version}: "
                              "retrain it with this code")
    legs = meta.get("target_legs", "earliest")
    if legs not in LEG_CHOICES:
        raise PolicyFileError(f"{path}: target_legs {legs!r} is not one of {LEG_CHOICES}")
    try:
        depth = checked_depth(int(meta.get("shield_depth", DEPTH)))
    except ValueError:
        raise PolicyFileError(f"{path}: shield_depth {meta.get('shield_depth')!r} is not a "
                              "number of legs >= 1") from None
    masks = meta.get("target_masks", "exist")
    if masks not in TARGET_MASKS:
        raise PolicyFileError(f"{path}: target_masks {masks!r} is not one of {TARGET_MASKS}")
    try:
        return PolicyInfo(meta["algo"], meta["action_type"], bool(json.loads(meta["shield"])),
                          meta["env_id"], int(layout), legs, depth, masks)
    except (KeyError, ValueError) as err:
        raise PolicyFileError(f"{path}: metadata field {err} missing or invalid") from None


def read_policy_info(path: str | Path) -> PolicyInfo:
    """The run's facts stored in a policy file (its format and layout version checked)."""
    path = Path(path)
    return _info(path, _open(path)[0])


def _modules(path: Path, kinds: list[Any], tensors: Mapping[str, np.ndarray],
             n_in: int) -> tuple[list[nn.Module], int]:
    """The actor's torch modules rebuilt from the tensors (for the near-tie path and the
    torch backend) and its output width, checking each linear layer's input against the
    one before."""
    modules: list[nn.Module] = [nn.Flatten()]
    k, width = 0, n_in
    for kind in kinds:
        if kind == "linear":
            w, b = tensors.get(f"layers.{k}.weight"), tensors.get(f"layers.{k}.bias")
            if w is None or b is None or w.ndim != 2 or b.shape != (w.shape[0],):
                raise PolicyFileError(f"{path}: linear layer {k} is missing or misshapen")
            if w.shape[1] != width:
                raise PolicyFileError(f"{path}: linear layer {k} takes {w.shape[1]} inputs, "
                                      f"the layer before gives {width}")
            layer = nn.Linear(w.shape[1], w.shape[0])
            with torch.no_grad():
                layer.weight.copy_(torch.from_numpy(np.array(w, np.float32)))
                layer.bias.copy_(torch.from_numpy(np.array(b, np.float32)))
            modules.append(layer)
            k, width = k + 1, int(w.shape[0])
        elif kind == "tanh":
            modules.append(nn.Tanh())
        elif kind == "relu":
            modules.append(nn.ReLU())
        elif isinstance(kind, list) and len(kind) == 3 and kind[0] == "clip":
            modules.append(nn.Hardtanh(float(kind[1]), float(kind[2])))
        else:
            raise PolicyFileError(f"{path}: unknown layer {kind!r}")
    return modules, width


def read_policy_file(path: str | Path,
                     backend: str = "numpy") -> tuple[LearnedPolicy, PolicyInfo]:
    """The policy in a file (see the module docstring) and its run's facts. ``backend`` as
    for :class:`~policies.learned.LearnedPolicy`. Raises :class:`PolicyFileError`."""
    path = Path(path)
    meta, tensors = _open(path)
    info = _info(path, meta)
    if meta.get("sha256") != _digest(tensors):
        raise PolicyFileError(f"{path}: the tensors do not match their digest (the file is "
                              "corrupt)")
    try:
        kinds = json.loads(meta["layers"])
        head = json.loads(meta["head"])
        obs_shape = tuple(int(n) for n in json.loads(meta["obs_shape"]))
        clip = json.loads(meta["obs_clip"])
    except (KeyError, ValueError, TypeError) as err:
        raise PolicyFileError(f"{path}: metadata field {err} missing or invalid") from None
    modules, width = _modules(path, kinds, tensors, math.prod(obs_shape))
    if head.get("kind") == "box":
        low, high = tensors.get("action.low"), tensors.get("action.high")
        shape = tuple(head.get("shape", ()))
        if low is None or high is None or low.shape != shape or high.shape != shape:
            raise PolicyFileError(f"{path}: the action bounds are missing or misshapen")
        action_space: spaces.Space = spaces.Box(low, high, shape, np.float32)
        outputs = math.prod(shape)
    elif head.get("kind") in ("discrete", "multi-discrete"):
        nvec = [int(n) for n in head.get("nvec", [])]
        action_space = (spaces.Discrete(nvec[0]) if head["kind"] == "discrete"
                        else spaces.MultiDiscrete(nvec))
        outputs = sum(nvec)
    else:
        raise PolicyFileError(f"{path}: unknown action head {head!r}")
    if width != outputs:
        raise PolicyFileError(f"{path}: the actor gives {width} outputs, its action needs "
                              f"{outputs}")
    normalizer = None
    if "obs.mean" in tensors:
        mean, std = tensors["obs.mean"], tensors.get("obs.std")
        if std is None or mean.shape != obs_shape or std.shape != obs_shape or clip is None:
            raise PolicyFileError(f"{path}: the observation statistics are misshapen")
        normalizer = ObsNormalizer(np.array(mean, np.float64), np.array(std, np.float64),
                                   float(clip))
    observation_space = spaces.Box(-np.inf, np.inf, obs_shape, np.float32)
    box = head.get("kind") == "box"
    policy = LearnedPolicy(modules, observation_space, action_space,
                           tanh=box and bool(head.get("tanh")),
                           unscale=box and bool(head.get("unscale")),
                           normalizer=normalizer, backend=backend)
    policy.action_type = info.action_type
    return policy, info
