# Two of the recipe's settings searched at a short budget: the exploration noise at the start of
# the RL phase and the imitation term's floor. Every trial flies the same run seed, so trials
# differ by their settings only; each is scored on validation episodes (seeds 10000..).
#
#   hgam-fly sweep benchmarks/sweep-recipe.yaml --ray --out runs/sweep-recipe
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
  noise_start: {uniform: [0.05, 0.5]}
  bc_floor: {choice: [0.0, 0.05, 0.1, 0.2, 0.3]}
