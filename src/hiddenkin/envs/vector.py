"""A batched vector env of ``N`` tasks with torch tensors, auto-reset, and an rsl-rl adapter.

``HiddenkinVecEnv`` owns ``N`` ``OpenPartEnv`` instances (each its own MuJoCo model: the
objects differ) and returns every observation group stacked to ``(N, ...)`` torch
tensors. It steps them in lock step (``hiddenkin.envs.task.step_envs``): each environment
writes its observation straight into its row of the stacked buffers, and one batched call
computes every reward. The per-environment work is MuJoCo C calls (physics, ray casts)
and compiled IK; the Python loop is the one over the ``N`` models, which cannot share one
``mj_step`` call.

Auto-reset (same step): when environment ``i`` terminates or is truncated, its row of the
returned observation is already the first observation of its next episode; the last
observation of the ended episode is in ``info["final_obs"]`` (rows of the environments
that did not end hold their current observation) and ``info["done"]`` marks the rows.

``RslRlVecEnv`` adapts it to ``rsl_rl.env.VecEnv`` (rsl-rl-lib >= 5: observations are a
``TensorDict`` of groups, NaN-free).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from hiddenkin.envs.config import OpenPartConfig
from hiddenkin.envs.task import OpenPartEnv, step_envs

__all__ = ["HiddenkinVecEnv", "RslRlVecEnv", "make_vec_env", "config_dict"]


def _tensor(a: np.ndarray, device: torch.device) -> torch.Tensor:
    t = torch.from_numpy(a)
    return t if device.type == "cpu" else t.to(device)


def _tensors(buf: dict[str, np.ndarray], device: torch.device) -> dict[str, torch.Tensor]:
    """Fresh tensors of the stacked buffers (copies: the buffers are rewritten each step)."""
    return {k: _tensor(v.copy(), device) for k, v in buf.items()}


class HiddenkinVecEnv:
    """``N`` part-opening environments stepped together.

    Args:
        num_envs: ``N >= 1``.
        config: task configuration shared by every environment.
        seed: environment ``i`` is seeded with ``seed + i`` at the first reset.
        device: device of the returned tensors.
        **overrides: ``OpenPartConfig`` fields replacing those of ``config``.

    Attributes:
        num_envs: ``N``.
        num_actions: 9 (target ee position 3, quaternion wxyz 4, fingers 2).
        max_episode_length: control steps before truncation.
        episode_length_buf: ``(N,)`` int64 steps taken in each current episode; writable
            (rsl-rl randomises it at the start of training), truncation follows it.
        envs: the ``N`` environments.
    """

    def __init__(
        self,
        num_envs: int,
        config: OpenPartConfig | None = None,
        *,
        seed: int = 0,
        device: str | torch.device = "cpu",
        **overrides: Any,
    ):
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        self.envs = [OpenPartEnv(config, **overrides)]
        cfg = self.envs[0].config
        for _ in range(1, num_envs):
            e = OpenPartEnv(cfg)
            e.pool = self.envs[0].pool  # one pool: objects are built once for all N
            self.envs.append(e)
        self.config = cfg
        self.num_envs = num_envs
        self.num_actions = int(self.envs[0].action_space.shape[0])
        self.max_episode_length = cfg.episode_length
        self.device = torch.device(device)
        self.single_observation_space = self.envs[0].observation_space
        self.single_action_space = self.envs[0].action_space
        self.episode_length_buf = torch.zeros(num_envs, dtype=torch.long, device=self.device)
        self._seed = int(seed)
        # stacked observation buffers; environment i writes its row in place
        self._buf = {
            k: np.zeros((num_envs, *sp.shape), sp.dtype)
            for k, sp in self.single_observation_space.spaces.items()
        }
        for i, e in enumerate(self.envs):
            e.use_observation_buffer({k: v[i] for k, v in self._buf.items()})
        self._started = False

    def reset(self, seed: int | None = None) -> tuple[dict[str, torch.Tensor], dict]:
        """Reset every environment (environment ``i`` gets ``seed + i``).

        Returns:
            ``(obs, info)``: obs groups ``(N, ...)``; ``info["object_name"]`` lists the
            objects drawn.
        """
        base = self._seed if seed is None else int(seed)
        names = [e.reset(seed=base + i)[1]["object_name"] for i, e in enumerate(self.envs)]
        self._started = True
        # a fresh tensor: the last one may have been made under torch.inference_mode
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long, device=self.device)
        return _tensors(self._buf, self.device), {"object_name": names}

    def reset_rows(
        self, rows: list[int], seeds: list[int], options: list[dict] | None = None
    ) -> dict[str, torch.Tensor]:
        """Start new episodes in some environments only (the others are left as they are).

        Args:
            rows: environment indices.
            seeds: one seed per row.
            options: one ``OpenPartEnv.reset`` options dict per row (e.g.
                ``{"object_index": i}``), or ``None``.

        Returns:
            The current observation groups ``(N, ...)``.
        """
        if len(seeds) != len(rows) or (options is not None and len(options) != len(rows)):
            raise ValueError("reset_rows needs one seed (and one options dict) per row")
        lengths = self.episode_length_buf.clone()  # may have been made in inference mode
        for j, i in enumerate(rows):
            self.envs[i].reset(seed=int(seeds[j]), options=None if options is None else options[j])
            lengths[i] = 0
        self.episode_length_buf = lengths
        self._started = self._started or len(rows) == self.num_envs
        return _tensors(self._buf, self.device)

    def get_observations(self) -> dict[str, torch.Tensor]:
        """The current observation groups ``(N, ...)`` (resets first if never reset)."""
        if not self._started:
            self.reset()
        return _tensors(self._buf, self.device)

    def step(
        self, actions: torch.Tensor | np.ndarray
    ) -> tuple[dict[str, torch.Tensor], torch.Tensor, torch.Tensor, torch.Tensor, dict]:
        """Step every environment; ended ones are reset in the same call.

        Args:
            actions: ``(N, 9)`` actions (see ``OpenPartEnv``).

        Returns:
            ``(obs, reward (N,), terminated (N,) bool, truncated (N,) bool, info)``;
            ``info`` holds ``(N,)`` tensors ``success``, ``q``, ``fault``, ``done``,
            ``reward_rot``, ``reward_dist``, ``reward_succ``, ``reward_terms`` (the
            unweighted task terms by name, ``(N,)`` each; ``reward`` is their weighted
            sum), and ``final_obs`` (the stacked last observations when any environment
            ended this step, else None).
        """
        if not self._started:
            raise RuntimeError("step() before reset()")
        a = actions.detach().cpu().numpy() if isinstance(actions, torch.Tensor) else actions
        a = np.asarray(a, dtype=np.float64)
        if a.shape != (self.num_envs, self.num_actions):
            raise ValueError(
                f"actions must be (N, 9) = ({self.num_envs}, {self.num_actions}), got {a.shape}"
            )
        r = step_envs(self.envs, a)
        lengths = self.episode_length_buf.cpu().numpy().astype(np.int64) + 1
        term = r["terminated"]
        trunc = (r["truncated"] | (lengths >= self.max_episode_length)) & ~term
        done = term | trunc
        dev = self.device
        final = None
        if done.any():  # the ended rows' last observations, then their next episodes
            final = _tensors(self._buf, dev)
            for i in np.flatnonzero(done):
                self.envs[i].reset()
            lengths[done] = 0
        self.episode_length_buf = _tensor(lengths, dev)  # r's arrays are fresh: no copies
        info: dict[str, Any] = {
            k: _tensor(r[k], dev)
            for k in ("success", "q", "fault", "reward_rot", "reward_dist", "reward_succ")
        }
        info["reward_terms"] = {k: _tensor(v, dev) for k, v in r["terms"].items()}
        info["done"] = _tensor(done, dev)
        info["final_obs"] = final
        return (
            _tensors(self._buf, dev),
            _tensor(r["reward"].astype(np.float32), dev),
            _tensor(term, dev),
            _tensor(trunc, dev),
            info,
        )

    def close(self) -> None:
        for e in self.envs:
            e.close()


def config_dict(config: OpenPartConfig) -> dict[str, Any]:
    """A JSON-friendly dict of a configuration (explicit objects listed by name)."""
    import dataclasses

    out: dict[str, Any] = {}
    for f in dataclasses.fields(config):
        v = getattr(config, f.name)
        if f.name == "objects" and v is not None:
            v = [o.name for o in v]
        elif dataclasses.is_dataclass(v):
            v = dataclasses.asdict(v)
        elif isinstance(v, tuple):
            v = list(v)
        out[f.name] = v
    return out


def make_vec_env(
    num_envs: int,
    env_id: str = "hiddenkin/OpenPart-v0",
    *,
    seed: int = 0,
    device: str | torch.device = "cpu",
    **overrides: Any,
) -> HiddenkinVecEnv:
    """A vector env of a registered id (``hiddenkin.envs.registry.ENV_IDS``)."""
    from hiddenkin.envs.registry import ENV_IDS

    if env_id not in ENV_IDS:
        raise ValueError(f"unknown env id {env_id!r}; registered: {sorted(ENV_IDS)}")
    kw = {**ENV_IDS[env_id], **overrides}
    return HiddenkinVecEnv(num_envs, seed=seed, device=device, **kw)


try:  # rsl-rl is optional (extra "rl")
    from rsl_rl.env import VecEnv as _RslVecEnv
except ImportError:  # pragma: no cover - exercised only without rsl-rl
    _RslVecEnv = object


class RslRlVecEnv(_RslVecEnv):
    """``rsl_rl.env.VecEnv`` over a ``HiddenkinVecEnv``.

    Observation groups (a ``TensorDict`` with batch size ``[N]``, never NaN):
    ``"policy"`` (= ``proprio``), ``"proprio"``, ``"privileged"``, ``"tracks"`` and
    ``"tracks_initial"`` ``(N, M, 3)`` with unobserved points set to 0, ``"tracks_mask"``
    ``(N, M)`` (1 where observed in both), and in point-cloud mode ``"pointcloud"``
    ``(N, P, 6)`` and ``"pointcloud_mask"`` ``(N, P)`` float. Select groups with the
    runner's ``obs_groups``, e.g. ``{"actor": ["proprio"], "critic": ["proprio",
    "privileged"]}``.

    ``step`` returns ``dones`` as int64 (terminated or truncated) and ``extras`` with
    ``"time_outs"`` (bool, truncations), ``"final_obs"`` (the groups of the ended
    episodes' last observations, present when any environment ended) and ``"log"``
    (means of the reward terms and success).

    Args:
        env: the vector env.
    """

    def __init__(self, env: HiddenkinVecEnv):
        if _RslVecEnv is object:
            raise ImportError("RslRlVecEnv needs rsl-rl-lib (pip install 'hiddenkin[rl]')")
        self.env = env
        self.num_envs = env.num_envs
        self.num_actions = env.num_actions
        self.max_episode_length = env.max_episode_length
        self.device = env.device
        self.cfg = config_dict(env.config)

    @property
    def episode_length_buf(self) -> torch.Tensor:
        return self.env.episode_length_buf

    @episode_length_buf.setter
    def episode_length_buf(self, value: torch.Tensor) -> None:
        self.env.episode_length_buf = value.to(dtype=torch.long, device=self.env.device)

    def _groups(self, obs: dict[str, torch.Tensor]):
        from tensordict import TensorDict

        out = {}
        for k, v in obs.items():
            v = v.float()
            if k in ("tracks", "tracks_initial"):
                v = torch.nan_to_num(v, nan=0.0)
            out[k] = v
        seen = ~(obs["tracks"].isnan().any(-1) | obs["tracks_initial"].isnan().any(-1))
        out["tracks_mask"] = seen.float()
        out["policy"] = out["proprio"]
        return TensorDict(out, batch_size=[self.num_envs], device=self.device)

    def get_observations(self):
        return self._groups(self.env.get_observations())

    def step(self, actions: torch.Tensor):
        obs, rew, term, trunc, info = self.env.step(actions)
        dones = (term | trunc).long()
        log = {f"/reward/{k}": v.float().mean() for k, v in info["reward_terms"].items()}
        log["/task/success"] = info["success"].float().mean()
        log["/task/fault"] = info["fault"].float().mean()
        extras = {"time_outs": trunc.bool(), "log": log}
        if info["final_obs"] is not None:
            extras["final_obs"] = self._groups(info["final_obs"])
        return self._groups(obs), rew, dones, extras
