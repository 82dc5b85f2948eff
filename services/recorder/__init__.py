"""The recorder: every message on ``sar/<ns>/**`` into JSONL and MCAP files that ``sar replay`` puts back."""
