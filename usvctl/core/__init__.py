"""The pure core: numbers in, numbers out; no I/O, no clock, no network, no adapter.

Seed Eq. 1 and the plant around it (``model``, ``plant``), the laws (``laws``), thrust allocation
(``mixer``), ArduPilot's RC and motor chain (``ardupilot_motors``, ``ardupilot_rc``), the formation and
its schedule (``formation``), leader paths (``trajectory``), frames (``frames``), zero dynamics
(``zero_dynamics``), the bus's messages (``state_codec``, ``bus_messages``), the neighbour table
(``neighbours``) and the per-boat controller with its failsafes (``controller``).
"""
