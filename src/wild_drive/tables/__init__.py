"""The paper's tables from runs: ``spec`` (rows and columns), ``suite`` (the restartable runs behind them), ``collect``
(reports -> mean +- std per row), ``write`` (CSV, Markdown, LaTeX, a plot), ``statistics`` (the OR-C2P data table).
``python -m wild_drive.tables.suite`` runs tables; ``python -m wild_drive.tables`` writes them from a runs folder."""
