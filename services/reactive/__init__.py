"""The reactive layer: percepts in, immediate robot actions out, without planning (rules in ``rules.toml``)."""
