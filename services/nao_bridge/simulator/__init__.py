"""A simulated NAO speaking NAOqi over qi (``python -m services.nao_bridge.simulator --port N``)."""
