# The RL baselines (issue 16): PPO and SAC on the training mixture (gridmpc_env.mixture:
# the safety family and the five hard families with both TV bound presets), per EV model,
# three training seeds each. Hyperparameters: agents/train.py HYPERPARAMETERS (rl-zoo's,
# with the changes it lists). Validation: the held-out seeds 100000.. of the mixture;
# the benchmark's seeds (0.., 1000.., 4000..) are never trained or selected on.
# Run: python scripts/train_baselines.py --jobs 2 (resumes unfinished runs), then
#      python scripts/train_baselines.py --report, and --select --algos ppo,sac
scenario: mixture
out: models/runs
ego_models: [point_mass, bicycle]
seeds: [0, 1, 2]
eval_episodes: 50
algos:
  ppo: {timesteps: 1000000, eval_freq: 50000}
  # SAC's 300k, the budget first planned, had not flattened on the mixture: seed 0 of the point
  # mass rose from 33 to 59 in validation return over 300k (docs/results/rl_pilots); PPO's 1M had, from
  # 250k on (models/runs/ppo_point_mass_seed0.png)
  sac: {timesteps: 1000000, eval_freq: 50000}
  # sb3-contrib's TQC, first a one-seed pilot (point mass, seed 0) against SAC at equal steps:
  # from 200k to 400k steps its validation return was above every SAC seed's
  # (docs/results/tqc_pilot.md), so its other seeds and the bicycle train too. It joins the
  # committed baselines only if it beats both over the whole budget (issue 16).
  # Decision rule, declared at 750k steps (before the 1M result): the pilot goes on to its
  # other seeds only if its best validation return over the 1M budget is above the best of
  # every SAC seed of the point mass (69.8, 74.7, 71.9); else it is within SAC's seed spread
  # and stops there. With three seeds, TQC replaces SAC only if its mean best return is above
  # SAC's mean and its collision rate at the best checkpoint is not higher.
  # At 1M: best 74.82 at 800k against SAC's 74.74, passed by 0.07 (docs/rl.md): the point
  # mass's seeds 1 and 2 train next; the bicycle's wait for their decision (ego_models below).
  # `challenges: sac` makes --report apply that three-seed rule (scripts/train_baselines.py verdicts).
  # Three seeds (--report, models/runs/training.md): best return 77.0 against SAC's 72.1, but
  # 14.0 % collisions at those bests against 12.0 %: TQC does not replace SAC, and the bicycle's
  # TQC runs are not trained (docs/rl.md, "TQC's three seeds").
  tqc: {timesteps: 1000000, eval_freq: 50000, ego_models: [point_mass], challenges: sac}
