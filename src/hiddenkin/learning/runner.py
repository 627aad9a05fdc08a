"""Training runs: the DAgger and PPO loops, a run folder, checkpoints and exact resumption.

The algorithm and its optimisation step are ``rsl_rl``'s (:class:`~hiddenkin.learning.dagger.
DAgger` over ``Distillation``, built by the library's ``construct_algorithm`` from a config
dict); :class:`DaggerRunner` owns the loop around them, as ``rsl_rl``'s runners do, with
what a long CPU run needs that the library's runner does not give: a one-line progress bar
with an ETA, checkpoints written atomically (:mod:`hiddenkin.learning.checkpoint`, the
format) that hold the optimizer, the aggregated data, ``beta`` and the RNG state and load
with ``weights_only=True``, and resumption that continues *exactly*: at every checkpoint the
environments and the belief's generator are reseeded from the run seed and the iteration,
so a run killed and resumed takes the same steps as one that was never stopped.

Run folder::

    RUN/config.json         the resolved TrainConfig
    RUN/meta.json           git revision, versions, start time
    RUN/progress.jsonl      one line per iteration (losses, agreement, success, timing)
    RUN/tb/                 TensorBoard logs
    RUN/checkpoints/last.pt the resumable checkpoint
    RUN/policy.pt           the student alone (weights + config), a few hundred kB
"""

from __future__ import annotations

import json
import logging
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hiddenkin.learning.checkpoint import (
    POLICY_FORMAT,
    PPO_RESUME_FORMAT,
    RESUME_FORMAT,
    load_checkpoint,
    policy_checkpoint,
    save_atomic,
    student_cfg,
    student_groups,
)
from hiddenkin.learning.config import TrainConfig, config_from_dict, config_to_dict

__all__ = [
    "DaggerRunner",
    "PPORunner",
    "ppo_algorithm_cfg",
    "make_runner",
    "train_run",
    "algorithm_cfg",
]

log = logging.getLogger(__name__)


def algorithm_cfg(cfg: TrainConfig, channels: int) -> dict[str, Any]:
    """The ``rsl_rl`` configuration dict of a run (algorithm, student, teacher, groups)."""
    d = cfg.dagger
    return {
        "algorithm": {
            "class_name": "hiddenkin.learning.dagger:DAgger",
            "learning_rate": d.learning_rate,
            "max_grad_norm": d.max_grad_norm,
            "buffer_size": d.buffer_size,
            "batch_size": d.batch_size,
            "updates_per_iteration": d.updates_per_iteration,
            "beta0": d.beta0,
            "beta_decay": d.beta_decay,
            # the pull along the belief (an eighth component) weighs 1 unless told
            "action_weights": list(d.action_weights)
            + [1.0] * (cfg.actions.dim - len(d.action_weights)),
            "loss_type": "mse",
        },
        "student": student_cfg(cfg),
        "teacher": {"class_name": "hiddenkin.learning.networks:TeacherLabelModel"},
        "obs_groups": {"student": student_groups(cfg), "teacher": ["teacher"]},
        "num_steps_per_env": d.num_steps_per_env,
        "multi_gpu": None,
        "channels": channels,
    }


def _git_revision() -> str:
    try:
        here = Path(__file__).resolve().parent
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5
        )
        rev = out.stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=here,
            capture_output=True,
            text=True,
            timeout=5,
        ).stdout
        return (rev + ("+dirty" if dirty.strip() else "")) if rev else "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _timing(t0: float, t1: float) -> dict[str, float]:
    """Seconds of an iteration's rollout (``t0`` to ``t1``) and update (``t1`` to now)."""
    return {"collect_s": round(t1 - t0, 3), "learn_s": round(time.perf_counter() - t1, 3)}


def _fmt(s: float) -> str:
    s = int(max(s, 0))
    return f"{s // 3600:d}:{s % 3600 // 60:02d}:{s % 60:02d}"


