"""Agent-side algorithms (estimation, backstepping, DMPC/ACO, QP) and the agent loop."""
