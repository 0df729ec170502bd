"""A plain forward of a trained Stable-Baselines3 policy: ``predict``'s deterministic action
without its overhead.

:class:`LearnedPolicy` takes the actor out of an SB3 model (PPO, A2C, MaskablePPO: the
features extractor, ``mlp_extractor``'s policy branch and ``action_net``; SAC and TD3: the
actor) and the observation statistics of its ``vecnormalize.pkl``, and computes the action
for one observation (or a batch) in numpy, in float32, on the calling thread: no VecEnv, no
observation checks, no torch dispatch. What it returns equals ``model.predict(
vecnormalize.normalize_obs(obs), deterministic=True)``:

- **Normalisation**: ``clip((obs - mean) / sqrt(var + epsilon), -clip_obs, clip_obs)`` in
  float64, then float32, the same operations as ``VecNormalize`` (bit for bit). It is not
  folded into the first layer's weights: the clip is applied before that layer, so folding is
  exact only where no component clips, and even there it rounds differently.
- **Discrete actions** (``Discrete``, ``MultiDiscrete``): the argmax of each component's
  logits, exactly SB3's action. SB3 takes the argmax of the softmax probabilities, which can
  tie where logits differ by a rounding error; where a component's best two logits lie within
  :data:`NEAR_TIE` (relative), the action is recomputed through the torch modules as SB3 does
  it (``near_ties`` counts those calls).
- **Box actions**: the distribution's mode (the mean; through ``tanh`` for squashed policies),
  then clipped to the action bounds (or unscaled to them, for squashed policies), as
  ``predict`` does; numpy's float32 arithmetic differs from torch's by rounding (< 1e-6).

``backend="torch"`` runs the same modules as one ``torch.nn.Sequential`` instead (one intra-op
thread, scoped to the call), bit for bit SB3's forward. This module imports torch (for the
near-tie path and the torch backend); :mod:`policies` itself does not import it.

SB3 model files and ``vecnormalize.pkl`` are pickles: loading one runs code. Load only your own.
"""

from __future__ import annotations

import copy
import logging
import math
import pickle
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from torch import nn

log = logging.getLogger(__name__)

__all__ = ["LearnedPolicy", "ObsNormalizer", "NEAR_TIE", "algo_class"]

NEAR_TIE = 1e-4
"""Best two logits closer than this (times ``1 + |best|``) go through the torch path."""

MASKED_LOGIT = -1e8
"""The logit sb3-contrib gives masked actions (``HUGE_NEG``)."""

BACKENDS = ("numpy", "torch")


def algo_class(algo: str) -> Any:
    """The SB3 algorithm class for a name: ``ppo``, ``a2c``, ``sac``, ``td3`` or (with
    sb3-contrib installed) ``maskable-ppo``."""
    import stable_baselines3 as sb3

    classes = {"ppo": sb3.PPO, "a2c": sb3.A2C, "sac": sb3.SAC, "td3": sb3.TD3}
    if algo in ("maskable-ppo", "maskable_ppo"):
        from sb3_contrib import MaskablePPO  # an optional dependency

        return MaskablePPO
    if algo not in classes:
        raise ValueError(f"unknown algorithm {algo!r}: ppo, a2c, sac, td3 or maskable-ppo")
    return classes[algo]


