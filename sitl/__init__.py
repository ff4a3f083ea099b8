"""usv-sitl: a MAVLink 2 simulator of N boats that behave like ArduPilot Rover boats.

It sits on top of the usvctl core and shares its physics: the plant ``usvctl.core.plant`` (seed Eq. 1,
vectorised RK4, thruster lag, current and wind), the mixers ``usvctl.core.mixer``, ArduPilot's RC input
and AP_MotorsUGV mix ``usvctl.core.ardupilot_motors``, the frames ``usvctl.core.frames`` and the fleet file
of ``usvctl.config`` (one schema). One module per idea here:

  fleet_file.py   YAML / flags -> FleetSpec (origin, boats, sitl settings), clear errors
  environment.py  the sitl: block: rate, seed, sensor noise, telemetry latency and loss (and the water)
  params.py       the parameter table (PARAM_* protocol)
  autopilot.py    one boat's Rover logic: modes, arming, RC override, outputs
  telemetry.py    message builders (NED / FRD / 1e-7 deg / cm/s) and the stream scheduler
  geo.py          geodetic positions of the fleet (pymap3d on arrays)
  commands.py     incoming MAVLink -> autopilot (COMMAND_LONG, SET_MODE, RC override, params, streams)
  link.py         TCP servers, UDP out, non-blocking I/O, per-connection parsers
  lockstep.py     the lockstep control socket (``step N``)
  record.py       .tlog per vessel (trace.csv through usvctl.offline.trace)
  counters.py     bad-input counters and the status line
  sim.py          the main loop that composes the above
  mav.py          the one pymavlink import (MAVLink 2, ardupilotmega)
  cli.py          argparse entry point ``usv-sitl``
"""

__all__ = ["__version__"]
__version__ = "0.1.0"
