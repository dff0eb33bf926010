"""The paper's own MPC solver (section VI-B): iLQR with an augmented Lagrangian for the limits.

The plugin is :class:`earthcut.plugins.mpc.ilqr_al.IlqrAlMpc` (entry point ``ilqr_al``);
this package holds its parts: ``config`` (settings), ``inputs`` (the controls: valve
references in a box, and the velocities they give), ``terms`` (cost and constraint rows,
values and Gauss-Newton derivatives for every step at once), ``backward`` (iLQR's
backward and forward passes with bounded controls), ``solver`` (the iLQR iterations
inside the augmented-Lagrangian outer loop, with warm start) and ``kkt`` (the same LQ
step as one banded KKT solve, the backward pass's independent check). See docs/mpc.md.
"""
