"""Learning agents: MADDPG (en-route pairs) and DGN (multi-UAV compound conflicts).

Agents know spaces, arrays and tensors; they never import the environments.
"""
