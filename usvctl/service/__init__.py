"""Services: thin loops that move values between the adapters and the core: the per-boat daemon
(``daemon``), virtual leaders (``leader``), foreign vehicles on the bus (``relay``), shape changes from
the ground (``formation_cmd``), the Zenoh router (``router``) and the local fleet launcher
(``fleet_up``)."""
