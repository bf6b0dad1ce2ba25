"""The live simulation (no viser): the engine thread, its commands, declared inputs,
recording, pacing and the live controller state."""
