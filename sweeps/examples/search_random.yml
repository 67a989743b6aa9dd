# Random search over CMA-ES settings of the structured controller's direct policy search
# (agents.search.cmaes.search), 8 trials; result JSONs in runs/sweep-cmaes/trial-NNN.json.
#   mr-isolation sweep sweeps/examples/search_random.yml --ray --out runs/sweep-cmaes.csv
kind: search
search: random
samples: 8
seed: 0
fixed:
  generations: 36
  val_every: 3
  out_dir: runs/sweep-cmaes
axes:
  seed: {randint: [0, 1000]}
  sigma0: {loguniform: [0.1, 0.5]}
  popsize: [8, 10, 12]
