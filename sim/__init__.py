"""Headless PyBullet stand-in for the hardware bridge: same keys, same payloads."""
