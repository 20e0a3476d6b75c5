"""A bounded byte ring buffer for the streaming readers: bytes arrive at the tail, complete
packets are taken from the head, and the buffer never grows beyond its capacity."""

from __future__ import annotations

from mpeg4fa.errors import ParameterError

__all__ = ["RingBuffer"]


class RingBuffer:
    """At most ``capacity`` bytes; ``write`` takes what fits and says how much it took."""

    def __init__(self, capacity: int) -> None:
        if capacity <= 0:
            raise ParameterError("ring buffer capacity must be positive")
        self.capacity = capacity
        self._buf = bytearray(capacity)
        self._start = 0
        self._size = 0
        #: Stream offset of the first buffered byte (bytes consumed so far).
        self.offset = 0

    def __len__(self) -> int:
        return self._size

    @property
    def free(self) -> int:
        return self.capacity - self._size

    def write(self, data: bytes | memoryview) -> int:
        """Append as many bytes of ``data`` as fit; return that count."""
        n = min(len(data), self.free)
        end = (self._start + self._size) % self.capacity
        first = min(n, self.capacity - end)
        self._buf[end:end + first] = data[:first]
        self._buf[:n - first] = data[first:n]
        self._size += n
        return n

    def peek(self, n: int, at: int = 0) -> bytes:
        """``n`` bytes starting ``at`` bytes after the head (fewer if not buffered)."""
        if at < 0:
            raise ParameterError("peek before the head of the ring buffer")
        n = max(0, min(n, self._size - at))
        begin = (self._start + at) % self.capacity
        first = min(n, self.capacity - begin)
        return bytes(self._buf[begin:begin + first]) + bytes(self._buf[:n - first])

    def consume(self, n: int) -> None:
        """Drop ``n`` bytes from the head."""
        n = max(0, min(n, self._size))
        self._start = (self._start + n) % self.capacity
        self._size -= n
        self.offset += n

    def find(self, pattern: bytes, at: int = 0) -> int:
        """Index (from the head) of the first ``pattern`` at or after ``at``, or -1."""
        return self.peek(self._size).find(pattern, at)