class DaggerRunner:
    """Train a student by DAgger in a run folder (module docstring).

    Args:
        config: the run's configuration.
        out: the run folder (created; must be empty or hold the same run to resume).
        resume: continue from ``out/checkpoints/last.pt``.
        stream: where the progress line goes (``sys.stderr`` by default).
        rollout: step the environments in Ray actors
            (:class:`hiddenkin.learning.rollout.RolloutSpec`; ``None``: in this process).
    """

    resume_format = RESUME_FORMAT
    stage_field = "dagger"
    stage = "dagger"

    def __init__(
        self,
        config: TrainConfig,
        out: str | Path,
        *,
        resume: bool = False,
        stream=None,
        rollout=None,
    ) -> None:
        self.rollout = rollout
        if config.stage != self.stage:
            raise ValueError(
                f"{type(self).__name__} trains stage {self.stage!r}, not {config.stage!r}"
            )
        self.out = Path(out)
        self.stream = stream if stream is not None else sys.stderr
        ck_path = self.out / "checkpoints" / "last.pt"
        self.checkpoint: dict | None = None
        self._eval_env = None  # built at the first evaluate()
        if resume:
            if not ck_path.exists():
                raise FileNotFoundError(f"--resume: no checkpoint at {ck_path}")
            self.checkpoint = load_checkpoint(ck_path, self.resume_format)
            stored = config_from_dict(json.loads(self.checkpoint["config"]), stored=True)
            # a resumed run keeps its configuration; only the iteration budget may grow
            if stored.iterations != config.iterations:
                from dataclasses import replace

                part = self.stage_field
                stored = replace(
                    stored,
                    **{part: replace(getattr(stored, part), iterations=config.iterations)},
                )
            config = stored
        elif ck_path.exists():
            raise ValueError(f"{self.out} already holds a run; pass --resume or another --out")
        self.config = config
        self.out.mkdir(parents=True, exist_ok=True)
        (self.out / "config.json").write_text(json.dumps(config_to_dict(config), indent=2))
        if not resume:
            (self.out / "meta.json").write_text(
                json.dumps(
                    {
                        "git": _git_revision(),
                        "python": platform.python_version(),
                        "torch": torch.__version__,
                        "started": time.strftime("%Y-%m-%d %H:%M:%S"),
                    },
                    indent=2,
                )
            )
        self._build()

    def _build(self) -> None:
        from hiddenkin.learning.wrapper import BeliefVecEnv

        cfg = self.config
        torch.manual_seed(cfg.seed)
        if self.rollout is not None:
            from hiddenkin.learning.rollout import RolloutWorkers

            self.env = RolloutWorkers(cfg, seed=self._env_seed(0), spec=self.rollout)
        else:
            self.env = BeliefVecEnv(cfg, seed=self._env_seed(0))
        obs = self.env.get_observations()
        self._obs_example = {g: obs[g] for g in student_groups(cfg)}
        self.alg = self._make_algorithm(obs)
        self.iteration = 0
        if self.checkpoint is None:
            self._start()
            return
        ck = self.checkpoint
        self._restore(ck)
        self.iteration = int(ck["iteration"])
        torch.set_rng_state(ck["torch_rng"])
        self._truncate_progress(self.iteration)
        self.env.reset(seed=self._env_seed(self.iteration))

    # -- what a stage changes ----------------------------------------------------------------
    def _make_algorithm(self, obs):
        """The stage's ``rsl_rl`` algorithm (``self.rsl_cfg`` is its configuration)."""
        from hiddenkin.learning.dagger import DAgger

        self.rsl_cfg = algorithm_cfg(self.config, self.env.channels)
        return DAgger.construct_algorithm(obs, self.env, self.rsl_cfg, self.config.device)

    def _start(self) -> None:
        """A new run's first state beyond a fresh algorithm (none for DAgger)."""

    def _restore(self, ck: dict) -> None:
        """The algorithm's state from a resumable checkpoint."""
        self.alg.load(ck)
        self.alg.buffer.load_state_dict(ck["buffer"])

    def _resume_state(self) -> dict:
        """What a resumable checkpoint holds beyond the algorithm's own ``save()``."""
        return {"buffer": self.alg.buffer.state_dict()}

    def _iterate(self, obs) -> tuple[dict, list]:
        """One iteration's rollout and update: its metrics and the episodes that ended."""
        alg, env = self.alg, self.env
        its_eps: list = []
        t0 = time.perf_counter()
        with torch.inference_mode():
            for _ in range(self.config.dagger.num_steps_per_env):
                actions = alg.act(obs)
                obs, rewards, dones, extras = env.step(actions)
                alg.process_env_step(obs, rewards, dones, extras)
                its_eps += extras["episodes"]
        t1 = time.perf_counter()
        loss, stats = alg.update()
        return {**loss, **stats, **_timing(t0, t1)}, its_eps

    def _status(self, row: dict) -> str:
        """The stage's part of the progress line."""
        return (
            f"loss {row['behavior']:.4f} agree {row['DAgger/teacher_agreement']:.2f} "
            f"beta {row['DAgger/beta']:.2f}"
        )

    def _truncate_progress(self, iteration: int) -> None:
        """Drop the progress rows of iterations after the checkpoint (a killed run logged
        them; the resumed run takes them again)."""
        path = self.out / "progress.jsonl"
        if not path.exists():
            return
        rows = [
            line
            for line in path.read_text().splitlines()
            if line.strip() and json.loads(line).get("iteration", 0) <= iteration
        ]
        path.write_text("".join(r + "\n" for r in rows))

    def _env_seed(self, iteration: int) -> int:
        return int(self.config.seed) * 1_000_003 + iteration * 7919

    # -- checkpoints -----------------------------------------------------------------------
    def _policy_dict(self) -> dict:
        return policy_checkpoint(
            self.config,
            self.env.channels,
            self._obs_example,
            self.iteration,
            self.alg.get_policy().state_dict(),
        )

    def save(self) -> None:
        """Write ``checkpoints/last.pt`` and ``policy.pt`` (each atomically)."""
        ck = self._policy_dict()
        save_atomic(ck, self.out / "policy.pt")
        ck = {
            **ck,
            **self.alg.save(),
            "format": self.resume_format,
            **self._resume_state(),
            "torch_rng": torch.get_rng_state(),
        }
        save_atomic(ck, self.out / "checkpoints" / "last.pt")

    # -- the loop --------------------------------------------------------------------------
    def learn(self, iterations: int | None = None) -> dict:
        """Run until the stage's iteration budget (or ``iterations`` more) is done.

        Returns:
            The last iteration's metrics.
        """
        from torch.utils.tensorboard import SummaryWriter

        save_interval = getattr(self.config, self.stage_field).save_interval
        stop = self.config.iterations if iterations is None else self.iteration + int(iterations)
        writer = SummaryWriter(str(self.out / "tb"), purge_step=self.iteration)
        env = self.env
        t_start, it_start = time.perf_counter(), self.iteration
        last: dict = {}
        episodes: list = []
        try:
            while self.iteration < stop:
                if self.iteration % save_interval == 0:
                    if self.iteration > it_start or self.checkpoint is None:
                        env.reset(seed=self._env_seed(self.iteration))
                    self.save()
                obs = env.get_observations()
                self.alg.train_mode()
                metrics, its_eps = self._iterate(obs)
                self.iteration += 1
                episodes = (episodes + its_eps)[-100:]
                timing = {k: metrics.pop(k) for k in ("collect_s", "learn_s")}
                last = {
                    "iteration": self.iteration,
                    **metrics,
                    "episodes": len(its_eps),
                    "success_recent": float(np.mean([e.success for e in episodes]))
                    if episodes
                    else None,
                    **timing,
                }
                every = self.config.eval_interval
                if every and (self.iteration % every == 0 or self.iteration == stop):
                    last["Eval/success"] = self.evaluate()
                self._log(writer, last, its_eps)
                self._progress(last, t_start, it_start, stop)
            self.save()
        finally:
            writer.close()
            print(file=self.stream)
        return last

    @torch.no_grad()
    def evaluate(self) -> float:
        """Success of the policy's mean actions on ``config.eval_objects`` fixed training
        objects (episodes of the configured length that do not stop at the success line,
        as the tables score them; the same objects and seeds every time, in environments
        of their own, so that the training's own random streams are untouched)."""
        from dataclasses import replace

        from hiddenkin.learning.wrapper import BeliefVecEnv

        cfg = self.config
        n = min(cfg.env.num_envs, cfg.eval_objects)
        rng = torch.get_rng_state(), np.random.get_state()  # noqa: NPY002 (restored)
        if self._eval_env is None:
            ecfg = replace(cfg, env=replace(cfg.env, num_envs=n))
            self._eval_env = BeliefVecEnv(ecfg, seed=0, teacher=None, terminate_on_success=False)
        env = self._eval_env
        pool = len(env.venv.envs[0].pool)
        spread = np.linspace(0, pool - 1, cfg.eval_objects).round().astype(int)
        objects = [int(i) for i in spread]
        policy = self.alg.get_policy()
        was_training = policy.training
        policy.eval()
        wins = []
        for start in range(0, len(objects), n):
            batch = (objects[start : start + n] + objects[:n])[:n]  # pad the last wave
            keep = min(n, len(objects) - start)
            seeds = [1_000 + start + i for i in range(n)]
            recs = env.first_episodes(lambda td: policy(td).clamp(-1.0, 1.0), batch, seeds)
            wins += [r.success for r in recs[:keep]]
        if was_training:
            policy.train()
        torch.set_rng_state(rng[0])
        np.random.set_state(rng[1])  # noqa: NPY002 (building an env draws from it)
        return float(np.mean(wins))

    def _log(self, writer, row: dict, eps: list) -> None:
        it = self.iteration
        for k, v in row.items():
            if isinstance(v, int | float) and k != "iteration" and v is not None:
                writer.add_scalar(k if "/" in k else f"Loss/{k}", v, it)
        if eps:
            writer.add_scalar("Episode/success", float(np.mean([e.success for e in eps])), it)
            writer.add_scalar("Episode/final_entropy", float(np.mean([e.entropy for e in eps])), it)
            right = [e.estimate_type == e.joint_type for e in eps]
            writer.add_scalar("Episode/type_accuracy", float(np.mean(right)), it)
        with open(self.out / "progress.jsonl", "a") as f:
            f.write(json.dumps(row) + "\n")

    def _progress(self, row: dict, t0: float, it0: int, stop: int) -> None:
        done = self.iteration - it0
        el = time.perf_counter() - t0
        eta = el / max(done, 1) * (stop - self.iteration)
        succ = row["success_recent"]
        label = self.config.method + ("" if self.stage == "dagger" else f"/{self.stage}")
        line = (
            f"[{label}] it {self.iteration}/{stop} {_fmt(el)}<{_fmt(eta)} "
            f"{self._status(row)} success(100 eps) {'-' if succ is None else f'{succ:.2f}'}"
        )
        if row.get("Optimizer/actor_lr", 1.0) == 0:
            line += " (critic warm-up)"
        end = "\r" if getattr(self.stream, "isatty", lambda: False)() else "\n"
        print(line, end=end, file=self.stream, flush=True)

    def close(self) -> None:
        self.env.close()
        if self._eval_env is not None:
            self._eval_env.close()


