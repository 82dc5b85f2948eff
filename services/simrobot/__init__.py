"""A stand-in robot until the real bridges land: runs action scripts on a timeline and reports events."""
