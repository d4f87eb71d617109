"""Policy learning on DemoBridge datasets: state-based behaviour cloning and ``bench policy``."""
