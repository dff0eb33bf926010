"""The command-line parsers of ``earthcut stop|pause|resume-run|operator`` (their handlers: :mod:`.operator_cli`).

Apart from the handlers so that building ``earthcut``'s parser imports nothing of the operator
station (sockets, secrets, numpy through the fault messages): every command builds the whole parser.
"""

from __future__ import annotations

from typing import Any

from earthcut.model.cli_types import finite


def add_operator_parsers(sub: Any) -> None:
    """The four commands' parsers (their handlers: :mod:`.operator_cli`'s ``cmd_*``)."""
    p = sub.add_parser("stop", help="stop the machine of the run in RUN now (valves neutral, e-stop latched; the run "
                                    "ends stopped): needs executive.operator_station in its mission")
    p.add_argument("run", metavar="RUN", help="the run's folder (it holds operator.json)")
    p = sub.add_parser("pause", help="pause the run in RUN at the end of the action under way (a dig cycle, an "
                                     "inspection, a base move): the machine then holds still, valves neutral")
    p.add_argument("run", metavar="RUN", help="the run's folder (it holds operator.json)")
    p.add_argument("--wait", action="store_true", help="return only once the machine holds (or the run ended)")
    p = sub.add_parser("resume-run", help="resume the run in RUN paused by earthcut pause, where it was; also the "
                                          "operator's confirmation that ends a hold for a person or vehicle (715) "
                                          "once the area is clear")
    p.add_argument("run", metavar="RUN", help="the run's folder (it holds operator.json)")
    p = sub.add_parser("operator", help="be the operator station of the run in RUN: send its heartbeat until Ctrl-C, "
                                        "which sends STOP")
    p.add_argument("run", metavar="RUN", help="the run's folder (operator.json is waited for while the run starts)")
    p.add_argument("--rate", type=finite, default=10.0, metavar="HZ", help="heartbeats per second (default 10)")
    p.add_argument("--duration", type=finite, default=None, metavar="S",
                   help="stop sending after S s of wall time, without a STOP (the run then stops on the lost "
                        "heartbeat: a test of the protection)")
    p.add_argument("--wait-s", type=finite, default=60.0, metavar="S",
                   help="how long to wait for RUN/operator.json (default 60)")
