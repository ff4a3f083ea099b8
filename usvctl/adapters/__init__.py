"""Adapters at the edge: bytes and sessions in, core values out.

- ``mavlink``: the link to a boat's autopilot (pymavlink);
- ``zenoh_bus``: the fleet's Zenoh sessions (eclipse-zenoh).

Nothing is imported here, so that importing one adapter does not pull in the other's dependency.
"""
