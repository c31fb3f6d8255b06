"""A serial device on a pseudo-terminal, reachable through a stable symlink (like udev's).

The emulated device owns the master side; the bridge opens the symlink, exactly as it opens
``/dev/serial/by-id/...`` on the robot. ``vanish()`` closes the pty and removes the link (the
USB cable pulled), ``restore()`` creates a new pty behind the same link (plugged back in).
"""

from __future__ import annotations

import contextlib
import os
import tty


class PtyDevice:
    """Master side of a pty with a symlink to its slave."""

    def __init__(self, link_path: str) -> None:
        self.link_path = link_path
        self.master_fd: int | None = None
        self._slave_fd: int | None = None
        self.restore()

    @property
    def present(self) -> bool:
        """Whether the device is plugged in."""
        return self.master_fd is not None

    def restore(self) -> None:
        """Create the pty (if absent) and point the link at its slave."""
        if self.master_fd is not None:
            return
        master, slave = os.openpty()
        tty.setraw(slave)
        tty.setraw(master)
        os.set_blocking(master, False)
        name = os.ttyname(slave)
        tmp = f"{self.link_path}.tmp"
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        os.symlink(name, tmp)
        os.replace(tmp, self.link_path)
        self.master_fd, self._slave_fd = master, slave

    def vanish(self) -> None:
        """Remove the link and close the pty: the host's reads/writes start failing."""
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.link_path)
        for fd in (self.master_fd, self._slave_fd):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self.master_fd = self._slave_fd = None

    def read(self) -> bytes:
        """Whatever the host wrote (b"" when nothing or absent)."""
        if self.master_fd is None:
            return b""
        try:
            return os.read(self.master_fd, 4096)
        except (BlockingIOError, OSError):
            return b""

    def write(self, data: bytes) -> None:
        """Send to the host; dropped when the host does not read (like a full UART FIFO)."""
        if self.master_fd is None:
            return
        with contextlib.suppress(BlockingIOError, OSError):
            os.write(self.master_fd, data)
