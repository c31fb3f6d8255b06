"""Protocol emulators of the hand's hardware, each on a pseudo-terminal (no hardware needed)."""
