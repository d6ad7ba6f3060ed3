# PPO hyperparameters in RL Zoo format, keyed by env id (rl_zoo3.train --algo ppo
# --env AscentEnv-v0 --gym-packages ascent_gym.envs reads the AscentEnv-v0 block once its
# ascent-gym key behaviour_cloning: is removed: RL Zoo trains PPO alone).
# Loaded with yaml.safe_load only; values are plain data, and the only code they may name is
# ascent_gym.agents.callbacks.* (callback:) and ascent_gym.agents.action_hold.HoldActionEnv
# (env_wrapper:), which experiments/training/train.py checks.
#
# The plain agent is warm-started by imitation (behaviour_cloning:, agents/behaviour_cloning.py,
# not an RL Zoo key): UPFG, a training-time teacher only, flies 200 dispersed training episodes
# with 0.01 (0.9 deg) of noise on its held decisions, then 5 DAgger rounds (the learner flies,
# UPFG labels its states) of 200 episodes each; the actor's mean is fitted by a Huber loss
# (60 epochs a round), and VecNormalize keeps the fit's statistics, frozen. PPO then fine-tunes
# with small steps (lr 1e-6 decaying to 0, gSDE exp(-7) to exp(-8)), the actor held fixed for
# the first 30 % while the critic learns (critic_warmup). Fine-tuning kept the clone's median
# but did not improve it (agents/pretrained/README.md). The agent decides every 5 s and every
# 1 s once its time to go is under 20 s (HoldActionEnv; UPFG flown on that schedule misses by
# 9 m median, as at 1 s, and by 99 m on 5 s alone). n_timesteps counts decisions. ascent train
# flies the hold on the native vector env (agents/sb3_vec.py: the same transitions as
# DummyVecEnv over HoldActionEnv, faster); the key vec_env: dummy (train.py's, not RL Zoo's:
# give it as a run override) asks for DummyVecEnv.
# Without behaviour_cloning (PPO from scratch) the agent plateaued at 1.7 km: it needed 5 s
# decisions only, gSDE annealed from exp(-3.5) to exp(-5) over half of 1.6 M decisions, lr
# lin_1e-4 and log_std_init -3.5 (the settings of the previous shipped agent). There n_envs
# stayed 32 x n_steps 128: more envs ran faster per decision but, trained 0.8 M decisions
# (seed 0), none learned as well (best selection median, km; 32 x 128: 12.0 and still falling):
# 64 x 64: 10.8 at 0.35 M, then 109 by the end; 128 x 32: 61; 128 x 64 (batch 2048): 13.5, then
# 35; 64 x 128: 31, then 110; 128 x 128: 17, then 51. Seed 1: 32 x 128 11.9, 64 x 64 76.
# An optional jump_start: {max_fraction, min_fraction, end_fraction} block (agents/curriculum.py)
# lets the mass-law fly a drawn first part of each training episode, annealed to zero (it then
# trains on DummyVecEnv); it is off here: it did not beat the plain agent.
AscentEnv-v0:
  n_envs: 128
  n_timesteps: !!float 4e5
  policy: MlpPolicy
  env_wrapper:
    - ascent_gym.agents.action_hold.HoldActionEnv:
        decision_interval_s: 5.0
        fine_interval_s: 1.0
        fine_time_to_go_s: 20.0
  behaviour_cloning:
    expert: upfg
    episodes: 200
    dagger_rounds: 5
    noise: 0.01
    epochs: 60
    learning_rate: !!float 1e-3
    batch_size: 256
    huber_delta: 0.01
    critic_warmup: 0.3
  n_steps: 128
  batch_size: 4096
  n_epochs: 5
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: lin_1e-6
  clip_range: 0.2
  target_kl: 0.02
  ent_coef: 0.0
  use_sde: true
  sde_sample_freq: -1
  normalize: true
  policy_kwargs:
    log_std_init: -7.0
    net_arch: [64, 64]
  callback:
    - ascent_gym.agents.callbacks.ExplorationSchedule:
        final_log_std: -8.0
        end_fraction: 0.5

# ascent-gym's residual agent (not an RL Zoo key): PPO corrects the mass-law guidance by
# residual_scale * a (action units: 1 = the pitch limit, so 0.01 = 0.9 deg) while the
# guidance's time to go is under residual_window_s (agents/residual.py). Episodes are ~20
# decisions, hence the shorter horizon (gamma, gae_lambda).
ascent-gym-residual:
  n_envs: 16
  n_timesteps: !!float 1.5e5
  policy: MlpPolicy
  n_steps: 64
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: lin_3e-4
  clip_range: 0.2
  ent_coef: 0.0
  normalize: true
  residual_scale: 0.01
  residual_window_s: 20.0
  policy_kwargs:
    log_std_init: -1.0
    net_arch: [64, 64]
  callback:
    - ascent_gym.agents.callbacks.ZeroInitialAction
    - ascent_gym.agents.callbacks.ExplorationSchedule:
        final_log_std: -3.0

