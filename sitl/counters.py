"""Counters of everything received, ignored or refused, and the status line printed to stderr."""

from __future__ import annotations

from collections import Counter

# names used across the simulator (a fixed order for the status line)
ORDER = ("rx_bytes", "rx_msgs", "bad_data", "unknown_msg", "other_sysid", "rc_not_mygcs", "pwm_out_of_range",
         "bad_field", "unsupported_cmd", "param_unknown", "param_refused", "handler_error", "signed_ok",
         "unsigned_refused", "bad_signature", "replay_refused", "old_timestamp", "unsigned_allowed", "signing_setup",
         "tx_frames",
         "tx_lost", "tx_overflow", "udp_errors", "clients", "disconnects", "late_ticks")


class Counters(Counter):
    def line(self, t_s: float, n: int) -> str:
        parts = [f"{k}={self[k]}" for k in ORDER if self[k]]
        parts += [f"{k}={v}" for k, v in sorted(self.items()) if k not in ORDER and v]
        return f"usv-sitl t={t_s:.2f}s vessels={n} " + " ".join(parts)
