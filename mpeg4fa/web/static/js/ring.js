// A bounded byte ring buffer: network chunks arrive at the tail, complete VRT packets are
// taken from the head; it never grows beyond its capacity (the fetch loop waits when full).

export class RingBuffer {
  constructor(capacity) {
    if (!(capacity > 0)) throw new RangeError("ring buffer capacity must be positive");
    this.capacity = capacity;
    this.buf = new Uint8Array(capacity);
    this.start = 0;
    this.size = 0;
    /** Stream offset of the first buffered byte (bytes consumed so far). */
    this.offset = 0;
  }

  get free() {
    return this.capacity - this.size;
  }

  /** Append as many bytes of `data` (Uint8Array) as fit; returns that count. */
  write(data) {
    const n = Math.min(data.length, this.free);
    const end = (this.start + this.size) % this.capacity;
    const first = Math.min(n, this.capacity - end);
    this.buf.set(data.subarray(0, first), end);
    this.buf.set(data.subarray(first, n), 0);
    this.size += n;
    return n;
  }

  /** Copy of `n` bytes starting `at` bytes after the head (fewer if not buffered). */
  peek(n, at = 0) {
    n = Math.max(0, Math.min(n, this.size - at));
    const out = new Uint8Array(n);
    const begin = (this.start + at) % this.capacity;
    const first = Math.min(n, this.capacity - begin);
    out.set(this.buf.subarray(begin, begin + first), 0);
    out.set(this.buf.subarray(0, n - first), first);
    return out;
  }

  byteAt(at) {
    return this.buf[(this.start + at) % this.capacity];
  }

  consume(n) {
    n = Math.min(n, this.size);
    this.start = (this.start + n) % this.capacity;
    this.size -= n;
    this.offset += n;
  }

  /** Index (from the head) of the first occurrence of the two bytes a, b at or after `at`. */
  find2(a, b, at = 0) {
    for (let i = at; i + 1 < this.size; i++) {
      if (this.byteAt(i) === a && this.byteAt(i + 1) === b) return i;
    }
    return -1;
  }
}
