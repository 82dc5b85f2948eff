"""The default decider: graded cueing over the task state, publishing assistive intents.

- ``rules.py`` reads and checks ``rules.toml`` (levels, idle time, the situation → intent table);
- ``cueing.py`` is the pure state machine: updates and idle ticks in, decisions out;
- ``service.py`` puts it on the bus: ``state/*`` in, ``intent`` out, the chosen level in each intent's
  ``conditions`` (``python -m services.decider``).
"""
