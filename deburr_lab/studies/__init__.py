"""Case studies that run the whole method on a simulated part (the fork of the paper's Figs. 11-12,
a machined edge, a gate), kept out of the core."""
