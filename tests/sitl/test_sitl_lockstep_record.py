"""Lockstep runs are bit-for-bit repeatable (sockets, tlogs, trace.csv), with every environment effect and
fault on; the recordings are readable by pymavlink/MAVProxy's tools and follow the trace.csv format."""

import csv
import subprocess

from pymavlink import mavutil

from sitl.mav import mavlink as m
from sitl_helpers import PY, REPO, Sitl, free_base_port, sitl_env, tcp_connect
from waiting import remaining

FLEET = REPO / "config" / "sitl" / "fleet-2-mismatch-env.yaml"   # current, wind, noise, latency, loss, lag
EPOCH_US = 1767225600 * 10 ** 6


def recv_all(sock) -> bytes:
    out = b""
    while True:
        try:
            data = sock.recv(1 << 20)
        except BlockingIOError:
            return out
        if not data:
            return out
        out += data


def scripted_run(tmp, seed: int | None = None) -> dict:
    args = ["--fleet", str(FLEET), "--tlog", str(tmp / "tlog"), "--trace", str(tmp / "trace.csv")]
    if seed is not None:
        args += ["--seed", str(seed)]
    got = {}
    with Sitl(*args, n_vessels=2) as sim:
        socks, encs = [], []
        for k, port in enumerate(sim.ports):
            s = tcp_connect(port)
            s.setblocking(False)
            socks.append(s)
            encs.append(m.MAVLink(None, srcSystem=255, srcComponent=190))
        received = [b"", b""]

        def send(k, msg):
            socks[k].setblocking(True)
            socks[k].sendall(msg.pack(encs[k]))
            socks[k].setblocking(False)

        for k in range(2):
            e = encs[k]
            send(k, e.command_long_encode(k + 1, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
            for mid in (m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, m.MAVLINK_MSG_ID_ATTITUDE):
                send(k, e.command_long_encode(k + 1, 1, m.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mid, 20000, 0, 0, 0, 0,
                                              0))
        sim.step(3)
        for second in range(6):
            for k in range(2):
                send(k, encs[k].rc_channels_override_encode(k + 1, 1, 1500 + 80 * (second % 3), 65535,
                                                            1750 + 40 * (second % 2), *([65535] * 5)))
            for _ in range(4):
                sim.step(25)
                for k in range(2):
                    received[k] += recv_all(socks[k])
        got["stats"] = sim.stats()
        for s in socks:
            s.close()
    got["received"] = received
    got["trace"] = (tmp / "trace.csv").read_bytes()
    got["tlogs"] = [(tmp / "tlog" / f"vessel{i}.tlog").read_bytes() for i in (1, 2)]
    return got


def test_lockstep_runs_are_bit_for_bit_repeatable(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    (tmp_path / "c").mkdir()
    a = scripted_run(tmp_path / "a")
    b = scripted_run(tmp_path / "b")
    assert a["stats"]["tx_lost"] > 0                 # the faults were really on
    assert len(a["received"][0]) > 10_000 and len(a["received"][1]) > 10_000
    assert a["received"] == b["received"]
    assert a["trace"] == b["trace"]
    assert a["tlogs"] == b["tlogs"]
    c = scripted_run(tmp_path / "c", seed=43)        # another seed: other noise and losses on the wire,
    assert c["received"][0] != a["received"][0]      # the same truth (noise and loss do not touch it)
    assert c["trace"] == a["trace"]


def test_tlog_and_trace_format(tmp_path):
    run = tmp_path / "r"
    run.mkdir()
    scripted_run(run)
    log = mavutil.mavlink_connection(str(run / "tlog" / "vessel2.tlog"))
    kinds, stamps, taken = set(), [], []
    while True:
        msg = log.recv_match()
        if msg is None:
            break
        stamps.append(msg._timestamp)
        if msg.get_srcSystem() == 255:        # what the boat took from the script's GCS, when it took it
            taken.append(msg)
            continue
        kinds.add(msg.get_type())
        assert msg.get_srcSystem() == 2
    assert {"HEARTBEAT", "GLOBAL_POSITION_INT", "ATTITUDE", "COMMAND_ACK", "SERVO_OUTPUT_RAW"} <= kinds
    # the script's frames to boat 2: arm, two message intervals, then an override at the start of each second
    # (sent before the second's first step, taken at its first tick: 0.03 s, the three steps before, + s)
    assert [t.get_type() for t in taken] == ["COMMAND_LONG"] * 3 + ["RC_CHANNELS_OVERRIDE"] * 6
    overrides = taken[3:]
    assert [(o.chan1_raw, o.chan3_raw) for o in overrides] == [(1500 + 80 * (s % 3), 1750 + 40 * (s % 2))
                                                              for s in range(6)]
    for s, o in enumerate(overrides):
        assert abs(o._timestamp - (EPOCH_US / 1e6 + 0.03 + s)) <= 0.01 + 1e-6, (s, o._timestamp)
    assert EPOCH_US / 1e6 <= stamps[0] and stamps[-1] <= EPOCH_US / 1e6 + 6.1
    assert stamps == sorted(stamps)
    dump = subprocess.run([PY, "-m", "pymavlink.tools.mavlogdump", "--types", "HEARTBEAT",
                           str(run / "tlog" / "vessel1.tlog")], capture_output=True, text=True, env=sitl_env(),
                          timeout=remaining())
    assert dump.returncode == 0 and "HEARTBEAT" in dump.stdout and "type : 11" in dump.stdout
    with open(run / "trace.csv") as fh:
        rows = list(csv.reader(fh))
    cols = ["t"] + [f"{n}_{i}" for i in (1, 2) for n in ("x", "y", "theta", "u", "v", "r", "F", "T")]
    assert rows[0] == cols
    assert float(rows[1][0]) == 0.0 and float(rows[-1][0]) == 6.03 and len(rows) == 1 + 604
    last = dict(zip(cols, map(float, rows[-1])))
    assert last["u_1"] > 0.5 and last["F_1"] > 0 and last["F_2"] > 0


def test_trace_reads_with_usvctl_report(tmp_path):
    from usvctl.offline.trace import read_trace, trace_header
    run = tmp_path / "r"
    run.mkdir()
    scripted_run(run)
    header, table = read_trace(run / "trace.csv")
    assert header == trace_header([1, 2]) and table.shape == (604, 17)


def test_real_time_with_speedup_stops_after_duration(tmp_path):
    """--speedup / --duration: the process ends by itself after the simulated duration (exit 0), with
    its logs closed; nothing here depends on how long that took on the wall clock."""
    trace = tmp_path / "rt.csv"
    proc = subprocess.run([PY, "-m", "sitl", "--vessels", "2", "--speedup", "20", "--duration", "3",
                           "--rate", "50", "--base-port", str(free_base_port(2)),
                           "--trace", str(trace), "--tlog", str(tmp_path / "tl"), "--status-interval", "0"],
                          cwd=REPO, env=sitl_env(), capture_output=True, text=True, timeout=remaining())
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("usv-sitl ready vessels=2") and "t=3.00s" in proc.stderr
    rows = trace.read_text().splitlines()
    assert len(rows) == 1 + 151 and rows[-1].startswith("3.0,")
    assert (tmp_path / "tl" / "vessel2.tlog").stat().st_size > 0
