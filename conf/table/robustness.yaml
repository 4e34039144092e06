# @package _global_
# The robustness table as a multirun: one job per row experiment (src/wild_drive/tables/spec.py) and seed. Each job trains its
# experiment from the seed's encoder stage and runs the evaluations the table's rows name (docs/tables.md):
#   python -m wild_drive.train --multirun +table=robustness seed=0,1,2
table:
  name: robustness
  evaluations: null   # null: every evaluation the table names; [clean]: those only (the other rows stay "not run")
  eval_overrides: []  # Hydra overrides of every evaluation, e.g. ["bertscore.model=PATH"]
hydra:
  sweep:
    dir: ${paths.log_dir}/tables  # every table's runs in one folder: a row of several tables trains once; reruns resume
    subdir: jobs/${table.name}/seed${seed}_${hydra.runtime.choices.experiment}
  sweeper:
    params:
      +experiment: ${table_experiments:${table.name},${table.evaluations}}
