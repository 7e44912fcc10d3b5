# PPO settings of the project's operators for rl-zoo3 (the values of agents.training.TrainSpec,
# the ones `shared-env train` uses):
#
#   python -m rl_zoo3.train --algo ppo --env shared_env/SharedControl-v1 \
#       --gym-packages shared_env --num-threads 1 -conf hyperparams/ppo.yml
#
# --num-threads 1: torch on one thread is several times faster than its default on small MLPs.
# vec_env_wrapper: rl-zoo3 builds n_envs single envs in a DummyVecEnv; agents.sb3.BatchedVecEnv
# steps one batched env of the same size and configuration in its place (one kernel call per
# step), and keeps rl-zoo3's monitor files, evaluation and success rate. Remove the line to
# step the single envs.
# The default (cooperative-like) env: harmonic filter, operator reward. Other kinds set
# env_kwargs (a YAML mapping), e.g. filter: none (cooperative) or reward: adversary
# (adversary).
shared_env/SharedControl-v1:
  n_envs: 16
  vec_env_wrapper: agents.sb3.BatchedVecEnv
  n_timesteps: !!float 3e5
  policy: "MlpPolicy"
  n_steps: 256
  batch_size: 1024
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0)"
  env_kwargs:
    config:
      guarantees: ignore
