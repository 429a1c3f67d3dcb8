# Two of the recipe's settings searched at a short budget: the actors' learning rate in the RL
# phase and the imitation term's floor. Every trial flies the same run seed, so trials differ by
# their settings only; each is scored on validation episodes (seeds 10000..).
#
#   hgam-fly sweep benchmarks/sweep-recipe.yaml --out runs/sweep-recipe
#
# (The exploration noise's start, noise_start, is no setting to search at recipe budgets: its
# decay counts from the run's first env step and ends before the imitation phase does, so the RL
# phase always explores at noise_end; a sweep over it gives identical trials.)
profile: paper-2m1c
algo: hgam
budget: 60000
trials: 8
seed: 0
validations: 3
validation_episodes: 32
search: optuna
early_stopping: {grace: 2, reduction_factor: 2}
cpus_per_trial: 1
space:
  ddpg.lr_actor: {loguniform: [2.0e-5, 5.0e-4]}
  bc_floor: {choice: [0.0, 0.05, 0.1, 0.2, 0.3]}
