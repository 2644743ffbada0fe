"""Ground-station side: :class:`~.monitor.GroundStation` (pymavlink client) and the live terminal/plot monitor."""
