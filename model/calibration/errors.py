"""What can be wrong with a capture, said so that the person holding the board knows what to do next."""

from __future__ import annotations


class CalibrationError(ValueError):
    """A capture that cannot give a trustworthy calibration; ``problem`` names which check failed
    (``too_few_views``, ``board_out_of_view``, ``poor_conditioning``, ``mismatched_capture``; for a LiDAR
    ``board_not_found``, ``board_not_planar``; over the boom angle ``too_few_angles``, ``missing_reference``
    (no swing or stick sweep to fix the offset against), ``board_moved``)."""

    def __init__(self, problem: str, message: str):
        super().__init__(message)
        self.problem = problem
        self.message = message


__all__ = ["CalibrationError"]
