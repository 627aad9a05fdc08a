"""DAgger on ``rsl_rl``'s distillation algorithm: beta-mixing and an aggregated data set.

``rsl_rl.algorithms.Distillation`` already runs the DAgger loop of the paper's Eq. dagger:
the student acts, the teacher labels the observations the student reached, the student
regresses the labels (Adam, the library's loss and gradient clipping). :class:`DAgger`
extends it where DAgger proper differs:

- **beta-mixing**: with probability ``beta`` (per environment and step, decaying per
  iteration) the teacher's action is executed instead of the student's sample, so the
  first rollouts reach the states an opening passes through;
- **aggregation**: every rollout's (observation, label) pairs join a bounded buffer
  (oldest dropped first), and each update draws minibatches from all of it, rather than
  from the last rollout only. Points are kept in float16 (half the memory; the cloud's
  coordinates are millimetre-exact at that precision within a few metres).

For the ``latent`` variant (a student with ``latent_matching``), each minibatch step also
minimises the latent-matching term, logged beside the behaviour loss.

With ``action_weights`` other than all ones, the behaviour loss weighs each action
component's squared error (``DaggerConfig.action_weights``) instead of the library's mean
squared error.

It logs the behaviour loss and the teacher agreement: the share of samples whose every
action component is within 0.1 (of the [-1, 1] box) of the label, and the share whose
gripper command has the label's sign.
"""

from __future__ import annotations

import torch
from rsl_rl.algorithms import Distillation

__all__ = ["DAgger", "AggregateBuffer", "CPU_POINTS_PER_PASS"]

CPU_POINTS_PER_PASS = 2**20
"""Cloud points per forward/backward pass of a DAgger minibatch on the CPU (about 4 GB of
activations at the paper's point widths); a larger minibatch is split (:meth:`DAgger._passes`)."""


class AggregateBuffer:
    """A ring buffer of observation groups and labels.

    Args:
        capacity: samples kept.
    """

    def __init__(self, capacity: int) -> None:
        self.capacity = int(capacity)
        self.data: dict[str, torch.Tensor] = {}
        self.size = 0
        self.cursor = 0

    def add(self, groups: dict[str, torch.Tensor], labels: torch.Tensor) -> None:
        """Append ``B`` samples: ``groups`` of ``(B, ...)`` and ``labels`` ``(B, A)``."""
        items = {**groups, "_labels": labels}
        b = int(labels.shape[0])
        if not self.data:
            for k, v in items.items():
                dt = torch.float16 if v.ndim == 3 and v.is_floating_point() else v.dtype
                # empty, not zeros: only the rows written are ever read (sample draws below
                # size), so the memory is taken as the buffer fills
                self.data[k] = torch.empty(self.capacity, *v.shape[1:], dtype=dt)
        idx = (self.cursor + torch.arange(b)) % self.capacity
        for k, v in items.items():
            self.data[k][idx] = v.detach().to("cpu", self.data[k].dtype)
        self.cursor = int((self.cursor + b) % self.capacity)
        self.size = min(self.capacity, self.size + b)

    def sample(self, batch: int, device: torch.device | str) -> tuple[dict, torch.Tensor]:
        """A minibatch drawn uniformly (with replacement) by the global torch RNG."""
        idx = torch.randint(0, self.size, (batch,))
        out = {
            k: v[idx].to(device, torch.float32 if v.is_floating_point() else v.dtype)
            for k, v in self.data.items()
        }
        labels = out.pop("_labels")
        return out, labels

    def state_dict(self) -> dict:
        return {
            "data": self.data,
            "size": self.size,
            "cursor": self.cursor,
            "capacity": self.capacity,
        }

    def load_state_dict(self, state: dict) -> None:
        if int(state["capacity"]) != self.capacity:
            raise ValueError(
                f"buffer capacity {state['capacity']} in the checkpoint, {self.capacity} here"
            )
        self.data = dict(state["data"])
        self.size = int(state["size"])
        self.cursor = int(state["cursor"])