def ppo_algorithm_cfg(cfg: TrainConfig, channels: int) -> dict[str, Any]:
    """The ``rsl_rl`` configuration dict of an RL fine-tuning run: the student's network as
    the actor, the same network without a distribution as the critic, which also reads the
    privileged group (an asymmetric critic: the true joint and handle; never the actor)."""
    p = cfg.ppo
    actor = algorithm_cfg(cfg, channels)["student"]
    critic = {k: v for k, v in actor.items() if k != "distribution_cfg"}
    return {
        "algorithm": {
            "class_name": "hiddenkin.learning.ppo:InfoPPO",
            "actor_lr": p.actor_lr,
            "critic_lr": p.critic_lr,
            "num_learning_epochs": p.num_learning_epochs,
            "num_mini_batches": p.num_mini_batches,
            "clip_param": p.clip_param,
            "gamma": p.gamma,
            "lam": p.lam,
            "value_loss_coef": p.value_loss_coef,
            "entropy_coef": p.entropy_coef,
            "max_grad_norm": p.max_grad_norm,
            "da_weight": p.da_weight,
            "da_decay": p.da_decay,
            "da_floor": p.da_floor,
            "da_updates": p.da_updates,
            "critic_warmup": p.critic_warmup,
            "reward_scale": p.reward_scale,
        },
        "actor": actor,
        "critic": critic,
        "obs_groups": {
            "actor": ["points", "proprio"],
            "critic": ["points", "proprio", "privileged"],
        },
        "num_steps_per_env": p.num_steps_per_env,
        "multi_gpu": None,
        "channels": channels,
    }


