"""Link impairment: a bad radio between the vehicle and its ground station, seeded and reproducible.

`Impairment` is pure and clock-injected: `process(items, wall_us)` takes the datagrams that have
just been sent or received (any objects: the UDP endpoint passes `(bytes, address)` pairs) and
returns those to deliver now; `due(wall_us)` returns those whose delay has run out since. Delayed
datagrams wait in a heap, so the endpoint calls `due` on its regular ticks (the link's poll, the
transmit task) and they go out when due even if no new traffic comes. No threads, no sockets.

Per datagram, in this order, each from the direction's own random stream (never the plant's):
- lost with probability `loss`;
- duplicated with probability `dup` (the copy is delayed on its own);
- delayed by `delay_ms` plus a uniform 0..`jitter_ms`, on the wall clock (a radio's latency);
- held back with probability `reorder` until the next datagram has been delivered (or, if none
  comes, REORDER_MAX_HOLD_US after it was due): it then arrives after it.

A spec of zeros is the identity and draws no random numbers. Only UDP is impaired (TCP is
reliable by definition).
"""

from __future__ import annotations

import heapq
import math
import random
from dataclasses import dataclass, field

REORDER_MAX_HOLD_US = 50_000
DIRECTIONS = ("up", "down")  # up: ground station -> vehicle; down: vehicle -> ground station


@dataclass(frozen=True)
class ImpairmentSpec:
    """One direction's impairment; `check()` raises ValueError with what is wrong."""

    loss: float = 0.0
    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    dup: float = 0.0
    reorder: float = 0.0

    def __post_init__(self):
        self.check()

    def check(self) -> None:
        for name in ("loss", "dup", "reorder"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value <= 1.0):
                raise ValueError(f"link {name} must be a fraction from 0 to 1, not {value!r}")
        for name in ("delay_ms", "jitter_ms"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"link {name.replace('_ms', '')} must be 0 or more milliseconds, not {value!r}")

    @property
    def active(self) -> bool:
        return any((self.loss, self.delay_ms, self.jitter_ms, self.dup, self.reorder))

    def describe(self) -> str:
        return (f"loss {self.loss:g}, delay {self.delay_ms:g}+0..{self.jitter_ms:g} ms, "
                f"dup {self.dup:g}, reorder {self.reorder:g}")


NONE = ImpairmentSpec()


@dataclass(frozen=True)
class LinkImpairment:
    """Both directions of every UDP endpoint of a vehicle."""

    up: ImpairmentSpec = NONE
    down: ImpairmentSpec = NONE

    @property
    def active(self) -> bool:
        return self.up.active or self.down.active


@dataclass
class ImpairmentCounts:
    seen: int = 0
    delivered: int = 0
    dropped: int = 0
    duplicated: int = 0
    reordered: int = 0
    delayed: int = 0

    def as_dict(self) -> dict:
        return dict(vars(self))


@dataclass(order=True)
class _Pending:
    due_us: int
    order: int
    item: object = field(compare=False)
    hold: bool = field(compare=False, default=False)


class Impairment:
    """One direction of one endpoint: `process` what passes, `due` what has waited long enough."""

    def __init__(self, spec: ImpairmentSpec, seed: int | str = 0, stream: str = ""):
        self.spec = spec
        self.counts = ImpairmentCounts()
        # a string seed is hashed (SHA-512) by random: the same stream on every run and machine
        self._rng = random.Random(f"slidequad-link-impairment/{seed}/{stream}")
        self._heap: list[_Pending] = []
        self._held: list[tuple[int, object]] = []  # (release deadline, item), in arrival order
        self._order = 0
        self._delay_us = int(round(spec.delay_ms * 1000))
        self._jitter_us = spec.jitter_ms * 1000

    @property
    def active(self) -> bool:
        return self.spec.active

    @property
    def pending(self) -> int:
        return len(self._heap) + len(self._held)

    def next_due_us(self) -> int | None:
        times = [p.due_us for p in self._heap[:1]] + [deadline for deadline, _ in self._held[:1]]
        return min(times) if times else None

    def process(self, items, wall_us: int) -> list:
        """`items` just sent or received at `wall_us`: the ones to deliver now (with any now due)."""
        spec, counts, rng = self.spec, self.counts, self._rng
        if not spec.active:
            items = list(items)
            counts.seen += len(items)
            counts.delivered += len(items)
            return items
        for item in items:
            counts.seen += 1
            if spec.loss and rng.random() < spec.loss:
                counts.dropped += 1
                continue
            copies = 1
            if spec.dup and rng.random() < spec.dup:
                counts.duplicated += 1
                copies = 2
            for _ in range(copies):
                delay_us = self._delay_us
                if self._jitter_us:
                    delay_us += int(rng.uniform(0.0, self._jitter_us))
                if delay_us > 0:
                    counts.delayed += 1
                hold = bool(spec.reorder) and rng.random() < spec.reorder
                if hold:
                    counts.reordered += 1
                self._order += 1
                heapq.heappush(self._heap, _Pending(wall_us + delay_us, self._order, item, hold))
        return self.due(wall_us)

    def due(self, wall_us: int) -> list:
        """What is to be delivered by `wall_us`, in order."""
        out = []
        heap = self._heap
        while heap and heap[0].due_us <= wall_us:
            pending = heapq.heappop(heap)
            if pending.hold:
                self._held.append((pending.due_us + REORDER_MAX_HOLD_US, pending.item))
                continue
            out.append(pending.item)
            if self._held:  # the datagram they were held behind has gone: they follow it
                out.extend(item for _, item in self._held)
                self._held.clear()
        while self._held and self._held[0][0] <= wall_us:
            out.append(self._held.pop(0)[1])
        self.counts.delivered += len(out)
        return out


def endpoint_impairments(impairment: LinkImpairment, seed: int, endpoint_name: str) -> dict[str, Impairment]:
    """The two directions of one endpoint, each with its own stream of `seed`."""
    return {direction: Impairment(getattr(impairment, direction), seed, f"{endpoint_name}/{direction}")
            for direction in DIRECTIONS}
