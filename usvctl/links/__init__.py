"""Adapters at the edge of the core.

- ``usvctl.links.state_codec``: the neighbour state message (versioned 55-byte binary schema); pure.
- ``usvctl.links.bus``: the Zenoh neighbour bus (states, liveliness, statuses, formation commands and
  queries), ``BusConfig``, ``Bus``, ``FleetLink``, ``run_router``.

Nothing is imported here, so that importing one adapter does not pull in the others' dependencies
(zenoh, pymavlink).
"""
