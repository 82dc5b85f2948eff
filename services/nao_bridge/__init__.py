"""The NAO bridge: runs action scripts on a NAO through NAOqi (qi), or on the simulated NAO in ``simulator``."""
