"""Example perception plug-ins built on ``services.perception.sdk``."""
