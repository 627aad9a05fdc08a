"""RL fine-tuning of the distilled student: ``rsl_rl``'s PPO with the teacher kept as a
regulariser (the paper's Eq. objective, ``max L_ppo - lambda_DA L_DA``).

:class:`InfoPPO` extends ``rsl_rl.algorithms.PPO`` where the paper's fine-tuning differs
from plain PPO:

- **two learning rates**: the actor (the distilled student) at the paper's 1e-4, the
  critic at 3e-4, as two parameter groups of the library's Adam (the schedule is fixed);
- **the teacher as a regulariser**: after each PPO update, ``da_updates`` minibatch steps
  of ``lambda_DA * ||pi(o) - teacher(s)||^2`` on the labels of the states this rollout
  reached (the ``"teacher"`` group the environment provides). The paper writes one joint
  objective; alternating the two steps on the same rollout is the same descent in
  expectation and leaves the library's update as it is;
- **critic warm-up**: for the first iterations only the critic learns (the actor's rate is
  0), since a fresh critic's advantages would pull the distilled actor anywhere;
- **reward scale**: the rewards the library stores are multiplied by ``reward_scale``, so
  that the critic's targets fit the clipped value loss (which moves a value by at most
  ``clip_param`` per iteration) when the success bonus is 100.

The reward itself (task terms plus ``lambda_i`` times the interaction term) comes from the
environment (:func:`hiddenkin.learning.wrapper.reward_weights`).
"""

from __future__ import annotations

import torch
from rsl_rl.algorithms import PPO

__all__ = ["InfoPPO"]


class InfoPPO(PPO):
    """PPO with separate actor / critic learning rates and a teacher regulariser.

    Args:
        actor, critic, storage: as for ``PPO``.
        actor_lr, critic_lr: the two Adam learning rates.
        da_weight: ``lambda_DA`` (0: no regulariser).
        da_updates: regulariser minibatch steps per update.
        da_decay: factor on ``lambda_DA`` per update after the warm-up (1: constant).
        da_floor: the smallest ``lambda_DA`` the decay reaches.
        critic_warmup: updates in which the actor's learning rate is 0.
        reward_scale: factor on the rewards stored for learning.
        **kwargs: ``PPO`` settings.
    """

    def __init__(
        self,
        actor,
        critic,
        storage,
        *,
        actor_lr: float = 1e-4,
        critic_lr: float = 3e-4,
        da_weight: float = 1.0,
        da_updates: int = 4,
        da_decay: float = 1.0,
        da_floor: float = 0.0,
        critic_warmup: int = 0,
        reward_scale: float = 1.0,
        **kwargs,
    ) -> None:
        kwargs["schedule"] = "fixed"
        kwargs["learning_rate"] = actor_lr
        super().__init__(actor, critic, storage, **kwargs)
        self.actor_lr, self.critic_lr = float(actor_lr), float(critic_lr)
        self.optimizer = torch.optim.Adam(
            [
                {"params": list(self._raw_actor.parameters()), "lr": actor_lr},
                {"params": list(self._raw_critic.parameters()), "lr": critic_lr},
            ]
        )
        self.da_weight = float(da_weight)
        self.da_updates = int(da_updates)
        self.da_decay = float(da_decay)
        self.da_floor = min(float(da_floor), self.da_weight)
        self.critic_warmup = int(critic_warmup)
        self.reward_scale = float(reward_scale)
        self.num_updates = 0

    def process_env_step(self, obs, rewards, dones, extras):
        """The library's step record, with the rewards scaled by ``reward_scale``."""
        return super().process_env_step(obs, rewards * self.reward_scale, dones, extras)

    @property
    def da_weight_now(self) -> float:
        """``lambda_DA`` of the next update: ``max(da_floor, da_weight * da_decay ** k)``
        after ``k`` updates past the warm-up (a function of the update count alone, so that a
        resumed run continues the schedule exactly)."""
        k = max(0, self.num_updates - self.critic_warmup)
        return max(self.da_floor, self.da_weight * self.da_decay**k)

    @property
    def warming_up(self) -> bool:
        """Whether the next update leaves the actor as it is."""
        return self.num_updates < self.critic_warmup

    def update(self) -> tuple[dict[str, float], dict[str, float]]:
        """The PPO update, then the teacher regression on the same rollout."""
        warm = self.warming_up
        self.optimizer.param_groups[0]["lr"] = 0.0 if warm else self.actor_lr
        st = self.storage
        obs = st.observations.flatten(0, 1)
        labels = obs["teacher"].clone() if "teacher" in obs.keys() else None
        sample = obs.clone() if labels is not None and self.da_weight > 0 else None
        loss, stats = super().update()  # clears the storage
        da, weight = float("nan"), self.da_weight_now
        if sample is not None and not warm and self.da_updates:
            da = self._regularise(sample, labels)
        self.num_updates += 1
        loss["teacher_regression"] = da
        stats["Loss/da_weight"] = weight  # the weight this update used
        stats["Optimizer/actor_lr"] = self.optimizer.param_groups[0]["lr"]
        stats["Optimizer/critic_lr"] = self.critic_lr
        stats["Model/mean_policy_std"] = float(self.actor.output_std.detach().mean())
        return loss, stats

    def _regularise(self, obs, labels: torch.Tensor) -> float:
        n = int(labels.shape[0])
        batch = max(1, n // max(1, self.num_mini_batches))
        total = 0.0
        weight = self.da_weight_now
        for _ in range(self.da_updates):
            idx = torch.randint(0, n, (batch,), device=labels.device)
            pred = self.actor(obs[idx])
            loss = weight * (pred - labels[idx]).pow(2).mean()
            self.optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(self._raw_actor.parameters(), self.max_grad_norm)
            self.optimizer.step()
            total += float(loss.detach())
        return total / self.da_updates

    def save(self) -> dict:
        return {**super().save(), "num_updates": self.num_updates}

    def load(self, loaded: dict, load_cfg: dict | None = None, strict: bool = True) -> bool:
        out = super().load(loaded, load_cfg, strict)
        self.num_updates = int(loaded.get("num_updates", 0))
        # PPO.load reads the actor's rate back as the single learning rate
        self.learning_rate = self.actor_lr
        return out
