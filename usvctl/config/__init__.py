"""Configuration: a scenario or fleet YAML file, checked against one JSON Schema (``schema``), resolved
into core objects (``scenario``), and the deployment sections a daemon reads (``deploy``, ``bus``).

``from usvctl.config import load_scenario`` is the entry point; every error is a ``ConfigError``
naming the file and the field.
"""

from usvctl.config.scenario import (  # noqa: F401
    DEFAULT_ORIGIN, BoatConfig, Compensation, ConfigError, Scenario, load_scenario, read_scenario_data,
    scenario_from_dict,
)
