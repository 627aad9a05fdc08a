"""The learned policy: belief in the loop, the point-cloud student, DAgger, PPO, runs.

- :mod:`~hiddenkin.learning.actions`: the bounded end-effector delta the policy outputs.
- :mod:`~hiddenkin.learning.config`: typed run configuration and the ``cpu`` / ``paper``
  presets.
- :mod:`~hiddenkin.learning.observation`: the policy's observation O'_t (cloud + flow,
  proprioception with the handle cue and the stall memory, the latent variant's history).
- :mod:`~hiddenkin.learning.wrapper`: the vector env with a belief per environment that
  serves it, as an ``rsl_rl`` ``VecEnv`` (rewards, teacher labels, episode records).
- :mod:`~hiddenkin.learning.networks`: the PointNet student (Gaussian actor) and critic.
- :mod:`~hiddenkin.learning.dagger`: DAgger on ``rsl_rl``'s distillation algorithm.
- :mod:`~hiddenkin.learning.ppo`: RL fine-tuning on ``rsl_rl``'s PPO with the information
  reward and the teacher as a regulariser.
- :mod:`~hiddenkin.learning.runner`: the training loops (DAgger, PPO), exact resumption.
- :mod:`~hiddenkin.learning.checkpoint`: the checkpoint format, atomic writes, safe loads.
- :mod:`~hiddenkin.learning.policy`: a trained student as a controller.
"""