# The 3-D task (Ascent3DEnv-v0: pitch and yaw, 11 observations): the planar AscentEnv-v0
# block (5 s decisions, gSDE annealed, small steps), with the agent's yaw output spanning
# yaw_authority_rad (0.035 = 2 deg) instead of the env's 20 deg yaw limit: at 20 deg a small
# bias in the output yawed the plane away by 1.3 deg (agents/pretrained/README.md).
Ascent3DEnv-v0:
  n_envs: 32
  n_timesteps: !!float 4e6
  yaw_authority_rad: 0.035
  policy: MlpPolicy
  env_wrapper:
    - ascent_gym.agents.action_hold.HoldActionEnv:
        decision_interval_s: 5.0
  n_steps: 128
  batch_size: 1024
  n_epochs: 5
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: lin_1e-4
  clip_range: 0.2
  target_kl: 0.02
  ent_coef: 0.0
  use_sde: true
  sde_sample_freq: -1
  normalize: true
  policy_kwargs:
    log_std_init: -3.5
    net_arch: [64, 64]
  callback:
    - ascent_gym.agents.callbacks.ExplorationSchedule:
        final_log_std: -5.0
        end_fraction: 0.5

# ascent-gym's 3-D residual agent: PPO corrects UPFG's pitch and yaw by residual_scale * a
# (action units: 0.002 = 0.18 deg of pitch, 0.04 deg of yaw at the default 20 deg yaw limit)
# while UPFG's time to go is under residual_window_s. Otherwise the planar residual block; the
# scale is a fifth of the planar agent's because UPFG misses by metres on falcon9-iss (median
# 9 m dispersed), where the mass-law missed by 130 m.
ascent-gym-residual-3d:
  n_envs: 16
  n_timesteps: !!float 9.6e4
  policy: MlpPolicy
  n_steps: 64
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: lin_3e-4
  clip_range: 0.2
  ent_coef: 0.0
  normalize: true
  residual_scale: 0.002
  residual_window_s: 20.0
  residual_base: upfg
  policy_kwargs:
    log_std_init: -1.0
    net_arch: [64, 64]
  callback:
    - ascent_gym.agents.callbacks.ZeroInitialAction
    - ascent_gym.agents.callbacks.ExplorationSchedule:
        final_log_std: -3.0

# ascent-gym's planar residual agent over UPFG on falcon9-leo200-actuator (the flown attitude
# lags the command by 16 s and turns at most 0.005 rad/s; UPFG assumes an ideal actuator and
# misses by ~0.8 km, a third of its episodes by more than 1 km). The planar residual block with
# UPFG as the base and the mass-law agent's scale (0.01 = 0.9 deg): a constant residual of 0.3
# over the 20 s window already brings UPFG's miss to ~0.2 km (40 episodes), so both suffice.
# fault_randomization (training only, agents/fault_randomization.py): each episode's lag is
# drawn from the list (the scenario's rate limit kept), 0 s the ideal actuator, so the agent
# learns not to correct where UPFG needs no help. 20 s is left out: with it in the list the
# agent learnt the track more slowly (seed 0 at 24 k decisions, 50 selection episodes: median
# 0.71 km against 0.56 km). observation_history: 4 (agents/history.py): the network reads its
# last 4 decisions' observations, from which it can tell the lag (one observation holds the
# last command, not the flown attitude); without it the agent flew the track as well but made
# much the same correction at every lag, worse at 0-8 s (agents/pretrained/README.md).
ascent-gym-residual-actuator:
  n_envs: 16
  n_timesteps: !!float 1.6e5
  policy: MlpPolicy
  n_steps: 64
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: lin_3e-4
  clip_range: 0.2
  ent_coef: 0.0
  normalize: true
  residual_scale: 0.01
  residual_window_s: 20.0
  residual_base: upfg
  fault_randomization:
    attitude_lag_s: [0.0, 4.0, 8.0, 12.0, 16.0]
  observation_history: 4
  policy_kwargs:
    log_std_init: -1.0
    net_arch: [64, 64]
  callback:
    - ascent_gym.agents.callbacks.ZeroInitialAction
    - ascent_gym.agents.callbacks.ExplorationSchedule:
        final_log_std: -3.0
