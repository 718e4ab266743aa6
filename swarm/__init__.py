"""Shared kernel: configuration, messages, transport, recording, metrics, runners."""
