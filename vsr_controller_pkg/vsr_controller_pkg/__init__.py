"""Neural controllers (MLP, centralized and distributed) with synaptic pruning; controller nodes."""
