"""The Misty II bridge: runs action scripts on Misty through its REST API and WebSocket event stream.

``client`` speaks Misty's protocol, ``mapping`` turns ontology actions into Misty calls, ``service`` puts
the shared script runner on the bus (and an HTTP endpoint), ``simulator`` is a Misty that speaks the same
HTTP + WebSocket API.
"""
