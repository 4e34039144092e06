"""The paper's tables from runs: ``spec`` (rows and columns), ``protocol`` (the pieces behind them: encoder stage,
trainings, evaluations, made once under file locks), ``suite`` (them all in one process), ``multirun`` (a table as a
Hydra multirun, one job per experiment and seed), ``collect`` (reports -> mean +- std per row), ``write`` (CSV,
Markdown, LaTeX, a plot), ``statistics`` (the OR-C2P data table). ``python -m wild_drive.tables.suite`` or ``python -m
wild_drive.train --multirun +table=NAME`` runs tables; ``python -m wild_drive.tables`` writes them from a runs folder."""
