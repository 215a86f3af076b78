"""Robots: the simulated G1 with Wuji hands, the TWIST2 low-level controller, real-robot bridges."""
