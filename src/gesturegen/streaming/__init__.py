"""Incremental generation: audio pieces in, final motion chunks out (``docs/streaming.md``)."""

from gesturegen.streaming.session import StreamSession, step_batch

__all__ = ["StreamSession", "step_batch"]
