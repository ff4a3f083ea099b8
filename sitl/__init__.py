"""usv-sitl: a MAVLink 2 simulator of N boats that behave like ArduPilot Rover boats.

Truth physics is ``usvctl.core.model`` (seed Eq. 1, vectorised RK4), thrust comes from ``usvctl.core.mixer``,
frame conversions from ``usvctl.core.frames`` (geodetic through pymap3d). One module per idea:

  fleet_file.py   YAML / flags -> FleetSpec (origin, boats, sitl settings), clear errors
  environment.py  current, wind, sensor noise, latency, loss, thruster lag (settings + seeded RNG)
  vessels.py      the physics wrapper: state (N, 6), thruster lag, mixer, RK4 step
  motors_ugv.py   ArduPilot's RC input scaling and AP_MotorsUGV mix (skid and regular), PWM out
  params.py       the parameter table (PARAM_* protocol)
  autopilot.py    one boat's Rover logic: modes, arming, RC override, outputs
  telemetry.py    message builders (NED / FRD / 1e-7 deg / cm/s) and the stream scheduler
  geo.py          geodetic positions of the fleet (pymap3d on arrays)
  commands.py     incoming MAVLink -> autopilot (COMMAND_LONG, SET_MODE, RC override, params, streams)
  link.py         TCP servers, UDP out, non-blocking I/O, per-connection parsers
  lockstep.py     the lockstep control socket (``step N``)
  record.py       .tlog per vessel and trace.csv
  counters.py     bad-input counters and the status line
  sim.py          the main loop that composes the above
  mav.py          the one pymavlink import (MAVLink 2, ardupilotmega)
  cli.py          argparse entry point ``usv-sitl``
"""

__all__ = ["__version__"]
__version__ = "0.1.0"
