"""Zhu 2017: consensus formation keeping of planes on a path (docs/methods/zhu2017_consensus.md).

config.py declares the mission's `planner: {type: consensus}` section; graph.py the directed graph
and the convergence condition; path.py the route as lines, turn arcs and a circle; guidance.py
the path guidance (the reference states); consensus.py the coordination variables, the
second-order consensus and its orders; planner.py the Planner adapter.
"""
