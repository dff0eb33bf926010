"""A third-party MPC plugin that raises on its first step: the sweep's deliberately broken run.

Installed for a test by putting this folder on ``PYTHONPATH``: the ``.dist-info`` beside it
declares the entry points (``earthcut.mpc`` ``broken``), as ``pip install`` of a real plugin
package would, so ``earthcut run`` in any process finds it by name.
"""

from __future__ import annotations

from earthcut.plugins.mpc.osqp_mpc import OsqpMpc


class RaisingMpc(OsqpMpc):
    """``osqp`` until the first tracking step, which raises."""

    name = "broken"

    def step(self, *args, **kwargs):
        raise RuntimeError("deliberately broken: this plugin raises on every step")