def _init_policy(cfg: TrainConfig) -> tuple[Path, dict]:
    """The distilled student a fine-tuning run starts from, checked against the run."""
    path = Path(cfg.ppo.init)
    if cfg.ppo.init == "shipped":
        from hiddenkin.learning.policy import shipped_policy_path

        path = shipped_policy_path()
    ck = load_checkpoint(path, POLICY_FORMAT)
    init = config_from_dict(json.loads(ck["config"]), stored=True)
    for field, have, want in (
        ("method", init.method, cfg.method),
        ("network", init.network, cfg.network),
        ("robot", init.env.robot, cfg.env.robot),
        ("num_points", init.env.num_points, cfg.env.num_points),
        ("handle_cue", init.env.handle_cue, cfg.env.handle_cue),
        ("stall_memory", init.env.stall_memory, cfg.env.stall_memory),
        ("stall_source", init.env.stall_source, cfg.env.stall_source),
    ):
        if have != want:
            raise ValueError(f"--init {path}: its student has {field}={have!r}, this run {want!r}")
    return path, ck


class PPORunner(DaggerRunner):
    """Fine-tune a distilled student with PPO and the information reward, in a run folder
    laid out as :class:`DaggerRunner`'s (``meta.json`` also names the initial student).

    The actor starts from ``config.ppo.init``; the critic is new. Each iteration: every
    environment takes ``num_steps_per_env`` steps of the stochastic actor, GAE returns,
    the PPO epochs and the teacher regression (:class:`~hiddenkin.learning.ppo.InfoPPO`).
    Checkpoints hold the actor, the critic, the optimizer, the reward's running scale and
    the RNG; resumption reseeds the environments as DAgger's does, so it is exact too.
    """

    resume_format = PPO_RESUME_FORMAT
    stage_field = "ppo"
    stage = "ppo"

    def _make_algorithm(self, obs):
        from hiddenkin.learning.ppo import InfoPPO

        self.rsl_cfg = ppo_algorithm_cfg(self.config, self.env.channels)
        return InfoPPO.construct_algorithm(obs, self.env, self.rsl_cfg, self.config.device)

    def _start(self) -> None:
        path, init = _init_policy(self.config)
        try:
            self.alg.get_policy().load_state_dict(init["student_state_dict"])
        except RuntimeError as e:
            raise ValueError(f"--init {path} does not fit this run's actor: {e}") from None
        meta = json.loads((self.out / "meta.json").read_text())
        meta["init"] = {"path": str(path), "iteration": int(init.get("iteration", 0))}
        (self.out / "meta.json").write_text(json.dumps(meta, indent=2))

    def _restore(self, ck: dict) -> None:
        self.alg.load(ck, None, True)
        if self.env.info_scale is not None and ck.get("info_scale"):
            self.env.info_scale.load_state_dict(ck["info_scale"])

    def _resume_state(self) -> dict:
        scale = self.env.info_scale
        return {"info_scale": scale.state_dict() if scale is not None else {}}

    def _iterate(self, obs) -> tuple[dict, list]:
        alg, env = self.alg, self.env
        n = self.config.ppo.num_steps_per_env
        its_eps: list = []
        reward_sum = 0.0
        terms: dict[str, float] = {}
        t0 = time.perf_counter()
        with torch.inference_mode():
            for _ in range(n):
                actions = alg.act(obs)
                obs, rewards, dones, extras = env.step(actions)
                alg.process_env_step(obs, rewards, dones, extras)
                its_eps += extras["episodes"]
                reward_sum += float(rewards.mean())
                for k, v in extras["terms"].items():
                    terms[k] = terms.get(k, 0.0) + float(np.mean(v))
            alg.compute_returns(obs)
        t1 = time.perf_counter()
        loss, stats = alg.update()
        return {
            **{k: float(v) for k, v in loss.items()},
            **stats,
            "reward": reward_sum / n,
            **{f"Reward/{k}": v / n for k, v in terms.items()},
            **_timing(t0, t1),
        }, its_eps

    def _status(self, row: dict) -> str:
        return (
            f"reward {row['reward']:.3f} info {row.get('Reward/info_gain', 0.0):+.3f} "
            f"value {row.get('value', float('nan')):.3f}"
        )