class DAgger(Distillation):
    """Distillation with beta-mixing and an aggregated buffer (module docstring).

    Args:
        student, teacher, storage: as for ``Distillation``.
        buffer_size: samples aggregated.
        batch_size: samples per minibatch.
        updates_per_iteration: minibatch steps per ``update``.
        beta0: teacher-execution probability at the first iteration.
        beta_decay: factor applied to ``beta`` after every update.
        action_weights: per-component weights of the squared error (None or all ones:
            the library's loss).
        **kwargs: ``Distillation`` settings (``learning_rate``, ``max_grad_norm``, ...).
    """

    def __init__(
        self,
        student,
        teacher,
        storage,
        *,
        buffer_size: int = 16384,
        batch_size: int = 256,
        updates_per_iteration: int = 8,
        beta0: float = 1.0,
        beta_decay: float = 0.95,
        action_weights: list[float] | None = None,
        **kwargs,
    ) -> None:
        kwargs.setdefault("gradient_length", 1)
        super().__init__(student, teacher, storage, **kwargs)
        self.teacher_loaded = True  # the labels come from the environment
        self.buffer = AggregateBuffer(buffer_size)
        self.batch_size = int(batch_size)
        self.updates_per_iteration = int(updates_per_iteration)
        self.beta = float(beta0)
        self.beta_decay = float(beta_decay)
        w = None if action_weights is None else torch.as_tensor(action_weights, dtype=torch.float32)
        self.action_weights = None if w is None or bool((w == 1).all()) else w.to(self.device)

    def act(self, obs):
        """Sample the student, label with the teacher, execute the beta-mixture."""
        student = self.student(obs, stochastic_output=True).detach()
        label = self.teacher(obs).detach()
        if self.beta > 0:
            use = torch.rand(student.shape[0], 1, device=student.device) < self.beta
            executed = torch.where(use, label, student)
        else:
            executed = student
        self.transition.actions = executed
        self.transition.privileged_actions = label
        self.transition.observations = obs
        return executed

    def behaviour_loss(self, actions: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """The regression loss of ``(B, 7)`` actions on their labels (module docstring)."""
        if self.action_weights is None:
            return self.loss_fn(actions, target)
        return ((actions - target) ** 2 * self.action_weights).mean()

    def _passes(self, obs: dict, batch: int) -> list:
        """The slices of a minibatch that go through the student one pass each: the whole
        minibatch (``[None]``) unless, on the CPU, its clouds exceed
        :data:`CPU_POINTS_PER_PASS` points (the paper preset's 1024 x 4000 would hold ~15 GB
        of activations); then passes of at most that many points, their gradients summed
        with each pass's share of the minibatch as weight (the same mean loss)."""
        if torch.device(self.device).type != "cpu":
            return [None]
        points = max((int(v.shape[1]) for v in obs.values() if v.ndim == 3), default=1)
        step = max(1, CPU_POINTS_PER_PASS // max(points, 1))
        if batch <= step:
            return [None]
        return [slice(i, min(i + step, batch)) for i in range(0, batch, step)]

    def update(self) -> tuple[dict[str, float], dict[str, float]]:
        """Aggregate the rollout, then ``updates_per_iteration`` minibatch steps on all of it."""
        self.num_updates += 1
        st = self.storage
        groups = {g: st.observations[g].flatten(0, 1) for g in self.student.obs_groups}
        labels = st.privileged_actions.flatten(0, 1)
        self.buffer.add(groups, labels)
        total, agree, grip, matching = 0.0, 0.0, 0.0, 0.0
        latent = hasattr(self.student, "latent_matching")  # the latent variant
        for _ in range(self.updates_per_iteration):
            obs, target = self.buffer.sample(self.batch_size, self.device)
            self.optimizer.zero_grad()
            b = int(target.shape[0])
            for sl in self._passes(obs, b):
                part = obs if sl is None else {k: v[sl] for k, v in obs.items()}
                goal = target if sl is None else target[sl]
                w = 1.0 if sl is None else (sl.stop - sl.start) / b
                actions = self.student(part)
                behaviour = self.behaviour_loss(actions, goal)
                loss = behaviour
                if latent:
                    match = self.student.latent_matching(part)
                    matching += w * float(match.detach())
                    loss = behaviour + match
                (loss if sl is None else loss * w).backward()
                with torch.no_grad():
                    total += w * float(behaviour)
                    agree += w * float(((actions - goal).abs() <= 0.1).all(-1).float().mean())
                    grip += w * float(((actions[:, -1] > 0) == (goal[:, -1] > 0)).float().mean())
            if self.max_grad_norm:
                torch.nn.utils.clip_grad_norm_(self.student.parameters(), self.max_grad_norm)
            self.optimizer.step()
        n = self.updates_per_iteration
        self.student.update_normalization(st.observations.flatten(0, 1))
        st.clear()
        stats = {
            "Optimizer/learning_rate": self.learning_rate,
            "DAgger/beta": self.beta,
            "DAgger/teacher_agreement": agree / n,
            "DAgger/gripper_agreement": grip / n,
            "DAgger/buffer": float(self.buffer.size),
        }
        if self.student.distribution is not None:
            stats["Model/mean_policy_std"] = float(self.student.output_std.mean())
        self.beta *= self.beta_decay
        losses = {"behavior": total / n}
        if latent:
            losses["latent_matching"] = matching / n
        return losses, stats

    def save(self) -> dict:
        out = super().save()
        out.pop("teacher_state_dict", None)  # the teacher has no parameters
        out["beta"] = self.beta
        return out

    def load(self, loaded: dict, load_cfg: dict | None = None, strict: bool = True) -> bool:
        self._raw_student.load_state_dict(loaded["student_state_dict"], strict=strict)
        if "optimizer_state_dict" in loaded and (load_cfg or {}).get("optimizer", True):
            self.optimizer.load_state_dict(loaded["optimizer_state_dict"])
        self.beta = float(loaded.get("beta", self.beta))
        return True
