"""The paper's experiments: campaign specs and scales, execution,
re-assessment, statistics, figures.

``specs`` is data only (which runs a campaign has, at which scale); ``reassess`` re-runs a best
genome on new terrains or with other pruning; ``static`` is the disembodied §5.1 study; ``stats``
and ``figures`` turn rows into tests and plots; ``reports`` aggregates a campaign's runs;
``campaigns`` executes a campaign (local workers or Dask) and resumes it after an interruption.
"""
