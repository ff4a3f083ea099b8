"""Neighbour bus figures: prints them, asserts nothing. Run: python benchmarks/bench_bus.py [--count N]

Two peer sessions on loopback, in two processes (boat 2 publishes, boat 1 subscribes), 50 Hz:

1. publish -> receive latency, p50 / p90 / p99 / max: boat 2 stamps each state with CLOCK_MONOTONIC
   (system-wide on Linux, so comparable across processes); boat 1 reads the clock when its bus callback
   has decoded and stored the state (so decode and bookkeeping are included);
2. bytes per state message on the wire: the same traffic through a byte-counting TCP relay between the
   two sessions; Zenoh framing and TCP payload included (IP/TCP headers are not: add ~52 bytes per
   packet on a real link, or what the radio's own framing costs).
"""

from __future__ import annotations

import argparse
import socket
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from usvctl.adapters.zenoh_bus import Bus  # noqa: E402
from usvctl.config.bus import BusConfig  # noqa: E402
from usvctl.core.state_codec import STATE_SIZE, NeighbourState  # noqa: E402

FLEET = "bench"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# ---- publisher (child process) ---------------------------------------------------------------------

def publisher(connect: str, rate: float, count: int) -> None:
    with Bus(BusConfig(fleet=FLEET, connect=(connect,)), 2, [1]) as bus:
        while not bus.alive(1):
            time.sleep(0.01)
        time.sleep(0.5)                  # let the subscriber's declarations settle
        print("ready", flush=True)
        period = 1.0 / rate
        t_next = time.monotonic()
        for k in range(count):
            t_next += period
            while (d := t_next - time.monotonic()) > 0:
                time.sleep(min(d, 0.005))
            bus.publish_state(NeighbourState(boat=2, epoch=1, seq=0, stamp=time.monotonic(),
                                             x=12.5 + 0.02 * k, y=-3.25, theta=0.7, vx=1.5, vy=0.1,
                                             omega=0.02, ax=0.1, ay=0.0, alpha=0.0, accel_valid=True))
        time.sleep(0.5)


# ---- subscriber side -------------------------------------------------------------------------------

class TimedBus(Bus):
    """Boat 1's bus, noting when each state of boat 2 has been taken in (the loop below polls every 0.5 ms,
    so the figure is Zenoh's delivery plus at most that)."""

    def __init__(self, *a, **kw):
        self.arrivals: list[tuple[float, float]] = []   # (receive time, sender stamp)
        super().__init__(*a, **kw)
        take = self.table.on_payload

        def timed(boat, payload):
            accepted = take(boat, payload)
            if accepted:
                self.arrivals.append((time.monotonic(), self.table.last_state(boat).stamp))
            return accepted

        self.table.on_payload = timed


class Relay:
    """A TCP relay 127.0.0.1:listen -> 127.0.0.1:target counting the bytes each way."""

    def __init__(self, target: int):
        self.port = free_port()
        self.target = target
        self.up = 0      # publisher (connecting side) -> subscriber
        self.down = 0
        self._srv = socket.create_server(("127.0.0.1", self.port))
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self):
        while True:
            try:
                c, _ = self._srv.accept()
            except OSError:
                return
            u = socket.create_connection(("127.0.0.1", self.target))
            for sock in (c, u):
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            threading.Thread(target=self._pump, args=(c, u, "up"), daemon=True).start()
            threading.Thread(target=self._pump, args=(u, c, "down"), daemon=True).start()

    def _pump(self, src, dst, way):
        try:
            while data := src.recv(65536):
                setattr(self, way, getattr(self, way) + len(data))
                dst.sendall(data)
        except OSError:
            pass
        finally:
            for s in (src, dst):
                try:
                    s.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass

    def close(self):
        self._srv.close()


def run(count: int, rate: float, via_relay: bool) -> dict:
    port = free_port()
    with TimedBus(BusConfig(fleet=FLEET, listen=(f"tcp/127.0.0.1:{port}",)), 1, [2]) as bus:
        relay = Relay(port) if via_relay else None
        target = relay.port if relay else port
        child = subprocess.Popen([sys.executable, __file__, "--role", "pub", "--connect",
                                  f"tcp/127.0.0.1:{target}", "--rate", str(rate), "--count", str(count)],
                                 stdout=subprocess.PIPE, text=True)
        try:
            assert child.stdout.readline().strip() == "ready"
            marks = []
            deadline = time.monotonic() + count / rate + 20.0
            while len(bus.arrivals) < count and time.monotonic() < deadline:
                bus.poll()
                if relay and len(bus.arrivals) in (1, count) and (not marks or marks[-1][0] != len(bus.arrivals)):
                    marks.append((len(bus.arrivals), relay.up))
                time.sleep(0.0005)
            if relay:
                marks.append((len(bus.arrivals), relay.up))
            child.wait(timeout=20)
        finally:
            if child.poll() is None:
                child.kill()
            if relay:
                relay.close()
        lat = sorted(1e3 * (t - s) for t, s in bus.arrivals)
        out = {"sent": count, "received": len(bus.arrivals), "counters": bus.counters}
        if lat:
            q = statistics.quantiles(lat, n=100, method="inclusive")
            out.update(p50=q[49], p90=q[89], p99=q[98], max=lat[-1], mean=statistics.fmean(lat))
        if relay and len(marks) >= 2:
            (n0, b0), (n1, b1) = marks[0], marks[-1]
            out["bytes_per_msg"] = (b1 - b0) / max(1, n1 - n0)
        return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--role", default="bench")
    ap.add_argument("--connect")
    ap.add_argument("--rate", type=float, default=50.0)
    ap.add_argument("--count", type=int, default=500)
    a = ap.parse_args()
    if a.role == "pub":
        publisher(a.connect, a.rate, a.count)
        return
    print(f"state payload: {STATE_SIZE} bytes (schema v1; budget 64)")
    r = run(a.count, a.rate, via_relay=False)
    print(f"latency, {r['received']}/{r['sent']} states at {a.rate:g} Hz, two peer processes on loopback, "
          f"tcp direct:")
    print(f"  p50 {r['p50']:.3f} ms   p90 {r['p90']:.3f} ms   p99 {r['p99']:.3f} ms   "
          f"max {r['max']:.3f} ms   mean {r['mean']:.3f} ms")
    n2 = max(50, a.count // 2)
    r2 = run(n2, a.rate, via_relay=True)
    bpm = r2.get("bytes_per_msg", float("nan"))
    print(f"on the wire (through a counting TCP relay, {r2['received']}/{r2['sent']} states): "
          f"{bpm:.1f} bytes per state message (payload {STATE_SIZE} + Zenoh/TCP-stream framing)")
    print(f"  at {a.rate:g} Hz: {bpm * a.rate * 8 / 1000:.1f} kbit/s per boat before IP/TCP headers, "
          f"{(bpm + 52) * a.rate * 8 / 1000:.1f} kbit/s with 52 bytes of IPv4+TCP per packet")
    print(f"  relay latency p50 {r2['p50']:.3f} ms p99 {r2['p99']:.3f} ms (relay hop included)")
    drops = {k: v for k, v in r["counters"].items() if k.startswith("dropped") and v}
    print(f"drops at the subscriber: {drops or 'none'}; seq gaps {r['counters']['seq_gaps']}")


if __name__ == "__main__":
    main()
