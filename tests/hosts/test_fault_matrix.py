"""Issue 10's fault matrix over the hosts fleet (tests/hosts): every case on seed-6 at x2, asserted.

One fleet flies the cases one after the other (fault_matrix.plan: a slot of the fault and 38 s after it), the
autopilot link cut and the leader's kill each in a fleet of its own (ALONE). The tests assert each case's figures
against the issue's expectations (fault_matrix's docstring says how each is measured, in simulated time). The harness test checks the topology (each boat's autopilot reachable
only from its own host) and that nothing is left behind. Skipped without root or `ip netns`;
`benchmarks/fault_matrix.py` runs the cases one fleet each and prints the table.
"""

from __future__ import annotations

import os
import subprocess

import pytest

import fault_matrix as fm
import netns
from netns_fleet import HostsFleet

WHY = netns.unavailable()
# without root, ip, nsenter or iptables these tests skip, naming why, unless USVCTL_REQUIRE_HOSTS=1 (CI sets it in
# .ci/run, which installs iptables when it is missing): then they fail, so that CI never skips them silently
REQUIRED = os.environ.get("USVCTL_REQUIRE_HOSTS") == "1"
pytestmark = pytest.mark.skipif(WHY is not None and not REQUIRED, reason=f"the hosts harness {WHY}")


@pytest.fixture(autouse=True)
def _hosts_harness_available():
    if WHY is not None:
        pytest.fail(f"USVCTL_REQUIRE_HOSTS=1 but the hosts harness {WHY}")
CASES = fm.cases()
SPEEDUP = 2.0


# cases flown each in a fleet of its own: the link cut (its boat comes back behind its slot, and a case after it
# would start from a formation still recovering) and the leader's kill (the whole formation re-forms after it)
ALONE = ("autopilot link", "kill -9 the virtual leader")


@pytest.fixture(scope="module")
def matrix(tmp_path_factory):
    made = []
    topology = {}

    def factory():
        f = HostsFleet(tmp_path_factory.mktemp("hosts"), speedup=SPEEDUP)
        made.append(f)
        return f

    def check(f):
        a2, p2 = f.autopilot_address(2)
        a3, p3 = f.autopilot_address(3)
        topology.update({"own": f.reachable("b2", a2, p2), "other's link": f.reachable("b3", a2, p2),
                         "other's port on own link": f.reachable("b3", a3, p2),
                         "ground to a boat's port": f.reachable("ground", "10.77.0.2", p3)})

    alone = [c for c in CASES if c.name.startswith(ALONE)]
    rows = fm.run(factory, [c for c in CASES if c not in alone], after_start=check)
    for c in alone:
        rows += fm.run(factory, [c])
    print("\n" + fm.table(rows))
    yield {c.name: (c, r) for c, r in rows}, made[0], topology, made


@pytest.mark.timeout(1200)
def test_hosts_topology_and_teardown(matrix):
    _, fleet, topology, _ = matrix
    assert topology == {"own": True, "other's link": False, "other's port on own link": False,
                        "ground to a boat's port": False}, topology
    left = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    assert fleet.hosts.prefix not in left, left
    for f in matrix[3]:
        assert not [n for n, p in f.procs.procs.items() if p.poll() is None]


@pytest.mark.timeout(1200)
@pytest.mark.parametrize("name", [c.name for c in CASES])
def test_fault_case_fallback_stale_command_and_separation(matrix, name):
    case, row = matrix[0][name]
    met = {k: v for k, v in row.met(case).items() if k != "recovery"}
    assert all(met.values()), (met, row)


@pytest.mark.timeout(1200)
@pytest.mark.parametrize("name", [c.name for c in CASES])
def test_fault_case_recovery_within_30_s(matrix, name):
    """Every case (the GPS glitch's recovery took 17-32 s before the estimator gated GPS fixes,
    ``core.estimator.POSITION_GATE``, now about 2 s; the leader's kill 19.7 s, 25.7 s and once not within the
    slot before the followers flew its path from the fleet file, ``daemon: {leader_from_file: true}``)."""
    case, row = matrix[0][name]
    assert row.recovery_s is not None and row.recovery_s <= fm.RECOVERY_S, row