@dataclass(frozen=True)
class ObsNormalizer:
    """``VecNormalize``'s observation normalisation, frozen (float64 ``mean`` and ``std =
    sqrt(var + epsilon)``, bound ``clip``)."""

    mean: np.ndarray
    std: np.ndarray
    clip: float

    @classmethod
    def from_vecnormalize(cls, venv: Any) -> ObsNormalizer | None:
        """From a ``VecNormalize`` (as unpickled from ``vecnormalize.pkl``); ``None`` when it
        does not normalise observations."""
        if not getattr(venv, "norm_obs", True):
            return None
        rms = venv.obs_rms
        if isinstance(rms, dict):
            raise NotImplementedError("dict observations are not supported")
        return cls(np.array(rms.mean, dtype=np.float64),
                   np.sqrt(rms.var + venv.epsilon).astype(np.float64), float(venv.clip_obs))

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The normalised observation, float32 (``VecNormalize.normalize_obs``'s result)."""
        z = (obs - self.mean) / self.std
        np.maximum(z, -self.clip, out=z)  # np.clip, without its dispatch overhead
        np.minimum(z, self.clip, out=z)
        return z.astype(np.float32)


@dataclass(frozen=True)
class _Head:
    """How the last layer's output becomes the action."""

    nvec: tuple[int, ...] | None  # categorical components, or None for a Box
    tanh: bool = False  # Box: squash the mean
    unscale: bool = False  # Box: map [-1, 1] to the bounds (else clip to them)
    low: np.ndarray | None = None
    high: np.ndarray | None = None


def _flat_modules(module: nn.Module) -> list[nn.Module]:
    if isinstance(module, nn.Sequential):
        return [m for child in module for m in _flat_modules(child)]
    return [module]


def _actor(policy: Any) -> tuple[list[nn.Module], bool]:
    """The actor's modules in order, and whether its output still needs ``tanh``."""
    from stable_baselines3.common.torch_layers import FlattenExtractor

    if hasattr(policy, "mlp_extractor") and hasattr(policy, "action_net"):  # PPO, A2C, Maskable
        if hasattr(policy, "lstm_actor"):
            raise NotImplementedError("recurrent policies keep state: use their predict")
        extractor = getattr(policy, "pi_features_extractor", policy.features_extractor)
        body = [*_flat_modules(policy.mlp_extractor.policy_net), policy.action_net]
        tanh = bool(policy.squash_output)
    elif hasattr(policy, "actor") and hasattr(policy.actor, "mu"):  # SAC, TD3
        actor = policy.actor
        extractor = actor.features_extractor
        if hasattr(actor, "latent_pi"):  # SAC: the squashed Gaussian's mode is tanh(mu)
            body = [*_flat_modules(actor.latent_pi), *_flat_modules(actor.mu)]
            tanh = True
        else:  # TD3: mu ends in Tanh
            body, tanh = _flat_modules(actor.mu), False
    else:
        raise NotImplementedError(f"unsupported SB3 policy {type(policy).__name__}")
    if not isinstance(extractor, FlattenExtractor):
        raise NotImplementedError(f"unsupported features extractor {type(extractor).__name__}")
    return [nn.Flatten(), *body], tanh


def _numpy_layers(modules: list[nn.Module]) -> list[tuple[str, Any, Any]] | None:
    """The modules as numpy steps, or ``None`` if one has no numpy counterpart here."""
    layers: list[tuple[str, Any, Any]] = []
    for m in modules:
        if isinstance(m, nn.Linear):
            w = m.weight.detach().cpu().numpy().astype(np.float32)
            b = (m.bias.detach().cpu().numpy().astype(np.float32) if m.bias is not None
                 else np.zeros(w.shape[0], np.float32))
            layers.append(("linear", np.ascontiguousarray(w.T), b))
        elif isinstance(m, nn.Tanh):
            layers.append(("tanh", None, None))
        elif isinstance(m, nn.ReLU):
            layers.append(("relu", None, None))
        elif isinstance(m, nn.Hardtanh):
            layers.append(("clip", np.float32(m.min_val), np.float32(m.max_val)))
        elif not isinstance(m, nn.Flatten | nn.Identity):
            return None
    return layers


@contextmanager
def _one_thread() -> Iterator[None]:
    """One torch intra-op thread for the block (restored after)."""
    n = torch.get_num_threads()
    if n == 1:
        yield
        return
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(n)


def _first_line(err: BaseException) -> str:
    return str(err).splitlines()[0] if str(err) else ""


def _unpickle(path: Path) -> Any:
    """A pickle (trusted files only: loading one runs code), its failure as one line."""
    try:
        with path.open("rb") as fh:
            return pickle.load(fh)
    except Exception as err:  # unpickling can raise anything
        raise ValueError(f"{path}: not a readable pickle ({type(err).__name__}: "
                         f"{_first_line(err)})") from err


class LearnedPolicy:
    """The deterministic action of a trained SB3 policy, by a plain forward (see the module
    docstring). Build with :meth:`from_sb3` or :meth:`load`.

    Attributes:
        model: the SB3 model it was built from (kept for stochastic actions and anything
            else), or ``None``.
        normalizer: the observation normalisation, or ``None``.
        backend: ``"numpy"`` or ``"torch"``.
        near_ties: calls whose discrete action went through the torch path.
    """

    action_type: str = "target"

    def __init__(self, modules: list[nn.Module], observation_space: spaces.Box,
                 action_space: spaces.Space, tanh: bool = False, unscale: bool = False,
                 normalizer: ObsNormalizer | None = None, backend: str = "numpy",
                 model: Any = None):
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        if not isinstance(observation_space, spaces.Box):
            raise NotImplementedError("only Box observations are supported")
        self.obs_shape = tuple(observation_space.shape)
        self.n_in = math.prod(self.obs_shape)
        self.action_shape = tuple(action_space.shape or ())
        if isinstance(action_space, spaces.Discrete):
            self._head = _Head(nvec=(int(action_space.n),))
        elif isinstance(action_space, spaces.MultiDiscrete):
            self._head = _Head(nvec=tuple(int(n) for n in action_space.nvec.ravel()))
        elif isinstance(action_space, spaces.Box):
            self._head = _Head(None, tanh, unscale, action_space.low, action_space.high)
        else:
            raise NotImplementedError(f"unsupported action space {action_space}")
        nvec = self._head.nvec
        self._equal = nvec is not None and len(set(nvec)) == 1
        self._seq = nn.Sequential(*(copy.deepcopy(m) for m in modules)).eval()
        self._seq.requires_grad_(False)
        self._np = _numpy_layers(modules) if backend == "numpy" else None
        if backend == "numpy" and self._np is None:
            log.info("a layer has no numpy counterpart here: using the torch backend")
        self.backend = "numpy" if self._np is not None else "torch"
        self.normalizer = normalizer
        self.model = model
        self.near_ties = 0

    # ------------------------------------------------------------------ building
    @classmethod
    def from_sb3(cls, model: Any, vecnormalize: Any = None, backend: str = "numpy",
                 keep_model: bool = True) -> LearnedPolicy:
        """From a loaded SB3 model and, if it was trained under one, its ``VecNormalize``
        (e.g. unpickled from ``vecnormalize.pkl``)."""
        policy = model.policy
        modules, tanh = _actor(policy)
        normalizer = None if vecnormalize is None else ObsNormalizer.from_vecnormalize(
            vecnormalize)
        fast = cls(modules, policy.observation_space, policy.action_space, tanh,
                   bool(policy.squash_output), normalizer, backend, model)
        if not keep_model:
            fast.model = None
        return fast

    @classmethod
    def load(cls, path: str | Path, algo: str = "ppo", vecnormalize: str | Path | None = "auto",
             backend: str = "numpy") -> LearnedPolicy:
        """From a model zip; ``vecnormalize``: a ``vecnormalize.pkl`` path, ``"auto"`` (the one
        beside the zip, if any) or ``None``. The SB3 model is kept (``model``)."""
        path = Path(path)
        cls_ = algo_class(algo)
        if not path.is_file():
            raise ValueError(f"{path}: no such model file")
        try:
            model = cls_.load(path, device="cpu")
        except Exception as err:  # any failure of a foreign file, as one line
            raise ValueError(f"{path}: not loadable as a {algo} model ({type(err).__name__}: "
                             f"{_first_line(err)})") from err
        if vecnormalize == "auto":
            beside = path.parent / "vecnormalize.pkl"
            vecnormalize = beside if beside.exists() else None
        venv = None if vecnormalize is None else _unpickle(Path(vecnormalize))
        if venv is not None and not hasattr(venv, "obs_rms"):
            raise ValueError(f"{vecnormalize}: not a VecNormalize")
        return cls.from_sb3(model, venv, backend)

    @property
    def numpy_layers(self) -> list[tuple[str, Any, Any]] | None:
        """The numpy steps of the forward (``("linear", W (in, out), b)``, ``("tanh", ..)``,
        ``("relu", ..)``, ``("clip", lo, hi)``), or ``None`` if a layer has none."""
        return self._np if self._np is not None else _numpy_layers(list(self._seq))

    @property
    def head(self) -> _Head:
        """How the last layer's output becomes the action."""
        return self._head

    # ------------------------------------------------------------------ acting
    def normalize(self, observation: np.ndarray) -> np.ndarray:
        """The observation as the network sees it (normalised, float32)."""
        obs = np.asarray(observation)
        if self.normalizer is not None:
            return self.normalizer(obs)
        return obs.astype(np.float32, copy=False)

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None, deterministic: bool = True,
                action_masks: np.ndarray | None = None) -> tuple[np.ndarray, Any]:
        """SB3's ``predict`` on a raw observation ``obs_shape`` (or a batch ``(B, *obs_shape)``):
        the action (batch) and ``state`` unchanged. ``action_masks`` (sb3-contrib's
        convention: one flag per action of each component, concatenated) masks discrete
        actions. Stochastic actions go through the kept SB3 model."""
        obs = np.asarray(observation)
        single = obs.ndim == len(self.obs_shape)
        x = self.normalize(obs)
        if not deterministic:
            if self.model is None:
                raise ValueError("stochastic actions need the SB3 model (keep_model=True)")
            kw = {} if action_masks is None else {"action_masks": action_masks}
            return self.model.predict(x, state, episode_start, False, **kw)
        x = x.reshape(self.n_in) if single else x.reshape(-1, self.n_in)
        if self._np is not None:
            out, squashed = self._forward_np(x), False
        else:
            out, squashed = self._forward_torch(x), True
        if self._head.nvec is None:
            action = self._box(out, squashed)
        else:
            action = self._argmax(out, x, action_masks)
        return action.reshape(self.action_shape if single else (-1, *self.action_shape)), state

    def _forward_np(self, x: np.ndarray) -> np.ndarray:
        h = x
        for kind, a, b in self._np:  # type: ignore[union-attr]
            if kind == "linear":
                h = h @ a
                h += b
            elif kind == "tanh":
                h = np.tanh(h)
            elif kind == "relu":
                h = np.maximum(h, np.float32(0))
            else:
                h = np.minimum(np.maximum(h, a), b)
        return h

    def _forward_torch(self, x: np.ndarray) -> np.ndarray:
        """The last layer's output (through ``tanh`` for a squashed Box), one row per obs."""
        with _one_thread(), torch.inference_mode():
            out = self._seq(torch.tensor(x.reshape(-1, self.n_in)))
            if self._head.nvec is None and self._head.tanh:
                out = torch.tanh(out)
            return out.numpy()

    def _box(self, out: np.ndarray, squashed: bool = False) -> np.ndarray:
        head = self._head
        if head.tanh and not squashed:
            out = np.tanh(out)
        if head.unscale:
            return head.low + (0.5 * (out + 1.0) * (head.high - head.low))
        return np.minimum(np.maximum(out, head.low), head.high)

    def _argmax(self, logits: np.ndarray, x: np.ndarray,
                action_masks: np.ndarray | None) -> np.ndarray:
        """Each component's argmax; near ties through :meth:`_categorical_torch`."""
        nvec = self._head.nvec
        assert nvec is not None
        if action_masks is not None:
            logits = np.where(np.asarray(action_masks, bool).reshape(logits.shape), logits,
                              np.float32(MASKED_LOGIT))
        if self._equal:
            parts = [logits.reshape(*logits.shape[:-1], len(nvec), nvec[0])]
        else:
            parts = np.split(logits, np.cumsum(nvec)[:-1], axis=-1)
        actions = []
        for p in parts:
            if p.shape[-1] > 1:
                top2 = np.partition(p, p.shape[-1] - 2, axis=-1)[..., -2:]
                if (top2[..., 1] - top2[..., 0] <= NEAR_TIE * (1 + np.abs(top2[..., 1]))).any():
                    self.near_ties += 1
                    return self._categorical_torch(x, action_masks)
            actions.append(p.argmax(axis=-1))
        return actions[0] if self._equal else np.stack(actions, axis=-1)

    def _categorical_torch(self, x: np.ndarray, action_masks: np.ndarray | None) -> np.ndarray:
        """The discrete action as SB3 computes it: the argmax of each component's
        softmax (of the masked logits)."""
        with _one_thread(), torch.inference_mode():
            out = self._seq(torch.tensor(x.reshape(-1, self.n_in)))
            if action_masks is not None:
                masks = torch.as_tensor(np.asarray(action_masks, bool).reshape(out.shape))
                out = torch.where(masks, out, torch.tensor(MASKED_LOGIT, dtype=out.dtype))
            modes = [torch.distributions.Categorical(logits=s).probs.argmax(dim=1)
                     for s in torch.split(out, list(self._head.nvec or ()), dim=1)]
            return torch.stack(modes, dim=1).numpy()
