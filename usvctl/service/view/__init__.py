"""``usvctl view``: the operator's live view of a fleet in the browser, and the replay of a finished run.

- ``slots``: where each follower should be (its ghost), from the formation's desired values and its
  neighbours' states;
- ``picture``: what the page shows of a live fleet (boats, ghosts, links, statuses, schedule, alerts), kept
  from the bus's states, tokens and statuses;
- ``live``: the ground's link to the fleet's bus (states, tokens, statuses, formation queries; shape
  changes and HOLD ALL sent);
- ``replay``: a run folder (trace.csv, metrics.json, scenario.resolved.yaml) as frames for the page;
- ``server``: the aiohttp server (page, websocket feed, commands, token, command log);
- ``static/``: the page (plain HTML, JavaScript and CSS: no build step, no external request).
"""
