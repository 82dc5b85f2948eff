"""Perception: the SDK plug-ins publish state with (``sdk``), and a simulated tangram session (``simulated``)."""
