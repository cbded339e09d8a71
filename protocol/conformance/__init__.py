"""Protocol v1 conformance suite, sans-I/O: the probes to send and the checks over a recorded exchange.

``host.conformance`` does the I/O: it writes each ``Probe`` of ``plan()``, records what the board sends
back as an ``Exchange``, and prints ``run_checks(exchange)``.
"""
from .checks import DEFAULT_PERIOD_TOLERANCE, CheckResult, device_info_of, run_checks
from .exchange import Exchange, Probe, Received, Sent, answers, plan, raw_frame

__all__ = ["DEFAULT_PERIOD_TOLERANCE", "CheckResult", "device_info_of", "run_checks", "Exchange", "Probe", "Received",
           "Sent", "answers", "plan", "raw_frame"]
