"""Learning algorithms: MAP-Elites, IT&E (M-BOA), TBR-Evolution, T-Resilience, Gaussian processes."""
