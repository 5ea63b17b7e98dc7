"""Evolution strategy, the paper's experiments, statistics, behaviour analysis, bags, the
``vsr`` CLI and the evolution node."""