def make_runner(config: TrainConfig, out: str | Path, **kw) -> DaggerRunner:
    """The runner of the configuration's stage."""
    return (PPORunner if config.stage == "ppo" else DaggerRunner)(config, out, **kw)


def train_run(config: TrainConfig, out: str | Path, *, stream=None) -> tuple[Path, str]:
    """Bring the run in ``out`` to ``config``'s iteration budget, whatever state it is in.

    A finished run (its ``policy.pt`` at the budget) is reused as it is, a killed one
    resumed from its checkpoint, an empty folder started. An existing run of another
    method, seed, robot or preset is refused rather than reused.

    Returns:
        ``(policy path, what was done)``, the latter ``"reused"``, ``"resumed"`` or
        ``"trained"``.
    """
    out = Path(out)
    policy, ck = out / "policy.pt", out / "checkpoints" / "last.pt"
    if ck.exists():
        stored = config_from_dict(json.loads(load_checkpoint(ck)["config"]), stored=True)
        for field, have, want in (
            ("stage", stored.stage, config.stage),
            ("method", stored.method, config.method),
            ("seed", stored.seed, config.seed),
            ("preset", stored.preset, config.preset),
            ("robot", stored.env.robot, config.env.robot),
        ):
            if have != want:
                raise ValueError(
                    f"{out} holds a run with {field}={have!r}, not {want!r}; use another folder"
                )
        if policy.exists():
            done = int(load_checkpoint(policy, POLICY_FORMAT).get("iteration", 0))
            if done >= config.iterations:
                return policy, "reused"
    resume = ck.exists()
    runner = make_runner(config, out, resume=resume, stream=stream)
    try:
        runner.learn()
    finally:
        runner.close()
    return policy, "resumed" if resume else "trained"
