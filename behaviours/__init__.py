"""earthcut.behaviours: the leaves of the task tree, and the decorators it needs beyond py_trees.

Every leaf is a :class:`~earthcut.behaviours.leaf.Leaf` registered under the
``earthcut.behaviours`` entry-point group, one small module per family:
``generic`` (waits, blackboard checks), ``preflight``, ``safety``, ``workspace``,
``mapping``, ``state_estimate``, ``base_moves``, ``plan_cycle``, ``phases``, ``inspection``,
``report``. Leaves whose behaviour comes
with a later issue are declared as :class:`~earthcut.behaviours.leaf.Unbuilt` (name,
ports, config, issue): they fail on their first tick and say so.
"""
